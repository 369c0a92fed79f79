"""The rig: N cars with their setups on their posts in one MjModel, driven by one drive, stepped headless.

:class:`Rig` builds the model (``mjcf/rig.xml`` attached once per car, names prefixed ``car{k}/``),
packs every car's force elements into the model, turns a :class:`replay.drive.Drive` into post
commands, aeroloader forces and callback inputs, rolls it out with ``mujoco.rollout`` and turns the
states into one :class:`replay.response.Response` per car. The driver supplies inputs, the rig owns
stepping: a drive must be on the model's time step.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import mujoco
import numpy as np
from mujoco import rollout
from scipy import signal

from replay import callback
from replay.car import RIG_XML, Car
from replay.drive import CORNERS, Drive, DriveError
from replay.forces import CarForces, wheel_kinematics
from replay.response import Response
from replay.setup import Setup

CAR_JOINTS = ("heave", "pitch", "roll", *(f"{c}_travel" for c in CORNERS))
POST_JOINTS = tuple(f"{c}_post" for c in CORNERS)
AEROLOADERS = ("aero_front", "aero_rear_left", "aero_rear_right")
RIG_BANDWIDTH_HZ = 50.0
"""Road content the posts are asked to reproduce: wheel hop (16-20 Hz) with room to spare."""
CHUNK_STEPS = 5000
"""Steps per rollout call: bounds the control array's memory and paces the progress bar."""


class DivergedError(RuntimeError):
    """The integration blew up (MuJoCo reset the data); the message names the car and the time."""


class Rig:
    """Cars on posts. ``setups[k]`` is car k's setup; ``car_spacing_m`` only spreads them out visually.

    Args:
        setups: one setup per car.
        tyre_on_road_input: tyres stand on the road itself, not on the posts (a reference for how
            well the posts track).
        timestep_s, integrator: override the MJCF's option (1 ms, RK4).
    """

    def __init__(
        self,
        setups: Sequence[Setup],
        *,
        tyre_on_road_input: bool = False,
        timestep_s: float | None = None,
        integrator: int | None = None,
        car_spacing_m: float = 3.0,
    ):
        if not setups:
            raise ValueError("setups: expected at least one setup, got none")
        world = mujoco.MjSpec()
        template = mujoco.MjSpec.from_file(str(RIG_XML))
        world.option.timestep = timestep_s or template.option.timestep
        world.option.integrator = template.option.integrator if integrator is None else integrator
        world.option.gravity = template.option.gravity
        world.nuserdata = callback.N_USERDATA
        world.add_numeric(name="rig_parameters", size=callback.HEADER + len(setups) * callback.BLOCK_SIZE)
        for k, setup in enumerate(setups):
            rig = mujoco.MjSpec.from_file(str(RIG_XML))
            rig.option.timestep, rig.option.integrator = world.option.timestep, world.option.integrator
            rig.body("chassis").pos[2] = setup.cog_height_m
            frame = world.worldbody.add_frame(pos=[0.0, car_spacing_m * k, 0.0])
            world.attach(rig, prefix=f"car{k}/", frame=frame)
        self.model = world.compile()
        self.setups = tuple(setups)
        self.prefixes = tuple(f"car{k}/" for k in range(len(setups)))
        self.car = Car.from_model(self.model, self.prefixes[0])
        self.forces = tuple(
            CarForces.build(Car.from_model(self.model, p), s) for p, s in zip(self.prefixes, setups, strict=True)
        )
        self.qadr = np.array(
            [[self.model.joint(p + name).qposadr[0] for name in CAR_JOINTS + POST_JOINTS] for p in self.prefixes]
        )
        self.post_actuators = np.array(
            [[self.model.actuator(p + name).id for name in POST_JOINTS] for p in self.prefixes]
        )
        self.aero_actuators = np.array(
            [[self.model.actuator(p + name).id for name in AEROLOADERS] for p in self.prefixes]
        )
        self.tyre_on_road_input = tyre_on_road_input
        servo = self.model.actuator(self.post_actuators[0, 0])
        self.servo = callback.PostServo(
            kp_n_per_m=float(servo.gainprm[0]),
            kv_ns_per_m=float(-servo.biasprm[2]),
            post_mass_kg=float(self.model.body(self.prefixes[0] + "fl_post").mass[0]),
        )
        blocks = [
            callback.pack_car(f, q, self.servo, tyre_on_road_input=tyre_on_road_input)
            for f, q in zip(self.forces, self.qadr, strict=True)
        ]
        numeric = self.model.numeric("rig_parameters")
        if numeric.adr[0] != 0:
            raise RuntimeError("rig_parameters must be the model's first custom numeric (the callback reads it at 0)")
        self.model.numeric_data[: numeric.size[0]] = callback.pack_rig(blocks)

    @property
    def n_cars(self) -> int:
        return len(self.setups)

    @property
    def timestep_s(self) -> float:
        return float(self.model.opt.timestep)

    def python_callback(self):
        """The plain-Python reference callback for this rig's cars."""
        return callback.python_callback(
            [(f, q, self.tyre_on_road_input) for f, q in zip(self.forces, self.qadr, strict=True)], self.servo
        )

    # -- inputs ---------------------------------------------------------------------------------

    def aeroloader_forces_n(self, drive: Drive) -> np.ndarray:
        """(n_steps, n_cars, 3) aeroloader forces, N, front / rear left / rear right, > 0 pulling up.

        They realise the body loads a rig's aeroloaders apply from a_x, a_y and speed:
        heave -D (downforce), pitch -m_s a_x (h - b) + aero, roll m_s a_y (h - q_b,design).
        """
        out = np.empty((drive.time_s.size, self.n_cars, 3))
        for k, forces in enumerate(self.forces):
            car, setup = forces.car, forces.setup
            inertia_pitch_nm = -car.sprung_mass_kg * drive.ax_mps2 * (setup.cog_height_m - setup.pitch_centre_height_m)
            roll_nm = car.sprung_mass_kg * drive.ay_mps2 * (setup.cog_height_m - forces.design_roll_axis_height_m)
            downforce = setup.aero.downforce_n(drive.speed_mps) if setup.aero else np.zeros_like(drive.speed_mps)
            front_share = setup.aero.front_share if setup.aero else 0.0
            # pitch moment about +y from a force F at x is -x F: front site at a1, rear sites at -a2
            front = -inertia_pitch_nm / car.wheelbase_m - front_share * downforce
            rear_pair = inertia_pitch_nm / car.wheelbase_m - (1 - front_share) * downforce
            out[:, k, 0] = front
            out[:, k, 1] = rear_pair / 2 + roll_nm / car.track_m[1]
            out[:, k, 2] = rear_pair / 2 - roll_nm / car.track_m[1]
        return out

    def controls(self, drive: Drive) -> np.ndarray:
        """(n_steps, nu + nuserdata) for ``mujoco.rollout`` with control_spec CTRL | USERDATA.

        Step k holds its inputs over [t_k, t_k+1): the post command is the road at t_k (the callback adds
        the servo feed-forward, :class:`replay.callback.PostServo`), the aeroloaders and a_x, a_y take
        their mid-step values, and the userdata carry t_k and the road's quadratic over the step.
        """
        dt = self.timestep_s
        road_rate, road_accel = callback.road_over_steps(drive.road_m, dt)

        def mid_step(values: np.ndarray) -> np.ndarray:
            return 0.5 * (values + np.append(values[1:], values[-1]))

        mid = dataclasses.replace(
            drive, ax_mps2=mid_step(drive.ax_mps2), ay_mps2=mid_step(drive.ay_mps2), speed_mps=mid_step(drive.speed_mps)
        )
        control = np.zeros((drive.time_s.size, self.model.nu + self.model.nuserdata))
        aero = self.aeroloader_forces_n(mid)
        for k in range(self.n_cars):
            control[:, self.post_actuators[k]] = drive.road_m
            control[:, self.aero_actuators[k]] = aero[:, k]
        user = control[:, self.model.nu :]
        user[:, callback.UD_STEP_TIME] = drive.time_s
        user[:, callback.UD_AX] = mid.ax_mps2
        user[:, callback.UD_AY] = mid.ay_mps2
        user[:, callback.UD_ROAD : callback.UD_ROAD + 4] = drive.road_m
        user[:, callback.UD_ROAD_RATE : callback.UD_ROAD_RATE + 4] = road_rate
        user[:, callback.UD_ROAD_ACCEL : callback.UD_ROAD_ACCEL + 4] = road_accel
        return control

    def prepare(self, drive: Drive, *, duration_s: float | None = None) -> Drive:
        """The drive as the rig replays it: on the model's step, the road low-passed at the rig's bandwidth.

        A servo-hydraulic post reproduces its command up to a few tens of Hz; content above
        ``RIG_BANDWIDTH_HZ`` (wavelengths shorter than the tyre's contact patch at speed) is removed
        with a zero-phase Butterworth filter, so that what the posts are commanded is what they do.
        """
        drive = drive.resampled(self.timestep_s, duration_s=duration_s)
        sos = signal.butter(4, RIG_BANDWIDTH_HZ, fs=1.0 / self.timestep_s, output="sos")
        shortest = 3 * (2 * len(sos) + 1) + 1  # what the zero-phase filter's edge padding needs
        if drive.time_s.size < shortest:
            raise DriveError(
                f"{drive.name}: expected at least {shortest} samples ({shortest * self.timestep_s * 1e3:.0f} ms) "
                f"at {self.timestep_s} s, got {drive.time_s.size}"
            )
        stroke_m = self.model.actuator_ctrlrange[self.post_actuators[0, 0]]
        if drive.road_m.min() < stroke_m[0] or drive.road_m.max() > stroke_m[1]:
            raise DriveError(
                f"{drive.name}: road_m: expected road heights within the posts' stroke {stroke_m[0]:g} to "
                f"{stroke_m[1]:g} m, got {drive.road_m.min():.3g} to {drive.road_m.max():.3g} m"
            )
        road = signal.sosfiltfilt(sos, drive.road_m - drive.road_m[0], axis=0) + drive.road_m[0]
        return dataclasses.replace(drive, road_m=road)

    # -- stepping -------------------------------------------------------------------------------

    def initial_state(self, drive: Drive, *, car_qpos: np.ndarray | None = None) -> np.ndarray:
        """Full physics state at t = 0: every post at the drive's first road height and rate, the car at
        design position on it, or at ``car_qpos`` ((7,) heave, pitch, roll, travels) if given."""
        data = mujoco.MjData(self.model)
        road_rate, _ = callback.road_over_steps(drive.road_m[:4], self.timestep_s)
        for q in self.qadr:
            data.qpos[q[7:]] = drive.road_m[0]
            data.qvel[q[7:]] = road_rate[0]
            if car_qpos is not None:
                data.qpos[q[:7]] = car_qpos
        state = np.empty(mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(self.model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        return state

    def run(
        self, drive: Drive, *, compiled: bool = True, progress: Callable[[int], None] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Replay a drive from design position. Returns qpos and qvel, each (n_steps, nq), row k at time_s[k].

        ``progress(n)`` is called with the number of steps done after each chunk.
        """
        self._check_drive(drive)
        return self.rollout(self.controls(drive), self.initial_state(drive), compiled=compiled, progress=progress)

    def rollout(
        self,
        control: np.ndarray,
        initial_state: np.ndarray,
        *,
        compiled: bool = True,
        progress: Callable[[int], None] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Step the model through ``control`` ((n_steps, nu + nuserdata), see :meth:`controls`).

        Returns qpos and qvel, each (n_steps, nq): row 0 is the initial state, row k the state after k steps
        (the last control row is not used).
        """
        spec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_USERDATA
        n_steps, nq = control.shape[0], self.model.nq
        state = initial_state[None]
        qpos = np.empty((n_steps, nq))
        qvel = np.empty((n_steps, nq))
        qpos[0], qvel[0] = state[0, 1 : 1 + nq], state[0, 1 + nq : 1 + 2 * nq]
        data = mujoco.MjData(self.model)
        fn = callback.compiled_callback()[0] if compiled else self.python_callback()
        with callback.installed(fn):
            for start in range(0, n_steps - 1, CHUNK_STEPS):
                stop = min(start + CHUNK_STEPS, n_steps - 1)
                states, _ = rollout.rollout(self.model, data, state, control[None, start:stop], control_spec=spec)
                if not np.all(np.isfinite(states)) or data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
                    raise DivergedError(
                        f"the integration diverged between t = {start * self.timestep_s:.3f} and "
                        f"{stop * self.timestep_s:.3f} s"
                    )
                qpos[start + 1 : stop + 1] = states[0, :, 1 : 1 + nq]
                qvel[start + 1 : stop + 1] = states[0, :, 1 + nq : 1 + 2 * nq]
                state = states[:, -1]
                if progress:
                    progress(stop - start)
        return qpos, qvel

    def _check_drive(self, drive: Drive) -> None:
        steps = np.diff(drive.time_s)
        if not np.allclose(steps, self.timestep_s, rtol=1e-6, atol=0):
            raise DriveError(
                f"{drive.name}: expected samples every {self.timestep_s} s (the model's step), got steps from "
                f"{steps.min():g} to {steps.max():g} s: resample the drive first"
            )

    def responses(self, drive: Drive, qpos: np.ndarray, qvel: np.ndarray) -> list[Response]:
        """One :class:`Response` per car from the states of :meth:`run`."""
        out = []
        for k, forces in enumerate(self.forces):
            q = qpos[:, self.qadr[k, :7]]
            v = qvel[:, self.qadr[k, :7]]
            if self.tyre_on_road_input:
                post, post_rate = drive.road_m, np.gradient(drive.road_m, self.timestep_s, axis=0)
            else:
                post, post_rate = qpos[:, self.qadr[k, 7:]], qvel[:, self.qadr[k, 7:]]
            out.append(response_from_states(forces, drive, q, v, post, post_rate))
        return out


def response_from_states(forces: CarForces, drive: Drive, q, v, post_m, post_rate_mps) -> Response:
    """Every response channel of one car from its coordinates (n, 7), velocities and post motion (n, 4)."""
    car = forces.car
    _, tyre_load = forces.generalised_force(q, v, post_m, post_rate_mps, drive.ax_mps2, drive.ay_mps2)
    height, _ = wheel_kinematics(q, car)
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
    )
