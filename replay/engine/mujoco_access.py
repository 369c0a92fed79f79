"""MuJoCo's structs as the compiled callbacks reach them: typed loads at byte offsets of mjModel and mjData, the
fields they read, the model's ``rig_parameters``, scratch space on mjData's stack, and half solves with MuJoCo's
factorisation of the mass matrix.

The offsets come from MuJoCo's own description of its structs, checked once against the library
(:mod:`replay.engine.mujoco_structs`); the stack functions are MuJoCo's own, linked by name from the shared library
the ``mujoco`` package loaded.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numba
from llvmlite import binding as llvm_binding
from numba import types
from numba.extending import intrinsic

from replay.engine import mujoco_structs
from replay.engine.blocks import HEADER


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


pointer_at = _value_at("pointer_at", types.CPointer(types.float64))
"""The double* stored at byte ``offset`` of the struct at ``base``."""
ints_at = _value_at("ints_at", types.CPointer(types.int32))
"""The int* stored at byte ``offset`` of the struct at ``base``."""
size_at = _value_at("size_at", types.int64)
"""The int64 (MuJoCo's ``mjtSize``) stored at byte ``offset`` of the struct at ``base``."""
double_at = _value_at("double_at", types.float64)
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


def struct_offsets() -> dict[str, int]:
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
    n_numeric = size_at(model, n_numeric_at)
    values = pointer_at(model, numeric_at)
    if n_numeric < HEADER:
        return numba.carray(values, 0)
    header = numba.carray(values, HEADER)
    if header[0] != kind or not (header[1] >= 0 and header[2] >= 0 and HEADER + header[1] * header[2] <= n_numeric):
        return numba.carray(values, 0)
    return numba.carray(values, HEADER + int(header[1]) * int(header[2]))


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
