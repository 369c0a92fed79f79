"""The IndyCar's generalised forces from its force elements, in plain numpy: the reference its kernel must match.

:class:`CarForces` gathers one car's springs, dampers, anti-roll bars and tyres (the elements of
:mod:`replay.engine.forces`) with its roll-centre tables and load transfer, and turns coordinates into
generalised forces; the compiled kernel (:mod:`replay.full_car.kernel`) evaluates the same formulas
and is checked against this module. All functions take arrays with any leading shape (time, cars)
and corners last.

Generalised coordinates of one car, in the MJCF's order: heave z (m), pitch theta (rad, > 0 nose
down), roll phi (rad, > 0 left up), travels s_fl..s_rr (docs/physics.md section 2).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from replay.engine.forces import (
    ONSET_WIDTH_M,
    AntiRollBar,
    CoilSpring,
    Damper,
    SkidPlank,
    Tyre,
    corner_elements,
    smooth_ramp,
)
from replay.engine.platform import aero_ride_height_m, axle_road_m
from replay.full_car.car import Car
from replay.full_car.setup import AeroMap, HeaveSetup, Setup
from replay.sheets.tables import Table

N_CAR_DOF = 7


def with_perch_offset(spring: CoilSpring, offset_m: float) -> CoilSpring:
    """``spring`` with its coil compressed ``offset_m`` more at design position (its perch wound down).

    The coil force is R(P + F_c(MR s + offset)): the same coil table moved, F_c'(x) = F_c(x + offset) - F_c(offset),
    and F_c(offset) added to the preload, so the compiled callback's spring needs nothing new. PCHIP is
    unchanged by moving its points, so the moved table is the same curve.
    """
    if offset_m == 0.0:
        return spring
    coil = spring.coil
    at_offset_n = float(coil(offset_m))
    moved = Table(coil.name, coil.x - offset_m, coil.y - at_offset_n, coil.extrapolate)
    return dataclasses.replace(spring, coil=moved, preload_n=spring.preload_n + at_offset_n)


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


def aeroloader_generalised_force(car: Car, pitch_rad, roll_rad, forces_n: np.ndarray) -> np.ndarray:
    """Generalised forces (heave N, pitch N m, roll N m) of the three aeroloaders' ``forces_n`` (3, ...) (front,
    rear left, rear right; N along the body's z, > 0 up) at their sites in the COG plane (:meth:`Car.apply`).

    A force F along the body's z at (x, y) in the chassis frame does F cos(theta) cos(phi) on heave, -x F cos(phi)
    on pitch and y F on roll (pitch turns about the world's y, roll about the pitched x): what MuJoCo's site
    transmissions give, without their cost, which grows with the model's size.
    """
    x_m = np.array([car.a1_m, -car.a2_m, -car.a2_m])
    y_m = np.array([0.0, car.track_m[1] / 2, -car.track_m[1] / 2])
    cos_pitch, cos_roll = np.cos(pitch_rad), np.cos(roll_rad)
    return np.array([np.sum(forces_n, axis=0) * cos_pitch * cos_roll, -(x_m @ forces_n) * cos_roll, y_m @ forces_n])


@dataclasses.dataclass(frozen=True)
class HeaveElement:
    """An axle's third element on its mean travel (docs/physics.md section 4b): compression x = MR (s_l + s_r) / 2.

    F(x, x') = k x + c x' + R(F_stop(x))  [N at the element, > 0 pushing the body up]

    and each wheel of the axle gets MR F / 2. The linear spring and damper are MuJoCo's own, the stiffness and
    damping of a fixed tendon on the two travel joints (:func:`replay.full_car.rig.add_heave_and_inerters`), so
    :meth:`CarForces.generalised_force` and the kernel add the stop only (:meth:`stop_force_n`). R is the rounded
    onset of :class:`replay.engine.forces.CoilSpring`'s stops, over :data:`ONSET_WIDTH_M` of compression.
    """

    setup: HeaveSetup

    def compression_m(self, travel_left_m, travel_right_m):
        return self.setup.motion_ratio * (np.asarray(travel_left_m) + np.asarray(travel_right_m)) / 2

    @property
    def stop_onset_width_n(self) -> float:
        stop = self.setup.bump_stop
        return 0.0 if stop is None else ONSET_WIDTH_M * abs(float(stop.dydx[0]))

    def stop_force_n(self, compression_m):
        """The packer / heave bump stop's force at the element, N (0 without one)."""
        stop = self.setup.bump_stop
        if stop is None:
            return np.zeros_like(np.asarray(compression_m, dtype=float))
        return smooth_ramp(stop(compression_m), self.stop_onset_width_n)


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
    heave: tuple[HeaveElement | None, HeaveElement | None] = (None, None)
    plank: SkidPlank = SkidPlank()
    """The skid under the floor, at both of its reference points."""

    @classmethod
    def build(cls, car: Car, setup: Setup) -> CarForces:
        setup.check_feasible(car)
        elements = [
            corner_elements(setup.corner(i), car.static_spring_load_n[i], car.static_tyre_load_n[i]) for i in range(4)
        ]
        springs, dampers, tyres = zip(*elements, strict=True)
        springs = tuple(map(with_perch_offset, springs, setup.spring_perch_offset_m))
        arbs = tuple(
            AntiRollBar(a.arb_wheel_rate_n_per_m(t), a.arb_preload_n)
            for a, t in zip(setup.axles, car.track_m, strict=True)
        )
        heave = tuple(None if a.heave is None else HeaveElement(a.heave) for a in setup.axles)
        return cls(car, setup, springs, dampers, arbs, tyres, heave)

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

    def stop_travel_m(self, travel_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """How far each corner runs into its bump stop, (..., 4), and each axle's heave element into its packer,
        (..., 2), m beyond first contact (0 short of it, and for an axle without a packer)."""
        gap = np.array([spring.bump_stop.x[0] for spring in self.springs])
        bump = np.maximum(travel_m - gap, 0.0)
        packer = np.zeros((*np.shape(travel_m)[:-1], 2))
        for axle, element in enumerate(self.heave):
            if element is not None and element.setup.bump_stop is not None:
                compression = element.compression_m(travel_m[..., 2 * axle], travel_m[..., 2 * axle + 1])
                packer[..., axle] = np.maximum(compression - element.setup.bump_stop.x[0], 0.0)
        return bump, packer

    def heave_stop_force_n(self, travel_m: np.ndarray) -> np.ndarray:
        """(..., 4) each wheel's share MR F_stop / 2 of its axle's heave stop, > 0 pushing the body up."""
        force = np.zeros(travel_m.shape)
        for axle, element in enumerate(self.heave):
            if element is not None:
                left, right = 2 * axle, 2 * axle + 1
                share = (
                    element.setup.motion_ratio
                    / 2
                    * element.stop_force_n(element.compression_m(travel_m[..., left], travel_m[..., right]))
                )
                force[..., left] += share
                force[..., right] += share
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

    def generalised_force(self, q, v, road_m, road_rate_mps, ax_mps2, ay_mps2, *, speed_mps=0.0):
        """Generalised forces on the 7 car coordinates, and the tyre loads.

        Args:
            q, v: (..., 7) car coordinates and velocities.
            road_m, road_rate_mps: (..., 4) what each tyre stands on (the post), and its rate.
            ax_mps2, ay_mps2: (...,) body accelerations.
            speed_mps: (...,) forward speed: an aero map's downforce (:meth:`aero_map_force`).
        Returns:
            qfrc (..., 7) and tyre_load_n (..., 4).
        """
        travel, travel_rate = q[..., 3:7], v[..., 3:7]
        qfrc = np.zeros(np.broadcast_shapes(q.shape, v.shape))
        qfrc[..., 3:7] = -self.suspension_force_n(travel, travel_rate) - self.heave_stop_force_n(travel)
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
        qfrc[..., :3] += self.floor_contact_force(q, v, road_m, road_rate_mps)
        if isinstance(self.setup.aero, AeroMap):
            qfrc[..., :3] += self.aero_map_force(q, road_m, speed_mps)
        return qfrc, tyre_load

    def floor_contact_force(self, q, v, road_m, road_rate_mps) -> np.ndarray:
        """(..., 3) heave, pitch, roll forces of the skid where the floor meets the road (:class:`SkidPlank`).

        Each reference point's push P_k acts along the road's normal through the Jacobian of its floor height
        (virtual work): heave P_k, pitch P_k (-x_k cos(theta) + b_k sin(theta) cos(phi)), roll P_k b_k cos(theta)
        sin(phi), b_k the floor's depth under the COG (docs/physics.md section 13).
        """
        push, j_pitch, j_roll = self._skid(q, v, road_m, road_rate_mps)
        return np.stack([push.sum(axis=-1), (push * j_pitch).sum(axis=-1), (push * j_roll).sum(axis=-1)], axis=-1)

    def skid_load_n(self, q, v, road_m, road_rate_mps) -> np.ndarray:
        """(..., 2) the skid's push on the body at the floor's front and rear reference points, N (0 clear of the
        road)."""
        return self._skid(q, v, road_m, road_rate_mps)[0]

    def _skid(self, q, v, road_m, road_rate_mps) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(..., 2) each: the skid's push at the floor's reference points, and their heights per pitch and per roll
        angle, m/rad (the Jacobian its push acts through)."""
        theta, phi = q[..., 1:2], q[..., 2:3]
        x, below = self.car.aero_reference_x_m, self.setup.floor_below_cog_m(self.car)
        j_pitch = -x * np.cos(theta) + below * np.sin(theta) * np.cos(phi)
        j_roll = below * np.cos(theta) * np.sin(phi)
        height = aero_ride_height_m(q[..., :3], road_m, self.car, self.setup)
        rate = v[..., 0:1] + j_pitch * v[..., 1:2] + j_roll * v[..., 2:3] - axle_road_m(road_rate_mps)
        return self.plank.force_n(height, rate), j_pitch, j_roll

    def aero_map_force(self, q, road_m, speed_mps) -> np.ndarray:
        """(..., 3) heave, pitch, roll forces of the aero map's downforce at the car's own ride heights.

        Each axle's downforce D_k pushes down along the body's z through the aero reference point x_k (the line the
        aeroloaders push along): heave -D_k cos(theta) cos(phi), pitch D_k x_k cos(phi), roll 0 (docs/physics.md,
        the aero map).
        """
        car = self.car
        ride_height = aero_ride_height_m(q[..., :3], road_m, car, self.setup)
        downforce = self.setup.aero.axle_downforce_n(speed_mps, ride_height)
        theta, phi = q[..., 1], q[..., 2]
        out = np.zeros((*np.shape(q)[:-1], 3))
        out[..., 0] = -downforce.sum(axis=-1) * np.cos(theta) * np.cos(phi)
        out[..., 1] = downforce @ car.aero_reference_x_m * np.cos(phi)
        return out

    def roll_centre_migration_moment_nm(self, ay_mps2, roll_centre_m: np.ndarray):
        """Roll moment the aeroloaders leave out: -m_s a_y (q_b - q_b,design), (...,), N m.

        The aeroloaders apply m_s a_y (h - q_b,design) from the design roll-centre heights (what a
        rig's hydraulics can do from measured a_y); the callback adds the change as the roll centres
        move with ride height, so the body feels m_s a_y (h - q_b) in total.
        """
        design = self.design_roll_axis_height_m
        return -self.car.sprung_mass_kg * np.asarray(ay_mps2) * (self.roll_axis_height_m(roll_centre_m) - design)
