"""PCHIP tables against hand-computed knot slopes and scipy's PchipInterpolator, and their validation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from replay.sheets.tables import MAX_POINTS, Table, TableError

# y rises 10 per unit on [0, 1], 30 per unit on [1, 3] (y = 10, 70 at the ends), then falls 20 per unit.
X = [0.0, 1.0, 3.0, 4.0]
Y = [0.0, 10.0, 70.0, 50.0]
# PCHIP knot slopes by hand: ends ((2 h0 + h1) m0 - h0 m1) / (h0 + h1) = (40 - 30) / 3 and (-80 - 30) / 3;
# at x = 1 the weighted harmonic mean 9 / (5 / 10 + 4 / 30) = 270 / 19; at x = 3 the chords change sign: 0
KNOT_SLOPES = [10.0 / 3.0, 270.0 / 19.0, 0.0, -110.0 / 3.0]


@pytest.fixture
def linear() -> Table:
    return Table("test.linear", X, Y, "linear")


@pytest.fixture
def hold() -> Table:
    return Table("test.hold", X, Y, "hold")


@pytest.mark.parametrize("x, y", [(0.0, 0.0), (1.0, 10.0), (3.0, 70.0), (4.0, 50.0)])
def test_at_points(linear, hold, x, y):
    assert linear(x) == pytest.approx(y, abs=1e-12)
    assert hold(x) == pytest.approx(y, abs=1e-12)


def test_knot_slopes_by_hand(linear):
    np.testing.assert_allclose(linear.dydx, KNOT_SLOPES, rtol=1e-14)


def test_between_points_is_scipys_pchip(linear, hold):
    x = np.linspace(0.0, 4.0, 401)
    reference = PchipInterpolator(X, Y)(x)
    np.testing.assert_allclose(linear(x), reference, rtol=0, atol=1e-12)
    np.testing.assert_allclose(hold(x), reference, rtol=0, atol=1e-12)
    # the midpoint of [1, 3] by hand: (10 + 70) / 2 + h (d0 - d1) / 8 with h = 2
    assert linear(2.0) == pytest.approx(40.0 + 2.0 * KNOT_SLOPES[1] / 8.0, abs=1e-12)


def test_monotone_data_give_a_monotone_c1_curve(linear):
    x = np.linspace(0.0, 3.0, 3001)  # where the data rise
    assert np.all(np.diff(linear(x)) >= 0)
    assert linear(x).max() <= 70.0  # no overshoot before the turn at x = 3
    eps = 1e-7
    for knot in X[1:-1]:  # the first derivative is continuous at the knots: no corners
        left, right = (linear(knot) - linear(knot - eps)) / eps, (linear(knot + eps) - linear(knot)) / eps
        assert left == pytest.approx(right, abs=1e-4)
    np.testing.assert_allclose(linear.derivative(np.array(X)), KNOT_SLOPES, atol=1e-12)


def test_two_points_are_a_straight_line():
    table = Table("t", [0.0, 2.0], [1.0, 5.0])
    np.testing.assert_allclose(table(np.linspace(-1.0, 3.0, 9)), 1.0 + 2.0 * np.linspace(-1.0, 3.0, 9), atol=1e-12)


@pytest.mark.parametrize(
    "x, y",
    [
        (-1.0, -10.0 / 3.0),  # the first knot's slope continued
        (-0.5, -5.0 / 3.0),
        (5.0, 50.0 - 110.0 / 3.0),  # the last knot's slope continued
        (6.5, 50.0 - 2.5 * 110.0 / 3.0),
    ],
)
def test_linear_extrapolation_continues_end_slopes(linear, x, y):
    assert linear(x) == pytest.approx(y, abs=1e-12)


@pytest.mark.parametrize("x, y", [(-1.0, 0.0), (-100.0, 0.0), (5.0, 50.0), (100.0, 50.0)])
def test_hold_extrapolation_keeps_end_values(hold, x, y):
    assert hold(x) == pytest.approx(y, abs=1e-12)


def test_vectorised_any_shape(linear):
    x = np.array([[-1.0, 0.5], [2.0, 5.0]])
    np.testing.assert_allclose(linear(x), [[linear(-1.0), linear(0.5)], [linear(2.0), linear(5.0)]], atol=1e-12)
    assert linear(x).shape == (2, 2)


@pytest.mark.parametrize("segment, slope", [(0, 10.0), (1, 30.0), (2, -20.0), (-1, -20.0), (-3, 10.0)])
def test_slope(linear, segment, slope):
    assert linear.slope(segment) == pytest.approx(slope)


def test_slope_out_of_range(linear):
    with pytest.raises(IndexError):
        linear.slope(3)


@pytest.mark.parametrize(
    "x0, slope",
    [
        (-5.0, 10.0),  # left of the table: the first segment
        (0.0, 10.0),
        (0.5, 10.0),
        (1.0, 30.0),  # at a point: the right-hand segment
        (2.9, 30.0),
        (3.0, -20.0),
        (4.0, -20.0),  # at the last point: the last segment
        (9.0, -20.0),
    ],
)
def test_slope_at(linear, x0, slope):
    assert linear.slope_at(x0) == pytest.approx(slope)


def test_points_round_trip():
    points = [[-0.1, -12765.0], [0.0, 0.0], [0.1, 12765.0]]
    table = Table.from_points("front.spring", points, "hold")
    assert table.points() == points
    assert all(type(v) is float for pair in table.points() for v in pair)
    again = Table.from_points("front.spring", table.points(), "hold")
    np.testing.assert_array_equal(again.x, [-0.1, 0.0, 0.1])
    np.testing.assert_array_equal(again.y, [-12765.0, 0.0, 12765.0])
    assert again.extrapolate == "hold"


def test_arrays_are_read_only(linear):
    with pytest.raises(ValueError):
        linear.x[0] = 5.0


def test_monotone():
    assert Table("t", [0, 1, 2], [0, 1, 1]).is_monotone_increasing()
    assert not Table("t", [0, 1, 2], [0, 1, 0.5]).is_monotone_increasing()


def test_max_points_accepted():
    x = np.arange(MAX_POINTS, dtype=float)
    assert Table("t", x, x)(MAX_POINTS - 1.5) == pytest.approx(MAX_POINTS - 1.5)


@pytest.mark.parametrize(
    "x, y, extrapolate, match",
    [
        (
            [0.0, 1.0, 1.0],
            [0, 1, 2],
            "linear",
            r"front\.damper: expected strictly increasing x, got x\[1\]=1 then x\[2\]=1",
        ),
        (
            [0.0, 2.0, 1.0],
            [0, 1, 2],
            "linear",
            r"front\.damper: expected strictly increasing x, got x\[1\]=2 then x\[2\]=1",
        ),
        ([0.0, 1.0, 2.0], [0, 1], "linear", r"front\.damper: expected as many y as x values, got 3 x and 2 y"),
        ([0.0], [0.0], "linear", rf"front\.damper: expected 2 to {MAX_POINTS} points, got 1"),
        (
            np.arange(MAX_POINTS + 1.0),
            np.arange(MAX_POINTS + 1.0),
            "linear",
            rf"front\.damper: expected 2 to {MAX_POINTS} points, got {MAX_POINTS + 1}",
        ),
        ([0.0, np.nan], [0, 1], "linear", r"front\.damper: expected finite numbers"),
        ([0.0, 1.0], [0, np.inf], "linear", r"front\.damper: expected finite numbers"),
        ([-np.inf, 1.0], [0, 1], "linear", r"front\.damper: expected finite numbers"),
        ([[0.0, 1.0], [2.0, 3.0]], [[0, 1], [2, 3]], "linear", r"front\.damper: expected 1-D x and y"),
        ([0.0, 1.0], [[0, 1]], "linear", r"front\.damper: expected 1-D x and y"),
        ([0.0, 1.0], [0, 1], "clamp", r"front\.damper: expected extrapolate 'linear' or 'hold', got 'clamp'"),
    ],
)
def test_invalid_table(x, y, extrapolate, match):
    with pytest.raises(TableError, match=match):
        Table("front.damper", x, y, extrapolate)


@pytest.mark.parametrize(
    "points, match",
    [
        ([1.0, 2.0, 3.0], r"rear\.bump_stop: expected a list of \[x, y\] pairs"),
        ([[0.0, 1.0, 2.0], [1.0, 2.0, 3.0]], r"rear\.bump_stop: expected a list of \[x, y\] pairs"),
        ([[[0.0, 1.0]], [[1.0, 2.0]]], r"rear\.bump_stop: expected a list of \[x, y\] pairs"),
        ([], r"rear\.bump_stop: expected a list of \[x, y\] pairs, got \[\]"),
        ([[0.0, 0.0]], rf"rear\.bump_stop: expected 2 to {MAX_POINTS} points, got 1"),
        ([[0.0, 0.0], [0.0, 1.0]], r"rear\.bump_stop: expected strictly increasing x"),
    ],
)
def test_invalid_points(points, match):
    with pytest.raises(TableError, match=match):
        Table.from_points("rear.bump_stop", points)


@pytest.mark.parametrize("points", [[[0.0, 1.0], [2.0]], [["a", 1.0], [2.0, 3.0]], 5.0])
def test_invalid_points_not_numeric_names_table(points):
    with pytest.raises(TableError, match=r"rear\.bump_stop: expected (a list of|numbers in the) \[x, y\] pairs"):
        Table.from_points("rear.bump_stop", points)


@pytest.mark.parametrize("bad", ["0.5", True, None, [0.5]], ids=["string", "bool", "none", "list"])
def test_points_must_be_numbers_not_converted(bad):
    """A string such as "0.5" would convert to a float silently: it is refused, naming the table."""
    with pytest.raises(TableError, match=r"rear\.spring: expected numbers in the \[x, y\] pairs"):
        Table.from_points("rear.spring", [[0.0, 0.0], [1.0, bad]])


def test_integer_beyond_a_float_is_refused():
    with pytest.raises(TableError, match=r"rear\.spring: expected finite numbers"):
        Table.from_points("rear.spring", [[0, 0], [1, 10**400]])
