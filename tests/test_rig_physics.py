"""The rig against known answers: static loads, roll stiffness, steady load transfer, signs, posts, a settled start.

The step's accuracy is tests/test_convergence.py's."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from conftest import constant_drive, with_axles

from replay.conventions import GRAVITY_MPS2
from replay.full_car.rig import Rig
from replay.full_car.setup import load_setup
from replay.road.drive import Drive
from replay.road.track import default_lap

G = GRAVITY_MPS2


def settle(rig: Rig, drive: Drive, control=None, car_qpos=None):
    control = rig.controls(drive) if control is None else control
    qpos, qvel = rig.rollout(control, rig.initial_state(drive, car_qpos=car_qpos))
    return rig.responses(drive, qpos, qvel)[0]


def suspension_roll_rad(response, car):
    """(n, 2) front and rear suspension roll from the travels: the left extends when phi > 0."""
    s = response.travel_m
    return np.column_stack([(s[:, 1] - s[:, 0]) / car.track_m[0], (s[:, 3] - s[:, 2]) / car.track_m[1]])


def relative_rms(a, b):
    """RMS of a - b over the RMS of b's fluctuation."""
    return np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean((b - b.mean(axis=0)) ** 2))


def test_settles_at_design_ride_height_with_the_weight_distribution(baseline):
    rig = Rig([baseline])
    response = settle(rig, constant_drive(4.0), car_qpos=[0.01, 0.004, -0.003, 0.0, 0.0, 0.0, 0.0])
    final = np.concatenate(
        [[response.heave_m[-1], response.pitch_rad[-1], response.roll_rad[-1]], response.travel_m[-1]]
    )
    np.testing.assert_allclose(final, 0.0, atol=1e-5)

    # weight distribution from MuJoCo's own mass properties: car mass and COM of the chassis subtree
    model = rig.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    chassis = model.body("car0/chassis").id
    mass_kg = model.body_subtreemass[chassis]
    x_com = data.subtree_com[chassis, 0]
    x_front = data.xpos[model.body("car0/fl_wheel").id, 0]
    x_rear = data.xpos[model.body("car0/rl_wheel").id, 0]
    front_axle_n = mass_kg * G * (x_com - x_rear) / (x_front - x_rear)
    expected = np.array([front_axle_n / 2] * 2 + [(mass_kg * G - front_axle_n) / 2] * 2)
    np.testing.assert_allclose(response.tyre_load_n[-1], expected, rtol=0.005)
    assert front_axle_n / (mass_kg * G) == pytest.approx(0.4047 * 547.24 / 673.44 + 58.8 / 673.44, rel=1e-3)


RIGID_TYRES = {"tyre_stiffness_n_per_m": 1e8, "tyre_damping_ns_per_m": 2e4}
"""Tyres stiff enough that the body rolls on the springs alone (run at 0.1 ms)."""


def pure_roll_moment(rig: Rig, drive: Drive, moment_nm: float):
    control = rig.controls(drive)
    track_rear_m = rig.car.track_m[1]
    control[:, rig.aero_columns[0]] = [0.0, moment_nm / track_rear_m, -moment_nm / track_rear_m]
    return control


def test_roll_stiffness_from_a_pure_roll_moment(baseline):
    moment_nm = 2000.0
    k_phi = np.array([a.roll_stiffness_nm_per_rad for a in baseline.axles])
    # rigid tyres (and a step small enough for them): suspension roll is the body roll, M / (k1 + k2)
    rig = Rig([with_axles(baseline, **RIGID_TYRES)], timestep_s=1e-4)
    drive = constant_drive(2.0, dt_s=1e-4)
    phi = suspension_roll_rad(settle(rig, drive, pure_roll_moment(rig, drive, moment_nm)), rig.car)[-1]
    np.testing.assert_allclose(phi, moment_nm / k_phi.sum(), rtol=0.01)

    # real tyres in series: the axles roll by different amounts, their moments still add up to M
    rig = Rig([baseline])
    drive = constant_drive(3.0)
    response = settle(rig, drive, pure_roll_moment(rig, drive, moment_nm))
    phi = suspension_roll_rad(response, rig.car)[-1]
    assert k_phi @ phi == pytest.approx(moment_nm, rel=0.01)
    assert response.roll_rad[-1] > phi.max()  # the tyres add their own roll


def steady(response, seconds=0.5):
    """Mean over the last ``seconds`` of a settled response."""
    n = int(seconds / (response.time_s[1] - response.time_s[0]))
    return lambda values: np.mean(values[-n:], axis=0)


def test_steady_lateral_acceleration_matches_the_load_transfer_formulas(baseline):
    ay = 1.5 * G
    rig = Rig([baseline])
    response = settle(rig, constant_drive(4.0, ay_mps2=ay))
    car, mean = rig.car, steady(response)
    assert mean(response.roll_rad) > 0  # left turn: the body rolls to the right, left side up

    forces = rig.forces[0]
    roll_centre = forces.roll_centre_height_m(mean(response.travel_m))
    q_b = roll_centre[0] + (roll_centre[1] - roll_centre[0]) * car.a1_m / car.wheelbase_m
    k_phi = np.array([a.roll_stiffness_nm_per_rad for a in baseline.axles])
    elastic_moment = car.sprung_mass_kg * ay * (baseline.cog_height_m - q_b)
    assert k_phi @ mean(suspension_roll_rad(response, car)) == pytest.approx(elastic_moment, rel=0.02)

    measured = mean(response.lateral_transfer_n)
    assert np.all(measured > 0)  # load moves onto the outside (right) wheels
    overturning_nm = car.track_m @ measured
    expected_nm = ay * (
        car.sprung_mass_kg * baseline.cog_height_m + car.axle_unsprung_mass_kg @ car.unsprung_cog_height_m
    )
    assert overturning_nm == pytest.approx(expected_nm, rel=0.02)

    # the front/rear split of the formula assumes the body rolls on its springs only: rigid tyres
    rigid_rig = Rig([with_axles(baseline, **RIGID_TYRES)], timestep_s=1e-4)
    rigid = settle(rigid_rig, constant_drive(3.0, dt_s=1e-4, ay_mps2=ay))
    mean = steady(rigid)
    np.testing.assert_allclose(mean(rigid.lateral_transfer_n), mean(rigid.lateral_transfer_steady_n), rtol=0.02)
    phi = mean(suspension_roll_rad(rigid, car))
    roll_centre = rigid_rig.forces[0].roll_centre_height_m(mean(rigid.travel_m))
    q_b = roll_centre[0] + (roll_centre[1] - roll_centre[0]) * car.a1_m / car.wheelbase_m
    np.testing.assert_allclose(phi, car.sprung_mass_kg * ay * (baseline.cog_height_m - q_b) / k_phi.sum(), rtol=0.02)


def test_braking_pitches_nose_down_and_moves_load_forward(baseline):
    ax = -1.5 * G
    rig = Rig([baseline])
    response = settle(rig, constant_drive(4.0, ax_mps2=ax))
    car, mean = rig.car, steady(response)
    assert mean(response.pitch_rad) > 0
    assert mean(response.travel_m[:, 0]) > 0 > mean(response.travel_m[:, 2])  # front in bump, rear in droop
    expected_n = ax * (
        car.sprung_mass_kg * baseline.cog_height_m + car.axle_unsprung_mass_kg @ car.unsprung_cog_height_m
    )
    assert mean(response.longitudinal_transfer_n) == pytest.approx(expected_n / car.wheelbase_m, rel=0.02)
    assert mean(response.longitudinal_transfer_steady_n) == pytest.approx(expected_n / car.wheelbase_m, rel=1e-9)


@pytest.fixture(scope="module")
def lap_start():
    """The first 6 s of the default lap: a straight, braking into T1 and its kerb."""
    return Rig([load_setup()]).prepare(default_lap(), duration_s=6.0)


CHANNELS = ("heave_m", "pitch_rad", "roll_rad", "travel_m", "tyre_load_n")


POST_TOLERANCE = {"tyre_load_n": 0.015}
"""The post servos (kp 3e6 N/m on 50 kg: 245 rad/s, omega h = 0.74 at the 3 ms step) track the road within 0.0004 /
0.008 / 0.04 % of its RMS at 1 / 2 / 3 ms, which the 295 kN/m tyre turns into 0.62 / 0.80 / 1.02 % of the tyre
load's fluctuation (measured on this lap_start)."""


def test_posts_track_the_road_and_match_an_ideal_road_input(baseline, lap_start):
    rig = Rig([baseline])
    on_posts = rig.responses(lap_start, *rig.run(lap_start))[0]
    assert relative_rms(on_posts.post_m, on_posts.road_m) < 0.01
    ideal_rig = Rig([baseline], tyre_on_road_input=True)
    ideal = ideal_rig.responses(lap_start, *ideal_rig.run(lap_start))[0]
    for name in CHANNELS:
        error = relative_rms(getattr(on_posts, name), getattr(ideal, name))
        assert error < POST_TOLERANCE.get(name, 0.01), f"{name}: {100 * error:.2f} % RMS off the response on the road"


def kerb_drive(wheelbase_m, *, height_m=0.06, speed_mps=40.0, length_m=2.0, ramp_m=0.3, duration_s=1.5):
    """A trapezoidal kerb under the left wheels at ``speed_mps``, hit 0.5 s in."""
    drive = constant_drive(duration_s, speed_mps=speed_mps)
    x_m = speed_mps * (drive.time_s - 0.5)
    profile = lambda x: height_m * np.clip(np.minimum(x, length_m - x) / ramp_m, 0.0, 1.0)  # noqa: E731
    road = np.zeros((drive.time_s.size, 4))
    road[:, 0] = profile(x_m)
    road[:, 2] = profile(x_m - wheelbase_m)
    return dataclasses.replace(drive, road_m=road)


def test_a_60_mm_kerb_at_speed_lifts_a_wheel_without_breaking_anything(baseline):
    rig = Rig([baseline])
    drive = kerb_drive(rig.car.wheelbase_m)
    response = rig.responses(drive, *rig.run(drive))[0]
    for name, values in response.channels().items():
        assert np.all(np.isfinite(values)), name
    assert response.tyre_load_n.min() >= 0.0
    airborne = response.tyre_load_n[:, 0] == 0.0
    assert airborne.any(), "the front-left wheel never left the kerb"
    # it lands again: the wheel is back on the road by the end
    assert response.tyre_load_n[-1, 0] > 0.5 * rig.car.static_tyre_load_n[0]


def test_the_car_starts_at_rest_in_its_steady_state(baseline):
    """Cornering, braking and downforce from t = 0 on: the settled start leaves nothing to ring down (from design
    position the car would pitch, roll and heave onto its springs: a step at t = 0)."""
    rig = Rig([baseline])
    drive = constant_drive(1.0, ax_mps2=-20.0, ay_mps2=15.0, speed_mps=50.0)
    response = settle(rig, drive)
    for name in ("heave_m", "pitch_rad", "roll_rad"):
        values = getattr(response, name)
        assert abs(values[0]) > 1e-4, f"{name}: the loads should move the body off design"
        assert np.ptp(values) < 1e-6 * max(abs(values[0]), 1e-3), name
    np.testing.assert_allclose(
        response.tyre_load_n, np.broadcast_to(response.tyre_load_n[0], (drive.time_s.size, 4)), rtol=1e-6
    )
    from_design = settle(rig, drive, car_qpos=np.zeros(7))
    assert np.ptp(from_design.pitch_rad) > 100 * np.ptp(response.pitch_rad)


def test_downforce_from_speed_loads_the_axles_by_the_aero_balance(baseline):
    speed_mps = 60.0
    rig = Rig([baseline])
    response = settle(rig, constant_drive(3.0, speed_mps=speed_mps))
    mean = steady(response)
    downforce_n = 0.5 * 1.2 * 1.5 * speed_mps**2  # baseline.toml: rho = 1.2, Cl A = 1.5 m^2, 40 % front
    gained = mean(response.tyre_load_n) - rig.car.static_tyre_load_n
    assert gained.sum() == pytest.approx(downforce_n, rel=0.005)
    assert gained[:2].sum() / gained.sum() == pytest.approx(0.40, abs=0.005)
    assert mean(response.heave_m) < 0  # the body sinks onto its springs
