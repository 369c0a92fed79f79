"""Validated piecewise-linear lookup tables, the form every characteristic curve of a setup takes.

A table is a list of (x, y) points with strictly increasing x. Between points it interpolates
linearly. Outside the points it does what ``extrapolate`` says, a stated choice:

- ``"linear"``: continue the first/last segment (springs, stops and dampers keep their end rates),
- ``"hold"``: keep the end value (roll-centre height beyond the measured ride-height range).

:class:`Range` is the physical range of one quantity, the form in which every input kind states its limits.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np

Extrapolation = Literal["linear", "hold"]
MAX_POINTS = 64
"""Largest table the compiled callback packs (the paper's curves have 21 points)."""


def real_number(value) -> float | None:
    """``value`` as a finite float if it is a TOML integer or float (not a bool, a string, or beyond a float), else
    None."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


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


class TableError(ValueError):
    """A table that is not a function of x: the message names the table and the offending point."""


@dataclasses.dataclass(frozen=True, eq=False)
class Table:
    """y(x) through points, linear between them.

    Attributes:
        name: what the table is, e.g. ``front.damper.force_n_vs_velocity_mps`` (used in errors).
        x: (n,), strictly increasing, 2 <= n <= MAX_POINTS.
        y: (n,).
        extrapolate: behaviour outside [x[0], x[-1]]: "linear" or "hold".
    """

    name: str
    x: np.ndarray
    y: np.ndarray
    extrapolate: Extrapolation = "linear"

    def __post_init__(self):
        x = np.asarray(self.x, dtype=float)
        y = np.asarray(self.y, dtype=float)
        if x.ndim != 1 or y.ndim != 1:
            raise TableError(f"{self.name}: expected 1-D x and y, got shapes {x.shape} and {y.shape}")
        if x.size != y.size:
            raise TableError(f"{self.name}: expected as many y as x values, got {x.size} x and {y.size} y")
        if not 2 <= x.size <= MAX_POINTS:
            raise TableError(f"{self.name}: expected 2 to {MAX_POINTS} points, got {x.size}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise TableError(f"{self.name}: expected finite numbers, got x={x.tolist()} y={y.tolist()}")
        steps = np.diff(x)
        if np.any(steps <= 0):
            i = int(np.flatnonzero(steps <= 0)[0])
            raise TableError(
                f"{self.name}: expected strictly increasing x, got x[{i}]={x[i]:g} then x[{i + 1}]={x[i + 1]:g}"
            )
        if self.extrapolate not in ("linear", "hold"):
            raise TableError(f"{self.name}: expected extrapolate 'linear' or 'hold', got {self.extrapolate!r}")
        x.flags.writeable = False
        y.flags.writeable = False
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)

    @classmethod
    def from_points(cls, name: str, points, extrapolate: Extrapolation = "linear") -> Table:
        """A table from ``[[x0, y0], [x1, y1], ...]`` as written in a setup sheet: numbers only (a string such as
        ``"0.1"`` is refused, not converted)."""
        pairs = points if isinstance(points, list | tuple) else None
        if not pairs or not all(isinstance(p, list | tuple) and len(p) == 2 for p in pairs):
            raise TableError(f"{name}: expected a list of [x, y] pairs, got {points!r:.80}")
        bad = [v for p in pairs for v in p if isinstance(v, bool) or not isinstance(v, int | float)]
        if bad:
            raise TableError(f"{name}: expected numbers in the [x, y] pairs, got {bad[0]!r:.40}")
        try:
            array = np.array(pairs, dtype=float).reshape(-1, 2)
        except OverflowError:
            raise TableError(f"{name}: expected finite numbers, got an integer beyond a float's range") from None
        return cls(name, array[:, 0], array[:, 1], extrapolate)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Table):
            return NotImplemented
        same_points = np.array_equal(self.x, other.x) and np.array_equal(self.y, other.y)
        return self.name == other.name and self.extrapolate == other.extrapolate and same_points

    def __hash__(self) -> int:
        return hash((self.name, self.extrapolate, self.x.tobytes(), self.y.tobytes()))

    def points(self) -> list[list[float]]:
        """The table as ``[[x, y], ...]`` for writing back into a setup sheet."""
        return [[float(a), float(b)] for a, b in zip(self.x, self.y, strict=True)]

    def __call__(self, x):
        """y at x (any shape)."""
        x = np.asarray(x, dtype=float)
        y = np.interp(x, self.x, self.y)
        if self.extrapolate == "linear":
            y = np.where(x < self.x[0], self.y[0] + self.slope(0) * (x - self.x[0]), y)
            y = np.where(x > self.x[-1], self.y[-1] + self.slope(-1) * (x - self.x[-1]), y)
        return y

    def slope(self, segment: int) -> float:
        """dy/dx of one segment (negative indices count from the end)."""
        i = range(self.x.size - 1)[segment]
        return float((self.y[i + 1] - self.y[i]) / (self.x[i + 1] - self.x[i]))

    def slope_at(self, x0: float) -> float:
        """dy/dx of the segment that holds x0 (the right-hand one at a point)."""
        i = int(np.clip(np.searchsorted(self.x, x0, side="right") - 1, 0, self.x.size - 2))
        return self.slope(i)

    def is_monotone_increasing(self) -> bool:
        return bool(np.all(np.diff(self.y) >= 0))
