"""Sweep throughput, in car-steps per second: the full table-driven model against the bare MuJoCo engine.

The bare engine steps the same batched models (the same cars per model, posts, RK4 at the production
step, controls) with MuJoCo's own linear elements in place of the callback, the aeroloaders' body
loads as joint motors (``bench_lap.native_rig``), in ``mujoco.rollout`` threads on every core.
Against it, in the same run, on every core:

- the full model in ``mujoco.rollout`` threads (one process) and in worker processes (one per core),
  with the per-chunk divergence checks: the engine with the compiled callback;
- ``learn.sweep.sweep`` end to end: setups from the design, simulation, metrics, Parquet chunks;
- a 100-sample sweep of the whole default lap, wall time, and the bare engine on as many cars over the same lap
  (``--lap-samples 0`` skips it);
- a profile of a sweep of the whole lap in one process (``--profile-samples``, 0 skips it): the share of its time
  in the engine and in each of the sweep's own phases, which a busy machine scales alike.

A scan over cars per model (one thread) shows why the sweep puts 8 cars in a model. Ratios, not
absolute rates, are what to compare: the machine is shared and noisy (best of ``--repeat``).

    python bench/bench_sweep.py [--cars 32] [--duration 20] [--repeat 2] [--lap-samples 100] [--profile-samples 16]
"""

from __future__ import annotations

import argparse
import cProfile
import multiprocessing
import pstats
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import mujoco
import numpy as np
from bench_lap import native_controls, native_rig
from mujoco import rollout

from learn import engine, sweep
from learn.space import SearchSpace, load_space
from replay.engine import callback
from replay.engine.runner import CHUNK_STEPS, CONTROL_SPEC, rollout_rigs
from replay.full_car.rig import Rig
from replay.road.track import default_lap
from replay.sheets.sheet import SetupError


def feasible_setups(space: SearchSpace, n: int) -> list:
    setups = []
    for k, values in enumerate(space.sample(4 * n, seed=0)):
        try:
            setups.append(space.setup(values, name=f"sample {k}"))
        except SetupError:
            continue
    return setups[:n]


def batched_rigs(setups) -> list[Rig]:
    n = engine.CARS_PER_MODEL
    return [Rig(setups[i : i + n], visuals=False) for i in range(0, len(setups), n)]


def best_of(repeat: int, run) -> float:
    return best_in_rounds(repeat, {"run": run})["run"]


def best_in_rounds(repeat: int, runs: dict) -> dict[str, float]:
    """Best wall time of each run over ``repeat`` rounds, the runs taking turns (so that a busy spell of the
    shared machine hits all of them)."""
    best = dict.fromkeys(runs, np.inf)
    for _ in range(repeat):
        for name, run in runs.items():
            started = time.perf_counter()
            run()
            best[name] = min(best[name], time.perf_counter() - started)
    return best


def bare_engine(rigs, controls, states, threads) -> Callable[[], None]:
    """The bare engine on the rigs' cars (:func:`bench_lap.native_rig`, built here, untimed), ready to run as
    :func:`replay.engine.runner.rollout_rigs` steps the full model: chunks of ``CHUNK_STEPS``, a ``mujoco.rollout`` call
    each, ``threads`` threads."""
    natives = [native_rig(rig, visuals=False) for rig in rigs]
    native = np.array([native_controls(r, n, c) for r, n, c in zip(rigs, natives, controls, strict=True)])
    datas = [mujoco.MjData(natives[0]) for _ in range(min(threads, len(rigs)))]

    def run() -> None:
        state = np.array(states)
        with callback.installed(None):
            for start in range(0, native.shape[1] - 1, CHUNK_STEPS):
                stop = min(start + CHUNK_STEPS, native.shape[1] - 1)
                result, _ = rollout.rollout(natives, datas, state, native[:, start:stop], control_spec=CONTROL_SPEC)
                state = result[:, -1]

    return run


def _simulate_in_worker(setups, drive):
    rigs = batched_rigs(setups)
    rollout_rigs(rigs, [r.controls(drive) for r in rigs], [r.initial_state(drive) for r in rigs])


def full_in_processes(setups, drive, workers):
    share = -(-len(setups) // workers)
    context = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        shares = [setups[i : i + share] for i in range(0, len(setups), share)]
        list(pool.map(_simulate_in_worker, shares, [drive] * len(shares)))


def cars_per_model_scan(space, drive, sizes):
    print("cars per model, one thread, full model vs bare engine (car-steps/s):")
    for n in sizes:
        rig = Rig(feasible_setups(space, n), visuals=False)
        control, state = rig.controls(drive), rig.initial_state(drive)
        steps = n * (drive.time_s.size - 1)
        full = best_of(2, lambda r=rig, c=control, s=state: rollout_rigs([r], [c], [s]))
        bare = best_of(2, bare_engine([rig], [control], [state], 1))
        print(f"  {n:4d} cars: full {steps / full:9.0f}   bare {steps / bare:9.0f}   {bare / full:.2f}x")


PHASES = {
    "engine (mujoco.rollout, with the callback)": [("~", "<built-in method mujoco._rollout.rollout>")],
    "divergence checks, state copies": [("replay/engine/runner.py", "rollout_rigs")],
    "setups from the design": [("learn/space.py", "setup")],
    "models built": [("replay/full_car/rig.py", "__init__")],
    "controls, settled initial states": [
        ("replay/full_car/rig.py", "controls"),
        ("replay/engine/rig.py", "initial_state"),
    ],
    "responses from the states": [("replay/full_car/rig.py", "response")],
    "metrics (periodograms)": [("learn/metrics.py", "metrics")],
    "Parquet chunks": [("learn/dataset.py", "write_chunk")],
}
"""Each phase of a sweep by the functions that do it (file, name): the outermost call where a name recurs."""


def profile_sweep(space, lap, samples: int) -> None:
    """The share of a one-process sweep's time in each phase (cProfile, cumulative times)."""
    profiler = cProfile.Profile()
    with tempfile.TemporaryDirectory() as out:
        profiler.runcall(
            sweep.sweep,
            samples=samples,
            out=Path(out),
            drive=lap,
            drive_source="default lap",
            space=space,
            workers=1,
            quiet=True,
        )
    stats = pstats.Stats(profiler).stats

    def cumulative(where: str, name: str) -> float:
        times = [ct for (file, _, fn), (_, _, _, ct, _) in stats.items() if file.endswith(where) and fn == name]
        return max(times, default=0.0)

    total = cumulative("learn/sweep.py", "sweep")
    seconds = {phase: sum(cumulative(*key) for key in keys) for phase, keys in PHASES.items()}
    seconds["divergence checks, state copies"] -= seconds["engine (mujoco.rollout, with the callback)"]
    seconds["other"] = total - sum(seconds.values())
    print(f"profile of a {samples}-sample sweep of the whole default lap in one process ({total:.1f} s):")
    for phase, spent in seconds.items():
        print(f"  {phase:44s} {spent:6.2f} s  {100 * spent / total:5.1f} %")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cars", type=int, default=32, help="cars of the batched comparison")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds of the default lap per car")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many rounds")
    parser.add_argument("--lap-samples", type=int, default=100, help="samples of the whole-lap sweep (0: skip)")
    parser.add_argument("--lap-repeat", type=int, default=2, help="best of this many whole-lap sweeps")
    parser.add_argument("--profile-samples", type=int, default=16, help="samples of the profiled sweep (0: skip)")
    args = parser.parse_args()
    cores = engine.cores()
    space = load_space()
    lap = default_lap()
    drive = Rig([space.baseline], visuals=False).prepare(lap, duration_s=args.duration)
    setups = feasible_setups(space, args.cars)
    rigs = batched_rigs(setups)
    controls, states = [r.controls(drive) for r in rigs], [r.initial_state(drive) for r in rigs]
    car_steps = len(setups) * (drive.time_s.size - 1)
    Rig.compiled_callback()

    with tempfile.TemporaryDirectory() as out:
        folders = (Path(out) / str(k) for k in range(args.repeat))
        runs = {
            "bare": bare_engine(rigs, controls, states, cores),
            "threads": lambda: rollout_rigs(rigs, controls, states, threads=cores),
            "processes": lambda: full_in_processes(setups, drive, cores),
            "sweep": lambda: sweep.sweep(
                samples=args.cars,
                out=next(folders),
                drive=lap,
                drive_source="default lap",
                space=space,
                duration_s=args.duration,
                workers=cores,
                quiet=True,
            ),
        }
        best = best_in_rounds(args.repeat, runs)
    bare, threads, processes, end_to_end = best["bare"], best["threads"], best["processes"], best["sweep"]
    simulated = sum(1 for values in space.sample(args.cars, seed=0) if _feasible(space, values))
    sweep_steps = simulated * (drive.time_s.size - 1)

    rate = car_steps / bare
    print(
        f"{len(setups)} cars, {engine.CARS_PER_MODEL} to a model, {args.duration:g} s of the default lap, {cores} cores"
    )
    print(f"  bare engine, native linear elements, rollout threads: {rate:9.0f} car-steps/s  1.00x")
    for name, seconds, steps in (
        ("full model, rollout threads", threads, car_steps),
        ("full model, worker processes", processes, car_steps),
        (f"learn.sweep end to end ({simulated} feasible)", end_to_end, sweep_steps),
    ):
        print(f"  {name:52s}: {steps / seconds:9.0f} car-steps/s  {steps / seconds / rate:.2f}x")
    cars_per_model_scan(space, Rig([space.baseline], visuals=False).prepare(lap, duration_s=5.0), (1, 4, 8, 16, 32, 64))
    if args.profile_samples:
        profile_sweep(space, lap, args.profile_samples)
    if args.lap_samples:
        lap_sweep(space, lap, args.lap_samples, cores, args.lap_repeat)


def lap_sweep(space, lap, samples: int, cores: int, repeat: int) -> None:
    """A sweep of the whole lap, end to end, against the bare engine on the same models (one per chunk, of its
    feasible setups), ``cores`` at a time as the sweep's workers step them, the two taking turns."""
    whole = Rig([space.baseline], visuals=False).prepare(lap)
    rigs = []
    for chunk in engine.plan_chunks(space.sample(samples, seed=0), engine.CARS_PER_MODEL):
        feasible = [space.setup(v) for v in chunk.parameters if _feasible(space, v)]
        rigs += [Rig(feasible, visuals=False)] if feasible else []
    bare_runs = [
        bare_engine(group, [r.controls(whole) for r in group], [r.initial_state(whole) for r in group], cores)
        for group in _same_size(rigs)
    ]
    statuses = {}
    with tempfile.TemporaryDirectory() as out:
        folders = (Path(out) / str(k) for k in range(repeat))

        def run_sweep() -> None:
            statuses.update(
                sweep.sweep(
                    samples=samples, out=next(folders), drive=lap, drive_source="default lap", space=space, quiet=True
                )[0]
            )

        best = best_in_rounds(repeat, {"sweep": run_sweep, "bare": lambda: [run() for run in bare_runs]})
    print(
        f"{samples}-sample sweep of the whole default lap ({lap.duration_s:.1f} s, {whole.time_s[1] * 1e3:g} ms step, "
        f"best of {repeat}): {best['sweep']:.1f} s wall, {sum(r.n_cars for r in rigs)} simulated, "
        f"{statuses['infeasible']} infeasible; the bare engine on the same models: {best['bare']:.1f} s; "
        f"the sweep takes {best['sweep'] / best['bare']:.2f}x its time"
    )


def _same_size(rigs: list[Rig]) -> list[list[Rig]]:
    """The rigs grouped by their number of cars (one rollout call takes models of one size)."""
    sizes = sorted({r.n_cars for r in rigs}, reverse=True)
    return [[r for r in rigs if r.n_cars == n] for n in sizes]


def _feasible(space, values) -> bool:
    try:
        space.setup(values)
    except SetupError:
        return False
    return True


if __name__ == "__main__":
    main()
