"""The aero platform and the grip of a run: ride height at the aero reference points, downforce, balance, and
how steady each contact patch's load is.

A race engineer judges a setup on a seven-post rig by two things at once: grip, a contact-patch
load that varies little about its mean and never nearly leaves the road, and platform, an aero ride height
that stays where the aerodynamicist wants it. This module computes both from a run's body motion and tyre
loads, for the summary of ``python -m replay.lap``, a sweep's dataset columns (:mod:`learn.metrics`) and the
reports.

Ride height is the floor's height above the road at the two aero reference points (centreline, axle lines,
:attr:`replay.full_car.car.Car.aero_reference_x_m`): the body point that sits at the setup's static ride height
(:meth:`replay.full_car.setup.Setup.ride_heights_m`) at rest, moved exactly as the body is (pitch about y, then
roll about the pitched x, as
:func:`replay.engine.forces.wheel_kinematics`), less the road under it, which on the rig is the mean of that axle's
two posts. Downforce is :func:`axle_downforce_n`: constant Cl A times dynamic pressure, which varies with speed
only, or an aero map's (:class:`replay.full_car.setup.AeroMap`) at these ride heights, which the callback applies.
"""

from __future__ import annotations

import numpy as np

from replay.conventions import AXLES, CORNERS
from replay.engine.response import flight_count, flights

LOW_LOAD_SHARE = 0.10
"""A contact patch with less than this share of its static load has next to no grip: the time it spends there."""


def aero_ride_height_m(body_q: np.ndarray, post_m: np.ndarray, car, setup) -> np.ndarray:
    """(n, 2) floor height above the road at the front and rear aero reference points of ``car`` (a
    :class:`replay.full_car.car.Car`) with ``setup`` (a :class:`replay.full_car.setup.Setup`, whose ride heights
    place the floor), m.

    Args:
        body_q: (n, 3) body motion from design: heave m, pitch rad (> 0 nose down), roll rad (> 0 left up).
        post_m: (n, 4) the posts under the tyres (the road), fl, fr, rl, rr.
    """
    heave, theta, phi = body_q[..., 0:1], body_q[..., 1:2], body_q[..., 2:3]
    below = setup.floor_below_cog_m(car)
    body_rise_m = heave - car.aero_reference_x_m * np.sin(theta) - below * (np.cos(theta) * np.cos(phi) - 1)
    return setup.ride_heights_m(car) + body_rise_m - axle_road_m(post_m)


def axle_road_m(post_m: np.ndarray) -> np.ndarray:
    """(..., 2) the road under the floor's front and rear reference points: the mean of each axle's two posts
    (fl, fr, rl, rr), or of their rates."""
    return np.stack([post_m[..., :2].mean(axis=-1), post_m[..., 2:].mean(axis=-1)], axis=-1)


def axle_downforce_n(aero, speed_mps: np.ndarray, ride_height_m: np.ndarray) -> np.ndarray:
    """(n, 2) downforce on the front and rear axle, N, > 0 pressing down: ``aero``'s (a
    :class:`replay.full_car.setup.Aero` or :class:`replay.full_car.setup.AeroMap`, or None for none) at each speed. The
    constant-coefficient model ignores ``ride_height_m`` (n, 2); an aero map reads it."""
    if aero is None:
        return np.zeros((np.size(speed_mps), 2))
    return aero.axle_downforce_n(speed_mps, ride_height_m)


def aero_balance_front(aero, ride_height_m: np.ndarray) -> np.ndarray:
    """(n,) the front axle's share of ``aero``'s downforce (as :func:`axle_downforce_n`) at each of the (n, 2) ride
    heights. Dynamic pressure scales both axles alike, so this is the share of its Cl A: it holds at any speed, a
    car at rest included. NaN where there is no Cl A (no aero)."""
    per_axle = axle_downforce_n(aero, np.ones(len(ride_height_m)), ride_height_m)
    total = per_axle.sum(axis=1)
    return np.divide(per_axle[:, 0], total, out=np.full(total.shape, np.nan), where=total > 0)


def platform_metrics(response) -> dict[str, float | None]:
    """The platform and grip numbers of one run (a :class:`replay.engine.response.Response`), by name:

    - ``ride_height_{front,rear}_m_{mean,rms_variation,min}``: the aero ride height's mean, its RMS about that
      mean, and its lowest value, m;
    - ``downforce_n_{mean,rms_variation}``: the total downforce's, N;
    - ``aero_balance_front_{mean,rms_variation}``: the front axle's share of the downforce
      (:func:`aero_balance_front`, at any speed; None without aero);
    - per corner ``tyre_load_variation_{c}_over_static``: the RMS of the contact-patch load about its mean over
      the static load (at rest, no downforce), and ``tyre_load_{c}_below_10pct_static_s``: the time spent below
      :data:`LOW_LOAD_SHARE` of it, s (airborne included);
    - per axle ``floor_{strikes,strike_s,strike_depth_m,strike_at_s}_{axle}``: where the floor met the road
      (:func:`floor_strikes`);
    - per corner ``tyre_{c}_airborne_s``, the time its wheel spent in the air, and ``bump_stop_travel_{c}_m_max``, the
      furthest it ran into its bump stop, and per axle ``packer_travel_{axle}_m_max``, its heave element's into the
      packer, m (0 without one): what the searches constrain (:mod:`learn.constraints`).
    """
    out: dict[str, float | None] = {}
    for k, axle in enumerate(AXLES):
        height = response.ride_height_m[:, k]
        out[f"ride_height_{axle}_m_mean"] = float(height.mean())
        out[f"ride_height_{axle}_m_rms_variation"] = rms_variation(height)
        out[f"ride_height_{axle}_m_min"] = float(height.min())
    total = response.downforce_n.sum(axis=1)
    out["downforce_n_mean"] = float(total.mean())
    out["downforce_n_rms_variation"] = rms_variation(total)
    balance = response.aero_balance_front[np.isfinite(response.aero_balance_front)]
    out["aero_balance_front_mean"] = float(balance.mean()) if balance.size else None
    out["aero_balance_front_rms_variation"] = rms_variation(balance) if balance.size else None
    dt_s = float(response.time_s[1] - response.time_s[0])
    for i, c in enumerate(CORNERS):
        load, static = response.tyre_load_n[:, i], float(response.static_tyre_load_n[i])
        out[f"tyre_load_variation_{c}_over_static"] = rms_variation(load) / static
        out[f"tyre_load_{c}_below_10pct_static_s"] = float(np.count_nonzero(load < LOW_LOAD_SHARE * static) * dt_s)
    for axle, strikes in floor_strikes(response).items():
        out |= {f"floor_{name}_{axle}": value for name, value in strikes.items()}
    airborne_s = flights(response)["airborne_s"]
    n = response.time_s.size
    bump, packer = response.stop_travel_m or (np.zeros((n, 4)), np.zeros((n, 2)))
    for i, c in enumerate(CORNERS):
        out[f"tyre_{c}_airborne_s"] = float(airborne_s[i])
        out[f"bump_stop_travel_{c}_m_max"] = float(bump[:, i].max())
    for k, axle in enumerate(AXLES):
        out[f"packer_travel_{axle}_m_max"] = float(packer[:, k].max())
    return out


def floor_strikes(response) -> dict[str, dict[str, float | None]]:
    """Per axle, where the floor met the road (its ride height at or below zero): ``strikes`` (count), ``strike_s``
    (time in contact, s), ``strike_depth_m`` (the deepest, m, 0 without a strike) and ``strike_at_s`` (when it was,
    None without one)."""
    out = {}
    for k, axle in enumerate(AXLES):
        height = response.ride_height_m[:, k]
        strikes, strike_s = flight_count(response.time_s, height)  # spells at or below zero, as a wheel's flights
        deepest = int(np.argmin(height))
        out[axle] = {
            "strikes": float(strikes),
            "strike_s": strike_s,
            "strike_depth_m": float(max(0.0, -height[deepest])),
            "strike_at_s": float(response.time_s[deepest]) if strikes else None,
        }
    return out


PLATFORM_METRICS = (
    *(f"ride_height_{axle}_m_{s}" for axle in AXLES for s in ("mean", "rms_variation", "min")),
    "downforce_n_mean",
    "downforce_n_rms_variation",
    "aero_balance_front_mean",
    "aero_balance_front_rms_variation",
    *(
        name
        for c in CORNERS
        for name in (f"tyre_load_variation_{c}_over_static", f"tyre_load_{c}_below_10pct_static_s")
    ),
    *(f"floor_{name}_{axle}" for axle in AXLES for name in ("strikes", "strike_s", "strike_depth_m", "strike_at_s")),
    *(name for c in CORNERS for name in (f"tyre_{c}_airborne_s", f"bump_stop_travel_{c}_m_max")),
    *(f"packer_travel_{axle}_m_max" for axle in AXLES),
)
"""The names :func:`platform_metrics` returns, in its order."""


def rms_variation(values: np.ndarray) -> float:
    """RMS of ``values`` about their mean (the population standard deviation)."""
    return float(np.std(values))
