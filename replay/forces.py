"""Force elements of the suspension and tyres, and the car's generalised forces from them (plain numpy).

This is the readable reference of every force the rig applies through its callback; the compiled
callback (:mod:`replay.callback`) evaluates the same formulas and is checked against this module.
All functions take arrays with any leading shape (time, cars) and corners last.

Signs (docs/physics.md section 2): travel s > 0 in bump; a suspension force > 0 pushes the body up and the
wheel down; tyre deflection > 0 compresses the tyre. Generalised coordinates of one car, in the MJCF's
order: heave z (m), pitch theta (rad, > 0 nose down), roll phi (rad, > 0 left up), travels s_fl..s_rr.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from replay.car import Car
from replay.setup import CornerSetup, Setup
from replay.tables import Table

N_CAR_DOF = 7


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
    replay.callback._ramp`).
    """
    x = np.asarray(x, dtype=float)
    if width <= 0:
        return np.maximum(x, 0.0)
    t = np.clip((x + 0.5 * width) / width, 0.0, 1.0)
    return np.where(x >= 0.5 * width, x, width * t * t * t * (1.0 - 0.5 * t))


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
    """F_left = k (s_left - s_right) = -F_right [N at the wheel]; ``travel_m`` is s_left - s_right."""

    wheel_rate_n_per_m: float

    def force_n(self, travel_m, velocity_mps=None):
        return self.wheel_rate_n_per_m * travel_m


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
    """

    stiffness_n_per_m: float
    damping_ns_per_m: float
    static_load_n: float

    def force_n(self, deflection_m, deflection_rate_mps):
        k, c, static = self.stiffness_n_per_m, self.damping_ns_per_m, self.static_load_n
        elastic = smooth_ramp(static / k + np.asarray(deflection_m), ONSET_WIDTH_M)
        damping_factor = smooth_ramp(1.0 + c / static * np.asarray(deflection_rate_mps), SEPARATION_WIDTH)
        return k * elastic * damping_factor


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
    return spring, damper, Tyre(corner.tyre_stiffness_n_per_m, corner.tyre_damping_ns_per_m, static_tyre_load_n)


def wheel_kinematics(q: np.ndarray, car: Car) -> tuple[np.ndarray, np.ndarray]:
    """Vertical wheel displacement from design, and its Jacobian, exact in the body angles.

    Each wheel mass sits at (x_i, y_i, s_i) in the body frame, the body rotated by pitch about y,
    then roll about the pitched x (the MJCF's joint order). Its height above design:
    y_i = z - x_i sin(theta) + cos(theta) (y_i sin(phi) + s_i cos(phi)).

    Args:
        q: (..., 7) car coordinates.
    Returns:
        height_m (..., 4) and jacobian (..., 4, 7): d height_i / d q.
    """
    z, theta, phi, s = q[..., 0:1], q[..., 1:2], q[..., 2:3], q[..., 3:7]
    x, y = car.corner_x_m, car.corner_y_m
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    lateral = y * sp + s * cp
    height = z - x * st + ct * lateral
    jac = np.zeros((*q.shape[:-1], 4, N_CAR_DOF))
    jac[..., 0] = 1.0
    jac[..., 1] = -x * ct - st * lateral
    jac[..., 2] = ct * (y * cp - s * sp)
    jac[..., 3:7] = (ct * cp)[..., None] * np.eye(4)
    return height, jac


@dataclasses.dataclass(frozen=True)
class CarForces:
    """Every force element of one car with one setup, and the generalised forces they produce.

    Build with :meth:`build`. ``springs``, ``dampers``, ``tyres`` are per corner; ``arbs`` and the
    roll-centre tables per axle.
    """

    car: Car
    setup: Setup
    springs: tuple[CoilSpring, ...]
    dampers: tuple[Damper, ...]
    arbs: tuple[AntiRollBar, AntiRollBar]
    tyres: tuple[Tyre, ...]

    @classmethod
    def build(cls, car: Car, setup: Setup) -> CarForces:
        setup.check_feasible(car)
        elements = [
            corner_elements(setup.axles[i // 2], car.static_spring_load_n[i], car.static_tyre_load_n[i])
            for i in range(4)
        ]
        springs, dampers, tyres = zip(*elements, strict=True)
        arbs = tuple(AntiRollBar(a.arb_wheel_rate_n_per_m(t)) for a, t in zip(setup.axles, car.track_m, strict=True))
        return cls(car, setup, springs, dampers, arbs, tyres)

    def suspension_force_n(self, travel_m: np.ndarray, travel_rate_mps: np.ndarray) -> np.ndarray:
        """(..., 4) force of spring + stops + damper + ARB at each corner, > 0 pushing the body up."""
        force = np.stack(
            [
                self.springs[i].force_n(travel_m[..., i]) + self.dampers[i].force_n(None, travel_rate_mps[..., i])
                for i in range(4)
            ],
            axis=-1,
        )
        for axle, arb in enumerate(self.arbs):
            left, right = 2 * axle, 2 * axle + 1
            f_left = arb.force_n(travel_m[..., left] - travel_m[..., right])
            force[..., left] += f_left
            force[..., right] -= f_left
        return force

    def roll_centre_height_m(self, travel_m: np.ndarray) -> np.ndarray:
        """(..., 2) roll-centre height of each axle at its ride-height change -(s_left + s_right) / 2."""
        return np.stack(
            [
                axle.roll_centre(-(travel_m[..., 2 * j] + travel_m[..., 2 * j + 1]) / 2)
                for j, axle in enumerate(self.setup.axles)
            ],
            axis=-1,
        )

    def roll_axis_height_m(self, roll_centre_m: np.ndarray) -> np.ndarray:
        """(...,) q_b = q_1 + (q_2 - q_1) a_1 / l: the roll axis under the COG."""
        return (
            roll_centre_m[..., 0]
            + (roll_centre_m[..., 1] - roll_centre_m[..., 0]) * self.car.a1_m / self.car.wheelbase_m
        )

    @property
    def design_roll_axis_height_m(self) -> float:
        """q_b at design ride height."""
        return float(self.roll_axis_height_m(np.array([axle.roll_centre(0.0) for axle in self.setup.axles])))

    def link_and_unsprung_transfer_n(self, ax_mps2, ay_mps2, roll_centre_m: np.ndarray):
        """Load transfer that bypasses the springs (docs/physics.md section 5): it rolls and pitches nothing.

        Lateral, axle j: (a_y / t_j) (m_s,j q_j + m_u,j r_j), (..., 2), onto the right wheels when a_y > 0.
        Longitudinal: a_x (m_s b + sum_j m_u,j r_j) / l, (...,), onto the rear axle when a_x > 0.
        """
        car = self.car
        ay = np.asarray(ay_mps2)[..., None]
        lateral = ay * (car.axle_sprung_mass_kg * roll_centre_m + car.axle_unsprung_mass_kg * car.unsprung_cog_height_m)
        unsprung_moment = car.axle_unsprung_mass_kg @ car.unsprung_cog_height_m
        longitudinal = np.asarray(ax_mps2) * (car.sprung_mass_kg * self.setup.pitch_centre_height_m + unsprung_moment)
        return lateral / car.track_m, longitudinal / car.wheelbase_m

    def wheel_load_transfer_n(self, ax_mps2, ay_mps2, roll_centre_m: np.ndarray) -> np.ndarray:
        """(..., 4) the link and unsprung transfer on each tyre, > 0 pressing it down."""
        lateral, longitudinal = self.link_and_unsprung_transfer_n(ax_mps2, ay_mps2, roll_centre_m)
        right_minus_left = np.array([-1.0, 1.0, -1.0, 1.0])
        rear_minus_front = np.array([-0.5, -0.5, 0.5, 0.5])
        return (
            np.repeat(lateral, 2, axis=-1) * right_minus_left + np.asarray(longitudinal)[..., None] * rear_minus_front
        )

    def steady_state_transfer_n(self, ax_mps2, ay_mps2, roll_centre_m: np.ndarray):
        """Steady-state load transfer (docs/physics.md section 5): lateral per axle (..., 2) and longitudinal (...,), N.

        dW_j = (a_y / t_j) [m_s (h - q_b) k_phi,j / (k_phi,1 + k_phi,2) + m_s,j q_j + m_u,j r_j];
        dW_long = a_x (m_s h + sum_j m_u,j r_j) / l (the textbook m a_x h / l, with each unsprung mass
        at its own COG height rather than at h). The textbook split of the elastic part assumes rigid
        tyres: with real ones the body rolls on them too, and the axle whose tyres carry more link
        transfer deflects more, which moves a few per cent of the elastic part between the axles.
        """
        car, setup = self.car, self.setup
        lateral, longitudinal = self.link_and_unsprung_transfer_n(ax_mps2, ay_mps2, roll_centre_m)
        k_phi = np.array([axle.roll_stiffness_nm_per_rad for axle in setup.axles])
        q_b = self.roll_axis_height_m(roll_centre_m)
        elastic_moment = car.sprung_mass_kg * np.asarray(ay_mps2) * (setup.cog_height_m - q_b)
        lateral = lateral + elastic_moment[..., None] * (k_phi / k_phi.sum()) / car.track_m
        pitch_moment = car.sprung_mass_kg * np.asarray(ax_mps2) * (setup.cog_height_m - setup.pitch_centre_height_m)
        return lateral, longitudinal + pitch_moment / car.wheelbase_m

    def generalised_force(self, q, v, road_m, road_rate_mps, ax_mps2, ay_mps2):
        """Generalised forces on the 7 car coordinates, and the tyre loads.

        Args:
            q, v: (..., 7) car coordinates and velocities.
            road_m, road_rate_mps: (..., 4) what each tyre stands on (the post), and its rate.
            ax_mps2, ay_mps2: (...,) body accelerations.
        Returns:
            qfrc (..., 7) and tyre_load_n (..., 4).
        """
        travel, travel_rate = q[..., 3:7], v[..., 3:7]
        qfrc = np.zeros(np.broadcast_shapes(q.shape, v.shape))
        qfrc[..., 3:7] = -self.suspension_force_n(travel, travel_rate)
        height, jac = wheel_kinematics(q, self.car)
        height_rate = np.einsum("...ij,...j->...i", jac, v)
        tyre_load = np.stack(
            [
                self.tyres[i].force_n(road_m[..., i] - height[..., i], road_rate_mps[..., i] - height_rate[..., i])
                for i in range(4)
            ],
            axis=-1,
        )
        roll_centre = self.roll_centre_height_m(travel)
        wheel_force = tyre_load - self.wheel_load_transfer_n(ax_mps2, ay_mps2, roll_centre)
        qfrc += np.einsum("...ij,...i->...j", jac, wheel_force)
        qfrc[..., 2] += self.roll_centre_migration_moment_nm(ay_mps2, roll_centre)
        return qfrc, tyre_load

    def roll_centre_migration_moment_nm(self, ay_mps2, roll_centre_m: np.ndarray):
        """Roll moment the aeroloaders leave out: -m_s a_y (q_b - q_b,design), (...,), N m.

        The aeroloaders apply m_s a_y (h - q_b,design) from the design roll-centre heights (what a
        rig's hydraulics can do from measured a_y); the callback adds the change as the roll centres
        move with ride height, so the body feels m_s a_y (h - q_b) in total.
        """
        design = self.design_roll_axis_height_m
        return -self.car.sprung_mass_kg * np.asarray(ay_mps2) * (self.roll_axis_height_m(roll_centre_m) - design)
