"""The tyre's two contact laws, chosen by a sheet's ``tyre_model``: the paper's linear tyre and the Hunt-Crossley
tyre, checked against answers by hand, the compiled helper against the reference, and the linear tyre's rig
against the closed-form linear models at the amplitudes a rig runs (1 mm on the quarter car, 3 mm on the car).

The car's stepped sines run at 0.5 ms so that the integration's own error (up to 0.3 % at 24 Hz at the
production step, the same for both tyres) does not hide the tyre's: what is left is the model's difference from
the linear one, about 0.01 % with the linear tyre and 0.5-0.7 % with the Hunt-Crossley tyre at 3 mm; at the
production step the linear car is held within 0.5 %, as a user's run through the rig finds it (docs/results.md).
The quarter car runs at its production step.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import with_axles
from test_heave import IN_PHASE, all_elements, reference_response, stepped_sine_response
from test_modes import damped_setup

from replay.engine.corner_helpers import step as step_helper
from replay.engine.corner_helpers import tyre_load
from replay.engine.forces import ONSET_WIDTH_M, Tyre, smooth_step
from replay.full_car.rig import Rig
from replay.full_car.setup import load_setup, setup_from_dict
from replay.quarter_car.car import QuarterCar
from replay.quarter_car.frf import frequency_response
from replay.quarter_car.linear import LinearQuarterCar
from replay.quarter_car.setup import load_quarter_car_setup
from replay.sheets.sheet import SetupError

K_N_PER_M, C_NS_PER_M, STATIC_N = 294_737.0, 2000.0, 3000.0
FINE_STEP_S = 5e-4
WARP = np.array([1.0, -1.0, -1.0, 1.0])
"""Diagonal posts against the other two: a warp."""
LINEAR_TOLERANCE = 0.002


@pytest.mark.parametrize(
    "deflection_m, rate_mps, load_n",
    [
        # the paper's tyre by hand: 3000 + 294,737 d + 2000 d'
        (0.0, 0.0, 3000.0),
        (0.001, 0.0, 3294.737),
        (0.001, 0.1, 3494.737),
        (-0.005, -0.2, 3000.0 - 1473.685 - 400.0),
        (-0.0103, 0.0, 0.0),  # off the road
        (-0.0103, 1.0, 0.0),  # off the road and closing on it: no damping before contact
        (0.0, -2.0, 0.0),  # 3000 - 4000 N: it would pull, it lets go
    ],
)
def test_the_linear_tyre_by_hand(deflection_m, rate_mps, load_n):
    tyre = Tyre(K_N_PER_M, C_NS_PER_M, STATIC_N, linear=True)
    assert tyre.force_n(deflection_m, rate_mps) == pytest.approx(load_n, abs=1e-9)


def test_the_linear_tyre_is_exactly_the_papers_wherever_it_carries_a_twentieth_of_its_load():
    rng = np.random.default_rng(3)
    deflection = rng.uniform(-0.008, 0.02, 2000)
    rate = rng.uniform(-1.0, 1.0, 2000)
    papers = STATIC_N + K_N_PER_M * deflection + C_NS_PER_M * rate
    loaded = (papers > 0.051 * STATIC_N) & (STATIC_N / K_N_PER_M + deflection > ONSET_WIDTH_M)
    tyre = Tyre(K_N_PER_M, C_NS_PER_M, STATIC_N, linear=True)
    np.testing.assert_allclose(tyre.force_n(deflection[loaded], rate[loaded]), papers[loaded], rtol=1e-12)
    assert loaded.mean() > 0.5 and (tyre.force_n(deflection, rate) >= 0.0).all()
    hunt_crossley = Tyre(K_N_PER_M, C_NS_PER_M, STATIC_N).force_n(deflection[loaded], rate[loaded])
    assert np.abs(hunt_crossley / papers[loaded] - 1).max() > 0.1  # the other law: the test can tell them apart


def test_the_contact_step_is_0_and_1_outside_its_width_and_c2_inside():
    width = 2.0
    x = np.linspace(-3.0, 3.0, 60001)
    step = smooth_step(x, width)
    outside = np.abs(x) >= width / 2
    np.testing.assert_array_equal(step[outside], (x[outside] > 0).astype(float))
    h = x[1] - x[0]
    second = np.diff(step, 2) / h**2
    assert np.abs(second[[0, -1]]).max() < 1e-6 and np.abs(np.diff(second)).max() < 100 * h  # no jump
    assert [step_helper(v, width) for v in (-1.0, 0.0, 1.0)] == [0.0, 0.5, 1.0]


@pytest.mark.parametrize("linear", [False, True], ids=["hunt_crossley", "linear"])
def test_the_compiled_tyre_is_the_reference(linear):
    """Through touchdown and separation too: deflections around the unloaded tyre, rates that lift it."""
    rng = np.random.default_rng(4)
    tyre = Tyre(K_N_PER_M, C_NS_PER_M, STATIC_N, linear=linear)
    for deflection, rate in zip(rng.uniform(-0.0106, -0.0096, 500), rng.uniform(-2.0, 2.0, 500), strict=True):
        compiled = tyre_load(STATIC_N, K_N_PER_M, C_NS_PER_M, deflection, rate, linear)
        assert compiled == pytest.approx(float(tyre.force_n(deflection, rate)), rel=1e-12, abs=1e-9)


def test_a_sheet_chooses_its_tyre_per_axle_and_per_corner():
    baseline = load_setup()
    assert {axle.tyre_model for axle in baseline.axles} == {"hunt_crossley"}
    data = baseline.to_dict()
    data["front"]["tyre_model"] = "linear"
    data["rear_left"] = {"tyre_model": "linear"}
    setup = setup_from_dict(data, source="chosen")
    assert [setup.corner(i).tyre_model for i in range(4)] == ["linear", "linear", "linear", "hunt_crossley"]
    again = setup_from_dict(setup.to_dict(), source="again")
    assert [again.corner(i).tyre_model for i in range(4)] == [setup.corner(i).tyre_model for i in range(4)]
    data["front"]["tyre_model"] = "pacejka"
    with pytest.raises(
        SetupError, match=r"^bad: front.tyre_model: expected one of 'hunt_crossley', 'linear', got 'pacejka'$"
    ):
        setup_from_dict(data, source="bad")


def test_the_papers_quarter_car_sheet_has_the_papers_tyre():
    assert load_quarter_car_setup().corner.tyre_model == "linear"


@pytest.mark.parametrize("tyre_model", ["linear", "hunt_crossley"])
def test_the_quarter_car_at_1_mm_against_its_closed_form(tyre_model):
    sheet = load_quarter_car_setup()
    setup = dataclasses.replace(sheet, corner=dataclasses.replace(sheet.corner, tyre_model=tyre_model))
    freq_hz = np.geomspace(0.5, 30.0, 10)
    measured = frequency_response(setup, freq_hz, amplitude_m=1e-3)
    closed = LinearQuarterCar.from_setup(QuarterCar.default(), setup).transfer(freq_hz)
    worst = max(np.max(np.abs(measured[k] / closed[k] - 1)) for k in ("body_m", "travel_m", "tyre_deflection_m"))
    print(f"quarter car, {tyre_model} tyre, 1 mm: worst {100 * worst:.3f} % off the closed form")
    if tyre_model == "linear":
        assert worst < LINEAR_TOLERANCE


@pytest.mark.parametrize("posts", [IN_PHASE, WARP], ids=["heave", "warp"])
@pytest.mark.parametrize(
    "tyre_model, timestep_s, tolerance",
    [("linear", FINE_STEP_S, LINEAR_TOLERANCE), ("linear", None, 0.005), ("hunt_crossley", FINE_STEP_S, None)],
    ids=["linear", "linear-production-step", "hunt_crossley"],
)
def test_the_car_with_heave_elements_and_inerters_at_3_mm_against_its_closed_form(
    tyre_model, timestep_s, tolerance, posts
):
    setup = all_elements(with_axles(damped_setup(), tyre_model=tyre_model))
    freq_hz = np.array([1.5, 2.5, 4.0, 8.0, 12.0, 16.0, 19.0, 24.0])
    measured = stepped_sine_response(setup, freq_hz, posts, amplitude_m=3e-3, timestep_s=timestep_s)
    closed = reference_response(Rig([setup]).car, setup, freq_hz, posts)
    worst = np.max(np.abs(measured / closed - 1))
    print(f"car, {tyre_model} tyre, 3 mm, step {timestep_s}: worst {100 * worst:.3f} % off the closed form")
    if tolerance is not None:
        assert worst < tolerance
    else:
        assert worst > 2 * LINEAR_TOLERANCE  # the Hunt-Crossley tyre is not the linear model at rig amplitudes
