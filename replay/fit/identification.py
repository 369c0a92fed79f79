"""The fit of identification (replay/identify.py): the posterior's mode of the car's parameters given the log.

Each parameter is fitted as a log factor of its start with a prior spread (:data:`PRIOR_SPREAD`), weighed
against the residual noise; its uncertainty comes from J^T J and the residuals' variance and correlation length,
its verdict from R_bound (learn/sensitivity.py). The slow response it fits is replay/fit/slow_response.py's.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import warnings

import numpy as np
from scipy import optimize
from tqdm import tqdm

from replay.cli import Note
from replay.conventions import CORNERS
from replay.engine.runner import DivergedError
from replay.fit.known_facts import KnownFacts
from replay.fit.slow_response import (
    HEAVE_PACKER_GAPS,
    INDEPENDENT_SHARE,
    PARAMETERS,
    SAMPLE_S,
    SLOW_HZ,
    SPRING_MOTION_RATIOS,
    SPRUNG_MASS,
    STOP_GAPS,
    IdentifyError,
    Parameter,
    SlowLog,
    simulate,
    stops_outside_log,
)
from replay.full_car.car import Car, CarError
from replay.full_car.setup import Setup, setup_from_dict, springs_roll_stiffness_nm_per_rad
from replay.sheets.sheet import SetupError
from replay.sheets.tables import Table, TableError

PRIOR_SPREAD = 0.3
"""Prior spread of every parameter, relative to its starting value (the fit works on log factors)."""
OFFSET_PRIOR_M = 0.01
"""Prior spread of a travel offset: a logger's zero is a damper position, within a centimetre of design."""
PRECISION = 0.01
"""The slow travels are taken as known to no better than this share of their RMS (learn/sensitivity.py's)."""
DETERMINED_R = 0.99
"""R_bound at or above which the log determines a parameter (learn/sensitivity.py)."""
FD_STEP = 0.01
"""Finite-difference step of the Jacobian, in log factor (1 %)."""
MAX_EVALUATIONS = 30
"""Residual evaluations a fit may take (scipy's ``max_nfev``): what its progress bar counts towards."""
MIN_SPEED_MPS = 5.0
"""A log whose speed never reaches this has no aero to identify (none logged, or a car at rest)."""
ROUNDS = 3
"""Fits at most: each with the prior weighed against the residual noise the one before it left (the first against
the floor, :data:`PRECISION`), until that noise moves by less than :data:`NOISE_SETTLED`."""
NOISE_SETTLED = 0.1
TRAVEL_GAINS = ("front.travel_gain", "rear.travel_gain")
"""Fitted with the sheets' parameters where asked (``fit_travel_gains``): the log's travel per wheel travel, per
axle. A pot on the damper reads the wheel's travel times its motion ratio, which a channel map may not know. A gain
scales the model's travels as an offset shifts them, so it costs no rollout. On a flat road only the tyres' compliance
tells a gain from the stiffnesses (a car twice as stiff whose pots read twice the wheel travel has the same slow
travels, not the same body modes), so a log whose map gives the wheel travel is better left without them."""
GAIN_LIMITS = (0.2, 5.0)
"""The gains a fit may take: a motion ratio is rarely outside 0.4-1.5, and a wrong unit is a factor of 10 or more.
A class's own range is narrower (replay/full_car/cars/ranges.toml): a gain outside it makes the identification not
credible."""
ASSUMED = {
    "sprung_mass_kg": "mass_kg",
    **{name: name for name in ("wheelbase_m", "roll_inertia_kgm2", "pitch_inertia_kgm2", "yaw_inertia_kgm2")},
    **{
        f"{axle}.{key}": f"{axle}.{key}"
        for axle in ("front", "rear")
        for key in (
            "track_m",
            "unsprung_mass_kg",
            "static_ride_height_m",
            "spring_motion_ratio",
            "damper_force_n_vs_velocity_mps",
        )
    },
}
"""Quantities of the sheets the slow response does not see (or, the sprung mass, sees only against a known
stiffness), each with the known fact that gives it: where none does and they are not fitted, they are the starting
sheets' and the report says they were assumed; the stops (but the bump stops' and heave packers' gaps) and tyres
always are."""
REACH_PERCENTILE = 95.0
"""The log's slow travel into bump at which a bump stop or heave packer is tried and fitted from, a percentile of its
samples (:func:`_stops_within_reach`): a car on its stops is on them for more than the last 5 % of its log, so a
stop begun there carries it where it was carried; one the car never reached then carries it where it was not."""
STOPS_SHOWN_BY = 0.1
"""How much of an axle's slow travel error its bump stops (or heave packers) must explain for the log to show the car
on them: the share it falls by with them begun at the log's reach (:func:`_stops_shown`), and the share it rises
by with the fitted ones put back (:func:`_undetermined_stops_kept`)."""
LIFT_MARGIN = 0.08
"""The tyre load, as a share of its static load, below which a replayed wheel the log shows on the road is taken as
lifting (:data:`LIFT_WEIGHT`), on a flat road (:attr:`replay.fit.slow_response.SlowLog.lift_judged`): the logged
car's load is what keeps it down, so its model must keep some too, and some to spare, as the road it is then driven
over adds its own dynamic load. It stays under what a car that keeps its wheels down reaches on a flat road (the
changed IndyCar of tests/test_identify.py, 9 % at its fronts on the default lap), so that such a logged car is not
penalised (docs/identify.md, step 3a). One that runs a wheel lighter is, and the fit is pushed off it
(docs/results.md, "The lift margin on a flat road only")."""
LIFT_WEIGHT = 10.0
"""A wheel whose load is judged (:attr:`replay.fit.slow_response.SlowLog.lift_judged`) that the model takes to
nothing costs as ten slow-RMS travel errors at that sample: a constraint, not a trade. The penalty rises from zero
at :data:`LIFT_MARGIN`."""


@dataclasses.dataclass(frozen=True)
class Start:
    """The sheets identification starts from and the parameters it fits: :meth:`candidate` is the car at given log
    factors, made in the sheets' dict forms and validated as a sheet is."""

    car: Car
    setup: Setup
    parameters: tuple[Parameter, ...]

    def candidate(self, log_factors: np.ndarray) -> tuple[Car, Setup]:
        """The car and setup with parameter j scaled by exp(log_factors[j]); an axle's roll stiffness is kept at
        least what its springs give (a negative anti-roll bar is no car)."""
        car_data, setup_data = copy.deepcopy(self.car.to_dict()), copy.deepcopy(self.setup.to_dict())
        for parameter, x in zip(self.parameters, log_factors, strict=True):
            parameter.scale(car_data, setup_data, math.exp(x))
        car = Car.from_dict(car_data, source=f"{self.car.source} (identified)")
        for axle, track_m in zip(("front", "rear"), car.track_m, strict=True):
            data = setup_data[axle]
            coil = Table.from_points(axle, data["spring_force_n_vs_compression_m"])
            wheel_rate_n_per_m = coil.slope_at(0.0) * data["spring_motion_ratio"] ** 2
            springs_nm_per_deg = math.radians(springs_roll_stiffness_nm_per_rad(wheel_rate_n_per_m, track_m))
            data["roll_stiffness_nm_per_deg"] = max(data["roll_stiffness_nm_per_deg"], springs_nm_per_deg * (1 + 1e-9))
        return car, setup_from_dict(setup_data, source=f"{self.setup.name} (identified)", car=car)


@dataclasses.dataclass(frozen=True)
class Estimate:
    """One identified quantity: where it started, where the fit put it, its 1-sigma uncertainty (same unit), R_bound
    and verdict, and the quantity it is most correlated with in the posterior (what it trades against)."""

    name: str
    unit: str
    start: float
    identified: float
    uncertainty: float
    r_bound: float
    determined: bool
    trades_against: str
    correlation: float
    at_limit: bool = False
    """The fit ran into the end of the parameter's range (:data:`LIMITS`): the model cannot follow the log there,
    and the posterior, which ignores the bound, says nothing."""
    prior: str = ""
    """Where its start and prior spread came from: the starting sheet, or a known fact."""

    @property
    def verdict(self) -> str:
        if self.at_limit:
            return "at the end of its range: the model cannot follow the log"
        if self.determined:
            return f"determined (R_bound >= {DETERMINED_R:g})"
        return f"not determined by this log (R_bound below the {DETERMINED_R:g} a determined quantity needs)"


@dataclasses.dataclass(frozen=True)
class LiftMargin:
    """How the identified car's tyre loads stand against :data:`LIFT_MARGIN` where the lift penalty judged
    them (on a flat road, :attr:`replay.fit.slow_response.SlowLog.lift_judged`). Where they fall under it, the fit
    was held there by the margin, an assumption (docs/identify.md, step 3a), not by the log.

    Attributes:
        least_share: (4,) the least tyre load at the judged samples, a share of the static load; nan at a corner
            never judged.
        samples_under: (4,) how many judged samples are under :data:`LIFT_MARGIN`.
        samples_judged: (4,) how many samples were judged.
    """

    least_share: np.ndarray
    samples_under: np.ndarray
    samples_judged: np.ndarray

    @classmethod
    def of(cls, load_share: np.ndarray, judged: np.ndarray) -> LiftMargin | None:
        """From the load shares (n_samples, 4) and where they were judged; None where none was (a log's own
        road)."""
        if not judged.any():
            return None
        least = np.where(judged, load_share, np.inf).min(axis=0)
        under = ((load_share < LIFT_MARGIN) & judged).sum(axis=0)
        return cls(np.where(np.isfinite(least), least, np.nan), under, judged.sum(axis=0))

    @property
    def holds_fit(self) -> bool:
        """Whether any judged sample is under the margin: the margin's penalty then bears on where the fit ended."""
        return bool(np.any(self.samples_under))

    def report(self) -> dict:
        """The JSON report's ``lift_margin``."""
        return {
            "margin_share": LIFT_MARGIN,
            "least_tyre_load_share": dict(zip(CORNERS, [_rounded(v) for v in self.least_share], strict=True)),
            "samples_under_margin": dict(zip(CORNERS, self.samples_under.tolist(), strict=True)),
            "samples_judged": dict(zip(CORNERS, self.samples_judged.tolist(), strict=True)),
            "holds_fit": self.holds_fit,
        }

    def line(self) -> str:
        """The report's line: the least loads, and the corners where the margin holds the fit."""
        least = ", ".join(f"{c} {100 * v:.1f} %" for c, v in zip(CORNERS, self.least_share, strict=True))
        said = f"lift margin: the identified car's least tyre load on a flat road, of static: {least}"
        margin = f"{100 * LIFT_MARGIN:g} %"
        if not self.holds_fit:
            return f"{said}; above {margin} at every corner, so the margin did not hold the fit"
        held = ", ".join(
            f"{c} ({100 * n / judged:.1f} % of the samples)"
            for c, n, judged in zip(CORNERS, self.samples_under, self.samples_judged, strict=True)
            if n
        )
        lifted = [c for c, v in zip(CORNERS, self.least_share, strict=True) if v <= 0.0]
        off_road = f"; at {', '.join(lifted)} its wheel leaves the road, which the log does not show" if lifted else ""
        return (
            f"{said}; under the {margin} of static the model must keep where the log shows the wheel on the road, "
            f"at {held}: the fit is held there by that margin, an assumption (docs/identify.md, step 3a), not by the "
            f"log{off_road}"
        )


def _rounded(value: float) -> float | None:
    return None if np.isnan(value) else round(float(value), 4)


@dataclasses.dataclass(frozen=True)
class Identification:
    """The identified car and setup, the log's travel per wheel travel at each corner (:data:`TRAVEL_GAINS`), every
    estimate (the parameters, the gains, then the four travel offsets), and the slow travel error per corner, % of
    the log's slow RMS, before and after."""

    car: Car
    setup: Setup
    travel_gain: np.ndarray
    estimates: tuple[Estimate, ...]
    start_error_pct: np.ndarray
    error_pct: np.ndarray
    rollouts: int
    settled: bool
    """The residual noise the prior is weighed against settled (else it still moved after :data:`ROUNDS` fits)."""
    fixed: tuple[tuple[str, float | tuple, str, str], ...] = ()
    """The known facts used as they are (name, value, unit, source): set in the sheets, not fitted (the fixed ones,
    and those with an uncertainty identification has no use for)."""
    assumed: tuple[str, ...] = ()
    """What the starting sheets gave and nothing checked (:data:`ASSUMED`)."""
    problems: tuple[str, ...] = ()
    """What makes the identification not credible: a value at its range's end or outside its class's range."""
    judged_class: str = ""
    """The class whose ranges the values were judged against; empty where the sheets are no class's."""
    lift_margin: LiftMargin | None = None
    """The identified car's tyre loads against the lift margin; None where they were not judged (a log's own road)."""

    @property
    def fitted_travel_gains(self) -> bool:
        """Whether the travel gains were fitted (else they are 1, or the known ones)."""
        return any(e.name in TRAVEL_GAINS for e in self.estimates)

    def wheel_travel_lap(self, lap):
        """``lap`` with its travels divided by the gains: the wheel travels the identified car's model moves, which
        ask for no gains."""
        return dataclasses.replace(lap, travel_m=lap.travel_m / self.travel_gain, fit_travel_gains=False)

    def report(self) -> dict:
        """The JSON report."""
        return {
            "car": self.car.name,
            "setup": self.setup.name,
            "slow_hz": SLOW_HZ,
            "slow_travel_error_pct": {
                "start": dict(zip(CORNERS, np.round(self.start_error_pct, 3).tolist(), strict=True)),
                "identified": dict(zip(CORNERS, np.round(self.error_pct, 3).tolist(), strict=True)),
            },
            "rollouts": self.rollouts,
            "noise_settled": self.settled,
            "determined_r_bound": DETERMINED_R,
            "fixed": [{"name": n, "value": v, "unit": u, "source": src} for n, v, u, src in self.fixed],
            "parameters": [dataclasses.asdict(e) | {"verdict": e.verdict} for e in self.estimates],
            "assumed": list(self.assumed),
            "credible": not self.problems,
            "not_credible": list(self.problems),
            "lift_margin": None if self.lift_margin is None else self.lift_margin.report(),
        }


class _Fit:
    """The log, the start, and the rollouts spent: slow travels and tyre loads of candidates, their residuals and
    Jacobian. A point x is the sheets' log factors, then the travel gains' where they are fitted
    (:data:`TRAVEL_GAINS`)."""

    def __init__(
        self, log: SlowLog, start: Start, gains: tuple[str, ...], start_gain: np.ndarray, progress: bool = False
    ):
        self.log, self.start = log, start
        self.n_sheet = len(start.parameters)
        self.gain_axles = [TRAVEL_GAINS.index(name) for name in gains]
        self.start_gain = start_gain
        sheet_bounds = [_log_bounds(p, p.value(start.car, start.setup)) for p in start.parameters]
        gain_bounds = [tuple(np.log(np.array(GAIN_LIMITS) / start_gain[a])) for a in self.gain_axles]
        self.bounds = np.array(sheet_bounds + gain_bounds).T
        self.rollouts = 0
        self._simulated: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._jacobians: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self.progress = progress
        self.bar = tqdm(disable=True)
        self.cost = math.inf

    def stage(self, name: str, total: int, unit: str, timed: bool = True) -> tqdm:
        """A progress bar on stderr for the next stage (none where progress is off), which the rollouts and
        evaluations report to; ``timed``: with its time and rate (not for a stage that takes none)."""
        self.cost = math.inf
        form = None if timed else "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} {unit}{postfix}"
        self.bar = tqdm(total=total, desc=f"identify, {name}", unit=unit, bar_format=form, disable=not self.progress)
        return self.bar

    def _show(self, simulating: int = 0, refresh: bool = True) -> None:
        cost = f"cost {self.cost:.4g}, " if math.isfinite(self.cost) else ""
        running = f", simulating {simulating} candidate" + "s" * (simulating > 1) if simulating else ""
        self.bar.set_postfix_str(f"{cost}rollouts {self.rollouts}{running}", refresh=refresh)

    def evaluated(self, residual: np.ndarray) -> None:
        """Counts one of the fit's evaluations on its bar, the least cost (half the residual's square) so far."""
        cost = 0.5 * float(residual @ residual)
        self.cost = min(self.cost, cost) if math.isfinite(cost) else self.cost
        self._show(refresh=False)
        self.bar.update()

    def gain(self, x: np.ndarray) -> np.ndarray:
        """(4,) the log's travel per wheel travel at each corner (:data:`TRAVEL_GAINS`): the start's (1, or a known
        one) times the fitted factor."""
        axle_gain = self.start_gain.copy()
        axle_gain[self.gain_axles] *= np.exp(x[self.n_sheet :])
        return axle_gain[[0, 0, 1, 1]]

    def simulated(self, points: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
        """At each point: the slow travels as the log reads them (gains applied) and the slow tyre load shares, both
        (n_samples, 4), from the cache where that car was simulated."""
        todo = {x[: self.n_sheet].tobytes(): x[: self.n_sheet] for x in points}
        todo = {key: x for key, x in todo.items() if key not in self._simulated}
        if todo:
            candidates = [self.start.candidate(x) for x in todo.values()]
            self._show(simulating=len(candidates))
            self.rollouts += len({json.dumps(car.to_dict(), sort_keys=True) for car, _ in candidates})
            travels, shares = simulate(self.log, candidates)
            self._show()
            for key, travel, share in zip(todo, travels, shares, strict=True):
                self._simulated[key] = travel, share
        out = []
        for x in points:
            travel, share = self._simulated[x[: self.n_sheet].tobytes()]
            out.append((travel * self.gain(x), share))
        return out

    def travel_m(self, x: np.ndarray) -> np.ndarray:
        return self.simulated([x])[0][0]

    def residual(self, x: np.ndarray) -> np.ndarray:
        """The travel residual (:meth:`SlowLog.residual`), then the lift penalty (:func:`lift_residual`)."""
        try:
            travel, share = self.simulated([x])[0]
        except (DivergedError, SetupError, CarError, TableError):  # a trial point that is no car: the step shrinks
            return np.full(self.log.samples.size * 8, np.nan)
        return np.concatenate([self.log.residual(travel), lift_residual(share, self.log.lift_judged)])

    def jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """d residual / d log factor (n_samples * 8, n: travel rows, then lift rows) and d mean travel / d log factor
        (4, n), m, by one-sided differences of :data:`FD_STEP` (down where up would leave the bounds): the perturbed
        cars in one batched rig."""
        if x.tobytes() not in self._jacobians:
            self._jacobians[x.tobytes()] = self._differences(x)
        return self._jacobians[x.tobytes()]

    def _differences(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        steps = np.where(x + FD_STEP <= self.bounds[1], FD_STEP, -FD_STEP)
        points = [x]
        for j, step in enumerate(steps):
            moved = x.copy()
            moved[j] += step
            points.append(moved)
        try:
            self.simulated(points)
        except (DivergedError, SetupError, CarError) as err:
            raise IdentifyError(f"{self.log.source}: a car {FD_STEP:.0%} from the fitted one: {err}") from None
        r0, mean0 = self.residual(x), self.log.mean_m(self.travel_m(x))
        jac = np.column_stack([(self.residual(m) - r0) / h for m, h in zip(points[1:], steps, strict=True)])
        mean = np.column_stack(
            [(self.log.mean_m(self.travel_m(m)) - mean0) / h for m, h in zip(points[1:], steps, strict=True)]
        )
        return jac, mean


def lift_residual(load_share: np.ndarray, judged: np.ndarray) -> np.ndarray:
    """(n_samples * 4,) :data:`LIFT_WEIGHT` (1 - share / :data:`LIFT_MARGIN`) where a wheel whose load is judged
    (:attr:`replay.fit.slow_response.SlowLog.lift_judged`) has a tyre load below LIFT_MARGIN of its static one,
    else 0."""
    return (LIFT_WEIGHT * np.clip(1.0 - load_share / LIFT_MARGIN, 0.0, None) * judged).ravel()


def posterior(
    jac: np.ndarray, residual: np.ndarray, n_fitted: int, prior_spread: float | np.ndarray = PRIOR_SPREAD
) -> tuple[np.ndarray, float, float]:
    """The posterior covariance of the log factors (n, n), the residual variance it used and the residual's
    correlation length in samples: C = (J^T J / (sigma^2 tau) + I / s^2)^-1.

    sigma^2 is the residuals' own variance (fitted parameters counted off), never below PRECISION^2; tau the
    samples over which they are correlated (:func:`correlation_samples`), so that only n / tau of them count as
    independent; each log factor has a prior spread s, ``prior_spread`` (one for all, or one each).
    """
    variance = max(float(residual @ residual) / max(residual.size - n_fitted, 1), PRECISION**2)
    tau = correlation_samples(residual)
    fisher = jac.T @ jac / (variance * tau)
    spread = np.broadcast_to(prior_spread, jac.shape[1])
    return np.linalg.inv(fisher + np.diag(1.0 / spread**2)), variance, tau


def correlation_samples(residual: np.ndarray) -> float:
    """tau = 1 + 2 sum_k rho_k, the residuals' autocorrelation (corners pooled) summed up to its first zero: the
    samples per independent one. Never below 1 / INDEPENDENT_SHARE, what the low-pass alone correlates: a model
    error that lasts (a kerb, the rectified roughness of a stretch of road) counts once, not once a sample."""
    r = residual.reshape(-1, 4)
    r = r - r.mean(axis=0)
    power = float(np.sum(r * r))
    tau = 1.0
    if power > 0:
        for lag in range(1, r.shape[0] // 2):
            rho = float(np.sum(r[:-lag] * r[lag:])) / power
            if rho <= 0:
                break
            tau += 2 * rho
    return max(tau, 1.0 / INDEPENDENT_SHARE)


def r_bound(covariance: np.ndarray, prior_spread: float | np.ndarray = PRIOR_SPREAD) -> np.ndarray:
    """R_j = sqrt(1 - C_jj / s^2) (learn/sensitivity.py): how much of its prior spread s the log removes."""
    return np.sqrt(np.clip(1.0 - np.diag(covariance) / prior_spread**2, 0.0, 1.0))


def identify(
    lap,
    car: Car,
    setup: Setup,
    *,
    prior_spread: float = PRIOR_SPREAD,
    fit_travel_gains: bool | None = None,
    known: KnownFacts | None = None,
    class_ranges: tuple[str, dict[str, tuple[float, float]]] | None = None,
    progress: bool = False,
) -> Identification:
    """Fit what ``lap``'s slow response determines of ``car`` and ``setup`` (module docstring); ``prior_spread``
    is every parameter's, relative to its start: how far from the starting car the logged one may be.
    ``fit_travel_gains``: the log's travels are not the wheel's (damper pots): fit :data:`TRAVEL_GAINS` too; None:
    as the log's channel map says (``lap.fit_travel_gains``). ``known``: the facts the user gives
    (replay/fit/known_facts.py), set in the sheets first; a fixed one is not fitted, one with an uncertainty is
    fitted from it with that prior. ``class_ranges``: a class's name and the values its cars take
    (:func:`replay.full_car.car.class_ranges`): an identified value outside them is not credible. ``progress``: a
    bar on stderr per fit (its evaluations, the least cost, the rollouts) and one over the verdicts, and a line on
    stdout per fit."""
    say = print if progress else (lambda line: None)
    has_speed = float(np.max(lap.speed_mps)) >= MIN_SPEED_MPS
    reader_warned = bool(lap.channel_map) and "speed_mps" not in lap.channel_map  # a log without a speed channel
    if setup.aero is not None and not has_speed and not reader_warned:
        warnings.warn(
            f"{lap.source}: speed_mps: never reaches {MIN_SPEED_MPS:g} m/s (no speed logged?): aero not identified",
            stacklevel=2,
        )
    known = known or KnownFacts({}, "")
    car, setup = known.applied(car, setup)
    pinned = known.pinned(car)
    candidates = [p for p in PARAMETERS if not p.aero or (setup.aero is not None and has_speed)]
    for axle in ("front", "rear"):
        if known.coil_without_ratio(axle):  # the wheel rate fitted through the ratio, the coil kept as known
            wheel_rate = f"{axle}.spring_wheel_rate_n_per_m"
            candidates = [SPRING_MOTION_RATIOS[axle] if p.name == wheel_rate else p for p in candidates]
    if "sprung_mass_kg" in pinned or known.stiffness_known:
        candidates.insert(0, SPRUNG_MASS)
    candidates += [p for p in STOP_GAPS.values() if p.value(car, setup) >= p.limits[0]]  # not a stop at static
    parameters = tuple(p for p in candidates if p.name not in pinned or pinned[p.name] is not None)
    log = SlowLog.from_lap(lap)
    setup = stops_outside_log(car, setup, lap)
    stops = ", ".join(f"{a.rebound_stop.x[0] * 1e3:.0f} to {a.bump_stop.x[-1] * 1e3:.0f} mm" for a in setup.axles)
    say(f"stroke (front, rear), spanning the log's travels: {stops}")
    start_gain = np.array([known.value(g) if g in known else 1.0 for g in TRAVEL_GAINS])
    fitting_gains = lap.fit_travel_gains if fit_travel_gains is None else fit_travel_gains
    gains = tuple(g for g in TRAVEL_GAINS if fitting_gains and (g not in pinned or pinned[g] is not None))
    probe = _Fit(log, Start(car, setup, parameters), gains, start_gain)
    if not np.all(np.isfinite(probe.residual(np.zeros(len(parameters) + len(gains))))):
        raise IdentifyError(f"{lap.source}: the starting car ({car.source}, {setup.name}) diverges on the log's loads")
    gap_starts = _stops_shown(probe)
    parameters = tuple(p for p in parameters if p.name not in STOP_GAPS or p.name in gap_starts)
    for name, log_factor in gap_starts.items():
        gap_mm = 1e3 * STOP_GAPS[name].value(car, setup)
        begun_mm = gap_mm * math.exp(log_factor)
        say(f"{name}: the log shows the car on them; fitted from {begun_mm:.1f} mm, its prior on {gap_mm:.1f} mm")
    names = [p.name for p in parameters] + list(gains)
    spread = np.array([pinned.get(name) or prior_spread for name in names])
    as_given = [f for f in known.facts.values() if f.fixed or known.informs(f.name) not in names]
    unused = [f.name for f in as_given if not f.fixed]
    if unused:
        warnings.warn(
            f"{known.source}: {', '.join(unused)}: set as given, the uncertainty unused (identification does not "
            "fit it)",
            Note,
            stacklevel=2,
        )
    fit = _Fit(log, Start(car, setup, parameters), gains, start_gain, progress)
    n_travel = log.samples.size * 4  # the travel residual's rows; the lift penalty's follow
    x = np.array([gap_starts.get(name, 0.0) for name in names])
    noise = PRECISION**2 / INDEPENDENT_SHARE  # sigma^2 tau at its floor: the first fit all but unregularised
    for round_number in range(1, ROUNDS + 1):
        with fit.stage(f"fit {round_number}", MAX_EVALUATIONS, "evaluation") as bar:
            x = _least_squares(fit, x, math.sqrt(noise) / spread, spread)
            jac, mean_jac = fit.jacobian(x)
            residual = fit.residual(x)
            bar.total = bar.n  # the fit has ended: its bar ends full
        covariance, variance, tau = posterior(jac[:n_travel], residual[:n_travel], x.size, spread)
        settled = abs(variance * tau / noise - 1) < NOISE_SETTLED
        noise = variance * tau
        lift = residual[n_travel:]
        say(
            f"fit {round_number}: slow travel error {np.round(log.error_pct(fit.travel_m(x)), 1)} %, "
            f"correlated over {tau * SAMPLE_S:.1f} s; lift penalty {float(lift @ lift):.3g}"
        )
        if settled:
            break
    at_limit = (x - fit.bounds[0] < FD_STEP) | (fit.bounds[1] - x < FD_STEP)
    units = [p.unit for p in parameters] + [""] * len(gains)
    starts = [p.value(car, setup) for p in parameters] + [start_gain[TRAVEL_GAINS.index(g)] for g in gains]
    fitted_car, fitted_setup = fit.start.candidate(x[: len(parameters)])
    values = [p.value(fitted_car, fitted_setup) for p in parameters] + [
        fit.gain(x)[2 * TRAVEL_GAINS.index(g)] for g in gains
    ]
    priors = [_prior_text(name, s, known, name in pinned, setup.name) for name, s in zip(names, spread, strict=True)]
    estimates = _estimates(names, units, starts, values, covariance, at_limit, spread, priors)
    x, estimates = _undetermined_stops_kept(fit, x, estimates)
    identified_car, identified_setup = fit.start.candidate(x[: len(parameters)])
    simulated, load_share = fit.simulated([x])[0]
    estimates += _offset_estimates(log, simulated, covariance, mean_jac, variance * tau)
    with fit.stage("verdicts", len(estimates), "quantities", timed=False) as bar:
        determined = sum(e.determined for e in estimates)
        bar.set_postfix_str(f"{determined} determined (R_bound >= {DETERMINED_R:g})", refresh=False)
        bar.update(len(estimates))
    fitted = set(names)
    return Identification(
        car=identified_car,
        setup=identified_setup,
        travel_gain=fit.gain(x),
        estimates=tuple(estimates),
        start_error_pct=log.error_pct(fit.travel_m(np.zeros(x.size))),
        error_pct=log.error_pct(simulated),
        rollouts=fit.rollouts,
        settled=settled,
        fixed=tuple((f.name, f.value, f.unit, f.source) for f in as_given),
        assumed=tuple(name for name, key in ASSUMED.items() if key not in known and name not in fitted),
        problems=tuple(_problems(estimates, class_ranges)),
        judged_class=class_ranges[0] if class_ranges else "",
        lift_margin=LiftMargin.of(load_share, log.lift_judged),
    )


def _gap_corners(parameter: Parameter) -> list[int] | None:
    """The corners (fl, fr, rl, rr indices) of a stop gap's axle; None for a parameter that is no gap."""
    if parameter.name not in STOP_GAPS:
        return None
    return [2, 3] if parameter.name.startswith("rear") else [0, 1]


def _reach_m(parameter: Parameter, setup: Setup, wheel_travel_m: np.ndarray) -> float:
    """How far into a stop's gap the log's slow travel (n_samples, 4), in the model's wheel travel, reaches: its
    :data:`REACH_PERCENTILE` at the axle's corners for a bump stop, of the heave element's compression (its motion
    ratio times the axle's mean travel) for a heave packer."""
    corners = _gap_corners(parameter)
    if parameter in HEAVE_PACKER_GAPS.values():
        motion_ratio = getattr(setup, parameter.name.partition(".")[0]).heave.motion_ratio
        return motion_ratio * float(np.percentile(wheel_travel_m[:, corners].mean(axis=1), REACH_PERCENTILE))
    return float(np.percentile(wheel_travel_m[:, corners], REACH_PERCENTILE, axis=0).max())


def _stops_within_reach(fit: _Fit, x: np.ndarray) -> np.ndarray:
    """``x`` with each fitted stop gap (:data:`STOP_GAPS`) begun no further out than the log's slow travel reaches
    (:func:`_reach_m`: the log's travel about its mean, on the model's mean, over the travel gain). A stop beyond
    that moves no slow travel, so a fit begun there could never find one the car runs on; one begun inside it is
    pushed out by a log that shows none. The prior stays on the sheet's gap."""
    log = fit.log
    simulated = fit.travel_m(x)
    wheel_travel_m = (log.travel_m - log.mean_m(log.travel_m) + log.mean_m(simulated)) / fit.gain(x)
    out = x.copy()
    for j, parameter in enumerate(fit.start.parameters):
        if _gap_corners(parameter) is not None:
            gap_m = parameter.value(fit.start.car, fit.start.setup)
            reach_m = _reach_m(parameter, fit.start.setup, wheel_travel_m)
            out[j] = min(0.0, math.log(max(reach_m, parameter.limits[0]) / gap_m))
    return out


def _stops_shown(probe: _Fit) -> dict[str, float]:
    """The stop gaps the log shows the car on, each with the log factor of its sheet's gap it is fitted from: those
    whose stops, begun at the log's reach (:func:`_stops_within_reach`), take the starting car's slow travel error on
    their axle down by :data:`STOPS_SHOWN_BY` or more. A stop the car stays off moves nothing there, and one fitted
    anyway would only stand in for what else the model misses at the top of its travel."""
    x = np.zeros(len(probe.start.parameters) + len(probe.gain_axles))
    within = _stops_within_reach(probe, x)
    gaps = [j for j, p in enumerate(probe.start.parameters) if _gap_corners(p) is not None and within[j] < 0]
    points = [x]
    for j in gaps:
        points.append(x.copy())
        points[-1][j] = within[j]
    errors = [probe.log.error_pct(travel) for travel, _ in probe.simulated(points)]
    shown = {}
    for k, j in enumerate(gaps, start=1):
        parameter = probe.start.parameters[j]
        corners = _gap_corners(parameter)
        if 1 - np.mean(errors[k][corners]) / np.mean(errors[0][corners]) >= STOPS_SHOWN_BY:
            shown[parameter.name] = float(within[j])
    return shown


def _undetermined_stops_kept(fit: _Fit, x: np.ndarray, estimates: list[Estimate]) -> tuple[np.ndarray, list[Estimate]]:
    """A stop gap the log does not show the car on is put back where it started (the sheet's, or a known one): one
    it does not determine, or one without which, the rest as fitted, the axle's slow travel error would be less
    than :data:`STOPS_SHOWN_BY` worse. The log then says only that the stops lie beyond its reach, not where; and a
    stop fitted at the top of the log's travel there stands in for what else the model misses (the flat road's, at
    speed), not for a stop the car runs on."""
    x, estimates = x.copy(), list(estimates)
    fitted_pct = fit.log.error_pct(fit.travel_m(x))
    for j, parameter in enumerate(fit.start.parameters):
        corners = _gap_corners(parameter)
        if corners is None or x[j] == 0.0:
            continue
        at_start = x.copy()
        at_start[j] = 0.0
        worse = float(np.mean(fit.log.error_pct(fit.travel_m(at_start))[corners]) / np.mean(fitted_pct[corners]) - 1)
        if not estimates[j].determined or worse < STOPS_SHOWN_BY:
            x[j] = 0.0
            why = "not determined" if not estimates[j].determined else f"the slow error {worse:+.0%} without it"
            note = f"{estimates[j].prior}; {why}: its start kept"
            estimates[j] = dataclasses.replace(estimates[j], identified=estimates[j].start, prior=note)
    return x, estimates


def _prior_text(name: str, spread: float, known: KnownFacts, pinned: bool, sheet: str) -> str:
    """Where a fitted parameter started and its prior spread came from, in words: a known fact of that name (its
    uncertainty in its unit), one it was made from (a mass, a coil: the spread's share), or the starting sheet."""
    fact = known.get(name)
    if fact is not None:
        return f"known ({fact.source}), +-{fact.uncertainty:g} {fact.unit}".rstrip()
    return f"known ({known.source}), +-{spread:.0%}" if pinned else f"from {sheet}, +-{spread:.0%}"


def _problems(estimates, class_ranges) -> list[str]:
    """Each estimate at the end of its range, or outside its class's range, in words."""
    problems = []
    name, ranges = class_ranges or ("", {})
    for e in estimates:
        unit = f" {e.unit}" if e.unit else ""
        if e.at_limit:
            problems.append(f"{e.name} = {e.identified:.4g}{unit} is at the end of its range: {e.verdict}")
        elif e.name in ranges and not ranges[e.name][0] <= e.identified <= ranges[e.name][1]:
            low, high = ranges[e.name]
            problems.append(
                f"{e.name} = {e.identified:.4g}{unit} is outside {name}'s range [{low:g}, {high:g}]{unit}: the car "
                "is not of that class, or the model cannot follow the log there"
            )
    return problems


def _least_squares(fit: _Fit, x: np.ndarray, prior_weight: np.ndarray, x_scale: np.ndarray) -> np.ndarray:
    """The log factors that minimise |r(x)|^2 + |prior_weight x|^2 from ``x`` (scipy's trust-region reflective, the
    batched Jacobian): the posterior's mode, with prior_weight_j = sqrt(sigma^2 tau) / s_j (:func:`posterior`)."""

    def residual(z: np.ndarray) -> np.ndarray:
        r = np.concatenate([fit.residual(z), prior_weight * z])
        fit.evaluated(r)
        return r

    result = optimize.least_squares(
        residual,
        np.clip(x, fit.bounds[0] + 1e-9, fit.bounds[1] - 1e-9),
        jac=lambda z: np.vstack([fit.jacobian(z)[0], np.diag(prior_weight)]),
        bounds=(fit.bounds[0], fit.bounds[1]),
        method="trf",
        x_scale=x_scale,
        xtol=1e-4,
        ftol=1e-8,
        max_nfev=MAX_EVALUATIONS,
    )
    return result.x


LIMITS = {
    "kg": (20.0, 5000.0),
    "N m/deg": (1.0, 20000.0),
    "N/m": (1e3, 2e6),
    "m": (0.05, 0.6),
    "": (0.05, 0.95),
    "m^2": (0.01, 10.0),
}
"""The values a fitted parameter may take, by its unit: the setup sheet's ranges (replay/full_car/setup.py), a share
kept off 0 and 1 (an axle without load, or all of it)."""


def _log_bounds(parameter: Parameter, start: float) -> tuple[float, float]:
    low, high = parameter.limits or LIMITS[parameter.unit]
    return math.log(low / start), math.log(high / start)


def _estimates(names, units, starts, values, covariance, at_limit, prior_spread, priors) -> list[Estimate]:
    """One estimate per fitted log factor: ``values`` identified from ``starts`` (with ``priors``, in words), each
    with its uncertainty, R_bound, verdict (determined only off its range's ends) and the quantity it trades against
    most in ``covariance``."""
    std = np.sqrt(np.diag(covariance))
    correlation = covariance / np.outer(std, std)
    bound = r_bound(covariance, prior_spread)
    out = []
    for j, name in enumerate(names):
        others = np.abs(correlation[j]).copy()
        others[j] = -1.0
        k = int(np.argmax(others))
        out.append(
            Estimate(
                name=name,
                unit=units[j],
                start=float(starts[j]),
                identified=float(values[j]),
                uncertainty=float(values[j] * std[j]),
                r_bound=float(bound[j]),
                determined=bool(bound[j] >= DETERMINED_R and not at_limit[j]),
                trades_against=names[k],
                correlation=float(correlation[j, k]),
                at_limit=bool(at_limit[j]),
                prior=priors[j],
            )
        )
    return out


def _offset_estimates(log: SlowLog, simulated, covariance, mean_jac, correlated_variance) -> list[Estimate]:
    """The travel offsets o = mean(log) - mean(model): their variance is the residual's on a mean of the independent
    samples (``correlated_variance`` = sigma^2 tau, :func:`posterior`) plus what the parameters' uncertainty moves
    the model's mean by."""
    offsets = log.offsets_m(simulated)
    var = correlated_variance * log.scale_m**2 / log.samples.size + np.einsum(
        "ci,ij,cj->c", mean_jac, covariance, mean_jac
    )
    bound = np.sqrt(np.clip(1 - var / OFFSET_PRIOR_M**2, 0, 1))
    return [
        Estimate(
            name=f"travel_offset_{c}_m",
            unit="m",
            start=0.0,
            identified=float(offsets[i]),
            uncertainty=float(np.sqrt(var[i])),
            r_bound=float(bound[i]),
            determined=bool(bound[i] >= DETERMINED_R),
            trades_against="",
            correlation=0.0,
        )
        for i, c in enumerate(CORNERS)
    ]
