"""Telemetry: from a log file to a :class:`replay.logged_lap.Lap` in SI, and the lap cut out of it.

:func:`read_telemetry` takes a log from file to Lap:

1. Format (:data:`FORMATS`, the registry), by the file's first bytes: the MCAP magic, the MoTeC ``.ld``
   marker 0x40, the iRacing ``.ibt`` header version 2, or a CSV header row (``time_s,...``: canonical; a
   row starting with ``Time``: a MoTeC i2 CSV export). Only where the bytes say nothing does the
   extension decide. The vendors' formats are read into raw channels by :mod:`replay.log_formats`, the
   project's own by :mod:`replay.logged_lap`.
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

:func:`split_laps` and :func:`select_lap` cut a Lap at its lap numbers.
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, sosfiltfilt

from replay import log_formats
from replay.drive import MAX_STEPS, DriveError, check_steps
from replay.log_formats import Channel, TelemetryError, read_ibt, read_ld, read_motec_csv
from replay.logged_lap import (
    DIMENSION,
    REQUIRED,
    RIDE_HEIGHT,
    ROAD,
    SI_UNIT,
    TRAVEL,
    Lap,
    lap_channels,
    read_lap_csv,
    read_lap_mcap,
)
from replay.tables import real_number

G_MPS2 = 9.80665
MAX_GAP_S = 0.05
"""NaN runs up to this long (s) are bridged linearly, with a warning; longer ones are an error."""
CHANNEL_MAPS = Path(__file__).resolve().parent / "channel_maps"
"""The shipped channel maps: motec.toml, iracing.toml, and per-car overrides to layer on top."""

MARKERS = ("lap_number", "beacon", "lap_time_s", "lap_distance_m")
"""Lap markers in the order they are tried."""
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
# --- formats ----------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class LogFormat:
    """A log format: how its first bytes tell it, the extension that decides where they say nothing, its
    reader (file -> raw channels and, where the format has them, lap-crossing times) and the channel map
    shipped for it in :data:`CHANNEL_MAPS` (None: the project's own names, in SI). A new format is one entry
    of :data:`FORMATS` and, where it has vendor names, one channel map."""

    description: str
    sniff: Callable[[bytes], bool]
    read: Callable[[Path], tuple[dict[str, Channel], np.ndarray | None]]
    channel_map: str | None
    extension: str | None = None


def _canonical(read_lap: Callable[[Path], Lap]) -> Callable[[Path], tuple[dict[str, Channel], None]]:
    return lambda path: (lap_channels(read_lap(path)), None)


FORMATS = (
    LogFormat("MoTeC i2 .ld", log_formats.is_ld, read_ld, "motec.toml", ".ld"),
    LogFormat("iRacing .ibt", log_formats.is_ibt, read_ibt, "iracing.toml", ".ibt"),
    LogFormat("canonical lap MCAP", log_formats.is_mcap, _canonical(read_lap_mcap), None, ".mcap"),
    LogFormat("canonical lap CSV (time_s,...)", log_formats.is_canonical_csv, _canonical(read_lap_csv), None),
    LogFormat("MoTeC i2 CSV export", log_formats.is_motec_csv, read_motec_csv, "motec.toml", ".csv"),
)
"""Every log format read, in the order their first bytes are tried."""
SUPPORTED = ", ".join(f.description for f in FORMATS)


def detect_format(path: Path) -> LogFormat:
    """The format of ``path`` by its first bytes; where they say nothing, by its extension."""
    with path.open("rb") as f:
        head = f.read(4096)
    found = next((f for f in FORMATS if f.sniff(head)), None)
    found = found or next((f for f in FORMATS if f.extension == path.suffix.lower()), None)
    if found is None:
        raise TelemetryError(f"{path}: unknown telemetry format (first bytes {head[:8]!r}); supported: {SUPPORTED}")
    return found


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
    log_format = detect_format(path)
    channels, crossings = log_format.read(path)
    if log_format.channel_map is None:  # the project's own names, in SI
        default = {q: {"channels": [q], "unit": ch.unit, "zero": "none"} for q, ch in channels.items()}
    else:
        default = tomllib.loads((CHANNEL_MAPS / log_format.channel_map).read_text())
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
