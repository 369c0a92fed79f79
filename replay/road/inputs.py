"""Road inputs by name: the paper's sine, a swept sine, the embedded lap, its road alone, a measured road.

Every input is a :class:`replay.road.drive.Drive` on a 1 ms grid. The synthetic ones put the same road under
every wheel (a quarter car stands on the first, front-left, column; on the full car they are pure
heave), with no body loads, so that one input serves both models.

- ``sine``: the paper's quarter-car input (section 6.1): 0.1 m amplitude for 10 s. The paper does not
  state its frequency; :data:`PAPER_SINE_HZ` = 1 Hz is ours, well below the body mode (5.2 Hz), where
  0.1 m keeps the tyre on the road (road acceleration 0.4 g). Its amplitude fades in over the first
  :data:`SINE_FADE_S` (half a cosine): started at full road velocity (0.63 m/s) under a car at rest,
  the wheel would leave the road for 65 ms. There the steady response barely depends
  on the damper: the paper's two RMS numbers do not determine c, while the band content of the ``rich``
  features does (a sweep's sensitivity, docs/results.md, "The quarter car").
- ``swept-sine``: a logarithmic sweep from 0.5 to 30 Hz in 20 s at a constant peak road velocity of
  0.1 m/s (32 mm at 0.5 Hz, 0.5 mm at 30 Hz), like an ISO 8608 road, whose velocity spectrum is flat;
  a logarithmic sweep spends equal time per octave, so body and wheel-hop modes are both excited.
- ``default-lap``: the embedded default lap with its body loads (:func:`replay.road.track.default_lap`).
- ``lap-road``: the default lap's front-left road alone, under every wheel, no body loads.
- a Belgian block road from an OpenCRG file (:func:`belgian_block_drive`; not by name: the file is
  the user's), driven at :data:`BELGIAN_BLOCK_SPEED_MPS`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from replay.road.crg import read_crg
from replay.road.drive import Drive
from replay.road.track import default_lap

DT_S = 1e-3
PAPER_SINE_HZ = 1.0
PAPER_SINE_AMPLITUDE_M = 0.1
PAPER_SINE_DURATION_S = 10.0
SINE_FADE_S = 1.0
SWEEP_HZ = (0.5, 30.0)
SWEEP_DURATION_S = 20.0
SWEEP_VELOCITY_MPS = 0.1
BELGIAN_BLOCK_SPEED_MPS = 30 / 3.6
"""30 km/h: a durability-track speed over pavé, 1.2 s for the 10 m patch."""
LEAD_S = 0.5
"""Flat road before and after a measured patch: the car starts and ends at rest at design position."""


def road_drive(name: str, time_s: np.ndarray, road_m: np.ndarray) -> Drive:
    """A drive with the road ``road_m`` (n,) under every wheel and no body loads."""
    zeros = np.zeros_like(time_s)
    return Drive(name, time_s, np.repeat(np.asarray(road_m, dtype=float)[:, None], 4, axis=1), zeros, zeros, zeros)


def _time_s(duration_s: float, dt_s: float) -> np.ndarray:
    return np.arange(int(round(duration_s / dt_s)) + 1) * dt_s


def sine_drive(
    frequency_hz: float = PAPER_SINE_HZ,
    amplitude_m: float = PAPER_SINE_AMPLITUDE_M,
    duration_s: float = PAPER_SINE_DURATION_S,
    *,
    fade_s: float = SINE_FADE_S,
    dt_s: float = DT_S,
) -> Drive:
    """A sine road r = A(t) sin(2 pi f t) (the paper's input by default), A rising from 0 to ``amplitude_m`` as
    half a cosine over ``fade_s``."""
    time_s = _time_s(duration_s, dt_s)
    fade = 0.5 * (1 - np.cos(np.pi * np.clip(time_s / fade_s, 0.0, 1.0))) if fade_s > 0 else 1.0
    road = amplitude_m * fade * np.sin(2 * np.pi * frequency_hz * time_s)
    return road_drive(f"sine_{frequency_hz:g}hz", time_s, road)


def swept_sine_drive(
    start_hz: float = SWEEP_HZ[0],
    stop_hz: float = SWEEP_HZ[1],
    duration_s: float = SWEEP_DURATION_S,
    *,
    velocity_mps: float = SWEEP_VELOCITY_MPS,
    dt_s: float = DT_S,
) -> Drive:
    """A logarithmic sweep f(t) = f0 (f1 / f0)^(t / T) whose displacement amplitude is velocity / (2 pi f(t))."""
    time_s = _time_s(duration_s, dt_s)
    rate = np.log(stop_hz / start_hz) / duration_s
    frequency_hz = start_hz * np.exp(rate * time_s)
    phase = 2 * np.pi * start_hz * np.expm1(rate * time_s) / rate
    road = velocity_mps / (2 * np.pi * frequency_hz) * np.sin(phase)
    return road_drive(f"swept_sine_{start_hz:g}_{stop_hz:g}hz", time_s, road)


def lap_road_drive() -> Drive:
    """The default lap's front-left road under every wheel, without its body loads."""
    lap = default_lap()
    return road_drive("lap_road", lap.time_s, lap.road_m[:, 0])


def belgian_block_drive(
    path: Path, *, speed_mps: float = BELGIAN_BLOCK_SPEED_MPS, lateral_m: float = 0.0, dt_s: float = DT_S
) -> Drive:
    """The measured road of an OpenCRG file along the long section at ``lateral_m``, plane removed, at
    ``speed_mps``, with :data:`LEAD_S` of flat road before and after (blended over a tenth of the patch so that
    the posts are not asked for a step)."""
    _, height_m = read_crg(path).detrended().profile(lateral_m, speed_mps, dt_s)
    ramp = np.sin(np.linspace(0.0, np.pi / 2, max(2, height_m.size // 10))) ** 2
    height_m = height_m.copy()
    height_m[: ramp.size] *= ramp
    height_m[-ramp.size :] *= ramp[::-1]
    lead = np.zeros(int(round(LEAD_S / dt_s)))
    road = np.concatenate([lead, height_m, lead])
    return road_drive(f"belgian_block_{speed_mps * 3.6:.0f}kph", np.arange(road.size) * dt_s, road)


INPUTS: dict[str, Callable[[], Drive]] = {
    "default-lap": default_lap,
    "sine": sine_drive,
    "swept-sine": swept_sine_drive,
    "lap-road": lap_road_drive,
}
"""The built-in drives by name (``python -m learn.sweep --input NAME``)."""
