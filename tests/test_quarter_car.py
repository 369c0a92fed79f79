"""The quarter car: its sheet, its forces, and its simulated frequency response against the closed form."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from replay.conventions import GRAVITY_MPS2
from replay.engine import callback
from replay.engine.runner import rollout_rigs
from replay.quarter_car.car import QuarterCar
from replay.quarter_car.frf import frequency_response
from replay.quarter_car.linear import LinearQuarterCar, resonances
from replay.quarter_car.rig import QuarterCarRig
from replay.quarter_car.setup import load_quarter_car_setup, quarter_car_setup_from_dict
from replay.road.inputs import road_drive, sine_drive
from replay.sheets.sheet import SetupError

INERTER_KG = 20.0
"""About 2/3 of the unsprung mass: enough to move the wheel-hop mode well down."""


@pytest.fixture(scope="module")
def sheet():
    return load_quarter_car_setup()


def test_baseline_sheet_is_the_papers_quarter_car(sheet):
    car = QuarterCar.default()
    linear = LinearQuarterCar.from_setup(car, sheet)
    assert linear.stiffness_n_per_m == pytest.approx(210_412.92)
    assert linear.damping_ns_per_m == pytest.approx(3503.0)
    assert linear.inerter_kg == 0.0
    # the IndyCar's front-left corner: half the front axle's share of the sprung mass, and its wheel
    assert car.sprung_mass_kg == pytest.approx(547.24 * 1.248 / 3.084 / 2, rel=1e-6)
    assert car.unsprung_mass_kg == pytest.approx(29.4)
    assert linear.tyre_stiffness_n_per_m == pytest.approx(294_737.0)


def test_sheet_round_trips_and_rejects_bad_values(sheet, tmp_path):
    path = tmp_path / "qc.toml"
    dataclasses.replace(sheet, inerter_kg=12.5).write(path)
    assert load_quarter_car_setup(path).inerter_kg == 12.5
    data = sheet.to_dict()
    data["inerter_kg"] = -1.0
    with pytest.raises(SetupError, match=r"qc-bad: inerter_kg: expected a value in \[0, 1000\] kg, got -1"):
        quarter_car_setup_from_dict(data, source="qc-bad")
    data = sheet.to_dict()
    del data["corner"]["tyre_stiffness_n_per_m"]
    with pytest.raises(SetupError, match="missing key corner.tyre_stiffness_n_per_m"):
        quarter_car_setup_from_dict(data, source="qc-bad")
    data = sheet.to_dict()
    data["corner"]["roll_stiffness_nm_per_deg"] = 1000.0  # an axle's key: a quarter car has no roll
    with pytest.raises(SetupError, match="unknown key corner.roll_stiffness_nm_per_deg"):
        quarter_car_setup_from_dict(data, source="qc-bad")


def test_closed_form_against_a_direct_solve_of_the_equations_of_motion(sheet):
    """Cramer's rule against numpy solving eq. 1-2 written in absolute body and wheel displacements."""
    linear = LinearQuarterCar.from_setup(QuarterCar.default(), dataclasses.replace(sheet, inerter_kg=INERTER_KG))
    m_s, m_u, k, c, b = 110.7256, 29.4, 210_412.92, 3503.0, INERTER_KG
    p, c_t = 294_737.0, 2000.0
    for f in (0.3, 4.0, 17.0, 45.0):
        s = 2j * np.pi * f
        link = k + c * s + b * s**2
        dynamic = np.array([[m_s * s**2 + link, -link], [-link, m_u * s**2 + link + p + c_t * s]])
        body, wheel = np.linalg.solve(dynamic, np.array([0.0, p + c_t * s]))
        gains = linear.transfer(f)
        assert gains["body_m"] == pytest.approx(body, rel=1e-12)
        assert gains["travel_m"] == pytest.approx(wheel - body, rel=1e-12)
        assert gains["tyre_deflection_m"] == pytest.approx(1 - wheel, rel=1e-12)


def test_modes_match_the_uncoupled_estimates(sheet):
    """Body mode near sqrt(k p / (k + p) / m_s), wheel hop near sqrt((k + p) / m_u): the textbook estimates
    (coupling moves them a few per cent); an inerter lowers the wheel hop as sqrt(m_u / (m_u + b))."""
    car = QuarterCar.default()
    (body_hz, _), (hop_hz, _) = LinearQuarterCar.from_setup(car, sheet).modes()
    k, p = 210_412.92, 294_737.0
    assert body_hz == pytest.approx(np.sqrt(k * p / (k + p) / car.sprung_mass_kg) / (2 * np.pi), rel=0.05)
    assert hop_hz == pytest.approx(np.sqrt((k + p) / car.unsprung_mass_kg) / (2 * np.pi), rel=0.05)
    (_, _), (hop_inerter_hz, _) = LinearQuarterCar.from_setup(car, dataclasses.replace(sheet, inerter_kg=20.0)).modes()
    assert hop_inerter_hz < hop_hz * 0.85
    [(peak_hz, peak_gain)] = resonances(LinearQuarterCar.from_setup(car, sheet), "travel_m")
    assert peak_hz == pytest.approx(body_hz, rel=0.06) and peak_gain > 1


def test_rests_at_design_with_the_static_loads(sheet):
    rig = QuarterCarRig([sheet], visuals=False)
    drive = rig.prepare(road_drive("flat", np.arange(2001) * 1e-3, np.zeros(2001)))
    qpos, qvel = rig.run(drive)
    response = rig.response(drive, qpos, qvel, 0)
    np.testing.assert_allclose(response.travel_m, 0.0, atol=1e-9)
    np.testing.assert_allclose(response.body_m, 0.0, atol=1e-9)
    np.testing.assert_allclose(response.tyre_load_n, (110.7256 + 29.4) * GRAVITY_MPS2, rtol=1e-9)


@pytest.mark.parametrize("inerter_kg", [0.0, INERTER_KG])
def test_frequency_response_matches_the_closed_form_within_1_percent(sheet, inerter_kg):
    setup = dataclasses.replace(sheet, inerter_kg=inerter_kg)
    freq_hz = np.array([0.5, 1.0, 2.0, 4.0, 5.3, 7.0, 10.0, 14.0, 17.0, 21.0, 25.0, 30.0])
    simulated = frequency_response(setup, freq_hz)
    closed = LinearQuarterCar.from_setup(QuarterCar.default(), setup).transfer(freq_hz)
    for name in ("travel_m", "tyre_deflection_m", "body_m"):
        np.testing.assert_allclose(np.abs(simulated[name]), np.abs(closed[name]), rtol=0.01, err_msg=name)
        np.testing.assert_allclose(np.angle(simulated[name] / closed[name]), 0.0, atol=0.01, err_msg=name)


def test_the_inerter_changes_the_response_the_test_above_could_see(sheet):
    freq_hz = np.array([10.0, 17.0, 25.0])
    car = QuarterCar.default()
    without = LinearQuarterCar.from_setup(car, sheet).transfer(freq_hz)["tyre_deflection_m"]
    with_b = LinearQuarterCar.from_setup(car, dataclasses.replace(sheet, inerter_kg=INERTER_KG)).transfer(freq_hz)
    assert np.max(np.abs(np.abs(with_b["tyre_deflection_m"]) / np.abs(without) - 1)) > 0.1


def test_compiled_callback_matches_the_python_reference(sheet):
    hunt_crossley = dataclasses.replace(sheet.corner, tyre_model="hunt_crossley")
    setups = [sheet, dataclasses.replace(sheet, inerter_kg=INERTER_KG, corner=hunt_crossley)]
    rig = QuarterCarRig(setups, visuals=False)
    drive = rig.prepare(sine_drive(7.0, 0.01, 0.4))
    control, state = rig.controls(drive), rig.initial_state(drive)
    compiled = rig.rollout(control, state)
    [(q_python, v_python, _)] = rollout_rigs([rig], [control], [state], compiled=False, hold_diverged=False)
    np.testing.assert_allclose(compiled[0], q_python, rtol=0, atol=1e-12)
    np.testing.assert_allclose(compiled[1], v_python, rtol=0, atol=1e-9)
    assert np.ptp(compiled[0][:, rig.car_qadr[0, 1]]) > 1e-3  # it moved


def test_wheel_leaves_the_road_and_lands(sheet):
    """A 0.1 m sine at 12 Hz throws the wheel off the road: the tyre never pulls, the car stays sane."""
    rig = QuarterCarRig([sheet], visuals=False)
    drive = rig.prepare(sine_drive(12.0, 0.02, 2.0))
    qpos, qvel = rig.run(drive)
    response = rig.response(drive, qpos, qvel, 0)
    assert response.tyre_load_n.min() == 0.0
    assert np.mean(response.tyre_load_n == 0.0) > 0.05
    assert np.all(np.abs(response.travel_m) < 0.12)


def test_the_compiled_callback_leaves_other_models_alone():
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint type='slide'/><geom size='.1'/></body></worldbody></mujoco>"
    )
    data = mujoco.MjData(model)
    with callback.installed(QuarterCarRig.compiled_callback()[0]):
        mujoco.mj_step(model, data)
    assert data.qfrc_passive[0] == 0.0


def test_a_diverging_quarter_car_is_held_and_its_neighbours_are_untouched(sheet):
    """The rig machinery's divergence handling serves the quarter car too: a tyre of 1e12 N/m is unstable at
    1 ms RK4, so that car is held still and recorded, and the other comes out bit for bit as alone."""
    stiff = dataclasses.replace(sheet, corner=dataclasses.replace(sheet.corner, tyre_stiffness_n_per_m=1e12))
    rig = QuarterCarRig([sheet, stiff], visuals=False)
    drive = rig.prepare(sine_drive(3.0, 0.01, 1.0))
    [(qpos, _, diverged)] = rollout_rigs([rig], [rig.controls(drive)], [rig.initial_state(drive)])
    assert list(diverged) == [1] and diverged[1].reason and diverged[1].time_s < 1.0
    alone = QuarterCarRig([sheet], visuals=False)
    q_alone, _ = alone.run(drive)
    np.testing.assert_array_equal(qpos[:, rig.qadr[0]], q_alone[:, alone.qadr[0]])
    assert np.all(qpos[-10:, rig.car_qadr[1]] == 0.0)  # held at design position


@pytest.mark.parametrize(("damping_ns_per_m", "inerter_kg"), [(3503.0, 0.0), (5254.5, 0.0), (5254.5, INERTER_KG)])
def test_modes_satisfy_the_characteristic_polynomial(sheet, damping_ns_per_m, inerter_kg):
    """Whatever the damping (the wheel hop is overdamped from about 4900 N s/m): the product of the modes'
    omega_n^2 is det K / det M, and the sum of 2 zeta omega_n is trace(M^-1 C), of eq. 1-2 in absolute coordinates."""
    linear = dataclasses.replace(
        LinearQuarterCar.from_setup(QuarterCar.default(), sheet),
        damping_ns_per_m=damping_ns_per_m,
        inerter_kg=inerter_kg,
    )
    m_s, m_u, k, p = 110.7256, 29.4, 210_412.92, 294_737.0
    c, c_t, b = damping_ns_per_m, 2000.0, inerter_kg
    mass = np.array([[m_s + b, -b], [-b, m_u + b]])
    omega = np.array([2 * np.pi * f for f, _ in linear.modes()])
    zeta = np.array([z for _, z in linear.modes()])
    assert np.prod(omega**2) == pytest.approx(np.linalg.det(np.array([[k, -k], [-k, k + p]])) / np.linalg.det(mass))
    damping = np.array([[c, -c], [-c, c + c_t]])
    assert np.sum(2 * zeta * omega) == pytest.approx(np.trace(np.linalg.inv(mass) @ damping))
    assert (zeta[1] > 1) == (damping_ns_per_m > 5000 and inerter_kg == 0)
