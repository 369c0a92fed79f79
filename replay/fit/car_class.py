"""Which class of car a log looks like: the class whose vehicle and setup sheets (``replay/full_car/cars/``,
:func:`replay.full_car.car.car_classes`) identification starts from where the user names neither ``--class`` nor
``--car`` / ``--setup``, so that a log of a car that is not an IndyCar does not start from the IndyCar.

A lap tells its class by how fast it goes, how hard it corners and brakes, and how far its wheels travel: its
top speed, its peak lateral and longitudinal accelerations (high percentiles, so that a single spike does not
decide) and its travel range per corner (the 1st to the 99th percentile, averaged over the corners). Each class has
typical figures (:data:`CLASS_FIGURES`); the proposal is the class nearest in the log-ratios of these figures, each
divided by its spread (:data:`SPREAD`). A lap without a speed channel is judged without speed; one whose travels are
not the wheel's (a channel map that fits the travel gains: damper pots) without travel.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from replay.conventions import GRAVITY_MPS2
from replay.fit.drive_signals import rear_on_front_road
from replay.fit.slow_response import replayed_lap
from replay.full_car.car import Car, car_classes, class_sheets, load_car
from replay.full_car.rig import PRODUCTION_STEP_S
from replay.full_car.setup import Setup, load_setup
from replay.road.drive import Drive
from replay.road.track import default_lap
from replay.telemetry.logged_lap import Lap

CLASS_FIGURES = {
    # class: (what it is called, top speed km/h, peak lateral g, peak longitudinal g) on a road course
    # the paper's IndyCar: the project's default lap (replay/road/track.py), made for it
    "indycar": ("an IndyCar", 280.0, 2.0, 2.8),
    # estimated for FIA F3: about 250 km/h before the braking zones of a European circuit, downforce for 2.5-3 g
    "f3": ("an F3 car", 250.0, 2.7, 2.3),
    # estimated for LMP2: 300 km/h and more on long straights, 2.5 g
    "lmp2": ("an LMP2 prototype", 300.0, 2.5, 2.2),
    # estimated for GT3: 250-270 km/h, 1.7-2 g on slicks with a GT3's downforce
    "gt3": ("a GT3", 255.0, 1.8, 1.6),
    # estimated for GT4: 220-240 km/h, 1.3-1.5 g on slicks with little downforce
    "gt4": ("a GT4 / touring car", 225.0, 1.4, 1.3),
    # estimated for Formula Student: 100-120 km/h on its tracks (acceleration, autocross, endurance), 1.5-2 g
    "formula_student": ("a Formula Student car", 110.0, 1.7, 1.5),
}
"""Typical figures of each class (:func:`replay.full_car.car.car_classes`): estimates, not measurements
(docs/vehicle_sheet.md)."""

TRAVEL_SHARE_OF_STROKE = 0.35
"""A lap's travel range per corner as a share of the stroke the class's setup gives the wheel between its droop
limit and its bump stop: each class's sheets replaying the default lap scaled to its figures travel 0.23-0.46 of it
(tests/test_car_classes.py makes those laps)."""

SPREAD = {"top speed": 0.15, "lateral": 0.15, "longitudinal": 0.2, "travel": 0.7}
"""How far (natural log of the ratio) a lap of the class may be from its typical figure: top speed and lateral g
tell classes apart, braking less (tyres and brakes more than class), travel least (the road more than the car)."""

PERCENTILE = 99.0
"""The peak a figure is read at: one sample in a hundred above it."""


@dataclasses.dataclass(frozen=True)
class Proposal:
    """The class a lap looks like, its figures and the sheets identification starts from."""

    name: str
    figures: dict[str, float]
    """What was measured in the lap: top speed km/h, lateral and longitudinal g, travel range mm (those it had)."""
    car_sheet: Path
    setup_sheet: Path

    def note(self) -> str:
        """The proposal in one line, what it was read from and how to choose another."""
        units = {
            "top speed": "top speed {:.0f} km/h",
            "lateral": "{:.1f} g lateral",
            "longitudinal": "{:.1f} g longitudinal",
            "travel": "travel range {:.0f} mm",
        }
        said = ", ".join(units[key].format(value) for key, value in self.figures.items())
        return (
            f"the log looks like {CLASS_FIGURES[self.name][0]} (--class {self.name}): {said}; starting from "
            f"{self.car_sheet} and {self.setup_sheet}; --class to choose another ({', '.join(car_classes())})"
        )


def lap_figures(lap: Lap) -> dict[str, float]:
    """The lap's top speed (km/h), peak lateral and longitudinal accelerations (g) and travel range (mm, the 1st to
    the 99th percentile, averaged over the corners); without speed where it has none and without travel where its
    travels are not the wheel's (:attr:`Lap.fit_travel_gains`)."""
    figures = {}
    if np.any(lap.speed_mps != 0):
        figures["top speed"] = float(np.percentile(lap.speed_mps, PERCENTILE)) * 3.6
    figures["lateral"] = float(np.percentile(np.abs(lap.ay_mps2), PERCENTILE)) / GRAVITY_MPS2
    figures["longitudinal"] = float(np.percentile(np.abs(lap.ax_mps2), PERCENTILE)) / GRAVITY_MPS2
    if not lap.fit_travel_gains:
        span = np.percentile(lap.travel_m, PERCENTILE, axis=0) - np.percentile(lap.travel_m, 100 - PERCENTILE, axis=0)
        figures["travel"] = float(np.mean(span)) * 1e3
    return figures


def class_stroke_mm(setup: Setup) -> float:
    """The wheel's stroke between the droop limit and the bump stop, mm, the axles' mean."""
    return float(np.mean([(axle.bump_stop.x[0] - axle.rebound_stop.x[-1]) * 1e3 for axle in setup.axles]))


def distances(figures: dict[str, float]) -> dict[str, float]:
    """Each class's distance from a lap's ``figures``: the root sum of squares of the log-ratios, each over its
    :data:`SPREAD`."""
    out = {}
    for name in car_classes():
        typical = dict(zip(("top speed", "lateral", "longitudinal"), CLASS_FIGURES[name][1:], strict=True))
        if "travel" in figures:
            typical["travel"] = TRAVEL_SHARE_OF_STROKE * class_stroke_mm(class_car_and_setup(name)[1])
        out[name] = math.sqrt(
            sum((math.log(max(value, 1e-9) / typical[key]) / SPREAD[key]) ** 2 for key, value in figures.items())
        )
    return out


def propose_class(lap: Lap) -> Proposal:
    """The class ``lap`` looks like (:func:`distances`) and its sheets."""
    figures = lap_figures(lap)
    found = distances(figures)
    name = min(found, key=found.get)
    return Proposal(name, figures, *class_sheets(name))


def class_car_and_setup(name: str) -> tuple[Car, Setup]:
    """Class ``name``'s car and baseline setup, loaded."""
    car_sheet, setup_sheet = class_sheets(name)
    car = load_car(car_sheet)
    return car, load_setup(setup_sheet, car=car)


def class_drive(name: str, duration_s: float) -> Drive:
    """The first ``duration_s`` of the default lap (replay/road/track.py, made for the IndyCar) at the production
    step, its speed, lateral and longitudinal accelerations scaled by class ``name``'s figures (:data:`CLASS_FIGURES`)
    over the IndyCar's sheets' own replay of it: what a car of that class meets on that road. The front wheels' road is
    kept and each rear wheel runs on it a wheelbase later at the class's speed, the class car's wheelbase (the lap's
    own rear road is the IndyCar's, a wheelbase later at the IndyCar's speed)."""
    base = default_lap().resampled(PRODUCTION_STEP_S, duration_s=duration_s)
    figures = lap_figures(replayed_lap(*class_car_and_setup("indycar"), base))
    _, speed, lateral, longitudinal = CLASS_FIGURES[name]
    speed_mps = base.speed_mps * speed / figures["top speed"]
    wheelbase_m = class_car_and_setup(name)[0].wheelbase_m
    return dataclasses.replace(
        base,
        road_m=rear_on_front_road(base.road_m, base.time_s, speed_mps, wheelbase_m),
        speed_mps=speed_mps,
        ay_mps2=base.ay_mps2 * lateral / figures["lateral"],
        ax_mps2=base.ax_mps2 * longitudinal / figures["longitudinal"],
    )
