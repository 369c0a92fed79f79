"""Recordings of a replay: rerun ``.rrd``, MCAP, the response as parquet, a JSON summary, and its figures.

Every file is written under a temporary name in its own folder and renamed when complete, so a
reader never sees half a file. :func:`write_all` writes them together or none of them.

Decimation: the parquet file keeps every output step. The MCAP topics (``every``) keep by default
the steps nearest :data:`replay.output.rerun_view.RECORDING_RATE_HZ`, as the rerun 3D rig does
(:mod:`replay.output.rerun_view`): above the body modes and the wheel hop, where an MCAP message per
integration step would make a lap's file many times larger and slower to write (docs/results.md).
Decimation is plain sampling (no anti-alias filter), so the values equal the response's at those steps.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from mcap.writer import CompressionType, Writer

from replay.conventions import CORNERS
from replay.engine.platform import platform_metrics
from replay.engine.response import BODY_BAND_HZ, MID_BAND_HZ, WHEEL_HOP_BAND_HZ, Response, spectra, summary_metrics
from replay.files import append_suffix, atomic_path, write_png
from replay.output.rerun_view import CORNER_COLORS, CarGeometry, check_every, recording_every, write_rrd

INPUT_CHANNELS = ("time_s", *(f"road_{c}_m" for c in CORNERS), "ax_mps2", "ay_mps2", "speed_mps")
"""Channels of the MCAP ``/inputs`` topic; ``/response`` carries ``time_s`` and all the others."""
UNITS = {"s": "s", "m": "m", "rad": "rad", "n": "N", "mps": "m/s", "mps2": "m/s^2"}
"""Unit by channel-name suffix."""
OUTPUT_SUFFIXES = {
    "rrd": ".rrd",
    "mcap": ".mcap",
    "parquet": ".response.parquet",
    "summary": ".summary.json",
    "spectra": ".spectra.png",
}
SPECTRA_MAX_HZ = 40.0
SPECTRA_PANELS = {
    "roll and pitch": ("roll_rad", "pitch_rad"),
    "heave": ("heave_m",),
    "travel": tuple(f"travel_{c}_m" for c in CORNERS),
    "tyre load": tuple(f"tyre_load_{c}_n" for c in CORNERS),
    "weight transfer": ("weight_transfer_n",),
}
"""Panels of a replay's ``spectra.png``: label -> channels of one plotted unit."""
PLOT_UNITS = {"rad": ("deg", float(np.degrees(1.0))), "m": ("mm", 1e3)}
"""Plotted unit and factor from SI by channel-name suffix, where an engineer reads another than SI."""
BANDS = {
    "body band": (BODY_BAND_HZ, "tab:blue", 0.08),
    "mid band (roll mode)": (MID_BAND_HZ, "tab:green", 0.06),
    "wheel-hop band": (WHEEL_HOP_BAND_HZ, "tab:red", 0.08),
}
"""The shaded bands of a spectra plot: label -> (band, colour, alpha)."""


def _unit(channel: str) -> str:
    return UNITS.get(channel.rsplit("_", 1)[-1], "")


def write_parquet(path: str | Path, response: Response) -> None:
    """Write every response channel as a float64 column, one row per output step."""
    table = pa.table({name: pa.array(values, type=pa.float64()) for name, values in response.channels().items()})
    with atomic_path(Path(path)) as tmp:
        pq.write_table(table, tmp)


def channel_units(names) -> dict[str, str]:
    """The unit of each channel (and of its RMS, peak and band RMS), from its name's suffix: ``roll_rad`` -> rad."""
    return {name: _unit(name) for name in names}


def write_summary_json(
    path: str | Path,
    *,
    setup_name: str,
    setup_scalars: dict[str, float],
    response: Response,
    drive: dict | None = None,
    car: dict | None = None,
) -> None:
    """Write the setup name, its scalar parameters (units in their names), the drive it ran on and the car where
    given (:meth:`replay.road.drive.Drive.record`; :meth:`replay.full_car.car.Car.identity`), each channel's RMS,
    peak and band RMS (:func:`replay.engine.response.summary_metrics`), and beside them ``units``: each channel's
    unit, and ``platform``: the aero platform and grip numbers (:func:`replay.engine.platform.platform_metrics`), as
    JSON."""
    metrics = summary_metrics(response)
    summary = {
        "setup_name": setup_name,
        "setup_scalars": {name: float(value) for name, value in setup_scalars.items()},
        "drive": drive,
        **({"car": car} if car is not None else {}),
        "metrics": metrics,
        "platform": platform_metrics(response),
        "units": channel_units(metrics),
    }
    with atomic_path(Path(path)) as tmp:
        tmp.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")


def format_summary_table(metrics: dict[str, dict[str, float]]) -> str:
    """Render :func:`replay.engine.response.summary_metrics` as an aligned plain-text table."""
    columns = {
        "rms": "rms",
        "peak": "peak",
        "body_band_rms": "rms_0-5Hz",
        "mid_band_rms": "rms_5-10Hz",
        "wheel_hop_band_rms": "rms_10-30Hz",
    }
    width = max([len("channel"), *map(len, metrics)])
    lines = [f"{'channel':<{width}}  {'unit':<5}" + "".join(f"  {label:>12}" for label in columns.values())]
    for name, m in metrics.items():
        lines.append(f"{name:<{width}}  {_unit(name):<5}" + "".join(f"  {m[key]:>12.5g}" for key in columns))
    return "\n".join(lines)


def plotted_unit(channel: str) -> tuple[str, float]:
    """(unit, factor from SI) in which a plot draws ``channel``: degrees and mm where SI has rad and m."""
    suffix = channel.rsplit("_", 1)[-1]
    return PLOT_UNITS.get(suffix, (UNITS.get(suffix, ""), 1.0))


def write_spectra_png(
    path: str | Path,
    responses: dict,
    panels: dict[str, tuple[str, ...]] = SPECTRA_PANELS,
    *,
    title: str = "power spectra",
    styles: dict[str, tuple[str, str]] | None = None,
) -> None:
    """PNG of the Welch PSDs (:func:`replay.engine.response.spectra`) of each panel's channels, angles in degrees and
    lengths in mm (:func:`plotted_unit`), one unit a panel, on a log frequency axis up to
    :data:`SPECTRA_MAX_HZ` with the body, mid and wheel-hop bands shaded.

    Args:
        responses: name -> a response (anything with ``time_s`` and ``channels()``), overlaid; ``python -m
            replay.lap`` draws one, ``python -m learn.predict`` baseline, target and predicted.
        panels: panel label -> its channels, all of one unit.
        styles: response name -> (colour, line style); a panel of several channels colours them by channel.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    psd = {name: spectra(r, [c for names in panels.values() for c in names]) for name, r in responses.items()}
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.3 * len(panels) + 1), sharex=True, squeeze=False)
    lowest_hz = min(freq_hz[1] for spectrum in psd.values() for freq_hz, _ in spectrum.values())
    for row, (ax, (label, names)) in enumerate(zip(axes[:, 0], panels.items(), strict=True)):
        units = {plotted_unit(name) for name in names}
        if len(units) != 1:
            raise ValueError(f"spectra panel {label!r}: expected channels of one unit, got {sorted(units)}")
        [(unit, factor)] = units
        for k, name in enumerate(names):
            for who, spectrum in psd.items():
                freq_hz, power = spectrum[name]
                shown = (freq_hz > 0) & (freq_hz <= SPECTRA_MAX_HZ)
                colour, style = (styles or {}).get(who, (None, "-"))
                if len(names) > 1:
                    colour = f"C{k}"
                legend = name if len(responses) == 1 else who if len(names) == 1 else f"{who}: {name}"
                ax.loglog(freq_hz[shown], power[shown] * factor**2, style, color=colour, lw=0.9, label=legend)
        for band, ((low_hz, high_hz), colour, alpha) in BANDS.items():
            ax.axvspan(max(low_hz, lowest_hz), high_hz, color=colour, alpha=alpha, label=None if row else band)
        ax.set_ylabel(f"{label} PSD [{unit}^2/Hz]")
        ax.legend(fontsize=7, ncol=3, loc="lower left")
        ax.grid(True, which="both", alpha=0.3)
    axes[-1, 0].set_xlim(lowest_hz, SPECTRA_MAX_HZ)
    axes[-1, 0].set_xlabel("frequency [Hz]")
    fig.suptitle(title)
    fig.tight_layout()
    write_png(path, fig)
    plt.close(fig)


def _json_schema(title: str, names: list[str]) -> bytes:
    properties = {name: {"type": "number", "description": _unit(name)} for name in names}
    schema = {"title": title, "type": "object", "properties": properties, "required": names}
    return json.dumps(schema).encode()


def write_mcap(path: str | Path, response: Response, *, every: int | None = None) -> None:
    """Write ``/inputs`` and ``/response`` topics (JSON messages, zstd chunks) that Foxglove plots.

    Args:
        path: output ``.mcap``.
        response: what to write.
        every: keep every ``every``-th output step (default: :data:`replay.output.rerun_view.RECORDING_RATE_HZ`, see the
            module docstring).
    """
    every = recording_every(response) if every is None else every
    channels = response.channels()
    topics = {
        "/inputs": list(INPUT_CHANNELS),
        "/response": ["time_s", *(name for name in channels if name not in INPUT_CHANNELS)],
    }
    write_topics_mcap(path, channels, topics, every=every)


def write_topics_mcap(
    path: str | Path, channels: dict[str, np.ndarray], topics: dict[str, list[str]], *, every: int = 1
) -> None:
    """Write each topic's channels (each (n,), one of them ``time_s``) as flat JSON messages, zstd chunks."""
    check_every("every", every)
    channels = {name: np.asarray(values)[::every] for name, values in channels.items()}
    time_ns = np.round(channels["time_s"] * 1e9).astype(np.int64).tolist()
    with atomic_path(Path(path)) as tmp, tmp.open("wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start()
        for topic, names in topics.items():
            schema_id = writer.register_schema(
                f"sevenpost{topic.replace('/', '.')}", "jsonschema", _json_schema(topic, names)
            )
            channel_id = writer.register_channel(topic, "json", schema_id)
            rows = np.column_stack([channels[name] for name in names]).tolist()
            for sequence, (t_ns, row) in enumerate(zip(time_ns, rows, strict=True)):
                data = json.dumps(dict(zip(names, row, strict=True)), separators=(",", ":"), allow_nan=False)
                writer.add_message(channel_id, log_time=t_ns, data=data.encode(), publish_time=t_ns, sequence=sequence)
        writer.finish()


def write_iteration_png(
    path: str | Path,
    time_s: np.ndarray,
    measured_m: np.ndarray,
    simulated_m: np.ndarray,
    error_pct: np.ndarray,
    *,
    simulated_pass: int,
) -> None:
    """PNG of measured vs simulated travel per corner (means removed) and the error per pass.

    Args:
        time_s: (n,); measured_m: (n, 4) logged travels; simulated_m: (n, 4) the travels of pass
            ``simulated_pass`` (the best, whose drive is saved); error_pct: (n_passes, 4) band error.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    simulated = f"simulated, pass {simulated_pass} (the best: the saved drive)"
    fig, axes = plt.subplots(5, 1, figsize=(11, 13))
    for i, (ax, c) in enumerate(zip(axes[:4], CORNERS, strict=True)):
        ax.plot(time_s, 1e3 * (measured_m[:, i] - measured_m[:, i].mean()), lw=0.7, label="measured")
        ax.plot(time_s, 1e3 * (simulated_m[:, i] - simulated_m[:, i].mean()), lw=0.7, label=simulated, alpha=0.8)
        ax.set_ylabel(f"travel {c} [mm]")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[3].set_xlabel("time [s]")
    for i, c in enumerate(CORNERS):
        axes[4].semilogy(
            np.arange(error_pct.shape[0]), error_pct[:, i], "o-", color=np.array(CORNER_COLORS[c]) / 255, label=c
        )
    axes[4].axvline(simulated_pass, color="0.5", ls="--", lw=0.8, label=f"pass {simulated_pass}: drawn above")
    axes[4].set_xlabel("pass (0: loads alone on a flat road)")
    axes[4].set_ylabel("travel error in band [% RMS]")
    axes[4].legend(fontsize=8)
    axes[4].grid(True, which="both", alpha=0.3)
    fig.suptitle(f"drive-file iteration: measured vs simulated travels (pass {simulated_pass}), and convergence")
    fig.tight_layout()
    write_png(path, fig, dpi=100)
    plt.close(fig)


def write_all(
    out_dir: str | Path,
    name: str,
    response: Response,
    *,
    setup_name: str,
    setup_scalars: dict[str, float],
    car_geometry: CarGeometry,
    drive: dict | None = None,
    car: dict | None = None,
) -> dict[str, Path]:
    """Write ``<name>.rrd``, ``.mcap``, ``.response.parquet`` and ``.summary.json`` into ``out_dir``.

    All four are written into a temporary folder inside ``out_dir`` and then moved into place, so
    a failure leaves none of this call's files behind (and older files of the same name untouched
    unless the move itself fails part-way). The error is re-raised.

    Returns:
        Path of each output by kind: ``rrd``, ``mcap``, ``parquet``, ``summary``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {kind: append_suffix(out_dir / name, suffix) for kind, suffix in OUTPUT_SUFFIXES.items()}
    staging = Path(tempfile.mkdtemp(dir=out_dir, prefix=f".{name}.", suffix=".tmp"))
    moved: list[Path] = []
    try:
        write_rrd(staging / paths["rrd"].name, response, car_geometry=car_geometry)
        write_mcap(staging / paths["mcap"].name, response)
        write_parquet(staging / paths["parquet"].name, response)
        write_summary_json(
            staging / paths["summary"].name,
            setup_name=setup_name,
            setup_scalars=setup_scalars,
            response=response,
            drive=drive,
            car=car,
        )
        write_spectra_png(staging / paths["spectra"].name, {name: response}, title=f"{name}: power spectra")
        for path in paths.values():
            os.replace(staging / path.name, path)
            moved.append(path)
    except BaseException:
        for path in moved:
            path.unlink(missing_ok=True)
        raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return paths
