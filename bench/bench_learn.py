"""Learning times: training the inverse map on 2,000 and 20,000 samples, and predicting + verifying a setup.

- 2,000: the real sweep given by ``--data`` (``python -m learn.sweep --samples 2000 --duration 20``).
- 20,000: synthetic, a real sweep would take ~1 h here: parameters sampled from the same space (Sobol), their
  features from a forward surrogate trained on the real sweep (:func:`learn.sensitivity.forward_surrogate`), so
  the map to learn is as hard as the real one; only the timing is reported for it.
- prediction: the network alone for one target, then one closed-loop pass (one simulation on the sweep's
  drive) and ``PASSES`` passes, for 1 target and for 20 at once.

Training is the default of ``python -m learn.train`` (rich features, one 64-64 tower per parameter, early
stopping, at most 1500 epochs; at most ``--large-epochs`` on the large set, whose time per epoch is the number
to scale), single process, on this machine's cores (torch threads = cores).

    python bench/bench_learn.py --data logs/sweep2000 [--large 20000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from learn import inverse
from learn.closed_loop import PASSES, close_loop
from learn.features import drive_from_record, feature_names, read_sweep, split
from learn.inverse import SetupMap
from learn.sensitivity import forward_surrogate
from learn.space import NAMES, space_from_record


def timed_training(x: np.ndarray, y: np.ndarray, *, epochs: int) -> tuple[float, int, SetupMap, dict]:
    parts = split(x.shape[0], seed=0)
    xs = {k: x[v] for k, v in parts.items()}
    ys = {k: y[v] for k, v in parts.items()}
    model = SetupMap.build(feature_names("rich"), NAMES, hidden=(64, 64), activation="silu", log_inputs=True)
    started = time.perf_counter()
    history = inverse.train(model, xs, ys, seed=0, epochs=epochs)
    return time.perf_counter() - started, len(history.train_mse), model, xs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="a real sweep (2,000 samples)")
    parser.add_argument("--large", type=int, default=20000, help="synthetic samples for the large timing")
    parser.add_argument("--epochs", type=int, default=1500, help="most epochs on the real sweep")
    parser.add_argument("--large-epochs", type=int, default=300, help="most epochs on the large set (time per epoch)")
    args = parser.parse_args()
    data = read_sweep(args.data)
    space = space_from_record(data.manifest["space"])
    x, y = data.features("rich"), data.parameters
    rows = []
    seconds, epochs, model, xs = timed_training(x, y, epochs=args.epochs)
    rows.append((f"train, real sweep, {x.shape[0]} ok of {data.manifest['samples']}", seconds, epochs))

    parts = split(x.shape[0], seed=0)
    surrogate = forward_surrogate(
        NAMES,
        feature_names("rich"),
        {k: y[v] for k, v in parts.items()},
        {k: x[v] for k, v in parts.items()},
        seed=0,
        epochs=args.epochs,
    )
    large_y = space.sample(args.large, seed=1)
    large_x = np.exp(surrogate(large_y))
    seconds, epochs, _, _ = timed_training(large_x, large_y, epochs=args.large_epochs)
    rows.append((f"train, synthetic, {args.large} samples", seconds, epochs))

    print(f"{'run':<48} {'wall':>9} {'epochs':>7} {'per epoch':>10}")
    for name, seconds, epochs in rows:
        print(f"{name:<48} {seconds:>8.1f}s {epochs:>7} {1000 * seconds / epochs:>8.1f}ms")

    drive = drive_from_record(data.manifest["drive"], space)
    target = xs["test"]
    started = time.perf_counter()
    model(target[:1])
    print(f"{'network alone, 1 target':<48} {1e3 * (time.perf_counter() - started):>8.2f}ms")
    for n, passes in ((1, 1), (1, PASSES), (20, 1), (20, PASSES)):
        started = time.perf_counter()
        loop = close_loop(model, surrogate, space, drive, target[:n], passes=passes)
        wall = time.perf_counter() - started
        worst = 100 * np.median(loop.best("worst"))
        print(
            f"{f'predict + verify, {n} target(s), {passes} pass(es)':<48} {wall:>8.2f}s  "
            f"({drive.duration_s:.0f} s drive; median worst error {worst:.2f} %)"
        )


if __name__ == "__main__":
    main()
