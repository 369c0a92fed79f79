"""Force elements and the car's generalised forces against hand-computed answers and against MuJoCo itself."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from replay.conventions import CORNERS
from replay.engine.forces import ONSET_WIDTH_M, AntiRollBar, CoilSpring, Damper, Tyre
from replay.engine.templates import mjcf_path
from replay.full_car.car import Car
from replay.full_car.forces import CarForces, wheel_kinematics
from replay.sheets.sheet import SetupError
from replay.sheets.tables import Table

G = 9.81
# Table 1 / mjcf/full_car/car.xml, typed in rather than read from the code under test
M_S = 547.24
M_U = np.array([29.4, 29.4, 33.7, 33.7])
A1, A2 = 1.836, 1.248
L = A1 + A2
TRACK = np.array([1.70, 1.58])
R_U = np.array([0.33, 0.35])
M_S_AXLE = M_S * np.array([A2, A1]) / L
M_U_AXLE = np.array([58.8, 67.4])


@pytest.fixture(scope="module")
def car() -> Car:
    return Car.default()


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(mjcf_path("full_car/car.xml")))


@pytest.fixture(scope="module")
def forces(car, baseline) -> CarForces:
    return CarForces.build(car, baseline)


# --- coil spring and stops -------------------------------------------------------------------------

K_COIL = 100_000.0  # N/m at the coil
MR = 0.8
PRELOAD = 2000.0  # N at the coil
NO_BUMP = Table("bump", [0.5, 0.6], [0.0, 1.0])
NO_REBOUND = Table("rebound", [-0.6, -0.5], [-1.0, 0.0])


def coil(*, bump=NO_BUMP, rebound=NO_REBOUND) -> CoilSpring:
    table = Table("coil", [-0.1, 0.0, 0.1], [-0.1 * K_COIL, 0.0, 0.1 * K_COIL])
    return CoilSpring(coil=table, motion_ratio=MR, preload_n=PRELOAD, bump_stop=bump, rebound_stop=rebound)


@pytest.mark.parametrize(
    "travel_m, force_n",
    [
        (0.0, 1600.0),  # MR P
        (0.01, 2240.0),  # 0.8 (2000 + 1e5 x 0.8 x 0.01)
        (-0.01, 960.0),
        (0.2, 0.8 * (2000.0 + 1e5 * 0.16)),  # beyond the table: linear, the rate continues
    ],
)
def test_coil_force_at_the_wheel(travel_m, force_n):
    assert coil().force_n(travel_m) == pytest.approx(force_n, rel=1e-12)


def test_coil_wheel_rate_is_hooke_with_mr_squared():
    s = np.linspace(-0.02, 0.02, 9)
    force = coil().force_n(s)
    np.testing.assert_allclose(force - MR * PRELOAD, K_COIL * MR**2 * s, rtol=1e-12, atol=1e-9)


def test_coil_goes_loose_in_droop_but_never_pulls():
    loose_below_m = -PRELOAD / (K_COIL * MR)  # -0.025 m
    spring = coil()
    assert spring.force_n(loose_below_m + 0.001) == pytest.approx(MR * (PRELOAD - K_COIL * MR * 0.024))
    assert spring.force_n(loose_below_m + 0.001) > 0
    # it comes loose over ONSET_WIDTH_M of travel, continuously, and is exactly zero below that
    assert 0 < spring.force_n(loose_below_m) < MR * K_COIL * MR * ONSET_WIDTH_M
    for s in (loose_below_m - 0.5 * ONSET_WIDTH_M - 1e-7, -0.03, -0.2):
        assert spring.force_n(s) == 0.0


def test_bump_stop_adds_nothing_below_its_gap_and_its_table_above():
    bump = Table("bump", [0.02, 0.03, 0.04], [0.0, 1000.0, 4000.0])  # extrapolates to negative below 0.02
    spring, bare = coil(bump=bump), coil()
    for s in (-0.02, 0.0, 0.01, 0.02 - 0.5 * ONSET_WIDTH_M - 1e-7):
        assert spring.force_n(s) == bare.force_n(s)
    # PCHIP knot slopes by hand: 0 at the gap ((2 h + h) 1e5 - h 3e5 = 0), 1.5e5 N/m at 0.03, 4e5 N/m at 0.04;
    # mid-segment the Hermite cubic is (y0 + y1) / 2 + h (d0 - d1) / 8
    for s, stop_n in ((0.025, 500.0 - 0.01 * 1.5e5 / 8), (0.03, 1000.0), (0.05, 4000.0 + 4e5 * 0.01)):
        assert spring.force_n(s) - bare.force_n(s) == pytest.approx(stop_n, rel=1e-12)


def test_rebound_stop_adds_nothing_above_its_limit_and_pulls_below():
    rebound = Table("rebound", [-0.05, -0.04], [-2000.0, 0.0])  # extrapolates to positive above -0.04
    spring, bare = coil(rebound=rebound), coil()
    for s in (0.05, 0.0, -0.02, -0.0399):
        assert spring.force_n(s) == bare.force_n(s)
    # the coil is loose below -0.025 m: all that is left is the stop, pulling the wheel up (body down)
    assert spring.force_n(-0.045) == pytest.approx(-1000.0, rel=1e-12)
    assert spring.force_n(-0.06) == pytest.approx(-4000.0, rel=1e-12)


# --- damper, ARB, tyre -----------------------------------------------------------------------------


def test_damper_force_is_mr_times_shaft_force():
    curve = Table("damper", [-1.0, 0.0, 0.5, 1.0], [-1500.0, 0.0, 500.0, 700.0])
    damper = Damper(curve, 1.3)
    # wheel 0.5 / 1.3 m/s -> shaft 0.5 m/s -> 500 N at the shaft -> 650 N at the wheel
    assert damper.force_n(None, 0.5 / 1.3) == pytest.approx(650.0, rel=1e-12)
    # shaft 1.5 m/s, past the table: 700 + 0.5 x the end slope, ((2 h + h) 400 - h 1000) / (2 h) = 100 N s/m
    assert damper.force_n(None, 1.5 / 1.3) == pytest.approx(1.3 * (700.0 + 0.5 * 100.0), rel=1e-12)
    # rebound: wheel -1 / 1.3 -> shaft -1 m/s -> -1500 N -> -1950 N
    assert damper.force_n(None, -1.0 / 1.3) == pytest.approx(-1950.0, rel=1e-12)
    assert damper.force_n(None, 0.0) == 0.0


def test_baseline_damper_sign_and_value(forces):
    # front, wheel 0.1 / 0.994 m/s in bump: shaft 0.1 m/s, the sheet's 400 N, x 0.994 at the wheel
    assert forces.dampers[0].force_n(None, 0.1 / 0.994) == pytest.approx(0.994 * 400.0, rel=1e-12)
    bump = np.array([f.force_n(None, 0.2) for f in forces.dampers])
    rebound = np.array([f.force_n(None, -0.2) for f in forces.dampers])
    assert np.all(bump > 0) and np.all(rebound < 0)
    assert np.all(-rebound > bump)  # rebound is the stiffer side


def test_anti_roll_bar():
    arb = AntiRollBar(25_000.0)
    assert arb.force_n(0.01 - (-0.01)) == pytest.approx(500.0)
    assert arb.force_n(-0.004) == pytest.approx(-100.0)
    assert arb.force_n(0.0) == 0.0


@pytest.mark.parametrize(
    "deflection_m, rate_mps, load_n",
    [
        # Hunt-Crossley by hand: (3000 + 294,737 d) (1 + 2000 d' / 3000)
        (0.0, 0.0, 3000.0),
        (0.001, 0.0, 3294.737),
        (0.001, 0.1, 3294.737 * (1 + 0.2 / 3)),
        (-0.005, -0.2, (3000.0 - 1473.685) * (1 - 0.4 / 3)),
        (-0.0103, 0.0, 0.0),  # 0.12 mm past unloading (over the 0.1 mm half-width of the touchdown): 0
        (-0.05, 0.0, 0.0),  # the wheel is in the air
        (0.0, -2.0, 0.0),  # lifting faster than the tread follows (1.5 m/s at 3000 N)
    ],
)
def test_tyre_load(deflection_m, rate_mps, load_n):
    tyre = Tyre(294_737.0, 2000.0, 3000.0)
    load = tyre.force_n(deflection_m, rate_mps)
    assert load == pytest.approx(max(load_n, 0.0), abs=1e-9)
    assert load >= 0.0


# --- kinematics ------------------------------------------------------------------------------------


def test_heights_at_zero_angles(car):
    q = np.array([0.012, 0.0, 0.0, 0.01, -0.02, 0.03, 0.0])
    height, _ = wheel_kinematics(q, car)
    np.testing.assert_allclose(height, 0.012 + q[3:], rtol=0, atol=1e-15)


def test_pitch_lowers_the_front_and_roll_raises_the_left(car):
    theta = phi = 0.02
    height, _ = wheel_kinematics(np.array([0, theta, 0, 0, 0, 0, 0.0]), car)
    np.testing.assert_allclose(height, [-A1 * math.sin(theta)] * 2 + [A2 * math.sin(theta)] * 2, rtol=1e-12)
    assert np.all(height[:2] < 0) and np.all(height[2:] > 0)
    height, _ = wheel_kinematics(np.array([0, 0, phi, 0, 0, 0, 0.0]), car)
    half = np.repeat(TRACK / 2, 2) * [1, -1, 1, -1]
    np.testing.assert_allclose(height, half * math.sin(phi), rtol=1e-12)
    assert height[0] > 0 and height[2] > 0 and height[1] < 0 and height[3] < 0


def random_states(n: int, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = np.zeros((n, 7))
    q[:, 0] = rng.uniform(-0.03, 0.03, n)
    q[:, 1:3] = rng.uniform(-0.05, 0.05, (n, 2))
    q[:, 3:] = rng.uniform(-0.04, 0.04, (n, 4))
    return q


def test_jacobian_is_the_derivative_of_height(car):
    q = random_states(5)
    _, jac = wheel_kinematics(q, car)
    eps = 1e-6
    numeric = np.empty_like(jac)
    for j in range(7):
        step = np.zeros(7)
        step[j] = eps
        numeric[..., j] = (wheel_kinematics(q + step, car)[0] - wheel_kinematics(q - step, car)[0]) / (2 * eps)
    np.testing.assert_allclose(jac, numeric, rtol=0, atol=1e-9)
    assert jac.shape == (5, 4, 7)


def test_kinematics_match_mujoco(car, model):
    """Heights and Jacobian against MuJoCo's own forward kinematics of car.xml at random states."""
    data = mujoco.MjData(model)
    jacp = np.zeros((3, model.nv))
    design_z = model.body("chassis").pos[2]
    for q in random_states(4, seed=3):
        height, jac = wheel_kinematics(q, car)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for i, corner in enumerate(CORNERS):
            body = model.body(f"{corner}_wheel").id
            assert height[i] == pytest.approx(data.xpos[body, 2] - design_z, abs=1e-12)
            mujoco.mj_jacBody(model, data, jacp, None, body)
            np.testing.assert_allclose(jac[i], jacp[2], atol=1e-12)


# --- the car's forces --------------------------------------------------------------------------------


def test_static_loads_by_hand(car, model):
    front, rear = M_S * A2 / L / 2 * G, M_S * A1 / L / 2 * G
    np.testing.assert_allclose(car.static_spring_load_n, [front, front, rear, rear], rtol=1e-12)
    np.testing.assert_allclose(car.static_tyre_load_n, car.static_spring_load_n + M_U * G, rtol=1e-12)
    mjcf_mass_kg = float(model.body_mass.sum())
    assert mjcf_mass_kg == pytest.approx(673.44, rel=1e-12)
    assert car.static_tyre_load_n.sum() == pytest.approx(mjcf_mass_kg * G, rel=1e-12)


def test_preloads_carry_the_static_spring_loads(forces, car):
    zero = np.zeros(4)
    np.testing.assert_allclose(forces.suspension_force_n(zero, zero), car.static_spring_load_n, rtol=1e-12)
    _, tyre_load = forces.generalised_force(np.zeros(7), np.zeros(7), zero, zero, 0.0, 0.0)
    np.testing.assert_allclose(tyre_load, car.static_tyre_load_n, rtol=1e-12)


def test_design_position_balances_gravity(forces, model):
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    zero = np.zeros(4)
    qfrc, _ = forces.generalised_force(np.zeros(7), np.zeros(7), zero, zero, 0.0, 0.0)
    scale = np.abs(data.qfrc_bias).max()
    np.testing.assert_allclose(qfrc, data.qfrc_bias, rtol=1e-9, atol=1e-9 * scale)
    assert qfrc[0] == pytest.approx(673.44 * G, rel=1e-12)


def test_roll_travel_through_springs_and_bar(forces, car, baseline):
    k_w = 127_650.0 * 0.8**2
    k_arb = baseline.front.roll_stiffness_nm_per_rad / 1.70**2 - k_w / 2
    travel = np.array([0.01, -0.01, 0.0, 0.0])
    force = forces.suspension_force_n(travel, np.zeros(4))
    static = car.static_spring_load_n
    expected_change = k_w * 0.01 + k_arb * 0.02
    np.testing.assert_allclose(force - static, [expected_change, -expected_change, 0.0, 0.0], atol=1e-8)
    np.testing.assert_allclose([a.wheel_rate_n_per_m for a in forces.arbs][0], k_arb, rtol=1e-12)


def test_road_input_loads_the_tyre(forces, car):
    road = np.array([0.001, 0.0, 0.0, 0.0])
    road_rate = np.array([0.0, 0.0, 0.0, 0.05])
    qfrc, tyre_load = forces.generalised_force(np.zeros(7), np.zeros(7), road, road_rate, 0.0, 0.0)
    change = tyre_load - car.static_tyre_load_n
    np.testing.assert_allclose(change, [294.737, 0.0, 0.0, 100.0], atol=1e-9)
    # the tyre pushes its wheel only (the body feels it through the spring, not directly)
    zero = np.zeros(4)
    qfrc0, _ = forces.generalised_force(np.zeros(7), np.zeros(7), zero, zero, 0.0, 0.0)
    np.testing.assert_allclose((qfrc - qfrc0)[3:], change, atol=1e-9)


def test_lifted_wheel_has_zero_load(forces):
    road = np.array([-0.1, 0.0, 0.0, 0.0])
    _, tyre_load = forces.generalised_force(np.zeros(7), np.zeros(7), road, np.zeros(4), 0.0, 0.0)
    assert tyre_load[0] == 0.0
    assert np.all(tyre_load[1:] > 0)


def test_build_rejects_infeasible_setup(car, baseline):
    soft = dataclasses.replace(baseline.front, roll_stiffness_nm_per_rad=baseline.front.roll_stiffness_nm_per_rad / 4)
    with pytest.raises(SetupError, match="front.roll_stiffness_nm_per_deg.*negative rate"):
        CarForces.build(car, dataclasses.replace(baseline, front=soft))


# --- load transfer ---------------------------------------------------------------------------------

ROLL_CENTRE = np.array([0.02, 0.05])


def test_lateral_link_and_unsprung_transfer_by_hand(forces):
    ay = 6.0
    lateral, longitudinal = forces.link_and_unsprung_transfer_n(0.0, ay, ROLL_CENTRE)
    front = ay / 1.70 * (547.24 * 1.248 / 3.084 * 0.02 + 2 * 29.4 * 0.33)
    rear = ay / 1.58 * (547.24 * 1.836 / 3.084 * 0.05 + 2 * 33.7 * 0.35)
    np.testing.assert_allclose(lateral, [front, rear], rtol=1e-12)
    assert longitudinal == 0.0
    wheel = forces.wheel_load_transfer_n(0.0, ay, ROLL_CENTRE)
    np.testing.assert_allclose(wheel, [-front, front, -rear, rear], rtol=1e-12)
    assert wheel[1] > 0 and wheel[3] > 0  # a left turn loads the right wheels
    assert wheel.sum() == pytest.approx(0.0, abs=1e-9)


def test_longitudinal_link_and_unsprung_transfer_by_hand(forces):
    ax = 4.0
    lateral, longitudinal = forces.link_and_unsprung_transfer_n(ax, 0.0, ROLL_CENTRE)
    expected = ax * (547.24 * 0.15 + 58.8 * 0.33 + 67.4 * 0.35) / 3.084
    assert longitudinal == pytest.approx(expected, rel=1e-12)
    np.testing.assert_array_equal(lateral, [0.0, 0.0])
    wheel = forces.wheel_load_transfer_n(ax, 0.0, ROLL_CENTRE)
    np.testing.assert_allclose(wheel, np.array([-1, -1, 1, 1]) * expected / 2, rtol=1e-12)
    assert wheel.sum() == pytest.approx(0.0, abs=1e-9)


def test_wheel_transfers_sum_to_zero_batched(forces):
    rng = np.random.default_rng(11)
    ax, ay = rng.uniform(-30, 30, 6), rng.uniform(-30, 30, 6)
    roll_centre = rng.uniform(-0.02, 0.07, (6, 2))
    wheel = forces.wheel_load_transfer_n(ax, ay, roll_centre)
    assert wheel.shape == (6, 4)
    np.testing.assert_allclose(wheel.sum(axis=-1), 0.0, atol=1e-9)
    lateral, _ = forces.link_and_unsprung_transfer_n(ax, ay, roll_centre)
    np.testing.assert_allclose(lateral[:, 0], ay / 1.70 * (M_S_AXLE[0] * roll_centre[:, 0] + 58.8 * 0.33), rtol=1e-12)


def test_steady_state_transfer(forces, baseline):
    ax, ay, h = 3.0, 6.0, 0.30
    q = np.array([axle.roll_centre(0.0) for axle in baseline.axles])
    np.testing.assert_allclose(q, [0.0105, 0.045])
    lateral, longitudinal = forces.steady_state_transfer_n(ax, ay, q)
    # overturning moment: all lateral transfer times its track is the whole car's a_y-moment
    assert lateral @ TRACK == pytest.approx(ay * (M_S * h + M_U_AXLE @ R_U), rel=1e-12)
    # the elastic part (total - links - unsprung) splits in the ratio of k_phi, and is m_s a_y (h - q_b)
    link, _ = forces.link_and_unsprung_transfer_n(ax, ay, q)
    elastic_moment = (lateral - link) * TRACK
    q_b = 0.0105 + (0.045 - 0.0105) * A1 / L
    assert elastic_moment.sum() == pytest.approx(M_S * ay * (h - q_b), rel=1e-12)
    np.testing.assert_allclose(elastic_moment / elastic_moment.sum(), np.array([3297.5, 2270.5]) / 5568.0, rtol=1e-12)
    # longitudinal: links m_s b, springs m_s (h - b), unsprung at their own heights: m_s h + sum m_u r
    assert longitudinal == pytest.approx(ax * (M_S * h + M_U_AXLE @ R_U) / L, rel=1e-12)


def test_design_roll_axis_height(forces):
    assert forces.design_roll_axis_height_m == pytest.approx(0.0105 + (0.045 - 0.0105) * A1 / L, rel=1e-12)
