"""The tyre contact (Hunt-Crossley with rounded touchdown and separation) and the rounded onsets: continuity,
zero load only off the road, the linear limit, the compiled kernel's formulas against the numpy reference,
and flight counting."""

from __future__ import annotations

import numpy as np
import pytest

from replay.engine import blocks, corner_helpers
from replay.engine.forces import ONSET_WIDTH_M, SEPARATION_WIDTH, Tyre, smooth_ramp
from replay.engine.response import flight_count
from replay.sheets.tables import Table

K_T, C_T, STATIC_N = 294_737.0, 2000.0, 1600.0  # the baseline's front tyre, near its 1,375 N static load
STATIC_DEFLECTION_M = STATIC_N / K_T
TYRE = Tyre(K_T, C_T, STATIC_N)


def old_load_n(d, d_rate):
    """main's law, for contrast: N = max(N_static + k_t d + c_t d', 0)."""
    return np.maximum(STATIC_N + K_T * d + C_T * d_rate, 0.0)


def test_load_is_continuous_with_a_continuous_slope_at_touchdown_and_separation():
    step = 1e-7
    d = np.arange(-STATIC_DEFLECTION_M - 2 * ONSET_WIDTH_M, -STATIC_DEFLECTION_M + 2 * ONSET_WIDTH_M, step)
    for rate in (0.0, 0.3, -0.5):
        load = TYRE.force_n(d, rate)
        slope = np.diff(load) / step
        assert np.abs(np.diff(load)).max() <= K_T * 2.0 * step  # no jump: at most the largest rate times the step
        # no corner either: the slope turns at most 1.5 k_t step / width per step (a corner would jump by k_t)
        assert np.abs(np.diff(slope)).max() < 1e-2 * K_T
    separation_mps = -STATIC_N / C_T
    rates = np.linspace(1.2 * separation_mps, 0.8 * separation_mps, 20001)
    load = TYRE.force_n(0.0, rates)
    assert np.abs(np.diff(load)).max() <= STATIC_N * C_T / STATIC_N * (rates[1] - rates[0]) * 1.01
    assert np.abs(np.diff(np.diff(load))).max() < 1e-2 * np.abs(np.diff(load)).max()
    # main's law pushed on a wheel 1 mm above a road rising at 0.5 m/s (its damping term); this one touches down at 0
    one_mm_off = -STATIC_DEFLECTION_M - 0.001
    assert old_load_n(one_mm_off, 0.5) == pytest.approx(C_T * 0.5 - K_T * 0.001)
    assert TYRE.force_n(one_mm_off, 0.5) == 0.0
    assert TYRE.force_n(-STATIC_DEFLECTION_M, 0.5) < K_T * ONSET_WIDTH_M


def test_zero_only_off_the_road_or_past_the_treads_recovery():
    touchdown_m = -STATIC_DEFLECTION_M - 0.5 * ONSET_WIDTH_M
    separation_mps = -(1 + 0.5 * SEPARATION_WIDTH) * STATIC_N / C_T
    d = np.linspace(touchdown_m - 0.01, 0.01, 2001)
    rate = np.linspace(2 * separation_mps, 1.0, 1001)[:, None]
    load = TYRE.force_n(d, rate)
    zero = load == 0.0
    np.testing.assert_array_equal(zero, (d <= touchdown_m) | (rate <= separation_mps))
    assert np.all(load >= 0.0)
    # deflected by 1 mm and extending at 0.5 m/s: main's damping term took the load to zero, this one keeps it
    d_1mm = 0.001 - STATIC_DEFLECTION_M
    assert old_load_n(d_1mm, -0.5) == 0.0
    assert TYRE.force_n(d_1mm, -0.5) == pytest.approx(K_T * 0.001 * (1 - C_T * 0.5 / STATIC_N), rel=1e-12)


def test_linear_limit_is_exactly_k_t_and_c_t_about_the_static_deflection():
    assert TYRE.force_n(0.0, 0.0) == pytest.approx(STATIC_N, rel=1e-15)
    eps_m, eps_mps = 1e-7, 1e-5
    k = (TYRE.force_n(eps_m, 0.0) - TYRE.force_n(-eps_m, 0.0)) / (2 * eps_m)
    c = (TYRE.force_n(0.0, eps_mps) - TYRE.force_n(0.0, -eps_mps)) / (2 * eps_mps)
    assert k == pytest.approx(K_T, rel=1e-9)
    assert c == pytest.approx(C_T, rel=1e-9)
    # the only nonlinearity while deflected is c_t d d' / delta_0, second order
    d, rate = 0.002, 0.1
    linear = STATIC_N + K_T * d + C_T * rate
    assert TYRE.force_n(d, rate) - linear == pytest.approx(C_T * d * rate / STATIC_DEFLECTION_M, rel=1e-9)


def test_smooth_ramp_is_max_outside_its_width_and_c2_inside():
    width = 2.0
    x = np.linspace(-3.0, 3.0, 60001)
    ramp = smooth_ramp(x, width)
    outside = np.abs(x) >= width / 2
    np.testing.assert_array_equal(ramp[outside], np.maximum(x[outside], 0.0))
    h = x[1] - x[0]
    second = np.diff(ramp, 2) / h**2
    assert np.abs(np.diff(second)).max() < 10 * h  # the second derivative has no jump (it is 6 t (1 - t) / width)
    np.testing.assert_array_equal(smooth_ramp(x, 0.0), np.maximum(x, 0.0))


def test_compiled_formulas_equal_the_numpy_reference():
    rng = np.random.default_rng(13)
    d = rng.uniform(-STATIC_DEFLECTION_M - 0.001, 0.01, 2000)
    rate = rng.uniform(-1.5, 1.5, 2000)
    reference = TYRE.force_n(d, rate)
    linear_tyre = False  # TYRE is the Hunt-Crossley one
    compiled = [corner_helpers.tyre_load(STATIC_N, K_T, C_T, a, b, linear_tyre) for a, b in zip(d, rate, strict=True)]
    np.testing.assert_allclose(compiled, reference, rtol=1e-14, atol=1e-9)
    x = rng.uniform(-0.002, 0.002, 500)
    np.testing.assert_allclose(
        [corner_helpers.ramp(v, 0.001) for v in x], smooth_ramp(x, 0.001), rtol=1e-14, atol=1e-18
    )
    for extrapolate in ("linear", "hold"):
        table = Table("t", np.sort(rng.uniform(-1, 1, 9)), rng.uniform(-5, 5, 9), extrapolate)
        block = np.zeros(blocks.TABLE_SIZE)
        blocks.pack_table(block, 0, table)
        x = rng.uniform(-2, 2, 500)
        np.testing.assert_allclose(
            [corner_helpers.table_value(block, 0, v) for v in x], table(x), rtol=1e-13, atol=1e-13
        )


def test_flights_are_separate_spells_of_zero_load():
    time_s = np.arange(10) * 0.002
    load = np.array([0.0, 0.0, 5.0, 3.0, 0.0, 0.0, 0.0, 1.0, 0.0, 2.0])
    assert flight_count(time_s, load) == (3, 6 * 0.002)
    assert flight_count(time_s, np.ones(10)) == (0, 0.0)
