"""Predicting a setup change from a log: the check that the car identified from a log is the logged car.

For each class (replay/full_car/cars/), a car the code has not seen is made from the class's sheets, changed as
another car of the class would be (:func:`unseen_car`, seeded choices). Its log of setup A is its replay of
40 s of the default lap's road, the loads scaled to the class (replay.fit.car_class.class_drive), the road then
withheld as a real log comes. Four setups B each change one thing (:data:`CHANGES`); their logs are the true car's
replays of the same drive. From log A alone, starting from the class's sheets, the car is identified and the drive
that reproduces the log on it found (replay/fit/identification.py, replay/fit/drive_iteration.py); that drive is
then replayed on the identified car with its setup as found (predicted A) and changed as B was (predicted B).
The same is done with the identification perfect: the drive found for the true car itself, and the changes
replayed on it. What those miss is the drive's share of the error (a drive that reproduces the travels is not the
road, and a change can answer differently to the two); the rest is the identification's.

Per class, change and corner it prints the true change B - A and the predicted one of the travel RMS (about the
mean) and the tyre-load variation (the std of the tyre load over its static load), each over the whole band and in
drive_iteration.TRAVEL_BAND_HZ, with the prediction's error as % of the true change; and the identified against the
true car's physical quantities. The same goes to logs/bench_setup_change.json, written after each class. Each
class's wall time is also given as a ratio to one replay of the default lap by the bare MuJoCo engine
(bench_identify.py's), measured in the same run.

    python bench/bench_setup_change.py              # every class but the IndyCar
    python bench/bench_setup_change.py gt3 indycar  # the classes named
    python bench/bench_setup_change.py --known-inertias  # the inertias known too, as from CAD or a swing test
    python bench/bench_setup_change.py --ride-height-weight 3  # the logged ride heights matched too
    python bench/bench_setup_change.py --tie-rear-road  # one road under both axles (replay.lap's option)
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
from bench_identify import bare_engine_lap_s
from tqdm import tqdm

from replay.cli import bounded_number
from replay.conventions import AXLES, CORNERS
from replay.engine.response import Response
from replay.files import write_atomically
from replay.fit import drive_iteration, identification
from replay.fit.car_class import class_car_and_setup, class_drive
from replay.fit.drive_signals import band_passed, settled_window
from replay.fit.known_facts import KnownFacts
from replay.fit.slow_response import PARAMETERS, replayed_lap, scale_cog_height, scaled_curve
from replay.full_car.car import Car, car_classes
from replay.full_car.rig import Rig
from replay.full_car.setup import Setup, setup_from_dict, springs_roll_stiffness_nm_per_rad
from replay.road.drive import Drive

DURATION_S = 40.0
"""The log's length: as tests/test_identify.py's unseen GT car's, enough for the fit's slow samples and the drive's
4 s Welch segments."""
SEED = 2024
"""The unseen cars' choices come from numpy's generator seeded with this plus the class's index: repeatable."""
CHANGES = {
    "springs +20 %": 1.2,
    "dampers -23 %": 1 / 1.3,
    "roll stiffness +30 %": 1.3,
    "ride height +5 mm": 0.005,
}
"""Setup B of each pair: setup A with one change (:func:`changed`), a factor or a height in m. The dampers are made
softer, by the inverse of +30 %: 30 % stiffer would take the GT3 class's rear damper (17534 N s/m at the shaft
between 0.05 and 0.1 m/s) past the sheets' 20000 N s/m slope limit (replay/sheets/limits.py)."""
NO_CHANGE_SHARE = 0.01
"""A true change smaller than this share of the quantity's value is no change to predict: its % error says nothing."""
OUT = Path(__file__).resolve().parent.parent / "logs" / "bench_setup_change.json"
TRUE_CAR_KEY = "changes_on_the_true_car"
"""The record's changes predicted with the identification perfect, on the true car over the drive found for it: the
drive's share of the error."""


def _pick(rng: np.random.Generator, low: float, high: float) -> float:
    """A signed fraction, its size drawn in [low, high]."""
    return float(rng.choice([-1.0, 1.0]) * rng.uniform(low, high))


def unseen_car(name: str, seed: int) -> tuple[Car, Setup, dict[str, float]]:
    """Class ``name``'s sheets changed as another car of the class would be, signs and sizes drawn from ``seed``:
    sprung mass +-8 %; the three inertias +-10 % together (the body's mass further from its COG or nearer: one
    factor keeps each no more than the sum of the other two, as a body's are); the front weight share +-3 points;
    h +-10 %, the COG higher or lower over the floor at the same ride heights (the vehicle sheet's
    floor_below_cog_m moves with it); each axle's spring and roll stiffness and the Cl A by +-10-25 %; each axle's
    dampers 10-25 % softer (stiffer ones would take the GT3 and LMP2 classes' rear dampers, a factor 1.14 and 1.20
    below it, past the sheets' 20000 N s/m slope limit). The factors applied are returned too."""
    rng = np.random.default_rng(seed)
    car, setup = class_car_and_setup(name)
    car_data, setup_data = copy.deepcopy(car.to_dict()), copy.deepcopy(setup.to_dict())
    factors = {"sprung.mass_kg": 1 + _pick(rng, 0.08, 0.08), "inertias": 1 + _pick(rng, 0.1, 0.1)}
    car_data["sprung"]["mass_kg"] *= factors["sprung.mass_kg"]
    for key in ("roll", "pitch", "yaw"):
        car_data["sprung"][f"{key}_inertia_kgm2"] *= factors["inertias"]
    factors["sprung.cog_height"] = 1 + _pick(rng, 0.1, 0.1)
    scale_cog_height(car_data, setup_data, factors["sprung.cog_height"])
    for axle in AXLES:
        factors[f"{axle}.damper"] = 1 - rng.uniform(0.1, 0.25)
        _scale_curve(setup_data[axle], "damper_force_n_vs_velocity_mps", factors[f"{axle}.damper"])
    car = Car.from_dict(car_data, source=f"unseen {name}")
    setup = setup_from_dict(setup_data, source=f"unseen {name}", car=car)
    parameters = _parameters(setup)
    share = car.a2_m / car.wheelbase_m
    for p in parameters:
        if p.name == "front_weight_share":
            factors[p.name] = (share + _pick(rng, 0.03, 0.03)) / share
        elif p.name not in ("cog_height_m", "aero.front_share"):
            factors[p.name] = 1 + _pick(rng, 0.1, 0.25)
    start = identification.Start(car, setup, parameters)
    car, setup = start.candidate(np.log([factors.get(p.name, 1.0) for p in parameters]))
    return car, setup, factors


def _parameters(setup: Setup) -> tuple:
    """What identification fits of this setup: the aero's only where it has aero."""
    return tuple(p for p in PARAMETERS if not p.aero or setup.aero is not None)


def _scale_curve(axle_data: dict, key: str, factor: float) -> None:
    axle_data[key] = scaled_curve(axle_data[key], factor)


def changed(car: Car, setup: Setup, change: str) -> Setup:
    """``setup`` with one of :data:`CHANGES`: the coils (the anti-roll bars kept, so the roll stiffness rises by
    what the stiffer springs add to it), the corner dampers, each axle's roll stiffness (the bars), or the static
    ride height of both axles (h where the sheet gives h, not ride heights)."""
    data = copy.deepcopy(setup.to_dict())
    amount = CHANGES[change]
    for axle, track_m in zip(AXLES, car.track_m, strict=True):
        axle_data, wheel_rate = data[axle], getattr(setup, axle).spring_wheel_rate_n_per_m
        if change.startswith("springs"):
            _scale_curve(axle_data, "spring_force_n_vs_compression_m", amount)
            added = springs_roll_stiffness_nm_per_rad((amount - 1) * wheel_rate, track_m)
            axle_data["roll_stiffness_nm_per_deg"] += math.radians(added)
        elif change.startswith("dampers"):
            _scale_curve(axle_data, "damper_force_n_vs_velocity_mps", amount)
        elif change.startswith("roll stiffness"):
            axle_data["roll_stiffness_nm_per_deg"] *= amount
        elif "cog_height_m" not in data:
            axle_data["static_ride_height_m"] += amount
    if change.startswith("ride height") and "cog_height_m" in data:
        data["cog_height_m"] += amount
    return setup_from_dict(data, source=f"{setup.name}, {change}", car=car)


def known_facts(car: Car, setup: Setup, inertias: bool = False) -> dict:
    """What a team knows of its car with setup A, in the known-facts form (replay/fit/known_facts.py): the scales'
    corner weights, each axle's coil rate, spring motion ratio and static ride height (where the sheet gives ride
    heights), as a simulator's garage setup states them, and its dampers' dyno curves and motion ratios; with
    ``inertias``, the sprung mass's three inertias as well (a setup sheet has none: they come from CAD or a swing
    test, and the log does not determine them, docs/results.md)."""
    data = setup.to_dict()
    facts: dict = {
        "source": f"{setup.name}: the team's setup sheet",
        "corner_weights_n": [float(w) for w in car.static_tyre_load_n],
    }
    if inertias:
        sprung = car.to_dict()["sprung"]
        facts |= {f"{axis}_inertia_kgm2": sprung[f"{axis}_inertia_kgm2"] for axis in ("roll", "pitch", "yaw")}
    for axle in AXLES:
        a = getattr(setup, axle)
        facts[axle] = {
            "spring_rate_n_per_m": a.spring_wheel_rate_n_per_m / a.spring_motion_ratio**2,
            "spring_motion_ratio": a.spring_motion_ratio,
            "damper_force_n_vs_velocity_mps": data[axle]["damper_force_n_vs_velocity_mps"],
            "damper_motion_ratio": a.damper_motion_ratio,
        }
        if "static_ride_height_m" in data[axle]:
            facts[axle]["static_ride_height_m"] = data[axle]["static_ride_height_m"]
    return facts


def identify_from_log(
    log, name: str, true_car: Car, true_setup: Setup, inertias: bool = False
) -> identification.Identification:
    """The car identified from ``log``, starting from class ``name``'s sheets, given what a team knows of its setup
    (:func:`known_facts`)."""
    facts = known_facts(true_car, true_setup, inertias)
    known = KnownFacts.from_dict(facts, facts["source"])
    return identification.identify(log, *class_car_and_setup(name), known=known)


def replayed(car: Car, setups: list[Setup], drive: Drive, timestep_s: float | None = None) -> list[Response]:
    """Each setup's response to ``drive`` on ``car``, in one batched rig (at ``timestep_s``, else the production
    step)."""
    options = {} if timestep_s is None else {"timestep_s": timestep_s}
    rig = Rig(setups, car=car, visuals=False, **options)
    drive = rig.prepare(drive)
    return rig.responses(drive, *rig.run(drive))


def measures(response: Response) -> dict[str, np.ndarray]:
    """Per corner (4,): the travel RMS about its mean, mm, and the tyre-load variation (its std, % of the static
    load), each over the whole band and in TRAVEL_BAND_HZ; the first seconds, where the car settles from rest, left
    out (drive_signals.settled_window). The whole band's tyre-load variation is mostly the load transfer and the
    downforce of the lap, which a setup hardly changes; in the band, what the road and the body modes add."""
    window = settled_window(response.time_s)
    dt = float(response.time_s[1] - response.time_s[0])

    def rms(values: np.ndarray) -> np.ndarray:
        about = values - window @ values / window.sum()
        return np.sqrt(window @ about**2 / window.sum())

    low, high = drive_iteration.TRAVEL_BAND_HZ
    load_share = response.tyre_load_n / response.static_tyre_load_n
    return {
        "travel RMS, mm": 1e3 * rms(response.travel_m),
        f"travel RMS {low:g}-{high:g} Hz, mm": 1e3 * rms(band_passed(response.travel_m, dt, (low, high))),
        "tyre-load variation, % of static": 100 * rms(load_share),
        f"tyre-load variation {low:g}-{high:g} Hz, %": 100 * rms(band_passed(load_share, dt, (low, high))),
    }


def compared(true: list[Response], predicted: list[Response]) -> dict:
    """Per change (B after A in each list) and quantity: the true and predicted change per corner and the
    prediction's error, % of the true change (None where the true change is no change to predict)."""
    true_a, predicted_a = measures(true[0]), measures(predicted[0])
    out = {}
    for change, true_b, predicted_b in zip(CHANGES, true[1:], predicted[1:], strict=True):
        out[change] = {}
        for quantity, value_b in measures(true_b).items():
            true_change = value_b - true_a[quantity]
            predicted_change = measures(predicted_b)[quantity] - predicted_a[quantity]
            tiny = np.abs(true_change) < NO_CHANGE_SHARE * np.abs(true_a[quantity])
            with np.errstate(divide="ignore", invalid="ignore"):
                error = np.where(tiny, np.nan, 100 * (predicted_change - true_change) / np.abs(true_change))
            out[change][quantity] = {
                "A": _corners(true_a[quantity]),
                "true_change": _corners(true_change),
                "predicted_change": _corners(predicted_change),
                "error_pct_of_true_change": _corners(error),
            }
    return out


def _corners(values: np.ndarray) -> dict[str, float | None]:
    return {c: None if np.isnan(v) else round(float(v), 4) for c, v in zip(CORNERS, values, strict=True)}


def physical(car: Car, setup: Setup) -> dict[str, float]:
    """The physical quantities compared: the sprung mass and what identification fits."""
    return {"sprung_mass_kg": car.sprung_mass_kg} | {p.name: p.value(car, setup) for p in _parameters(setup)}


def run_class(
    name: str,
    seed: int,
    bar: tqdm,
    known_inertias: bool = False,
    ride_height_weight: float = 0.0,
    tie_rear_road: bool = False,
) -> dict:
    """One class's record: the unseen car, the identification and drive found, and the changes compared, as
    predicted on the identified car and on the true car over the drive found for each."""
    started = time.perf_counter()
    car, setup_a, factors = unseen_car(name, seed)
    setups = [setup_a] + [changed(car, setup_a, change) for change in CHANGES]
    drive = class_drive(name, DURATION_S)
    bar.set_postfix_str(f"{name}: log A and the true setups B")
    true = replayed(car, setups, drive)
    logged_ride_height_m = np.repeat(true[0].ride_height_m, 2, axis=1)  # each axle's at both its corners
    log = dataclasses.replace(
        replayed_lap(car, setup_a, drive, f"unseen_{name}"), road_m=None, ride_height_m=logged_ride_height_m
    )
    bar.set_postfix_str(f"{name}: identifying from log A")
    result = identify_from_log(log, name, car, setup_a, known_inertias)
    bar.set_postfix_str(f"{name}: finding the drive")

    def at_pass(iteration: drive_iteration.Iteration) -> None:
        bar.set_postfix_str(f"{name}: drive pass {iteration.number}, {iteration.score:.1f} %")

    weighed = {"ride_height_weight": ride_height_weight, "tie_rear_road": tie_rear_road}
    found = drive_iteration.identify_logged_drive(
        result.wheel_travel_lap(log), result.car, result.setup, name, progress=at_pass, **weighed
    )
    bar.set_postfix_str(f"{name}: replaying the found drive")
    predicted_setups = [result.setup] + [changed(result.car, result.setup, c) for c in CHANGES]
    predicted = replayed(result.car, predicted_setups, found.result.drive, found.rig.timestep_s)
    bar.set_postfix_str(f"{name}: the drive of the true car")
    found_for_true_car = drive_iteration.identify_logged_drive(log, car, setup_a, name, **weighed)
    on_true_car = replayed(car, setups, found_for_true_car.result.drive, found_for_true_car.rig.timestep_s)
    truth, identified = physical(car, setup_a), physical(result.car, result.setup)
    fitted = {e.name for e in result.estimates}
    whole, in_band = found.travel_error_pct()
    return {
        "class": name,
        "seed": seed,
        "unseen_car_factors": {k: round(v, 4) for k, v in factors.items()},
        "known_facts": known_facts(car, setup_a, known_inertias),
        "physical": {
            k: {
                "true": truth[k],
                "identified": identified[k],
                "error_pct": 100 * (identified[k] / truth[k] - 1),
                "fitted": k in fitted,
            }
            for k in truth
        },
        "slow_travel_error_pct": _corners(result.error_pct),
        "drive_travel_error_pct": {"whole band": _corners(whole), "in band": _corners(in_band)},
        "changes": compared(true, predicted),
        TRUE_CAR_KEY: compared(true, on_true_car),
        "wall_s": time.perf_counter() - started,
    }


def _cell(true_change: float, predicted_change: float, error: float | None) -> str:
    said = "no change to predict" if error is None else f"{error:+7.1f} %"
    return f"{true_change:+8.3f} {predicted_change:+8.3f} {said:>20s}"


def print_record(record: dict) -> None:
    """The class's table: the physical quantities, then per change and quantity the true and predicted change and
    the error at each corner."""
    known = KnownFacts.from_dict(record["known_facts"], "setup A").facts
    print(f"\n== {record['class']} ({record['wall_s']:.0f} s wall); known facts of setup A given: {', '.join(known)}")
    print(f"  unseen car: {', '.join(f'{k} x{v:.3f}' for k, v in record['unseen_car_factors'].items())}")
    for name, q in record["physical"].items():
        how = "fitted" if q["fitted"] else "not fitted (known facts or the class's sheet)"
        print(f"  {name:34s} true {q['true']:11.5g} identified {q['identified']:11.5g} {q['error_pct']:+7.2f} % {how}")
    print(f"  drive found: travel error {record['drive_travel_error_pct']} % of the log's RMS")
    print(f"  {'':22s}{'':40s}" + "".join(f"{c:^38s}" for c in CORNERS))
    print(f"  {'':62s}" + f"{'true     pred.    error':^38s}" * 4)
    for change, quantities in record["changes"].items():
        for quantity, v in quantities.items():
            cells = [
                _cell(v["true_change"][c], v["predicted_change"][c], v["error_pct_of_true_change"][c]) for c in CORNERS
            ]
            print(f"  {change:22s}{quantity:40s}" + "".join(cells))
    print("  worst error of a change, % of the true change (corners within 10 % / with a change to predict):")
    for change in record["changes"]:
        line = ", ".join(
            f"{how} {_worst(record[key][change])}"
            for how, key in (("identified car", "changes"), ("on the true car", TRUE_CAR_KEY))
        )
        print(f"    {change:22s}{line}")


def _worst(quantities: dict) -> str:
    """A change's worst error over every corner and quantity with a change to predict, and how many are within 10 %."""
    errors = [abs(e) for v in quantities.values() for e in v["error_pct_of_true_change"].values() if e is not None]
    if not errors:
        return "-"
    return f"{max(errors):.1f} % ({sum(e < 10.0 for e in errors)}/{len(errors)})"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    beside = [c for c in car_classes() if c != "indycar"]
    parser.add_argument("classes", nargs="*", choices=car_classes(), default=beside, metavar="CLASS")
    parser.add_argument(
        "--known-inertias", action="store_true", help="give identification the unseen car's inertias too"
    )
    parser.add_argument(
        "--ride-height-weight",
        type=bounded_number(0, 100, "a weight"),
        default=0.0,
        metavar="W",
        help="match the logged ride heights too, a metre of them as W metres of travel (default: off)",
    )
    parser.add_argument(
        "--tie-rear-road", action="store_true", help="find one road under both axles, the rear's a wheelbase later"
    )
    args = parser.parse_args(argv)
    classes = args.classes
    records = []
    OUT.parent.mkdir(exist_ok=True)
    with tqdm(total=len(classes), desc="setup-change prediction", unit="class") as bar:
        for name in classes:
            seed = SEED + car_classes().index(name)
            records.append(run_class(name, seed, bar, args.known_inertias, args.ride_height_weight, args.tie_rear_road))
            run = {
                "duration_s": DURATION_S,
                "known_inertias": args.known_inertias,
                "ride_height_weight": args.ride_height_weight,
                "tie_rear_road": args.tie_rear_road,
                "classes": records,
            }
            write_atomically(OUT, json.dumps(run, indent=1))
            print_record(records[-1])
            bar.update()
    bare_s = bare_engine_lap_s()
    print(f"\nthe bare engine replays the default lap in {bare_s:.3f} s here; per class, of {DURATION_S:g} s of log:")
    for record in records:
        wall_s = record["wall_s"]
        print(f"  {record['class']}: {wall_s:.1f} s wall, {wall_s / bare_s:.0f} bare-engine lap replays")
    print(f"written {OUT}")


if __name__ == "__main__":
    main()
