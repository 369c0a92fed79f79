"""The compiled per-corner helpers every vehicle's kernel is built on: packed-table lookup, the rounded ramp, the
spring on its perch with its stops and damper, the tyre and what it stands on, the post servo's feed-forward.

Each is a reference element in scalars (:mod:`replay.engine.forces`, :class:`replay.sheets.tables.Table`,
:class:`replay.engine.callback.PostServo`) and must match it to round-off. They are not cached on their own: their
code is compiled into each vehicle's callback (:func:`replay.engine.callback.compile_passive`).
"""

from __future__ import annotations

import numba

from replay.engine.blocks import (
    T_BUMP_STOP,
    T_DAMPER,
    T_REBOUND_STOP,
    T_SPRING,
    TABLE_SIZE,
    UD_ROAD,
    UD_ROAD_ACCEL,
    UD_ROAD_JERK,
    UD_ROAD_RATE,
)
from replay.engine.forces import ONSET_WIDTH_M, SEPARATION_WIDTH
from replay.sheets.tables import MAX_POINTS


@numba.njit
def packed_interval(p, xs, n, x):
    """The interval ``lo`` of the increasing packed axis ``p[xs : xs + n]`` that holds ``x`` (inside the axis):
    p[xs + lo] <= x <= p[xs + lo + 1], by bisection."""
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if p[xs + mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@numba.njit
def table_value(p, at, x):
    """PCHIP lookup in a packed table, with its extrapolation (:meth:`replay.sheets.tables.Table.__call__`)."""
    n = int(p[at])
    xs = at + 2
    ys = at + 2 + MAX_POINTS
    ds = at + 2 + 2 * MAX_POINTS
    hold = p[at + 1] > 0.5
    if x < p[xs]:
        return p[ys] if hold else p[ys] + p[ds] * (x - p[xs])
    if x > p[xs + n - 1]:
        return p[ys + n - 1] if hold else p[ys + n - 1] + p[ds + n - 1] * (x - p[xs + n - 1])
    lo = packed_interval(p, xs, n, x)
    h = p[xs + lo + 1] - p[xs + lo]
    t = (x - p[xs + lo]) / h
    u = 1.0 - t
    return (p[ys + lo] * (1.0 + 2.0 * t) + h * p[ds + lo] * t) * u * u + (
        p[ys + lo + 1] * (3.0 - 2.0 * t) - h * p[ds + lo + 1] * u
    ) * t * t


@numba.njit
def ramp(x, width):
    """max(x, 0) with its corner rounded over |x| < width / 2 (:func:`replay.engine.forces.smooth_ramp`)."""
    if width <= 0.0:
        return max(x, 0.0)
    if x >= 0.5 * width:
        return x
    t = min(max((x + 0.5 * width) / width, 0.0), 1.0)
    return width * t * t * t * (1.0 - 0.5 * t)


@numba.njit
def suspension_force(p, tables_at, spring_mr, spring_preload, onsets_at, onset_stride, damper_mr, s, s_rate):
    """Spring on its perch, bump and rebound stops, damper (:class:`replay.engine.forces.CoilSpring`, :class:`Damper`):
    the force at the wheel, > 0 pushing the body up. ``tables_at``: where the corner's spring, bump-stop,
    rebound-stop and damper tables start, in that order; ``onsets_at``: where its coil, bump-stop and
    rebound-stop onset widths are, ``onset_stride`` apart."""
    coil = ramp(spring_preload + table_value(p, tables_at + T_SPRING * TABLE_SIZE, spring_mr * s), p[onsets_at])
    force = spring_mr * coil
    force += ramp(table_value(p, tables_at + T_BUMP_STOP * TABLE_SIZE, s), p[onsets_at + onset_stride])
    force -= ramp(-table_value(p, tables_at + T_REBOUND_STOP * TABLE_SIZE, s), p[onsets_at + 2 * onset_stride])
    return force + damper_mr * table_value(p, tables_at + T_DAMPER * TABLE_SIZE, damper_mr * s_rate)


@numba.njit
def road_at(i, userdata, tau):
    """Road height and rate under post ``i`` at ``tau`` into the step: the cubic of
    :func:`replay.engine.callback.road_over_steps`."""
    accel, jerk = userdata[UD_ROAD_ACCEL + i], userdata[UD_ROAD_JERK + i]
    rate = userdata[UD_ROAD_RATE + i] + (accel + 0.5 * jerk * tau) * tau
    road = userdata[UD_ROAD + i] + (userdata[UD_ROAD_RATE + i] + (0.5 * accel + jerk * tau / 6.0) * tau) * tau
    return road, rate


@numba.njit
def tyre_base(road_input, post, i, qpos, qvel, userdata, tau):
    """What tyre ``i`` stands on: the post's top face, or the road itself (``road_input``)."""
    if road_input:
        return road_at(i, userdata, tau)
    return qpos[post], qvel[post]


@numba.njit
def step(x, width):
    """0 below -width / 2, 1 above, a C2 quintic between (:func:`replay.engine.forces.smooth_step`)."""
    if width <= 0.0:
        return 1.0 if x > 0.0 else 0.0
    t = min(max((x + 0.5 * width) / width, 0.0), 1.0)
    return t * t * t * (10.0 + t * (6.0 * t - 15.0))


@numba.njit
def tyre_load(static_n, stiffness, damping, deflection, deflection_rate, linear):
    """Total tyre load with rounded touchdown and separation (:class:`replay.engine.forces.Tyre`): Hunt-Crossley,
    or with ``linear`` the paper's k_t deflection + c_t rate."""
    total = static_n / stiffness + deflection
    elastic = ramp(total, ONSET_WIDTH_M)
    if linear:
        load = (stiffness * elastic + damping * deflection_rate) / static_n
        return step(total, ONSET_WIDTH_M) * static_n * ramp(load, SEPARATION_WIDTH)
    return stiffness * elastic * ramp(1.0 + damping / static_n * deflection_rate, SEPARATION_WIDTH)


@numba.njit
def skid_plank_force(stiffness, hunt_crossley, floor_height, floor_height_rate):
    """The skid's push on the body at one floor reference point (:class:`replay.engine.forces.SkidPlank`)."""
    return (
        stiffness * ramp(-floor_height, ONSET_WIDTH_M) * ramp(1.0 - hunt_crossley * floor_height_rate, SEPARATION_WIDTH)
    )


@numba.njit
def post_feed_forward(kp, kv, mass, i, userdata, tau):
    """The post servo's feed-forward (:class:`replay.engine.callback.PostServo`): with ctrl = r_k,
    kp (r - x) + kv (r' - x') + m r'' in all."""
    road, rate = road_at(i, userdata, tau)
    accel = userdata[UD_ROAD_ACCEL + i] + userdata[UD_ROAD_JERK + i] * tau
    return kp * (road - userdata[UD_ROAD + i]) + kv * rate + mass * accel
