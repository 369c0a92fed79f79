"""Replaying setups given as points of the search space on a sweep's drive: the simulator in the loop.

The optimiser asks it for the metrics of a population, the closed loop for those of a prediction, the
report for whole responses. Points are simulated as a sweep's chunks are (``CARS_PER_MODEL`` cars to a
model, infeasible setups recorded, not simulated), so a point's metrics equal its row in a sweep on the
same drive.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from learn.metrics import METRIC_COLUMNS
from learn.space import NAMES, SearchSpace
from learn.sweep import CARS_PER_MODEL, SweepContext, cores, plan_chunks, run_local
from replay.car import Car
from replay.drive import Drive
from replay.response import Response
from replay.rig import Rig
from replay.setup import AXLES, Setup


@dataclasses.dataclass(frozen=True)
class Replayed:
    """What a batch of points gave.

    Attributes:
        status: (n,) ``ok``, ``diverged`` or ``infeasible``, as in a sweep.
        reason: (n,) why not ok, empty when ok.
        metrics: (n, len(METRIC_COLUMNS)), NaN where not ok.
    """

    status: np.ndarray
    reason: np.ndarray
    metrics: np.ndarray


def feasible(space: SearchSpace, values: np.ndarray, *, margin: float = 0.01) -> np.ndarray:
    """Points moved into the space's bounds (a network may step outside them), and each axle's k_phi raised to at
    least ``1 + margin`` times what its springs alone give (where the bounds allow): the nearest setup that needs no
    negative anti-roll bar (:meth:`replay.setup.Setup.check_feasible`)."""
    values = np.clip(np.atleast_2d(np.asarray(values, dtype=float)), space.lower, space.upper)
    track_m = Car.default().track_m
    for axle_name, axle, t_m in zip(AXLES, space.baseline.axles, track_m, strict=True):
        k_phi = NAMES.index(f"roll_stiffness_{axle_name}_nm_per_deg")
        rate = NAMES.index(f"spring_rate_{axle_name}_n_per_m")
        springs_only = values[:, rate] * axle.spring_motion_ratio**2 * t_m**2 / 2 * math.pi / 180  # N m/deg
        values[:, k_phi] = np.minimum(np.maximum(values[:, k_phi], (1 + margin) * springs_only), space.upper[k_phi])
    return values


def replay_points(space: SearchSpace, drive: Drive, values: np.ndarray, *, workers: int | None = None) -> Replayed:
    """Metrics of every point (n, n_parameters) of ``space`` over the prepared ``drive``, simulated as a sweep's
    chunks (:func:`learn.sweep.run_chunk`) in ``workers`` processes (default: one per core)."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    chunks = plan_chunks(values, CARS_PER_MODEL)
    workers = min(workers or cores(), len(chunks))
    results = sorted(run_local(SweepContext(space, drive), chunks, workers), key=lambda r: r.index)
    tables = [r.samples for r in results]
    column = {
        name: np.concatenate([t[name].to_numpy(zero_copy_only=False) for t in tables]) for name in ("status", "reason")
    }
    metrics = np.column_stack([np.concatenate([t[name].to_numpy() for t in tables]) for name in METRIC_COLUMNS])
    return Replayed(column["status"].astype(object), column["reason"].astype(object), metrics)


def responses(setups: list[Setup], drive: Drive) -> list[Response]:
    """Whole responses of a few setups over the prepared ``drive`` (for plots)."""
    rig = Rig(setups, visuals=False)
    qpos, qvel = rig.run(drive)
    return rig.responses(drive, qpos, qvel)
