"""The conventions every part of the rig shares: the corners and axles in their order, gravity, and the range a
race car's signal can have, stated once (docs/physics.md section 2 has the signs and axes).

Corners are always in the order front left, front right, rear left, rear right; an array over them has that
order along its last axis. A signal outside its range is a unit or channel mix-up (g read as m/s^2, km/h as
m/s, mm as m), whether it comes in as a drive's column or a log's channel: the two are one quantity and have
one range, so a drive saved from a log reads back.
"""

from __future__ import annotations

import dataclasses

CORNERS = ("fl", "fr", "rl", "rr")
AXLES = ("front", "rear")

GRAVITY_MPS2 = 9.81
"""The gravity of the rig's models (``<option gravity>`` of the MJCF) and of every static load computed from them."""
STANDARD_GRAVITY_MPS2 = 9.80665
"""Standard gravity: what a logger's "g" is."""


@dataclasses.dataclass(frozen=True)
class Range:
    """A race car's range of one quantity: ``low`` (inclusive if ``low_inclusive``) to ``high``, in ``unit``."""

    low: float
    high: float
    unit: str
    low_inclusive: bool = True

    def contains(self, value: float) -> bool:
        return (value >= self.low if self.low_inclusive else value > self.low) and value <= self.high

    def share(self, value: float) -> float:
        """|value| as a fraction of the range's larger end: near 1, the value is at the edge of what a car has."""
        return abs(value) / max(abs(self.low), abs(self.high))

    def __str__(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"{'[' if self.low_inclusive else '('}{self.low:g}, {self.high:g}]{unit}"


ACCELERATION_RANGE = Range(-100.0, 100.0, "m/s^2")
"""About 10 g either way: beyond any car's braking, cornering or a kerb's jolt at the logger."""
SIGNAL_RANGES = {
    "ax_mps2": ACCELERATION_RANGE,
    "ay_mps2": ACCELERATION_RANGE,
    "az_mps2": ACCELERATION_RANGE,
    "speed_mps": Range(-2.0, 120.0, "m/s"),
    "road_m": Range(-1.0, 1.0, "m"),
    "ride_height_m": Range(-0.1, 0.5, "m"),
}
"""A race car's range of each signal a drive or a log carries, in SI: 430 km/h (a little below 0 for a car at
rest), a metre of road either way, ride heights from scraping to half a metre."""
