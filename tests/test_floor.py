"""The floor: ride heights that place it (the COG follows), the skid that carries it where it meets the road, and
the strikes a run reports (docs/physics.md section 13)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import at_ride_heights
from scipy.integrate import solve_ivp

from replay.engine.forces import ONSET_WIDTH_M, SkidPlank
from replay.engine.platform import floor_strikes
from replay.fit.credibility import not_credible
from replay.full_car.car import Car
from replay.full_car.forces import CarForces
from replay.full_car.setup import SetupError, setup_from_dict

CAR = Car.default()
PLANK = SkidPlank()


# -- the COG follows the floor ----------------------------------------------------------------------------


def test_raising_both_axles_raises_the_cog_as_much(baseline):
    raised = at_ride_heights(baseline, 0.030 + 0.010, 0.045 + 0.010)
    assert raised.cog_height_m == pytest.approx(baseline.cog_height_m + 0.010, abs=1e-12)
    np.testing.assert_allclose(raised.floor_below_cog_m(CAR), CAR.floor_below_cog_m, atol=1e-12)  # no rake change


def test_raising_the_front_alone_raises_the_cog_by_the_rear_axles_share(baseline):
    """A 10 mm front pushrod change lifts the body about the rear contact line: at the COG, a2 / l of it."""
    raised = at_ride_heights(baseline, 0.040, 0.045)
    share = CAR.a2_m / (CAR.a1_m + CAR.a2_m)
    assert raised.cog_height_m == pytest.approx(baseline.cog_height_m + 0.010 * share, abs=1e-12)
    # the body tilts nose up: the floor's front point is now nearer the COG, the rear further below it
    below = raised.floor_below_cog_m(CAR)
    assert below[0] == pytest.approx(CAR.floor_below_cog_m[0] - 0.010 * (1 - share), abs=1e-12)
    assert below[1] == pytest.approx(CAR.floor_below_cog_m[1] + 0.010 * share, abs=1e-12)


def test_a_sheet_of_ride_heights_round_trips(baseline):
    raised = at_ride_heights(baseline, 0.020, 0.060)
    again = setup_from_dict(raised.to_dict(), source="again")
    assert again == raised
    assert "cog_height_m" not in raised.to_dict()


@pytest.mark.parametrize(
    "change, match",
    [
        ({"front": 0.02}, r"missing key rear\.static_ride_height_m"),
        ({"front": 0.02, "rear": 0.04, "cog": 0.3}, r"cog_height_m: not with front\.static_ride_height_m"),
        ({"front": 0.0, "rear": 0.04}, r"front\.static_ride_height_m: expected a value in \(0, 0\.3\] m, got 0"),
    ],
)
def test_ride_heights_that_no_car_runs_are_refused_naming_the_key(baseline, change, match):
    sheet = baseline.to_dict()
    del sheet["cog_height_m"]
    for axle in ("front", "rear"):
        if axle in change:
            sheet[axle]["static_ride_height_m"] = change[axle]
    if "cog" in change:
        sheet["cog_height_m"] = change["cog"]
    with pytest.raises(SetupError, match=match):
        setup_from_dict(sheet, source="sheet.toml")


def test_a_rake_that_tips_the_floor_over_the_cog_is_refused(baseline):
    """On a car whose floor lies 20 mm under its COG, 200 mm of front ride height over 1 mm at the rear leaves the
    front floor above the COG (h = 0.10 m): no car's."""
    flat = dataclasses.replace(CAR, floor_below_cog_m=np.array([0.02, 0.02]), source="flat.toml")
    sheet = baseline.to_dict()
    del sheet["cog_height_m"]
    sheet["front"]["static_ride_height_m"], sheet["rear"]["static_ride_height_m"] = 0.2, 0.001
    with pytest.raises(SetupError, match=r"puts the COG at or below the floor at the front axle .*flat\.toml"):
        setup_from_dict(sheet, source="sheet.toml", car=flat)


# -- the skid ------------------------------------------------------------------------------------------------


def test_the_skid_is_hookes_law_once_in_contact_and_nothing_clear_of_the_road():
    for depth_m in (0.001, 0.003, 0.010):
        assert PLANK.force_n(-depth_m, 0.0) == pytest.approx(PLANK.stiffness_n_per_m * depth_m, rel=1e-12)
    assert PLANK.force_n(ONSET_WIDTH_M, 0.0) == 0.0
    assert PLANK.force_n(0.02, -1.0) == 0.0


def test_the_skid_never_pulls_the_floor_down_as_it_lifts():
    rates = np.linspace(-5.0, 5.0, 101)  # > 0: the floor rising off the road
    assert np.all(PLANK.force_n(-0.002, rates) >= 0.0)
    assert PLANK.force_n(-0.002, 1.0) == 0.0  # lifting faster than 1 / lambda: it has let go


def test_a_strike_loses_energy_as_hunt_crossley_says():
    """A mass dropped onto the skid at v rebounds at e v, e ~ 1 - 2 lambda v / 3 for a small loss (Hunt & Crossley
    1975): the contact's damping is the one stated, and it dissipates."""
    mass_kg, v_mps = 300.0, 0.01

    def motion(_, y):
        return [y[1], PLANK.force_n(y[0], y[1]) / mass_kg]

    def lifted_off(_, y):
        return y[0] - ONSET_WIDTH_M

    lifted_off.terminal, lifted_off.direction = True, 1
    # from clear of the road (the ramp's half width above it) to clear of it again
    run = solve_ivp(
        motion, (0.0, 1.0), [ONSET_WIDTH_M, -v_mps], events=lifted_off, max_step=1e-5, rtol=1e-10, atol=1e-12
    )
    restitution = run.y_events[0][0][1] / v_mps
    expected = 1 - 2 * PLANK.hunt_crossley_s_per_m * v_mps / 3
    assert restitution == pytest.approx(expected, abs=0.003)
    assert restitution < 0.98


def test_the_skids_generalised_forces_are_its_push_through_the_floor_heights_jacobian(baseline):
    """A level car pressed 2 mm into the road at the front only: heave P, pitch -P a1 (nose up), no roll; and at
    any small pitch and roll the forces do the push's virtual work."""
    forces = CarForces.build(CAR, baseline)
    depth_m = 0.002
    q = np.zeros(7)
    q[0] = -(0.030 + depth_m)  # front floor 2 mm under the road, rear 13 mm above it
    qfrc = forces.floor_contact_force(q, np.zeros(7), np.zeros(4), np.zeros(4))
    push = PLANK.stiffness_n_per_m * depth_m
    np.testing.assert_allclose(qfrc, [push, -push * CAR.a1_m, 0.0], rtol=1e-9, atol=1e-9)

    rng = np.random.default_rng(3)
    for _ in range(5):
        q = np.zeros(7)
        q[:3] = [-0.04, rng.normal(0, 0.004), rng.normal(0, 0.01)]
        qfrc = forces.floor_contact_force(q, np.zeros(7), np.zeros(4), np.zeros(4))
        for k in range(3):  # Q_k = -dE/dq_k of the skid's elastic energy, numerically
            step = np.zeros(7)
            step[k] = 1e-7

            def energy(qq):
                from replay.engine.platform import aero_ride_height_m

                depth = -aero_ride_height_m(qq[None, :3], np.zeros((1, 4)), CAR, baseline)[0]
                return 0.5 * PLANK.stiffness_n_per_m * np.sum(np.maximum(depth, 0.0) ** 2)

            numeric = -(energy(q + step) - energy(q - step)) / 2e-7
            assert qfrc[k] == pytest.approx(numeric, rel=1e-4, abs=1e-3)


# -- strikes -------------------------------------------------------------------------------------------------


@dataclasses.dataclass
class _Run:
    time_s: np.ndarray
    ride_height_m: np.ndarray
    strike_allowance_m: float = PLANK.strike_allowance_m


def test_strikes_are_counted_timed_and_the_deepest_named():
    time_s = np.arange(1000) * 0.001
    rear = np.full(1000, 0.02)
    rear[100:110] = -0.001  # 10 ms
    rear[500:503] = -0.004  # 3 ms, the deepest, at 0.5 s
    run = _Run(time_s, np.column_stack([np.full(1000, 0.03), rear]))
    strikes = floor_strikes(run)
    assert strikes["front"] == {"strikes": 0.0, "strike_s": 0.0, "strike_depth_m": 0.0, "strike_at_s": None}
    assert strikes["rear"]["strikes"] == 2
    assert strikes["rear"]["strike_s"] == pytest.approx(0.013)
    assert strikes["rear"]["strike_depth_m"] == pytest.approx(0.004)
    assert strikes["rear"]["strike_at_s"] == pytest.approx(0.500)


def test_a_run_that_drops_the_floor_through_the_road_is_not_credible(baseline):
    from replay.full_car.rig import PRODUCTION_STEP_S, Rig
    from replay.road.drive import Drive

    low = at_ride_heights(baseline, 0.004, 0.006)
    n = 500
    time_s = np.arange(n) * PRODUCTION_STEP_S
    bump = np.where((time_s > 0.5) & (time_s < 0.6), 0.03 * np.sin((time_s - 0.5) / 0.1 * np.pi), 0.0)
    drive = Drive("bump", time_s, np.repeat(bump[:, None], 4, axis=1), np.zeros(n), np.zeros(n), np.zeros(n))
    rig = Rig([baseline, low], visuals=False)
    kept, dropped = rig.responses(drive, *rig.run(drive))
    assert not [p for p in not_credible(kept, baseline) if "floor" in p]
    assert dropped.skid_load_n.max() > 1000.0  # the skid carried it
    strikes = floor_strikes(dropped)
    assert strikes["front"]["strikes"] >= 1 and strikes["rear"]["strikes"] >= 1
    deepest = max(s["strike_depth_m"] for s in strikes.values())
    assert 0 < deepest < 0.03  # pressed in, far less than the 30 mm bump: the skid held the car up
    assert not [
        p for p in not_credible(dataclasses.replace(dropped, strike_allowance_m=deepest + 1e-4), low) if "floor" in p
    ]
    problems = [
        p for p in not_credible(dataclasses.replace(dropped, strike_allowance_m=deepest / 2), low) if "floor" in p
    ]
    assert problems and "floor strikes the road 2 times" in problems[0] and "the skid takes" in problems[0]


def test_identification_scales_a_ride_height_sheets_cog_over_a_floor_that_stays(baseline):
    """Identification's h of a sheet that gives ride heights: the COG rises over the floor (the vehicle sheet's
    floor_below_cog_m, both axles alike), so h moves by the factor and the static ride heights, the setup's, stay
    where they stood."""
    from replay.fit import slow_response

    [cog] = [p for p in slow_response.PARAMETERS if p.name == "cog_height_m"]
    setup = at_ride_heights(baseline, 0.020, 0.050)
    car_data, data = CAR.to_dict(), setup.to_dict()
    cog.scale(car_data, data, 1.1)
    car = Car.from_dict(car_data)
    scaled = setup_from_dict(data, source="scaled", car=car)
    assert scaled.cog_height_m == pytest.approx(1.1 * setup.cog_height_m, rel=1e-12)
    np.testing.assert_array_equal(scaled.ride_heights_m(car), setup.ride_heights_m(CAR))
    raised = car.floor_below_cog_m - CAR.floor_below_cog_m
    assert raised == pytest.approx([0.1 * setup.cog_height_m] * 2, rel=1e-12)
