"""The test that matters: a setup change predicted from one log (bench/bench_setup_change.py, one class of it).

A GT4 the project has not seen (the class sheets changed by the bench's seeded choices: mass, inertias, COG,
springs, roll stiffness, dampers, Cl A) logs 40 s of the default lap's road with setup A; the road is withheld.
From that log, the class sheets and what a team knows (corner weights, coils, dampers, ride heights), the car is
identified and its drive found; each of four setup changes is then replayed on the identified car over the found
drive and compared with the true car's replay of the true road.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
import bench_setup_change as bench  # noqa: E402 (bench/ is not a package)

from replay.fit import drive_iteration  # noqa: E402
from replay.fit.car_class import class_drive  # noqa: E402
from replay.fit.slow_response import replayed_lap  # noqa: E402
from replay.full_car.car import car_classes  # noqa: E402

TOLERANCE_PCT = 10.0
"""A change predicted within this share of the true change, at every corner."""
DAMPER_TOLERANCE_PCT = 15.0
"""The dampers' change: the identified car's body motion is within a few % of the truth, not its damping ratio, and
a damper change moves travels by what the damping ratio gives (docs/results.md has each class's figures)."""


@pytest.fixture(scope="module")
def gt4_record() -> dict:
    with tqdm(disable=True) as bar:
        return bench.run_class("gt4", bench.SEED + car_classes().index("gt4"), bar)


def test_the_unseen_cars_fitted_physical_quantities_are_within_5_percent(gt4_record):
    fitted = {name: q for name, q in gt4_record["physical"].items() if q["fitted"]}
    assert {"front.roll_stiffness_nm_per_deg", "cog_height_m", "aero.cl_a_m2"} <= set(fitted)
    for name, quantity in fitted.items():
        assert abs(quantity["error_pct"]) < 5.0, (name, quantity)


@pytest.mark.parametrize("change", list(bench.CHANGES))
def test_a_setup_change_is_predicted_at_every_corner(gt4_record, change):
    tolerance = DAMPER_TOLERANCE_PCT if change.startswith("dampers") else TOLERANCE_PCT
    judged = 0
    for quantity, values in gt4_record["changes"][change].items():
        for corner, error in values["error_pct_of_true_change"].items():
            if error is not None:  # None: a true change under 1 % of the value, nothing to predict
                judged += 1
                assert abs(error) < tolerance, (change, quantity, corner, values)
    assert judged >= 6, f"{change}: only {judged} corners had a change to predict"


def test_logged_ride_heights_pin_the_road_heave_the_travels_miss():
    """The unseen F3 strikes its floor and runs on its bump stops: its drive found from the travels alone, even on
    the true car, leaves 13-17 % of them unmatched over the whole band, as the road's heave under the floor, which
    the travels hardly see, decides where. Its logged ride heights (each axle's at both corners) weighed as well pin
    that heave (docs/results.md, "The car or the drive")."""
    car, setup, _ = bench.unseen_car("f3", bench.SEED + car_classes().index("f3"))
    drive = class_drive("f3", bench.DURATION_S)
    true = bench.replayed(car, [setup], drive)[0]
    log = dataclasses.replace(
        replayed_lap(car, setup, drive, "f3"), road_m=None, ride_height_m=np.repeat(true.ride_height_m, 2, axis=1)
    )
    alone, weighed = (
        drive_iteration.identify_logged_drive(log, car, setup, "f3", ride_height_weight=weight).travel_error_pct()[0]
        for weight in (0.0, 3.0)
    )
    assert alone.min() > 10.0  # measured 13.5-17.4 %
    assert weighed.max() < 0.4 * alone.min()  # measured 2.8-4.1 %


def test_an_indycar_whose_ride_heights_are_not_known_keeps_its_floor_and_finds_its_cog():
    """The IndyCar's sheet gives h, not ride heights, and its team's facts here give none: its h is fitted as the COG
    over the floor, and the floor stays where the sheet stands it. The unseen IndyCar's COG is 10 % lower over its
    floor; fitted with the floor moving with h, h came out 7.6 % high and the roll stiffnesses 8 % (docs/results.md,
    "The COG moves over the floor")."""
    name = "indycar"
    car, setup, _ = bench.unseen_car(name, bench.SEED + car_classes().index(name))
    log = dataclasses.replace(replayed_lap(car, setup, class_drive(name, bench.DURATION_S), name), road_m=None)
    result = bench.identify_from_log(log, name, car, setup)
    truth, found = bench.physical(car, setup), bench.physical(result.car, result.setup)
    for quantity in ("cog_height_m", "front.roll_stiffness_nm_per_deg", "rear.roll_stiffness_nm_per_deg"):
        assert found[quantity] == pytest.approx(truth[quantity], rel=0.05), quantity  # measured within 1.2 %
    np.testing.assert_allclose(result.setup.ride_heights_m(result.car), setup.ride_heights_m(car), atol=1e-9)
