"""Drive-file iteration (time waveform replication): the road that makes the car on the rig move as logged.

A rig cannot push on damper travels, it moves posts; the road under the car is unknown. As real
seven-post rigs do (MTS RPC), we:

1. replay the loads alone on a flat road (R_0), and estimate the frequency response F(f) from the
   four post displacements to the four travels about that run, from band-limited random road added
   under the posts (H1 estimator, 4 x 4 per frequency);
2. take a first drive A_1 = F^-1 (T - R_0) for the target travels T;
3. iterate A_k+1 = A_k + g F^-1 (T - R_k), with R_k the simulated travels and a learning gain g that
   halves when a pass does not lower the error, keeping the best drive.

The inertial and aero loads go through the aeroloaders from the logged a_x, a_y and speed; they, not
the road, make the quasi-static travels. The road acts in ``band_hz``, where the inverse is applied
and the error is measured: 2-20 Hz by default. Below about 2 Hz a road that lifts the whole car
barely moves its travels (at 0.5 Hz the heave gain is 0.004 against 0.7 for warp: a condition number
near 200), so travels alone do not pin the slow road down and a 2 % error in F turns into a wrong
step; above 20 Hz the wheel hop is done and the rig's bandwidth ends.

Measured (bench/bench_drive_iteration.py, default lap, baseline): the band error per corner falls
from 98 % (loads alone) to 4-9 % in 8 passes, about 0.85 s each; the floor is set by the car's
nonlinearity (front wheels airborne 3-5 % of the lap, rear on its bump stops at speed).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from scipy import signal

from replay.drive import CORNERS, Drive
from replay.rig import Rig

IDENTIFICATION_RMS_M = 0.001
"""Random road added for identification: small enough that the car stays near its operating points."""
IDENTIFICATION_MIN_S = 60.0
"""Shortest identification run: 0.25 Hz bins averaged 29 times (50 % overlap)."""
MAX_ITERATIONS = 8
SETTLE_S = 2.0
"""The car starts at rest on a moving road: its first seconds are a transient no road can undo."""
SEGMENT_S = 4.0
"""Welch segment of the cross-spectra: 0.25 Hz resolution."""


@dataclasses.dataclass(frozen=True)
class FrequencyResponse:
    """F(f): travel / post displacement, (n_freq, 4 travels, 4 posts), and the frequencies, Hz."""

    freq_hz: np.ndarray
    matrix: np.ndarray

    def regularised_inverse(self, band_hz: tuple[float, float], relative: float = 0.05) -> np.ndarray:
        """Tikhonov inverse (F^H F + lambda^2 I)^-1 F^H, lambda = ``relative`` x the median largest gain in the band.

        Where the road hardly moves a travel (the whole car rising with a slow road) a plain inverse
        would ask for metres of road to fix a millimetre; lambda caps that.
        """
        inside = (self.freq_hz >= band_hz[0]) & (self.freq_hz <= band_hz[1])
        lam = relative * np.median(np.linalg.svd(self.matrix[inside], compute_uv=False)[:, 0])
        h_conj = np.conj(np.swapaxes(self.matrix, 1, 2))
        return np.linalg.solve(h_conj @ self.matrix + lam**2 * np.eye(4), h_conj)

    def inverse_applied(self, error_m: np.ndarray, dt_s: float, band_hz: tuple[float, float]) -> np.ndarray:
        """F^-1 applied to a time history (n, 4) within ``band_hz`` (cosine-tapered edges), (n, 4) m."""
        n = error_m.shape[0]
        n_fft = 2 * n  # zero-padded: a linear, not circular, convolution (the lap's end must not wrap onto its start)
        spectrum = np.fft.rfft(error_m, n_fft, axis=0)
        freq = np.fft.rfftfreq(n_fft, dt_s)
        inverse = self.regularised_inverse(band_hz)
        weights = _band_weights(freq, band_hz)
        out = np.zeros_like(spectrum)
        inside = weights > 0
        for i in range(4):
            for j in range(4):
                entry = np.interp(freq[inside], self.freq_hz, inverse[:, i, j].real) + 1j * np.interp(
                    freq[inside], self.freq_hz, inverse[:, i, j].imag
                )
                out[inside, i] += entry * spectrum[inside, j]
        return np.fft.irfft(out * weights[:, None], n_fft, axis=0)[:n]


def _band_weights(freq_hz: np.ndarray, band_hz: tuple[float, float], taper: float = 0.25) -> np.ndarray:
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
    """Zero-phase band-pass of (n, k) time histories, the band in which errors are measured."""
    sos = signal.butter(4, band_hz, btype="bandpass", fs=1.0 / dt_s, output="sos")
    return signal.sosfiltfilt(sos, values, axis=0)


def identify_frequency_response(rig: Rig, about: Drive, *, seed: int = 0) -> FrequencyResponse:
    """F about a drive's own operating points: a band-limited random road added under the four posts of
    ``about`` (the lap's loads on its road so far); H1 = S_yx S_xx^-1 from that added road to the travel
    it adds. At speed the car sits lower, on its stops and its dampers' other slopes: an F identified at
    rest would miss that. A drive shorter than IDENTIFICATION_MIN_S is repeated to that length."""
    dt = rig.timestep_s
    repeats = int(np.ceil(IDENTIFICATION_MIN_S / about.duration_s))
    n = repeats * about.time_s.size
    about = Drive(
        about.name,
        np.arange(n) * dt,
        *(np.concatenate([a] * repeats) for a in (about.road_m, about.ax_mps2, about.ay_mps2, about.speed_mps)),
    )
    rng = np.random.default_rng(seed)
    # a road-like spectrum (displacement PSD falling as f^-2 above 1 Hz, as ISO 8608 roads do at speed),
    # so that dampers and tyres see the velocities they see on the lap
    sos = signal.butter(4, (0.2, 40.0), btype="bandpass", fs=1.0 / dt, output="sos")
    shape = signal.butter(1, 1.0, fs=1.0 / dt, output="sos")
    road = signal.sosfiltfilt(sos, signal.sosfilt(shape, rng.standard_normal((n, 4)), axis=0), axis=0)
    road *= IDENTIFICATION_RMS_M / road.std(axis=0)
    travel = [
        rig.run(d)[0][:, rig.qadr[0, 3:7]] for d in (about, dataclasses.replace(about, road_m=about.road_m + road))
    ]
    added = travel[1] - travel[0]
    kw = {"fs": 1.0 / dt, "nperseg": int(SEGMENT_S / dt), "detrend": "constant"}
    freq, _ = signal.csd(road[:, 0], road[:, 0], **kw)
    s_xx = np.empty((freq.size, 4, 4), complex)
    s_yx = np.empty((freq.size, 4, 4), complex)
    for j in range(4):
        for k in range(4):
            s_xx[:, j, k] = signal.csd(road[:, k], road[:, j], **kw)[1]  # E[X_j conj(X_k)]
            s_yx[:, j, k] = signal.csd(road[:, k], added[:, j], **kw)[1]  # E[Y_j conj(X_k)]
    return FrequencyResponse(freq, s_yx @ np.linalg.pinv(s_xx))


@dataclasses.dataclass(frozen=True)
class Iteration:
    """One pass: the RMS travel error per corner in the band, m and % of the target's band RMS."""

    number: int
    error_rms_m: np.ndarray
    error_pct: np.ndarray


@dataclasses.dataclass(frozen=True)
class IdentifiedDrive:
    drive: Drive
    simulated_travel_m: np.ndarray
    history: tuple[Iteration, ...]
    band_hz: tuple[float, float]

    @property
    def best(self) -> Iteration:
        return min(self.history, key=lambda it: it.error_pct.mean())


def identify_drive(
    rig: Rig,
    loads: Drive,
    target_travel_m: np.ndarray,
    *,
    band_hz: tuple[float, float] = (2.0, 20.0),
    max_iterations: int = MAX_ITERATIONS,
    progress: Callable[[Iteration], None] | None = None,
) -> IdentifiedDrive:
    """The road under which ``rig``'s first car reproduces ``target_travel_m`` ((n, 4), m, bump > 0).

    ``loads`` gives time, a_x, a_y and speed on the rig's step (its road is ignored). Each pass tries
    A + g F^-1 (T - R) from the best drive so far; a pass that does not lower the error halves the
    learning gain g (the car is not linear: airborne wheels, stops, digressive dampers) and one that
    does raises it back towards 1. Stops after ``max_iterations`` passes or when g falls below 1/16.
    """
    dt = rig.timestep_s
    window = settled_window(loads.time_s)
    target = band_passed(target_travel_m, dt, band_hz)
    target_rms = np.sqrt(np.sum((target * window[:, None]) ** 2, axis=0) / np.sum(window**2))
    stroke = 0.95 * rig.model.actuator_ctrlrange[rig.post_actuators[0, 0]]

    def simulate(number: int, road: np.ndarray):
        qpos, _ = rig.run(dataclasses.replace(loads, road_m=road))
        travel = qpos[:, rig.qadr[0, 3:7]]
        error = (target - band_passed(travel, dt, band_hz)) * window[:, None]
        rms = np.sqrt(np.sum(error**2, axis=0) / np.sum(window**2))
        iteration = Iteration(number, rms, 100 * rms / target_rms)
        if progress:
            progress(iteration)
        return iteration, travel, error

    road = np.zeros_like(target_travel_m)  # pass 0: what the loads alone do
    best, travel, error = simulate(0, road)
    response = identify_frequency_response(rig, dataclasses.replace(loads, road_m=road))
    history, step, gain = [best], response.inverse_applied(error, dt, band_hz), 1.0
    for number in range(1, max_iterations + 1):
        candidate = np.clip(road + gain * step, stroke[0], stroke[1])
        iteration, candidate_travel, candidate_error = simulate(number, candidate)
        history.append(iteration)
        if iteration.error_pct.mean() < best.error_pct.mean():
            best, road, travel = iteration, candidate, candidate_travel
            step, gain = response.inverse_applied(candidate_error, dt, band_hz), min(1.0, 2.0 * gain)
        else:
            gain /= 2.0
            if gain < 1.0 / 16.0:
                break
    return IdentifiedDrive(dataclasses.replace(loads, road_m=road), travel, tuple(history), band_hz)


def format_iteration(iteration: Iteration) -> str:
    corners = "  ".join(
        f"{c} {1e3 * e:6.2f} mm {p:5.1f} %"
        for c, e, p in zip(CORNERS, iteration.error_rms_m, iteration.error_pct, strict=True)
    )
    return f"iteration {iteration.number}: travel error {corners}"
