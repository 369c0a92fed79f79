"""The quarter car's callback block and its compiled kernel: spring, stops, damper and tyre on one post.

The block is declared once (:data:`QUARTER_CAR_BLOCK`) and packed from the car's force elements
(:func:`pack_quarter_car`); :func:`quarter_car_forces` is
:class:`replay.quarter_car.forces.QuarterCarForces` in scalars over the same per-corner helpers as the
IndyCar's kernel, and :func:`compiled_callback` runs it for every car of a model whose header names
this vehicle (:data:`KIND`).
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from replay.engine.blocks import CORNER_TABLES, TABLE_SIZE, UD_STEP_TIME, BlockLayout, pack_table
from replay.engine.callback import PostServo, compile_passive
from replay.engine.corner_helpers import post_feed_forward, suspension_force, tyre_base, tyre_load

KIND = 7.0e7 + 2.0
"""First word of ``rig_parameters`` for a model of quarter cars: :func:`compiled_callback` leaves any other alone."""
QUARTER_CAR_BLOCK = BlockLayout(
    (
        ("qadr", 3),  # qpos (= dof) address of heave, travel, post
        ("road_input", 1),
        ("spring_mr", 1),
        ("spring_preload", 1),
        ("onsets", 3),  # coil, bump stop, rebound stop (CoilSpring.onset_widths_n), N
        ("damper_mr", 1),
        ("tyre_k", 1),
        ("tyre_c", 1),
        ("tyre_static", 1),
        ("tyre_linear", 1),  # 1: the paper's linear tyre, 0: Hunt-Crossley
        ("post_kp", 1),
        ("post_kv", 1),
        ("post_mass", 1),
        ("held", 1),
        ("hold_force", 2),  # heave, travel
        ("tables", len(CORNER_TABLES) * TABLE_SIZE),  # in the order of CORNER_TABLES, as the car's per-axle tables
    )
)
(
    QADR,
    ROAD_INPUT,
    SPRING_MR,
    SPRING_PRELOAD,
    ONSETS,
    DAMPER_MR,
    TYRE_K,
    TYRE_C,
    TYRE_STATIC,
    TYRE_LINEAR,
    POST_KP,
    POST_KV,
    POST_MASS,
    HELD,
    HOLD_FORCE,
    TABLES_AT,
) = QUARTER_CAR_BLOCK.offset.values()


def pack_quarter_car(forces, qadr: np.ndarray, servo: PostServo, *, tyre_on_road_input: bool, hold_force) -> np.ndarray:
    """One quarter car's block of ``rig_parameters`` (``forces``: its
    :class:`replay.quarter_car.forces.QuarterCarForces`)."""
    block = QUARTER_CAR_BLOCK.pack(
        {
            "qadr": qadr,
            "road_input": float(tyre_on_road_input),
            "spring_mr": forces.spring.motion_ratio,
            "spring_preload": forces.spring.preload_n,
            "onsets": forces.spring.onset_widths_n,
            "damper_mr": forces.damper.motion_ratio,
            "tyre_k": forces.tyre.stiffness_n_per_m,
            "tyre_c": forces.tyre.damping_ns_per_m,
            "tyre_static": forces.tyre.static_load_n,
            "tyre_linear": float(forces.tyre.linear),
            "post_kp": servo.kp_n_per_m,
            "post_kv": servo.kv_ns_per_m,
            "post_mass": servo.post_mass_kg,
            "hold_force": hold_force,
        }
    )
    tables = (forces.spring.coil, forces.spring.bump_stop, forces.spring.rebound_stop, forces.damper.curve)
    for k, table in enumerate(tables):
        pack_table(block, TABLES_AT + k * TABLE_SIZE, table)
    return block


@numba.njit
def quarter_car_forces(p, b, qpos, qvel, userdata, user_at, time, qfrc):
    """Add one quarter car's spring, stops, damper and tyre forces to ``qfrc``
    (:class:`replay.quarter_car.forces.QuarterCarForces`). A quarter car has no userdata words of its own:
    ``user_at`` (:func:`replay.engine.callback.compile_passive`) is not read.

    Coordinates: heave z of the sprung mass, travel s of the wheel relative to it (the wheel is at z + s);
    the inerter is the travel joint's armature, in the mass matrix, not here.
    """
    heave, travel, post = int(p[b + QADR]), int(p[b + QADR + 1]), int(p[b + QADR + 2])
    tau = time - userdata[UD_STEP_TIME]
    s, s_rate = qpos[travel], qvel[travel]
    qfrc[travel] -= suspension_force(
        p,
        b + TABLES_AT,
        p[b + SPRING_MR],
        p[b + SPRING_PRELOAD],
        b + ONSETS,
        1,
        p[b + DAMPER_MR],
        s,
        s_rate,
    )
    road, road_rate = tyre_base(p[b + ROAD_INPUT] > 0.5, post, 0, qpos, qvel, userdata, tau)
    tyre = tyre_load(
        p[b + TYRE_STATIC],
        p[b + TYRE_K],
        p[b + TYRE_C],
        road - qpos[heave] - s,
        road_rate - qvel[heave] - s_rate,
        p[b + TYRE_LINEAR] > 0.5,
    )
    qfrc[heave] += tyre
    qfrc[travel] += tyre
    qfrc[post] += post_feed_forward(p[b + POST_KP], p[b + POST_KV], p[b + POST_MASS], 0, userdata, tau)


@functools.cache
def compiled_callback():
    """The quarter car's passive-force cfunc and its ctypes pointer (:func:`replay.engine.callback.compile_passive`)."""
    return compile_passive(KIND, QUARTER_CAR_BLOCK, quarter_car_forces)
