"""The simulation engine of the learning side: setups of a search space replayed over one drive, headless.

:func:`simulate` replays a prepared drive on many setups, ``CARS_PER_MODEL`` cars to an MjModel, holding
a car that diverges while its neighbours run on (:func:`replay.engine.runner.rollout_rigs`). A :class:`Chunk` of
samples is the unit of work and of resumption: :func:`run_chunk` builds its setups (an infeasible one is
recorded, not simulated), simulates and tabulates them as the dataset's rows (:mod:`learn.dataset`).
:func:`run_local` runs chunks in worker processes that die with their parent, :func:`ray_cluster` as Ray
tasks. ``python -m learn.sweep`` is the command over it; evaluation, features and prediction use it too.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import math
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np
import pyarrow as pa

from learn import dataset
from learn.models import INDYCAR, VehicleModel
from learn.space import Space
from replay.engine.runner import rollout_rigs
from replay.road.drive import Drive
from replay.sheets.sheet import SetupError

CARS_PER_MODEL = 8
"""Cars per MjModel: MuJoCo's site transmissions (the aeroloaders) cost O(model size) each, so beyond about
8-16 cars a bigger model gets slower per car (README, "Setup sweeps")."""


class SweepError(ValueError):
    """Bad sweep input: the message names the option or file."""


@dataclasses.dataclass(frozen=True)
class CarResult:
    """What one simulated setup gave: ``status`` ok or diverged, and its metrics and time series when ok."""

    status: str
    reason: str = ""
    diverged_time_s: float = math.nan
    metrics: dict[str, float] | None = None
    timeseries: dict[str, np.ndarray] | None = None


def simulate(
    setups: Sequence,
    drive: Drive,
    *,
    model: VehicleModel = INDYCAR,
    timeseries: int | None = None,
    cars_per_model: int = CARS_PER_MODEL,
) -> list[CarResult]:
    """Replay one prepared drive (:meth:`replay.engine.rig.PostRig.prepare`) on every setup of ``model``,
    ``cars_per_model`` cars to an MjModel.

    A car that diverges is held still and recorded (:func:`replay.engine.runner.rollout_rigs`); the others go on
    unchanged. ``timeseries``: also keep the decimated time series, every ``timeseries``-th step.
    """
    rigs = [model.rig(setups[i : i + cars_per_model], visuals=False) for i in range(0, len(setups), cars_per_model)]
    results: list[CarResult] = []
    for size in dict.fromkeys(rig.n_cars for rig in rigs):  # rigs of one size share a rollout call
        batch = [rig for rig in rigs if rig.n_cars == size]
        controls = [rig.controls(drive) for rig in batch]
        states = [rig.initial_state(drive) for rig in batch]
        rolled = rollout_rigs(batch, controls, states)
        for rig, (qpos, qvel, diverged) in zip(batch, rolled, strict=True):
            for car in range(rig.n_cars):
                if car in diverged:
                    results.append(CarResult("diverged", diverged[car].reason, diverged[car].time_s))
                    continue
                response = rig.response(drive, qpos, qvel, car)
                series = model.decimated(response, timeseries) if timeseries else None
                results.append(CarResult("ok", metrics=model.metrics(response), timeseries=series))
    return results


# -- one chunk: the unit of work and of resumption ---------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SweepContext:
    """What every chunk of a sweep shares: the space (:mod:`learn.space`, it knows its model), the prepared
    drive, what to keep."""

    space: Space
    drive: Drive
    timeseries: int | None = None
    cars_per_model: int = CARS_PER_MODEL


@dataclasses.dataclass(frozen=True)
class Chunk:
    """Samples ``ids`` (n,) of the design, with their parameters (n, n_parameters), written as chunk ``index``."""

    index: int
    ids: np.ndarray
    parameters: np.ndarray


@dataclasses.dataclass(frozen=True)
class ChunkResult:
    """A chunk's rows (and time series)."""

    index: int
    samples: pa.Table
    timeseries: pa.Table | None


def run_chunk(context: SweepContext, chunk: Chunk) -> ChunkResult:
    """Build each sample's setup (an infeasible one is recorded, not simulated), simulate, tabulate."""
    setups, reasons = {}, {}
    for sample_id, values in zip(chunk.ids, chunk.parameters, strict=True):
        source = f"sample {sample_id}"
        try:
            setups[sample_id] = context.space.setup(values, name=source)
        except SetupError as err:
            reasons[sample_id] = str(err).removeprefix(source + ": ")
    model = context.space.model
    simulated = simulate(
        list(setups.values()),
        context.drive,
        model=model,
        timeseries=context.timeseries,
        cars_per_model=context.cars_per_model,
    )
    results = dict(zip(setups, simulated, strict=True))
    results.update({i: CarResult("infeasible", reason) for i, reason in reasons.items()})
    rows = [results[i] for i in chunk.ids]
    nan_metrics = dict.fromkeys(model.metric_columns, math.nan)
    columns = {
        "sample_id": chunk.ids,
        "status": [r.status for r in rows],
        "reason": [r.reason for r in rows],
        "diverged_time_s": [r.diverged_time_s for r in rows],
        **{name: chunk.parameters[:, k] for k, name in enumerate(context.space.names)},
        **{name: [(r.metrics or nan_metrics)[name] for r in rows] for name in model.metric_columns},
    }
    samples = pa.table(columns, schema=dataset.sample_schema(context.space))
    series = None
    if context.timeseries:
        kept = [(i, r.timeseries) for i, r in zip(chunk.ids, rows, strict=True) if r.timeseries is not None]
        series = pa.table(
            {
                "sample_id": np.concatenate([np.full(s["time_s"].size, i) for i, s in kept] or [[]]).astype(np.int64),
                **{c: np.concatenate([s[c] for _, s in kept] or [[]]) for c in ("time_s", *model.timeseries_channels)},
            },
            schema=dataset.timeseries_schema(model),
        )
    return ChunkResult(chunk.index, samples, series)


# -- executors -------------------------------------------------------------------------------------

_WORKER_CONTEXT: SweepContext | None = None
PR_SET_PDEATHSIG = 1
"""Linux's prctl option: the signal the kernel sends this process when the thread that forked it dies."""


def _init_worker(context: SweepContext, parent_pid: int) -> None:
    global _WORKER_CONTEXT
    _die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the sweep's to report, once; the pool ends its workers
    _WORKER_CONTEXT = context
    context.space.model.compiled_callback()


def _die_with_parent(parent_pid: int) -> None:
    """End this worker when the sweep ``parent_pid`` dies, even by SIGKILL, which runs none of its clean-up.

    On Linux the kernel sends SIGKILL (PR_SET_PDEATHSIG; the pool forks its workers from the sweep's main
    thread); everywhere, a daemon thread exits when the parent changes. A parent that died before either was
    set up is seen at once."""
    if sys.platform == "linux":
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(target=_exit_when_orphaned, args=(parent_pid,), daemon=True).start()


def _exit_when_orphaned(parent_pid: int, poll_s: float = 0.5) -> None:
    while os.getppid() == parent_pid:
        time.sleep(poll_s)
    os._exit(1)


def _run_in_worker(chunk: Chunk) -> ChunkResult:
    return run_chunk(_WORKER_CONTEXT, chunk)


def run_local(context: SweepContext, chunks: Sequence[Chunk], workers: int) -> Iterator[ChunkResult]:
    """Chunks in ``workers`` local processes (forked on Linux, where the compiled callback is inherited)."""
    if workers == 1 or len(chunks) <= 1:
        yield from (run_chunk(context, chunk) for chunk in chunks)
        return
    context.space.model.compiled_callback()
    method = "fork" if sys.platform == "linux" else "spawn"
    pool = ProcessPoolExecutor(
        min(workers, len(chunks)),
        mp_context=multiprocessing.get_context(method),
        initializer=_init_worker,
        initargs=(context, os.getpid()),
    )
    try:
        for future in as_completed([pool.submit(_run_in_worker, chunk) for chunk in chunks]):
            yield future.result()
    finally:
        pool.shutdown(cancel_futures=True)


RAY_CONNECT_TIMEOUT_S = 5.0
"""How long a Ray head's address may take to accept a connection: ray.init itself retries an unreachable one for
minutes, logging every try."""


@contextlib.contextmanager
def ray_cluster(address: str) -> Iterator[Callable[[SweepContext, Sequence[Chunk]], Iterator[ChunkResult]]]:
    """Connected to the Ray cluster at ``address`` (``auto``: the one this machine is part of) for the ``with``
    block, which gets what runs chunks there as Ray tasks (one CPU each, retried up to 3 times if a worker or
    node dies). A sweep connects before it makes anything, so that a cluster it cannot reach leaves nothing."""
    try:
        import ray
    except ImportError:
        raise SweepError(
            "--ray: ray is not installed; install the optional extra: pip install -e '.[ray]' (ray==2.61.0)"
        ) from None
    _check_reachable(address)
    try:
        ray.init(address=address, log_to_driver=False, logging_level="warning")
    except (ConnectionError, ValueError, RuntimeError) as err:
        raise SweepError(f"--ray {address}: cannot connect to a Ray cluster ({' '.join(str(err).split())})") from None

    def run(context: SweepContext, chunks: Sequence[Chunk]) -> Iterator[ChunkResult]:
        task = ray.remote(num_cpus=1, max_retries=3)(run_chunk)
        shared = ray.put(context)
        pending = [task.remote(shared, chunk) for chunk in chunks]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])

    try:
        yield run
    finally:
        ray.shutdown()


def _check_reachable(address: str) -> None:
    """A head node's ``HOST:PORT`` (or ``ray://HOST:PORT``, a Ray client server's) accepts a TCP connection within
    :data:`RAY_CONNECT_TIMEOUT_S`; ``auto`` and ``local`` are Ray's to find."""
    if address in ("auto", "local"):
        return
    host, colon, port = address.removeprefix("ray://").rpartition(":")
    if not colon or not host or not port.isdigit():
        raise SweepError(f"--ray {address}: expected auto or a head node's HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=RAY_CONNECT_TIMEOUT_S).close()
    except (OSError, OverflowError) as err:
        raise SweepError(f"--ray {address}: cannot reach a Ray cluster there ({err})") from None


def cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def plan_chunks(parameters: np.ndarray, chunk_size: int) -> list[Chunk]:
    n = parameters.shape[0]
    return [
        Chunk(k, np.arange(start, min(start + chunk_size, n)), parameters[start : start + chunk_size])
        for k, start in enumerate(range(0, n, chunk_size))
    ]
