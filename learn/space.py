"""The search space of a setup sweep: the paper's setup parameters, curve families, bounds, sampling.

Every setup parameter of the paper is a coordinate of the space: COG height h, per axle the roll
stiffness k_phi, the roll-centre characteristic, the spring and the damper characteristics. A curve
is varied as a smooth family around the baseline sheet's curve, a scale and a few shape parameters,
so that every sample is a physical setup (monotone springs and dampers through zero, stops outside
design, a roll centre that is a function of ride height), and the baseline values of the
parameters give back the baseline curves exactly:

- spring: ``spring_rate_{axle}_n_per_m``, the coil rate at design (at the coil); the baseline coil
  table is scaled by rate / baseline rate.
- bump stop: ``bump_stop_gap_{axle}_m``, wheel travel from design to first contact; the baseline
  stop table moves along the travel axis, its shape kept.
- damper (force vs shaft velocity, > 0 in bump): ``damper_low_speed_slope_{axle}_ns_per_m`` (slope
  of the bump branch at zero), ``damper_knee_velocity_{axle}_mps`` (where the low-speed part ends:
  the baseline's, ``baseline_damper_knee_mps`` of the space file, is 0.10 m/s, where its slope falls;
  below it the baseline's slope rises, at the front 3000 N s/m to 0.05 m/s and 5000 to the knee, and
  above it 2333), ``damper_high_speed_slope_{axle}_ns_per_m`` (bump slope just above the knee), and
  ``damper_rebound_ratio_{axle}`` (rebound / bump force at the knee). Each branch of the baseline is
  warped: below the knee its velocity axis is stretched to the new knee and its force scaled to the
  new low-speed slope; above the knee its slopes are scaled to the new high-speed slope, starting
  from the new knee force; the rebound branch is then scaled to the new ratio.
- roll centre (height above ground vs ride-height change): ``roll_centre_height_{axle}_m`` at
  design and ``roll_centre_slope_{axle}_m_per_m`` there; the baseline curve's deviation from its
  design height is scaled by slope / baseline slope and added to the new height.

The scalars are ``cog_height_m`` and ``roll_stiffness_{axle}_nm_per_deg`` (N m/deg as in a setup
sheet). Bounds come from a TOML file (``learn/space.toml`` by default): every parameter within
``default_scale`` (0.5 to 1.5) times its baseline value unless ``[bounds]`` gives it
``[lower, upper]`` in its own unit. A sample can still be infeasible (springs alone stiffer in roll
than the asked k_phi, which would need a negative anti-roll bar): :meth:`SearchSpace.setup` raises
:class:`replay.setup.SetupError` naming the key, and a sweep records it.

The quarter car's space (:class:`QuarterCarSpace`, ``learn/quarter_car_space.toml``, ``model =
"quarter-car"``) is the paper's: spring rate ``spring_rate_n_per_m`` and damping
``damper_rate_ns_per_m`` around the quarter-car sheet's, in the same file format; :func:`load_space`
reads either, by the file's ``model`` key (default ``indycar``).

Sampling is seeded: scrambled Sobol (``sampler = "sobol"``, the first n points of the sequence, so a
larger sweep with the same seed starts with the smaller one) or a Latin hypercube
(``"latin-hypercube"``), from ``scipy.stats.qmc``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import ClassVar, Protocol

import numpy as np
from scipy.stats import qmc

from learn.models import INDYCAR, QUARTER_CAR, VehicleModel, on_car
from replay.car import Car
from replay.setup import (
    AXLES,
    CURVE_RANGES,
    RANGES,
    SETUPS_DIR,
    AxleSetup,
    QuarterCarSetup,
    Setup,
    SetupError,
    load_quarter_car_setup,
    load_setup,
    quarter_car_setup_from_dict,
    setup_from_dict,
    springs_roll_stiffness_nm_per_rad,
)
from replay.tables import Range, Table, real_number

DEFAULT_SPACE = Path(__file__).resolve().parent / "space.toml"
QUARTER_CAR_SPACE = Path(__file__).resolve().parent / "quarter_car_space.toml"
DEFAULT_SPACES = {INDYCAR.name: DEFAULT_SPACE, QUARTER_CAR.name: QUARTER_CAR_SPACE}
SAMPLERS = ("sobol", "latin-hypercube")


class SpaceError(ValueError):
    """A search-space file that cannot define a space: the message names the file and the key."""


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One coordinate of the space.

    Attributes:
        name: the dataset column, with its unit.
        description: what it is, for the documentation.
        limits: the race car's range of the parameter (both bounds must lie in it), as a setup sheet's
            (:data:`replay.setup.RANGES`, :data:`replay.setup.CURVE_RANGES`) where it is one of its values.
    """

    name: str
    description: str
    limits: Range

    def check(self, source: str, value: float, what: str) -> None:
        if not self.limits.contains(value):
            raise SpaceError(f"{source}: bounds.{self.name}: expected its {what} in {self.limits}, got {value:g}")


_SPRING_RATE = Range(0.0, CURVE_RANGES["spring_force_n_vs_compression_m"].max_slope, "N/m", low_inclusive=False)
_DAMPER_RATE = Range(0.0, CURVE_RANGES["damper_force_n_vs_velocity_mps"].max_slope, "N s/m", low_inclusive=False)


def _axle_parameters(axle: str) -> list[Parameter]:
    rate = CURVE_RANGES["roll_centre_height_m_vs_ride_height_change_m"].max_slope
    return [
        Parameter(
            f"roll_stiffness_{axle}_nm_per_deg",
            f"{axle} roll stiffness k_phi (springs plus ARB), N m/deg",
            RANGES["roll_stiffness_nm_per_deg"],
        ),
        Parameter(f"spring_rate_{axle}_n_per_m", f"{axle} coil rate at design, at the coil, N/m", _SPRING_RATE),
        Parameter(f"bump_stop_gap_{axle}_m", f"{axle} wheel travel to bump-stop contact, m", Range(0.0, 0.5, "m")),
        Parameter(
            f"damper_low_speed_slope_{axle}_ns_per_m", f"{axle} damper bump slope at zero velocity, N s/m", _DAMPER_RATE
        ),
        Parameter(
            f"damper_knee_velocity_{axle}_mps",
            f"{axle} damper knee (end of the low-speed part), m/s",
            Range(0.0, 1.0, "m/s", low_inclusive=False),
        ),
        Parameter(
            f"damper_high_speed_slope_{axle}_ns_per_m", f"{axle} damper bump slope above the knee, N s/m", _DAMPER_RATE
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
    Parameter("cog_height_m", "sprung-mass COG height h above the ground, m", RANGES["cog_height_m"]),
    *(p for axle in AXLES for p in _axle_parameters(axle)),
)
NAMES = tuple(p.name for p in PARAMETERS)


# -- curve families --------------------------------------------------------------------------------


def scaled_curve(baseline: Table, slope: float) -> Table:
    """The baseline table scaled to the slope ``slope`` at zero: a coil's rate at design, a linear damper's c."""
    return Table(baseline.name, baseline.x, baseline.y * (slope / baseline.slope_at(0.0)), baseline.extrapolate)


def bump_stop_curve(baseline: Table, gap_m: float) -> Table:
    """The baseline bump-stop table moved so that contact (its first point) is at ``gap_m``."""
    return Table(baseline.name, baseline.x + (gap_m - baseline.x[0]), baseline.y, baseline.extrapolate)


def roll_centre_curve(baseline: Table, height_m: float, slope_m_per_m: float) -> Table:
    """height_m + (slope / baseline slope) (q_base(x) - q_base(0)): the baseline's shape at a new height and slope."""
    at_design = float(baseline(0.0))
    scale = slope_m_per_m / baseline.slope_at(0.0)
    return Table(baseline.name, baseline.x, height_m + scale * (baseline.y - at_design), baseline.extrapolate)


def _warped_branch(v: np.ndarray, f: np.ndarray, knee0: float, knee: float, low: float, high: float):
    """One damper branch (v >= 0 rising from (0, 0), knee0 one of its points) warped to a new knee and slopes.

    Below the knee: velocity x knee / knee0, force x low x knee / knee0 (slope at zero x low).
    Above: from the new knee force, the baseline's force rise x high, along velocity shifted by knee - knee0.
    """
    at_knee = float(np.interp(knee0, v, f))
    below = v <= knee0
    v_new = np.where(below, v * (knee / knee0), knee + (v - knee0))
    f_knee = low * (knee / knee0) * at_knee
    f_new = np.where(below, low * (knee / knee0) * f, f_knee + high * (f - at_knee))
    return v_new, f_new


def damper_branches(curve: Table) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """(velocity, force) of the bump branch and of the rebound branch mirrored to v >= 0, F >= 0, both from (0, 0)."""
    bump = curve.x >= 0
    rebound = curve.x <= 0
    return (curve.x[bump], curve.y[bump]), (-curve.x[rebound][::-1], -curve.y[rebound][::-1])


def damper_curve(
    baseline: Table,
    *,
    knee0_mps: float,
    low_speed_slope_ns_per_m: float,
    knee_velocity_mps: float,
    high_speed_slope_ns_per_m: float,
    rebound_ratio: float,
) -> Table:
    """The baseline damper warped to the given low-speed slope, knee, high-speed slope and rebound/bump ratio."""
    (vb, fb), (vr, fr) = damper_branches(baseline)
    low = low_speed_slope_ns_per_m / baseline.slope_at(0.0)
    high = high_speed_slope_ns_per_m / baseline.slope_at(knee0_mps)
    vb, fb = _warped_branch(vb, fb, knee0_mps, knee_velocity_mps, low, high)
    vr, fr = _warped_branch(vr, fr, knee0_mps, knee_velocity_mps, low, high)
    fr = fr * rebound_ratio / _rebound_ratio(baseline, knee0_mps)
    x = np.concatenate([-vr[::-1], vb[1:]])
    y = np.concatenate([-fr[::-1], fb[1:]])
    return Table(baseline.name, x, y, baseline.extrapolate)


def _rebound_ratio(curve: Table, knee_mps: float) -> float:
    return float(-curve(-knee_mps) / curve(knee_mps))


# -- the space -------------------------------------------------------------------------------------


def baseline_values(setup: Setup, knee0_mps: float) -> dict[str, float]:
    """Every parameter's value in a setup whose curves are members of the families (the baseline)."""
    values = {"cog_height_m": setup.cog_height_m}
    for name, axle in zip(AXLES, setup.axles, strict=True):
        values[f"roll_stiffness_{name}_nm_per_deg"] = math.radians(axle.roll_stiffness_nm_per_rad)
        values[f"spring_rate_{name}_n_per_m"] = axle.spring.slope_at(0.0)
        values[f"bump_stop_gap_{name}_m"] = float(axle.bump_stop.x[0])
        values[f"damper_low_speed_slope_{name}_ns_per_m"] = axle.damper.slope_at(0.0)
        values[f"damper_knee_velocity_{name}_mps"] = knee0_mps
        values[f"damper_high_speed_slope_{name}_ns_per_m"] = axle.damper.slope_at(knee0_mps)
        values[f"damper_rebound_ratio_{name}"] = _rebound_ratio(axle.damper, knee0_mps)
        values[f"roll_centre_height_{name}_m"] = float(axle.roll_centre(0.0))
        values[f"roll_centre_slope_{name}_m_per_m"] = axle.roll_centre.slope_at(0.0)
    return values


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
        car: the car whose setups these are (a vehicle sheet, :mod:`replay.car`).
    """

    baseline: Setup
    knee0_mps: float
    lower: np.ndarray
    upper: np.ndarray
    sampler: str = "sobol"
    source: str = "space"
    car: Car = dataclasses.field(default_factory=Car.default)

    PARAMETERS: ClassVar[tuple[Parameter, ...]] = PARAMETERS
    KEYS: ClassVar[set[str]] = {"model", "baseline", "baseline_damper_knee_mps", "default_scale", "sampler", "bounds"}

    @classmethod
    def from_dict(
        cls, data: Mapping, *, source: str = "space", relative_to: Path | None = None, car: Car | None = None
    ) -> SearchSpace:
        _check_space_keys(source, data, cls.KEYS)
        car = car or Car.default()
        loader = functools.partial(load_setup, car=car)
        baseline = _baseline_setup(source, data.get("baseline", "baseline"), relative_to, loader)
        knee0 = _number(source, "baseline_damper_knee_mps", data.get("baseline_damper_knee_mps", 0.10))
        for axle_name, axle in zip(AXLES, baseline.axles, strict=True):
            _check_family_baseline(source, axle_name, axle, knee0)
        lower, upper, sampler = _bounds(source, data, cls.PARAMETERS, baseline_values(baseline, knee0))
        return cls(baseline, knee0, lower, upper, sampler, source, car)

    @classmethod
    def from_record(cls, record: Mapping, car: Car | None = None) -> SearchSpace:
        """The space a sweep manifest's ``space`` (:meth:`to_dict`) describes, of ``car`` (default: the IndyCar)."""
        car = car or Car.default()
        return cls(
            setup_from_dict(record["baseline"], source="sweep manifest: space.baseline", car=car),
            float(record["baseline_damper_knee_mps"]),
            *_record_bounds(record, NAMES),
            car=car,
        )

    @property
    def model(self) -> VehicleModel:
        """The IndyCar on this space's car."""
        return on_car(self.car)

    @property
    def names(self) -> tuple[str, ...]:
        return NAMES

    def baseline_values(self) -> np.ndarray:
        """(n_parameters,) the baseline setup's values."""
        values = baseline_values(self.baseline, self.knee0_mps)
        return np.array([values[name] for name in NAMES])

    def to_dict(self) -> dict:
        """What defines the space, as plain data (a sweep's manifest stores it and compares it on resume)."""
        return {
            "model": self.model.name,
            "baseline": self.baseline.to_dict(),
            "baseline_damper_knee_mps": self.knee0_mps,
            "sampler": self.sampler,
            "bounds": {n: [float(lo), float(hi)] for n, lo, hi in zip(NAMES, self.lower, self.upper, strict=True)},
        }

    def sample(self, n: int, *, seed: int) -> np.ndarray:
        """(n, n_parameters) samples, deterministic for (seed, n, bounds)."""
        return sample(self.lower, self.upper, self.sampler, n, seed=seed)

    def feasible(self, values: np.ndarray, *, margin: float = 0.01) -> np.ndarray:
        """Points moved into the bounds (a network may step outside them), and each axle's k_phi raised to at
        least ``1 + margin`` times what its springs alone give (where the bounds allow): the nearest setup that
        needs no negative anti-roll bar (:meth:`replay.setup.Setup.check_feasible`)."""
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
            values = dict(zip(NAMES, np.asarray(values, dtype=float).tolist(), strict=True))
        axles = {
            axle_name: self._axle(axle, axle_name, values)
            for axle_name, axle in zip(AXLES, self.baseline.axles, strict=True)
        }
        candidate = dataclasses.replace(self.baseline, name=name, cog_height_m=values["cog_height_m"], **axles)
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


def _number(source: str, key: str, value, *, signed: bool = False) -> float:
    number = real_number(value)
    if number is None:
        raise SpaceError(f"{source}: {key}: expected a finite number, got {value!r:.60}")
    if not signed and number <= 0:
        raise SpaceError(f"{source}: {key}: expected a positive number, got {number:g}")
    return number


def _baseline_setup(source: str, value, relative_to: Path | None, loader):
    """The baseline sheet a space names (a name in replay/setups or a path), read with ``loader``."""
    if not isinstance(value, str) or not value:
        raise SpaceError(f"{source}: baseline: expected a setup sheet path or name, got {value!r}")
    path = Path(value)
    candidates = [SETUPS_DIR / f"{value}.toml"] if path.suffix == "" else []
    candidates += [(relative_to / path) if relative_to and not path.is_absolute() else path]
    for candidate in candidates:
        if candidate.is_file():
            try:
                return loader(candidate)
            except SetupError as err:
                raise SpaceError(f"{source}: baseline: {err}") from None
    raise SpaceError(f"{source}: baseline: no setup sheet {value!r} (looked for {', '.join(map(str, candidates))})")


def _check_space_keys(source: str, data: Mapping, allowed: set[str]) -> None:
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise SpaceError(f"{source}: unknown key {unknown[0]}; expected one of {', '.join(sorted(allowed))}")


def _bounds(
    source: str, data: Mapping, parameters: tuple[Parameter, ...], base: Mapping[str, float]
) -> tuple[np.ndarray, np.ndarray, str]:
    """Lower and upper bounds of ``parameters`` (``[bounds]``, else ``default_scale`` times the ``base`` value),
    and the sampler, from a space file's data."""
    scale = data.get("default_scale", [0.5, 1.5])
    if not (isinstance(scale, list) and len(scale) == 2):
        raise SpaceError(f"{source}: default_scale: expected [lower, upper] factors, got {scale!r}")
    scale = [_number(source, "default_scale", s) for s in scale]
    if scale[0] > scale[1]:
        raise SpaceError(f"{source}: default_scale: expected lower <= upper, got {scale}")
    sampler = data.get("sampler", "sobol")
    if sampler not in SAMPLERS:
        raise SpaceError(f"{source}: sampler: expected one of {', '.join(SAMPLERS)}, got {sampler!r}")
    bounds = data.get("bounds", {})
    if not isinstance(bounds, dict):
        raise SpaceError(f"{source}: bounds: expected a table of parameter = [lower, upper], got {bounds!r:.60}")
    names = [p.name for p in parameters]
    unknown = sorted(set(bounds) - set(names))
    if unknown:
        raise SpaceError(f"{source}: bounds.{unknown[0]}: unknown parameter; expected one of {', '.join(names)}")
    lower, upper = [], []
    for parameter in parameters:
        if parameter.name in bounds:
            pair = bounds[parameter.name]
            if not (isinstance(pair, list) and len(pair) == 2):
                raise SpaceError(f"{source}: bounds.{parameter.name}: expected [lower, upper], got {pair!r}")
            lo, hi = (_number(source, f"bounds.{parameter.name}", v, signed=True) for v in pair)
        else:
            lo, hi = sorted(base[parameter.name] * s for s in scale)
        if lo > hi:
            raise SpaceError(f"{source}: bounds.{parameter.name}: expected lower <= upper, got [{lo:g}, {hi:g}]")
        parameter.check(source, lo, "lower bound")
        parameter.check(source, hi, "upper bound")
        lower.append(lo)
        upper.append(hi)
    return np.array(lower), np.array(upper), sampler


def _record_bounds(record: Mapping, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, str, str]:
    bounds = record["bounds"]
    lower = np.array([bounds[n][0] for n in names], dtype=float)
    upper = np.array([bounds[n][1] for n in names], dtype=float)
    return lower, upper, record.get("sampler", "sobol"), "sweep manifest"


def sample(lower: np.ndarray, upper: np.ndarray, sampler: str, n: int, *, seed: int) -> np.ndarray:
    """(n, n_parameters) points between the bounds, deterministic for (seed, n, bounds)."""
    if n < 1:
        raise SpaceError(f"samples: expected a positive number of samples, got {n}")
    if sampler == "sobol":
        with warnings.catch_warnings():  # n need not be a power of two: the first n points are still a design
            warnings.filterwarnings("ignore", message=".*balance properties.*", category=UserWarning)
            unit = qmc.Sobol(lower.size, scramble=True, seed=seed).random(n)
    else:
        unit = qmc.LatinHypercube(lower.size, seed=seed).random(n)
    return lower + unit * (upper - lower)


def _check_family_baseline(source: str, axle_name: str, axle: AxleSetup, knee0: float) -> None:
    """The baseline curves must be members of their families: the knee a point of both damper branches,
    slopes that can be scaled (not zero)."""
    for velocity in (knee0, -knee0):
        if not np.any(np.isclose(axle.damper.x, velocity, rtol=0, atol=1e-12)):
            raise SpaceError(
                f"{source}: baseline_damper_knee_mps: expected a point of {axle_name}.damper_force_n_vs_velocity_mps "
                f"at {velocity:g} m/s, got points at {axle.damper.x.tolist()}"
            )
    for what, slope in (
        ("spring_force_n_vs_compression_m", axle.spring.slope_at(0.0)),
        ("damper_force_n_vs_velocity_mps", axle.damper.slope_at(0.0)),
        ("damper_force_n_vs_velocity_mps above the knee", axle.damper.slope_at(knee0)),
        ("roll_centre_height_m_vs_ride_height_change_m", axle.roll_centre.slope_at(0.0)),
        ("damper_force_n_vs_velocity_mps at the knee", float(axle.damper(knee0))),
    ):
        if not slope > 0:
            raise SpaceError(f"{source}: baseline: {axle_name}.{what}: expected a rising curve to scale, got {slope:g}")


# -- the quarter car's space -------------------------------------------------------------------------

QUARTER_CAR_PARAMETERS = (
    Parameter(
        "spring_rate_n_per_m",
        "spring rate k at design, at the spring (motion ratio 1: at the wheel), N/m",
        _SPRING_RATE,
    ),
    Parameter("damper_rate_ns_per_m", "damping coefficient c at zero velocity, at the damper, N s/m", _DAMPER_RATE),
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
        _check_space_keys(source, data, cls.KEYS)
        baseline = _baseline_setup(source, data.get("baseline", "quarter_car"), relative_to, load_quarter_car_setup)
        corner = baseline.corner
        for key, table in (
            ("spring_force_n_vs_compression_m", corner.spring),
            ("damper_force_n_vs_velocity_mps", corner.damper),
        ):
            if not table.slope_at(0.0) > 0:
                raise SpaceError(f"{source}: baseline: corner.{key}: expected a rising curve to scale")
        base = dict(zip(QUARTER_CAR_NAMES, cls._values(baseline), strict=True))
        return cls(baseline, *_bounds(source, data, cls.PARAMETERS, base), source)

    @classmethod
    def from_record(cls, record: Mapping) -> QuarterCarSpace:
        baseline = quarter_car_setup_from_dict(record["baseline"], source="sweep manifest: space.baseline")
        return cls(baseline, *_record_bounds(record, QUARTER_CAR_NAMES))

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
    if not path.is_file():
        raise SpaceError(f"{path}: search-space file not found")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise SpaceError(f"{path}: not valid TOML ({err})") from None
    cls = _model_class(str(path), data)
    return cls.from_dict(data, source=str(path), relative_to=path.parent, **_car_option(str(path), cls, car))


def space_from_record(record: Mapping, car: Mapping | None = None) -> Space:
    """The space a sweep manifest's ``space`` (``to_dict()`` of a space) describes, on the manifest's ``car``
    (:meth:`replay.car.Car.record`; none: the model's own car)."""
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
