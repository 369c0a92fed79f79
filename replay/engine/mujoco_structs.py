"""Where mjModel's and mjData's fields lie: byte offsets from MuJoCo's own description of its structs.

The compiled callbacks (:mod:`replay.engine.callback`) reach ``qpos``, ``qfrc_passive``, the model's custom numerics and
the mass matrix's factorisation through the ``mjModel*`` and ``mjData*`` MuJoCo hands them, so they need each
field's byte offset in its struct. ``mujoco.introspect`` lists every field of every struct with its C type, as the
wheel's headers (``mujoco/include/mujoco/mjdata.h``, ``mjmodel.h``) declare them; a ctypes mirror built from that list
is laid out by the platform's own C rules, which gives every offset and the struct's size without reading any
memory.

:func:`field_offsets` checks the mirror once against the running library: on a probe model every pointer field
must hold the address of the array the Python bindings show for it, and every size field the value they show,
read through the mirror, so inside the struct's own bytes, in the order of the struct, stopping at the first
disagreement. A wheel whose headers do not describe its library is refused in one line rather than read wrong.
"""

from __future__ import annotations

import ctypes
import functools

import mujoco
import numpy as np
from mujoco.introspect import ast_nodes, structs

_SCALARS = {
    "char": ctypes.c_char,
    "int": ctypes.c_int,
    "float": ctypes.c_float,
    "double": ctypes.c_double,
    "size_t": ctypes.c_size_t,
    "uintptr_t": ctypes.c_size_t,
    "int64_t": ctypes.c_int64,
    "uint64_t": ctypes.c_uint64,
    "mjtNum": ctypes.c_double,  # the Python wheel is built in double precision (mjtype.h without mjUSESINGLE)
    "mjtByte": ctypes.c_ubyte,
    "mjtBool": ctypes.c_bool,
    "mjtSize": ctypes.c_int64,
}
"""The C scalar types MuJoCo's structs are made of, as ctypes lays them out."""

PROBE_XML = """<mujoco><size nuserdata="3"/><custom><numeric name="p" size="2"/></custom>
  <worldbody><body><joint type="slide"/><geom size="0.1"/></body>
  <body><joint type="ball"/><geom size="0.1"/></body></worldbody></mujoco>"""
"""A probe with every array the callbacks use non-empty and told apart (a ball joint makes nq differ from nv)."""


class StructLayoutError(RuntimeError):
    """MuJoCo's description of its structs does not match the library that is running."""


def _ctype(c_type, where: str):
    """The ctypes type laid out as the introspected C type ``c_type`` (of field ``where``)."""
    if isinstance(c_type, ast_nodes.PointerType):
        return ctypes.c_void_p
    if isinstance(c_type, ast_nodes.ArrayType):
        element = _ctype(c_type.inner_type, where)
        for extent in reversed(c_type.extents):
            element = element * extent
        return element
    if isinstance(c_type, ast_nodes.AnonymousStructDecl | ast_nodes.AnonymousUnionDecl):
        base = ctypes.Union if isinstance(c_type, ast_nodes.AnonymousUnionDecl) else ctypes.Structure
        return _mirror_of(c_type.fields, base, where)
    if c_type.name in _SCALARS:
        return _SCALARS[c_type.name]
    if c_type.name in structs.STRUCTS:
        return mirror(c_type.name)
    raise StructLayoutError(f"mujoco {mujoco.__version__}: field {where}: no layout known for C type {c_type.name}")


def _mirror_of(fields, base, where: str):
    members = [(field.name, _ctype(field.type, f"{where}.{field.name}")) for field in fields]
    return type(where.replace(".", "_"), (base,), {"_fields_": members})


@functools.cache
def mirror(struct_name: str) -> type[ctypes.Structure]:
    """A ctypes Structure laid out as MuJoCo's ``struct_name`` (``"mjData"``, ``"mjModel"``, ...)."""
    return _mirror_of(structs.STRUCTS[struct_name].fields, ctypes.Structure, struct_name)


def c_type_name(struct_name: str, field: str) -> str:
    """The field's C type as the header declares it: ``"mjtNum *"``, ``"mjtSize"``."""
    return str(next(f.type for f in structs.STRUCTS[struct_name].fields if f.name == field))


def _checked_fields(struct_name: str, instance, address: int) -> set[str]:
    """The fields of ``instance`` (a model or data at ``address``) read through the mirror and found to agree with
    what the bindings show: every non-null pointer field whose array they show (a null one they show as an array of
    their own), and every size, count or time; a disagreement raises."""
    view = mirror(struct_name).from_address(address)
    checked = set()
    for field in structs.STRUCTS[struct_name].fields:
        shown = getattr(instance, field.name, None)
        if isinstance(field.type, ast_nodes.PointerType) and isinstance(shown, np.ndarray) and shown.size:
            expected, found = shown.ctypes.data, getattr(view, field.name)
            if found is None:
                continue
        elif isinstance(field.type, ast_nodes.ValueType) and field.type.name in ("mjtSize", "int", "mjtNum"):
            if not isinstance(shown, int | float) or isinstance(shown, bool):
                continue
            expected, found = shown, getattr(view, field.name)
        else:
            continue
        if found != expected:
            raise StructLayoutError(
                f"mujoco {mujoco.__version__}: its headers' layout of {struct_name} disagrees with the library at "
                f"{struct_name}.{field.name} (offset {getattr(mirror(struct_name), field.name).offset}): expected "
                f"{expected}, read {found}; the wheel's include/ and its library are from different builds"
            )
        checked.add(field.name)
    return checked


@functools.cache
def _probe_checked(struct_name: str) -> frozenset[str]:
    model = mujoco.MjModel.from_xml_string(PROBE_XML)
    data = mujoco.MjData(model)
    callbacks = mujoco.get_mjcb_passive(), mujoco.get_mjcb_control()
    mujoco.set_mjcb_passive(None)  # the probe runs no one's forces
    mujoco.set_mjcb_control(None)
    try:
        mujoco.mj_forward(model, data)  # lays out the arena's arrays, the mass matrix's factorisation among them
    finally:
        mujoco.set_mjcb_passive(callbacks[0])
        mujoco.set_mjcb_control(callbacks[1])
    data.time = 1234.5678
    instance = model if struct_name == "mjModel" else data
    return frozenset(_checked_fields(struct_name, instance, instance._address))


def field_offsets(struct_name: str, fields: tuple[str, ...]) -> dict[str, int]:
    """Byte offsets of ``fields`` in ``struct_name`` (``"mjModel"`` or ``"mjData"``), each checked on a probe model."""
    unchecked = [name for name in fields if name not in _probe_checked(struct_name)]
    if unchecked:
        raise StructLayoutError(
            f"mujoco {mujoco.__version__}: {struct_name}.{unchecked[0]}: its offset could not be checked on a probe"
        )
    layout = mirror(struct_name)
    return {name: getattr(layout, name).offset for name in fields}
