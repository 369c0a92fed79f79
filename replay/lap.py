"""``python -m replay.lap``: replay one lap on the virtual seven-post rig and record what the car did.

With no argument it runs the embedded synthetic default lap (replay/track.py) with the baseline
setup (replay/setups/baseline.toml) and writes into ``logs/``:

- ``<name>.rrd``: rerun recording with a blueprint (3D rig beside time series); the ``view it:`` line it
  prints opens it (the ``rerun`` of this Python's environment),
- ``<name>.mcap``: input and response channels as JSON messages (Foxglove plots them),
- ``<name>.response.parquet``: one row per step (time_s, heave_m, pitch_rad, roll_rad, per corner
  road/post/wheel/travel/damper velocity/tyre load, load transfer),
- ``<name>.summary.json``: the setup's name and scalars and, per channel, RMS, peak and band RMS,
  and each channel's unit,
- ``<name>.spectra.png``: power spectra of body motion, travels, tyre loads and weight transfer,
  one panel per unit, on a log frequency axis with the three bands shaded,

and prints the summary as a table. With ``--telemetry`` it first makes the car the logged one: unless it
is given both ``--car`` and ``--setup`` (then it takes them as they are), it identifies the car from the
log's slow response (replay/identify.py, starting from the sheets it is given) and writes the identified
sheets (``<name>.car.toml``, ``<name>.setup.toml``, ``<name>.identify.json``). Then it finds, by
drive-file iteration over the whole band, the drive (road, and body loads for the slow part) under which
that car reproduces the logged damper travels, and saves it (``<name>.drive.csv``, replayable with
``--road``, ``<name>.drive.mcap``, and ``<name>.iteration.png``: measured vs simulated travels and the
convergence). Bad input exits with status 2 and one line naming what was wrong.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

from replay import drive_iteration, identify
from replay.car import DEFAULT_CAR, Car, CarError, load_car
from replay.cli import OUT_WRITTEN_INTO, Parser, bounded_number, command, folder_path
from replay.credibility import not_credible
from replay.drive import MAX_STEPS, Drive, DriveError, drive_channels, read_road_csv
from replay.files import append_suffix, output_folder
from replay.indycar.rig import PRODUCTION_STEP_S, Rig
from replay.limits import SAFE_NAME, SAFE_NAME_RULE
from replay.logged_lap import Lap
from replay.record import format_summary_table, write_all, write_iteration_png, write_topics_mcap
from replay.rerun_view import CarGeometry
from replay.response import summary_metrics
from replay.runner import DivergedError
from replay.setup import BASELINE, Setup, SetupError, load_setup
from replay.tables import TableError
from replay.telemetry import TelemetryError, read_telemetry, select_lap
from replay.track import default_lap

LOGS_DIR = Path("logs")
DRIVE_SUFFIXES = (".drive.csv", ".drive.mcap", ".iteration.png")
"""What ``--telemetry`` writes beside the replay's outputs, after the stem."""


def _step_s(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0 < value <= 0.01:
        raise argparse.ArgumentTypeError(f"expected a step in seconds, above 0 and at most 0.01, got {text!r}")
    return value


def _file_stem(text: str) -> str:
    """``--name``: the stem of every output's name, a plain file name as a sheet's name is (:data:`SAFE_NAME`)."""
    if not SAFE_NAME.fullmatch(text):
        raise argparse.ArgumentTypeError(f"expected {SAFE_NAME_RULE}, got {text!r:.80}")
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="python -m replay.lap",
        description=__doc__.split("\n\n")[0]
        + " With no argument: the embedded synthetic lap, the baseline setup, outputs in logs/.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Example: python -m replay.lap --setup my_setup.toml --duration 20 --headless",
    )
    parser.add_argument(
        "--road",
        type=Path,
        help="road-profile CSV: header time_s,road_fl_m,road_fr_m,road_rl_m,road_rr_m and optionally "
        "ax_mps2,ay_mps2,speed_mps; any sample rate (resampled to the model's step). Default: the embedded lap.",
    )
    parser.add_argument(
        "--telemetry",
        type=Path,
        help="a logged run (MoTeC .ld or CSV export, iRacing .ibt, a plain logger CSV with --channel-map, the "
        "project's lap CSV or MCAP): find the road "
        "that reproduces its damper travels (drive-file iteration), save it as <name>.drive.csv, and replay it",
    )
    parser.add_argument("--lap", type=int, help="which lap of --telemetry. Default: the fastest complete lap")
    parser.add_argument(
        "--channel-map",
        type=Path,
        help="TOML naming the log's channels, units, signs, travel zero, scale and offset (see "
        "replay/channel_maps/, docs/inputs.md). Default: the one shipped for the log's format (and car)",
    )
    parser.add_argument(
        "--setup",
        type=Path,
        help="setup sheet (TOML). With --telemetry and --car: the logged car as it is; with --telemetry alone, "
        f"where identification starts. Default: {BASELINE}",
    )
    parser.add_argument(
        "--car",
        type=Path,
        help=f"vehicle sheet (TOML): the car's fixed data; with --telemetry, see --setup. Default: {DEFAULT_CAR}",
    )
    parser.add_argument(
        "--fit-travel-gains",
        action=argparse.BooleanOptionalAction,
        help="with --telemetry, where the car is identified: the log's travels are not the wheel's (pots on the "
        "dampers): fit its travel per wheel travel per axle too (python -m replay.identify --help); by default as "
        "the channel map's [travel] table says (fit_gains = true in Calder's and iRacing's shipped maps)",
    )
    parser.add_argument(
        "--tie-rear-road",
        action="store_true",
        help="with --telemetry: the rear wheels' road is the front wheels' a wheelbase later, so that the found "
        "road is one road",
    )
    parser.add_argument(
        "--vertical-acceleration-weight",
        type=bounded_number(0, 100, "a weight"),
        default=0.0,
        metavar="W",
        help="with --telemetry, where the log has a vertical acceleration: match the body heave it integrates to as "
        "well, a metre of it as W metres of travel. Default: %(default)s (off)",
    )
    parser.add_argument("--out", type=folder_path, default=LOGS_DIR, help=f"{OUT_WRITTEN_INTO}. Default: %(default)s")
    parser.add_argument("--duration", type=float, help="replay only the first S seconds of the lap")
    parser.add_argument(
        "--max-steps", type=int, default=MAX_STEPS, help="refuse a drive longer than N steps (%(default)s)"
    )
    parser.add_argument(
        "--step",
        type=_step_s,
        help="integration step S in seconds (to check convergence). Default: the "
        f"production step, {PRODUCTION_STEP_S:g} s",
    )
    parser.add_argument("--name", type=_file_stem, help="output file stem, a plain file name. Default: <lap>_<setup>")
    parser.add_argument(
        "--headless",
        action="store_true",
        help="never open the rerun viewer (by default it opens when a display is available)",
    )
    return parser


def identified_sheets(
    lap: Lap, car: Car, setup: Setup, out_dir: Path, name: str, log_path: Path, fit_travel_gains: bool | None = None
) -> tuple[Car, Path, Lap]:
    """Identify the logged car from ``lap``, starting from ``car`` and ``setup``; write its sheets and report into
    ``out_dir`` as ``<name>.car.toml`` etc. The identified car, its setup sheet's path, and the lap in its wheel
    travels (the identified travel gains taken out)."""
    identification = identify.identify(lap, car, setup, fit_travel_gains=fit_travel_gains)
    identification = identify.named(identification, identify.sheet_name(log_path), log_path)
    paths = identify.write_outputs(identification, out_dir, name)
    determined = sum(e.determined for e in identification.estimates)
    gain = identification.travel_gain
    fitted = identification.fitted_travel_gains
    read = f", the log reading {gain[0]:.3g} / {gain[2]:.3g} times its wheel travel" if fitted else ""
    print(
        f"identified the logged car ({determined} of {len(identification.estimates)} quantities determined, slow "
        f"travel error {np.round(identification.error_pct, 1)} %{read}): wrote {', '.join(map(str, paths.values()))}"
    )
    return identification.car, paths["setup.toml"], identification.wheel_travel_lap(lap)


def drive_from_telemetry(
    path: Path,
    setup_path: Path | None,
    out_dir: Path,
    *,
    lap_number: int | None,
    channel_map: Path | None,
    name: str | None,
    car: Car | None = None,
    identify_car: bool = False,
    fit_travel_gains: bool | None = None,
    tie_rear_road: bool = False,
    vertical_acceleration_weight: float = 0.0,
    max_steps: int = MAX_STEPS,
) -> tuple[Drive, Car | None, Path]:
    """Find the drive that reproduces a logged lap's travels over the whole band and save it: on the car of
    ``car`` and ``setup_path`` as they are or, with ``identify_car``, on the car identified from the log starting
    from them (its sheets written beside the drive). The drive, and the car and setup sheet it was found on."""
    lap = select_lap(read_telemetry(path, channel_map=channel_map, max_steps=max_steps), lap_number)
    if tie_rear_road and lap.speed_mps.max() < identify.MIN_SPEED_MPS:
        raise TelemetryError(
            f"{path}: speed_mps: --tie-rear-road needs the car's speed (a wheelbase later is a time only at speed), "
            f"expected at least {identify.MIN_SPEED_MPS:g} m/s, got at most {lap.speed_mps.max():.3g} m/s"
        )
    label = f"{path.stem}_lap{lap_number}" if lap_number is not None else f"{path.stem}_fastest"
    setup_path = setup_path or BASELINE
    if identify_car:
        car, setup_path, lap = identified_sheets(
            lap, car or Car.default(), load_setup(setup_path, car=car), out_dir, name or label, path, fit_travel_gains
        )
    with tqdm(total=drive_iteration.WHOLE_BAND_ITERATIONS + 1, unit="pass", desc="drive-file iteration") as bar:

        def show(iteration):
            bar.update()
            bar.set_postfix_str(f"worst corner {iteration.error_pct.max():.1f} %")

        found = drive_iteration.identify_logged_drive(
            lap,
            car,
            load_setup(setup_path, car=car),
            label,
            tie_rear_road=tie_rear_road,
            vertical_acceleration_weight=vertical_acceleration_weight,
            progress=show,
        )
    result = found.result
    for iteration in result.history:
        print(drive_iteration.format_iteration(iteration))
    low, high = result.band_hz
    band = f"{low:g}-{high:g} Hz" if low > 0 else f"the whole band to {high:g} Hz (mean left out)"
    print(f"best: pass {result.best.number}, travel error in {band} {np.round(result.best.error_pct, 1)} % per corner")
    paths = {suffix: append_suffix(out_dir / (name or label), suffix) for suffix in DRIVE_SUFFIXES}
    result.drive.write_csv(paths[".drive.csv"])
    write_topics_mcap(
        paths[".drive.mcap"], drive_channels(result.drive), {"/drive": list(drive_channels(result.drive))}
    )
    errors = np.array([it.error_pct for it in result.history])
    write_iteration_png(
        paths[".iteration.png"],
        found.loads.time_s,
        found.target_travel_m,
        result.simulated_travel_m,
        errors,
        simulated_pass=result.best.number,
    )
    for path in paths.values():
        print(f"  wrote {path}")
    return result.drive, car, setup_path


def replay_lap(
    drive: Drive,
    setup_path: Path,
    out_dir: Path,
    *,
    name: str | None = None,
    duration_s: float | None = None,
    max_steps: int = MAX_STEPS,
    step_s: float | None = None,
    quiet: bool = False,
    car: Car | None = None,
) -> dict:
    """Run one setup over one drive and write every output (at ``step_s``, default the production step). Returns the
    written paths by kind.

    A divergence is reported naming the setup file and the value nearest the end of its range, in the setup or
    in the drive: the most likely one to blame."""
    setup = load_setup(setup_path, car=car)
    rig = Rig([setup], car=car, timestep_s=step_s)
    drive = rig.prepare(drive, duration_s=duration_s, max_steps=max_steps)
    started = time.perf_counter()
    with tqdm(total=drive.time_s.size - 1, unit="step", unit_scale=True, desc="replay", disable=quiet) as bar:
        try:
            qpos, qvel = rig.run(drive, progress=bar.update)
        except DivergedError as err:
            _, likely = max(setup.nearest_limit(), drive.nearest_limit())
            raise DivergedError(
                f"{setup_path}: {err}; most likely cause, the value nearest its limit: {likely}"
            ) from None
    wall_s = time.perf_counter() - started
    response = rig.responses(drive, qpos, qvel)[0]
    for problem in not_credible(response, setup):
        warnings.warn(f"{setup_path}: {drive.name}: not credible: {problem}", stacklevel=2)
    name = name or f"{drive.name}_{setup.name}"
    geometry = CarGeometry.from_car(rig.car, cog_height_m=setup.cog_height_m)
    paths = write_all(
        out_dir, name, response, setup_name=setup.name, setup_scalars=setup.scalars(), car_geometry=geometry
    )
    if not quiet:
        print(format_summary_table(summary_metrics(response)))
        print(f"\n{drive.duration_s:.1f} s of lap in {wall_s:.2f} s wall; wrote:")
        for path in paths.values():
            print(f"  {path}")
    return paths


def rerun_command() -> list[str]:
    """The command that opens the rerun viewer from this Python: ``rerun`` where the one on the PATH is this
    environment's, else the ``rerun`` script rerun-sdk installed beside this interpreter (a virtual
    environment's ``bin/``, not on the PATH until activated), else ``python -m rerun``."""
    script = Path(sys.executable).parent / "rerun"
    if not script.is_file():
        return [sys.executable, "-m", "rerun"]
    on_path = shutil.which("rerun")
    return ["rerun"] if on_path and Path(on_path).resolve() == script.resolve() else [str(script)]


@command
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    output_folder(args.out)
    if args.road and args.telemetry:
        print(
            "error: --road and --telemetry: give one of them (a saved drive, or a log to identify one from)",
            file=sys.stderr,
        )
        return 2
    setup_path = args.setup or BASELINE
    try:
        car = load_car(args.car or DEFAULT_CAR)
        if args.telemetry:
            drive, car, setup_path = drive_from_telemetry(
                args.telemetry,
                args.setup,
                args.out,
                lap_number=args.lap,
                channel_map=args.channel_map,
                name=args.name,
                car=car,
                identify_car=not (args.car and args.setup),
                fit_travel_gains=args.fit_travel_gains,
                tie_rear_road=args.tie_rear_road,
                vertical_acceleration_weight=args.vertical_acceleration_weight,
                max_steps=args.max_steps,
            )
        else:
            drive = read_road_csv(args.road) if args.road else default_lap()
    except (DriveError, TelemetryError, SetupError, TableError, CarError, identify.IdentifyError, DivergedError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        paths = replay_lap(
            drive,
            setup_path,
            args.out,
            name=args.name,
            duration_s=args.duration,
            car=car,
            max_steps=args.max_steps,
            step_s=args.step,
        )
    except DriveError as err:  # the drive read fine but cannot be replayed: name where it came from
        print(f"error: {args.road or 'the default lap'}: {err}", file=sys.stderr)
        return 2
    except (SetupError, TableError, DivergedError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    viewer = [*rerun_command(), str(paths["rrd"])]
    if not args.headless and (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        subprocess.Popen(viewer)
    else:
        print(f"\nview it: {shlex.join(viewer)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
