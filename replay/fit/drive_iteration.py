"""Drive-file iteration (time waveform replication): the drive that makes the car on the rig move as logged.

A rig cannot push on damper travels, it moves posts; the road under the car is unknown. As real
seven-post rigs do (MTS RPC), we iterate every actuator the rig has, the four posts and the three
aeroloaders, against the four logged travels:

1. replay the loads from the logged a_x, a_y and speed on a flat road (R_0), and estimate the frequency
   response F(f) from the seven inputs (road under each post; heave, pitch and roll loads) to the four
   travels about that run, from band-limited random inputs added to it (H1 estimator, 4 x 7);
2. take a first drive A_1 = F^+ (T - R_0) for the target travels T, F^+ a weighted Tikhonov inverse;
3. iterate A_k+1 = A_k + g F^+ (T - R_k), with R_k the simulated travels and a learning gain g that
   halves when a pass does not lower the error, keeping the best drive; A_k and T - R_k are first mixed
   with the earlier passes (Anderson acceleration, fitted per 4 s of lap), which corrects F where the
   car answers differently from it (how well F predicts, measured: docs/results.md, drive-file iteration).

Why the aeroloaders too: below about 2 Hz a road that lifts the whole car barely moves its travels
(at 0.5 Hz 0.031 m of travel per m of road heave against 0.81 for warp, on the linearised car), so the slow
heave, pitch and roll of the travels must come from body loads; and a logged car is not this car, so
the loads computed from a_x and a_y do not roll and pitch this one as the logged one rolled. The
inverse weighs the inputs so that the road does what it can and the loads only what it cannot
(``LOAD_PENALTY``, ``SPLIT_HZ``, replay/fit/frequency_response.py).
The found drive is the road plus a ``body_load_correction``: both replay for any other setup.

The whole band (:data:`WHOLE_BAND_HZ`, :func:`identify_logged_drive`, what ``replay.lap --telemetry`` runs on the
car identified from the log): the travels are matched down to the lap's own lowest frequencies, their mean (the
logger's zero) left out. Below :data:`QUASI_STATIC_HZ` F is held flat, as a car below its body modes is a spring
on its loads, and the inverse's weights give that slow part to the body loads, not to a road that heaves. Two
options make the found road more of a road: a logged vertical acceleration as a further target (the road's
heave shows there, where travels hardly see it), and the rear road tied to the front one a wheelbase later
(:func:`one_road`), so that the drive is one road under two axles.

What it reaches on the default lap and on real logs, and what travels cannot tell about a road, is measured
by bench/bench_drive_iteration.py (docs/results.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from replay.conventions import CORNERS
from replay.engine.platform import aero_ride_height_m
from replay.engine.runner import DivergedError
from replay.fit.drive_signals import (
    band_passed,
    heave_from_vertical_acceleration,
    high_passed,
    one_road,
    settled_window,
    windowed_error_pct,
)
from replay.fit.frequency_response import IDENTIFIED_HZ, FrequencyResponse, identify_frequency_response
from replay.full_car.rig import Rig
from replay.road.drive import Drive

STEP_S = 0.001
"""The step the iteration is run at (its rig's); the found drive replays at any step. It stays finer than the
production step: at the production step the iteration matches the default lap's travels about as well, but the
drive it finds carries less well to other setups (measured: docs/results.md, "Drive-file iteration")."""
MAX_ITERATIONS = 8
PATIENCE = 3
"""Passes in a row without a new best after which the iteration stops (:func:`identify_drive`). One or two such
passes are the learning-gain schedule at work: a step too long is halved and tried again, the car's answer to it
in the mix. After three in a row a step an eighth as long, mixed with three of the car's answers about the best
drive, has still not found a better one: the passes after that start from the same drive with ever shorter steps,
change it ever less, and each costs a replay of the lap."""
WHOLE_BAND_ITERATIONS = 14
"""The passes a whole-band iteration may take (:func:`identify_logged_drive`): its slow part, which the body loads
carry, still falls after 8 (on the default lap logged from a changed IndyCar, by about 0.1 % of the travel RMS
a pass at pass 8, to docs/results.md's figure at 14), and a pass is a small part of identification's cost."""
TRAVEL_BAND_HZ = (0.2, 30.0)
"""Band in which travels are matched: from the slowest a 4 s Welch segment resolves past the wheel hop
(21 Hz on the baseline; at 20 Hz the band left 75 % of the default lap's 20-30 Hz travel unmatched)."""
WHOLE_BAND_HZ = (0.0, IDENTIFIED_HZ[1])
"""The whole band: from the lap's own lowest frequencies (its mean left out: the log's zero is not the model's)
up to the top of F's, past the wheel hop (on a synthetic log it leaves a third less unfiltered error than 30 Hz)."""
QUASI_STATIC_HZ = 0.5
"""Below this F is held at its value here: the 4 s segments of its estimate resolve no lower, and there the car
follows its loads as a spring does (no body mode below 2 Hz), so F is flat."""
SECANT_RCOND = 1e-3
"""Past passes whose differences the others nearly repeat are left out of a block's mix (relative singular
value): late passes differ little, and a large mix of them would push the road where the travels do not see it."""
SECANT_BLOCK_S = 4.0
"""Blocks in which past passes are mixed (:func:`secant_mix`): several times the car's memory (its slowest
mode, about 1 s), short enough to follow the lap from straight to kerb."""


def secant_mix(
    inputs: np.ndarray, error: np.ndarray, others: list[tuple[np.ndarray, np.ndarray]], block_steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Anderson acceleration about the best pass: the inputs u + dU g and their predicted error e + dE g.

    ``others`` are the other passes' (inputs, windowed band error); dU and dE their differences from the best
    pass's ``inputs`` (n, 7) and ``error`` (n, 4). Each column of dE is what the car did with the matching
    column of dU, so the mix g that minimises |e + dE g| uses the car's own answers, not F's. As the car's gain
    varies along the lap (stops, airborne wheels, the damper's knee), g is fitted per block of ``block_steps``
    (half-overlapping sin^2 windows that sum to one) by least squares.
    """
    if not others:
        return inputs, error
    d_inputs = np.stack([u - inputs for u, _ in others])  # (k, n, 7)
    d_error = np.stack([e - error for _, e in others])  # (k, n, 4)
    mixed_inputs, mixed_error = inputs.copy(), error.copy()
    n, hop = error.shape[0], max(1, block_steps // 2)
    block_steps = 2 * hop  # even, so that the windows sum to one
    for start in range(-hop, n, hop):
        rows = slice(max(start, 0), min(start + block_steps, n))
        weight = np.sin(np.pi * (np.arange(rows.start, rows.stop) - start + 0.5) / block_steps)[:, None] ** 2
        seen = d_error[:, rows].reshape(len(others), -1).T
        mix = np.linalg.lstsq(seen, -error[rows].ravel(), rcond=SECANT_RCOND)[0]
        mixed_inputs[rows] += weight * np.tensordot(mix, d_inputs[:, rows], 1)
        mixed_error[rows] += weight * np.tensordot(mix, d_error[:, rows], 1)
    return mixed_inputs, mixed_error


@dataclasses.dataclass(frozen=True)
class Iteration:
    """One pass: the RMS travel error per corner in the band, m and % of the target's band RMS."""

    number: int
    error_rms_m: np.ndarray
    error_pct: np.ndarray
    score_pct: float = math.nan
    """The mean % over every output matched (the travels, and the heave where a vertical acceleration is weighed):
    what the passes are ranked by (the travels' mean when nan)."""
    in_band_pct: np.ndarray | None = None
    """Where the band matched is not :data:`TRAVEL_BAND_HZ` (the whole band): the travel error per corner in it, %
    of the target's RMS there; else None."""

    @property
    def score(self) -> float:
        return self.error_pct.mean() if math.isnan(self.score_pct) else self.score_pct


@dataclasses.dataclass(frozen=True)
class IdentifiedDrive:
    drive: Drive
    simulated_travel_m: np.ndarray
    history: tuple[Iteration, ...]
    band_hz: tuple[float, float]
    response: FrequencyResponse
    """F, identified about the loads alone: what the iteration inverted."""
    stopped_because: str = ""
    """Why the iteration stopped ("" where it ran all the passes it was given)."""

    @property
    def best(self) -> Iteration:
        return min(self.history, key=lambda it: it.score)

    def stop_line(self) -> str:
        """How the iteration ended: "stopped at pass 9: no better pass in the last 3; best pass 6"."""
        last, best = self.history[-1].number, self.best.number
        if self.stopped_because:
            return f"stopped at pass {last}: {self.stopped_because}; best pass {best}"
        return f"ran all {last} passes; best pass {best}"


@dataclasses.dataclass(frozen=True)
class _Matching:
    """What one :func:`identify_drive` matches and how: the rig and loads, the band, the targets (the travels
    (n, 4), then the weighed body heave where a vertical acceleration is one) and the settled window."""

    rig: Rig
    loads: Drive
    band_hz: tuple[float, float]
    target: np.ndarray
    window: np.ndarray
    heave_weight: float
    """Metres of travel a metre of body heave weighs as; 0: the travels alone are matched."""
    ride_height_weight: float
    """Metres of travel a metre of ride height (front and rear) weighs as; 0: not matched."""
    tie_rear_road: bool
    in_band_target: np.ndarray | None
    """The target travels in :data:`TRAVEL_BAND_HZ` where the band matched is another: each pass's error there too."""

    @classmethod
    def of(
        cls,
        rig: Rig,
        loads: Drive,
        target_travel_m: np.ndarray,
        band_hz: tuple[float, float],
        tie_rear_road: bool,
        vertical_acceleration_mps2: np.ndarray | None,
        vertical_acceleration_weight: float,
        ride_height_m: np.ndarray | None = None,
        ride_height_weight: float = 0.0,
    ) -> _Matching:
        dt = rig.timestep_s
        target = band_passed(target_travel_m, dt, band_hz)
        weight = vertical_acceleration_weight if vertical_acceleration_mps2 is not None else 0.0
        if weight > 0:
            logged_heave = heave_from_vertical_acceleration(vertical_acceleration_mps2, dt)
            target = np.hstack([target, weight * band_passed(logged_heave[:, None], dt, band_hz)])
        height_weight = ride_height_weight if ride_height_m is not None else 0.0
        if height_weight > 0:
            target = np.hstack([target, height_weight * band_passed(ride_height_m, dt, band_hz)])
        in_band = None if tuple(band_hz) == TRAVEL_BAND_HZ else band_passed(target_travel_m, dt, TRAVEL_BAND_HZ)
        window = settled_window(loads.time_s)
        return cls(
            rig, loads, band_hz, target, window, max(weight, 0.0), max(height_weight, 0.0), tie_rear_road, in_band
        )

    def outputs(self, qpos: np.ndarray) -> np.ndarray:
        """What is matched: the travels (n, 4), then the weighed body heave above
        :data:`replay.fit.drive_signals.HEAVE_FROM_AZ_HZ` where the vertical acceleration is a target, then the
        weighed front and rear ride heights where they are."""
        rig = self.rig
        outputs = [rig.travel_m(qpos)]
        if self.heave_weight > 0:
            heave = high_passed(qpos[:, rig.car_qadr[0][0]], rig.timestep_s, np.ones_like)
            outputs.append(self.heave_weight * heave[:, None])
        if self.ride_height_weight > 0:
            body_q, post_m = qpos[:, rig.car_qadr[0][:3]], qpos[:, rig.post_qadr[0]]
            forces = rig.forces[0]
            outputs.append(self.ride_height_weight * aero_ride_height_m(body_q, post_m, forces.car, forces.setup))
        return np.hstack(outputs)

    def scored(self, number: int, output: np.ndarray | None) -> tuple[Iteration, np.ndarray | None]:
        """A pass's band travel error per corner and its windowed error history (every output, about its mean); a
        diverged run (None) scores inf."""
        if output is None:
            return Iteration(number, np.full(4, np.inf), np.full(4, np.inf), math.inf), None
        matched = band_passed(output, self.rig.timestep_s, self.band_hz)
        rms, pct = windowed_error_pct(self.target, matched, self.window)
        in_band = None
        if self.in_band_target is not None:
            travel = band_passed(output[:, :4], self.rig.timestep_s, TRAVEL_BAND_HZ)
            in_band = windowed_error_pct(self.in_band_target, travel, self.window)[1]
        error = self.target - matched
        error = (error - self.window @ error / self.window.sum()) * self.window[:, None]
        return Iteration(number, rms[:4], pct[:4], float(pct.mean()), in_band), error

    def output_of(self, drive: Drive) -> np.ndarray | None:
        """The drive's outputs (n, 4 or 5); None where the car diverged (a step too far for this car)."""
        try:
            return self.outputs(self.rig.run(drive)[0])
        except DivergedError:
            return None

    def within_limits(self, inputs: np.ndarray) -> np.ndarray:
        """The inputs the rig can give: road within the posts' stroke (one road where tied), loads within the car's
        body-load limit."""
        rig, loads = self.rig, self.loads
        stroke = 0.95 * rig.model.actuator_ctrlrange[rig.post_actuators[0, 0]]
        load_limit = rig.car.body_load_limit
        base = loads.body_load_correction
        road = np.clip(inputs[:, :4], *stroke)
        if self.tie_rear_road:
            road = one_road(road, loads.time_s, loads.speed_mps, rig.car.wheelbase_m)
        return np.hstack([road, np.clip(base + inputs[:, 4:], -load_limit, load_limit) - base])

    def drive_of(self, inputs: np.ndarray) -> Drive:
        """The loads with the road and body-load corrections ``inputs`` (n, 7)."""
        return dataclasses.replace(
            self.loads, road_m=inputs[:, :4], body_load_correction=self.loads.body_load_correction + inputs[:, 4:]
        )


def identify_drive(
    rig: Rig,
    loads: Drive,
    target_travel_m: np.ndarray,
    *,
    band_hz: tuple[float, float] = TRAVEL_BAND_HZ,
    max_iterations: int = MAX_ITERATIONS,
    progress: Callable[[Iteration], None] | None = None,
    tie_rear_road: bool = False,
    vertical_acceleration_mps2: np.ndarray | None = None,
    vertical_acceleration_weight: float = 0.0,
    ride_height_m: np.ndarray | None = None,
    ride_height_weight: float = 0.0,
) -> IdentifiedDrive:
    """The drive (road, and body-load corrections) under which ``rig``'s first car reproduces
    ``target_travel_m`` ((n, 4), m, bump > 0).

    ``loads`` gives time, a_x, a_y and speed on the rig's step (its road is ignored). Each pass tries
    A + g F^-1 (T - R) from the best drive so far, A and T - R first mixed with the passes before it
    (:func:`secant_mix`); a pass that does not lower the error halves the learning gain g (the car is not
    linear: airborne wheels, stops, digressive dampers) and one that does raises it back towards 1. Stops
    after ``max_iterations`` passes, after :data:`PATIENCE` passes in a row without a new best, or when g falls
    below 1/16 (:attr:`IdentifiedDrive.stop_line` says which).

    ``band_hz`` with a low edge of 0 (:data:`WHOLE_BAND_HZ`) matches the whole band, F held quasi-static below
    :data:`QUASI_STATIC_HZ`; the slow part then falls to the body loads (the inverse's weights). With
    ``tie_rear_road`` every road tried is :func:`one_road`. A logged body vertical acceleration (n,), m/s^2,
    with a weight above 0 is a further target: the body heave it integrates to
    (:func:`heave_from_vertical_acceleration`), a metre of it weighed as ``vertical_acceleration_weight`` metres
    of travel, which sees the road's slow heave where the travels hardly do. A logged ride height (n, 2: the floor
    above the road at the front and rear aero reference points, m) with a weight above 0 is one too, a metre of it
    weighed as ``ride_height_weight`` metres of travel: it sees the road's heave under the floor, which the travels
    hardly see and the floor's strikes and the aero answer to.
    """
    dt = rig.timestep_s
    match = _Matching.of(
        rig,
        loads,
        target_travel_m,
        band_hz,
        tie_rear_road,
        vertical_acceleration_mps2,
        vertical_acceleration_weight,
        ride_height_m,
        ride_height_weight,
    )
    inputs = np.zeros((target_travel_m.shape[0], 7))  # pass 0: what the loads alone do
    response, output = identify_frequency_response(rig, match.drive_of(inputs), outputs=match.outputs)
    if band_hz[0] <= 0:
        response = response.held_below(QUASI_STATIC_HZ)
    best, error = match.scored(0, output)
    if progress:
        progress(best)
    history, gain, others, stopped_because = [best], 1.0, [], ""
    for number in range(1, max_iterations + 1):
        mixed_inputs, mixed_error = secant_mix(inputs, error, others, int(SECANT_BLOCK_S / dt))
        candidate = match.within_limits(mixed_inputs + gain * response.inverse_applied(mixed_error, dt, band_hz))
        candidate_output = match.output_of(match.drive_of(candidate))
        iteration, candidate_error = match.scored(number, candidate_output)
        history.append(iteration)
        if progress:
            progress(iteration)
        if iteration.score < best.score:
            others.append((inputs, error))
            best, inputs, output, error = iteration, candidate, candidate_output, candidate_error
            gain = min(1.0, 2.0 * gain)
        else:
            if candidate_error is not None:  # a worse pass still says how the car answers
                others.append((candidate, candidate_error))
            gain /= 2.0
            if number - best.number >= PATIENCE:
                stopped_because = f"no better pass in the last {PATIENCE}"
            elif gain < 1.0 / 16.0:
                stopped_because = "the learning gain fell below 1/16"
            if stopped_because:
                break
    return IdentifiedDrive(match.drive_of(inputs), output[:, :4], tuple(history), band_hz, response, stopped_because)


@dataclasses.dataclass(frozen=True)
class LoggedDrive:
    """The drive found for a logged lap, with what it was found against: the loads on the rig's step and the
    log's travels there (n, 4)."""

    rig: Rig
    loads: Drive
    target_travel_m: np.ndarray
    result: IdentifiedDrive

    def travel_error_pct(self) -> tuple[np.ndarray, np.ndarray]:
        """Per corner, the found drive's travel error as % of the log's travel RMS (each about its mean, the first
        2 s left out): over the whole band with nothing filtered, and in :data:`TRAVEL_BAND_HZ` (its best pass's)."""
        window = settled_window(self.loads.time_s)
        whole = windowed_error_pct(self.target_travel_m, self.result.simulated_travel_m, window)[1]
        return whole, self.result.best.in_band_pct

    def travel_error_record(self) -> dict:
        """The found drive's travel errors per corner (:meth:`travel_error_pct`), which pass found it and why the
        iteration stopped, with their units: what ``<name>.drive.json`` keeps."""
        whole, in_band = self.travel_error_pct()
        per_corner = "% of the log's travel RMS about its mean, per corner, the first 2 s left out"
        return {
            "best_pass": self.result.best.number,
            "last_pass": self.result.history[-1].number,
            "stopped": self.result.stop_line(),
            "whole_band_pct": dict(zip(CORNERS, np.round(whole, 3).tolist(), strict=True)),
            "in_band_pct": dict(zip(CORNERS, np.round(in_band, 3).tolist(), strict=True)),
            "in_band_hz": list(TRAVEL_BAND_HZ),
            "units": {
                "whole_band_pct": f"{per_corner}, nothing filtered",
                "in_band_pct": f"{per_corner}, both in in_band_hz",
                "in_band_hz": "Hz",
            },
        }


def identify_logged_drive(
    lap,
    car,
    setup,
    name: str,
    *,
    tie_rear_road: bool = False,
    vertical_acceleration_weight: float = 0.0,
    ride_height_weight: float = 0.0,
    progress: Callable[[Iteration], None] | None = None,
) -> LoggedDrive:
    """The whole-band drive under which ``car`` with ``setup`` reproduces a :class:`replay.telemetry.logged_lap.Lap`'s
    travels: the log's a_x, a_y and speed are the loads, its vertical acceleration a further target where it has
    one (a log without a_z has zeros there) and ``vertical_acceleration_weight`` is above 0, and its ride heights
    where it has them and ``ride_height_weight`` is above 0 (each axle's two corners' mean, its mean left out as the
    travels' is: a ride-height sensor's zero is not the model's floor)."""
    rig = Rig([setup], car=car, timestep_s=STEP_S)
    flat = np.zeros((lap.time_s.size, 4))
    loads = rig.prepare(Drive(name, lap.time_s, flat, lap.ax_mps2, lap.ay_mps2, lap.speed_mps))

    def on_rig_step(values: np.ndarray) -> np.ndarray:
        return np.interp(loads.time_s, lap.time_s, values)

    target = np.column_stack([on_rig_step(lap.travel_m[:, i]) for i in range(4)])
    has_az = bool(np.any(lap.az_mps2 != 0))
    ride_height = None
    if lap.ride_height_m is not None and ride_height_weight > 0:
        axles = np.column_stack([lap.ride_height_m[:, :2].mean(axis=1), lap.ride_height_m[:, 2:].mean(axis=1)])
        ride_height = np.column_stack([on_rig_step(axles[:, k]) for k in range(2)])
    result = identify_drive(
        rig,
        loads,
        target,
        band_hz=WHOLE_BAND_HZ,
        max_iterations=WHOLE_BAND_ITERATIONS,
        progress=progress,
        tie_rear_road=tie_rear_road,
        vertical_acceleration_mps2=on_rig_step(lap.az_mps2) if has_az else None,
        vertical_acceleration_weight=vertical_acceleration_weight,
        ride_height_m=ride_height,
        ride_height_weight=ride_height_weight,
    )
    return LoggedDrive(rig, loads, target, result)


def format_iteration(iteration: Iteration) -> str:
    """One pass's line: its travel error per corner in the band it matched, RMS and %, then in
    :data:`TRAVEL_BAND_HZ` where that is not the band."""
    corners = "  ".join(
        f"{c} {1e3 * e:6.2f} mm {p:5.1f} %"
        for c, e, p in zip(CORNERS, iteration.error_rms_m, iteration.error_pct, strict=True)
    )
    line = f"iteration {iteration.number}: travel error {corners}"
    if iteration.in_band_pct is None:
        return line
    low, high = TRAVEL_BAND_HZ
    return f"{line}; in {low:g}-{high:g} Hz {', '.join(f'{p:.1f}' for p in iteration.in_band_pct)} %"
