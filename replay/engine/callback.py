"""The rig's passive-force callback machinery, shared by every vehicle: compiling the callbacks and installing them.

MuJoCo calls ``mjcb_passive`` once per force evaluation (four times a step with RK4). The compiled
route is a numba ``@cfunc``: MuJoCo calls its pointer without taking the GIL, so it runs at engine
speed and inside ``mujoco.rollout``'s threads. It reads ``qpos``, ``qvel``, ``userdata``, ``time``
and writes ``qfrc_passive`` through the ``mjData*`` it is given (at the fields' byte offsets,
:mod:`replay.engine.mujoco_access`), and it reads the setups from the model's ``rig_parameters`` custom numeric,
so one compiled function serves every setup, every car and every thread.

Each vehicle declares its block of ``rig_parameters`` (a :class:`replay.engine.blocks.BlockLayout`), packs it,
and writes its kernel over the per-corner helpers (spring on its perch with stops and damper, tyre, post
feed-forward: :mod:`replay.engine.corner_helpers`): :mod:`replay.full_car.kernel`, :mod:`replay.quarter_car.kernel`.
:func:`compile_passive` wraps a kernel into the cfunc, one per vehicle; the header's first word names the vehicle
whose blocks follow, and a callback leaves a model of any other vehicle alone. The plain-Python route
(:func:`python_callback`) evaluates the vehicle's reference forces and is what the compiled one must
match to round-off.

A vehicle may also have a control callback (:func:`compile_control`, ``mjcb_control``), which MuJoCo calls
once the passive and bias forces are known and the mass matrix is factorised, before it solves for the
accelerations: for forces that depend on the acceleration, such as the IndyCar's heave inerters. It reads the
factorisation's rows through the same offsets and takes its scratch space from mjData's own stack.

Callbacks are global: install them only through :func:`installed`, which restores the previous ones
(a rig installs its own vehicle's callbacks for its rollouts, :meth:`replay.engine.rig.PostRig.callbacks`). A
block's ``held`` flag makes the compiled callbacks hold that car still instead (a sweep's diverged car,
:meth:`replay.engine.rig.PostRig.hold`); the plain-Python reference has no such state.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import functools
import hashlib
import inspect
import types as pytypes
from pathlib import Path

import mujoco
import numba
import numpy as np
from numba import types
from scipy import interpolate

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
)
from replay.engine.mujoco_access import double_at, ints_at, pointer_at, rig_parameters, size_at, struct_offsets


def compile_passive(kind: float, layout: BlockLayout, kernel, *, userdata_words_per_car: int = 0):
    """The numba cfunc ``void(const mjModel*, mjData*)`` that runs ``kernel`` for every car of a model whose header
    names ``kind``, and holds a held car still; a model of any other kind is left alone. Returns its ctypes pointer
    (for :func:`installed`) and the cfunc, compiled once, then loaded from numba's cache.

    ``kernel(p, b, qpos, qvel, userdata, user_at, time, qfrc)`` adds the forces of the car whose block starts at
    ``p[b]``; a block starts with its ``qadr`` field, ``held`` and ``hold_force`` are where ``layout`` puts them.
    After the shared :data:`replay.engine.blocks.N_USERDATA` words each car c has ``userdata_words_per_car`` of its
    own, from ``user_at = N_USERDATA + userdata_words_per_car * c`` (:func:`replay.engine.rig.batched_model`'s
    ``n_userdata``)."""
    if layout.offset["qadr"] != 0:
        raise ValueError(f"block layout: expected qadr as the first field, got {layout.fields[0][0]}")
    off = struct_offsets()
    o_qpos, o_qvel, o_qfrc, o_user, o_time = off["qpos"], off["qvel"], off["qfrc_passive"], off["userdata"], off["time"]
    o_numeric, o_n_numeric, o_nq, o_nv, o_n_user = (
        off["numeric_data"],
        off["nnumericdata"],
        off["nq"],
        off["nv"],
        off["nuserdata"],
    )
    n_adr, n_held = layout.sizes["qadr"], layout.sizes["hold_force"]
    held_at, hold_at = layout.offset["held"], layout.offset["hold_force"]

    def passive(model, data):
        p = rig_parameters(model, kind, o_numeric, o_n_numeric)
        if p.size == 0:
            return
        n_cars, block_size = int(p[1]), int(p[2])
        n_dof = 0
        for c in range(n_cars):
            for k in range(n_adr):
                n_dof = max(n_dof, int(p[HEADER + c * block_size + k]) + 1)
        n_user = N_USERDATA + userdata_words_per_car * n_cars
        if n_dof > min(size_at(model, o_nq), size_at(model, o_nv)) or n_user > size_at(model, o_n_user):
            return  # blocks that name coordinates or userdata the model does not have: not a rig of this vehicle
        qpos = numba.carray(pointer_at(data, o_qpos), n_dof)
        qvel = numba.carray(pointer_at(data, o_qvel), n_dof)
        qfrc = numba.carray(pointer_at(data, o_qfrc), n_dof)
        userdata = numba.carray(pointer_at(data, o_user), n_user)
        time = double_at(data, o_time)
        for c in range(n_cars):
            b = HEADER + c * block_size
            if p[b + held_at] > 0.5:
                for k in range(n_held):
                    qfrc[int(p[b + k])] += p[b + hold_at + k]
            else:
                user_at = N_USERDATA + userdata_words_per_car * c
                vehicle_kernel(p, b, qpos, qvel, userdata, user_at, time, qfrc)  # noqa: F821 (a global, bound below)

    return _cached_cfunc(passive, kernel)


def compile_control(kind: float, kernel):
    """The numba cfunc ``void(const mjModel*, mjData*)`` for ``mjcb_control`` that runs ``kernel`` on a model whose
    header names ``kind`` (any other model is left alone); returns its ctypes pointer and the cfunc, as
    :func:`compile_passive` does.

    MuJoCo calls it after the passive forces (this vehicle's passive callback included), the bias forces and the
    mass matrix's factorisation, and before it sums ``qfrc_passive - qfrc_bias + qfrc_applied + qfrc_actuator``
    and solves for the accelerations: ``kernel(data, p, n_cars, block_size, qfrc_passive, qfrc_bias, qfrc_applied,
    factor)`` may add to ``qfrc_passive`` a force computed from all of them, ``factor`` the mass matrix's L^T D L
    factorisation (:func:`replay.engine.mujoco_access.half_solve_tree`)."""
    off = struct_offsets()
    o_numeric, o_n_numeric, o_nv = off["numeric_data"], off["nnumericdata"], off["nv"]
    o_passive, o_bias, o_applied = off["qfrc_passive"], off["qfrc_bias"], off["qfrc_applied"]
    o_ld, o_diag_inv, o_rownnz, o_rowadr, o_colind = (
        off["qLD"],
        off["qLDiagInv"],
        off["M_rownnz"],
        off["M_rowadr"],
        off["M_colind"],
    )

    def control(model, data):
        p = rig_parameters(model, kind, o_numeric, o_n_numeric)
        nv = size_at(model, o_nv)
        if p.size == 0 or nv == 0:
            return
        n_cars, block_size = int(p[1]), int(p[2])
        passive = numba.carray(pointer_at(data, o_passive), nv)
        bias = numba.carray(pointer_at(data, o_bias), nv)
        applied = numba.carray(pointer_at(data, o_applied), nv)
        rownnz = numba.carray(ints_at(model, o_rownnz), nv)
        rowadr = numba.carray(ints_at(model, o_rowadr), nv)
        n_factor = rowadr[nv - 1] + rownnz[nv - 1]
        factor = (
            numba.carray(pointer_at(data, o_ld), n_factor),
            numba.carray(pointer_at(data, o_diag_inv), nv),
            rownnz,
            rowadr,
            numba.carray(ints_at(model, o_colind), n_factor),
        )
        vehicle_kernel(data, p, n_cars, block_size, passive, bias, applied, factor)  # noqa: F821 (bound below)

    return _cached_cfunc(control, kernel)


def _cached_cfunc(function, kernel):
    """``function(model, data)`` as a cfunc calling ``kernel`` (its global ``vehicle_kernel``): ctypes pointer, cfunc.

    Cached on disk, the one compiled function that is: numba keys a closure's entry on its code and its cells'
    values (here the vehicle's kind and the struct offsets found at run time), so the kernel is a global of the
    function, not a cell: a dispatcher pickles with an id drawn anew by each process, and no entry would ever be
    found again. numba files the entries under the function's name and drops them only when the file that defines
    the function changes, not when a function it calls or a constant it reads changes in another file; so the
    helpers and kernels are not cached themselves (their code is inside this entry), and the name carries the
    vehicle's kernel and a hash of every file that may hold its code or constants: this package's modules (the
    helpers', the blocks' and the struct reads' among them) and the vehicle's."""
    vehicle_package = Path(inspect.getfile(kernel.py_func)).parent
    sources = sorted(Path(__file__).parent.glob("*.py")) + sorted(vehicle_package.glob("*.py"))
    kernel_source = hashlib.sha256(b"".join(path.read_bytes() for path in sources)).hexdigest()
    name = function.__name__
    function = pytypes.FunctionType(
        function.__code__, {**globals(), "vehicle_kernel": kernel}, name, None, function.__closure__
    )
    function.__qualname__ = f"compile_{name}.{kernel.__name__}_{kernel_source[:16]}"
    cfunc = numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True, cache=True)(function)
    return ctypes.cast(cfunc.address, ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)), cfunc


@dataclasses.dataclass(frozen=True)
class PostServo:
    """The posts' position servo with feed-forward: F = kp (r - x) + kv (r' - x') + m r''.

    Over each step the road is the cubic r = r_k + v_k tau + a_k tau^2 / 2 + j_k tau^3 / 6 of the samples' C2
    spline (:func:`road_over_steps`). MuJoCo's position actuator gives kp (r_k - x) - kv x' with ctrl = r_k;
    the callback adds the rest, so the post tracks the road whatever the servo's own lag (3 ms at
    kv = 0.7 critical), and in the same way at any step size.
    """

    kp_n_per_m: float
    kv_ns_per_m: float
    post_mass_kg: float

    def feed_forward_n(self, rate_mps, accel_mps2, jerk_mps3, tau_s):
        return (
            self.kp_n_per_m * (rate_mps + (0.5 * accel_mps2 + jerk_mps3 * tau_s / 6.0) * tau_s) * tau_s
            + self.kv_ns_per_m * (rate_mps + (accel_mps2 + 0.5 * jerk_mps3 * tau_s) * tau_s)
            + self.post_mass_kg * (accel_mps2 + jerk_mps3 * tau_s)
        )


def road_over_steps(road_m: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rate v_k, acceleration a_k and jerk j_k of the road over each step, each (n_steps, 4): the cubic
    r_k + v_k tau + a_k tau^2 / 2 + j_k tau^3 / 6 of the samples' not-a-knot cubic spline.

    The spline is C2: height, rate and acceleration carry on from one step into the next, so the posts' feed-forward
    has no jump at a step boundary for RK4 to step over (a quadratic per step, C0 in rate, cost the servos third
    order in the step). After the last sample the road holds still.
    """
    if road_m.shape[0] < 4:
        rate = np.vstack([np.diff(road_m, axis=0), np.zeros((1, road_m.shape[1]))]) / dt_s
        return rate, np.zeros_like(road_m), np.zeros_like(road_m)
    spline = interpolate.CubicSpline(np.arange(road_m.shape[0]) * dt_s, road_m, axis=0)
    cubic, quadratic, linear = spline.c[0], spline.c[1], spline.c[2]  # each (n_steps - 1, 4)
    held = np.zeros((1, road_m.shape[1]))
    return np.vstack([linear, held]), np.vstack([2.0 * quadratic, held]), np.vstack([6.0 * cubic, held])


def python_callback(cars: list[tuple], servo: PostServo):
    """The plain-Python reference: ``mjcb_passive(m, d)`` evaluating each car's force elements in numpy.

    ``cars`` holds (forces, car_dofs, posts, tyre_on_road_input) per car: ``forces`` is a
    :class:`replay.full_car.forces.CarForces` or :class:`replay.quarter_car.forces.QuarterCarForces`, ``car_dofs`` and
    ``posts`` the addresses of its coordinates and of its posts (post i stands under road column i).
    """

    def passive(model, data):
        ud = data.userdata
        tau = data.time - ud[UD_STEP_TIME]
        for forces, car_dofs, posts, road_input in cars:
            n = len(posts)
            rate = ud[UD_ROAD_RATE : UD_ROAD_RATE + n]
            accel = ud[UD_ROAD_ACCEL : UD_ROAD_ACCEL + n]
            jerk = ud[UD_ROAD_JERK : UD_ROAD_JERK + n]
            if road_input:
                road = ud[UD_ROAD : UD_ROAD + n] + (rate + (0.5 * accel + jerk * tau / 6.0) * tau) * tau
                road_rate = rate + (accel + 0.5 * jerk * tau) * tau
            else:
                road, road_rate = data.qpos[posts], data.qvel[posts]
            qfrc, _ = forces.generalised_force(
                data.qpos[car_dofs], data.qvel[car_dofs], road, road_rate, ud[UD_AX], ud[UD_AY], speed_mps=ud[UD_SPEED]
            )
            data.qfrc_passive[car_dofs] += qfrc
            data.qfrc_passive[posts] += servo.feed_forward_n(rate, accel, jerk, tau)

    return passive


@functools.cache
def _ignore_warning():
    @numba.cfunc(types.void(types.voidptr), nopython=True)
    def ignore(message):
        return

    return ctypes.cast(ignore.address, ctypes.CFUNCTYPE(None, ctypes.c_char_p)), ignore


@contextlib.contextmanager
def warnings_silenced():
    """MuJoCo's warnings neither printed nor appended to ``MUJOCO_LOG.TXT`` for the duration of the block (they are
    still counted in ``mjData.warning``): for runs that handle divergence themselves. Restores the previous handler."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_ignore_warning()[0])
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


@contextlib.contextmanager
def installed(passive, control=None):
    """Install ``passive`` as mjcb_passive and ``control`` as mjcb_control (None: none) for the duration of the
    block, then restore the previous ones."""
    previous = mujoco.get_mjcb_passive(), mujoco.get_mjcb_control()
    mujoco.set_mjcb_passive(passive)
    mujoco.set_mjcb_control(control)
    try:
        yield
    finally:
        mujoco.set_mjcb_passive(previous[0])
        mujoco.set_mjcb_control(previous[1])
