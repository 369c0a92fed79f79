"""Fresh processes with every compiled callback the project installs: none dies by a signal.

The short run of ``bench/bench_stress.py`` (its docstring says why each case and why many small mappings); the
long one is ``python bench/bench_stress.py --processes 300``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))

import bench_stress  # noqa: E402 (bench/ is not a package)

PROCESSES_PER_CASE = 4


def test_fresh_processes_with_every_callback_never_die_by_a_signal():
    failures = []
    tally = bench_stress.stress(
        PROCESSES_PER_CASE, jobs=2, progress=lambda case, status, tail: status and failures.append((case, status, tail))
    )
    assert not failures, failures[0]
    assert all(counts["ok"] == PROCESSES_PER_CASE for counts in tally.values()), tally
