"""Drive-file identification: from a lap's travels alone, find the drive.

First the default lap, whose true road is known, so the identified road can be compared with it;
then the fastest lap of the real MoTeC log in examples/ (another car). Wall
times are also given as a ratio to one replay of the lap by the bare MuJoCo engine (native linear
elements, bench_lap.py) measured in the same run: the identification costs about that many laps.

    python bench/bench_drive_iteration.py

With ``--whole-band`` it measures instead what ``python -m replay.lap --telemetry LOG`` does:
identification of the logged car, then drive-file iteration on it over the whole band. First the speed, on a
log of a known car over the whole 65 s default lap (tests/test_identify.py's changed IndyCar, its road withheld
as a real log's is); then each real log in examples/, per corner: the travel error over the whole band and
in 0.2-30 Hz (after the first 2 s), where that error lies in the band, and what the found drive does that no
road can undo (wheels in the air, body loads at the rig's limit).

    python bench/bench_drive_iteration.py --whole-band
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from bench_identify import bare_engine_lap_s  # puts tests/ on the path, for cases
from bench_lap import native_controls, native_rig, time_rollout
from cases import RAISED_M, logged_car, logged_ride_heights

from replay.fit import drive_iteration, identification, slow_response
from replay.fit.known_facts import KnownFacts
from replay.full_car.car import Car
from replay.full_car.rig import Rig
from replay.full_car.setup import load_setup
from replay.road.drive import Drive
from replay.road.track import default_lap
from replay.telemetry.logged_lap import write_lap_csv
from replay.telemetry.read import TelemetryError, read_telemetry, select_lap

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
CHANNEL_MAPS = Path(__file__).resolve().parent.parent / "replay" / "telemetry" / "channel_maps"


def linear_misfit_pct(
    rig: Rig, drive: Drive, response: drive_iteration.FrequencyResponse, band_hz=(2.0, 20.0)
) -> np.ndarray:
    """How far the car about ``drive`` answers unlike the F the iteration inverted: a 0.5 mm RMS random road in
    ``band_hz`` added to the drive, the travels it adds against those F predicts, % RMS per corner."""
    dt = rig.timestep_s
    extra = drive_iteration.band_passed(np.random.default_rng(1).standard_normal((drive.time_s.size, 4)), dt, band_hz)
    extra *= 0.0005 / extra.std(axis=0)
    shaken = dataclasses.replace(drive, road_m=drive.road_m + extra)
    runs = [rig.travel_m(rig.run(d)[0]) for d in (drive, shaken)]
    added = drive_iteration.band_passed(runs[1] - runs[0], dt, band_hz)
    predicted = drive_iteration.band_passed(response.applied(np.pad(extra, ((0, 0), (0, 3))), dt), dt, band_hz)
    return np.round(100 * np.std(added - predicted, axis=0) / np.std(added, axis=0))


def print_whole_band_error(loads: Drive, target: np.ndarray, result: drive_iteration.IdentifiedDrive) -> None:
    """The travel error with nothing filtered out, weighed as the iteration weighs its own (the first 2 s left
    out, where the car settles from rest whatever the road), % of the travel's RMS about its mean."""
    window = drive_iteration.settled_window(loads.time_s)[:, None]
    error = window * (result.simulated_travel_m - target)
    pct = 100 * np.std(error, axis=0) / np.std(window * (target - target.mean(axis=0)), axis=0)
    print(f"  travel error over the whole band (after the first 2 s), % of the travel's RMS: {np.round(pct, 1)}")


def print_misfits(rig: Rig, loads: Drive, result: drive_iteration.IdentifiedDrive) -> None:
    flat = dataclasses.replace(loads, road_m=np.zeros_like(loads.road_m))
    about = {"the loads alone (where F was identified)": flat, "the found drive": result.drive}
    for what, drive in about.items():
        print(f"  F's misfit about {what}, 2-20 Hz, % RMS: {linear_misfit_pct(rig, drive, result.response)}")


def main() -> None:
    rig = Rig([load_setup()], timestep_s=drive_iteration.STEP_S)
    lap = rig.prepare(default_lap())
    qpos, qvel = rig.run(lap)
    target = rig.travel_m(qpos)
    # where every wheel is on the road (0.1 s either side of a flight): where the travels can see it
    airborne = (rig.responses(lap, qpos, qvel)[0].tyre_load_n <= 0.0).any(axis=1).astype(float)
    on_road = np.convolve(airborne, np.ones(2 * round(0.1 / rig.timestep_s) + 1), "same") == 0
    native = native_rig(rig, visuals=False)
    control = rig.controls(lap)
    bare_s = time_rollout(native, native_controls(rig, native, control), rig.initial_state(lap), 3)
    started = time.perf_counter()
    result = drive_iteration.identify_drive(
        rig, lap, target, progress=lambda it: print(drive_iteration.format_iteration(it), flush=True)
    )
    wall_s = time.perf_counter() - started
    dt = rig.timestep_s

    def road_error_pct(band_hz, rows=slice(None)):
        true_road = drive_iteration.band_passed(lap.road_m, dt, band_hz)[rows]
        found_road = drive_iteration.band_passed(result.drive.road_m, dt, band_hz)[rows]
        return np.round(100 * np.std(found_road - true_road, axis=0) / np.std(true_road, axis=0), 1)

    print(
        f"{lap.duration_s:.1f} s lap, {len(result.history) - 1} passes in {wall_s:.1f} s wall = "
        f"{wall_s / bare_s:.1f}x one bare-engine replay of the lap ({bare_s:.2f} s)"
    )
    print(f"  best pass: {drive_iteration.format_iteration(result.best)}")
    for band_hz in ((0.5, 20.0), (2.0, 20.0), (5.0, 20.0)):
        print(
            f"  road error in {band_hz[0]:g}-{band_hz[1]:g} Hz, % of its RMS: {road_error_pct(band_hz)}; "
            f"where every wheel is on the road ({100 * on_road.mean():.0f} % of the lap): "
            f"{road_error_pct(band_hz, on_road)}"
        )
    correction = result.drive.body_load_correction
    print(f"  body-load corrections found, RMS (heave N, pitch N m, roll N m): {np.round(correction.std(axis=0))}")
    print_whole_band_error(lap, target, result)
    print_misfits(rig, lap, result)

    log_path = EXAMPLES / "motec_calder_2005.ld"
    log = select_lap(read_telemetry(log_path, channel_map=CHANNEL_MAPS / "motec_calder_2005.toml"))
    flat = np.zeros((log.time_s.size, 4))
    loads = rig.prepare(Drive("calder", log.time_s, flat, log.ax_mps2, log.ay_mps2, log.speed_mps))
    measured = np.column_stack([np.interp(loads.time_s, log.time_s, log.travel_m[:, i]) for i in range(4)])
    started = time.perf_counter()
    result = drive_iteration.identify_drive(rig, loads, measured)
    wall_s = time.perf_counter() - started
    print(
        f"real MoTeC log, fastest lap ({log.duration_s:.2f} s): {len(result.history) - 1} passes in "
        f"{wall_s:.1f} s ({wall_s / bare_s:.1f}x); first {drive_iteration.format_iteration(result.history[0])}"
    )
    print(f"  best {drive_iteration.format_iteration(result.best)}")
    print_whole_band_error(loads, measured, result)
    print_misfits(rig, loads, result)


REAL_LOGS = {
    "motec_calder_2005.ld": "motec_calder_2005.toml",
    "iracing_w13_pitlane.ibt": None,
}
"""The real logs in examples/ and the channel map each is read with (None: the format's shipped one)."""
ERROR_BANDS_HZ = ((0.0, 0.2), (0.2, 2.0), (2.0, 10.0), (10.0, 30.0), (30.0, 50.0))
"""Where the whole-band error is broken down: below the in-band check, body, mid, wheel hop, above."""


def print_error_by_band(found: drive_iteration.LoggedDrive) -> None:
    """The whole-band error's RMS in each of ERROR_BANDS_HZ, % of the log's whole travel RMS: where it lies. The
    error is taken about its mean, as the whole-band error is (the logger's zero is no travel error)."""
    dt, target = found.rig.timestep_s, found.target_travel_m
    window = drive_iteration.settled_window(found.loads.time_s)
    error = target - found.result.simulated_travel_m
    error -= window @ error / window.sum()
    scale = drive_iteration.windowed_error_pct(target, np.zeros_like(target), window)[0]
    for band in ERROR_BANDS_HZ:
        in_band = drive_iteration.band_passed(error, dt, band)
        pct = 100 * np.std(window[:, None] * in_band, axis=0) / scale
        print(f"    error in {band[0]:g}-{band[1]:g} Hz: {np.round(pct, 1)} %")


def print_what_no_road_undoes(found: drive_iteration.LoggedDrive) -> None:
    """On the found drive: each wheel's share of the lap in the air, the body loads' share at the rig's limit, and
    the whole-band travel error where every wheel is on the road (0.1 s either side of a flight) and where not, %
    of the log's travel RMS: a wheel in the air has no travel a road can set."""
    rig, drive = found.rig, found.result.drive
    response = rig.responses(drive, *rig.run(drive))[0]
    airborne = response.tyre_load_n <= 0.0
    load_limit = rig.car.body_load_limit
    at_limit = 100 * (np.abs(drive.body_load_correction) >= 0.999 * load_limit).any(axis=1).mean()
    near = np.convolve(airborne.any(axis=1), np.ones(2 * round(0.1 / rig.timestep_s) + 1), "same") > 0
    window = drive_iteration.settled_window(found.loads.time_s)
    error = found.target_travel_m - found.result.simulated_travel_m
    error -= window @ error / window.sum()
    scale = drive_iteration.windowed_error_pct(found.target_travel_m, np.zeros_like(error), window)[0]
    on, off = (
        100 * np.sqrt(window[rows] ** 2 @ error[rows] ** 2 / np.sum(window[rows] ** 2)) / scale
        for rows in (~near, near)
    )
    print(
        f"    wheels in the air, % of the lap: {np.round(100 * airborne.mean(axis=0), 1)}; body loads at the rig's "
        f"limit: {at_limit:.1f} % of the lap\n    error where every wheel is on the road ({100 * (~near).mean():.0f} % "
        f"of the lap) {np.round(on, 1)} %, elsewhere {np.round(off, 1)} %"
    )


def identified_and_iterated(
    lap, name: str, known: KnownFacts | None = None
) -> tuple[drive_iteration.LoggedDrive, identification.Identification, float, float]:
    """What replay.lap --telemetry does: identify from the IndyCar's sheets (the travel gains too where the log's
    channel map asks for them) with what is ``known``, iterate on the identified car; wall and CPU seconds for
    both."""
    started, started_cpu = time.perf_counter(), time.process_time()
    identified = identification.identify(lap, Car.default(), load_setup(), known=known)
    wheel_lap = identified.wheel_travel_lap(lap)
    found = drive_iteration.identify_logged_drive(wheel_lap, identified.car, identified.setup, name)
    return found, identified, time.perf_counter() - started, time.process_time() - started_cpu


def whole_band() -> None:
    bare_s = bare_engine_lap_s()
    logged = dataclasses.replace(
        slow_response.replayed_lap(*logged_car(RAISED_M), default_lap(), "changed_indycar"), road_m=None
    )
    with tempfile.TemporaryDirectory() as folder:  # through the log file, as a user's log comes
        path = Path(folder) / "changed_indycar.csv"
        write_lap_csv(logged, path)
        lap = select_lap(read_telemetry(path))
    found, identified, wall_s, cpu_s = identified_and_iterated(
        lap, "changed_indycar", KnownFacts.from_dict(logged_ride_heights(RAISED_M), "its team's ride heights")
    )
    whole, band = found.travel_error_pct()
    print(
        f"known car, {lap.duration_s:.1f} s default lap, road withheld: identification ({identified.rollouts} "
        f"rollouts) and {len(found.result.history) - 1} passes in {wall_s:.1f} s wall = {wall_s / bare_s:.0f}x one "
        f"bare-engine lap replay ({bare_s:.2f} s), {cpu_s:.1f} s CPU\n  travel error, whole band "
        f"{np.round(whole, 2)} %, 0.2-30 Hz {np.round(band, 2)} %"
    )
    for log_name, map_name in REAL_LOGS.items():
        log_path = EXAMPLES / log_name
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                log = read_telemetry(log_path, channel_map=CHANNEL_MAPS / map_name if map_name else None)
                found, identified, wall_s, _ = identified_and_iterated(select_lap(log), log_path.stem)
        except (TelemetryError, slow_response.IdentifyError) as err:
            print(f"{log_name}: refused: {str(err).split('; closest names')[0]}")
            continue
        whole, band = found.travel_error_pct()
        print(f"{log_name}: {wall_s:.1f} s; identified {[e.name for e in identified.estimates if e.determined]}")
        print(f"  travel error per corner, whole band {np.round(whole, 1)} %, 0.2-30 Hz {np.round(band, 1)} %")
        print_error_by_band(found)
        print_what_no_road_undoes(found)
    print("a plain logger CSV: none in examples/")


if __name__ == "__main__":
    whole_band() if "--whole-band" in sys.argv[1:] else main()
