"""The signals drive-file iteration measures and shapes (replay/fit/drive_iteration.py): band-passed histories,
errors in a settled window, the heave a logged vertical acceleration integrates to, and one road under two axles.

Apart from the iteration so that its targets (the travels, the heave from a_z, a road tied front to rear) are
read without the frequency response and the passes that match them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import fft, signal

HEAVE_FROM_AZ_HZ = 0.1
"""Below this a logged vertical acceleration says nothing of the heave: integrated twice, its offset and drift
dominate."""
SETTLE_S = 2.0
"""The car starts at rest on a moving road: its first seconds are a transient no road can undo."""


def band_weights(freq_hz: np.ndarray, band_hz: tuple[float, float], taper: float = 0.25) -> np.ndarray:
    """1 inside the band, a raised-cosine taper over ``taper`` of an octave at each end, 0 outside."""
    low, high = band_hz
    weights = np.zeros_like(freq_hz)
    weights[(freq_hz >= low) & (freq_hz <= high)] = 1.0
    for edge, sign in ((low, -1.0), (high, 1.0)):
        far = edge * 2.0 ** (sign * taper)
        lo, hi = sorted((edge, far))
        ramp = (freq_hz > lo) & (freq_hz < hi)
        weights[ramp] = 0.5 * (1 + np.cos(np.pi * np.abs(freq_hz[ramp] - edge) / (hi - lo)))
    return weights


def settled_window(time_s: np.ndarray) -> np.ndarray:
    """Weights (n,) that leave out the start, where the car settles from rest whatever the road, and the
    last half second, where zero-phase filters see the record's end: raised-cosine ramps, 1 between."""
    t = time_s - time_s[0]
    rise = np.clip(t / SETTLE_S, 0.0, 1.0)
    fall = np.clip((t[-1] - t) / 0.5, 0.0, 1.0)
    return 0.5 * (1 - np.cos(np.pi * rise)) * 0.5 * (1 - np.cos(np.pi * fall))


def band_passed(values: np.ndarray, dt_s: float, band_hz: tuple[float, float]) -> np.ndarray:
    """Zero-phase band-pass of (n, k) time histories, the band in which errors are measured; a low edge of 0
    (replay/fit/drive_iteration.py's whole band) makes it a low-pass."""
    if band_hz[0] <= 0:
        sos = signal.butter(4, band_hz[1], fs=1.0 / dt_s, output="sos")
    else:
        sos = signal.butter(4, band_hz, btype="bandpass", fs=1.0 / dt_s, output="sos")
    return signal.sosfiltfilt(sos, values, axis=0)


def windowed_error_pct(target: np.ndarray, simulated: np.ndarray, window: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RMS of target less simulated (n, k), each about its ``window``-weighted mean, and that as % of the target's
    RMS about its mean, per column: the mean is the log's zero, which no drive should chase."""

    def about_mean(values: np.ndarray) -> np.ndarray:
        return values - window @ values / window.sum()

    def rms(values: np.ndarray) -> np.ndarray:
        return np.sqrt(window**2 @ values**2 / np.sum(window**2))

    error_rms = rms(about_mean(target - simulated))
    return error_rms, 100 * error_rms / rms(about_mean(target))


def heave_from_vertical_acceleration(az_mps2: np.ndarray, dt_s: float) -> np.ndarray:
    """The body heave (n,), m, whose second derivative is ``az_mps2`` (n,), above :data:`HEAVE_FROM_AZ_HZ` (an
    accelerometer's offset and drift, integrated twice, would swamp anything slower): divided by -omega^2."""
    return high_passed(az_mps2, dt_s, lambda omega: -1.0 / omega**2)


def high_passed(values: np.ndarray, dt_s: float, gain: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """(n,) values above :data:`HEAVE_FROM_AZ_HZ` (a quarter-octave cosine taper), times ``gain(omega)``, in the
    frequency domain, zero-padded to 2 n so that the record's ends do not wrap."""
    n = values.size
    n_fft = fft.next_fast_len(2 * n, real=True)
    freq = np.fft.rfftfreq(n_fft, dt_s)
    weights = band_weights(freq, (HEAVE_FROM_AZ_HZ, freq[-1]))
    omega = 2 * np.pi * np.maximum(freq, HEAVE_FROM_AZ_HZ)
    return np.fft.irfft(np.fft.rfft(values - values.mean(), n_fft) * weights * gain(omega), n_fft)[:n]


def distance_run_m(time_s: np.ndarray, speed_mps: np.ndarray) -> np.ndarray:
    """(n,) the distance run from the start, m: the speed integrated by trapezoids."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (speed_mps[1:] + speed_mps[:-1]) * np.diff(time_s))])


def rear_on_front_road(road_m: np.ndarray, time_s: np.ndarray, speed_mps: np.ndarray, wheelbase_m: float) -> np.ndarray:
    """``road_m`` (n, 4) with each rear wheel on its front wheel's road a wheelbase later (delay = wheelbase /
    speed), as a car's rear wheels meet the road its fronts ran over; over its first wheelbase, the road's start."""
    distance_m = distance_run_m(time_s, speed_mps)
    out = road_m.copy()
    for front, rear in ((0, 2), (1, 3)):
        out[:, rear] = np.interp(distance_m - wheelbase_m, distance_m, road_m[:, front])
    return out


def one_road(road_m: np.ndarray, time_s: np.ndarray, speed_mps: np.ndarray, wheelbase_m: float) -> np.ndarray:
    """The road (n, 4) nearest ``road_m`` on which each rear wheel follows its front one a wheelbase later
    (:func:`rear_on_front_road`): per track, the road along the distance run is the mean of what the front wheel
    and (a wheelbase on) the rear wheel were given there; the rear wheel's first wheelbase is the road's start."""
    distance_m = distance_run_m(time_s, speed_mps)
    fronts = road_m.copy()
    for front, rear in ((0, 2), (1, 3)):
        ahead = distance_m + wheelbase_m
        rear_there = np.interp(ahead, distance_m, road_m[:, rear])
        fronts[:, front] = np.where(
            ahead <= distance_m[-1] + 1e-9, 0.5 * (road_m[:, front] + rear_there), road_m[:, front]
        )
    return rear_on_front_road(fronts, time_s, speed_mps, wheelbase_m)
