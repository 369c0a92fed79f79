"""Fresh processes, each of which installs the project's compiled callbacks: none may die by a signal.

Every CLI run and every sweep worker is a new process that finds the struct offsets its compiled callbacks read
and installs them before it steps a car; a read outside a struct's own memory shows as a death by SIGSEGV in a
share of such processes, whichever page happens to follow the struct. Each case here runs as a fresh Python under
faulthandler (a crash prints its trace) with glibc's mmap threshold at 64 kB, so that memory lies in many small
mappings and an out-of-bounds read meets an unmapped page far more often than under the default allocator. The
cases cover every callback the project installs:

- ``heave-inerters``: ``replay.lap`` with ``replay/full_car/setups/heave_inerter.toml``, the car's passive callback and
its
  control callback (the heave inerters' mass correction);
- ``quarter-car``: ``replay.quarter_car``, the quarter car's passive callback;
- ``sweep``: ``learn.sweep`` over the heave and inerter space, with two worker processes of its own.

Each death by a signal is printed with the end of its faulthandler trace; any other failure is counted apart.

    python bench/bench_stress.py [--processes 300] [--jobs 2]

``tests/test_stress.py`` runs a few of each in CI.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = {
    "heave-inerters": [
        "-m",
        "replay.lap",
        "--setup",
        str(ROOT / "replay" / "full_car" / "setups" / "heave_inerter.toml"),
        "--duration",
        "0.1",
        "--headless",
    ],
    "quarter-car": ["-m", "replay.quarter_car", "--input", "sine"],
    "sweep": [
        "-m",
        "learn.sweep",
        "--samples",
        "4",
        "--workers",
        "2",
        "--chunk-size",
        "1",
        "--duration",
        "0.05",
        "--quiet",
        "--space",
        str(ROOT / "learn" / "space_heave.toml"),
    ],
}
"""Each case's arguments to a fresh ``python -X faulthandler``; ``--out`` is added, a new folder per process."""
MANY_SMALL_MAPPINGS = "glibc.malloc.mmap_threshold=65536"


def run_case(case: str, timeout_s: float = 300.0) -> tuple[str, int, str]:
    """Run ``case`` once in a fresh process: (case, exit status (negative: the signal that ended it), output tail)."""
    environment = {**os.environ, "GLIBC_TUNABLES": MANY_SMALL_MAPPINGS, "PYTHONFAULTHANDLER": "1"}
    with tempfile.TemporaryDirectory(prefix="stress-") as out:
        arguments = [sys.executable, "-X", "faulthandler", *CASES[case], "--out", str(Path(out) / "out")]
        done = subprocess.run(
            arguments, cwd=ROOT, env=environment, capture_output=True, text=True, timeout=timeout_s, check=False
        )
    return case, done.returncode, (done.stdout + done.stderr)[-1500:]


def stress(processes_per_case: int, jobs: int, cases=tuple(CASES), progress=None) -> dict[str, Counter]:
    """Run every case ``processes_per_case`` times, ``jobs`` at a time: per case, a tally of ``ok``, ``signal``
    (with ``SIGSEGV`` etc. as well) and ``failed``; ``progress(case, status, tail)`` is called after each run."""
    tally = {case: Counter() for case in cases}
    runs = [case for _ in range(processes_per_case) for case in cases]
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        for case, status, tail in pool.map(run_case, runs):
            if status < 0:
                tally[case]["signal"] += 1
                tally[case][signal.Signals(-status).name] += 1
            else:
                tally[case]["ok" if status == 0 else "failed"] += 1
            if progress is not None:
                progress(case, status, tail)
    return tally


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--processes", type=int, default=300, help="fresh processes in all. Default: %(default)s")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 2, help="at a time. Default: one per core")
    args = parser.parse_args()
    per_case = max(1, args.processes // len(CASES))
    started, done = time.perf_counter(), Counter()

    def progress(case, status, tail):
        done["runs"] += 1
        if status != 0:
            what = signal.Signals(-status).name if status < 0 else f"exit status {status}"
            print(f"{case}: died by {what}:\n{tail}\n", flush=True)
        if done["runs"] % 10 == 0:
            print(f"{done['runs']}/{per_case * len(CASES)} processes", flush=True)

    tally = stress(per_case, args.jobs, progress=progress)
    wall_s = time.perf_counter() - started
    print(f"\n{'case':16s} {'runs':>5s} {'ok':>5s} {'signal':>7s} {'failed':>7s}")
    for case, counts in tally.items():
        runs = counts["ok"] + counts["signal"] + counts["failed"]
        print(f"{case:16s} {runs:5d} {counts['ok']:5d} {counts['signal']:7d} {counts['failed']:7d}")
    deaths = sum(counts["signal"] for counts in tally.values())
    runs = per_case * len(CASES)
    print(f"{runs} fresh processes in {wall_s:.0f} s, {args.jobs} at a time: {deaths} died by a signal")
    return 1 if deaths or any(counts["failed"] for counts in tally.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
