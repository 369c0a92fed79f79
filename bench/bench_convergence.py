"""Convergence of the replay with the step: every step from 0.125 ms to the production step against the finest.

Each run prepares the default lap at its own step, as ``python -m replay.lap --step S`` does: the road is
low-passed at the rig's bandwidth on the lap's own samples and each step samples that road's spline, so the runs
differ by the step alone. Each is compared with the finest run at the coarse run's output times, per corner, on the
dynamic part of each channel (about its lap mean); the table gives the worst corner:

- waveform error: RMS of the difference / RMS of the finest run's signal;
- RMS error: |RMS - RMS of the finest run| / RMS of the finest run;

and the observed order between neighbouring steps, log2 of the ratio of their errors. It also
counts each wheel's flights (zero tyre load) on the finest run.

    python bench/bench_convergence.py [--steps-ms 0.125 0.25 0.5 1 2 2.5] [--duration S]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from replay.conventions import CORNERS
from replay.engine.response import Response, flights
from replay.full_car.rig import PRODUCTION_STEP_S, Rig
from replay.full_car.setup import load_setup
from replay.road.drive import Drive
from replay.road.track import default_lap

CHANNELS = {
    "tyre load": "tyre_load_n",
    "damper velocity": "damper_velocity_mps",
    "travel": "travel_m",
}


@dataclasses.dataclass(frozen=True)
class StepError:
    """One step's errors against the finest run, per channel: worst corner, as fractions."""

    step_s: float
    waveform: dict[str, float]
    rms: dict[str, float]
    wall_s: float


def replay_at(lap: Drive, step_s: float, setup, duration_s: float | None) -> tuple[Response, float]:
    """The response of ``setup`` to ``lap`` prepared and replayed at ``step_s``, and the wall time of the replay."""
    rig = Rig([setup], timestep_s=step_s)
    drive = rig.prepare(lap, duration_s=duration_s)
    started = time.perf_counter()
    qpos, qvel = rig.run(drive)
    return rig.responses(drive, qpos, qvel)[0], time.perf_counter() - started


def errors(response: Response, reference: Response, every: int) -> tuple[dict[str, float], dict[str, float]]:
    """Worst-corner waveform and RMS errors of ``response`` against ``reference`` taken at every ``every``-th row."""
    waveform, rms = {}, {}
    for label, name in CHANNELS.items():
        ours = getattr(response, name)
        theirs = getattr(reference, name)[::every][: ours.shape[0]]
        ours = ours[: theirs.shape[0]]
        ours, theirs = ours - ours.mean(axis=0), theirs - theirs.mean(axis=0)
        scale = np.sqrt(np.mean(theirs**2, axis=0))
        waveform[label] = float(np.max(np.sqrt(np.mean((ours - theirs) ** 2, axis=0)) / scale))
        rms[label] = float(np.max(np.abs(np.sqrt(np.mean(ours**2, axis=0)) - scale) / scale))
    return waveform, rms


def convergence(
    steps_s: list[float], *, duration_s: float | None = None, setup=None
) -> tuple[list[StepError], Response]:
    """Errors of each step (the first, finest, is the reference) on the default lap; and the reference response."""
    setup = setup or load_setup()
    finest = steps_s[0]
    lap = default_lap()
    reference, wall_s = replay_at(lap, finest, setup, duration_s)
    out = [StepError(finest, dict.fromkeys(CHANNELS, 0.0), dict.fromkeys(CHANNELS, 0.0), wall_s)]
    for step_s in steps_s[1:]:
        every = round(step_s / finest)
        if not np.isclose(every * finest, step_s):
            raise ValueError(f"steps: expected multiples of the finest step {finest}, got {step_s}")
        response, wall_s = replay_at(lap, step_s, setup, duration_s)
        out.append(StepError(step_s, *errors(response, reference, every), wall_s))
    return out, reference


def format_table(rows: list[StepError]) -> str:
    steps = rows[1:]
    header = f"| vs a {rows[0].step_s * 1e3:g} ms step | " + " | ".join(f"{r.step_s * 1e3:g} ms" for r in steps) + " |"
    lines = [header, "| --- |" + " --- |" * len(steps)]
    for kind in ("waveform", "rms"):
        for label in CHANNELS:
            values = [getattr(r, kind)[label] for r in steps]
            cells = [f"{100 * values[0]:.3g} %"]
            for previous, value, a, b in zip(values, values[1:], steps, steps[1:], strict=False):
                order = np.log(value / previous) / np.log(b.step_s / a.step_s) if previous > 0 and value > 0 else np.nan
                cells.append(f"{100 * value:.3g} % (order {order:.1f})")
            lines.append(
                f"| {label}, {'waveform' if kind == 'waveform' else 'RMS'} error | " + " | ".join(cells) + " |"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    production_ms = PRODUCTION_STEP_S * 1e3
    default_ms = [0.125 * 2**k for k in range(int(np.log2(production_ms / 0.125) + 1e-9) + 1)]
    default_ms += [production_ms] if not np.isclose(default_ms[-1], production_ms) else []
    parser.add_argument("--steps-ms", type=float, nargs="+", default=default_ms, help="finest first")
    parser.add_argument("--duration", type=float, help="only the first S seconds of the lap")
    args = parser.parse_args()
    rows, reference = convergence([s / 1e3 for s in args.steps_ms], duration_s=args.duration)
    print(f"default lap, baseline, RK4; production step {PRODUCTION_STEP_S * 1e3:g} ms; worst corner, about the mean")
    print(format_table(rows))
    print("wall time per run: " + ", ".join(f"{r.step_s * 1e3:g} ms {r.wall_s:.2f} s" for r in rows))
    count = flights(reference)
    for i, c in enumerate(CORNERS):
        print(
            f"  {c}: {count['flights'][i]:.0f} flights, {count['airborne_s'][i]:.3f} s in the air "
            f"({100 * count['airborne_share'][i]:.2f} % of the lap) on the {rows[0].step_s * 1e3:g} ms run"
        )


if __name__ == "__main__":
    main()
