"""The frequency response drive-file iteration inverts (replay/fit/drive_iteration.py): F(f) from the rig's seven
inputs (the road under each post; heave, pitch and roll loads) to the travels, identified about a drive's own
operating points from band-limited random inputs (H1 estimator), and its weighted Tikhonov inverse, which has
the road do what it can and the body loads only what it cannot.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from scipy import fft, signal

from replay.engine.runner import rollout_rigs
from replay.fit.drive_signals import band_weights
from replay.full_car.rig import Rig
from replay.road.drive import Drive

IDENTIFICATION_RMS_M = 0.001
"""Random road added for identification: small enough that the car stays near its operating points."""
IDENTIFIED_HZ = (0.1, 40.0)
"""Band of the identification's random inputs: F means something only there."""
IDENTIFICATION_MIN_S = 60.0
"""Shortest identification run: 0.25 Hz bins averaged 29 times (50 % overlap)."""
SEGMENT_S = 4.0
"""Welch segment of the cross-spectra: 0.25 Hz resolution."""

INPUT_SCALE = np.array([IDENTIFICATION_RMS_M] * 4 + [200.0, 300.0, 150.0])
"""The seven inputs' identification amplitudes: road (m) under each post, then heave (N), pitch and roll
(N m) loads; each moves the travels by about a millimetre, which makes them comparable in the inverse."""
LOAD_PENALTY = 20.0
"""How much dearer a body-load correction is than road: the road does what it can, the loads the rest."""
SPLIT_HZ = 2.0
"""Below this the body loads take over from the road (slow road lifts the whole car, moving no travel);
above it the road does the work (the body loads would have to shake the car at its wheel hop)."""


@dataclasses.dataclass(frozen=True)
class FrequencyResponse:
    """F(f): travel per input, (n_freq, 4 travels, 7 inputs: 4 road, heave N, pitch N m, roll N m)."""

    freq_hz: np.ndarray
    matrix: np.ndarray

    def regularised_inverse(self, band_hz: tuple[float, float], relative: float = 0.05) -> np.ndarray:
        """Weighted Tikhonov inverse (n_freq, 7, 4): u = S (G^H G + L^2)^-1 G^H e with G = F S, S the input scales.

        L is lambda = ``relative`` x the median largest gain in the band, growing as (f / SPLIT_HZ)^2 for the
        loads above SPLIT_HZ and as (SPLIT_HZ / f)^2 for the road below it, so each input is used where it
        acts; where neither does (the whole car rising with a slow road), lambda caps the step.
        """
        scaled = self.matrix * INPUT_SCALE
        inside = (self.freq_hz >= band_hz[0]) & (self.freq_hz <= band_hz[1])
        lam = relative * np.median(np.linalg.svd(scaled[inside], compute_uv=False)[:, 0])
        f = np.maximum(self.freq_hz, 1e-3)[:, None]
        penalty = np.hstack(
            [
                np.repeat(np.maximum(1.0, (SPLIT_HZ / f) ** 2), 4, 1),
                LOAD_PENALTY * np.repeat(np.maximum(1.0, (f / SPLIT_HZ) ** 2), 3, 1),
            ]
        )
        g_conj = np.conj(np.swapaxes(scaled, 1, 2))
        regulariser = (lam * penalty[:, :, None] * np.eye(7)) ** 2
        return INPUT_SCALE[:, None] * np.linalg.solve(g_conj @ scaled + regulariser, g_conj)

    def held_below(self, hz: float) -> FrequencyResponse:
        """F with its value at ``hz`` held below it, down to 0 Hz: the quasi-static car (replay/fit/drive_iteration.py's
        ``QUASI_STATIC_HZ``)."""
        first = int(np.searchsorted(self.freq_hz, hz))
        matrix = self.matrix.copy()
        matrix[:first] = matrix[first]
        return FrequencyResponse(self.freq_hz, matrix)

    def applied(self, inputs: np.ndarray, dt_s: float) -> np.ndarray:
        """F applied to inputs (n, 7) within the band it was identified in: the travels (n, 4) the linear model
        says they add (outside that band F is noise)."""
        return _through(self.freq_hz, self.matrix, inputs, dt_s, lambda freq: band_weights(freq, IDENTIFIED_HZ))

    def inverse_applied(self, error_m: np.ndarray, dt_s: float, band_hz: tuple[float, float]) -> np.ndarray:
        """F^-1 applied to a travel error (n, 4) within ``band_hz`` (cosine-tapered edges): inputs (n, 7)."""
        inverse = self.regularised_inverse(band_hz)
        return _through(self.freq_hz, inverse, error_m, dt_s, lambda freq: band_weights(freq, band_hz))


def _through(
    freq_hz: np.ndarray, matrix: np.ndarray, values: np.ndarray, dt_s: float, weights_of: Callable
) -> np.ndarray:
    """Time histories (n, k) through a frequency response (n_freq, m, k), interpolated onto the FFT grid and
    weighted by ``weights_of(freq)``: (n, m). Zero-padded to at least 2 n, so a linear, not circular,
    convolution (the lap's end must not wrap onto its start)."""
    n = values.shape[0]
    n_fft = fft.next_fast_len(2 * n, real=True)  # 2 n itself may have a large prime factor (2 x 63,501 steps)
    spectrum = np.fft.rfft(values, n_fft, axis=0)
    freq = np.fft.rfftfreq(n_fft, dt_s)
    weights = weights_of(freq)
    inside = weights > 0
    entries = np.empty((inside.sum(), *matrix.shape[1:]), complex)
    for i, j in np.ndindex(*matrix.shape[1:]):
        entries[:, i, j] = np.interp(freq[inside], freq_hz, matrix[:, i, j].real) + 1j * np.interp(
            freq[inside], freq_hz, matrix[:, i, j].imag
        )
    out = np.zeros((freq.size, matrix.shape[1]), complex)
    out[inside] = np.einsum("fij,fj->fi", entries, spectrum[inside]) * weights[inside, None]
    return np.fft.irfft(out, n_fft, axis=0)[:n]


def identify_frequency_response(
    rig: Rig, about: Drive, *, seed: int = 0, outputs: Callable[[np.ndarray], np.ndarray] | None = None
) -> tuple[FrequencyResponse, np.ndarray]:
    """F about a drive's own operating points: band-limited random road under the four posts and random
    heave, pitch and roll loads from the aeroloaders, added to ``about`` (the lap's loads and its drive
    so far); H1 = S_yx S_xx^-1 from those inputs to the travel they add. At speed the car sits lower, on
    its stops and its dampers' other slopes: an F identified at rest would miss that. A drive shorter
    than IDENTIFICATION_MIN_S is repeated to that length. The shaken and the plain run go side by side in
    ``mujoco.rollout``'s threads; the plain run's travels (n, 4) over ``about`` are returned with F.
    ``outputs(qpos)`` (n, k): what F goes to, by default the travels (``rig.travel_m``)."""
    outputs = outputs or rig.travel_m
    dt = rig.timestep_s
    n_about = about.time_s.size
    repeats = int(np.ceil(IDENTIFICATION_MIN_S / about.duration_s))
    n = repeats * about.time_s.size
    fields = ("road_m", "ax_mps2", "ay_mps2", "speed_mps", "body_load_correction")
    about = Drive(about.name, np.arange(n) * dt, *(np.concatenate([getattr(about, f)] * repeats) for f in fields))
    rng = np.random.default_rng(seed)
    # a road-like spectrum (displacement PSD falling as f^-2 above 1 Hz, as ISO 8608 roads do at speed),
    # so that dampers and tyres see the velocities they see on the lap
    sos = signal.butter(4, IDENTIFIED_HZ, btype="bandpass", fs=1.0 / dt, output="sos")
    shape = signal.butter(1, 1.0, fs=1.0 / dt, output="sos")
    inputs = signal.sosfiltfilt(sos, signal.sosfilt(shape, rng.standard_normal((n, 7)), axis=0), axis=0)
    inputs *= INPUT_SCALE / inputs.std(axis=0)
    shaken = dataclasses.replace(
        about, road_m=about.road_m + inputs[:, :4], body_load_correction=about.body_load_correction + inputs[:, 4:]
    )
    runs = rollout_rigs(
        [rig, rig],
        [rig.controls(d) for d in (shaken, about)],
        [rig.initial_state(d) for d in (shaken, about)],
        threads=2,
        hold_diverged=False,
    )
    travel_shaken, travel_about = (outputs(qpos) for qpos, _, _ in runs)
    added = travel_shaken - travel_about
    n_out = added.shape[1]
    kw = {"fs": 1.0 / dt, "nperseg": int(SEGMENT_S / dt), "detrend": "constant"}
    freq, _ = signal.csd(inputs[:, 0], inputs[:, 0], **kw)
    s_xx = np.empty((freq.size, 7, 7), complex)
    s_yx = np.empty((freq.size, n_out, 7), complex)
    for k in range(7):
        for j in range(7):
            s_xx[:, j, k] = signal.csd(inputs[:, k], inputs[:, j], **kw)[1]  # E[X_j conj(X_k)]
        for j in range(n_out):
            s_yx[:, j, k] = signal.csd(inputs[:, k], added[:, j], **kw)[1]  # E[Y_j conj(X_k)]
    return FrequencyResponse(freq, s_yx @ np.linalg.inv(s_xx)), travel_about[:n_about]
