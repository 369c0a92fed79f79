"""Cases the tests and the benchmarks share, so that a benchmark measures what a test checks (``bench/`` scripts
put ``tests/`` on their path to import this module; pytest has it there already)."""

import numpy as np

from replay.fit import identification, slow_response
from replay.full_car.car import Car
from replay.full_car.setup import Setup, load_setup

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


def logged_car() -> tuple[Car, Setup]:
    """The logged car itself: the IndyCar baseline with :data:`LOGGED_CAR_FACTORS` applied as identification
    scales its parameters (h the COG's over the floor, at the sheet's static ride heights)."""
    start = identification.Start(Car.default(), load_setup(), slow_response.PARAMETERS)
    return start.candidate(np.log([LOGGED_CAR_FACTORS.get(p.name, 1.0) for p in slow_response.PARAMETERS]))
