"""What the inverse setup map reads and predicts, taken from a sweep dataset (:mod:`learn.dataset`).

Features (the map's inputs) are response metrics of :mod:`learn.metrics`, in the model's two modes
(:mod:`learn.models`). For the car:

- ``paper``: the paper's four inputs, one scalar each, their **RMS** over the drive (about zero, as
  :func:`replay.engine.response.summary_metrics` computes it): roll, pitch, heave, total weight transfer.
- ``rich``: for roll, pitch, heave, weight transfer, the four suspension travels, damper velocities and
  tyre-load variations, every statistic the sweep keeps: RMS, peak, RMS in the body band (0-5 Hz), the
  mid band (5-10 Hz, the roll mode) and the wheel-hop band (10-30 Hz); 80 numbers. (Total tyre load is
  left out: its band RMS are the variation's.)

For the quarter car, ``paper`` is the RMS of its two outputs, suspension travel and tyre deflection, and
``rich`` every statistic of travel, tyre deflection, body acceleration and tyre-load variation.

Targets (its outputs), two kinds:

- ``parameters``: the search space's coordinates (``space.names``): for the car the scalars h, k_phi
  front and rear, and the curve-family parameters of the springs, bump stops, dampers and roll centres;
  for the quarter car k and c.
- ``table`` (the car only): the paper's kind of output (its network had 245): the scalars and every varied
  curve of both axles sampled on fixed grids (:data:`CURVE_GRIDS`), 215 numbers. It is there for
  comparison: a prediction of it need not be a physical curve, one of the family always is.

The sweep's manifest holds the search space, the car (its vehicle sheet) and the drive;
:func:`learn.space.space_from_record` and :func:`drive_from_record` rebuild them, so that a trained model
can replay its predictions on the car and the drive it learnt from.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from learn import dataset
from learn.curves import CURVE_GRIDS, CURVES, curve_values
from learn.dataset import DatasetError, drive_record, input_source
from learn.models import INDYCAR, PAPER_FEATURES, RICH_CHANNELS, RICH_FEATURES, VehicleModel  # noqa: F401
from learn.space import NAMES, Space, space_from_record
from replay.full_car.setup import Setup
from replay.input_files import read_json
from replay.road.drive import Drive, read_road_csv
from replay.road.inputs import INPUTS

TARGET_KINDS = ("parameters", "table")
SCALARS = (
    "static_ride_height_front_m",
    "static_ride_height_rear_m",
    "cog_height_m",
    "roll_stiffness_front_nm_per_deg",
    "roll_stiffness_rear_nm_per_deg",
)
TABLE_NAMES = SCALARS + tuple(f"{c}@{x:.4g}" for c in CURVES for x in CURVE_GRIDS[c.split(".")[1]])


class FeatureError(ValueError):
    """Data that cannot feed the inverse map: the message names the file, column or value."""


def feature_names(mode: str, model: VehicleModel = INDYCAR) -> tuple[str, ...]:
    if mode not in model.feature_modes:
        raise FeatureError(f"--features: expected one of {', '.join(model.feature_modes)}, got {mode!r}")
    return model.feature_modes[mode]


def target_names(kind: str, space=None) -> tuple[str, ...]:
    """The outputs of a target kind for a space (default: the car's)."""
    if kind not in TARGET_KINDS:
        raise FeatureError(f"--targets: expected one of {', '.join(TARGET_KINDS)}, got {kind!r}")
    names = NAMES if space is None else space.names
    if kind == "table" and names != NAMES:
        raise FeatureError(f"--targets table: {space.model.called} has only its parameters; use --targets parameters")
    return names if kind == "parameters" else TABLE_NAMES


# -- curves ----------------------------------------------------------------------------------------


def table_vector(setup: Setup, car=None) -> np.ndarray:
    """(len(TABLE_NAMES),) the scalars on ``car`` (:meth:`replay.full_car.setup.Setup.scalars`), then every curve of
    :func:`curve_values`."""
    curves = curve_values(setup)
    return np.concatenate([list(setup.scalars(car).values()), *(curves[c] for c in CURVES)])


def curves_of_table(vector: np.ndarray) -> dict[str, np.ndarray]:
    """The curves of a table vector (or of (n, len(TABLE_NAMES)) rows), the inverse of :func:`table_vector`."""
    out, start = {}, len(SCALARS)
    for name in CURVES:
        size = CURVE_GRIDS[name.split(".")[1]].size
        out[name] = vector[..., start : start + size]
        start += size
    return out


def curve_errors(predicted: np.ndarray, true: np.ndarray) -> dict[str, np.ndarray]:
    """Per curve, the RMS over its grid of predicted - true, as a fraction of the true curve's range (max - min);
    table vectors (n, len(TABLE_NAMES)) in, (n,) per curve out."""
    p, t = curves_of_table(np.atleast_2d(predicted)), curves_of_table(np.atleast_2d(true))
    return {name: np.sqrt(np.mean((p[name] - t[name]) ** 2, axis=-1)) / np.ptp(t[name], axis=-1) for name in CURVES}


# -- a sweep's rows as arrays -----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SweepData:
    """The ok samples of a sweep.

    Attributes:
        folder: the sweep folder.
        manifest: its ``sweep.json``.
        space: the search space it was made with (:mod:`learn.space`; ``space.model`` is the vehicle).
        sample_id: (n,) the ok samples' ids.
        parameters: (n, len(space.names)) their setup parameters.
        metrics: (n, len(space.model.metric_columns)) their response metrics.
        sha256: hash of the manifest's space and drive and of these arrays: what a model was trained on.
    """

    folder: Path
    manifest: dict
    space: Space
    sample_id: np.ndarray
    parameters: np.ndarray
    metrics: np.ndarray
    sha256: str

    def columns(self, names) -> np.ndarray:
        """(n, len(names)) metric columns by name."""
        index = {name: k for k, name in enumerate(self.space.model.metric_columns)}
        missing = [n for n in names if n not in index]
        if missing:
            raise FeatureError(f"{self.folder}: no metric column {missing[0]!r} in the dataset")
        return self.metrics[:, [index[n] for n in names]]

    def features(self, mode: str) -> np.ndarray:
        return self.columns(feature_names(mode, self.space.model))

    def targets(self, kind: str) -> np.ndarray:
        """(n, n_targets) the setup parameters, or the table vector of each sample's setup."""
        if target_names(kind, self.space) == self.space.names:
            return self.parameters
        return np.array([table_vector(self.space.setup(p), self.space.car) for p in self.parameters])


def read_sweep(folder: Path) -> SweepData:
    """The ok rows of a sweep folder; raises :class:`FeatureError` for a folder that is not one or has none."""
    folder = Path(folder)
    manifest_path = folder / dataset.MANIFEST
    if not os.path.isfile(manifest_path):
        raise FeatureError(
            f"{folder}: not a sweep dataset (no {dataset.MANIFEST}); make one with python -m learn.sweep"
        )
    try:
        manifest = dataset.read_manifest(manifest_path)
        table = dataset.read_samples(folder)
    except (DatasetError, OSError, ValueError) as err:
        raise FeatureError(f"{folder}: unreadable sweep dataset ({err})") from None
    if manifest.get("format") != dataset.FORMAT:
        raise FeatureError(f"{manifest_path}: format {manifest.get('format')!r}, expected {dataset.FORMAT!r}")
    space = space_from_record(manifest["space"], manifest.get("car"))
    ok = np.array(table["status"].to_pylist(), dtype=object) == "ok"
    if not ok.any():
        raise FeatureError(f"{folder}: no ok samples ({table.num_rows} rows): nothing to learn from")
    ids = table["sample_id"].to_numpy()[ok]
    parameters = np.column_stack([table[n].to_numpy()[ok] for n in space.names])
    metrics = np.column_stack([table[n].to_numpy()[ok] for n in space.model.metric_columns])
    digest = dataset.sha256(
        json.dumps([manifest["space_sha256"], manifest["drive"]["sha256"]]).encode()
        + b"".join(np.ascontiguousarray(a).tobytes() for a in (ids, parameters, metrics))
    )
    return SweepData(folder, manifest, space, ids, parameters, metrics, digest)


def split(n: int, *, seed: int, fractions=(0.70, 0.15, 0.15)) -> dict[str, np.ndarray]:
    """Indices of a seeded random train / validation / test split (NFTOOL's 70/15/15)."""
    order = np.random.default_rng(seed).permutation(n)
    n_train = int(round(fractions[0] * n))
    n_val = int(round(fractions[1] * n))
    return {"train": order[:n_train], "validation": order[n_train : n_train + n_val], "test": order[n_train + n_val :]}


# -- the space and the drive a sweep was made with ----------------------------------------------------


def drive_from_record(record: Mapping, space: Space) -> Drive:
    """The prepared drive a manifest's ``drive`` describes, rebuilt from its source and checked against its hash."""
    source = record["source"]
    inputs = {input_source(name): build for name, build in INPUTS.items()}
    if source in inputs:
        drive = inputs[source]()
    elif os.path.isfile(Path(source)):
        drive = read_road_csv(Path(source))
    else:
        raise FeatureError(f"the sweep's drive {source!r} is not here: cannot replay setups on it")
    prepared = space.model.rig([space.baseline], visuals=False).prepare(drive, duration_s=record["duration_s"])
    if drive_record(prepared, source)["sha256"] != record["sha256"]:
        raise FeatureError(f"the drive {source!r} is not the one the sweep was made with (its samples differ)")
    return prepared


def response_metrics(path: Path) -> dict[str, float]:
    """Metric columns from a response file: a JSON whose ``metrics`` maps a column to a number (what
    ``python -m learn.optimize`` writes) or a channel to its statistics (``python -m replay.lap``'s summary)."""
    path = Path(path)
    try:
        metrics = read_json(path, "response file", FeatureError)["metrics"]
    except (KeyError, TypeError) as err:
        raise FeatureError(f"{path}: not a response file with a 'metrics' table ({err!r:.80})") from None
    out = {}
    for name, value in metrics.items():
        items = value.items() if isinstance(value, dict) else [(None, value)]
        for statistic, number in items:
            column = f"{name}_{statistic}" if statistic else name
            if isinstance(number, bool) or not isinstance(number, int | float) or not math.isfinite(number):
                raise FeatureError(f"{path}: metrics.{column}: expected a finite number, got {number!r}")
            out[column] = float(number)
    return out
