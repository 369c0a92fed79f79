"""Drive-file identification on the default lap: from its travels alone, find the road (issue 3).

The default lap's true road is known, so the identified road can be compared with it. Prints the
error per pass, the wall time, and the road error in the iteration band.

    python bench/bench_drive_iteration.py
"""

from __future__ import annotations

import time

import numpy as np

from replay import drive_iteration
from replay.rig import Rig
from replay.setup import load_setup
from replay.track import default_lap


def main() -> None:
    rig = Rig([load_setup()])
    lap = rig.prepare(default_lap())
    qpos, _ = rig.run(lap)
    target = qpos[:, rig.qadr[0, 3:7]]
    started = time.perf_counter()
    result = drive_iteration.identify_drive(
        rig, lap, target, progress=lambda it: print(drive_iteration.format_iteration(it), flush=True)
    )
    wall_s = time.perf_counter() - started
    dt = rig.timestep_s
    true_road = drive_iteration.band_passed(lap.road_m, dt, result.band_hz)
    found_road = drive_iteration.band_passed(result.drive.road_m, dt, result.band_hz)
    road_pct = 100 * np.std(found_road - true_road, axis=0) / np.std(true_road, axis=0)
    fluctuation = target - target.mean(axis=0)
    simulated = result.simulated_travel_m - result.simulated_travel_m.mean(axis=0)
    full_pct = 100 * np.std(simulated - fluctuation, axis=0) / np.std(fluctuation, axis=0)
    print(f"{lap.duration_s:.1f} s lap, {len(result.history) - 1} passes in {wall_s:.1f} s wall")
    print(f"  best pass: {drive_iteration.format_iteration(result.best)}")
    print(f"  road error in {result.band_hz[0]:g}-{result.band_hz[1]:g} Hz, % of its RMS: {np.round(road_pct, 1)}")
    print(f"  travel error over the whole band, % of the travel's RMS: {np.round(full_pct, 1)}")


if __name__ == "__main__":
    main()
