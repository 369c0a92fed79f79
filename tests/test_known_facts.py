"""Known facts (replay/fit/known_facts.py): what the user knows of the logged car is set in the sheets as statics and
the setup sheet say it is, a fixed fact is not fitted, a fact with an uncertainty is fitted with that prior, and a
bad file is refused naming the key.

The known answers: a car set from corner weights rests on the rig's posts with those loads; a coil rate at a motion
ratio is a wheel rate of k MR^2; known ride heights are where the floor stands. Then a GT3 the project has not seen
(its springs, roll stiffness and mass changed from the class sheet), identified from its log with its springs and
corner weights known, the road withheld.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import tomli_w
from test_car_classes import _at_rest

from replay import identify
from replay.conventions import GRAVITY_MPS2
from replay.fit import car_class, identification, slow_response
from replay.fit.known_facts import KnownFacts, KnownFactsError
from replay.full_car.rig import PRODUCTION_STEP_S
from replay.full_car.setup import setup_from_dict
from replay.road.track import default_lap
from replay.telemetry.logged_lap import write_lap_csv

CORNER_WEIGHTS_N = [3050.0, 3050.0, 3960.0, 3960.0]
"""A GT3 on the scales (FL FR RL RR), heavier and further back than its class sheet's 1300 kg at 42 %."""


def _applied(data: dict, name: str = "gt3"):
    return KnownFacts.from_dict(data, "known.toml").applied(*car_class.class_car_and_setup(name))


def test_a_car_set_from_its_corner_weights_rests_on_the_posts_with_those_loads():
    car, setup = _applied({"corner_weights_n": CORNER_WEIGHTS_N})
    loads = _at_rest(car, setup)
    np.testing.assert_allclose(loads, CORNER_WEIGHTS_N, rtol=2e-3)


def test_the_whole_cars_mass_and_front_share_set_the_sprung_mass_and_its_cog():
    mass_kg, share = 1350.0, 0.45
    car, setup = _applied({"mass_kg": mass_kg, "front_weight_share": share})
    loads = _at_rest(car, setup)
    assert loads.sum() / GRAVITY_MPS2 == pytest.approx(mass_kg, rel=2e-3)
    assert loads[:2].sum() / loads.sum() == pytest.approx(share, abs=2e-3)
    class_car, _ = car_class.class_car_and_setup("gt3")
    # the inertias scale with the sprung mass: the radii of gyration are the class sheet's
    assert car.roll_inertia_kgm2 / car.sprung_mass_kg == pytest.approx(
        class_car.roll_inertia_kgm2 / class_car.sprung_mass_kg
    )


def test_a_coil_rate_at_its_motion_ratio_is_a_wheel_rate_of_k_mr_squared_and_ride_heights_stand_where_given():
    known = {
        "front": {"spring_rate_n_per_m": 150e3, "spring_motion_ratio": 0.75, "static_ride_height_m": 0.06},
        "rear": {"wheel_rate_n_per_m": 170e3, "static_ride_height_m": 0.08},
        "cog_height_m": 0.44,
    }
    car, setup = _applied(known)
    assert setup.front.spring_wheel_rate_n_per_m == pytest.approx(150e3 * 0.75**2, rel=1e-9)
    assert setup.rear.spring_wheel_rate_n_per_m == pytest.approx(170e3, rel=1e-9)
    np.testing.assert_allclose(setup.ride_heights_m(car), [0.06, 0.08])
    assert setup.cog_height_m == pytest.approx(0.44)  # the COG over a floor where the ride heights put it


@pytest.mark.parametrize("name, cog_height_m", [("gt3", 0.50), ("indycar", 0.33)])
def test_a_known_cog_height_without_ride_heights_moves_the_cog_over_the_sheets_floor(name, cog_height_m):
    """h is where the mass is; the ride heights, not given, stay the sheet's: on a sheet of ride heights (the GT3's)
    and on one that gives h (the IndyCar's) alike, the COG rises over a floor that stays where it stood."""
    car, setup = car_class.class_car_and_setup(name)
    known_car, known_setup = _applied({"cog_height_m": cog_height_m}, name)
    assert known_setup.cog_height_m == pytest.approx(cog_height_m, rel=1e-9)
    np.testing.assert_allclose(known_setup.ride_heights_m(known_car), setup.ride_heights_m(car), atol=1e-12)
    raised_m = cog_height_m - setup.cog_height_m
    np.testing.assert_allclose(known_setup.floor_below_cog_m(known_car), setup.floor_below_cog_m(car) + raised_m)


@pytest.mark.parametrize(
    "data, expected",
    [
        ({"front": {"spring_rat_n_per_m": 1e5}}, "front.spring_rat_n_per_m: not a known fact, expected one of"),
        ({"mass_kg": 20000}, r"mass_kg \[kg\] .*expected a number in \[50, 5000\], got 20000"),
        ({"front": {"static_ride_height_m": 0.05}}, "front.static_ride_height_m: expected both axles"),
        ({"corner_weights_n": [3000, 3000, 4000]}, "corner_weights_n .*expected four numbers"),
        ({"corner_weights_n": CORNER_WEIGHTS_N, "mass_kg": 1300}, "mass_kg: 1300 where corner_weights_n gives"),
        ({"aero": {"cl_a_m2": {"value": 2.5, "uncertainty": 0}}}, "aero.cl_a_m2.uncertainty .*positive number"),
        ({"front": {"wheel_rate_n_per_m": 9e4, "spring_rate_n_per_m": 1e5}}, "front.wheel_rate_n_per_m and .*one"),
    ],
)
def test_a_bad_known_facts_file_is_refused_naming_the_key(data, expected):
    with pytest.raises(KnownFactsError, match=f"known.toml: {expected}"):
        _applied(data)


def _unseen_gt3():
    """A GT3 the project has not seen: the class sheet's car 10 % heavier on its rear corners, its springs and
    roll stiffness changed, its Cl A 15 % more."""
    class_car, class_setup = car_class.class_car_and_setup("gt3")
    car, _ = KnownFacts.from_dict({"corner_weights_n": CORNER_WEIGHTS_N}, "truth").applied(class_car, class_setup)
    data = copy.deepcopy(class_setup.to_dict())
    for axle, spring, roll in (("front", 1.25, 1.3), ("rear", 0.85, 0.8)):
        curve = data[axle]["spring_force_n_vs_compression_m"]
        data[axle]["spring_force_n_vs_compression_m"] = [[x, y * spring] for x, y in curve]
        data[axle]["roll_stiffness_nm_per_deg"] *= roll
    data["aero"]["cl_a_m2"] *= 1.15
    return car, setup_from_dict(data, car=car)


def _log_of(car, setup, duration_s: float):
    """``duration_s`` of the default lap scaled to a GT3's speeds and accelerations, logged on ``car`` with
    ``setup``, its road withheld (a real log has none)."""
    base = default_lap().resampled(PRODUCTION_STEP_S, duration_s=duration_s)
    drive = dataclasses.replace(
        base, speed_mps=base.speed_mps * 0.85, ay_mps2=base.ay_mps2 * 0.85, ax_mps2=base.ax_mps2 * 0.6
    )
    return dataclasses.replace(slow_response.replayed_lap(car, setup, drive, "unseen gt3"), road_m=None)


def test_an_unseen_gt3_with_its_springs_and_corner_weights_known_is_identified_within_5_percent():
    car, setup = _unseen_gt3()
    springs = {
        axle: {"spring_rate_n_per_m": a.spring_wheel_rate_n_per_m / a.spring_motion_ratio**2}
        | {"spring_motion_ratio": a.spring_motion_ratio}
        for axle, a in zip(("front", "rear"), setup.axles, strict=True)
    }
    known = KnownFacts.from_dict({"corner_weights_n": CORNER_WEIGHTS_N, **springs}, "garage sheet")
    found = identification.identify(
        _log_of(car, setup, 30.0), *car_class.class_car_and_setup("gt3"), known=known, fit_travel_gains=False
    )
    estimates = {e.name: e for e in found.estimates}
    fixed = {name for name, *_ in found.fixed}
    assert {"mass_kg", "front_weight_share", "front.spring_rate_n_per_m"} <= fixed
    # fixed: neither fitted nor moved
    assert not {"sprung_mass_kg", "front_weight_share", "front.spring_wheel_rate_n_per_m"} & set(estimates)
    assert found.car.sprung_mass_kg == pytest.approx(car.sprung_mass_kg, rel=1e-9)
    assert found.setup.front.spring_wheel_rate_n_per_m == pytest.approx(setup.front.spring_wheel_rate_n_per_m)
    truth = {p.name: p.value(car, setup) for p in slow_response.PARAMETERS}
    for name in ("front.roll_stiffness_nm_per_deg", "rear.roll_stiffness_nm_per_deg", "cog_height_m", "aero.cl_a_m2"):
        assert estimates[name].identified == pytest.approx(truth[name], rel=0.05), name
        assert estimates[name].prior.startswith("from gt3, +-30%"), estimates[name].prior
    assert "sprung_mass_kg" not in found.assumed and "wheelbase_m" in found.assumed


def test_a_fact_with_an_uncertainty_is_fitted_from_it_with_that_prior():
    car, setup = _unseen_gt3()
    cl_a = setup.aero.cl_a_m2
    facts = {
        "aero": {"cl_a_m2": {"value": 0.9 * cl_a, "uncertainty": 0.02 * cl_a}},
        "mass_kg": {"value": car.mass_kg, "uncertainty": 13.0},  # the sprung mass then fitted, from this prior
        "front": {"wheel_rate_n_per_m": setup.front.spring_wheel_rate_n_per_m},
    }
    known = KnownFacts.from_dict(facts, "wind")
    found = identification.identify(
        _log_of(car, setup, 15.0), *car_class.class_car_and_setup("gt3"), known=known, fit_travel_gains=False
    )
    mass = next(e for e in found.estimates if e.name == "sprung_mass_kg")
    assert mass.start == pytest.approx(car.sprung_mass_kg) and mass.prior == f"known (wind), +-{13 / mass.start:.0%}"
    estimate = next(e for e in found.estimates if e.name == "aero.cl_a_m2")
    assert estimate.start == pytest.approx(0.9 * cl_a)
    assert estimate.prior == f"known (wind), +-{0.02 * cl_a:g} m^2"
    # a prior of 2.2 % about a start 10 % low holds the fit between the start and the truth, near the start
    assert 0.9 * cl_a < estimate.identified < 0.97 * cl_a
    assert estimate.uncertainty < 0.025 * cl_a


def test_replay_identify_takes_a_known_facts_file_and_reports_what_was_fixed_and_assumed(tmp_path, capsys):
    car, setup = _unseen_gt3()
    log = tmp_path / "unseen_gt3.csv"
    write_lap_csv(_log_of(car, setup, 15.0), log)
    known = tmp_path / "known.toml"
    known.write_text(tomli_w.dumps({"source": "the scales", "corner_weights_n": CORNER_WEIGHTS_N}))
    argv = ["--telemetry", str(log), "--class", "gt3", "--known", str(known), "--out", str(tmp_path), "--quiet"]
    assert identify.main(argv) == 0
    out, err = capsys.readouterr()
    assert f"note: {known}: known: corner_weights_n, mass_kg, front_weight_share" in err
    assert f"fixed (known, not fitted): corner_weights_n = [{', '.join(f'{w:g}' for w in CORNER_WEIGHTS_N)}] N" in out
    assert "mass_kg = " in out and "assumed (the starting sheets', neither known nor fitted): wheelbase_m" in out
    assert "identification credible: every fitted value inside its range and gt3's" in out


def test_docs_inputs_tables_every_known_fact_with_its_unit_and_span():
    from pathlib import Path

    from replay.fit.known_facts import KEYS

    text = (Path(__file__).parent.parent / "docs" / "inputs.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    for name, (unit, _, (low, high)) in KEYS.items():
        span = f"{low:g} to {high:g}".replace("e+0", "e")
        found = [row for row in rows if f"`{name}`" in row and f"| {unit or '-'} |" in row and span in row]
        assert found, f"docs/inputs.md, Known facts: no row with {name}, {unit}, {span}"


def test_a_gain_outside_its_classs_range_makes_the_identification_not_credible_naming_it():
    """A log whose travels read 4 times the wheel's (a channel in another unit, or another channel): the fitted
    gain lands outside every class's 0.5-2.0 and the identification says so, naming the gain. (Not all of it: on a
    flat road a gain trades against the stiffnesses, and the prior holds both near the class sheet's.)"""
    from replay.full_car.car import class_ranges

    car, setup = _unseen_gt3()
    log = _log_of(car, setup, 15.0)
    log = dataclasses.replace(log, travel_m=log.travel_m * 4.0)
    found = identification.identify(
        log, *car_class.class_car_and_setup("gt3"), fit_travel_gains=True, class_ranges=("gt3", class_ranges("gt3"))
    )
    assert found.travel_gain[0] > 2.0
    assert any(p.startswith("front.travel_gain = ") and "outside gt3's range [0.5, 2]" in p for p in found.problems)
    assert found.report()["credible"] is False


def test_a_known_damper_curve_and_ratio_are_the_setups_and_a_bad_curve_is_refused():
    curve = [[-0.5, -3000.0], [0.0, 0.0], [0.5, 2000.0]]
    _, setup = _applied({"rear": {"damper_force_n_vs_velocity_mps": curve, "damper_motion_ratio": 0.85}})
    assert setup.rear.damper_motion_ratio == 0.85
    assert [list(p) for p in zip(setup.rear.damper.x, setup.rear.damper.y, strict=True)] == curve
    with pytest.raises(KnownFactsError, match="known.toml: rear.damper_force_n_vs_velocity_mps: expected a measured"):
        _applied({"rear": {"damper_force_n_vs_velocity_mps": {"value": curve, "uncertainty": 10}}})


def test_a_coil_known_without_its_motion_ratio_stays_as_known_and_the_ratio_is_fitted():
    """A simulator's garage gives the coils, not the motion ratios: the wheel rate is fitted through the ratio, the
    coil is the one given, and a ride height given with an uncertainty is set as given and said to be."""
    from replay.cli import Note

    car, setup = _unseen_gt3()
    facts = {
        axle: {
            "spring_rate_n_per_m": a.spring_wheel_rate_n_per_m / a.spring_motion_ratio**2,
            "static_ride_height_m": {"value": float(height_m), "uncertainty": 0.002},
        }
        for axle, a, height_m in zip(("front", "rear"), setup.axles, setup.ride_heights_m(car), strict=True)
    }
    known = KnownFacts.from_dict(facts, "garage")
    with pytest.warns(Note, match="garage: front.static_ride_height_m, rear.static_ride_height_m: set as given"):
        found = identification.identify(
            _log_of(car, setup, 15.0), *car_class.class_car_and_setup("gt3"), known=known, fit_travel_gains=False
        )
    names = {e.name for e in found.estimates}
    assert {"front.spring_motion_ratio", "rear.spring_motion_ratio"} <= names
    assert not {"front.spring_wheel_rate_n_per_m", "rear.spring_wheel_rate_n_per_m"} & names
    for axle, a in zip(("front", "rear"), found.setup.axles, strict=True):
        coil_n_per_m = a.spring_wheel_rate_n_per_m / a.spring_motion_ratio**2
        assert coil_n_per_m == pytest.approx(facts[axle]["spring_rate_n_per_m"], rel=1e-6), axle
    assert {"front.static_ride_height_m", "front.spring_rate_n_per_m"} <= {name for name, *_ in found.fixed}


def test_a_mass_that_disagrees_with_an_earlier_files_corner_weights_is_refused_on_merging():
    scales = KnownFacts.from_dict({"corner_weights_n": CORNER_WEIGHTS_N}, "gt3.ibt")
    with pytest.raises(KnownFactsError, match=r"gt3.ibt \+ known.toml: mass_kg: 1300 where corner_weights_n gives"):
        scales.merged(KnownFacts.from_dict({"mass_kg": 1300.0}, "known.toml"))
    agreeing = scales.merged(KnownFacts.from_dict({"front.track_m": 1.6}, "known.toml"))
    assert agreeing.value("mass_kg") == pytest.approx(sum(CORNER_WEIGHTS_N) / GRAVITY_MPS2)


def test_a_fitted_sprung_mass_keeps_the_whole_cars_weight_on_the_front_axle():
    """What the scales read stays: the COG moves along x as the sprung mass changes, the unsprung masses do not."""
    car, setup = _applied({"corner_weights_n": CORNER_WEIGHTS_N})
    start = identification.Start(car, setup, (slow_response.SPRUNG_MASS,))
    lighter, _ = start.candidate(np.log([0.85]))
    assert lighter.sprung_mass_kg == pytest.approx(0.85 * car.sprung_mass_kg)
    loads = lighter.static_tyre_load_n
    assert loads[:2].sum() / loads.sum() == pytest.approx(sum(CORNER_WEIGHTS_N[:2]) / sum(CORNER_WEIGHTS_N), rel=1e-9)
