"""The IndyCar on the seven-post rig: its spec from the vehicle sheet, its rig, its aeroloaders and its response.

:class:`Rig` is a :class:`replay.engine.rig.PostRig` of cars built from ``mjcf/full_car/scene.xml`` and a
:class:`replay.full_car.car.Car` (the vehicle sheet), with :mod:`replay.full_car.kernel`'s block and kernel.
It adds the aeroloaders, which realise the body loads of a_x, a_y and speed, and turns the states
into one :class:`replay.engine.response.Response` per car (:func:`response_from_states`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np

from replay.conventions import AXLES, CORNERS
from replay.engine import blocks, callback
from replay.engine.platform import aero_balance_front, aero_ride_height_m, axle_downforce_n
from replay.engine.response import Response
from replay.engine.rig import PostRig, mid_step
from replay.engine.templates import mjcf_path
from replay.full_car import heave_inerter, kernel
from replay.full_car.car import Car
from replay.full_car.forces import CarForces, aeroloader_generalised_force, wheel_kinematics
from replay.full_car.setup import Aero, Setup
from replay.road.drive import Drive

RIG_XML = mjcf_path("full_car/scene.xml")
CAR_JOINTS = ("heave", "pitch", "roll", *(f"{c}_travel" for c in CORNERS))
AXLE_CORNERS = (CORNERS[:2], CORNERS[2:])
POST_JOINTS = tuple(f"{c}_post" for c in CORNERS)
SANE_LIMITS = np.array([0.5, 0.5, 0.5, 0.25, 0.25, 0.25, 0.25])
"""Largest magnitude of each car coordinate (CAR_JOINTS: m, rad, rad, m x 4) that is still a car on a rig: beyond
it the integration is taken to have diverged (the stops end travel near 0.06 m, the posts stroke 0.2 m)."""
SANE_UNITS = ("m", "rad", "rad", "m", "m", "m", "m")
PRODUCTION_STEP_S = float(mujoco.MjSpec.from_file(str(RIG_XML)).option.timestep)
"""The replay's, the sweeps' and the learning's step (mjcf/full_car/scene.xml's option): chosen from the accuracy budget
of bench/bench_convergence.py (tests/test_convergence.py asserts it)."""


def car_spec(setup: Setup, car: Car, *, visuals: bool = True) -> mujoco.MjSpec:
    """``car`` on its posts (``mjcf/full_car/scene.xml`` as the template), the chassis at the setup's COG height.

    Each post stands under its wheel with the car's stroke. ``visuals=False`` drops every geom and light: they
    are drawn only (no contacts, no mass: the bodies carry explicit inertials), and a headless sweep need not
    compute their poses.
    """
    spec = mujoco.MjSpec.from_file(str(RIG_XML))
    car.apply(spec)
    for corner, x_m, y_m in zip(CORNERS, car.corner_x_m, car.corner_y_m, strict=True):
        spec.body(f"{corner}_post").pos[:2] = [x_m, y_m]
        spec.actuator(f"{corner}_post").ctrlrange = [-car.post_stroke_m, car.post_stroke_m]
    spec.body("chassis").pos[2] = setup.cog_height_m
    add_heave_and_inerters(spec, setup)
    if not visuals:
        for element in [*spec.geoms, *spec.lights]:
            spec.delete(element)
    return spec


def add_heave_and_inerters(spec: mujoco.MjSpec, setup: Setup) -> None:
    """The setup's corner inerters and heave elements as MuJoCo's own elements (docs/physics.md section 4b).

    A corner inerter b (at MR) is its travel joint's armature b MR^2: the wheel slides along the body's z, so the
    joint's rate is the inerter's relative velocity. An axle's linear third spring and damper are a fixed tendon
    x = MR (s_l + s_r) / 2 on its travel joints, with stiffness k and damping c at the element and zero spring
    length: MuJoCo applies -J^T (k x + c x') to both travels (its heave stop is the kernel's). A heave inerter is
    no element of the model: the control callback adds its mass
    (:func:`replay.full_car.heave_inerter.heave_inerter_forces`). An axle without an element gets nothing, so the
    paper's car's model is what it was.
    """
    for i, corner in enumerate(CORNERS):
        axle = setup.axles[i // 2]
        if axle.inerter_kg > 0:
            spec.joint(f"{corner}_travel").armature = axle.inerter_wheel_kg
    for axle_name, axle, wheels in zip(AXLES, setup.axles, AXLE_CORNERS, strict=True):
        if axle.heave is None:
            continue
        heave = axle.heave
        tendon = spec.add_tendon(
            name=f"{axle_name}_heave",
            stiffness=[heave.spring_rate_n_per_m, 0.0, 0.0],  # linear term only
            damping=[heave.damping_ns_per_m, 0.0, 0.0],
        )
        tendon.springlength = [0.0, 0.0]  # the element is free at design position (not MuJoCo's default -1)
        for corner in wheels:
            tendon.wrap_joint(f"{corner}_travel", heave.motion_ratio / 2)


class Rig(PostRig):
    """IndyCars on the seven-post rig: ``Rig(setups, car=..., ...)``, ``setups[k]`` car k's :class:`Setup` and every
    car ``car``'s fixed data (its attribute ``car``; default :meth:`Car.default`); the other arguments are
    :class:`PostRig`'s, and the drawn-only geoms and lights :func:`car_spec`'s.

    ``aero_columns`` (n_cars, 3): the columns of :meth:`controls` that hold each car's aeroloader forces, front /
    rear left / rear right, in the userdata (:data:`replay.full_car.kernel.AEROLOADER_WORDS`): the compiled callback
    applies them at their sites."""

    XML = RIG_XML
    CAR_JOINTS = CAR_JOINTS
    POST_JOINTS = POST_JOINTS
    SANE_LIMITS = SANE_LIMITS
    SANE_UNITS = SANE_UNITS
    LAYOUT = kernel.CAR_BLOCK
    KIND = kernel.KIND
    USERDATA_WORDS_PER_CAR = kernel.AEROLOADER_WORDS
    compiled_callback = staticmethod(kernel.compiled_callback)

    def __init__(self, setups: Sequence[Setup], *, car: Car | None = None, **options):
        self.car = car or Car.default()
        super().__init__(setups, **options)
        first = self.model.nu + blocks.N_USERDATA + kernel.AEROLOADER_WORDS * np.arange(self.n_cars)
        self.aero_columns = first[:, None] + np.arange(kernel.AEROLOADER_WORDS)

    def spec(self, setup: Setup, *, visuals: bool) -> mujoco.MjSpec:
        return car_spec(setup, self.car, visuals=visuals)

    def car_forces(self, prefix: str, setup: Setup) -> CarForces:
        return CarForces.build(self.car, setup)

    @property
    def travel_qadr(self) -> np.ndarray:
        """(n_cars, 4) addresses of each car's suspension travels, fl, fr, rl, rr."""
        first = self.CAR_JOINTS.index("fl_travel")
        return self.qadr[:, first : first + len(CORNERS)]

    def travel_m(self, qpos: np.ndarray, car: int = 0) -> np.ndarray:
        """(n_steps, 4) suspension travels of car ``car``, m, > 0 in bump, from the states of :meth:`run`."""
        return qpos[:, self.travel_qadr[car]]

    def python_callback(self):
        """:meth:`PostRig.python_callback` plus each car's aeroloaders, as the compiled kernel applies them."""
        shared = super().python_callback()
        cars = list(zip(self.forces, self.car_qadr, self.aero_columns - self.model.nu, strict=True))

        def passive(model, data):
            shared(model, data)
            for forces, dofs, aero_at in cars:
                pitch_rad, roll_rad = data.qpos[dofs[1]], data.qpos[dofs[2]]
                aero_n = data.userdata[aero_at]
                data.qfrc_passive[dofs[:3]] += aeroloader_generalised_force(forces.car, pitch_rad, roll_rad, aero_n)

        return passive

    def python_control(self):
        """The plain-Python reference of the control callback: ``mjcb_control(m, d)`` adding each car's heave-inerter
        forces, from the mass matrix itself: the car's acceleration a solves (M + C B C^T) a = f, f the forces summed
        so far, and the inerters push with -C B C^T a (what
        :func:`replay.full_car.heave_inerter.heave_inerter_forces` gets by Woodbury's identity)."""
        cars = []
        for dofs, setup in zip(self.car_qadr, self.setups, strict=True):
            columns = np.zeros((len(CAR_JOINTS), 2))  # c_j = MR_j / 2 on the axle's travels
            inerters_kg = np.zeros(2)
            for j, axle in enumerate(setup.axles):
                if axle.heave is not None:
                    columns[3 + 2 * j : 5 + 2 * j, j] = axle.heave.motion_ratio / 2
                    inerters_kg[j] = axle.heave.inerter_kg
            if inerters_kg.any():
                cars.append((dofs, columns @ np.diag(inerters_kg) @ columns.T))

        def control(model, data):
            if not cars:
                return
            mass = np.zeros((model.nv, model.nv))
            mujoco.mj_fullM(model, data, mass)
            force = data.qfrc_passive - data.qfrc_bias + data.qfrc_applied
            for dofs, added_mass in cars:
                acceleration = np.linalg.solve(mass[np.ix_(dofs, dofs)] + added_mass, force[dofs])
                data.qfrc_passive[dofs] -= added_mass @ acceleration

        return control

    def callbacks(self, *, compiled: bool = True):
        """:meth:`PostRig.callbacks`, with the heave inerters' control callback."""
        if compiled:
            return self.compiled_callback()[0], heave_inerter.compiled_control()[0]
        return self.python_callback(), self.python_control()

    def block(self, forces: CarForces, qadr: np.ndarray, hold_force: np.ndarray) -> np.ndarray:
        return kernel.pack_car(
            forces, qadr, self.servo, tyre_on_road_input=self.tyre_on_road_input, hold_force=hold_force
        )

    def aeroloader_forces_n(self, drive: Drive) -> np.ndarray:
        """(n_steps, n_cars, 3) aeroloader forces, N, front / rear left / rear right, > 0 pulling up.

        They realise the body loads a rig's aeroloaders apply from a_x, a_y and speed:
        heave -D (downforce), pitch -m_s a_x (h - b) + aero, roll m_s a_y (h - q_b,design), plus the
        drive's ``body_load_correction`` (drive-file iteration). The downforce here is a constant Cl A's
        (:class:`replay.full_car.setup.Aero`): an aero map's depends on the car's own ride heights, so the callback
        applies it at every step (:meth:`replay.full_car.forces.CarForces.aero_map_force`).
        """
        out = np.empty((drive.time_s.size, self.n_cars, 3))
        correction = drive.body_load_correction
        for k, forces in enumerate(self.forces):
            car, setup = forces.car, forces.setup
            constant = isinstance(setup.aero, Aero)
            downforce = setup.aero.downforce_n(drive.speed_mps) if constant else np.zeros_like(drive.speed_mps)
            front_share = setup.aero.front_share if constant else 0.0
            heave_n = -downforce + correction[:, 0]
            pitch_nm = (
                -car.sprung_mass_kg * drive.ax_mps2 * (setup.cog_height_m - setup.pitch_centre_height_m)
                + (car.a1_m * front_share - car.a2_m * (1 - front_share)) * downforce
                + correction[:, 1]
            )
            roll_nm = (
                car.sprung_mass_kg * drive.ay_mps2 * (setup.cog_height_m - forces.design_roll_axis_height_m)
                + correction[:, 2]
            )
            # a force F at x pitches the body by -x F: the front site is at a1, the rear pair at -a2
            front = (car.a2_m * heave_n - pitch_nm) / car.wheelbase_m
            rear_pair = (car.a1_m * heave_n + pitch_nm) / car.wheelbase_m
            out[:, k, 0] = front
            out[:, k, 1] = rear_pair / 2 + roll_nm / car.track_m[1]
            out[:, k, 2] = rear_pair / 2 - roll_nm / car.track_m[1]
        return out

    def controls(self, drive: Drive) -> np.ndarray:
        """:meth:`PostRig.controls` plus the aeroloaders' forces at their mid-step values (in the userdata)."""
        control = super().controls(drive)
        mid = dataclasses.replace(
            drive,
            ax_mps2=mid_step(drive.ax_mps2),
            ay_mps2=mid_step(drive.ay_mps2),
            speed_mps=mid_step(drive.speed_mps),
        )
        aero = self.aeroloader_forces_n(mid)
        for k in range(self.n_cars):
            control[:, self.aero_columns[k]] = aero[:, k]
        return control

    def response(self, drive: Drive, qpos: np.ndarray, qvel: np.ndarray, car: int) -> Response:
        """Car ``car``'s :class:`Response` from the states of :meth:`run`."""
        q = qpos[:, self.car_qadr[car]]
        v = qvel[:, self.car_qadr[car]]
        if self.tyre_on_road_input:  # the road and its rate as the callback had them at each step's start
            post, post_rate = drive.road_m, callback.road_over_steps(drive.road_m, self.timestep_s)[0]
        else:
            post, post_rate = qpos[:, self.post_qadr[car]], qvel[:, self.post_qadr[car]]
        return response_from_states(self.forces[car], drive, q, v, post, post_rate)


def response_from_states(forces: CarForces, drive: Drive, q, v, post_m, post_rate_mps) -> Response:
    """Every response channel of one car from its coordinates (n, 7), velocities and post motion (n, 4)."""
    car = forces.car
    height, jac = wheel_kinematics(q, car)
    height_rate = np.einsum("...ij,...j->...i", jac, v)
    # the tyre loads of CarForces.generalised_force, from the same kinematics (computed once here)
    tyre_load = np.stack(
        [
            t.force_n(post_m[:, i] - height[:, i], post_rate_mps[:, i] - height_rate[:, i])
            for i, t in enumerate(forces.tyres)
        ],
        axis=-1,
    )
    travel = q[:, 3:7]
    lateral = np.column_stack([(tyre_load[:, 1] - tyre_load[:, 0]) / 2, (tyre_load[:, 3] - tyre_load[:, 2]) / 2])
    static = car.static_tyre_load_n
    axle_load = np.column_stack([tyre_load[:, :2].sum(axis=1), tyre_load[:, 2:].sum(axis=1)])
    static_axle = np.array([static[:2].sum(), static[2:].sum()])
    longitudinal = ((axle_load[:, 1] - static_axle[1]) - (axle_load[:, 0] - static_axle[0])) / 2
    lateral_steady, longitudinal_steady = forces.steady_state_transfer_n(
        drive.ax_mps2, drive.ay_mps2, forces.roll_centre_height_m(travel)
    )
    damper_mr = np.array([d.motion_ratio for d in forces.dampers])
    ride_height = aero_ride_height_m(q[:, :3], post_m, car, forces.setup)
    return Response(
        time_s=drive.time_s,
        heave_m=q[:, 0],
        pitch_rad=q[:, 1],
        roll_rad=q[:, 2],
        road_m=drive.road_m,
        post_m=post_m,
        wheel_m=height,
        travel_m=travel,
        damper_velocity_mps=v[:, 3:7] * damper_mr,
        tyre_load_n=tyre_load,
        lateral_transfer_n=lateral,
        longitudinal_transfer_n=longitudinal,
        lateral_transfer_steady_n=lateral_steady,
        longitudinal_transfer_steady_n=longitudinal_steady,
        ax_mps2=drive.ax_mps2,
        ay_mps2=drive.ay_mps2,
        speed_mps=drive.speed_mps,
        ride_height_m=ride_height,
        downforce_n=axle_downforce_n(forces.setup.aero, drive.speed_mps, ride_height),
        aero_balance_front=aero_balance_front(forces.setup.aero, ride_height),
        static_tyre_load_n=static,
        skid_load_n=forces.skid_load_n(q, v, post_m, post_rate_mps),
        stop_travel_m=forces.stop_travel_m(travel),
        strike_allowance_m=forces.plank.strike_allowance_m,
    )
