"""``python -m replay.lap``: replay one lap on the virtual seven-post rig and record what the car did.

With no argument it runs the embedded synthetic default lap (replay/road/track.py) with the baseline
setup (replay/full_car/setups/baseline.toml) and writes into ``logs/``:

- ``<name>.rrd``: rerun recording with a blueprint (3D rig beside time series); the ``view it:`` line it
  prints opens it (the ``rerun`` of this Python's environment),
- ``<name>.mcap``: input and response channels as JSON messages (Foxglove plots them),
- ``<name>.response.parquet``: one row per step (time_s, heave_m, pitch_rad, roll_rad, per corner
  road/post/wheel/travel/damper velocity/tyre load, load transfer),
- ``<name>.summary.json``: the setup's name, scalars and sheet and, per channel, mean, RMS about the mean,
  signed min and max, RMS, peak and band RMS, the platform numbers, and the unit of each,
- ``<name>.spectra.png``: power spectra of body motion, travels, tyre loads and weight transfer,
  one panel per unit, on a log frequency axis with the three bands shaded,

and prints the summary in the units an engineer reads, a platform block, and whether the run is credible.
With ``--telemetry`` it first makes the car the logged one: unless it is given both ``--car`` and ``--setup``
(then it takes them as they are), it identifies the car from the log's slow response (replay/fit/pipeline.py,
starting from the sheets it is given, or ``--class``'s, or with none of them those of the class of car the log looks
like, replay/fit/car_class.py) and writes the identified sheets (``<name>.car.toml``,
``<name>.setup.toml``, ``<name>.identify.json``). Then it finds, by
drive-file iteration over the whole band, the drive (road, and body loads for the slow part) under which
that car reproduces the logged damper travels, and saves it (``<name>.drive.csv``, replayable with
``--drive``, ``<name>.drive.mcap``, and ``<name>.iteration.png``: measured vs simulated travels, their
residual and the convergence). Bad input exits with status 2 and one line naming what was wrong.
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

from tqdm import tqdm

from replay.cli import OUT_WRITTEN_INTO, Parser, bounded_number, command, folder_path
from replay.engine.platform import floor_strikes, platform_metrics
from replay.engine.response import summary_metrics
from replay.engine.runner import DivergedError
from replay.files import output_folder
from replay.fit.credibility import not_credible, strike_text, verdict_line
from replay.fit.known_facts import KnownFactsError
from replay.fit.pipeline import add_known_options, check_drive_car, drive_from_telemetry, known_facts, starting_sheets
from replay.fit.slow_response import IdentifyError
from replay.full_car.car import DEFAULT_CAR, Car, CarError, car_classes, load_car
from replay.full_car.rig import PRODUCTION_STEP_S, Rig
from replay.full_car.setup import BASELINE, load_setup
from replay.output.record import format_platform_table, format_summary_table, write_all
from replay.output.rerun_view import CarGeometry
from replay.road.drive import MAX_STEPS, Drive, DriveError, read_road_csv
from replay.road.track import default_lap
from replay.sheets.limits import SAFE_NAME, SAFE_NAME_RULE
from replay.sheets.sheet import SetupError
from replay.sheets.tables import TableError
from replay.telemetry.read import TelemetryError, logged_run

LOGS_DIR = Path("logs")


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
        renamed={"--road": "--drive"},
    )
    parser.add_argument(
        "--drive",
        type=Path,
        help="drive file (a road profile CSV, as --telemetry saves it in <name>.drive.csv): header time_s,road_fl_m,"
        "road_fr_m,road_rl_m,road_rr_m and optionally ax_mps2,ay_mps2,speed_mps; any sample rate (resampled to the "
        "model's step). Default: the embedded lap.",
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
        "replay/telemetry/channel_maps/, docs/inputs.md). Default: the one shipped for the log's format (and car)",
    )
    parser.add_argument(
        "--setup",
        type=Path,
        help="setup sheet (TOML). With --telemetry and --car: the logged car as it is; with --telemetry alone, "
        f"where identification starts. Default: {BASELINE}; with --telemetry and none of --car and --class, the "
        "baseline of the class of car the log looks like",
    )
    parser.add_argument(
        "--car",
        type=Path,
        help=f"vehicle sheet (TOML): the car's fixed data; with --telemetry, see --setup. Default: {DEFAULT_CAR}; "
        "with --telemetry and none of --setup and --class, the sheet of the class of car the log looks like",
    )
    parser.add_argument(
        "--class",
        dest="car_class",
        metavar="NAME",
        help=f"the class of car, its vehicle and baseline setup sheets in place of --car and --setup "
        f"({', '.join(car_classes())}; docs/vehicle_sheet.md). With --telemetry and neither --class nor --car / "
        "--setup, identification starts from the class the log looks like, by its speeds, accelerations and travels",
    )
    parser.add_argument(
        "--fit-travel-gains",
        action=argparse.BooleanOptionalAction,
        help="with --telemetry, where the car is identified: the log's travels are not the wheel's (pots on the "
        "dampers): fit its travel per wheel travel per axle too (python -m replay.identify --help); by default as "
        "the channel map's [travel] table says (fit_gains = true in Calder's and iRacing's shipped maps)",
    )
    add_known_options(parser)
    parser.add_argument(
        "--tie-rear-road",
        action="store_true",
        help="with --telemetry: the rear wheels' road is the front wheels' a wheelbase later, so that the found "
        "road is one road",
    )
    for flag, matched in (
        ("--vertical-acceleration-weight", "a vertical acceleration: match the body heave it integrates to"),
        ("--ride-height-weight", "its four ride heights: match each axle's (the road's heave under the floor)"),
    ):
        parser.add_argument(
            flag,
            type=bounded_number(0, 100, "a weight"),
            default=0.0,
            metavar="W",
            help=f"with --telemetry, where the log has {matched} as well, a metre of it as W metres of travel. "
            "Default: %(default)s (off)",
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
    parser.add_argument(
        "--name",
        type=_file_stem,
        help="output file stem, a plain file name. Default: <drive>_<setup>, the words both names begin with once",
    )
    parser.add_argument(
        "--headless",
        action="store_true",
        help="never open the rerun viewer (by default it opens when a display is available)",
    )
    return parser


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
    car_problems: tuple[str, ...] = (),
) -> dict:
    """Run one setup over one drive and write every output (at ``step_s``, default the production step). Returns the
    written paths by kind. ``car_problems``: what made the car identified for the drive not credible, warned of
    already: the run is not credible either.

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
    problems = not_credible(response, setup)
    for problem in problems:
        warnings.warn(f"{setup_path}: {drive.name}: not credible: {problem}", stacklevel=2)
    problems = [*car_problems, *problems]
    name = name or output_stem(drive.name, setup.name)
    geometry = CarGeometry.from_car(rig.car, cog_height_m=setup.cog_height_m)
    paths = write_all(out_dir, name, response, car_geometry=geometry, **summary_of(setup, rig.car, drive))
    if not quiet:
        metrics = summary_metrics(response)
        print(format_summary_table(metrics))
        print(f"\n{format_platform_table(platform_metrics(response), metrics)}")
        print(floor_line(response))
        print(verdict_line(response, problems))
        print(f"\n{drive.duration_s:.1f} s of lap in {wall_s:.2f} s wall; wrote:")
        for path in paths.values():
            print(f"  {path}")
    return paths


def summary_of(setup, car: Car, drive: Drive) -> dict:
    """What a replay's summary says of its setup (a :class:`replay.full_car.setup.Setup`), car and drive: the keyword
    arguments of :func:`replay.output.record.summary_record`."""
    return {
        "setup_name": setup.name,
        "setup_scalars": setup.scalars(car),
        "setup_sheet": setup.to_dict(),
        "drive": drive.record(),
        "car": car.identity(),
    }


def show_recording(rrd: Path, headless: bool) -> None:
    """Open the rerun viewer on ``rrd`` where a display is and ``headless`` is not asked, else print the command that
    opens it."""
    viewer = [*rerun_command(), str(rrd)]
    if not headless and (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        subprocess.Popen(viewer)
    else:
        print(f"\nview it: {shlex.join(viewer)}")


def output_stem(drive_name: str, setup_name: str) -> str:
    """``<drive>_<setup>``, the words both names begin with said once: a drive ``run_fastest`` and a setup
    ``run_identified`` give ``run_fastest_identified``."""
    drive, setup = drive_name.split("_"), setup_name.split("_")
    shared = len(os.path.commonprefix([drive, setup]))
    return "_".join(drive + setup[shared:])


def floor_line(response) -> str:
    """One line on where the floor met the road (:func:`replay.engine.platform.floor_strikes`)."""
    struck = {axle: s for axle, s in floor_strikes(response).items() if s["strikes"]}
    if not struck:
        return "\nfloor: clear of the road all run"
    parts = "; ".join(f"{axle} strikes the road {strike_text(s)}" for axle, s in struck.items())
    return f"\nfloor: {parts} (the skid takes {response.strike_allowance_m * 1e3:g} mm)"


def rerun_command() -> list[str]:
    """The command that opens the rerun viewer from this Python: ``rerun`` where the one on the PATH is this
    environment's, else the ``rerun`` script rerun-sdk installed beside this interpreter (a virtual
    environment's ``bin/``, not on the PATH until activated), else ``python -m rerun``."""
    script = Path(sys.executable).parent / "rerun"
    if not script.is_file():
        return [sys.executable, "-m", "rerun"]
    on_path = shutil.which("rerun")
    return ["rerun"] if on_path and Path(on_path).resolve() == script.resolve() else [str(script)]


def telemetry_options(args: argparse.Namespace) -> dict[str, bool]:
    """Whether each option that only reads a log was given."""
    return {
        "--lap": args.lap is not None,
        "--channel-map": args.channel_map is not None,
        "--fit-travel-gains": args.fit_travel_gains is not None,
        "--known": args.known is not None,
        "--setup-file": args.setup_file is not None,
        "--tie-rear-road": args.tie_rear_road,
        "--vertical-acceleration-weight": args.vertical_acceleration_weight != 0.0,
        "--ride-height-weight": args.ride_height_weight != 0.0,
    }


@command
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    output_folder(args.out)
    if args.drive and args.telemetry:
        print(
            "error: --drive and --telemetry: give one of them (a saved drive, or a log to find one from)",
            file=sys.stderr,
        )
        return 2
    log_format = args.drive and logged_run(args.drive)
    if log_format:
        print(
            f"error: --drive {args.drive}: a logged run ({log_format}), not a drive: give it as --telemetry",
            file=sys.stderr,
        )
        return 2
    unused = [flag for flag, given in telemetry_options(args).items() if given and not args.telemetry]
    if unused:
        print(f"error: {unused[0]}: only with --telemetry (it is about a log; none is given)", file=sys.stderr)
        return 2
    if args.car and args.setup and (args.known or args.setup_file):
        flag = "--known" if args.known else "--setup-file"
        print(f"error: {flag}: the car is identified only without --car and --setup both given", file=sys.stderr)
        return 2
    try:
        car_sheet, setup_path = starting_sheets(args.car_class, args.car, args.setup)
        if args.telemetry:
            drive, car, setup_path, car_problems = drive_from_telemetry(
                args.telemetry,
                setup_path,
                args.out,
                lap_number=args.lap,
                channel_map=args.channel_map,
                name=args.name,
                car=load_car(car_sheet) if car_sheet else None,
                car_sheet=car_sheet,
                identify_car=not (args.car and args.setup),
                fit_travel_gains=args.fit_travel_gains,
                tie_rear_road=args.tie_rear_road,
                vertical_acceleration_weight=args.vertical_acceleration_weight,
                ride_height_weight=args.ride_height_weight,
                max_steps=args.max_steps,
                known=known_facts(args.telemetry, args.setup_file, args.known),
                car_class=args.car_class,
            )
        else:
            car, setup_path, car_problems = load_car(car_sheet or DEFAULT_CAR), setup_path or BASELINE, ()
            drive = read_road_csv(args.drive) if args.drive else default_lap()
            if args.drive:
                given = args.car or args.car_class
                check_drive_car(args.drive, car, str(car_sheet) if given else f"the default car, {DEFAULT_CAR}")
    except (
        DriveError,
        TelemetryError,
        SetupError,
        TableError,
        CarError,
        IdentifyError,
        DivergedError,
        KnownFactsError,
    ) as err:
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
            car_problems=car_problems,
        )
    except DriveError as err:  # the drive read fine but cannot be replayed: name where it came from
        print(f"error: {args.drive or 'the default lap'}: {err}", file=sys.stderr)
        return 2
    except (SetupError, TableError, DivergedError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    show_recording(paths["rrd"], args.headless)
    return 0


if __name__ == "__main__":
    sys.exit(main())
