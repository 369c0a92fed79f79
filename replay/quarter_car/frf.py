"""The quarter car's frequency response measured on the rig: one stepped sine per frequency, all in one rollout,
each fitted to a phasor once its start-up transient has died out."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from replay.engine.runner import rollout_rigs
from replay.quarter_car.rig import QuarterCarRig
from replay.quarter_car.setup import QuarterCarSetup
from replay.road.inputs import sine_drive

FIT_WINDOW_S = 2.0
"""Stepped-sine steady state is fitted over the whole cycles in the last this-many seconds."""
SETTLE_S = 6.0
"""Before that the start-up transient dies out: the body mode (zeta 0.19 at 5.25 Hz) decays by e in 0.16 s."""


def phasor(time_s: np.ndarray, values: np.ndarray, frequency_hz: float) -> complex:
    """Complex amplitude X of values ~ Re(X exp(i 2 pi f t)) + offset, by least squares."""
    w = 2 * np.pi * frequency_hz * time_s
    basis = np.column_stack([np.cos(w), np.sin(w), np.ones_like(w)])
    (a, b, _), *_ = np.linalg.lstsq(basis, values, rcond=None)
    return complex(a, -b)


def frequency_response(
    setup: QuarterCarSetup, freq_hz: Sequence[float], *, amplitude_m: float = 1e-3, timestep_s: float | None = None
) -> dict[str, np.ndarray]:
    """Complex gains of body, wheel, travel and tyre deflection per unit post displacement, measured on the rig
    (at ``timestep_s``, default the production step): one stepped sine per frequency (one quarter car each, all in
    one rollout), its steady state fitted over :data:`FIT_WINDOW_S` after :data:`SETTLE_S`. Small ``amplitude_m``
    keeps the tyre on the ground."""
    freq_hz = np.asarray(freq_hz, dtype=float)
    rigs = [QuarterCarRig([setup], visuals=False, timestep_s=timestep_s) for _ in freq_hz]
    drives = [
        rig.prepare(sine_drive(f, amplitude_m, SETTLE_S + FIT_WINDOW_S, dt_s=rig.timestep_s))
        for rig, f in zip(rigs, freq_hz, strict=True)
    ]
    rolled = rollout_rigs(
        rigs,
        [rig.controls(d) for rig, d in zip(rigs, drives, strict=True)],
        [rig.initial_state(d) for rig, d in zip(rigs, drives, strict=True)],
        hold_diverged=False,
    )
    out = {
        name: np.empty(freq_hz.size, dtype=complex) for name in ("body_m", "wheel_m", "travel_m", "tyre_deflection_m")
    }
    for k, (rig, drive, (qpos, qvel, _), f) in enumerate(zip(rigs, drives, rolled, freq_hz, strict=True)):
        response = rig.response(drive, qpos, qvel, 0)
        window_s = np.floor(FIT_WINDOW_S * f) / f if FIT_WINDOW_S * f >= 1 else 1.0 / f
        inside = response.time_s >= response.time_s[-1] - window_s
        t = response.time_s[inside]
        post = phasor(t, response.post_m[inside], f)
        for name in out:
            out[name][k] = phasor(t, getattr(response, name)[inside], f) / post
    return out
