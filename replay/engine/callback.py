"""The rig's passive-force callback machinery, shared by every vehicle: block layouts, helpers, compiling, installing.

MuJoCo calls ``mjcb_passive`` once per force evaluation (four times a step with RK4). The compiled
route is a numba ``@cfunc``: MuJoCo calls its pointer without taking the GIL, so it runs at engine
speed and inside ``mujoco.rollout``'s threads. It reads ``qpos``, ``qvel``, ``userdata``, ``time``
and writes ``qfrc_passive`` through the ``mjData*`` it is given (the fields' byte offsets come from
MuJoCo's own description of its structs, checked once against the library: :mod:`replay.engine.mujoco_structs`), and
it reads the setups from the model's ``rig_parameters`` custom numeric, so one compiled function serves every
setup, every car and every thread.

Each vehicle declares its block of ``rig_parameters`` (a :class:`BlockLayout`), packs it, and writes
its kernel over the per-corner helpers here (spring on its perch with stops and damper, tyre, post
feed-forward): :mod:`replay.full_car.kernel`, :mod:`replay.quarter_car.kernel`. :func:`compile_passive`
wraps a kernel into the cfunc, one per vehicle; the header's first word names the vehicle whose
blocks follow, and a callback leaves a model of any other vehicle alone. The plain-Python route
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
from llvmlite import binding as llvm_binding
from numba import types
from numba.extending import intrinsic
from scipy import interpolate

from replay.engine import mujoco_structs
from replay.engine.forces import ONSET_WIDTH_M, SEPARATION_WIDTH
from replay.sheets.tables import MAX_POINTS, Table

UD_STEP_TIME, UD_AX, UD_AY = 0, 1, 2
UD_ROAD = 3  # 4 values, m, road r_k under fl, fr, rl, rr at the step's start
UD_ROAD_RATE = 7  # 4 values, m/s, its rate v_k at the step's start
UD_ROAD_ACCEL = 11  # 4 values, m/s^2, its acceleration a_k at the step's start
UD_SPEED = 15  # m/s, forward speed over the step (mid-step, as a_x and a_y): an aero map's dynamic pressure
UD_ROAD_JERK = 16  # 4 values, m/s^3, its jerk j_k over the step: r = r_k + v_k tau + a_k tau^2 / 2 + j_k tau^3 / 6
N_USERDATA = 20

# rig_parameters = header (magic, n_cars, block size), then one block per car
HEADER = 3
TABLE_SIZE = 2 + 3 * MAX_POINTS  # n_points, hold flag, x[MAX_POINTS], y[MAX_POINTS], knot slopes dydx[MAX_POINTS]
CORNER_TABLES = ("spring", "bump_stop", "rebound_stop", "damper")
"""A corner's tables, in the order :func:`suspension_force` reads them."""
T_SPRING, T_BUMP_STOP, T_REBOUND_STOP, T_DAMPER = range(len(CORNER_TABLES))


@dataclasses.dataclass(frozen=True)
class BlockLayout:
    """A car's block of ``rig_parameters``, declared once as (field, size) in order: offsets and packing follow.

    The kernels read module-level offsets (numba freezes globals at compile time), so each layout's
    offsets are bound to names right below it: ``QADR = CAR_BLOCK.offset["qadr"]``.
    """

    fields: tuple[tuple[str, int], ...]

    @functools.cached_property
    def offset(self) -> dict[str, int]:
        starts = np.cumsum([0] + [size for _, size in self.fields[:-1]])
        return {name: int(start) for (name, _), start in zip(self.fields, starts, strict=True)}

    @property
    def sizes(self) -> dict[str, int]:
        return dict(self.fields)

    @property
    def size(self) -> int:
        return sum(self.sizes.values())

    def pack(self, values: dict[str, object]) -> np.ndarray:
        """The block with each named field filled (a scalar or an array of the field's size); the rest are zero."""
        unknown = set(values) - set(self.sizes)
        if unknown:
            raise KeyError(f"block fields {sorted(unknown)}: not in the layout {list(self.sizes)}")
        block = np.zeros(self.size)
        for name, value in values.items():
            at = self.offset[name]
            block[at : at + self.sizes[name]] = value
        return block


def pack_table(block: np.ndarray, at: int, table: Table) -> None:
    n = table.x.size
    block[at] = n
    block[at + 1] = 1.0 if table.extrapolate == "hold" else 0.0
    block[at + 2 : at + 2 + n] = table.x
    block[at + 2 + MAX_POINTS : at + 2 + MAX_POINTS + n] = table.y
    block[at + 2 + 2 * MAX_POINTS : at + 2 + 2 * MAX_POINTS + n] = table.dydx


def pack_rig(blocks: list[np.ndarray], kind: float, block_size: int) -> np.ndarray:
    """``rig_parameters``: the header (which vehicle, how many cars, block size), then the cars' blocks."""
    return np.concatenate([[kind, len(blocks), block_size], *blocks])


# ---------------------------------------------------------------------------------------------
# The per-corner helpers every kernel is built on.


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
    """Road height and rate under post ``i`` at ``tau`` into the step: the cubic of :func:`road_over_steps`."""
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
def tyre_load(static_n, stiffness, damping, deflection, deflection_rate):
    """Total tyre load, Hunt-Crossley with rounded touchdown and separation (:class:`replay.engine.forces.Tyre`)."""
    elastic = ramp(static_n / stiffness + deflection, ONSET_WIDTH_M)
    return stiffness * elastic * ramp(1.0 + damping / static_n * deflection_rate, SEPARATION_WIDTH)


@numba.njit
def post_feed_forward(kp, kv, mass, i, userdata, tau):
    """The post servo's feed-forward (:class:`PostServo`): with ctrl = r_k, kp (r - x) + kv (r' - x') + m r'' in all."""
    road, rate = road_at(i, userdata, tau)
    accel = userdata[UD_ROAD_ACCEL + i] + userdata[UD_ROAD_JERK + i] * tau
    return kp * (road - userdata[UD_ROAD + i]) + kv * rate + mass * accel


def _value_at(name: str, value_type):
    """A numba intrinsic ``name(base, offset)``: the ``value_type`` stored at byte ``offset`` of the struct at
    ``base``."""

    def value_at(typingctx, base, offset):
        def codegen(context, builder, signature, args):
            address = builder.add(builder.ptrtoint(args[0], context.get_value_type(types.intp)), args[1])
            return builder.load(builder.inttoptr(address, context.get_value_type(types.CPointer(value_type))))

        return value_type(base, offset), codegen

    value_at.__name__ = value_at.__qualname__ = name
    return intrinsic(value_at)


_pointer_at = _value_at("_pointer_at", types.CPointer(types.float64))
"""The double* stored at byte ``offset`` of the struct at ``base``."""
_ints_at = _value_at("_ints_at", types.CPointer(types.int32))
"""The int* stored at byte ``offset`` of the struct at ``base``."""
_size_at = _value_at("_size_at", types.int64)
"""The int64 (MuJoCo's ``mjtSize``) stored at byte ``offset`` of the struct at ``base``."""
_double_at = _value_at("_double_at", types.float64)
"""The double stored at byte ``offset`` of the struct at ``base``."""


DATA_FIELDS = {
    "qpos": "mjtNum *",
    "qvel": "mjtNum *",
    "qfrc_passive": "mjtNum *",
    "qfrc_bias": "mjtNum *",
    "qfrc_applied": "mjtNum *",
    "userdata": "mjtNum *",
    "qLD": "mjtNum *",
    "qLDiagInv": "mjtNum *",
    "time": "mjtNum",
}
"""The mjData fields the compiled callbacks read or write, with the C type each read takes them for."""
MODEL_FIELDS = {
    "numeric_data": "mjtNum *",
    "M_rownnz": "int *",
    "M_rowadr": "int *",
    "M_colind": "int *",
    "nq": "mjtSize",
    "nv": "mjtSize",
    "nuserdata": "mjtSize",
    "nnumericdata": "mjtSize",
}
"""The mjModel fields they read: arrays, and the sizes that bound every read of them."""


def _struct_offsets() -> dict[str, int]:
    """Byte offsets of the fields the compiled callbacks read, from MuJoCo's own description of its structs and
    checked against the running library (:func:`replay.engine.mujoco_structs.field_offsets`); a field whose C type is
    not the one the callbacks read it as is refused."""
    offsets = {}
    for struct_name, fields in (("mjData", DATA_FIELDS), ("mjModel", MODEL_FIELDS)):
        for name, c_type in fields.items():
            declared = mujoco_structs.c_type_name(struct_name, name)
            if declared != c_type:
                raise mujoco_structs.StructLayoutError(
                    f"mujoco {mujoco.__version__}: {struct_name}.{name}: the callbacks read it as {c_type}, "
                    f"its header declares {declared}"
                )
        offsets.update(mujoco_structs.field_offsets(struct_name, tuple(fields)))
    return offsets


@numba.njit
def rig_parameters(model, kind, numeric_at, n_numeric_at):
    """The model's ``rig_parameters`` (its first custom numeric) where its header names the vehicle ``kind`` and the
    blocks it declares fit in the model's numerics; else an empty array, so a model of another vehicle, or with no
    numerics at all, is left alone and nothing past its arrays is read."""
    n_numeric = _size_at(model, n_numeric_at)
    values = _pointer_at(model, numeric_at)
    if n_numeric < HEADER:
        return numba.carray(values, 0)
    header = numba.carray(values, HEADER)
    if header[0] != kind or not (header[1] >= 0 and header[2] >= 0 and HEADER + header[1] * header[2] <= n_numeric):
        return numba.carray(values, 0)
    return numba.carray(values, HEADER + int(header[1]) * int(header[2]))


def compile_passive(kind: float, layout: BlockLayout, kernel, *, userdata_words_per_car: int = 0):
    """The numba cfunc ``void(const mjModel*, mjData*)`` that runs ``kernel`` for every car of a model whose header
    names ``kind``, and holds a held car still; a model of any other kind is left alone. Returns its ctypes pointer
    (for :func:`installed`) and the cfunc, compiled once, then loaded from numba's cache.

    ``kernel(p, b, qpos, qvel, userdata, user_at, time, qfrc)`` adds the forces of the car whose block starts at
    ``p[b]``; a block starts with its ``qadr`` field, ``held`` and ``hold_force`` are where ``layout`` puts them.
    After the shared :data:`N_USERDATA` words each car c has ``userdata_words_per_car`` of its own, from
    ``user_at = N_USERDATA + userdata_words_per_car * c`` (:func:`replay.engine.rig.batched_model`'s ``n_userdata``)."""
    if layout.offset["qadr"] != 0:
        raise ValueError(f"block layout: expected qadr as the first field, got {layout.fields[0][0]}")
    off = _struct_offsets()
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
        if n_dof > min(_size_at(model, o_nq), _size_at(model, o_nv)) or n_user > _size_at(model, o_n_user):
            return  # blocks that name coordinates or userdata the model does not have: not a rig of this vehicle
        qpos = numba.carray(_pointer_at(data, o_qpos), n_dof)
        qvel = numba.carray(_pointer_at(data, o_qvel), n_dof)
        qfrc = numba.carray(_pointer_at(data, o_qfrc), n_dof)
        userdata = numba.carray(_pointer_at(data, o_user), n_user)
        time = _double_at(data, o_time)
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
    factorisation (:func:`half_solve_tree`)."""
    off = _struct_offsets()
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
        nv = _size_at(model, o_nv)
        if p.size == 0 or nv == 0:
            return
        n_cars, block_size = int(p[1]), int(p[2])
        passive = numba.carray(_pointer_at(data, o_passive), nv)
        bias = numba.carray(_pointer_at(data, o_bias), nv)
        applied = numba.carray(_pointer_at(data, o_applied), nv)
        rownnz = numba.carray(_ints_at(model, o_rownnz), nv)
        rowadr = numba.carray(_ints_at(model, o_rowadr), nv)
        n_factor = rowadr[nv - 1] + rownnz[nv - 1]
        factor = (
            numba.carray(_pointer_at(data, o_ld), n_factor),
            numba.carray(_pointer_at(data, o_diag_inv), nv),
            rownnz,
            rowadr,
            numba.carray(_ints_at(model, o_colind), n_factor),
        )
        vehicle_kernel(data, p, n_cars, block_size, passive, bias, applied, factor)  # noqa: F821 (bound below)

    return _cached_cfunc(control, kernel)


@numba.njit
def half_solve_tree(factor, first, n, x):
    """``x`` (three vectors of ``n``, one after another) becomes L^-T x, in place, on the dofs
    ``first .. first + n - 1``, whole kinematic trees (no dof of theirs has an ancestor outside them), with
    MuJoCo's factorisation M = L^T D L of the current position, ``factor`` = (qLD, qLDiagInv, M_rownnz, M_rowadr,
    M_colind), each row's diagonal last (``mj_solveLD``'s first pass, the three vectors together). M is
    block-diagonal over trees, so u^T M^-1 v = sum_i (L^-T u)_i (L^-T v)_i / D_i on those dofs alone: half a solve
    per vector."""
    ld, _, rownnz, rowadr, colind = factor
    for i in range(n - 1, -1, -1):
        x_0, x_1, x_2 = x[i], x[n + i], x[2 * n + i]
        start = rowadr[first + i]
        for adr in range(start, start + rownnz[first + i] - 1):
            j = colind[adr] - first
            x[j] -= ld[adr] * x_0
            x[n + j] -= ld[adr] * x_1
            x[2 * n + j] -= ld[adr] * x_2


def _cached_cfunc(function, kernel):
    """``function(model, data)`` as a cfunc calling ``kernel`` (its global ``vehicle_kernel``): ctypes pointer, cfunc.

    Cached on disk, the one compiled function that is: numba keys a closure's entry on its code and its cells'
    values (here the vehicle's kind and the struct offsets found at run time), so the kernel is a global of the
    function, not a cell: a dispatcher pickles with an id drawn anew by each process, and no entry would ever be
    found again. numba files the entries under the function's name and drops them only when the file that defines
    the function changes, not when a function it calls or a constant it reads changes in another file; so the
    helpers and kernels are not cached themselves (their code is inside this entry), and the name carries the
    vehicle's kernel and a hash of every file that may hold its code or constants: this package's modules and the
    vehicle's."""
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


def _mujoco_library() -> Path:
    """The MuJoCo shared library that the ``mujoco`` package loaded (it ships beside the package's modules)."""
    package = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        found = sorted(package.glob(pattern))
        if found:
            return found[0]
    raise RuntimeError(f"{package}: expected MuJoCo's shared library (libmujoco) there, found none")


llvm_binding.load_library_permanently(str(_mujoco_library()))  # its stack's symbols, resolved by name on linking
_DOUBLES = types.CPointer(types.float64)
_mj_mark_stack = types.ExternalFunction("mj_markStack", types.void(types.voidptr))
_mj_free_stack = types.ExternalFunction("mj_freeStack", types.void(types.voidptr))
_mj_stack_alloc_num = types.ExternalFunction("mj_stackAllocNum", _DOUBLES(types.voidptr, types.uintp))


@numba.njit
def mark_stack(data):
    """Mark mjData's stack (MuJoCo's ``mj_markStack``): what :func:`stack_doubles` takes after it is freed by
    :func:`free_stack`. A callback's scratch space without a heap allocation."""
    _mj_mark_stack(data)


@numba.njit
def free_stack(data):
    _mj_free_stack(data)


@numba.njit
def stack_doubles(data, n):
    """``n`` doubles on mjData's stack (between :func:`mark_stack` and :func:`free_stack`), as an array."""
    return numba.carray(_mj_stack_alloc_num(data, n), n)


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
