"""A race car's range of every setup-sheet quantity, stated once: scalars, characteristic curves, wheel damping.

A value outside its range is refused when a sheet is read (:mod:`replay.full_car.setup`), before it can reach
the integrator, where it would diverge or overflow far from the key that caused it; a search space
checks its bounds against the same ranges (:mod:`learn.bounds`). docs/inputs.md tables them.
"""

from __future__ import annotations

import dataclasses
import re

from replay.conventions import Range

RANGES = {
    "cog_height_m": Range(0.05, 0.6, "m"),
    "static_ride_height_m": Range(0.0, 0.3, "m", low_inclusive=False),
    "pitch_centre_height_m": Range(0.0, 1.0, "m"),
    "roll_stiffness_nm_per_deg": Range(0.0, 20000.0, "N m/deg", low_inclusive=False),
    "spring_motion_ratio": Range(0.25, 2.0, ""),
    "damper_motion_ratio": Range(0.25, 2.0, ""),
    "tyre_stiffness_n_per_m": Range(5e4, 2e6, "N/m"),
    "tyre_damping_ns_per_m": Range(0.0, 1e4, "N s/m"),
    "inerter_kg": Range(0.0, 1000.0, "kg"),
    "inerter_motion_ratio": Range(0.25, 2.0, ""),
    "heave_motion_ratio": Range(0.25, 2.0, ""),
    "heave_spring_rate_n_per_m": Range(0.0, 2e6, "N/m"),
    "heave_damping_ns_per_m": Range(0.0, 2e4, "N s/m"),
    "heave_inerter_kg": Range(0.0, 1000.0, "kg"),
    "cl_a_m2": Range(0.0, 10.0, "m^2"),
    "front_share": Range(0.0, 1.0, ""),
    "air_density_kg_per_m3": Range(0.5, 1.5, "kg/m^3"),
    "cl_a_front_m2": Range(0.0, 10.0, "m^2"),
    "cl_a_rear_m2": Range(0.0, 10.0, "m^2"),
    "front_ride_height_m": Range(-0.05, 0.3, "m"),
    "rear_ride_height_m": Range(-0.05, 0.3, "m"),
    "spring_perch_offset_m": Range(-0.02, 0.02, "m"),
    "arb_preload_n": Range(-2000.0, 2000.0, "N"),
}
"""Every scalar of a sheet (by its key, in any section) and its range."""


@dataclasses.dataclass(frozen=True)
class CurveRange:
    """The ranges of a characteristic curve's points, and the steepest |dy/dx| of its segments (its rate)."""

    x: Range
    y: Range
    max_slope: float
    slope_unit: str


_TRAVEL = Range(-0.5, 0.5, "m")
_FORCE = Range(-2e5, 2e5, "N")
CURVE_RANGES = {
    "spring_force_n_vs_compression_m": CurveRange(_TRAVEL, _FORCE, 2e6, "N/m"),
    "bump_stop_force_n_vs_travel_m": CurveRange(_TRAVEL, _FORCE, 1e7, "N/m"),
    "rebound_stop_force_n_vs_travel_m": CurveRange(_TRAVEL, _FORCE, 1e7, "N/m"),
    "heave_bump_stop_force_n_vs_compression_m": CurveRange(_TRAVEL, _FORCE, 1e7, "N/m"),
    "damper_force_n_vs_velocity_mps": CurveRange(Range(-10.0, 10.0, "m/s"), Range(-1e5, 1e5, "N"), 2e4, "N s/m"),
    "roll_centre_height_m_vs_ride_height_change_m": CurveRange(_TRAVEL, Range(-1.0, 1.0, "m"), 20.0, "m/m"),
}
"""Every curve of a sheet: the ranges of its x and y, and the steepest segment |dy/dx| (the rate) it may have."""
WHEEL_DAMPING_MAX_NS_PER_M = 2e4
"""The most damping a corner may put on its unsprung mass, the damper's steepest rate at the wheel (x MR^2) plus
the tyre's: 0.73 of what RK4 at the rig's 3 ms step keeps stable on a 29.4 kg wheel (c dt / m < 2.8)."""
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9 _.+-]{0,79}")
"""A sheet's name: a plain file name (it becomes part of output names), no path, no leading dot or dash."""
SAFE_NAME_RULE = (
    "a plain file name (letters, digits, space and _ . + -, starting with a letter or digit, at most 80 characters, "
    "no path)"
)
""":data:`SAFE_NAME` in words, for the errors that refuse a name."""
