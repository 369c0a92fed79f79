"""Telemetry: the lap type, and the readers that bring logged channels onto it in SI.

A :class:`Lap` is what a data logger recorded over (part of) a run, time-first and in SI, with the
project's signs: travel > 0 in bump, a_x > 0 accelerating, a_y > 0 turning left (ISO 8855).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from replay.drive import CORNERS

MAX_TRAVEL_M = 0.25
"""A suspension travel beyond this is not a race car's: most likely a unit mix-up (mm read as m)."""


class TelemetryError(ValueError):
    """Bad telemetry: the message names the file and the channel, what was expected and what came in."""


def _as_array(source: str, name: str, values, shape_tail=()) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 1 + len(shape_tail) or array.shape[1:] != shape_tail:
        raise TelemetryError(
            f"{source}: {name}: expected shape (n{''.join(f', {k}' for k in shape_tail)}), got {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        index = int(np.flatnonzero(~np.isfinite(array.reshape(array.shape[0], -1)).any(axis=1))[0])
        raise TelemetryError(f"{source}: {name}: expected finite values, got {array[index]} at sample {index}")
    return array


@dataclasses.dataclass(frozen=True)
class Lap:
    """Logged channels on one time base, SI.

    Attributes:
        source: the file it came from (appears in every error).
        time_s: (n,), strictly increasing.
        ax_mps2, ay_mps2, az_mps2, speed_mps: (n,) body accelerations (a_z about 0 at rest, not g) and speed.
        travel_m: (n, 4), suspension (wheel) travel fl, fr, rl, rr, > 0 in bump.
        ride_height_m: (n, 4) or None, where logged.
        road_m: (n, 4) or None: the road under each wheel, where known (a synthetic lap).
        lap_number: (n,) or None: which lap each sample belongs to, where the logger marks laps.
        channel_map: project quantity -> the source's channel name it was read from.
        units: project quantity -> the source's unit it was converted from.
    """

    source: str
    time_s: np.ndarray
    ax_mps2: np.ndarray
    ay_mps2: np.ndarray
    az_mps2: np.ndarray
    speed_mps: np.ndarray
    travel_m: np.ndarray
    ride_height_m: np.ndarray | None = None
    road_m: np.ndarray | None = None
    lap_number: np.ndarray | None = None
    channel_map: dict[str, str] = dataclasses.field(default_factory=dict)
    units: dict[str, str] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        src = self.source
        time_s = _as_array(src, "time_s", self.time_s)
        if time_s.size < 2:
            raise TelemetryError(f"{src}: time_s: expected at least 2 samples, got {time_s.size}")
        steps = np.diff(time_s)
        if np.any(steps <= 0):
            i = int(np.flatnonzero(steps <= 0)[0])
            raise TelemetryError(
                f"{src}: time_s: expected strictly increasing time, got {time_s[i]:g} then {time_s[i + 1]:g} s "
                f"at samples {i}-{i + 1}"
            )
        object.__setattr__(self, "time_s", time_s)
        for name in ("ax_mps2", "ay_mps2", "az_mps2", "speed_mps"):
            object.__setattr__(self, name, self._same_length(name, _as_array(src, name, getattr(self, name))))
        travel = self._same_length("travel_m", _as_array(src, "travel_m", self.travel_m, (4,)))
        worst = np.abs(travel).max(axis=0)
        if np.any(worst > MAX_TRAVEL_M):
            c = int(np.argmax(worst))
            raise TelemetryError(
                f"{src}: travel_{CORNERS[c]}_m ({self.channel_map.get(f'travel_{CORNERS[c]}_m', 'travel')}): "
                f"expected |travel| < {MAX_TRAVEL_M} m, got {worst[c]:.3g} m: a unit mix-up (mm read as m?)"
            )
        object.__setattr__(self, "travel_m", travel)
        for name in ("ride_height_m", "road_m"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, self._same_length(name, _as_array(src, name, getattr(self, name), (4,))))
        if self.lap_number is not None:
            object.__setattr__(
                self, "lap_number", self._same_length("lap_number", _as_array(src, "lap_number", self.lap_number))
            )

    def _same_length(self, name: str, values: np.ndarray) -> np.ndarray:
        if values.shape[0] != self.time_s.size:
            raise TelemetryError(
                f"{self.source}: {name}: expected {self.time_s.size} samples like time_s, got {values.shape[0]}"
            )
        return values

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])
