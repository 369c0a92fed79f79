"""Identification of the logged car: its wall time on the 65 s default lap, and how well it does.

The log is the one tests/test_identify.py writes, over the whole lap: the IndyCar with its roll stiffness,
springs, COG height and aero changed, replayed on the default lap at the production step. It is identified
twice from the unchanged sheets: as written, with its road (a synthetic log knows it), and with the road
taken out, as a real log comes, replayed on a flat road. Times are also given as a ratio to one replay of the
lap by the bare MuJoCo engine (native linear elements, bench_lap.py) measured in the same run, and as the
process's CPU time: the machine is shared, and wall time there measures the neighbours too.

    python bench/bench_identify.py
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_lap import native_controls, native_rig, time_rollout

from replay.fit import identification, slow_response
from replay.full_car.car import Car
from replay.full_car.rig import PRODUCTION_STEP_S, Rig
from replay.full_car.setup import load_setup
from replay.road.track import default_lap
from replay.telemetry.logged_lap import write_lap_csv
from replay.telemetry.read import read_telemetry, select_lap

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from cases import logged_car  # noqa: E402 (tests/ is not a package)


def bare_engine_lap_s() -> float:
    """One replay of the default lap by the bare engine (bench_lap.py), best of three."""
    rig = Rig([load_setup()])
    drive = rig.prepare(default_lap())
    native = native_rig(rig)
    return time_rollout(native, native_controls(rig, native, rig.controls(drive)), rig.initial_state(drive), 3)


def main() -> None:
    logged = logged_car()
    truth = {p.name: p.value(*logged) for p in slow_response.PARAMETERS}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "changed_indycar.csv"
        write_lap_csv(slow_response.replayed_lap(*logged, default_lap(), str(path)), path)
        lap = select_lap(read_telemetry(path))
    bare_s = bare_engine_lap_s()
    print(f"default lap {lap.duration_s:.1f} s; one bare-engine replay of it {bare_s:.3f} s")
    for what, log in (
        ("with its road", lap),
        ("on a flat road (road withheld)", dataclasses.replace(lap, road_m=None)),
    ):
        started, started_cpu = time.perf_counter(), time.process_time()
        result = identification.identify(log, Car.default(), load_setup())
        wall_s, cpu_s = time.perf_counter() - started, time.process_time() - started_cpu
        print(
            f"\n{what}: step {PRODUCTION_STEP_S * 1e3:g} ms, {result.rollouts} rollouts, {wall_s:.1f} s wall "
            f"({wall_s / bare_s:.0f} bare-engine laps), {cpu_s:.1f} s CPU; slow travel error "
            f"{np.round(result.error_pct, 2)} %"
        )
        for e in result.estimates[: len(truth)]:
            off = 100 * (e.identified / truth[e.name] - 1)
            print(
                f"  {e.name:34s} {e.identified:11.5g} +- {e.uncertainty:9.3g} R {e.r_bound:.4f} {e.verdict:27s} "
                f"{off:+6.2f} % from the logged car"
            )


if __name__ == "__main__":
    main()
