"""Each vehicle's characteristic curves sampled on fixed grids: what the inverse map's table vector holds
(:func:`learn.features.table_vector`, the full car's) and what a comparison report draws (``curves.png``), and
the quarter car's closed-form gains per unit road (``frequency_response.png``).

:class:`learn.models.VehicleModel` names its vehicle's :func:`car_setup_curves` or
:func:`quarter_car_setup_curves`, so that a report draws any vehicle's curves without asking which it is.
"""

from __future__ import annotations

import numpy as np

from replay.conventions import AXLES
from replay.full_car.setup import Setup
from replay.quarter_car.car import QuarterCar
from replay.quarter_car.linear import LinearQuarterCar
from replay.quarter_car.setup import QuarterCarSetup

CURVE_GRIDS = {
    "spring_force_n_vs_compression_m": np.linspace(-0.1, 0.1, 21),
    "bump_stop_force_n_vs_travel_m": np.linspace(0.01, 0.065, 23),
    "damper_force_n_vs_velocity_mps": np.linspace(-0.5, 0.5, 41),
    "roll_centre_height_m_vs_ride_height_change_m": np.linspace(-0.03, 0.03, 21),
}
"""Where each varied curve is sampled for the table vector: the baseline tables' spans, the bump stops' over
every gap of the space (the rebound stops are not varied)."""
CURVES = tuple(f"{axle}.{curve}" for axle in AXLES for curve in CURVE_GRIDS)
QUARTER_CAR_CURVE_GRIDS = {
    "spring_force_n_vs_compression_m": np.linspace(-0.1, 0.1, 21),
    "damper_force_n_vs_velocity_mps": np.linspace(-1.0, 1.0, 21),
}
"""Where a quarter car's spring and damper are drawn: its baseline tables' spans."""
ROAD_GAIN_HZ = np.geomspace(0.5, 30.0, 300)
"""The frequencies of a quarter car's closed-form gains in a report: its body mode to past its wheel hop."""


def curve_values(setup: Setup) -> dict[str, np.ndarray]:
    """Every varied curve of a setup on its :data:`CURVE_GRIDS` grid, as the car feels it (a bump stop is zero
    before contact), keyed ``front.damper_force_n_vs_velocity_mps`` etc."""
    out = {}
    for axle_name, axle in zip(AXLES, setup.axles, strict=True):
        bump = CURVE_GRIDS["bump_stop_force_n_vs_travel_m"]
        out[f"{axle_name}.spring_force_n_vs_compression_m"] = axle.spring(
            CURVE_GRIDS["spring_force_n_vs_compression_m"]
        )
        out[f"{axle_name}.bump_stop_force_n_vs_travel_m"] = np.where(
            bump < axle.bump_stop.x[0], 0.0, axle.bump_stop(bump)
        )
        out[f"{axle_name}.damper_force_n_vs_velocity_mps"] = axle.damper(CURVE_GRIDS["damper_force_n_vs_velocity_mps"])
        rc_grid = CURVE_GRIDS["roll_centre_height_m_vs_ride_height_change_m"]
        out[f"{axle_name}.roll_centre_height_m_vs_ride_height_change_m"] = axle.roll_centre(rc_grid)
    return out


def car_setup_curves(setup: Setup) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every varied curve of a full car's setup: name -> (grid, values), as :func:`curve_values`."""
    values = curve_values(setup)
    return {curve: (CURVE_GRIDS[curve.split(".")[1]], values[curve]) for curve in CURVES}


def quarter_car_setup_curves(setup: QuarterCarSetup) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """A quarter car's spring and damper: name -> (grid, values)."""
    tables = {
        "spring_force_n_vs_compression_m": setup.corner.spring,
        "damper_force_n_vs_velocity_mps": setup.corner.damper,
    }
    return {name: (grid, tables[name](grid)) for name, grid in QUARTER_CAR_CURVE_GRIDS.items()}


def quarter_car_road_gains(setup: QuarterCarSetup) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The frequencies and the closed-form complex gains of travel and tyre deflection per unit road there."""
    gains = LinearQuarterCar.from_setup(QuarterCar.default(), setup).transfer(ROAD_GAIN_HZ)
    return ROAD_GAIN_HZ, {output: gains[output] for output in ("travel_m", "tyre_deflection_m")}
