"""Asymmetric setups: per-corner sections over the per-axle short form, and the wedge."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import constant_drive
from test_callback import assert_compiled_is_the_reference_at_random_states

from replay.full_car.forces import CarForces
from replay.full_car.rig import Rig
from replay.full_car.setup import setup_from_dict
from replay.sheets.sheet import SetupError

SECTIONS = ("front_left", "front_right", "rear_left", "rear_right")


def with_sections(baseline, **sections):
    data = baseline.to_dict() | sections
    return setup_from_dict(data, source="corners.toml")


def warp_load_change_n(setup, car, twist_n: float) -> np.ndarray:
    """(4,) the static tyre-load change from a force pair +-``twist_n`` between body and front wheels (left pushed
    down), at level travel, by hand: a rigid body on four corners.

    With no net force, pitch or roll moment, the load change is the warp pattern A (1, -1, -t_1/t_2, t_1/t_2);
    the body stays rigid, so both axles roll it by the same angle, each through its suspension (k_w + 2 k_arb per
    wheel in roll) in series with its tyres:
    A = F / ((k_w,1 + 2 k_arb,1) (C_1 + (t_1 / t_2)^2 C_2)), C_j = 1 / k_t,j + 1 / (k_w,j + 2 k_arb,j).
    """
    t1, t2 = car.track_m
    roll_rate = [
        axle.spring_wheel_rate_n_per_m + 2 * axle.arb_wheel_rate_n_per_m(t)
        for axle, t in zip(setup.axles, car.track_m, strict=True)
    ]
    compliance = [1 / axle.tyre_stiffness_n_per_m + 1 / k for axle, k in zip(setup.axles, roll_rate, strict=True)]
    a = twist_n / (roll_rate[0] * (compliance[0] + (t1 / t2) ** 2 * compliance[1]))
    return a * np.array([1.0, -1.0, -t1 / t2, t1 / t2])


def perch_twist_n(setup, offset_m: float) -> float:
    """A front-left perch offset is a jack of offset / MR in the corner's length at the wheel; only its
    antisymmetric half, offset / (2 MR), twists the car, with the wheel rate's force."""
    front = setup.front
    return front.spring_wheel_rate_n_per_m * offset_m / (2 * front.spring_motion_ratio)


@pytest.mark.parametrize("offset_m", [0.01, -0.015])
def test_a_perch_offset_moves_the_diagonal_static_loads_as_statics_says(baseline, offset_m):
    symmetric = dataclasses.replace(baseline, aero=None)
    wedged = with_sections(symmetric, front_left={"spring_perch_offset_m": offset_m})
    rig = Rig([symmetric, wedged])
    drive = constant_drive(1.0)
    level, wedge = rig.responses(drive, *rig.run(drive))
    expected = warp_load_change_n(symmetric, rig.car, perch_twist_n(symmetric, offset_m))
    assert np.abs(expected).max() > 100.0  # a centimetre of perch moves over a hundred N
    for row in (0, -1):  # settled from the start (the initial state is the static one), and still there
        change = wedge.tyre_load_n[row] - level.tyre_load_n[row]
        np.testing.assert_allclose(change, expected, rtol=2e-3)
    # the cross weight, (fr + rl) / total, falls as the fl-rr diagonal gains
    cross = wedge.tyre_load_n[-1, [1, 2]].sum() / wedge.tyre_load_n[-1].sum()
    level_cross = level.tyre_load_n[-1, [1, 2]].sum() / level.tyre_load_n[-1].sum()
    assert np.sign(level_cross - cross) == np.sign(offset_m)


def test_an_arb_preload_moves_the_diagonal_static_loads_as_statics_says(baseline):
    symmetric = dataclasses.replace(baseline, aero=None)
    preloaded = dataclasses.replace(symmetric, front=dataclasses.replace(symmetric.front, arb_preload_n=300.0))
    assert setup_from_dict(preloaded.to_dict()) == preloaded  # the sheet's front.arb_preload_n
    rig = Rig([symmetric, preloaded])
    drive = constant_drive(0.5)
    level, twisted = rig.responses(drive, *rig.run(drive))
    expected = warp_load_change_n(symmetric, rig.car, 300.0)
    np.testing.assert_allclose(twisted.tyre_load_n[-1] - level.tyre_load_n[-1], expected, rtol=2e-3)


def test_a_corner_section_changes_its_corner_only(baseline):
    stiff = [[-0.1, -20000.0], [0.0, 0.0], [0.1, 20000.0]]
    setup = with_sections(baseline, rear_right={"spring_force_n_vs_compression_m": stiff, "damper_motion_ratio": 0.9})
    forces = CarForces.build(rig_car := Rig([baseline]).car, setup)
    base = CarForces.build(rig_car, baseline)
    assert forces.springs[3].coil(0.05) == pytest.approx(10000.0)  # the corner's own 200 kN/m coil
    assert forces.dampers[3].motion_ratio == 0.9
    for i in range(3):
        assert forces.springs[i] == base.springs[i] and forces.dampers[i] == base.dampers[i]
    assert setup_from_dict(setup.to_dict()) == setup
    assert setup.to_dict()["rear_right"]["damper_motion_ratio"] == 0.9


def test_compiled_asymmetric_car_equals_the_python_reference(baseline):
    soft = [[-0.1, -9000.0], [0.0, 0.0], [0.1, 9000.0]]
    setup = with_sections(
        baseline,
        front_right={"spring_force_n_vs_compression_m": soft, "spring_perch_offset_m": 0.003},
        rear_left={"bump_stop_force_n_vs_travel_m": [[0.01, 0.0], [0.03, 4000.0]], "spring_motion_ratio": 0.7},
    )
    setup = dataclasses.replace(setup, rear=dataclasses.replace(setup.rear, arb_preload_n=-250.0))
    assert_compiled_is_the_reference_at_random_states(Rig([setup]), 5)


@pytest.mark.parametrize(
    ("sections", "message"),
    [
        ({"front_left": {"spring_rate": 1.0}}, "corners.toml: unknown key front_left.spring_rate"),
        ({"rear_left": {"spring_perch_offset_m": 0.05}}, "rear_left.spring_perch_offset_m: expected a value in [-0.02"),
        ({"rear_right": {"damper_force_n_vs_velocity_mps": [[-1.0, 10.0], [1.0, -10.0]]}}, "rear_right.damper_force"),
        ({"front_right": 3}, "corners.toml: front_right: expected a table of keys"),
    ],
)
def test_a_bad_corner_section_is_refused_naming_its_key(baseline, sections, message):
    with pytest.raises(SetupError) as err:
        with_sections(baseline, **sections)
    assert message in str(err.value)
