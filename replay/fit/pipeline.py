"""A log's whole way to a drive, as ``python -m replay.lap --telemetry`` takes it: the log read and its lap cut
out (:mod:`replay.telemetry`), the logged car identified from its slow response unless it is given
(:mod:`replay.fit.identification`), and the drive found by drive-file iteration under which that car reproduces
the logged travels (:mod:`replay.fit.drive_iteration`), each step's outputs written as it ends.

:func:`drive_from_telemetry` is the whole way; :func:`identified_sheets` and the functions before it are the
identification's part, which ``python -m replay.identify`` runs alone.
"""

from __future__ import annotations

import dataclasses
import json
import re
import warnings
from pathlib import Path

import numpy as np
import tomli_w
from tqdm import tqdm

from replay.cli import Note
from replay.conventions import CORNERS
from replay.files import append_suffix, write_atomically
from replay.fit import drive_iteration
from replay.fit.car_class import propose_class
from replay.fit.identification import MIN_SPEED_MPS, ROUNDS, Identification, identify
from replay.fit.known_facts import KnownFacts
from replay.fit.slow_response import SLOW_HZ
from replay.full_car.car import DEFAULT_CAR, Car, CarError, class_ranges, class_sheets, load_car
from replay.full_car.setup import BASELINE, SAFE_NAME, Setup, load_setup
from replay.input_files import read_json
from replay.output.record import write_iteration_png, write_topics_mcap
from replay.road.drive import MAX_STEPS, Drive, DriveError, drive_channels
from replay.telemetry.logged_lap import Lap
from replay.telemetry.read import TelemetryError, read_telemetry, select_lap
from replay.telemetry.sim_setups import setup_facts_from_file, setup_facts_from_ibt

DRIVE_SUFFIXES = (".drive.csv", ".drive.mcap", ".iteration.png", ".drive.json")
"""What ``--telemetry`` writes beside the replay's outputs, after the stem; ``.drive.json`` is the car the drive was
found for (:func:`check_drive_car`) and the travel errors it leaves."""
DRIVE_CAR_SUFFIX = ".drive.json"


def drive_car_path(drive_csv: Path) -> Path:
    """The record of the car a drive file was found for, beside it: ``<stem>.drive.json`` for ``<stem>.drive.csv``."""
    name = Path(drive_csv).name
    stem = name[: -len(".drive.csv")] if name.endswith(".drive.csv") else Path(name).stem
    return Path(drive_csv).with_name(stem + DRIVE_CAR_SUFFIX)


def check_drive_car(drive_csv: Path, car: Car | None, car_option: str) -> None:
    """Warn in one line where the drive file ``drive_csv`` was found for another car than ``car`` (what
    ``car_option`` names; None: a vehicle with no vehicle sheet, never that car): the road under it fits that car's
    travels, not this one's. Silent for a drive with no record beside it (a road profile of the user's own)."""
    record_path = drive_car_path(drive_csv)
    if not record_path.is_file():
        return
    record = read_json(record_path, "drive record", DriveError)
    found_for = record.get("car") if isinstance(record, dict) else None
    if not isinstance(found_for, dict) or not isinstance(found_for.get("sha256"), str):
        raise DriveError(f"{record_path}: car: expected the car the drive was found for (name, sheet, sha256)")
    if car is None or found_for["sha256"] != car.sheet_sha256:
        sheet = found_for.get("sheet") or found_for.get("name")
        warnings.warn(
            f"{drive_csv}: found for the car of {sheet}, replayed here on {car_option}: the road fits that car's "
            f"travels, not this one's (give --car {sheet})",
            stacklevel=2,
        )


def starting_sheets(
    car_class: str | None, car_sheet: Path | None, setup_sheet: Path | None
) -> tuple[Path | None, Path | None]:
    """The vehicle and setup sheets identification starts from, as the options say: ``--class``'s
    (:func:`replay.full_car.car.class_sheets`; not with ``--car`` or ``--setup``, :class:`CarError` naming both), or
    the sheets given (the one not given: the IndyCar's), or (None, None) where none is given: the class the log
    looks like then (:func:`replay.fit.car_class.propose_class`)."""
    if car_class is not None:
        given = [flag for flag, sheet in (("--car", car_sheet), ("--setup", setup_sheet)) if sheet is not None]
        if given:
            raise CarError(
                f"--class {car_class} and {given[0]}: give one of them (a class's sheets, or sheets of your own)"
            )
        return class_sheets(car_class)
    if car_sheet is None and setup_sheet is None:
        return None, None
    return car_sheet or DEFAULT_CAR, setup_sheet or BASELINE


def sheet_name(log_path: Path) -> str:
    """The identified sheets' name: the log's stem made a plain file name (:data:`replay.full_car.setup.SAFE_NAME`)."""
    stem = re.sub(r"[^A-Za-z0-9 _.+-]", "_", log_path.stem).lstrip(" _.+-") or "log"
    name = f"{stem[:66]}_identified"
    return name if SAFE_NAME.fullmatch(name) else "log_identified"


def add_known_options(parser) -> None:
    """``--known`` and ``--setup-file``, as replay.lap and replay.identify take them."""
    parser.add_argument(
        "--known",
        type=Path,
        metavar="TOML",
        help="what you know of the logged car (masses, corner weights, springs, motion ratios, ride heights; any "
        "subset), each fixed or with its uncertainty: set, not fitted (docs/identify.md, 'Known facts')",
    )
    parser.add_argument(
        "--setup-file",
        type=Path,
        metavar="FILE",
        help="the simulator's setup file that made the log: what it holds in physical units is known, as --known "
        "(docs/inputs.md). An iRacing .ibt's own garage setup is read without it",
    )


def known_facts(log_path: Path, setup_file: Path | None, known_file: Path | None) -> KnownFacts | None:
    """What is known of the logged car: the garage setup an iRacing log carries, a simulator's setup file beside the
    log (``--setup-file``), then the user's known-facts file (``--known``), a later one's fact replacing an earlier
    one's; a note says which facts each gave. None where nothing is known."""
    sources = []
    if log_path.suffix.lower() == ".ibt":
        sources.append(KnownFacts.from_dict(setup_facts_from_ibt(log_path), f"{log_path.name}'s garage setup"))
    if setup_file is not None:
        sources.append(KnownFacts.from_dict(setup_facts_from_file(setup_file), str(setup_file)))
    if known_file is not None:
        sources.append(KnownFacts.load(known_file))
    known = None
    for facts in sources:
        if facts.facts:
            warnings.warn(f"{facts.source}: known: {', '.join(facts.facts)}", Note, stacklevel=2)
            known = facts if known is None else known.merged(facts)
    return known


def named(identification: Identification, name: str, log_path: Path) -> Identification:
    """The identification with its sheets named ``name`` and described as identified from ``log_path``."""
    description = f"identified from {log_path.name} by python -m replay.identify"
    car = dataclasses.replace(identification.car, name=name, description=description)
    setup = dataclasses.replace(identification.setup, name=name, description=description)
    return dataclasses.replace(identification, car=car, setup=setup)


def write_outputs(identification: Identification, out_dir: Path, name: str) -> dict[str, Path]:
    """The vehicle sheet, the setup sheet and the JSON report, each written whole (temporary name, then rename)."""
    paths = {kind: out_dir / f"{name}.{kind}" for kind in ("car.toml", "setup.toml", "identify.json")}
    write_atomically(paths["car.toml"], tomli_w.dumps(identification.car.to_dict()))
    identification.setup.write(paths["setup.toml"])
    write_atomically(paths["identify.json"], json.dumps(identification.report(), indent=2) + "\n")
    return paths


def format_report(identification: Identification) -> str:
    """What was fixed, the estimates as a table (with where each started), what was assumed, the slow travel error
    per corner, and whether the identified car is credible."""
    lines = []
    if identification.fixed:
        fixed = ", ".join(
            f"{name} = {_number_text(value)}{f' {unit}' if unit else ''}"
            for name, value, unit, _ in identification.fixed
        )
        lines.append(f"fixed (known, not fitted): {fixed}")
    lines.append(f"{'parameter':34s} {'start':>11s} {'identified':>11s} {'+-':>10s} {'R_bound':>8s}  verdict")
    for e in identification.estimates:
        trade = f" (trades against {e.trades_against}, r = {e.correlation:+.2f})" if e.trades_against else ""
        trade = "" if e.determined or e.at_limit else trade
        lines.append(
            f"{e.name:34s} {e.start:11.5g} {e.identified:11.5g} {e.uncertainty:10.3g} {e.r_bound:8.4f}  "
            f"{e.verdict}{trade}{f' [{e.prior}]' if e.prior else ''}"
        )
    if identification.assumed:
        lines.append(
            f"assumed (the starting sheets', neither known nor fitted): {', '.join(identification.assumed)}; and "
            "every sheet's stop stiffnesses, rebound stops, tyres and geometry"
        )
    for label, values in (("start", identification.start_error_pct), ("identified", identification.error_pct)):
        corners = ", ".join(f"{c} {v:.1f} %" for c, v in zip(CORNERS, values, strict=True))
        lines.append(f"slow travel error ({label}, below {SLOW_HZ:g} Hz): {corners}")
    gains = identification.travel_gain
    if np.any(gains != 1.0):
        lines.append(
            f"the log reads {gains[0]:.3g} (front) and {gains[2]:.3g} (rear) times the identified car's wheel travel: "
            f"with these sheets as --car and --setup, give travel_*_m a scale of 1/gain in the channel map"
        )
    if identification.lift_margin is not None:
        lines.append(identification.lift_margin.line())
    if not identification.settled:
        lines.append(f"note: the residual noise still moved after {ROUNDS} fits: the uncertainties are rough")
    if identification.problems:
        lines.append(f"identification not credible: {'; '.join(identification.problems)}")
    elif identification.judged_class:
        lines.append(
            f"identification credible: every fitted value inside its range and {identification.judged_class}'s"
        )
    else:
        lines.append(
            "identification credible: every fitted value inside its range (the sheets are no class's: no class's "
            "ranges to judge against)"
        )
    return "\n".join(lines)


def _number_text(value) -> str:
    if isinstance(value, tuple) and isinstance(value[0], tuple):
        return f"(a curve of {len(value)} points)"
    return "[" + ", ".join(f"{v:.5g}" for v in value) + "]" if isinstance(value, tuple) else f"{value:.5g}"


def format_travel_error(record: dict) -> str:
    """The saved drive's travel error per corner, over the whole band and in band
    (:meth:`replay.fit.drive_iteration.LoggedDrive.travel_error_record`), a line each under a heading."""
    low, high = record["in_band_hz"]
    rows = {"whole band": record["whole_band_pct"], f"{low:g}-{high:g} Hz": record["in_band_pct"]}
    lines = [
        f"travel error of pass {record['best_pass']} (the saved drive), % of the log's travel RMS, the first 2 s left "
        f"out ({', '.join(CORNERS)}):"
    ]
    lines += [f"  {label:10s} {', '.join(f'{v:4.1f}' for v in values.values())} %" for label, values in rows.items()]
    return "\n".join(lines)


def identified_sheets(
    lap: Lap,
    car: Car,
    setup: Setup,
    out_dir: Path,
    name: str,
    log_path: Path,
    fit_travel_gains: bool | None = None,
    progress: bool = True,
    known: KnownFacts | None = None,
    car_class: str | None = None,
) -> tuple[Identification, Path, Path]:
    """Identify the logged car from ``lap``, starting from ``car`` and ``setup`` (its progress shown where
    ``progress``), with what is ``known`` of it and judged against ``car_class``'s ranges where the sheets are a
    class's; write its sheets and report into ``out_dir`` as ``<name>.car.toml`` etc., and warn of each reason it is
    not credible. The identification, and its vehicle and setup sheets' paths."""
    identification = identify(
        lap,
        car,
        setup,
        fit_travel_gains=fit_travel_gains,
        known=known,
        class_ranges=(car_class, class_ranges(car_class)) if car_class else None,
        progress=progress,
    )
    identification = named(identification, sheet_name(log_path), log_path)
    paths = write_outputs(identification, out_dir, name)
    determined = sum(e.determined for e in identification.estimates)
    gain = identification.travel_gain
    fitted = identification.fitted_travel_gains
    read = f", the log reading {gain[0]:.3g} / {gain[2]:.3g} times its wheel travel" if fitted else ""
    print(
        f"identified the logged car ({determined} of {len(identification.estimates)} quantities determined, slow "
        f"travel error {np.round(identification.error_pct, 1)} %{read}): wrote {', '.join(map(str, paths.values()))}"
    )
    for problem in identification.problems:
        warnings.warn(f"{log_path}: identification not credible: {problem}", stacklevel=2)
    return identification, paths["car.toml"], paths["setup.toml"]


def drive_from_telemetry(
    path: Path,
    setup_path: Path | None,
    out_dir: Path,
    *,
    lap_number: int | None,
    channel_map: Path | None,
    name: str | None,
    car: Car | None = None,
    car_sheet: Path | None = None,
    identify_car: bool = False,
    fit_travel_gains: bool | None = None,
    tie_rear_road: bool = False,
    vertical_acceleration_weight: float = 0.0,
    ride_height_weight: float = 0.0,
    max_steps: int = MAX_STEPS,
    progress: bool = True,
    known: KnownFacts | None = None,
    car_class: str | None = None,
) -> tuple[Drive, Car | None, Path, tuple[str, ...]]:
    """Find the drive that reproduces a logged lap's travels over the whole band and save it: on the car of
    ``car`` (read from ``car_sheet``) and ``setup_path`` as they are or, with ``identify_car``, on the car identified
    from the log starting from them (its sheets written beside the drive); with neither ``car`` nor ``setup_path``,
    from the sheets of the class the log looks like (:func:`replay.fit.car_class.propose_class`, said in a note); the
    car it was found for and the travel errors it leaves are recorded beside it (:func:`check_drive_car`,
    :meth:`~replay.fit.drive_iteration.LoggedDrive.travel_error_record`). Progress bars on stderr where
    ``progress``. ``known`` and ``car_class`` (the class the sheets are, where they are one): as
    :func:`identified_sheets` takes them. The drive, the car and setup sheet it was found on, and what makes the
    identified car not credible (:attr:`Identification.problems`; none where the car was given)."""
    lap = select_lap(read_telemetry(path, channel_map=channel_map, max_steps=max_steps), lap_number)
    if tie_rear_road and lap.speed_mps.max() < MIN_SPEED_MPS:
        raise TelemetryError(
            f"{path}: speed_mps: --tie-rear-road needs the car's speed (a wheelbase later is a time only at speed), "
            f"expected at least {MIN_SPEED_MPS:g} m/s, got at most {lap.speed_mps.max():.3g} m/s"
        )
    if ride_height_weight > 0 and lap.ride_height_m is None:
        raise TelemetryError(
            f"{path}: ride_height_fl_m, ride_height_fr_m, ride_height_rl_m, ride_height_rr_m: --ride-height-weight "
            "matches the log's ride heights, expected all four in it (a channel map names them: docs/inputs.md), got "
            "none"
        )
    label = f"{path.stem}_lap{lap_number}" if lap_number is not None else f"{path.stem}_fastest"
    proposal = propose_class(lap) if car is None and setup_path is None else None
    if proposal is not None:
        car_sheet, setup_path, car_class = proposal.car_sheet, proposal.setup_sheet, proposal.name
        car = load_car(car_sheet)
    setup_path = setup_path or BASELINE
    identification_problems: tuple[str, ...] = ()
    if identify_car:
        identification, car_sheet, setup_path = identified_sheets(
            lap,
            car or Car.default(),
            load_setup(setup_path, car=car),
            out_dir,
            name or label,
            path,
            fit_travel_gains,
            progress,
            known,
            car_class,
        )
        car, lap, identification_problems = (
            identification.car,
            identification.wheel_travel_lap(lap),
            identification.problems,
        )
    if proposal is not None:  # said once the log has passed identification's checks
        warnings.warn(proposal.note(), Note, stacklevel=2)
    passes = drive_iteration.WHOLE_BAND_ITERATIONS + 1
    with tqdm(total=passes, unit="pass", desc="drive-file iteration", disable=not progress) as bar:

        def show(iteration):
            worst = f"worst corner {iteration.error_pct.max():.1f} %"
            if iteration.in_band_pct is not None:
                low, high = drive_iteration.TRAVEL_BAND_HZ
                worst += f", in {low:g}-{high:g} Hz {iteration.in_band_pct.max():.1f} %"
            bar.set_postfix_str(worst, refresh=False)
            bar.update()

        found = drive_iteration.identify_logged_drive(
            lap,
            car,
            load_setup(setup_path, car=car),
            label,
            tie_rear_road=tie_rear_road,
            vertical_acceleration_weight=vertical_acceleration_weight,
            ride_height_weight=ride_height_weight,
            progress=show,
        )
    result = found.result
    for iteration in result.history:
        print(drive_iteration.format_iteration(iteration))
    print(result.stop_line())
    travel_error = found.travel_error_record()
    print(format_travel_error(travel_error))
    paths = {suffix: append_suffix(out_dir / (name or label), suffix) for suffix in DRIVE_SUFFIXES}
    result.drive.write_csv(paths[".drive.csv"])
    car = car or Car.default()
    sheet = str(car_sheet) if car_sheet else None
    record = {
        "car": {"name": car.name, "sheet": sheet, "sha256": car.sheet_sha256},
        "setup": str(setup_path),
        "travel_error": travel_error,
    }
    write_atomically(paths[DRIVE_CAR_SUFFIX], json.dumps(record, indent=1) + "\n")
    write_topics_mcap(
        paths[".drive.mcap"], drive_channels(result.drive), {"/drive": list(drive_channels(result.drive))}
    )
    in_band = [it.in_band_pct for it in result.history]
    write_iteration_png(
        paths[".iteration.png"],
        found.loads.time_s,
        found.target_travel_m,
        result.simulated_travel_m,
        np.array([it.error_pct for it in result.history]),
        simulated_pass=result.best.number,
        in_band_pct=None if any(e is None for e in in_band) else np.array(in_band),
        in_band_hz=drive_iteration.TRAVEL_BAND_HZ,
    )
    for path in paths.values():
        print(f"  wrote {path}")
    return result.drive, car, setup_path, identification_problems
