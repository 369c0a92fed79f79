"""The paper's quarter-car search space: spring rate k and damping c around the quarter-car sheet's."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import ClassVar

import numpy as np

from learn.bounds import (
    DAMPER_RATE,
    SPRING_RATE,
    Parameter,
    SpaceError,
    baseline_setup,
    check_space_keys,
    read_bounds,
    record_bounds,
    sample,
)
from learn.families import scaled_curve
from learn.models import QUARTER_CAR, VehicleModel
from replay.quarter_car.setup import (
    QUARTER_CAR_BASELINE,
    QuarterCarSetup,
    load_quarter_car_setup,
    quarter_car_setup_from_dict,
)

QUARTER_CAR_PARAMETERS = (
    Parameter(
        "spring_rate_n_per_m",
        "spring rate k at design, at the spring (motion ratio 1: at the wheel), N/m",
        SPRING_RATE,
    ),
    Parameter("damper_rate_ns_per_m", "damping coefficient c at zero velocity, at the damper, N s/m", DAMPER_RATE),
)
QUARTER_CAR_NAMES = tuple(p.name for p in QUARTER_CAR_PARAMETERS)


@dataclasses.dataclass(frozen=True)
class QuarterCarSpace:
    """The paper's quarter-car search: spring rate k and damping c around the baseline sheet's (default +-50 %).

    The same file format as the car's space (``learn/quarter_car_space.toml``, ``model = "quarter-car"``); the
    inerter and the tyre stay the baseline sheet's. The spring and damper tables are scaled to the new slope
    at zero (:func:`scaled_curve`), so a non-linear baseline keeps its shape.
    """

    baseline: QuarterCarSetup
    lower: np.ndarray
    upper: np.ndarray
    sampler: str = "sobol"
    source: str = "space"

    model: ClassVar[VehicleModel] = QUARTER_CAR
    PARAMETERS: ClassVar[tuple[Parameter, ...]] = QUARTER_CAR_PARAMETERS
    KEYS: ClassVar[set[str]] = {"model", "baseline", "default_scale", "sampler", "bounds"}

    @classmethod
    def from_dict(cls, data: Mapping, *, source: str = "space", relative_to: Path | None = None) -> QuarterCarSpace:
        check_space_keys(source, data, cls.KEYS)
        baseline = baseline_setup(
            source,
            data.get("baseline", "quarter_car"),
            relative_to,
            load_quarter_car_setup,
            QUARTER_CAR_BASELINE.parent,
        )
        corner = baseline.corner
        for key, table in (
            ("spring_force_n_vs_compression_m", corner.spring),
            ("damper_force_n_vs_velocity_mps", corner.damper),
        ):
            if not table.slope_at(0.0) > 0:
                raise SpaceError(f"{source}: baseline: corner.{key}: expected a rising curve to scale")
        base = dict(zip(QUARTER_CAR_NAMES, cls._values(baseline), strict=True))
        return cls(baseline, *read_bounds(source, data, cls.PARAMETERS, base), source)

    @classmethod
    def from_record(cls, record: Mapping) -> QuarterCarSpace:
        baseline = quarter_car_setup_from_dict(record["baseline"], source="sweep manifest: space.baseline")
        return cls(baseline, *record_bounds(record, QUARTER_CAR_NAMES))

    @staticmethod
    def _values(setup: QuarterCarSetup) -> np.ndarray:
        return np.array([setup.corner.spring.slope_at(0.0), setup.corner.damper.slope_at(0.0)])

    @property
    def names(self) -> tuple[str, ...]:
        return QUARTER_CAR_NAMES

    def baseline_values(self) -> np.ndarray:
        return self._values(self.baseline)

    def to_dict(self) -> dict:
        return {
            "model": self.model.name,
            "baseline": self.baseline.to_dict(),
            "sampler": self.sampler,
            "bounds": {n: [float(lo), float(hi)] for n, lo, hi in zip(self.names, self.lower, self.upper, strict=True)},
        }

    def sample(self, n: int, *, seed: int) -> np.ndarray:
        return sample(self.lower, self.upper, self.sampler, n, seed=seed)

    def feasible(self, values: np.ndarray) -> np.ndarray:
        """Points moved into the bounds: every point inside them is a physical quarter car."""
        return np.clip(np.atleast_2d(np.asarray(values, dtype=float)), self.lower, self.upper)

    def setup(self, values: np.ndarray | Mapping[str, float], *, name: str = "sample") -> QuarterCarSetup:
        """The quarter car at one point of the space, validated as a sheet is."""
        if not isinstance(values, Mapping):
            values = dict(zip(self.names, np.asarray(values, dtype=float).tolist(), strict=True))
        corner = dataclasses.replace(
            self.baseline.corner,
            spring=scaled_curve(self.baseline.corner.spring, values["spring_rate_n_per_m"]),
            damper=scaled_curve(self.baseline.corner.damper, values["damper_rate_ns_per_m"]),
        )
        candidate = dataclasses.replace(self.baseline, name=name, corner=corner)
        return quarter_car_setup_from_dict(candidate.to_dict(), source=name)
