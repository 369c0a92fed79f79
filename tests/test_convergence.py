"""The production step against an 8 times finer one on the default lap: the accuracy budget, and the order.

Each run is ``python -m replay.lap --step S`` with the baseline sheet (with each tyre a sheet can choose) on the
lap's first 20 s (the fade-in, the start straight, braking
into T1 over its kerb, T2 and its kerb: both kerbs throw a wheel off the road), as a user checks convergence.
The road is conditioned on the lap's own samples, not on a step's grid, so every run's posts follow the same road
and the runs differ by the step alone (bench/bench_convergence.py prints the whole lap's table). Errors are on
each corner's signal about its mean, against the finest run.
"""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import with_axles

from replay import lap
from replay.conventions import CORNERS
from replay.full_car.rig import PRODUCTION_STEP_S
from replay.full_car.setup import load_setup
from replay.sheets.corner_setup import TYRE_MODELS

DURATION_S = 20.0
FINEST_S = PRODUCTION_STEP_S / 8
CHANNELS = {"road_m": "road_{}_m", "travel_m": "travel_{}_m", "tyre_load_n": "tyre_load_{}_n"}
"""The response's columns a run keeps, per corner."""


def dynamic(x: np.ndarray) -> np.ndarray:
    return x - x.mean(axis=0)


def waveform_error(x: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per corner: RMS of the difference over the RMS of the reference, both about their means."""
    return np.sqrt(np.mean((dynamic(x) - dynamic(reference)) ** 2, axis=0) / np.mean(dynamic(reference) ** 2, axis=0))


def rms_error(x: np.ndarray, reference: np.ndarray) -> np.ndarray:
    return np.abs(np.std(x, axis=0) / np.std(reference, axis=0) - 1.0)


@pytest.fixture(scope="module", params=TYRE_MODELS)
def runs(request, tmp_path_factory):
    """Per multiple of the finest step: the replay's road, tyre loads and travels, (n, 4) each, from its parquet;
    the baseline with each of the tyres a sheet can choose."""
    sheet = tmp_path_factory.mktemp("sheet") / f"baseline_{request.param}.toml"
    with_axles(load_setup(), tyre_model=request.param).write(sheet)
    out = {}
    for every in (1, 4, 8):
        folder = tmp_path_factory.mktemp(f"step{every}")
        argv = ["--duration", str(DURATION_S), "--step", repr(every * FINEST_S), "--out", str(folder), "--name", "lap"]
        argv += ["--setup", str(sheet)]
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            assert lap.main([*argv, "--headless"]) == 0
        table = pq.read_table(folder / "lap.response.parquet")
        out[every] = {n: np.column_stack([table.column(f.format(c)) for c in CORNERS]) for n, f in CHANNELS.items()}
    return out


def on_grid(runs, every: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Run ``every``'s channel and the finest run's at the same times."""
    ours = runs[every][name]
    return ours, runs[1][name][::every][: ours.shape[0]]


def test_every_step_replays_the_same_road(runs):
    """The posts' road at the production step and at an eighth of it, at the same times: within 0.01 % of its RMS
    (before, the road was low-passed on each step's own grid: 1.16 % apart on the default lap)."""
    road, reference = on_grid(runs, 8, "road_m")
    assert (np.abs(road - reference).max(axis=0) < 1e-4 * np.std(reference, axis=0)).all()


def test_the_production_step_keeps_the_accuracy_budget(runs):
    load, reference_load = on_grid(runs, 8, "tyre_load_n")
    travel, reference_travel = on_grid(runs, 8, "travel_m")
    assert (reference_load == 0.0).any(axis=0)[[0, 1]].all(), "the kerbs no longer lift the front wheels"
    print(f"at {PRODUCTION_STEP_S * 1e3:g} ms against {FINEST_S * 1e3:g} ms, worst corner:")
    print(
        f"  tyre load waveform {100 * waveform_error(load, reference_load).max():.2f} %, "
        f"RMS {100 * rms_error(load, reference_load).max():.3f} %"
    )
    print(
        f"  travel waveform {100 * waveform_error(travel, reference_travel).max():.3f} %, "
        f"RMS {100 * rms_error(travel, reference_travel).max():.4f} %"
    )
    assert waveform_error(load, reference_load).max() < 0.05
    assert rms_error(load, reference_load).max() < 0.01
    assert waveform_error(travel, reference_travel).max() < 0.005
    assert rms_error(travel, reference_travel).max() < 0.005


def test_the_error_falls_faster_than_first_order(runs):
    """Halving the step from the production one cuts the tyre-load error by more than 2^1.5 (a clipped load
    gave 2, first order, on main); the travel's too."""
    for name in ("tyre_load_n", "travel_m"):
        coarse = waveform_error(*on_grid(runs, 8, name)).max()
        half = waveform_error(*on_grid(runs, 4, name)).max()
        order = np.log2(coarse / half)
        print(
            f"{name}: observed order {order:.2f} between {PRODUCTION_STEP_S * 1e3:g} and {PRODUCTION_STEP_S * 500:g} ms"
        )
        assert order > 1.5
