"""The rig: N cars with their setups on their posts in one MjModel, driven by one drive, stepped headless.

:class:`PostRig` is what every vehicle's rig shares: it builds the batched model (one spec per car,
names prefixed ``car{k}/``), packs every car's callback block into it, turns a
:class:`replay.road.drive.Drive` into post commands and callback inputs, settles the cars, rolls them out
(:mod:`replay.engine.runner`) with its vehicle's compiled callback, holds a diverged car and reads its states
out. A vehicle's rig (:class:`replay.full_car.rig.Rig`, :class:`replay.quarter_car.rig.QuarterCarRig`)
names its MJCF, joints, block layout and kernel, builds one spec per setup, packs the blocks and
assembles its response. The driver supplies inputs, the rig owns stepping: a drive must be on the
model's time step.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

import mujoco
import numpy as np

from replay.engine import callback
from replay.engine.blocks import (
    HEADER,
    N_USERDATA,
    UD_AX,
    UD_AY,
    UD_ROAD,
    UD_ROAD_ACCEL,
    UD_ROAD_JERK,
    UD_ROAD_RATE,
    UD_SPEED,
    UD_STEP_TIME,
    BlockLayout,
    pack_rig,
)
from replay.engine.runner import CONTROL_SPEC, rollout_rigs
from replay.road.drive import MAX_STEPS, Drive, DriveError

RIG_BANDWIDTH_HZ = 50.0
"""Road content the posts are asked to reproduce: wheel hop (16-20 Hz) with room to spare."""
RIG_FILTER_SECTIONS = 2
"""Second-order sections of the zero-phase Butterworth low-pass at the bandwidth (4th order)."""


def batched_model(
    specs: Sequence[mujoco.MjSpec],
    *,
    template_xml: Path,
    block_size: int,
    timestep_s: float,
    integrator: int,
    car_spacing_m: float = 3.0,
    n_userdata: int = N_USERDATA,
) -> mujoco.MjModel:
    """One MjModel holding every car spec (names prefixed ``car{k}/``), with ``n_userdata`` words of the callback's
    userdata and an empty ``rig_parameters`` numeric of ``block_size`` words per car (the compiled callback ignores
    the model until it is packed); gravity from ``template_xml``."""
    template = mujoco.MjSpec.from_file(str(template_xml))
    world = mujoco.MjSpec()
    world.option.timestep = timestep_s
    world.option.integrator = integrator
    world.option.gravity = template.option.gravity
    world.nuserdata = n_userdata
    world.add_numeric(name="rig_parameters", size=HEADER + len(specs) * block_size)
    for k, spec in enumerate(specs):
        spec.option.timestep, spec.option.integrator = timestep_s, integrator
        spec.nuserdata = n_userdata
        frame = world.worldbody.add_frame(pos=[0.0, car_spacing_m * k, 0.0])
        world.attach(spec, prefix=f"car{k}/", frame=frame)
    model = world.compile()
    if model.numeric("rig_parameters").adr[0] != 0:
        raise RuntimeError("rig_parameters must be the model's first custom numeric (the callback reads it at 0)")
    return model


class PostRig:
    """What every rig shares, whatever stands on its posts: the batched model, holding a diverged car, preparing a
    drive, the initial state, stepping, and checking states. A subclass names its MJCF, joints and callback block,
    builds one spec per setup, and packs the blocks (:class:`replay.full_car.rig.Rig`,
    :class:`replay.quarter_car.rig.QuarterCarRig`).

    Args:
        setups: one setup per car.
        tyre_on_road_input: tyres stand on the road itself, not on the posts (a reference for how
            well the posts track).
        timestep_s, integrator: override the MJCF's option (:data:`replay.full_car.rig.PRODUCTION_STEP_S`, RK4).
        car_spacing_m: only spreads the cars out visually.
        visuals: keep the drawn-only geoms and lights; a headless sweep drops them.

    Attributes:
        qadr: (n_cars, n_car_dof + n_posts) qpos (= dof) addresses of each car's joints, then its posts.
        post_actuators: (n_cars, n_posts) actuator ids of the post servos.
    """

    XML: Path
    CAR_JOINTS: tuple[str, ...]
    POST_JOINTS: tuple[str, ...]
    SANE_LIMITS: np.ndarray
    SANE_UNITS: tuple[str, ...]
    LAYOUT: BlockLayout
    """The vehicle's block of ``rig_parameters``."""
    KIND: float
    """The header word that names the vehicle: its compiled callback acts on this rig's model only."""
    USERDATA_WORDS_PER_CAR: int = 0
    """Each car's own words of the userdata, after the shared ones (:func:`replay.engine.callback.compile_passive`)."""
    CAR_SPACING_M: float = 3.0

    def __init__(
        self,
        setups: Sequence,
        *,
        tyre_on_road_input: bool = False,
        timestep_s: float | None = None,
        integrator: int | None = None,
        car_spacing_m: float | None = None,
        visuals: bool = True,
    ):
        if not setups:
            raise ValueError("setups: expected at least one setup, got none")
        template = mujoco.MjSpec.from_file(str(self.XML))
        self.model = batched_model(
            [self.spec(s, visuals=visuals) for s in setups],
            template_xml=self.XML,
            block_size=self.LAYOUT.size,
            timestep_s=timestep_s or template.option.timestep,
            integrator=template.option.integrator if integrator is None else integrator,
            car_spacing_m=self.CAR_SPACING_M if car_spacing_m is None else car_spacing_m,
            n_userdata=N_USERDATA + self.USERDATA_WORDS_PER_CAR * len(setups),
        )
        self.setups = tuple(setups)
        self.tyre_on_road_input = tyre_on_road_input
        self.prefixes = tuple(f"car{k}/" for k in range(len(setups)))
        self.qadr = np.array(
            [
                [self.model.joint(p + name).qposadr[0] for name in self.CAR_JOINTS + self.POST_JOINTS]
                for p in self.prefixes
            ]
        )
        self.post_actuators = np.array(
            [[self.model.actuator(p + name).id for name in self.POST_JOINTS] for p in self.prefixes]
        )
        servo = self.model.actuator(self.post_actuators[0, 0])
        post_body = self.model.joint(self.prefixes[0] + self.POST_JOINTS[0]).bodyid[0]
        self.servo = callback.PostServo(
            kp_n_per_m=float(servo.gainprm[0]),
            kv_ns_per_m=float(-servo.biasprm[2]),
            post_mass_kg=float(self.model.body_mass[post_body]),
        )
        self.forces = tuple(self.car_forces(p, s) for p, s in zip(self.prefixes, setups, strict=True))
        hold = self._hold_forces()
        blocks = [self.block(f, q, h) for f, q, h in zip(self.forces, self.qadr, hold, strict=True)]
        self.model.numeric_data[: HEADER + self.n_cars * self.LAYOUT.size] = pack_rig(
            blocks, self.KIND, self.LAYOUT.size
        )

    @staticmethod
    def spec(setup, *, visuals: bool) -> mujoco.MjSpec:
        """One car of this kind on its posts, for ``setup``."""
        raise NotImplementedError

    def car_forces(self, prefix: str, setup):
        """The force elements of the car named ``prefix`` with ``setup``."""
        raise NotImplementedError

    def block(self, forces, qadr: np.ndarray, hold_force: np.ndarray) -> np.ndarray:
        """One car's block of ``rig_parameters`` for the compiled callback."""
        raise NotImplementedError

    @staticmethod
    def compiled_callback():
        """The vehicle's compiled callback: (ctypes pointer, cfunc), compiled once per process."""
        raise NotImplementedError

    def callbacks(self, *, compiled: bool = True) -> tuple:
        """(passive, control): what :func:`replay.engine.callback.installed` installs for this rig's rollouts, the
        compiled callbacks (their pointers) or the plain-Python references; a vehicle without a control callback has
        None."""
        return (self.compiled_callback()[0] if compiled else self.python_callback()), None

    @property
    def car_qadr(self) -> np.ndarray:
        """(n_cars, n_car_dof) addresses of each car's own coordinates (not its posts)."""
        return self.qadr[:, : len(self.CAR_JOINTS)]

    @property
    def post_qadr(self) -> np.ndarray:
        """(n_cars, n_posts) addresses of each car's posts."""
        return self.qadr[:, len(self.CAR_JOINTS) :]

    def _hold_forces(self) -> np.ndarray:
        """(n_cars, n_car_dof) generalised forces that balance gravity at rest at design position (:meth:`hold`)."""
        data = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_comPos(self.model, data)
        mujoco.mj_comVel(self.model, data)
        bias = np.zeros(self.model.nv)
        mujoco.mj_rne(self.model, data, 0, bias)
        return bias[self.car_qadr]

    def _block(self, car: int) -> np.ndarray:
        start = HEADER + car * self.LAYOUT.size
        return self.model.numeric_data[start : start + self.LAYOUT.size]

    def hold(self, car: int) -> None:
        """Hold car ``car`` still from now on: the compiled callback applies only the forces that keep it at rest at
        design position (not its own userdata's loads, such as its aeroloaders'). Its state must be put there
        (:func:`replay.engine.runner.rollout_rigs` does)."""
        self._block(car)[self.LAYOUT.offset["held"]] = 1.0

    def release(self) -> None:
        """Let every held car go again (its setup's forces act once more)."""
        for car in range(self.n_cars):
            self._block(car)[self.LAYOUT.offset["held"]] = 0.0

    @property
    def held(self) -> np.ndarray:
        """(n_cars,) bool, which cars are held still."""
        return np.array([self._block(car)[self.LAYOUT.offset["held"]] > 0.5 for car in range(self.n_cars)])

    @property
    def n_cars(self) -> int:
        return len(self.prefixes)

    @property
    def timestep_s(self) -> float:
        return float(self.model.opt.timestep)

    def python_callback(self):
        """The plain-Python reference callback for this rig's cars (each subclass sets ``forces`` and
        ``tyre_on_road_input``)."""
        cars = zip(self.forces, self.car_qadr, self.post_qadr, strict=True)
        return callback.python_callback([(f, q, p, self.tyre_on_road_input) for f, q, p in cars], self.servo)

    def responses(self, drive: Drive, qpos: np.ndarray, qvel: np.ndarray) -> list:
        """One response per car from the states of :meth:`run` (the subclass's :meth:`response`)."""
        return [self.response(drive, qpos, qvel, k) for k in range(self.n_cars)]

    def controls(self, drive: Drive) -> np.ndarray:
        """(n_steps, nu + nuserdata) for ``mujoco.rollout`` with control_spec CTRL | USERDATA.

        Step k holds its inputs over [t_k, t_k+1): the post command is the road at t_k (the callback adds
        the servo feed-forward, :class:`replay.engine.callback.PostServo`), a_x, a_y and the speed take their mid-step
        values, and the userdata carry t_k and the road's cubic over the step. A rig of fewer than
        four posts takes the drive's first road columns (a quarter car: the front-left road).
        """
        road_rate, road_accel, road_jerk = callback.road_over_steps(drive.road_m, self.timestep_s)
        control = np.zeros((drive.time_s.size, self.model.nu + self.model.nuserdata))
        for k in range(self.n_cars):
            control[:, self.post_actuators[k]] = drive.road_m[:, : len(self.POST_JOINTS)]
        user = control[:, self.model.nu :]
        user[:, UD_STEP_TIME] = drive.time_s
        user[:, UD_AX] = mid_step(drive.ax_mps2)
        user[:, UD_AY] = mid_step(drive.ay_mps2)
        user[:, UD_SPEED] = mid_step(drive.speed_mps)
        user[:, UD_ROAD : UD_ROAD + 4] = drive.road_m
        user[:, UD_ROAD_RATE : UD_ROAD_RATE + 4] = road_rate
        user[:, UD_ROAD_ACCEL : UD_ROAD_ACCEL + 4] = road_accel
        user[:, UD_ROAD_JERK : UD_ROAD_JERK + 4] = road_jerk
        return control

    def prepare(self, drive: Drive, *, duration_s: float | None = None, max_steps: int = MAX_STEPS) -> Drive:
        """The drive as the rig replays it: the road low-passed at the rig's bandwidth, then on the model's step.

        A servo-hydraulic post reproduces its command up to a few tens of Hz; content above
        ``RIG_BANDWIDTH_HZ`` (wavelengths shorter than the tyre's contact patch at speed) is removed
        with a zero-phase Butterworth filter, so that what the posts are commanded is what they do. The filter
        runs on the drive's own samples and the step then samples the filtered road's C2 spline
        (:meth:`replay.road.drive.Drive.low_passed`, :meth:`~replay.road.drive.Drive.resampled`): the road is
        the same at any step, and a change of step changes the integration alone.
        """
        drive = drive.low_passed(RIG_BANDWIDTH_HZ, 2 * RIG_FILTER_SECTIONS)
        drive = drive.resampled(self.timestep_s, duration_s=duration_s, max_steps=max_steps)
        shortest = 3 * (2 * RIG_FILTER_SECTIONS + 1) + 1  # the shortest drive: as many steps as the filter's padding
        if drive.time_s.size < shortest:
            raise DriveError(
                f"{drive.name}: expected at least {shortest} samples ({shortest * self.timestep_s * 1e3:.0f} ms) "
                f"at {self.timestep_s} s, got {drive.time_s.size}"
            )
        stroke_m = self.model.actuator_ctrlrange[self.post_actuators[0, 0]]
        used = drive.road_m[:, : len(self.POST_JOINTS)]
        if used.min() < stroke_m[0] or used.max() > stroke_m[1]:
            raise DriveError(
                f"{drive.name}: road_m: expected road heights within the posts' stroke {stroke_m[0]:g} to "
                f"{stroke_m[1]:g} m, got {used.min():.3g} to {used.max():.3g} m"
            )
        return drive

    # -- stepping -------------------------------------------------------------------------------

    def initial_state(self, drive: Drive, *, car_qpos: np.ndarray | None = None) -> np.ndarray:
        """Full physics state at t = 0: every post at the drive's first road height and rate, and the car at rest in
        its own steady state under the first step's inputs (a_x, a_y, downforce, that road: :meth:`_settle`), or at
        ``car_qpos`` ((n_car_dof,), :attr:`CAR_JOINTS` order) if given. A car that cannot be settled starts at
        design position."""
        data = mujoco.MjData(self.model)
        road_rate = callback.road_over_steps(drive.road_m, self.timestep_s)[0]
        n_posts = len(self.POST_JOINTS)
        for car, posts in zip(self.car_qadr, self.post_qadr, strict=True):
            data.qpos[posts] = drive.road_m[0, :n_posts]
            data.qvel[posts] = road_rate[0, :n_posts]
            if car_qpos is not None:
                data.qpos[car] = car_qpos
        if car_qpos is None:
            self._settle(data, self.controls(_first_steps(drive))[0])
        state = np.empty(mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(self.model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        return state

    def _settle(self, data: mujoco.MjData, control: np.ndarray, *, iterations: int = 8) -> None:
        """Put every car where its accelerations vanish under ``control`` (one row of :meth:`controls`), at rest:
        Newton's method on qacc(q) = 0 over each car's coordinates in turn, the Jacobian by forward differences
        (cars do not interact: each comes out as it would alone). A car whose iteration does not converge (a
        diverging setup) is put back at design position."""
        mujoco.mj_setState(self.model, data, control, CONTROL_SPEC)
        eps = 1e-7
        with callback.installed(*self.callbacks()):
            for dofs in self.car_qadr:
                for _ in range(iterations):
                    mujoco.mj_forward(self.model, data)
                    residual = data.qacc[dofs].copy()
                    if not np.all(np.isfinite(residual)) or np.abs(residual).max() < 1e-9:
                        break
                    jacobian = np.empty((dofs.size, dofs.size))
                    for k, dof in enumerate(dofs):
                        data.qpos[dof] += eps
                        mujoco.mj_forward(self.model, data)
                        jacobian[:, k] = (data.qacc[dofs] - residual) / eps
                        data.qpos[dof] -= eps
                    try:
                        data.qpos[dofs] -= np.linalg.solve(jacobian, residual)
                    except np.linalg.LinAlgError:
                        break
                mujoco.mj_forward(self.model, data)
                settled = np.all(np.isfinite(data.qacc[dofs])) and np.abs(data.qacc[dofs]).max() < 1e-6
                if not (settled and np.all(np.abs(data.qpos[dofs]) < self.SANE_LIMITS)):
                    data.qpos[dofs] = 0.0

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
        (the last control row is not used). Raises :class:`replay.engine.runner.DivergedError` if any car diverges.
        """
        [(qpos, qvel, _)] = rollout_rigs(
            [self], [control], [initial_state], compiled=compiled, hold_diverged=False, progress=progress
        )
        return qpos, qvel

    def check_state(self, qpos: np.ndarray, qvel: np.ndarray) -> dict[int, tuple[int, str]]:
        """Cars whose states (n, nq) are not a car's: car -> (first bad row, what is wrong).

        Bad means non-finite positions or velocities, or a car coordinate beyond :attr:`SANE_LIMITS`.
        """
        n = len(self.CAR_JOINTS)
        q, v = qpos[:, self.qadr], qvel[:, self.qadr]  # (n, n_cars, n_car_dof + n_posts)
        finite = np.isfinite(q).all(axis=2) & np.isfinite(v).all(axis=2)
        beyond = np.abs(np.where(np.isfinite(q[..., :n]), q[..., :n], 0.0)) > self.SANE_LIMITS
        bad = ~finite | beyond.any(axis=2)
        out = {}
        for car in np.flatnonzero(bad.any(axis=0)):
            row = int(np.argmax(bad[:, car]))
            if not finite[row, car]:
                out[int(car)] = (row, "non-finite state")
            else:
                k = int(np.argmax(beyond[row, car]))
                unit, limit = self.SANE_UNITS[k], self.SANE_LIMITS[k]
                out[int(car)] = (row, f"{self.CAR_JOINTS[k]} = {q[row, car, k]:.3g} {unit}, beyond ±{limit:g}")
        return out

    def _check_drive(self, drive: Drive) -> None:
        steps = np.diff(drive.time_s)
        if not np.allclose(steps, self.timestep_s, rtol=1e-6, atol=0):
            raise DriveError(
                f"{drive.name}: expected samples every {self.timestep_s} s (the model's step), got steps from "
                f"{steps.min():g} to {steps.max():g} s: resample the drive first"
            )


def _first_steps(drive: Drive) -> Drive:
    """The first two samples of a drive (what :meth:`PostRig.controls` needs for its first row)."""
    keep = slice(0, 2)
    return dataclasses.replace(
        drive,
        time_s=drive.time_s[keep],
        road_m=drive.road_m[keep],
        ax_mps2=drive.ax_mps2[keep],
        ay_mps2=drive.ay_mps2[keep],
        speed_mps=drive.speed_mps[keep],
        body_load_correction=drive.body_load_correction[keep],
    )


def mid_step(values: np.ndarray) -> np.ndarray:
    """Each step's mean of its two end values (the last step's end held)."""
    return 0.5 * (values + np.append(values[1:], values[-1]))
