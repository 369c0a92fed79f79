"""The search space of a setup sweep: the paper's setup parameters, their bounds and sampling, and loading.

Every setup parameter of the paper is a coordinate of the IndyCar's space (:class:`SearchSpace`):
the static ride heights front and rear (the COG height h follows them), per axle the roll stiffness k_phi,
the roll-centre characteristic, the spring and the
damper characteristics. A curve is varied as a smooth family around the baseline sheet's curve
(:mod:`learn.families`), a scale and a few shape parameters, so that every sample is a physical
setup and the baseline values of the parameters give back the baseline curves exactly:

- spring: ``spring_rate_{axle}_n_per_m``, the coil rate at design (at the coil); the baseline coil
  table is scaled by rate / baseline rate.
- bump stop: ``bump_stop_gap_{axle}_m``, wheel travel from design to first contact; the baseline
  stop table moves along the travel axis, its shape kept.
- damper (force vs shaft velocity, > 0 in bump): ``damper_low_speed_slope_{axle}_ns_per_m`` (slope
  of the bump branch at zero), ``damper_knee_velocity_{axle}_mps`` (where the low-speed part ends:
  the baseline's is ``baseline_damper_knee_mps`` of the space file), ``damper_high_speed_slope_{axle}_ns_per_m``
  (bump slope just above the knee), and ``damper_rebound_ratio_{axle}`` (rebound / bump force at the
  knee). Each branch of the baseline is warped: below the knee its velocity axis is stretched to the
  new knee and its force scaled to the new low-speed slope; above the knee its slopes are scaled to
  the new high-speed slope, starting from the new knee force; the rebound branch is then scaled to
  the new ratio.
- roll centre (height above ground vs ride-height change): ``roll_centre_height_{axle}_m`` at
  design and ``roll_centre_slope_{axle}_m_per_m`` there; the baseline curve's deviation from its
  design height is scaled by slope / baseline slope and added to the new height.

The scalars are ``static_ride_height_{axle}_m`` (what an engineer sets with pushrods or perches: the floor's height
above the road at rest at the axle's aero reference point) and ``roll_stiffness_{axle}_nm_per_deg`` (N m/deg as in a
setup sheet). The COG height is no parameter: it follows the ride heights with the floor
(:func:`replay.full_car.setup.cog_height_at_ride_heights_m`), so the paper's h change is a ride-height change here.
Every other parameter is as measured at the setup's own ride height (a bump-stop gap, a roll-centre height at
design), so a ride-height change moves nothing else.

Optional groups of parameters (heave elements, inerters, the aero map, the wedge), which a space file names in
``extras``, are :mod:`learn.space_extras`'s; the default space has none, so its sweeps are what they were.

Bounds come from a TOML file (``learn/space.toml`` by default, :mod:`learn.bounds`). A sample can still
be infeasible (springs alone stiffer in roll than the asked k_phi, which would need a negative anti-roll
bar): :meth:`SearchSpace.setup` raises :class:`replay.full_car.setup.SetupError` naming the key, and a sweep
records it.

The quarter car's space (:class:`learn.quarter_car_space.QuarterCarSpace`,
``learn/quarter_car_space.toml``, ``model = "quarter-car"``) is the paper's, in the same file format;
:func:`load_space` reads either, by the file's ``model`` key (default ``indycar``). Both satisfy
:class:`Space`, which is all the learning side relies on.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import ClassVar, Protocol

import numpy as np

from learn import space_extras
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
    space_number,
)
from learn.families import (
    baseline_values,
    bump_stop_curve,
    check_family_baseline,
    damper_curve,
    roll_centre_curve,
    scaled_curve,
)
from learn.models import INDYCAR, QUARTER_CAR, VehicleModel, on_car
from learn.quarter_car_space import QuarterCarSpace
from replay.conventions import AXLES, Range
from replay.full_car.car import Car
from replay.full_car.setup import (
    SETUPS_DIR,
    AxleSetup,
    Setup,
    check_floor,
    cog_height_at_ride_heights_m,
    load_setup,
    setup_from_dict,
    springs_roll_stiffness_nm_per_rad,
)
from replay.input_files import read_toml
from replay.sheets.limits import CURVE_RANGES, RANGES

DEFAULT_SPACE = Path(__file__).resolve().parent / "space.toml"
QUARTER_CAR_SPACE = Path(__file__).resolve().parent / "quarter_car_space.toml"
DEFAULT_SPACES = {INDYCAR.name: DEFAULT_SPACE, QUARTER_CAR.name: QUARTER_CAR_SPACE}


def _axle_parameters(axle: str) -> list[Parameter]:
    rate = CURVE_RANGES["roll_centre_height_m_vs_ride_height_change_m"].max_slope
    return [
        Parameter(
            f"roll_stiffness_{axle}_nm_per_deg",
            f"{axle} roll stiffness k_phi (springs plus ARB), N m/deg",
            RANGES["roll_stiffness_nm_per_deg"],
        ),
        Parameter(f"spring_rate_{axle}_n_per_m", f"{axle} coil rate at design, at the coil, N/m", SPRING_RATE),
        Parameter(f"bump_stop_gap_{axle}_m", f"{axle} wheel travel to bump-stop contact, m", Range(0.0, 0.5, "m")),
        Parameter(
            f"damper_low_speed_slope_{axle}_ns_per_m", f"{axle} damper bump slope at zero velocity, N s/m", DAMPER_RATE
        ),
        Parameter(
            f"damper_knee_velocity_{axle}_mps",
            f"{axle} damper knee (end of the low-speed part), m/s",
            Range(0.0, 1.0, "m/s", low_inclusive=False),
        ),
        Parameter(
            f"damper_high_speed_slope_{axle}_ns_per_m", f"{axle} damper bump slope above the knee, N s/m", DAMPER_RATE
        ),
        Parameter(
            f"damper_rebound_ratio_{axle}",
            f"{axle} damper rebound / bump force at the knee",
            Range(0.0, 10.0, "", low_inclusive=False),
        ),
        Parameter(
            f"roll_centre_height_{axle}_m",
            f"{axle} roll-centre height above ground at design, m",
            CURVE_RANGES["roll_centre_height_m_vs_ride_height_change_m"].y,
        ),
        Parameter(
            f"roll_centre_slope_{axle}_m_per_m",
            f"{axle} roll-centre height change per ride-height change, m/m",
            Range(-rate, rate, "m/m"),
        ),
    ]


PARAMETERS: tuple[Parameter, ...] = (
    *(
        Parameter(
            f"static_ride_height_{axle}_m",
            f"{axle} static ride height (pushrod / perch), floor above the road at rest, m",
            RANGES["static_ride_height_m"],
        )
        for axle in AXLES
    ),
    *(p for axle in AXLES for p in _axle_parameters(axle)),
)
NAMES = tuple(p.name for p in PARAMETERS)


class Space(Protocol):
    """What the learning side needs of a search space, whichever vehicle it is for (:class:`SearchSpace` for
    the IndyCar, :class:`QuarterCarSpace`): its model, its parameters' names and bounds in the sheet's units,
    the seeded design, the nearest feasible points, and the setup at a point."""

    lower: np.ndarray
    upper: np.ndarray

    @property
    def model(self) -> VehicleModel: ...

    @property
    def names(self) -> tuple[str, ...]: ...

    def baseline_values(self) -> np.ndarray: ...

    def to_dict(self) -> dict: ...

    def sample(self, n: int, *, seed: int) -> np.ndarray: ...

    def feasible(self, values: np.ndarray) -> np.ndarray: ...

    def setup(self, values: np.ndarray | Mapping[str, float], *, name: str = "sample"): ...


@dataclasses.dataclass(frozen=True)
class SearchSpace:
    """Bounds of every parameter around a baseline setup, and how to sample them.

    Attributes:
        baseline: the setup the curve families are built around.
        knee0_mps: the baseline dampers' knee velocity (a point of both branches of both dampers).
        lower, upper: (n_parameters,) bounds in :data:`NAMES` order; lower == upper fixes a parameter.
        sampler: one of :data:`SAMPLERS`.
        source: the file it came from.
        car: the car whose setups these are (a vehicle sheet, :mod:`replay.full_car.car`).
    """

    baseline: Setup
    knee0_mps: float
    lower: np.ndarray
    upper: np.ndarray
    sampler: str = "sobol"
    source: str = "space"
    car: Car = dataclasses.field(default_factory=Car.default)
    extras: tuple[str, ...] = ()
    """Optional parameter groups after the paper's (:mod:`learn.space_extras`), from the file's ``extras``."""

    PARAMETERS: ClassVar[tuple[Parameter, ...]] = PARAMETERS
    KEYS: ClassVar[set[str]] = {
        "model",
        "baseline",
        "baseline_damper_knee_mps",
        "default_scale",
        "sampler",
        "bounds",
        "extras",
    }

    @classmethod
    def from_dict(
        cls, data: Mapping, *, source: str = "space", relative_to: Path | None = None, car: Car | None = None
    ) -> SearchSpace:
        check_space_keys(source, data, cls.KEYS)
        car = car or Car.default()
        loader = functools.partial(load_setup, car=car)
        baseline = baseline_setup(source, data.get("baseline", "baseline"), relative_to, loader, SETUPS_DIR)
        knee0 = space_number(source, "baseline_damper_knee_mps", data.get("baseline_damper_knee_mps", 0.10))
        for axle_name, axle in zip(AXLES, baseline.axles, strict=True):
            check_family_baseline(source, axle_name, axle, knee0)
        extras = space_extras.check_extras(source, data.get("extras", []), baseline)
        base = _values_of(baseline, knee0, car, extras)
        bounds = data.get("bounds")
        if isinstance(bounds, dict) and "cog_height_m" in bounds:
            raise SpaceError(
                f"{source}: bounds.cog_height_m: not a setup parameter: the COG follows the floor; bound "
                "static_ride_height_front_m and static_ride_height_rear_m instead"
            )
        lower, upper, sampler = read_bounds(source, data, cls.parameters(extras), base)
        _check_rake(source, lower, upper, car)
        return cls(baseline, knee0, lower, upper, sampler, source, car, extras)

    @classmethod
    def from_record(cls, record: Mapping, car: Car | None = None) -> SearchSpace:
        """The space a sweep manifest's ``space`` (:meth:`to_dict`) describes, of ``car`` (default: the IndyCar)."""
        car = car or Car.default()
        extras = tuple(record.get("extras", ()))
        return cls(
            setup_from_dict(record["baseline"], source="sweep manifest: space.baseline", car=car),
            float(record["baseline_damper_knee_mps"]),
            *record_bounds(record, tuple(p.name for p in cls.parameters(extras))),
            car=car,
            extras=extras,
        )

    @classmethod
    def parameters(cls, extras: tuple[str, ...] = ()) -> tuple[Parameter, ...]:
        """:attr:`PARAMETERS`, then each optional group's of ``extras`` (:data:`learn.space_extras.GROUPS`)."""
        return cls.PARAMETERS + space_extras.parameters(extras)

    @property
    def model(self) -> VehicleModel:
        """The IndyCar on this space's car."""
        return on_car(self.car)

    @property
    def names(self) -> tuple[str, ...]:
        """:data:`NAMES`, then those of the space's optional ``extras``."""
        return tuple(p.name for p in self.parameters(self.extras))

    def baseline_values(self) -> np.ndarray:
        """(n_parameters,) the baseline setup's values."""
        values = _values_of(self.baseline, self.knee0_mps, self.car, self.extras)
        return np.array([values[name] for name in self.names])

    def to_dict(self) -> dict:
        """What defines the space, as plain data (a sweep's manifest stores it and compares it on resume)."""
        return {
            "model": self.model.name,
            "baseline": self.baseline.to_dict(),
            "baseline_damper_knee_mps": self.knee0_mps,
            "sampler": self.sampler,
            "bounds": {n: [float(lo), float(hi)] for n, lo, hi in zip(self.names, self.lower, self.upper, strict=True)},
        } | ({"extras": list(self.extras)} if self.extras else {})  # only then: a default manifest is what it was

    def sample(self, n: int, *, seed: int) -> np.ndarray:
        """(n, n_parameters) samples, deterministic for (seed, n, bounds)."""
        return sample(self.lower, self.upper, self.sampler, n, seed=seed)

    def feasible(self, values: np.ndarray, *, margin: float = 0.01) -> np.ndarray:
        """Points moved into the bounds (a network may step outside them), and each axle's k_phi raised to at
        least ``1 + margin`` times what its springs alone give (where the bounds allow): the nearest setup that
        needs no negative anti-roll bar (:meth:`replay.full_car.setup.Setup.check_feasible`)."""
        values = np.clip(np.atleast_2d(np.asarray(values, dtype=float)), self.lower, self.upper)
        for axle_name, axle, t_m in zip(AXLES, self.baseline.axles, self.car.track_m, strict=True):
            k_phi = NAMES.index(f"roll_stiffness_{axle_name}_nm_per_deg")
            rate = NAMES.index(f"spring_rate_{axle_name}_n_per_m")
            wheel_rate = values[:, rate] * axle.spring_motion_ratio**2
            springs_only = np.radians(springs_roll_stiffness_nm_per_rad(wheel_rate, t_m))  # N m/rad -> N m/deg
            values[:, k_phi] = np.minimum(np.maximum(values[:, k_phi], (1 + margin) * springs_only), self.upper[k_phi])
        return values

    def setup(self, values: np.ndarray | Mapping[str, float], *, name: str = "sample") -> Setup:
        """The setup at one point of the space, validated as a setup sheet is; raises SetupError naming the key."""
        if not isinstance(values, Mapping):
            values = dict(zip(self.names, np.asarray(values, dtype=float).tolist(), strict=True))
        axles = {
            axle_name: self._axle(axle, axle_name, values)
            for axle_name, axle in zip(AXLES, self.baseline.axles, strict=True)
        }
        ride_height = (values["static_ride_height_front_m"], values["static_ride_height_rear_m"])
        candidate = dataclasses.replace(
            self.baseline,
            name=name,
            cog_height_m=cog_height_at_ride_heights_m(self.car, ride_height),
            static_ride_height_m=ride_height,
            **axles,
        )
        candidate = space_extras.apply(self.extras, candidate, values, self.baseline.ride_heights_m(self.car))
        return setup_from_dict(candidate.to_dict(), source=name, car=self.car)

    def _axle(self, axle: AxleSetup, axle_name: str, values: Mapping[str, float]) -> AxleSetup:
        def v(key: str) -> float:
            return values[key.format(axle=axle_name)]

        return dataclasses.replace(
            axle,
            roll_stiffness_nm_per_rad=math.degrees(v("roll_stiffness_{axle}_nm_per_deg")),
            spring=scaled_curve(axle.spring, v("spring_rate_{axle}_n_per_m")),
            bump_stop=bump_stop_curve(axle.bump_stop, v("bump_stop_gap_{axle}_m")),
            damper=damper_curve(
                axle.damper,
                knee0_mps=self.knee0_mps,
                low_speed_slope_ns_per_m=v("damper_low_speed_slope_{axle}_ns_per_m"),
                knee_velocity_mps=v("damper_knee_velocity_{axle}_mps"),
                high_speed_slope_ns_per_m=v("damper_high_speed_slope_{axle}_ns_per_m"),
                rebound_ratio=v("damper_rebound_ratio_{axle}"),
            ),
            roll_centre=roll_centre_curve(
                axle.roll_centre, v("roll_centre_height_{axle}_m"), v("roll_centre_slope_{axle}_m_per_m")
            ),
        )


def _values_of(baseline: Setup, knee0_mps: float, car: Car, extras: tuple[str, ...]) -> dict[str, float]:
    """Every parameter's value in the baseline setup on ``car``."""
    ride_height = baseline.ride_heights_m(car)
    values = {f"static_ride_height_{axle}_m": float(h) for axle, h in zip(AXLES, ride_height, strict=True)}
    return values | baseline_values(baseline, knee0_mps) | space_extras.baseline_values(extras, baseline)


def _check_rake(source: str, lower: np.ndarray, upper: np.ndarray, car: Car) -> None:
    """Raise SpaceError if a corner of the ride heights' bounds puts ``car``'s floor over its COG: the most rake
    either way (the lower bounds are above 0 by their range, so the floor clears the road at rest)."""
    front, rear = NAMES.index("static_ride_height_front_m"), NAMES.index("static_ride_height_rear_m")
    for ride_height in ((upper[front], lower[rear]), (lower[front], upper[rear])):
        check_floor(source, "bounds.static_ride_height_{front,rear}_m (most rake)", ride_height, car, SpaceError)


SPACES = {INDYCAR.name: SearchSpace, QuarterCarSpace.model.name: QuarterCarSpace}


def _model_class(source: str, data: Mapping):
    """The space class of the file's ``model``; keys of another model's space are a model mismatch."""
    name = data.get("model", INDYCAR.name)
    if not isinstance(name, str) or name not in SPACES:
        raise SpaceError(f"{source}: model: expected one of {', '.join(SPACES)}, got {name!r:.60}")
    cls = SPACES[name]
    bounds = data.get("bounds") if isinstance(data.get("bounds"), dict) else {}
    for other_name, other in SPACES.items():
        names = {p.name for p in other.PARAMETERS} - {p.name for p in cls.PARAMETERS}
        foreign = sorted((set(data) & (other.KEYS - cls.KEYS)) | (set(bounds) & names))
        if other is not cls and foreign:
            raise SpaceError(
                f"{source}: model: {name!r}, but {foreign[0]} belongs to the {other_name} model's space: "
                f"a model mismatch (model = {other_name!r}?)"
            )
    return cls


def load_space(path: Path = DEFAULT_SPACE, *, car: Car | None = None) -> Space:
    """Read and check a search-space TOML file; its ``model`` key (default ``indycar``) says whose space it is,
    ``car`` (default: the IndyCar) whose setups an IndyCar space's are."""
    path = Path(path)
    data = read_toml(path, "search-space file", SpaceError)
    cls = _model_class(str(path), data)
    return cls.from_dict(data, source=str(path), relative_to=path.parent, **_car_option(str(path), cls, car))


def space_from_record(record: Mapping, car: Mapping | None = None) -> Space:
    """The space a sweep manifest's ``space`` (``to_dict()`` of a space) describes, on the manifest's ``car``
    (:meth:`replay.full_car.car.Car.record`; none: the model's own car)."""
    cls = _model_class("sweep manifest", record)
    car = None if car is None else Car.from_record(car)
    return cls.from_record(record, **_car_option("sweep manifest", cls, car))


def _car_option(source: str, cls, car: Car | None) -> dict:
    """``car`` as the keyword of the IndyCar's space; no other model has a vehicle sheet."""
    if car is None:
        return {}
    if cls is not SearchSpace:
        raise SpaceError(f"{source}: a space of the {cls.model.name} model takes no vehicle sheet (the IndyCar's does)")
    return {"car": car}
