"""Sanity of a log, from the log itself: single-sample spikes, and the sign of each travel channel.

A logger's glitch is one sample far from its neighbours: a lateral acceleration that reads -5.7 g for one
sample between two of 1 g. :func:`bridge_spikes` finds such a sample where two things hold at once: it lies
far from the running median of its neighbourhood in units of its spread (MAD, so that a noisy channel's
vibration is not taken for glitches), and
its departure is one no car makes and undoes within one sample (:data:`SPIKE_FLOOR`: the tyres' force, and so
the body's planar acceleration and speed, builds over tens of milliseconds). It is bridged linearly from its
neighbours; a run of two or more such samples is left alone (it may be an event, and it is not a glitch of
one sample).

A travel pot installed the other way round reads positive in droop, and nothing in its numbers says so, but
the log's own accelerations do (docs/physics.md section 2, travel > 0 in bump): under braking (a_x < 0) the
fronts compress and the rears extend, and turning left (a_y > 0) the right (outside) wheels compress and the
left ones extend. :func:`check_travel_signs` regresses each corner's slow travel (low-passed, so the road's
texture drops out) on the slow a_x, a_y and, where logged, speed squared (aero); a corner whose pitch or roll
coefficient is clearly the wrong way while neither is clearly the right way is refused, naming the channel
and the fix. A car with anti-dive or anti-squat beyond 100 % could fail the pitch test alone: the roll test
then overrules it, as it does in any log that corners.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.ndimage import median_filter
from scipy.signal import butter, sosfiltfilt

from replay.conventions import STANDARD_GRAVITY_MPS2
from replay.telemetry.log_formats import Channel, TelemetryError
from replay.telemetry.logged_lap import DIMENSION, SI_UNIT, TRAVEL, Lap

SPIKE_FLOOR = {"ax_mps2": STANDARD_GRAVITY_MPS2, "ay_mps2": STANDARD_GRAVITY_MPS2, "speed_mps": 5.0}
"""Per quantity, in SI, the least departure from the neighbours' median that is a spike: 1 g of planar
acceleration, 5 m/s of speed, made and undone within one sample. Travel and a_z are not scanned: a kerb
strike moves them that fast."""
SPIKE_NEIGHBOURS = 25
"""Samples each side whose median and MAD (with the sample's own) a sample is held against: enough that
the MAD of a noisy channel is itself steady."""
SPIKE_MADS = 8.0
"""How far (in the neighbours' MAD, scaled to a standard deviation) a spike lies from their median."""
SIGN_LOWPASS_HZ = 1.0
"""The travels and accelerations are compared below this: body motion under the car's loads, not the road."""
SIGN_MIN_SPREAD_MPS2 = 0.05 * STANDARD_GRAVITY_MPS2
"""An acceleration whose slow part varies by less than this (RMS) says nothing about a travel's sign."""
SIGN_MIN_SHARE = 0.3
"""A coefficient is clear where the travel it explains (RMS) is at least this share of the slow travel's RMS."""
SIGN_MIN_SPEED_MPS = 10.0
"""Where speed is logged, only samples above it are used: a car at rest in the pits moves to no load."""


@dataclasses.dataclass(frozen=True)
class Spikes:
    """The single-sample spikes bridged in one channel: how many, and the worst one's value (SI) and time."""

    quantity: str
    channel: str
    count: int
    worst_si: float
    worst_time_s: float


def bridge_spikes(quantity: str, ch: Channel, values: np.ndarray) -> tuple[np.ndarray, Spikes | None]:
    """``values`` (SI, on ``ch``'s time base) with each single-sample spike replaced by its neighbours' mean."""
    w = SPIKE_NEIGHBOURS
    if values.size < 2 * w + 3:
        return values, None
    median = median_filter(values, size=2 * w + 1, mode="nearest")
    spread = 1.4826 * median_filter(np.abs(values - median), size=2 * w + 1, mode="nearest")
    departure = values - median
    far = (np.abs(departure) > SPIKE_MADS * spread) & (np.abs(departure) > SPIKE_FLOOR[quantity])
    far[:w] = far[-w:] = False  # the ends, with neighbours on one side only, are not judged
    single = far & ~np.r_[False, far[:-1]] & ~np.r_[far[1:], False]
    at = np.flatnonzero(single)
    if not at.size:
        return values, None
    bridged = values.copy()
    bridged[at] = 0.5 * (values[at - 1] + values[at + 1])
    worst = at[np.argmax(np.abs(departure[at]))]
    return bridged, Spikes(quantity, ch.name, at.size, float(values[worst]), float(ch.time_s[worst]))


def describe_spikes(spikes: list[Spikes]) -> str:
    """One line: how many single-sample spikes were bridged, per channel, and the worst of each."""
    parts = [
        f"{s.quantity} ({s.channel}) {s.count}, worst {s.worst_si:.3g} {SI_UNIT[DIMENSION[s.quantity]]} "
        f"at t = {s.worst_time_s:.3f} s"
        for s in spikes
    ]
    total = sum(s.count for s in spikes)
    return f"bridged {total} single-sample spike(s) (far from their neighbours and beyond a car): {'; '.join(parts)}"


PITCH_SIGN = np.array([-1.0, -1.0, 1.0, 1.0])
"""d travel / d a_x per corner fl, fr, rl, rr: braking compresses the fronts and extends the rears."""
ROLL_SIGN = np.array([-1.0, 1.0, -1.0, 1.0])
"""d travel / d a_y: turning left (a_y > 0) compresses the right (outside) wheels."""


def travel_sign_evidence(lap: Lap) -> tuple[np.ndarray, np.ndarray]:
    """Per corner, what the slow a_x and a_y say of the travel's sign (+1 the project's, -1 the reverse, 0
    unclear), and the regression's coefficients (m of travel per m/s^2); rows pitch (a_x) and roll (a_y),
    columns fl, fr, rl, rr."""
    dt_s = float(np.median(np.diff(lap.time_s)))
    if lap.duration_s < 4.0 / SIGN_LOWPASS_HZ or SIGN_LOWPASS_HZ >= 0.5 / dt_s:
        return np.zeros((2, 4)), np.zeros((2, 4))
    sos = butter(2, SIGN_LOWPASS_HZ, fs=1.0 / dt_s, output="sos")
    stride = max(1, int(0.1 / SIGN_LOWPASS_HZ / dt_s))  # ten samples per period of the cut-off are plenty

    def slow(values):
        return sosfiltfilt(sos, values, axis=0)[::stride]

    loads = [slow(lap.ax_mps2), slow(lap.ay_mps2)]
    logged_speed = "speed_mps" in lap.channel_map
    keep = slow(lap.speed_mps) > SIGN_MIN_SPEED_MPS if logged_speed else np.ones(loads[0].size, bool)
    travel = slow(lap.travel_m)[keep]
    columns = [np.ones(keep.sum()), *(a[keep] for a in loads)]
    if logged_speed:
        columns.append(slow(lap.speed_mps)[keep] ** 2)  # aero compresses every corner: its own regressor
    if keep.sum() < 3 * len(columns):
        return np.zeros((2, 4)), np.zeros((2, 4))
    design = np.column_stack(columns)
    coefficient = np.linalg.lstsq(design, travel - travel.mean(axis=0), rcond=None)[0]
    spread = design[:, 1:3].std(axis=0)
    explained = np.abs(coefficient[1:3]) * spread[:, None]
    clear = (spread[:, None] > SIGN_MIN_SPREAD_MPS2) & (explained > SIGN_MIN_SHARE * travel.std(axis=0))
    expected = np.vstack([PITCH_SIGN, ROLL_SIGN])
    return np.where(clear, np.sign(coefficient[1:3]) * expected, 0.0), coefficient[1:3]


def check_travel_signs(lap: Lap, signs: dict[str, float], *, hint: str = "") -> None:
    """Refuse the travel channels that read the wrong way by the log's own accelerations, in one line.

    Args:
        lap: the log in SI, as the channel map read it.
        signs: the map's sign of each travel quantity (the fix flips it).
        hint: appended to the message (e.g. the per-car map the log's header names).
    """
    verdict, coefficient = travel_sign_evidence(lap)
    wrong = [k for k in range(4) if (verdict[:, k] < 0).any() and not (verdict[:, k] > 0).any()]
    if not wrong:
        return
    per_g = coefficient * 1e3 * STANDARD_GRAVITY_MPS2
    found = ", ".join(
        f"{TRAVEL[k]} ({lap.channel_map.get(TRAVEL[k], TRAVEL[k])}: {per_g[0, k]:+.1f} mm per g of a_x, "
        f"{per_g[1, k]:+.1f} per g of a_y)"
        for k in wrong
    )
    fix = ", ".join(f"{TRAVEL[k]} = {{ sign = {-int(signs.get(TRAVEL[k], 1))} }}" for k in wrong)
    verb = "reads" if len(wrong) == 1 else "read"
    raise TelemetryError(
        f"{lap.source}: {found}: {verb} positive in droop by the log's own accelerations (expected: braking "
        f"compresses the fronts, the outside wheels compress in a turn); set {fix} in the channel map{hint}"
    )
