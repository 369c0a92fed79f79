"""The numbers the commands write do not change when the code is only reorganised.

Three runs through the commands' own entry points (so that the test does not depend on where a function
lives): a stretch of the default lap, the real Calder log through drive-file iteration on the shipped car
(identifying the car takes minutes; docs/results.md has the check of that before and after a reorganisation),
and a small sweep of each vehicle. Every numeric column they write is compared with ``golden/outputs.json``:

- bit for bit (a SHA-256 of its float64 bytes) where the platform is the one that wrote the record (the same
  CPU features and the same numpy, scipy, numba and MuJoCo), the check that a move changed nothing;
- elsewhere, its sum, sum of squares and a few samples within a relative 1e-9, since a vectorised libm may
  round a last bit differently on another CPU.

A deliberate change of the numbers rewrites the record: ``SEVENPOST_WRITE_GOLDEN=1 pytest
tests/test_outputs_unchanged.py``, and the commit says why the numbers moved.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import platform
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq
import pytest

from learn import sweep
from replay import lap

GOLDEN = Path(__file__).resolve().parent / "golden" / "outputs.json"
SAMPLES_KEPT = 8
"""Samples of each column kept for the comparison within tolerance, evenly spaced."""
RTOL = 1e-9
OUTPUTS = ("default_lap.response", "calder.drive", "calder.response")
OUTPUTS += ("sweep.indycar.samples", "sweep.quarter-car.samples")


def platform_key() -> str:
    """What decides the last bits: the CPU's features and the numeric libraries' versions."""
    import mujoco
    import numba
    import scipy

    flags = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = hashlib.sha256(line.encode()).hexdigest()[:16]
                break
    versions = [np.__version__, scipy.__version__, numba.__version__, mujoco.__version__]
    return " ".join([platform.machine(), flags, *versions])


def column_record(values: np.ndarray) -> dict:
    values = np.ascontiguousarray(values, dtype=np.float64)
    picks = np.linspace(0, values.size - 1, min(SAMPLES_KEPT, values.size)).astype(int)
    finite = np.where(np.isfinite(values), values, 0.0)
    return {
        "sha256": hashlib.sha256(values.tobytes()).hexdigest(),
        "size": int(values.size),
        "sum": float(finite.sum()),
        "sum_of_squares": float(np.square(finite).sum()),
        "samples": [float(v) for v in values[picks]],
    }


def table_record(table) -> dict:
    """Every numeric column of a pyarrow table."""
    columns = {}
    for name in table.column_names:
        column = table.column(name)
        if pa.types.is_integer(column.type) or pa.types.is_floating(column.type):
            columns[name] = column_record(column.to_numpy(zero_copy_only=False))
    return columns


def quiet(main, argv) -> None:
    stderr = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(stderr):
        status = main(argv)
    assert status == 0, f"{argv}: exit {status}: {stderr.getvalue()}"


def default_lap_outputs(out: Path) -> dict:
    quiet(lap.main, ["--duration", "6", "--out", str(out), "--name", "lap", "--headless"])
    return {"default_lap.response": table_record(pq.read_table(out / "lap.response.parquet"))}


def real_log_outputs(out: Path, examples: Path) -> dict:
    log = examples / "motec_calder_2005.ld"
    argv = ["--telemetry", str(log), "--duration", "6", "--out", str(out), "--name", "calder", "--headless"]
    quiet(lap.main, [*argv, "--car", str(lap.DEFAULT_CAR), "--setup", str(lap.BASELINE)])  # as it is: not identified
    return {
        "calder.drive": table_record(pcsv.read_csv(out / "calder.drive.csv")),
        "calder.response": table_record(pq.read_table(out / "calder.response.parquet")),
    }


def sweep_outputs(out: Path) -> dict:
    """A sweep of the car and one of the quarter car."""
    records = {}
    for model in ("indycar", "quarter-car"):
        argv = ["--model", model, "--samples", "4", "--duration", "2", "--workers", "1", "--quiet"]
        quiet(sweep.main, [*argv, "--out", str(out / model)])
        records[f"sweep.{model}.samples"] = table_record(pq.read_table(out / model / "samples"))
    return records


@pytest.fixture(scope="module")
def outputs(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("unchanged")
    examples = Path(__file__).resolve().parent.parent / "examples"
    records = default_lap_outputs(root / "lap") | real_log_outputs(root / "calder", examples)
    records |= sweep_outputs(root / "sweep")
    if os.environ.get("SEVENPOST_WRITE_GOLDEN"):
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps({"platform": platform_key(), "outputs": records}, indent=1) + "\n")
    return records


@pytest.mark.parametrize("output", OUTPUTS)
def test_outputs_are_the_recorded_ones(outputs, output):
    golden = json.loads(GOLDEN.read_text())
    expected, found = golden["outputs"][output], outputs[output]
    assert sorted(found) == sorted(expected), f"{output}: columns changed"
    same_platform = golden["platform"] == platform_key()
    for name, record in expected.items():
        got = found[name]
        assert got["size"] == record["size"], f"{output}.{name}: {got['size']} values, recorded {record['size']}"
        if same_platform:
            assert got["sha256"] == record["sha256"], f"{output}.{name}: not bit for bit the recorded values"
        for key in ("sum", "sum_of_squares", "samples"):
            np.testing.assert_allclose(got[key], record[key], rtol=RTOL, atol=1e-300, err_msg=f"{output}.{name}.{key}")
