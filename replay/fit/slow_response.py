"""The logged car's slow response, as identification compares it (replay/identify.py, docs/identify.md).

Below the body modes a car on a smooth road is a spring on its loads. This module holds what the fit varies
(:data:`PARAMETERS`, each read from and scaled in the car and setup sheets), the log's slow travels and the drive
of its loads (:class:`SlowLog`), and the rig's replay of those loads by candidate cars (:func:`simulate`), so
that the fit (replay/fit/identification.py) works on residuals alone.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy import ndimage, signal

from replay.conventions import AXLES, CORNERS
from replay.full_car.car import Car
from replay.full_car.rig import PRODUCTION_STEP_S, Rig
from replay.full_car.setup import Setup, cog_height_at_ride_heights_m, load_setup, setup_from_dict
from replay.road.drive import Drive
from replay.sheets.heave import HEAVE_STOP_KEY
from replay.telemetry.logged_lap import Lap

SLOW_HZ = 1.0
"""Low-pass of simulated and logged travels: more than an octave below the lowest body mode (the baseline's heave
at 2.7 Hz, tests/test_modes.py), so that what the road does to the body (absent from a flat-road replay) is
filtered out, and above the lap's loads (corners and braking last 1-5 s)."""
ROAD_BAND_HZ = (3.0, 30.0)
"""Where the road, not the loads, moves the travels: from above the body modes past the wheel hop."""
ROAD_WINDOW_S = 1.0
"""The window over which the road's activity is measured (:func:`quiet_road_weight`)."""
SAMPLE_S = 0.1
"""Residuals are taken every SAMPLE_S: five per period of SLOW_HZ. They are correlated over 1 / (2 SLOW_HZ), which
the uncertainty accounts for (:data:`INDEPENDENT_SHARE`)."""
INDEPENDENT_SHARE = 2 * SLOW_HZ * SAMPLE_S
"""Independent samples per residual sample of a signal band-limited to SLOW_HZ."""
SETTLE_S = 2.0
"""The first seconds are left out of the fit: the logged car was moving, the replayed one starts at rest."""
END_S = 1.0
"""The last second is left out: the zero-phase low-pass sees the record's end."""
AIRBORNE_ACTIVITY = 0.1
"""A wheel in the air has no road under it: where a corner's travel RMS in :data:`ROAD_BAND_HZ` over
:data:`AIRBORNE_WINDOW_S` falls below this share of its median, the log does not show that wheel on the road."""
AIRBORNE_WINDOW_S = 0.2
"""The window over which a wheel's contact with the road is judged (:func:`on_road`): a few wheel-hop periods."""


STOP_PERCENTILE = 99.9
"""The log's travel extremes (:func:`stops_outside_log`) are its 0.1 and 99.9 percentiles about the median: a
single spike (a kerb, a logger's glitch) is not where the car's stroke ends."""


class IdentifyError(ValueError):
    """Input that cannot be identified: the message names the file, channel or parameter."""


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One identified quantity of the car or setup sheet: how to read it and how to scale it.

    ``value(car, setup)`` is the quantity in ``unit``; ``scale(car_data, setup_data, factor)`` multiplies it by
    ``factor`` in the sheets' dict forms (in place). ``aero``: it exists only where the setup has aero.
    """

    name: str
    unit: str
    value: Callable[[Car, Setup], float]
    scale: Callable[[dict, dict, float], None]
    aero: bool = False
    limits: tuple[float, float] | None = None
    """The values it may take; None: those of its unit (replay/fit/identification.py, ``LIMITS``)."""


def _scale_roll_stiffness(axle: str) -> Callable[[dict, dict, float], None]:
    def scale(car_data, setup_data, factor):
        setup_data[axle]["roll_stiffness_nm_per_deg"] *= factor

    return scale


def scaled_curve(points, factor: float) -> list[list[float]]:
    """A sheet's curve ``[[x, y], ...]`` with every y times ``factor``: the same shape, stiffer or softer."""
    return [[x, y * factor] for x, y in points]


def _scale_spring(axle: str) -> Callable[[dict, dict, float], None]:
    def scale(car_data, setup_data, factor):
        curve = setup_data[axle]["spring_force_n_vs_compression_m"]
        setup_data[axle]["spring_force_n_vs_compression_m"] = scaled_curve(curve, factor)

    return scale


def _scale_spring_motion_ratio(axle: str) -> Callable[[dict, dict, float], None]:
    def scale(car_data, setup_data, factor):
        setup_data[axle]["spring_motion_ratio"] *= factor

    return scale


def scale_cog_height(car_data, setup_data, factor):
    """h times ``factor``, the COG moving over the floor (both axles' ``floor_below_cog_m``), so that the static
    ride heights stay where they stand: h is where the mass is, a property of the car, and a ride height is a
    setup's, known or the sheet's (a setup sheet that gives h moves its h with the floor's depth under it). Were the
    floor to move with the fitted h, the fit would also move the aero's ride height and the floor's clearance, and
    trade the load transfer against them (measured on an IndyCar: docs/results.md, "The COG moves over the
    floor")."""
    if "cog_height_m" in setup_data:
        height_m = setup_data["cog_height_m"]
        setup_data["cog_height_m"] = height_m * factor
    else:
        ride_height = [setup_data[axle]["static_ride_height_m"] for axle in AXLES]
        height_m = cog_height_at_ride_heights_m(Car.from_dict(car_data), ride_height)
    raise_cog_over_floor(car_data, height_m * (factor - 1))


def raise_cog_over_floor(car_data: dict, raised_m: float) -> None:
    """The vehicle sheet ``car_data`` with its COG ``raised_m`` higher over its floor (both axles'
    ``floor_below_cog_m``): on a sheet of static ride heights, the COG height at those heights."""
    for axle in AXLES:
        car_data[axle]["floor_below_cog_m"] += raised_m


def _scale_sprung_mass(car_data, setup_data, factor):
    """m_s times ``factor``, its inertias with it (the same radii of gyration), the COG moved along x so that the
    whole car's share of weight on the front axle, what the scales read, stays as it was."""
    sprung = car_data["sprung"]
    wheelbase_m = sprung["cog_to_front_axle_m"] + sprung["cog_to_rear_axle_m"]
    front_unsprung_kg, rear_unsprung_kg = (2 * car_data[axle]["unsprung_mass_kg"] for axle in AXLES)
    front_kg = sprung["mass_kg"] * sprung["cog_to_rear_axle_m"] / wheelbase_m + front_unsprung_kg
    share = front_kg / (sprung["mass_kg"] + front_unsprung_kg + rear_unsprung_kg)
    for key in ("mass_kg", "roll_inertia_kgm2", "pitch_inertia_kgm2", "yaw_inertia_kgm2"):
        sprung[key] *= factor
    total_kg = sprung["mass_kg"] + front_unsprung_kg + rear_unsprung_kg
    sprung["cog_to_rear_axle_m"] = (share * total_kg - front_unsprung_kg) / sprung["mass_kg"] * wheelbase_m
    sprung["cog_to_front_axle_m"] = wheelbase_m - sprung["cog_to_rear_axle_m"]


def _scale_aero(key: str) -> Callable[[dict, dict, float], None]:
    def scale(car_data, setup_data, factor):
        setup_data["aero"][key] *= factor

    return scale


def _scale_front_weight_share(car_data, setup_data, factor):
    """a2 / l times ``factor`` at the same wheelbase: the COG moves along x."""
    sprung = car_data["sprung"]
    wheelbase_m = sprung["cog_to_front_axle_m"] + sprung["cog_to_rear_axle_m"]
    sprung["cog_to_rear_axle_m"] *= factor
    sprung["cog_to_front_axle_m"] = wheelbase_m - sprung["cog_to_rear_axle_m"]


PARAMETERS = (
    Parameter(
        "front.roll_stiffness_nm_per_deg",
        "N m/deg",
        lambda car, setup: math.radians(setup.front.roll_stiffness_nm_per_rad),
        _scale_roll_stiffness("front"),
    ),
    Parameter(
        "rear.roll_stiffness_nm_per_deg",
        "N m/deg",
        lambda car, setup: math.radians(setup.rear.roll_stiffness_nm_per_rad),
        _scale_roll_stiffness("rear"),
    ),
    Parameter(
        "front.spring_wheel_rate_n_per_m",
        "N/m",
        lambda car, setup: setup.front.spring_wheel_rate_n_per_m,
        _scale_spring("front"),
    ),
    Parameter(
        "rear.spring_wheel_rate_n_per_m",
        "N/m",
        lambda car, setup: setup.rear.spring_wheel_rate_n_per_m,
        _scale_spring("rear"),
    ),
    Parameter("cog_height_m", "m", lambda car, setup: setup.cog_height_m, scale_cog_height),
    Parameter("front_weight_share", "", lambda car, setup: car.a2_m / car.wheelbase_m, _scale_front_weight_share),
    Parameter("aero.cl_a_m2", "m^2", lambda car, setup: setup.aero.cl_a_m2, _scale_aero("cl_a_m2"), aero=True),
    Parameter("aero.front_share", "", lambda car, setup: setup.aero.front_share, _scale_aero("front_share"), aero=True),
)
"""What the slow response can determine, in the order reported."""
SPRING_MOTION_RATIOS = {
    axle: Parameter(
        f"{axle}.spring_motion_ratio",
        "",
        lambda car, setup, axle=axle: getattr(setup, axle).spring_motion_ratio,
        _scale_spring_motion_ratio(axle),
        limits=(0.1, 2.0),
    )
    for axle in AXLES
}
"""An axle's coil travel per wheel travel, in place of its wheel rate where the coil's rate is known and the ratio
is not (a simulator's garage setup gives the coil): the wheel rate k MR^2 is fitted through the ratio, the coil as
known."""


def shifted_bump_stop(curve, gap_m: float) -> list[list[float]]:
    """A bump stop's curve (``[[travel, force], ...]``, beginning where the stop does) moved whole to begin at
    ``gap_m`` of wheel travel from static."""
    shift_m = gap_m - curve[0][0]
    return [[x + shift_m, f] for x, f in curve]


def _scale_stop_gap(axle: str, key: str) -> Callable[[dict, dict, float], None]:
    """The scale of a gap: the axle's stop curve ``key`` moved whole to begin ``factor`` times as far out."""

    def scale(car_data, setup_data, factor):
        curve = setup_data[axle][key]
        setup_data[axle][key] = shifted_bump_stop(curve, factor * curve[0][0])

    return scale


BUMP_STOP_GAPS = {
    axle: Parameter(
        f"{axle}.bump_stop_gap_m",
        "m",
        lambda car, setup, axle=axle: float(getattr(setup, axle).bump_stop.x[0]),
        _scale_stop_gap(axle, "bump_stop_force_n_vs_travel_m"),
        limits=(0.002, 0.15),
    )
    for axle in AXLES
}
"""The wheel travel from static at which an axle's bump stops begin, their curve moved whole. A car the aero pushes
onto its stops at speed travels no further there, and on springs alone its model would fit a softer downforce to
the log; where its slow travel stays off them, the log says only that they lie beyond it
(replay/fit/identification.py starts the gap inside the log's reach and keeps the sheet's where the log does not
determine it)."""


def _heave_packer_gap_m(setup: Setup, axle: str) -> float:
    heave = getattr(setup, axle).heave
    return 0.0 if heave is None or heave.bump_stop is None else float(heave.bump_stop.x[0])


HEAVE_PACKER_GAPS = {
    axle: Parameter(
        f"{axle}.heave_packer_gap_m",
        "m",
        lambda car, setup, axle=axle: _heave_packer_gap_m(setup, axle),
        _scale_stop_gap(axle, HEAVE_STOP_KEY),
        limits=(0.002, 0.15),
    )
    for axle in AXLES
}
"""The heave element's compression from static at which its packers begin (docs/physics.md section 4b), their curve
moved whole: a car whose aero puts its heave element on its packers at speed, as a formula car's is, travels no
further in heave there, as on its bump stops. 0 on an axle without a heave element or packers, which is never
fitted."""
STOP_GAPS = {p.name: p for p in (*BUMP_STOP_GAPS.values(), *HEAVE_PACKER_GAPS.values())}
"""Every stop's gap identification fits where the log shows the car on it, by name."""
SPRUNG_MASS = Parameter("sprung_mass_kg", "kg", lambda car, setup: car.sprung_mass_kg, _scale_sprung_mass)
"""The sprung mass, its inertias with it. The slow travels see it only against a stiffness (a car twice as heavy
on springs and bars twice as stiff, with twice the downforce, travels as far) and, its load transfer, only times
the COG height. So it is fitted only where a stiffness is known (replay/fit/known_facts.py), else taken from the
sheet, and the report says so; the scales' corner weights fix it."""


@dataclasses.dataclass(frozen=True)
class SlowLog:
    """What the fit compares: the log's inputs as a drive, and its slow travels.

    Attributes:
        source: the log.
        loads: the drive of the log's a_x, a_y and speed on a flat road, or on the lap's own road where it has
            one (a synthetic lap), at the production step.
        samples: indices into ``loads.time_s`` at which residuals are taken (every :data:`SAMPLE_S`, the
            first :data:`SETTLE_S` and last :data:`END_S` left out).
        travel_m: (n_samples, 4) the log's slow travels there.
        scale_m: (4,) each corner's slow travel RMS about its mean: residuals are in these units.
        weight: (n_samples,) each sample's weight in the fit, mean 1 (:func:`quiet_road_weight`).
        on_road: (n_samples, 4) where the log shows each wheel on the road (:func:`on_road`).
    """

    source: str
    loads: Drive
    samples: np.ndarray
    travel_m: np.ndarray
    scale_m: np.ndarray
    weight: np.ndarray
    on_road: np.ndarray

    @classmethod
    def from_lap(cls, lap) -> SlowLog:
        """The slow log of a :class:`replay.telemetry.logged_lap.Lap` (its time starting at 0)."""
        if lap.duration_s < SETTLE_S + END_S + 5 / SLOW_HZ:
            raise IdentifyError(
                f"{lap.source}: expected at least {SETTLE_S + END_S + 5 / SLOW_HZ:g} s of log (the settling, the "
                f"filter's end and five periods of {SLOW_HZ:g} Hz), got {lap.duration_s:.3g} s"
            )
        road = np.zeros((lap.time_s.size, 4)) if lap.road_m is None else lap.road_m
        loads = Drive(Path(lap.source).stem, lap.time_s, road, lap.ax_mps2, lap.ay_mps2, lap.speed_mps)
        loads = Rig([load_setup()], timestep_s=PRODUCTION_STEP_S, visuals=False).prepare(loads)
        t = loads.time_s
        every = int(round(SAMPLE_S / (t[1] - t[0])))
        samples = np.flatnonzero((t >= SETTLE_S) & (t <= t[-1] - END_S))[::every]
        travel = np.column_stack([np.interp(t, lap.time_s, lap.travel_m[:, i]) for i in range(4)])
        slow = slow_part(travel, t[1] - t[0])[samples]
        scale = slow.std(axis=0)
        if np.any(scale < 1e-5):
            c = int(np.argmin(scale))
            raise IdentifyError(
                f"{lap.source}: travel_{CORNERS[c]}_m: expected a travel that moves with the loads, got "
                f"{scale[c] * 1e3:.3g} mm RMS below {SLOW_HZ:g} Hz"
            )
        dt = t[1] - t[0]
        weight, wheels_on_road = quiet_road_weight(travel, dt)[samples], on_road(travel, dt)[samples]
        return cls(lap.source, loads, samples, slow, scale, weight, wheels_on_road)

    @property
    def step_s(self) -> float:
        return float(self.loads.time_s[1] - self.loads.time_s[0])

    @property
    def lift_judged(self) -> np.ndarray:
        """(n_samples, 4) where the lift penalty judges the model's tyre loads: where the log shows each wheel on the
        road (:attr:`on_road`), on a flat road only. A model replayed on a flat road meets none of the road that
        will load and unload its wheels once it is driven over one, so it must keep a margin. On the log's own road
        (a synthetic log) it meets that road as the logged car did: its tyre loads are the logged car's once the
        car is, and a wheel it lifts where the logged one stayed down shows in the slow travels the fit compares."""
        return self.on_road & (not np.any(self.loads.road_m))

    def least_load_n(self, tyre_load_n: np.ndarray) -> np.ndarray:
        """(n_samples, 4) the least tyre load about each sample (over :data:`SAMPLE_S`) that the lift penalty judges:
        on a flat road there is no road to hop over, so a wheel that lifts there is lifted by the loads and the
        body's answer to them, for as long as the log's travels would show."""
        window = int(round(SAMPLE_S / self.step_s))
        return ndimage.minimum_filter1d(tyre_load_n, window, axis=0)[self.samples]

    def mean_m(self, travel_m: np.ndarray) -> np.ndarray:
        """(4,) the weighted mean of slow travels (n_samples, 4)."""
        return self.weight @ travel_m / self.weight.sum()

    def residual(self, simulated_m: np.ndarray) -> np.ndarray:
        """(n_samples * 4,) the log's slow travels less the simulated ones (n_samples, 4), each about its own
        weighted mean (the travel offsets projected out), in units of :attr:`scale_m`, times sqrt(weight)."""
        logged = self.travel_m - self.mean_m(self.travel_m)
        simulated = simulated_m - self.mean_m(simulated_m)
        return (np.sqrt(self.weight)[:, None] * (logged - simulated) / self.scale_m).ravel()

    def error_pct(self, simulated_m: np.ndarray) -> np.ndarray:
        """(4,) RMS of the log's slow travels less the simulated ones (offsets projected out), % of :attr:`scale_m`,
        unweighted."""
        residual = self.residual(simulated_m).reshape(-1, 4) / np.sqrt(self.weight)[:, None]
        return 100 * np.sqrt(np.mean(residual**2, axis=0))

    def offsets_m(self, simulated_m: np.ndarray) -> np.ndarray:
        """(4,) the log's travel less the model's, per corner (weighted means): how far the log's zero is from the
        model's design position, in travel."""
        return self.mean_m(self.travel_m) - self.mean_m(simulated_m)


def stops_outside_log(car: Car, setup: Setup, lap) -> Setup:
    """``setup`` with each axle's stops moved out so that its stroke spans the log's travel: the bump stop's curve
    ending at or beyond the log's bump extreme, the droop limiter's beginning at or beyond its droop extreme
    (:data:`STOP_PERCENTILE`, about the median, over the axle's corners).

    A suspension's travel ends where its stops do: where the log's travel goes beyond the end of the sheet's stop
    curves, the sheet's stroke is not the logged car's, and a model that keeps it would fit its springs (or a wheel
    it lifts) to a stop the logged car never had. Each curve keeps its shape and length; a stroke the log stays
    inside is kept where the sheet has it."""
    about_median = lap.travel_m - np.median(lap.travel_m, axis=0)
    droop_m = np.percentile(about_median, 100 - STOP_PERCENTILE, axis=0)
    bump_m = np.percentile(about_median, STOP_PERCENTILE, axis=0)
    data = setup.to_dict()
    for j, axle in enumerate(("front", "rear")):
        bump = data[axle]["bump_stop_force_n_vs_travel_m"]
        shift = max(float(bump_m[2 * j : 2 * j + 2].max()) - bump[-1][0], 0.0)
        data[axle]["bump_stop_force_n_vs_travel_m"] = [[x + shift, f] for x, f in bump]
        rebound = data[axle]["rebound_stop_force_n_vs_travel_m"]
        shift = min(float(droop_m[2 * j : 2 * j + 2].min()) - rebound[0][0], 0.0)
        data[axle]["rebound_stop_force_n_vs_travel_m"] = [[x + shift, f] for x, f in rebound]
    return setup_from_dict(data, source=setup.name, car=car)


def quiet_road_weight(travel_m: np.ndarray, dt_s: float) -> np.ndarray:
    """(n,) weights 1 / (1 + (e / median e)^4), normalised to mean 1, with e the log's own travel RMS in
    :data:`ROAD_BAND_HZ` over :data:`ROAD_WINDOW_S`, corners summed: where the road works the car hard (a rough
    stretch, a kerb) it also moves the slow travels, through the stops, the dampers' asymmetry and the wheels
    it lifts, and a flat-road replay is least right there."""
    sos = signal.butter(4, ROAD_BAND_HZ, btype="bandpass", fs=1.0 / dt_s, output="sos")
    fast = signal.sosfiltfilt(sos, travel_m, axis=0)
    activity = np.sqrt(ndimage.uniform_filter1d(np.sum(fast**2, axis=1), int(round(ROAD_WINDOW_S / dt_s))))
    weight = 1.0 / (1.0 + (activity / max(float(np.median(activity)), 1e-12)) ** 4)
    return weight / weight.mean()


def on_road(travel_m: np.ndarray, dt_s: float) -> np.ndarray:
    """(n, 4) where the log shows each wheel on the road: its own travel RMS in :data:`ROAD_BAND_HZ` over
    :data:`AIRBORNE_WINDOW_S` is at least :data:`AIRBORNE_ACTIVITY` of its median (a wheel in the air hangs on its
    spring and damper, and the road's roughness leaves its travel)."""
    sos = signal.butter(4, ROAD_BAND_HZ, btype="bandpass", fs=1.0 / dt_s, output="sos")
    fast = signal.sosfiltfilt(sos, travel_m, axis=0)
    activity = np.sqrt(ndimage.uniform_filter1d(fast**2, int(round(AIRBORNE_WINDOW_S / dt_s)), axis=0))
    return activity >= AIRBORNE_ACTIVITY * np.median(activity, axis=0)


def slow_part(values: np.ndarray, dt_s: float) -> np.ndarray:
    """Travels or tyre loads (n, 4) on a step of ``dt_s``, low-passed at :data:`SLOW_HZ` (zero-phase 4th-order
    Butterworth)."""
    sos = signal.butter(4, SLOW_HZ, fs=1.0 / dt_s, output="sos")
    return signal.sosfiltfilt(sos, values, axis=0)


def simulate(log: SlowLog, cars_and_setups: list[tuple[Car, Setup]]) -> tuple[np.ndarray, np.ndarray]:
    """(n_candidates, n_samples, 4) slow travels of each candidate replaying the log's loads, and its least tyre loads
    (:meth:`SlowLog.least_load_n`) as shares of the static ones: the candidates of one car in one batched rig, one
    rollout each car."""
    out = np.empty((len(cars_and_setups), log.samples.size, 4))
    load_share = np.empty_like(out)
    by_car: dict[str, list[int]] = {}
    for k, (car, _) in enumerate(cars_and_setups):
        by_car.setdefault(json.dumps(car.to_dict(), sort_keys=True), []).append(k)
    for members in by_car.values():
        car = cars_and_setups[members[0]][0]
        rig = Rig([cars_and_setups[k][1] for k in members], car=car, timestep_s=log.step_s, visuals=False)
        qpos, qvel = rig.run(log.loads)
        for i, k in enumerate(members):
            out[k] = slow_part(rig.travel_m(qpos, i), log.step_s)[log.samples]
            response = rig.response(log.loads, qpos, qvel, i)
            load_share[k] = log.least_load_n(response.tyre_load_n) / response.static_tyre_load_n
    return out, load_share


def replayed_lap(car: Car, setup: Setup, drive: Drive, source: str = "replayed") -> Lap:
    """The lap a logger on ``car`` with ``setup`` records while the rig replays ``drive`` (road and loads): travels,
    a_x, a_y, speed, the body's vertical acceleration and the road, at the production step. A log of a known car,
    to check identification on (tests/test_identify.py, bench/bench_identify.py)."""
    rig = Rig([setup], car=car, visuals=False)
    drive = rig.prepare(drive)
    response = rig.responses(drive, *rig.run(drive))[0]
    t = response.time_s
    return Lap(
        source=source,
        time_s=t,
        ax_mps2=response.ax_mps2,
        ay_mps2=response.ay_mps2,
        az_mps2=np.gradient(np.gradient(response.heave_m, t), t),
        speed_mps=response.speed_mps,
        travel_m=response.travel_m,
        road_m=response.road_m,
    )
