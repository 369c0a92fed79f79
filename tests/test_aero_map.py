"""The aero map: downforce from the car's own ride heights at every step."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import constant_drive
from test_callback import assert_compiled_is_the_reference_at_random_states, random_drive

from replay.full_car.rig import Rig
from replay.full_car.setup import SETUPS_DIR, AeroMap, load_setup, setup_from_dict
from replay.sheets.sheet import SetupError

FRONT_AXIS_M = (-0.02, 0.01, 0.03, 0.05, 0.08)
REAR_AXIS_M = (0.0, 0.045, 0.1)


def grid(value_of) -> tuple[tuple[float, ...], ...]:
    """A front x rear grid of ``value_of(front_m, rear_m)``."""
    return tuple(tuple(float(value_of(f, r)) for r in REAR_AXIS_M) for f in FRONT_AXIS_M)


def flat_map(aero) -> AeroMap:
    """The constant Cl A of ``aero`` as a map: the same on every grid point."""
    front, rear = aero.cl_a_m2 * aero.front_share, aero.cl_a_m2 * (1 - aero.front_share)
    return AeroMap(FRONT_AXIS_M, REAR_AXIS_M, grid(lambda f, r: front), grid(lambda f, r: rear))


def test_a_flat_map_replays_as_the_constant_cl_a(baseline):
    """Applied by the callback at every step, a flat map is the aeroloaders' constant Cl A to round-off."""
    mapped = dataclasses.replace(baseline, name="flat_map", aero=flat_map(baseline.aero))
    rig = Rig([baseline, mapped])
    drive = random_drive(1500, seed=3)
    constant, flat = rig.responses(drive, *rig.run(drive))
    assert np.abs(constant.downforce_n).max() > 1000.0  # the drive has downforce to get wrong
    for channel in ("heave_m", "pitch_rad", "roll_rad", "travel_m", "tyre_load_n", "downforce_n", "ride_height_m"):
        a, b = getattr(constant, channel), getattr(flat, channel)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9 * np.abs(a).max(), err_msg=channel)


def sloped_map(baseline, slope_m2_per_m: float) -> AeroMap:
    """Front Cl A falling with the front ride height below its static value (``slope``), rear Cl A constant."""
    static_front_m = baseline.cog_height_m - 0.270  # the IndyCar's floor_below_cog_m
    front, rear = (
        baseline.aero.cl_a_m2 * baseline.aero.front_share,
        baseline.aero.cl_a_m2 * (1 - baseline.aero.front_share),
    )
    return AeroMap(
        FRONT_AXIS_M,
        REAR_AXIS_M,
        grid(lambda f, r: front + slope_m2_per_m * (f - static_front_m)),
        grid(lambda f, r: rear),
    )


def test_compiled_aero_map_equals_the_python_reference(baseline):
    mapped = dataclasses.replace(baseline, name="sloped", aero=sloped_map(baseline, 10.0))
    assert_compiled_is_the_reference_at_random_states(Rig([mapped]), 4, speed_mps=(20.0, 90.0))


def steady(response, channel):
    return getattr(response, channel)[-100:].mean(axis=0)


def test_a_map_falling_with_front_ride_height_moves_the_balance_rearward_under_braking(baseline):
    """Braking dips the nose; with front Cl A = c_0 + c_1 (h_f - h_f,static) the front downforce changes by
    q c_1 dh_f, and the front tyres carry exactly that change against a car whose map is flat at c_0."""
    slope_m2_per_m, speed_mps = 10.0, 70.0
    flat = dataclasses.replace(baseline, name="flat", aero=flat_map(baseline.aero))
    sloped = dataclasses.replace(baseline, name="sloped", aero=sloped_map(baseline, slope_m2_per_m))
    rig = Rig([flat, sloped])
    drive = constant_drive(2.5, ax_mps2=-25.0, speed_mps=speed_mps)
    a, b = rig.responses(drive, *rig.run(drive))
    static_front_m = baseline.cog_height_m - 0.270
    dip_m = steady(b, "ride_height_m")[0] - static_front_m
    assert dip_m < -0.002  # the nose is down under braking
    q_pa = 0.5 * baseline.aero.air_density_kg_per_m3 * speed_mps**2
    expected_front_change_n = q_pa * slope_m2_per_m * dip_m
    loads_a, loads_b = steady(a, "tyre_load_n"), steady(b, "tyre_load_n")
    front_change_n = loads_b[:2].sum() - loads_a[:2].sum()
    assert front_change_n == pytest.approx(expected_front_change_n, rel=0.01)
    assert abs(loads_b[2:].sum() - loads_a[2:].sum()) < 0.01 * abs(expected_front_change_n)
    # the balance the tyres see, against the formula's
    front_a, rear = q_pa * np.array([flat.aero.cl_a_front_m2[0][0], flat.aero.cl_a_rear_m2[0][0]])
    balance_flat = front_a / (front_a + rear)
    balance = (front_a + front_change_n) / (front_a + front_change_n + rear)
    expected = (front_a + expected_front_change_n) / (front_a + expected_front_change_n + rear)
    assert balance < balance_flat - 0.005  # rearward
    assert balance == pytest.approx(expected, abs=1e-4)
    # and the response reports what the callback applied
    assert steady(b, "downforce_n")[0] - steady(a, "downforce_n")[0] == pytest.approx(expected_front_change_n, rel=0.01)


def map_sheet(baseline, **changes) -> dict:
    data = baseline.to_dict()
    del data["aero"]
    data["aero_map"] = flat_map(baseline.aero).to_dict() | changes
    return data


def test_an_aero_map_sheet_round_trips(baseline):
    setup = setup_from_dict(map_sheet(baseline), source="map.toml")
    assert setup.aero == flat_map(baseline.aero)
    assert setup_from_dict(setup.to_dict()) == setup


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"front_ride_height_m": [0.01, 0.01, 0.03, 0.05, 0.08]}, "aero_map.front_ride_height_m: expected strictly"),
        ({"rear_ride_height_m": [0.0]}, "aero_map.rear_ride_height_m: expected a list of 2 to 16"),
        ({"rear_ride_height_m": [0.0, 0.045, 1.0]}, "aero_map.rear_ride_height_m: expected a value in [-0.05, 0.3]"),
        ({"cl_a_front_m2": [[0.6, 0.6, 0.6]] * 4}, "aero_map.cl_a_front_m2: expected 5 rows"),
        (
            {"cl_a_rear_m2": [[0.9, 0.9]] * 5},
            "aero_map.cl_a_rear_m2: expected 5 rows (one per front_ride_height_m) of 3",
        ),
        ({"cl_a_rear_m2": [[0.9, 0.9, float("nan")]] * 5}, "aero_map.cl_a_rear_m2: expected a number"),
        ({"cl_a_rear_m2": [[0.9, 0.9, -0.1]] * 5}, "aero_map.cl_a_rear_m2: expected a value in [0, 10]"),
    ],
)
def test_a_bad_aero_map_is_refused_naming_its_key(baseline, changes, message):
    with pytest.raises(SetupError) as err:
        setup_from_dict(map_sheet(baseline, **changes), source="map.toml")
    assert str(err.value).startswith("map.toml: ") and message in str(err.value)


def test_a_sheet_with_both_aero_forms_is_refused(baseline):
    data = map_sheet(baseline) | {"aero": baseline.to_dict()["aero"]}
    with pytest.raises(SetupError, match=r"map.toml: aero_map: expected either \[aero\]"):
        setup_from_dict(data, source="map.toml")


def test_the_example_sheet_has_the_baseline_cl_a_at_design(baseline):
    example = load_setup(SETUPS_DIR / "aero_map_example.toml")
    design_m = [baseline.cog_height_m - 0.270, baseline.cog_height_m - 0.255]
    front, rear = example.aero.cl_a_m2(design_m)
    assert front + rear == pytest.approx(baseline.aero.cl_a_m2)
    assert front / (front + rear) == pytest.approx(baseline.aero.front_share)
    assert example.spring_perch_offset_m.tolist() == [0.0, 0.0, 0.0, 0.003]


def test_the_example_sheet_is_written_back_as_it_was_read(tmp_path):
    example = load_setup(SETUPS_DIR / "aero_map_example.toml")
    example.write(tmp_path / "copy.toml")
    assert load_setup(tmp_path / "copy.toml") == example
