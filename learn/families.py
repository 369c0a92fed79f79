"""The IndyCar space's curve families: each setup curve varied as a smooth family around the baseline sheet's.

A curve is a scale and a few shape parameters applied to the baseline's table, so that every member
is physical (monotone springs and dampers through zero, stops outside design, a roll centre that is
a function of ride height) and the baseline values give back the baseline curves exactly
(:mod:`learn.space` names the parameters).
"""

from __future__ import annotations

import math

import numpy as np

from learn.bounds import SpaceError
from replay.conventions import AXLES
from replay.full_car.setup import AxleSetup, Setup
from replay.sheets.tables import Table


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


def check_family_baseline(source: str, axle_name: str, axle: AxleSetup, knee0: float) -> None:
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
