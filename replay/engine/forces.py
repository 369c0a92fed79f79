"""The force elements every vehicle is built from: coil spring with stops, damper, anti-roll bar, tyre (plain numpy).

These are the readable reference of the per-corner forces the rig applies through its callback; the
compiled helpers (:mod:`replay.engine.corner_helpers`) evaluate the same formulas and are checked against them.
Each vehicle assembles them into its generalised forces (:mod:`replay.full_car.forces`,
:mod:`replay.quarter_car.forces`). Every function takes arrays of any shape.

Signs (docs/physics.md section 2): travel s > 0 in bump; a suspension force > 0 pushes the body up and the
wheel down; tyre deflection > 0 compresses the tyre.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from replay.sheets.corner_setup import CornerSetup
from replay.sheets.tables import Table

ONSET_WIDTH_M = 0.0002
"""Travel (or tyre deflection) over which a coil going loose, a stop and the tyre's contact come in: 0.2 mm.

Each such onset is a C2 ramp (:func:`smooth_ramp`) in place of a corner, so that RK4 keeps its order
(docs/tyre_contact.md); outside the width the force is exactly what it was."""
SEPARATION_WIDTH = 0.1
"""Width of the tyre's separation in its damping factor 1 + c_t d'/N_static (:class:`Tyre`), dimensionless."""


def smooth_ramp(x, width):
    """max(x, 0) with its corner rounded over |x| < width / 2 by a C2 quartic; max(x, 0) itself for width <= 0.

    With t = (x + width / 2) / width in [0, 1]: width (t^3 - t^4 / 2), whose first derivative is the smoothstep
    3 t^2 - 2 t^3 and whose second vanishes at both ends. The compiled callback has the same formula (:func:`
    replay.engine.corner_helpers.ramp`).
    """
    x = np.asarray(x, dtype=float)
    if width <= 0:
        return np.maximum(x, 0.0)
    t = np.clip((x + 0.5 * width) / width, 0.0, 1.0)
    return np.where(x >= 0.5 * width, x, width * t * t * t * (1.0 - 0.5 * t))


def smooth_step(x, width):
    """0 below -width / 2, 1 above width / 2, between them the C2 quintic 6 t^5 - 15 t^4 + 10 t^3 of
    t = (x + width / 2) / width (a step at 0 for width <= 0). The compiled callback has the same formula
    (:func:`replay.engine.corner_helpers.step`)."""
    x = np.asarray(x, dtype=float)
    if width <= 0:
        return (x > 0).astype(float)
    t = np.clip((x + 0.5 * width) / width, 0.0, 1.0)
    return t * t * t * (10.0 + t * (6.0 * t - 15.0))


@dataclasses.dataclass(frozen=True)
class CoilSpring:
    """Coil spring on its perch, with bump and rebound stops, between body and wheel.

    F(s) = MR R(P + F_c(MR s)) + R(F_bump(s)) - R(-F_rebound(s))  [N at the wheel]

    with F_c the coil's force change vs coil compression (its table), P the preload that carries the
    static corner load (P = W_s / MR, so the car sits at design ride height), a coil that can go
    loose in droop but never pulls, and stops acting on wheel travel. R is max(., 0) with its corner
    rounded (:func:`smooth_ramp`) over :data:`ONSET_WIDTH_M` of wheel travel at each element's rate
    where it comes in: the coil's at design, the stops' at their first (bump) and last (rebound) points.
    """

    coil: Table
    motion_ratio: float
    preload_n: float
    bump_stop: Table
    rebound_stop: Table

    @property
    def onset_widths_n(self) -> tuple[float, float, float]:
        """Force widths of the rounded onsets: coil (at the coil), bump stop, rebound stop, N."""
        return (
            ONSET_WIDTH_M * self.motion_ratio * abs(float(self.coil.derivative(0.0))),
            ONSET_WIDTH_M * abs(float(self.bump_stop.dydx[0])),
            ONSET_WIDTH_M * abs(float(self.rebound_stop.dydx[-1])),
        )

    def force_n(self, travel_m, velocity_mps=None):
        coil_width, bump_width, rebound_width = self.onset_widths_n
        coil_n = smooth_ramp(self.preload_n + self.coil(self.motion_ratio * travel_m), coil_width)
        stops_n = smooth_ramp(self.bump_stop(travel_m), bump_width) - smooth_ramp(
            -self.rebound_stop(travel_m), rebound_width
        )
        return self.motion_ratio * coil_n + stops_n


@dataclasses.dataclass(frozen=True)
class Damper:
    """F(v) = MR F_d(MR v) [N at the wheel], v the wheel travel rate, > 0 in bump; F_d from the table."""

    curve: Table
    motion_ratio: float

    def force_n(self, travel_m, velocity_mps):
        return self.motion_ratio * self.curve(self.motion_ratio * velocity_mps)


@dataclasses.dataclass(frozen=True)
class AntiRollBar:
    """F_left = k (s_left - s_right) + P = -F_right [N at the wheel]; ``travel_m`` is s_left - s_right.

    P, the preload, is what the bar pushes with at level travel: > 0 loads the left wheel and unloads the right.
    """

    wheel_rate_n_per_m: float
    preload_n: float = 0.0

    def force_n(self, travel_m, velocity_mps=None):
        return self.wheel_rate_n_per_m * travel_m + self.preload_n


@dataclasses.dataclass(frozen=True)
class Tyre:
    """Hunt-Crossley contact: N = k_t R(delta) R(1 + c_t delta' / N_static) [N], total vertical load.

    delta = N_static / k_t + d is the total deflection (d = road - wheel displacement from design, the
    argument ``deflection_m``), so without the ramps N = k_t delta + c_t (delta / delta_0) delta' with
    delta_0 = N_static / k_t: damping that fades with the deflection (Hunt & Crossley 1975). About the
    static deflection it is exactly N_static + k_t d + c_t d' to first order, today's linear tyre.
    R is max(., 0) rounded by :func:`smooth_ramp`: over :data:`ONSET_WIDTH_M` of deflection at
    touchdown, over :data:`SEPARATION_WIDTH` of the damping factor. The load is continuous (C2) and is
    zero only when the tyre is off the road (delta <= -ONSET_WIDTH_M / 2), or when the wheel rises faster
    than the tread can follow, d' <= -(1 + SEPARATION_WIDTH / 2) N_static / c_t (0.7-1 m/s on the
    baseline: a wheel thrown off a kerb). Choice and sources: docs/tyre_contact.md.

    With ``linear`` it is the paper's tyre instead: N = S(delta) N_static R((k_t R(delta) + c_t d') / N_static),
    S the C2 step of :func:`smooth_step` over the same onset (nothing, damping included, off the road), the outer
    R over :data:`SEPARATION_WIDTH` of the static load (it never pulls). Wherever it carries more than a
    twentieth of its static load it is exactly N_static + k_t d + c_t d', the paper's eq. 1-2 and Table 1.
    """

    stiffness_n_per_m: float
    damping_ns_per_m: float
    static_load_n: float
    linear: bool = False

    def force_n(self, deflection_m, deflection_rate_mps):
        k, c, static = self.stiffness_n_per_m, self.damping_ns_per_m, self.static_load_n
        total = static / k + np.asarray(deflection_m)
        rate = np.asarray(deflection_rate_mps)
        elastic = smooth_ramp(total, ONSET_WIDTH_M)
        if self.linear:
            return (
                smooth_step(total, ONSET_WIDTH_M)
                * static
                * smooth_ramp((k * elastic + c * rate) / static, SEPARATION_WIDTH)
            )
        return k * elastic * smooth_ramp(1.0 + c / static * rate, SEPARATION_WIDTH)


@dataclasses.dataclass(frozen=True)
class SkidPlank:
    """The skid under the floor meeting the road at one of the floor's reference points: Hunt-Crossley as the tyre's,
    carrying nothing while the floor clears the road.

    P = k R(delta) R(1 + lambda delta') [N], > 0 pushing the body up, with delta = -(floor height above the road):
    how far the skid is pressed into the road. R is :func:`smooth_ramp` over :data:`ONSET_WIDTH_M` of
    delta and :data:`SEPARATION_WIDTH` of the damping factor, so a strike comes in C2, pushes the car up as a
    real one is, and never pulls the floor down onto the road as it lifts. The stiffness is the floor's mount and
    the skid in series, not the asphalt's; lambda (s/m) makes the contact lose energy at a strike (a coefficient of
    restitution about 1 - 2 lambda v / 3 at impact speed v, Hunt & Crossley 1975). Choice: docs/physics.md section 13.
    """

    stiffness_n_per_m: float = 5.0e6
    hunt_crossley_s_per_m: float = 5.0
    strike_allowance_m: float = 0.005
    """The deepest a strike may press the skid into the road, m: its compliance and the floor's mounts take this
    much before the floor itself is damaged. A run beyond it is no setup an engineer can run (the constraints,
    :mod:`replay.fit.credibility`)."""

    def force_n(self, floor_height_m, floor_height_rate_mps):
        """The skid's push on the body, N, at the floor's height above the road and its rate."""
        delta = -np.asarray(floor_height_m)
        damping = smooth_ramp(1.0 - self.hunt_crossley_s_per_m * np.asarray(floor_height_rate_mps), SEPARATION_WIDTH)
        return self.stiffness_n_per_m * smooth_ramp(delta, ONSET_WIDTH_M) * damping


def corner_elements(
    corner: CornerSetup, static_spring_load_n: float, static_tyre_load_n: float
) -> tuple[CoilSpring, Damper, Tyre]:
    """One corner's coil spring (preloaded so that it carries its static load at design position), damper and tyre."""
    spring = CoilSpring(
        coil=corner.spring,
        motion_ratio=corner.spring_motion_ratio,
        preload_n=static_spring_load_n / corner.spring_motion_ratio,
        bump_stop=corner.bump_stop,
        rebound_stop=corner.rebound_stop,
    )
    damper = Damper(corner.damper, corner.damper_motion_ratio)
    tyre = Tyre(
        corner.tyre_stiffness_n_per_m,
        corner.tyre_damping_ns_per_m,
        static_tyre_load_n,
        linear=corner.tyre_model == "linear",
    )
    return spring, damper, tyre
