"""Telemetry: the lap type, and the readers that bring logged channels onto it in SI.

A :class:`Lap` is what a data logger recorded over (part of) a run, time-first and in SI, with the
project's signs: travel > 0 in bump, a_x > 0 accelerating, a_y > 0 turning left (ISO 8855), a_z > 0 up.

:func:`read_telemetry` takes a log from file to Lap:

1. Format, by the file's first bytes: the MCAP magic, the MoTeC ``.ld`` marker 0x40, the iRacing
   ``.ibt`` header version 2, or a CSV header row (``time_s,...``: canonical; a row starting with
   ``Time``: a MoTeC i2 CSV export). Only where the bytes say nothing does the extension decide. The
   vendors' formats are read into raw channels by :mod:`replay.log_formats`; the canonical ones here.
2. Channel map (TOML, shipped in ``replay/channel_maps/``, overridable entry by entry and key by key):
   per project quantity, the source channel names to try in order, the source unit (converted to
   SI; where the file states a unit too, the two must agree), a sign, and a zero reference
   subtracted before the sign and the unit: ``SI = sign * to_si(unit) * (raw - zero)``. For travel
   the zero defaults to the median of the whole log: loggers give damper positions, the rig wants
   travel from the design position, and the median is the best stand-in a log has (give a number,
   the static position read off the car, where it is known). Canonical files use the project's names.
3. NaN runs up to :data:`MAX_GAP_S` are bridged linearly with a warning; longer ones are an error.
4. One resampling, onto a uniform grid of step ``dt_s`` from the log's start: a channel faster than
   ``1/dt_s`` is first low-passed (zero-phase 4th-order Butterworth at 0.4/dt_s, ``sosfiltfilt``),
   then every channel goes through a not-a-knot cubic spline (C2, exact at the samples, keeps the
   amplitude and phase of a well-sampled signal; it may overshoot a step by a few percent). A
   channel already on the grid is taken as is. Lap numbers are held, not interpolated.
5. Lap markers give ``lap_number``, the first of :data:`MARKERS` the map names and the log has:
   a lap-number channel as logged; else crossings (numbered from 0, the log's start, +1 at each)
   from beacon pulses (or a MoTeC CSV's "Beacon Markers"), from a running lap time (the lap began
   at t - lap time), or from lap-distance resets (back-extrapolated to distance 0).

:func:`split_laps` and :func:`select_lap` cut a Lap at its lap numbers; :func:`write_lap_csv` and
:func:`write_lap_mcap` store one under the project's names, and read back bit for bit.
"""

from __future__ import annotations

import csv
import dataclasses
import difflib
import json
import tomllib
import warnings
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from scipy.interpolate import CubicSpline
from scipy.signal import butter, sosfiltfilt

from replay.drive import CORNERS, MAX_STEPS, DriveError, check_steps, time_axis_problem
from replay.log_formats import (
    SUPPORTED,
    Channel,
    TelemetryError,
    csv_rows,
    detect_format,
    parse_numbers,
    read_ibt,
    read_ld,
    read_motec_csv,
)
from replay.setup import real_number
from replay.tables import Range

MAX_TRAVEL_M = 0.25
"""A suspension travel beyond this is not a race car's: most likely a unit mix-up (mm read as m)."""
RANGES = {
    **dict.fromkeys(("ax_mps2", "ay_mps2", "az_mps2"), Range(-100.0, 100.0, "m/s^2")),
    "speed_mps": Range(-2.0, 120.0, "m/s"),
    "ride_height_m": Range(-0.1, 0.5, "m"),
    "road_m": Range(-1.0, 1.0, "m"),
}
"""A race car's range of each logged quantity in SI (travel: :data:`MAX_TRAVEL_M`): about 10 g, 430 km/h (a
little below 0 at rest), ride heights from scraping to half a metre. Beyond it: a unit or channel mix-up."""

G_MPS2 = 9.80665
MAX_GAP_S = 0.05
"""NaN runs up to this long (s) are bridged linearly, with a warning; longer ones are an error."""
CHANNEL_MAPS = Path(__file__).resolve().parent / "channel_maps"
"""The shipped channel maps: motec.toml, iracing.toml, and per-car overrides to layer on top."""
DEFAULT_MAPS = {"ld": "motec.toml", "motec_csv": "motec.toml", "ibt": "iracing.toml"}

TRAVEL = tuple(f"travel_{c}_m" for c in CORNERS)
RIDE_HEIGHT = tuple(f"ride_height_{c}_m" for c in CORNERS)
ROAD = tuple(f"road_{c}_m" for c in CORNERS)
REQUIRED = ("ax_mps2", "ay_mps2", "az_mps2", "speed_mps", *TRAVEL)
MARKERS = ("lap_number", "beacon", "lap_time_s", "lap_distance_m")
"""Lap markers in the order they are tried."""
CANONICAL_COLUMNS = ("time_s", *REQUIRED, *RIDE_HEIGHT, *ROAD, "lap_number")
MCAP_TOPIC = "/telemetry"

DIMENSION = {
    **dict.fromkeys(("ax_mps2", "ay_mps2", "az_mps2"), "acceleration"),
    "speed_mps": "speed",
    **dict.fromkeys((*TRAVEL, *RIDE_HEIGHT, *ROAD, "lap_distance_m"), "length"),
    "lap_time_s": "time",
    **dict.fromkeys(("lap_number", "beacon"), "count"),
}
"""Every quantity a channel map may name, with its dimension."""
UNITS = {
    "m": ("length", 1.0),
    "mm": ("length", 1e-3),
    "cm": ("length", 1e-2),
    "in": ("length", 0.0254),
    "m/s^2": ("acceleration", 1.0),
    "m/s2": ("acceleration", 1.0),
    "m/s/s": ("acceleration", 1.0),
    "g": ("acceleration", G_MPS2),
    "m/s": ("speed", 1.0),
    "km/h": ("speed", 1 / 3.6),
    "kph": ("speed", 1 / 3.6),
    "mph": ("speed", 0.44704),
    "s": ("time", 1.0),
    "ms": ("time", 1e-3),
    "": ("count", 1.0),
}
"""Source unit (case-insensitive) -> (dimension, factor to SI)."""
SI_UNIT = {"acceleration": "m/s^2", "speed": "m/s", "length": "m", "time": "s", "count": ""}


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
        problem = time_axis_problem(time_s)
        if problem:
            raise TelemetryError(f"{src}: {problem}")
        object.__setattr__(self, "time_s", time_s)
        for name in ("ax_mps2", "ay_mps2", "az_mps2", "speed_mps"):
            values = self._same_length(name, _as_array(src, name, getattr(self, name)))
            object.__setattr__(self, name, self._in_range(name, name, values))
        travel = self._same_length("travel_m", _as_array(src, "travel_m", self.travel_m, (4,)))
        worst = np.abs(travel).max(axis=0)
        if np.any(worst > MAX_TRAVEL_M):
            c = int(np.argmax(worst))
            raise TelemetryError(
                f"{src}: travel_{CORNERS[c]}_m ({self.channel_map.get(f'travel_{CORNERS[c]}_m', 'travel')}): "
                f"expected |travel| < {MAX_TRAVEL_M} m, got {worst[c]:.3g} m: a unit mix-up (mm read as m?)"
            )
        object.__setattr__(self, "travel_m", travel)
        for name, group in (("ride_height_m", RIDE_HEIGHT), ("road_m", ROAD)):
            if getattr(self, name) is not None:
                values = self._same_length(name, _as_array(src, name, getattr(self, name), (4,)))
                for k, quantity in enumerate(group):
                    self._in_range(name, quantity, values[:, k])
                object.__setattr__(self, name, values)
        if self.lap_number is not None:
            object.__setattr__(
                self, "lap_number", self._same_length("lap_number", _as_array(src, "lap_number", self.lap_number))
            )

    def _in_range(self, kind: str, quantity: str, values: np.ndarray) -> np.ndarray:
        """``values`` of one quantity, refused (naming the source channel) outside its :data:`RANGES`."""
        limits = RANGES[kind]
        outside = np.flatnonzero(~((values >= limits.low) & (values <= limits.high)))
        if outside.size:
            i = int(outside[0])
            raise TelemetryError(
                f"{self.source}: {quantity} ({self.channel_map.get(quantity, quantity)}): expected values in {limits}, "
                f"got {values[i]:.4g} at t = {self.time_s[i]:.3f} s: a unit or channel mix-up?"
            )
        return values

    def _same_length(self, name: str, values: np.ndarray) -> np.ndarray:
        if values.shape[0] != self.time_s.size:
            raise TelemetryError(
                f"{self.source}: {name}: expected {self.time_s.size} samples like time_s, got {values.shape[0]}"
            )
        return values

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])


# --- reading -----------------------------------------------------------------------------------------------


def read_telemetry(
    path: Path | str, *, channel_map: Path | str | dict | None = None, dt_s: float = 0.001, max_steps: int = MAX_STEPS
) -> Lap:
    """Read a whole log onto a uniform grid of step ``dt_s`` (s), t = 0 at the log's start.

    Args:
        path: a MoTeC .ld or CSV export, an iRacing .ibt, or a canonical lap CSV or MCAP.
        channel_map: a TOML file or a dict of the same shape, layered on the format's shipped map
            (``CHANNEL_MAPS``): each entry's keys replace the shipped entry's. Quantities: :data:`DIMENSION`.
        dt_s: the grid step, s.
        max_steps: the most samples the grid may have (checked before it is made).

    Raises:
        TelemetryError: one line naming the file and the channel.
    """
    path = Path(path)
    if not path.is_file():
        raise TelemetryError(f"{path}: telemetry file not found")
    if not dt_s > 0:
        raise TelemetryError(f"{path}: dt_s: expected a positive step, got {dt_s}")
    if path.stat().st_size == 0:
        raise TelemetryError(f"{path}: the file is empty (0 bytes); expected a log: {SUPPORTED}")
    kind = detect_format(path)
    if kind in ("csv", "mcap"):
        columns = _columns(read_lap_csv(path) if kind == "csv" else read_lap_mcap(path))
        time_s = columns.pop("time_s")
        channels = {q: Channel(q, SI_UNIT[DIMENSION[q]], time_s, v) for q, v in columns.items()}
        default = {q: {"channels": [q], "unit": SI_UNIT[DIMENSION[q]], "zero": "none"} for q in columns}
        crossings = None
    else:
        channels, crossings = {"ld": read_ld, "ibt": read_ibt, "motec_csv": read_motec_csv}[kind](path)
        default = tomllib.loads((CHANNEL_MAPS / DEFAULT_MAPS[kind]).read_text())
    return _to_lap(path, channels, crossings, _channel_map(path, default, channel_map), dt_s, max_steps)


@dataclasses.dataclass(frozen=True)
class _Entry:
    """One channel-map entry: SI = sign * to_si(unit) * (raw - zero)."""

    channels: tuple[str, ...]
    unit: str
    sign: float
    zero: str | float


def _channel_map(source: Path, default: dict, override: Path | str | dict | None) -> dict[str, _Entry]:
    label = f"{source}: channel_map"
    if isinstance(override, (str, Path)):
        label = str(override)
        try:
            override = tomllib.loads(Path(override).read_text(encoding="utf-8-sig"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
            raise TelemetryError(f"{label}: cannot read the channel map ({err})") from None
    merged = {q: dict(e) for q, e in default.items()}
    for q, e in (override or {}).items():
        if not isinstance(e, dict):
            raise TelemetryError(f"{label}: {q}: expected a table (channels, unit, sign, zero), got {e!r}")
        merged[q] = {**merged.get(q, {}), **e}
    return {q: _entry(label, q, e) for q, e in merged.items()}


def _entry(label: str, q: str, e: dict) -> _Entry:
    where = f"{label}: {q}"
    if q not in DIMENSION:
        raise TelemetryError(f"{where}: unknown quantity; expected one of {', '.join(DIMENSION)}")
    extra = set(e) - {"channels", "unit", "sign", "zero"}
    if extra:
        raise TelemetryError(f"{where}: unknown key(s) {', '.join(sorted(extra))}; expected channels, unit, sign, zero")
    channels = e.get("channels")
    channels = (channels,) if isinstance(channels, str) else tuple(channels) if isinstance(channels, list) else ()
    if not channels or not all(isinstance(c, str) and c for c in channels):
        raise TelemetryError(f"{where}: channels: expected a name or a list of names, got {e.get('channels')!r}")
    dim = DIMENSION[q]
    unit = e.get("unit", SI_UNIT[dim])
    if not isinstance(unit, str) or UNITS.get(unit.lower(), ("",))[0] != dim:
        known = ", ".join(repr(u) for u, (d, _) in UNITS.items() if d == dim)
        raise TelemetryError(
            f"{where}: unit: expected {'an' if dim[0] in 'aeiou' else 'a'} {dim} unit ({known}), got {unit!r:.40}"
        )
    sign = e.get("sign", 1)
    if sign not in (1, -1) or isinstance(sign, bool):
        raise TelemetryError(f"{where}: sign: expected 1 or -1, got {sign!r}")
    zero = e.get("zero", "median" if q in TRAVEL else "none")
    if zero not in ("median", "none") and real_number(zero) is None:
        raise TelemetryError(f'{where}: zero: expected "median", "none" or a number (source unit), got {zero!r}')
    return _Entry(channels, unit, float(sign), zero if zero in ("median", "none") else real_number(zero))


def _to_lap(source: Path, channels: dict, crossings, cmap: dict[str, _Entry], dt_s: float, max_steps: int) -> Lap:
    picked = {
        q: next((channels[c] for c in cmap[q].channels if c in channels), None) if q in cmap else None
        for q in (*REQUIRED, *RIDE_HEIGHT, *ROAD)
    }
    missing = [q for q in REQUIRED if picked[q] is None]
    if missing:
        raise TelemetryError(_missing_message(source, channels, cmap, missing))
    for group in (RIDE_HEIGHT, ROAD):
        absent = [q for q in group if picked[q] is None]
        if 0 < len(absent) < 4:
            found = ", ".join(picked[q].name for q in group if picked[q] is not None)
            warnings.warn(
                f"{source}: {found} found but not {', '.join(cmap[q].channels[0] for q in absent)}: "
                f"{group[0].replace('_fl', '_*')} left out (all four corners or none)",
                stacklevel=3,
            )
            picked.update(dict.fromkeys(group))
    used = {q: ch for q, ch in picked.items() if ch is not None}
    start = max(ch.time_s[0] for ch in used.values())
    end = min(ch.time_s[-1] for ch in used.values())
    try:
        n_grid = check_steps(end - start, dt_s, max_steps)
    except DriveError as err:
        raise TelemetryError(f"{source}: {err}") from None
    grid = start + np.arange(n_grid) * dt_s
    si = {q: _on_grid(ch.time_s, _si(source, q, ch, cmap[q]), grid, dt_s) for q, ch in used.items()}
    lap_number, marker = _lap_numbers(source, channels, crossings, cmap, grid, dt_s)

    def corners(group):
        return np.column_stack([si[q] for q in group]) if group[0] in si else None

    return Lap(
        source=str(source),
        time_s=grid - start,
        ax_mps2=si["ax_mps2"],
        ay_mps2=si["ay_mps2"],
        az_mps2=si["az_mps2"],
        speed_mps=si["speed_mps"],
        travel_m=corners(TRAVEL),
        ride_height_m=corners(RIDE_HEIGHT),
        road_m=corners(ROAD),
        lap_number=lap_number,
        channel_map={q: ch.name for q, ch in used.items()} | ({"lap_number": marker} if marker else {}),
        units={q: cmap[q].unit for q in used},
    )


def _missing_message(source: Path, channels: dict, cmap: dict[str, _Entry], missing: list[str]) -> str:
    names = sorted(channels)
    tried = [f"{q} ({' or '.join(cmap[q].channels) if q in cmap else 'not in the channel map'})" for q in missing]
    close = [
        f"{wanted} ~ {', '.join(near)}"
        for q in missing
        for wanted in (cmap[q].channels if q in cmap else ())
        if (near := difflib.get_close_matches(wanted, names, n=3, cutoff=0.6))
    ]
    return (
        f"{source}: missing required channels: {'; '.join(tried)}"
        + (f"; closest names in the file: {'; '.join(close)}" if close else "")
        + f"; the file has {len(names)} channels: {', '.join(names)}"
    )


def _si(source: Path, q: str, ch: Channel, entry: _Entry) -> np.ndarray:
    unit = UNITS[entry.unit.lower()]
    stated = UNITS.get(ch.unit.strip().lower())
    if ch.unit.strip() and stated is not None and stated != unit:
        raise TelemetryError(
            f"{source}: {ch.name}: the file gives the unit [{ch.unit}], the channel map says [{entry.unit}] for {q}"
        )
    values = _bridge_gaps(source, ch)
    zero = float(np.median(values)) if entry.zero == "median" else 0.0 if entry.zero == "none" else entry.zero
    return entry.sign * unit[1] * (values - zero)


def _bridge_gaps(source: Path, ch: Channel) -> np.ndarray:
    bad = ~np.isfinite(ch.values)
    if not bad.any():
        return ch.values
    edges = np.diff(np.r_[0, bad.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    period_s = float(np.median(np.diff(ch.time_s)))
    long = np.flatnonzero((stops - starts) * period_s > MAX_GAP_S + 1e-9)
    if long.size or bad.all():
        i, j = (starts[long[0]], stops[long[0]]) if long.size else (0, bad.size)
        raise TelemetryError(
            f"{source}: {ch.name}: {j - i} NaN samples ({(j - i) * period_s:.3g} s) from t = {ch.time_s[i]:.3f} s; "
            f"only gaps up to {MAX_GAP_S * 1e3:.0f} ms are bridged"
        )
    warnings.warn(
        f"{source}: {ch.name}: bridged {bad.sum()} NaN sample(s) in {starts.size} gap(s) of up to "
        f"{MAX_GAP_S * 1e3:.0f} ms",
        stacklevel=4,
    )
    return np.interp(ch.time_s, ch.time_s[~bad], ch.values[~bad])


def _on_grid(time_s: np.ndarray, values: np.ndarray, grid: np.ndarray, dt_s: float, *, hold=False) -> np.ndarray:
    if time_s.size == grid.size and np.allclose(time_s, grid, rtol=0, atol=1e-6 * dt_s):
        return values
    if hold:
        return values[np.clip(np.searchsorted(time_s, grid + 1e-6 * dt_s, side="right") - 1, 0, None)]
    rate_hz = 1.0 / float(np.median(np.diff(time_s)))
    if rate_hz * dt_s > 1 + 1e-6:
        values = sosfiltfilt(butter(4, 0.4 / dt_s, fs=rate_hz, output="sos"), values)
    return CubicSpline(time_s, values)(grid)


def _lap_numbers(source, channels, crossings, cmap, grid, dt_s) -> tuple[np.ndarray | None, str | None]:
    for q in MARKERS:
        if q == "beacon" and crossings is not None:
            return np.searchsorted(crossings, grid, side="right").astype(float), "Beacon Markers"
        ch = next((channels[c] for c in cmap[q].channels if c in channels), None) if q in cmap else None
        if ch is None:
            continue
        t, v = ch.time_s, _si(source, q, ch, cmap[q])
        if q == "lap_number":
            return _on_grid(t, v, grid, dt_s, hold=True), ch.name
        if q == "beacon":  # a pulse: rising from 0
            at = t[np.flatnonzero((v[1:] != 0) & (v[:-1] == 0)) + 1]
        elif q == "lap_time_s":  # the lap began at t - lap time; a new lap where that moves by over 1 s
            began, timing = t - v, v > 0
            same = np.r_[False, timing[:-1]] & (np.abs(np.diff(began, prepend=began[0])) < 1.0)
            at = began[timing & ~same]
        else:  # lap distance: a reset, back to distance 0 at the pace of the next sample
            i = np.flatnonzero(np.diff(v) < -0.5 * (v.max() - v.min())) + 1
            j = np.minimum(i + 1, v.size - 1)
            with np.errstate(divide="ignore", invalid="ignore"):
                at = t[i] - np.where(v[j] > v[i], v[i] * (t[j] - t[i]) / (v[j] - v[i]), 0.0)
        return np.searchsorted(np.sort(at), grid, side="right").astype(float), ch.name
    return None, None


# --- canonical files ---------------------------------------------------------------------------------------


def _columns(lap: Lap) -> dict[str, np.ndarray]:
    """The lap's channels under the project's (canonical) column names, in :data:`CANONICAL_COLUMNS` order."""
    columns = {"time_s": lap.time_s, "ax_mps2": lap.ax_mps2, "ay_mps2": lap.ay_mps2, "az_mps2": lap.az_mps2}
    columns["speed_mps"] = lap.speed_mps
    for names, values in ((TRAVEL, lap.travel_m), (RIDE_HEIGHT, lap.ride_height_m), (ROAD, lap.road_m)):
        if values is not None:
            columns.update(zip(names, values.T, strict=True))
    if lap.lap_number is not None:
        columns["lap_number"] = lap.lap_number
    return columns


def _lap_from_columns(source: Path, columns: dict[str, np.ndarray]) -> Lap:
    unknown = [c for c in columns if c not in CANONICAL_COLUMNS]
    missing = [c for c in ("time_s", *REQUIRED) if c not in columns]
    if unknown or missing:
        raise TelemetryError(
            f"{source}: expected the columns {', '.join(CANONICAL_COLUMNS)} (ride_height_*, road_*, lap_number "
            f"optional), got {', '.join(unknown)} unknown, {', '.join(missing) or 'none'} missing"
        )

    def corners(group):
        absent = [c for c in group if c not in columns]
        if 0 < len(absent) < 4:
            raise TelemetryError(f"{source}: {', '.join(absent)} missing: all four corners or none")
        return None if absent else np.column_stack([columns[c] for c in group])

    for name, values in columns.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise TelemetryError(f"{source}: {name}: expected finite values, got {values[bad[0]]} at sample {bad[0]}")
    quantities = [c for c in columns if c != "time_s"]
    return Lap(
        source=str(source),
        time_s=columns["time_s"],
        ax_mps2=columns["ax_mps2"],
        ay_mps2=columns["ay_mps2"],
        az_mps2=columns["az_mps2"],
        speed_mps=columns["speed_mps"],
        travel_m=corners(TRAVEL),
        ride_height_m=corners(RIDE_HEIGHT),
        road_m=corners(ROAD),
        lap_number=columns.get("lap_number"),
        channel_map={q: q for q in quantities},
        units={q: SI_UNIT[DIMENSION[q]] for q in quantities},
    )


def write_lap_csv(lap: Lap, path: Path | str) -> None:
    """Write the canonical lap CSV (header of :data:`CANONICAL_COLUMNS`, floats at repr precision)."""
    path = Path(path)
    columns = _columns(lap)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        writer.writerows(zip(*(v.tolist() for v in columns.values()), strict=True))
    tmp.replace(path)


def read_lap_csv(path: Path | str) -> Lap:
    """Read a canonical lap CSV as written: no resampling, the floats as stored."""
    path = Path(path)
    rows = csv_rows(path)
    header = [c.strip() for c in rows[0]] if rows else []
    if not header or header[0] != "time_s":
        raise TelemetryError(f"{path}: not a canonical lap CSV: expected a header row starting with time_s")
    values = parse_numbers(path, rows[1:], 2, len(header), header)
    return _lap_from_columns(path, {name: values[:, k] for k, name in enumerate(header)})


def write_lap_mcap(lap: Lap, path: Path | str) -> None:
    """Write the canonical lap MCAP: one JSON message per sample on ``/telemetry`` (JSON schema), zstd chunks."""
    path = Path(path)
    columns = _columns(lap)
    schema = {"type": "object", "properties": dict.fromkeys(columns, {"type": "number"}), "required": list(columns)}
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(library="sevenpost")
        schema_id = writer.register_schema("sevenpost.Telemetry", "jsonschema", json.dumps(schema).encode())
        channel_id = writer.register_channel(MCAP_TOPIC, "json", schema_id)
        for k, row in enumerate(zip(*(v.tolist() for v in columns.values()), strict=True)):
            ns = round((row[0] - lap.time_s[0]) * 1e9)
            writer.add_message(channel_id, ns, json.dumps(dict(zip(columns, row, strict=True))).encode(), ns, k)
        writer.finish()
    tmp.replace(path)


def read_lap_mcap(path: Path | str) -> Lap:
    """Read a canonical lap MCAP as written: no resampling, the floats as stored."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            rows = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[MCAP_TOPIC])]
    except Exception as err:  # noqa: BLE001 - McapError, struct.error, and the decompressors' own (zstandard, lz4)
        raise TelemetryError(f"{path}: cannot read as MCAP ({type(err).__name__}: {err})") from None
    if not rows:
        raise TelemetryError(f"{path}: no messages on {MCAP_TOPIC}")
    names = list(rows[0])
    odd = next((k for k, row in enumerate(rows) if list(row) != names), None)
    if odd is not None:
        raise TelemetryError(f"{path}: {MCAP_TOPIC}: message {odd} has the fields {list(rows[odd])}, expected {names}")
    return _lap_from_columns(path, {name: np.array([row[name] for row in rows], dtype=float) for name in names})


# --- laps --------------------------------------------------------------------------------------------------


def split_laps(lap: Lap) -> list[tuple[int, Lap]]:
    """The log cut at its lap numbers: ``(number, lap)`` in log order, times as in the log.

    Each lap runs from its first sample to the next lap's first (shared), so ``duration_s`` is the lap
    time; the first and the last are partial (out-lap, in-lap): no marker bounds them on one side.
    """
    if lap.lap_number is None:
        raise TelemetryError(
            f"{lap.source}: lap_number: no lap markers in this log ({', '.join(MARKERS)}): cannot split laps"
        )
    number = lap.lap_number
    starts = np.flatnonzero(np.r_[True, number[1:] != number[:-1]])
    stops = np.r_[starts[1:] + 1, number.size]
    return [(int(number[i]), _cut(lap, i, j)) for i, j in zip(starts, stops, strict=True) if j - i >= 2]


def select_lap(lap: Lap, number: int | None = None, *, min_duration_s: float = 5.0) -> Lap:
    """One lap, time shifted to start at 0: ``number``, or by default the fastest complete lap.

    Complete: bounded by lap markers on both sides (not the first or last of :func:`split_laps`). By
    default laps shorter than ``min_duration_s`` (marker glitches) are passed over; asked for by
    number, a lap that short is an error. A log without lap markers is taken as one lap, whole.
    """
    if lap.lap_number is None and number is None:
        if lap.duration_s < min_duration_s:
            raise TelemetryError(f"{lap.source}: {lap.duration_s:.3f} s of log, shorter than {min_duration_s} s")
        return dataclasses.replace(lap, time_s=lap.time_s - lap.time_s[0])
    laps = split_laps(lap)
    listing = ", ".join(
        f"{k} ({p.duration_s:.3f} s{', partial' if i in (0, len(laps) - 1) else ''})" for i, (k, p) in enumerate(laps)
    )
    if number is None:
        complete = [p for _, p in laps[1:-1] if p.duration_s >= min_duration_s]
        if not complete:
            raise TelemetryError(
                f"{lap.source}: no complete lap of at least {min_duration_s} s; the log has laps {listing}"
            )
        chosen = min(complete, key=lambda p: p.duration_s)
    else:
        chosen = next((p for k, p in laps if k == number), None)
        if chosen is None:
            raise TelemetryError(f"{lap.source}: lap {number}: no such lap; the log has laps {listing}")
        if chosen.duration_s < min_duration_s:
            raise TelemetryError(
                f"{lap.source}: lap {number}: {chosen.duration_s:.3f} s, "
                f"shorter than min_duration_s = {min_duration_s} s"
            )
    return dataclasses.replace(chosen, time_s=chosen.time_s - chosen.time_s[0])


def _cut(lap: Lap, start: int, stop: int) -> Lap:
    def part(values):
        return None if values is None else values[start:stop]

    return dataclasses.replace(
        lap,
        time_s=part(lap.time_s),
        ax_mps2=part(lap.ax_mps2),
        ay_mps2=part(lap.ay_mps2),
        az_mps2=part(lap.az_mps2),
        speed_mps=part(lap.speed_mps),
        travel_m=part(lap.travel_m),
        ride_height_m=part(lap.ride_height_m),
        road_m=part(lap.road_m),
        lap_number=np.full(stop - start, lap.lap_number[start]),
    )
