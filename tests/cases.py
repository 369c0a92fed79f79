"""Cases the tests and the benchmarks share, so that a benchmark measures what a test checks (``bench/`` scripts
put ``tests/`` on their path to import this module; pytest has it there already)."""

import numpy as np

from replay.conventions import AXLES
from replay.fit import identification, slow_response
from replay.full_car.car import Car
from replay.full_car.setup import Setup, load_setup, setup_from_dict

LOGGED_CAR_FACTORS = {
    "front.roll_stiffness_nm_per_deg": 1.25,
    "rear.roll_stiffness_nm_per_deg": 0.8,
    "front.spring_wheel_rate_n_per_m": 0.8,
    "rear.spring_wheel_rate_n_per_m": 1.2,
    "cog_height_m": 1.15,
    "aero.cl_a_m2": 1.2,
    "aero.front_share": 0.9,
}
"""The logged car of identification's tests and benchmarks: the IndyCar baseline with these quantities scaled by
these factors (by up to +-30 %), named as identification's parameters are."""

RAISED_M = 0.015
"""How much higher than its sheet the logged car of the whole-band checks runs, both axles: at the sheet's ride
heights its 20 % more downforce on 20 % softer front springs takes its front floor to the road, and the drive found
strikes it there (docs/results.md, "The COG moves over the floor"); the floor's strikes are the F3's checks'
subject (tests/test_setup_change.py). Its team, which sets its ride heights, knows them
(:func:`logged_ride_heights`)."""


def logged_car(raised_m: float = 0.0) -> tuple[Car, Setup]:
    """The logged car itself: the IndyCar baseline with :data:`LOGGED_CAR_FACTORS` applied as identification
    scales its parameters (h the COG's over the floor), run ``raised_m`` higher than its sheet."""
    start = identification.Start(Car.default(), load_setup(), slow_response.PARAMETERS)
    car, setup = start.candidate(np.log([LOGGED_CAR_FACTORS.get(p.name, 1.0) for p in slow_response.PARAMETERS]))
    return car, setup_from_dict(setup.to_dict() | {"cog_height_m": setup.cog_height_m + raised_m}, car=car)


def logged_ride_heights(raised_m: float = 0.0) -> dict:
    """The static ride heights of :func:`logged_car` (``raised_m``) in the known-facts form
    (replay/fit/known_facts.py): what its team gives identification."""
    car, setup = logged_car(raised_m)
    return {axle: {"static_ride_height_m": float(h)} for axle, h in zip(AXLES, setup.ride_heights_m(car), strict=True)}
