"""Validated monotone-cubic lookup tables, the form every characteristic curve of a setup takes.

A table is a list of (x, y) points with strictly increasing x. Between points it is the PCHIP
interpolant (Fritsch & Carlson 1980, with scipy.interpolate.PchipInterpolator's knot slopes): a
cubic Hermite through the points whose slopes keep it monotone wherever the data are, and whose
first derivative is continuous. A piecewise-linear table would put a corner in every force at every
point, and each corner costs the RK4 integration its order (docs/tyre_contact.md). Outside the
points it does what ``extrapolate`` says, a stated choice:

- ``"linear"``: continue along the end point's slope (springs, stops and dampers keep their end rates),
- ``"hold"``: keep the end value (roll-centre height beyond the measured ride-height range).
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


class TableError(ValueError):
    """A table that is not a function of x: the message names the table and the offending point."""


@dataclasses.dataclass(frozen=True, eq=False)
class Table:
    """y(x) through points, monotone cubic between them (PCHIP), with the knot slopes in ``dydx``.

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
    dydx: np.ndarray = dataclasses.field(init=False, repr=False)
    """(n,) the knot slopes (:func:`pchip_slopes`), computed from x and y."""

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
        dydx = pchip_slopes(x, y)
        dydx.flags.writeable = False
        object.__setattr__(self, "dydx", dydx)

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
        """y at x (any shape): the cubic Hermite of the segment that holds x, the end rule outside."""
        x = np.asarray(x, dtype=float)
        i = np.clip(np.searchsorted(self.x, x, side="right") - 1, 0, self.x.size - 2)
        h = self.x[i + 1] - self.x[i]
        t = (x - self.x[i]) / h
        y = hermite(t, h, self.y[i], self.y[i + 1], self.dydx[i], self.dydx[i + 1])
        end_slope = (0.0, 0.0) if self.extrapolate == "hold" else (self.dydx[0], self.dydx[-1])
        y = np.where(x < self.x[0], self.y[0] + end_slope[0] * (x - self.x[0]), y)
        return np.where(x > self.x[-1], self.y[-1] + end_slope[1] * (x - self.x[-1]), y)

    def derivative(self, x):
        """dy/dx of the interpolant at x (any shape): continuous, the end slope (or 0 when holding) outside."""
        x = np.asarray(x, dtype=float)
        i = np.clip(np.searchsorted(self.x, x, side="right") - 1, 0, self.x.size - 2)
        h = self.x[i + 1] - self.x[i]
        t = np.clip((x - self.x[i]) / h, 0.0, 1.0)
        u = 1.0 - t
        inside = 6.0 * t * u * (self.y[i + 1] - self.y[i]) / h + self.dydx[i] * u * (u - 2.0 * t)
        inside = inside + self.dydx[i + 1] * t * (3.0 * t - 2.0)
        outside = (x < self.x[0]) | (x > self.x[-1])
        return np.where(outside & (self.extrapolate == "hold"), 0.0, inside)

    def slope(self, segment: int) -> float:
        """dy/dx of one segment's chord (negative indices count from the end): the rate the sheet's points give."""
        i = range(self.x.size - 1)[segment]
        return float((self.y[i + 1] - self.y[i]) / (self.x[i + 1] - self.x[i]))

    def slope_at(self, x0: float) -> float:
        """dy/dx of the chord of the segment that holds x0 (the right-hand one at a point)."""
        i = int(np.clip(np.searchsorted(self.x, x0, side="right") - 1, 0, self.x.size - 2))
        return self.slope(i)

    def is_monotone_increasing(self) -> bool:
        return bool(np.all(np.diff(self.y) >= 0))


def hermite(t, h, y0, y1, d0, d1):
    """The cubic Hermite on a segment of length h at t = (x - x0) / h in [0, 1], with end values y and slopes d.

    The compiled callback evaluates the same expression in the same order
    (:func:`replay.engine.corner_helpers.table_value`)."""
    u = 1.0 - t
    return (y0 * (1.0 + 2.0 * t) + h * d0 * t) * u * u + (y1 * (3.0 - 2.0 * t) - h * d1 * u) * t * t


def pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Knot slopes of the PCHIP interpolant, as scipy.interpolate.PchipInterpolator chooses them.

    Inside: zero where the chords on either side differ in sign (or one is flat), else their weighted
    harmonic mean; at the ends: the one-sided three-point estimate, limited so as to keep the shape.
    Two points: the chord at both ends (a straight line). Values near a float's range overflow to inf
    quietly: a setup sheet's ranges refuse such a curve, naming its key (:mod:`replay.full_car.setup`).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        return _pchip_slopes(x, y)


def _pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    h = np.diff(x)
    chord = np.diff(y) / h
    if x.size == 2:
        return np.array([chord[0], chord[0]])
    slopes = np.zeros(x.size)
    w1, w2 = 2.0 * h[1:] + h[:-1], h[1:] + 2.0 * h[:-1]
    same_sign = np.sign(chord[:-1]) * np.sign(chord[1:]) > 0
    safe_left, safe_right = np.where(same_sign, chord[:-1], 1.0), np.where(same_sign, chord[1:], 1.0)
    slopes[1:-1] = np.where(same_sign, (w1 + w2) / (w1 / safe_left + w2 / safe_right), 0.0)
    slopes[0] = _end_slope(h[0], h[1], chord[0], chord[1])
    slopes[-1] = _end_slope(h[-1], h[-2], chord[-1], chord[-2])
    return slopes


def _end_slope(h0: float, h1: float, chord0: float, chord1: float) -> float:
    slope = ((2.0 * h0 + h1) * chord0 - h0 * chord1) / (h0 + h1)
    if np.sign(slope) != np.sign(chord0):
        return 0.0
    if np.sign(chord0) != np.sign(chord1) and abs(slope) > 3.0 * abs(chord0):
        return 3.0 * chord0
    return float(slope)
