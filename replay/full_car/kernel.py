"""The IndyCar's callback block and its compiled kernel: what the passive-force callback computes for one car.

The block is declared once (:data:`CAR_BLOCK`, field by field) and packed from the car's force
elements (:func:`pack_car`); :func:`car_forces` is the same formulas as
:class:`replay.full_car.forces.CarForces` in scalars, built on the per-corner helpers of
:mod:`replay.engine.corner_helpers`, and :func:`compiled_callback` is the cfunc that runs it for every car of a
model whose header names this vehicle (:data:`KIND`).

The kernel also applies the rig's aeroloaders: each car's three forces come in the userdata after the
shared words (:data:`AEROLOADER_WORDS` a car), and it adds their generalised forces at their sites
(:func:`replay.full_car.forces.aeroloader_generalised_force`). MuJoCo's site actuators would do the
same, but a site transmission costs O(model size), paid for every aeroloader of every car of a batched
sweep's model.

The heave inerters are the control callback's (:mod:`replay.full_car.heave_inerter`): their force is a mass times
the acceleration, which the passive callback cannot know. Their block fields are here, with the rest of the car's.
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from replay.engine.blocks import (
    CORNER_TABLES,
    TABLE_SIZE,
    UD_AX,
    UD_AY,
    UD_SPEED,
    UD_STEP_TIME,
    BlockLayout,
    pack_table,
)
from replay.engine.callback import PostServo, compile_passive
from replay.engine.corner_helpers import (
    packed_interval,
    post_feed_forward,
    ramp,
    skid_plank_force,
    suspension_force,
    table_value,
    tyre_base,
    tyre_load,
)
from replay.full_car.forces import CarForces
from replay.full_car.setup import AERO_MAP_MAX_POINTS, AeroMap

N_CAR_DOF = 7
"""A car's own dofs: heave, pitch, roll, the four travels (then its posts), one kinematic tree."""
KIND = 7.0e7 + 2021.0
"""First word of ``rig_parameters`` for a model of IndyCars: :func:`compiled_callback` leaves any other model alone."""
AEROLOADER_WORDS = 3
"""Each car's userdata words after the shared ones: its aeroloader forces over the step, car c's from
``N_USERDATA + AEROLOADER_WORDS * c``, N along the body's z, > 0 pulling up: front centre, rear left, rear right."""
TABLES = ("roll_centre", "heave_stop")  # per axle; each corner's own tables (CORNER_TABLES) are in "corner_tables"
T_ROLL_CENTRE, T_HEAVE_STOP = range(len(TABLES))

CAR_BLOCK = BlockLayout(
    (
        ("qadr", 11),  # qpos (= dof) address of heave, pitch, roll, 4 travels, 4 posts
        ("road_input", 1),  # 1: the tyres stand on the road itself, not on the posts
        ("corner_x", 4),
        ("corner_y", 4),
        ("spring_mr", 4),
        ("spring_preload", 4),
        ("coil_onset", 4),  # force widths of the rounded onsets (CoilSpring.onset_widths_n), N
        ("bump_onset", 4),
        ("rebound_onset", 4),
        ("damper_mr", 4),
        ("tyre_k", 4),
        ("tyre_c", 4),
        ("tyre_static", 4),
        ("tyre_linear", 4),  # 1: the paper's linear tyre, 0: Hunt-Crossley
        ("arb_rate", 2),
        ("axle_sprung_mass", 2),
        ("axle_unsprung_mass", 2),
        ("unsprung_cog", 2),
        ("track", 2),
        ("sprung_mass", 1),
        ("pitch_centre", 1),
        ("wheelbase", 1),
        ("a1", 1),
        ("design_roll_axis", 1),
        ("post_kp", 1),
        ("post_kv", 1),
        ("post_mass", 1),
        ("held", 1),  # 1: the car is held still at design position (a sweep's diverged car), its forces not evaluated
        ("hold_force", 7),  # generalised forces that hold it there against gravity, heave .. rr travel
        ("tables", 2 * len(TABLES) * TABLE_SIZE),  # per axle, in the order of TABLES
        ("heave_mr", 2),  # per axle, the heave element's motion ratio (its spring and damper are a tendon's)
        ("heave_stop_onset", 2),  # force widths of the heave stops' rounded onsets, N
        #
        # the floor: its reference points, where the skid meets the road and the aero map reads the ride heights
        ("aero_reference_x", 2),  # front, rear, ahead of the COG
        ("floor_below_cog", 2),  # with this setup's rake (Setup.floor_below_cog_m)
        ("static_ride_height", 2),
        ("plank_stiffness", 1),
        ("plank_hunt_crossley", 1),
        #
        # aero map
        ("aero_map", 1),  # 1: the downforce is the aero map's, evaluated here (else the aeroloaders carry it)
        ("air_density", 1),
        ("aero_grid_size", 2),  # front, rear ride-height points
        ("aero_front_ride_height", AERO_MAP_MAX_POINTS),
        ("aero_rear_ride_height", AERO_MAP_MAX_POINTS),
        ("aero_cl_a_front", AERO_MAP_MAX_POINTS**2),  # row i (front), column j (rear) at i * AERO_MAP_MAX_POINTS + j
        ("aero_cl_a_rear", AERO_MAP_MAX_POINTS**2),
        #
        # asymmetric setups
        ("corner_tables", 4 * len(CORNER_TABLES) * TABLE_SIZE),  # fl, fr, rl, rr, each in the order of CORNER_TABLES
        ("arb_preload", 2),  # N at the wheel, > 0 loading the left
        #
        # heave inerters (the control callback's)
        ("heave_inerter", 2),  # per axle, b_3 at the heave element, kg (0: none)
    )
)
(
    QADR,
    ROAD_INPUT,
    CORNER_X,
    CORNER_Y,
    SPRING_MR,
    SPRING_PRELOAD,
    COIL_ONSET,
    BUMP_ONSET,
    REBOUND_ONSET,
    DAMPER_MR,
    TYRE_K,
    TYRE_C,
    TYRE_STATIC,
    TYRE_LINEAR,
    ARB_RATE,
    AXLE_SPRUNG_MASS,
    AXLE_UNSPRUNG_MASS,
    UNSPRUNG_COG,
    TRACK,
    SPRUNG_MASS,
    PITCH_CENTRE,
    WHEELBASE,
    A1,
    DESIGN_ROLL_AXIS,
    POST_KP,
    POST_KV,
    POST_MASS,
    HELD,
    HOLD_FORCE,
    TABLES_AT,
    HEAVE_MR,
    HEAVE_STOP_ONSET,
    AERO_REFERENCE_X,
    FLOOR_BELOW_COG,
    STATIC_RIDE_HEIGHT,
    PLANK_STIFFNESS,
    PLANK_HUNT_CROSSLEY,
    AERO_MAP,
    AIR_DENSITY,
    AERO_GRID_SIZE,
    AERO_FRONT_RIDE_HEIGHT,
    AERO_REAR_RIDE_HEIGHT,
    AERO_CL_A_FRONT,
    AERO_CL_A_REAR,
    CORNER_TABLES_AT,
    ARB_PRELOAD,
    HEAVE_INERTER,
) = CAR_BLOCK.offset.values()


@numba.njit
def table_slot(axle, table):
    return TABLES_AT + (axle * len(TABLES) + table) * TABLE_SIZE


@numba.njit
def corner_table_slot(corner):
    """Where corner ``corner``'s spring, bump-stop, rebound-stop and damper tables start."""
    return CORNER_TABLES_AT + corner * len(CORNER_TABLES) * TABLE_SIZE


def pack_car(
    forces: CarForces,
    qadr: np.ndarray,
    servo: PostServo,
    *,
    tyre_on_road_input: bool,
    hold_force: np.ndarray | None = None,
) -> np.ndarray:
    """One car's block of ``rig_parameters``: its joint addresses, every force element's numbers, the servo gains.

    ``hold_force`` (7,) is what keeps the car at rest at design position once it is held (:data:`HELD`).
    """
    car, setup = forces.car, forces.setup
    if not np.array_equal(qadr[:N_CAR_DOF], qadr[0] + np.arange(N_CAR_DOF)):
        raise ValueError(f"qadr: expected the car's dofs one after another, got {qadr[:N_CAR_DOF]}")
    block = CAR_BLOCK.pack(
        {
            "qadr": qadr,
            "road_input": float(tyre_on_road_input),
            "corner_x": car.corner_x_m,
            "corner_y": car.corner_y_m,
            "spring_mr": [s.motion_ratio for s in forces.springs],
            "spring_preload": [s.preload_n for s in forces.springs],
            "coil_onset": [s.onset_widths_n[0] for s in forces.springs],
            "bump_onset": [s.onset_widths_n[1] for s in forces.springs],
            "rebound_onset": [s.onset_widths_n[2] for s in forces.springs],
            "damper_mr": [d.motion_ratio for d in forces.dampers],
            "tyre_k": [t.stiffness_n_per_m for t in forces.tyres],
            "tyre_c": [t.damping_ns_per_m for t in forces.tyres],
            "tyre_static": [t.static_load_n for t in forces.tyres],
            "tyre_linear": [float(t.linear) for t in forces.tyres],
            "arb_rate": [a.wheel_rate_n_per_m for a in forces.arbs],
            "axle_sprung_mass": car.axle_sprung_mass_kg,
            "axle_unsprung_mass": car.axle_unsprung_mass_kg,
            "unsprung_cog": car.unsprung_cog_height_m,
            "track": car.track_m,
            "sprung_mass": car.sprung_mass_kg,
            "pitch_centre": setup.pitch_centre_height_m,
            "wheelbase": car.wheelbase_m,
            "a1": car.a1_m,
            "design_roll_axis": forces.design_roll_axis_height_m,
            "post_kp": servo.kp_n_per_m,
            "post_kv": servo.kv_ns_per_m,
            "post_mass": servo.post_mass_kg,
            "hold_force": np.zeros(7) if hold_force is None else hold_force,
            "arb_preload": [a.preload_n for a in forces.arbs],
            "aero_reference_x": car.aero_reference_x_m,
            "floor_below_cog": setup.floor_below_cog_m(car),
            "static_ride_height": setup.ride_heights_m(car),
            "plank_stiffness": forces.plank.stiffness_n_per_m,
            "plank_hunt_crossley": forces.plank.hunt_crossley_s_per_m,
        }
    )
    for axle_index, axle in enumerate(setup.axles):
        pack_table(block, table_slot(axle_index, T_ROLL_CENTRE), axle.roll_centre)
    pack_heave(block, forces)
    for i, (spring, damper) in enumerate(zip(forces.springs, forces.dampers, strict=True)):
        for k, table in enumerate((spring.coil, spring.bump_stop, spring.rebound_stop, damper.curve)):
            pack_table(block, corner_table_slot(i) + k * TABLE_SIZE, table)
    if isinstance(setup.aero, AeroMap):
        pack_aero_map(block, setup.aero)
    return block


def pack_heave(block: np.ndarray, forces: CarForces) -> None:
    """Each heave element (:class:`replay.full_car.forces.HeaveElement`) into ``block``: its motion ratio, its
    heave inerter b_3, and its stop's table in the axle's :data:`TABLES` with its onset width."""
    for axle, element in enumerate(forces.heave):
        if element is None:
            continue
        block[HEAVE_MR + axle] = element.setup.motion_ratio
        block[HEAVE_INERTER + axle] = element.setup.inerter_kg
        if element.setup.bump_stop is not None:
            block[HEAVE_STOP_ONSET + axle] = element.stop_onset_width_n
            pack_table(block, table_slot(axle, T_HEAVE_STOP), element.setup.bump_stop)


@numba.njit
def heave_stop_forces(p, b, qpos, qfrc):
    """Each axle's packer / heave bump stop on its mean travel, MR R(F_stop(x)) / 2 on each wheel (:meth:`
    replay.full_car.forces.CarForces.heave_stop_force_n`); an axle without one (a table of no points) is skipped."""
    for j in range(2):
        at = b + table_slot(j, T_HEAVE_STOP)
        if p[at] < 0.5:
            continue
        left, right = int(p[b + QADR + 3 + 2 * j]), int(p[b + QADR + 4 + 2 * j])
        mr = p[b + HEAVE_MR + j]
        share = 0.5 * mr * ramp(table_value(p, at, mr * 0.5 * (qpos[left] + qpos[right])), p[b + HEAVE_STOP_ONSET + j])
        qfrc[left] -= share
        qfrc[right] -= share


def pack_aero_map(block: np.ndarray, aero_map: AeroMap) -> None:
    """Write ``aero_map`` into a car's block (the floor's geometry, which it reads the ride heights at, is
    :func:`pack_car`'s)."""
    front, rear = np.asarray(aero_map.front_ride_height_m), np.asarray(aero_map.rear_ride_height_m)
    block[AERO_MAP] = 1.0
    block[AIR_DENSITY] = aero_map.air_density_kg_per_m3
    block[AERO_GRID_SIZE : AERO_GRID_SIZE + 2] = front.size, rear.size
    block[AERO_FRONT_RIDE_HEIGHT : AERO_FRONT_RIDE_HEIGHT + front.size] = front
    block[AERO_REAR_RIDE_HEIGHT : AERO_REAR_RIDE_HEIGHT + rear.size] = rear
    for at, grid in ((AERO_CL_A_FRONT, aero_map.cl_a_front_m2), (AERO_CL_A_REAR, aero_map.cl_a_rear_m2)):
        padded = np.zeros((AERO_MAP_MAX_POINTS, AERO_MAP_MAX_POINTS))
        padded[: front.size, : rear.size] = grid
        block[at : at + AERO_MAP_MAX_POINTS**2] = padded.ravel()


@numba.njit
def grid_cell(p, at, n, x):
    """The cell of a packed grid axis holding ``x`` (clamped into the axis) and the fraction across it
    (:func:`replay.sheets.aero_map._grid_cell`)."""
    if x <= p[at]:
        return 0, 0.0
    if x >= p[at + n - 1]:
        return n - 2, 1.0
    lo = packed_interval(p, at, n, x)
    return lo, (x - p[at + lo]) / (p[at + lo + 1] - p[at + lo])


@numba.njit
def bilinear(p, at, i, t, j, u):
    """A packed grid at cell (i, j) and fractions (t, u), as lerps (:func:`replay.sheets.aero_map.bilinear`)."""
    g00 = p[at + i * AERO_MAP_MAX_POINTS + j]
    g10 = p[at + (i + 1) * AERO_MAP_MAX_POINTS + j]
    g01 = p[at + i * AERO_MAP_MAX_POINTS + j + 1]
    g11 = p[at + (i + 1) * AERO_MAP_MAX_POINTS + j + 1]
    low = g00 + t * (g10 - g00)
    high = g01 + t * (g11 - g01)
    return low + u * (high - low)


@numba.njit
def floor_height(p, b, k, z, st, ct, cp, road):
    """The floor's height above the road at reference point ``k`` (0 front, 1 rear), as
    :func:`replay.engine.platform.aero_ride_height_m`."""
    below = p[b + FLOOR_BELOW_COG + k]
    return p[b + STATIC_RIDE_HEIGHT + k] + (z - p[b + AERO_REFERENCE_X + k] * st) - below * (ct * cp - 1.0) - road


@numba.njit
def skid_plank(p, b, k, height, road_rate, qvel, heave, pitch, roll, st, ct, sp, cp, qfrc):
    """Add the skid's push at floor reference point ``k`` (:meth:`CarForces.floor_contact_force`)."""
    below = p[b + FLOOR_BELOW_COG + k]
    j_pitch = -p[b + AERO_REFERENCE_X + k] * ct + below * st * cp
    j_roll = below * ct * sp
    rate = qvel[heave] + j_pitch * qvel[pitch] + j_roll * qvel[roll] - road_rate
    push = skid_plank_force(p[b + PLANK_STIFFNESS], p[b + PLANK_HUNT_CROSSLEY], height, rate)
    qfrc[heave] += push
    qfrc[pitch] += j_pitch * push
    qfrc[roll] += j_roll * push


@numba.njit
def aero_map_force(p, b, ride_front, ride_rear, ct, cp, speed, qfrc, heave, pitch):
    """Add the aero map's downforce at the car's own ride heights (:meth:`CarForces.aero_map_force`)."""
    x_f, x_r = p[b + AERO_REFERENCE_X], p[b + AERO_REFERENCE_X + 1]
    i, t = grid_cell(p, b + AERO_FRONT_RIDE_HEIGHT, int(p[b + AERO_GRID_SIZE]), ride_front)
    j, u = grid_cell(p, b + AERO_REAR_RIDE_HEIGHT, int(p[b + AERO_GRID_SIZE + 1]), ride_rear)
    dynamic_pressure = 0.5 * p[b + AIR_DENSITY] * speed**2
    front = bilinear(p, b + AERO_CL_A_FRONT, i, t, j, u) * dynamic_pressure
    rear = bilinear(p, b + AERO_CL_A_REAR, i, t, j, u) * dynamic_pressure
    qfrc[heave] += -(front + rear) * ct * cp
    qfrc[pitch] += (front * x_f + rear * x_r) * cp


@numba.njit
def car_forces(p, b, qpos, qvel, userdata, aero_at, time, qfrc):
    """Add one car's suspension, tyre, load-transfer, skid and aero-map forces
    (:class:`replay.full_car.forces.CarForces`),
    and its aeroloaders' from ``userdata[aero_at:]`` (:func:`replay.full_car.forces.aeroloader_generalised_force`),
    to ``qfrc``.

    Scalars only (no array allocation): it runs four times a step for every car of a sweep.
    """
    heave, pitch, roll = int(p[b + QADR]), int(p[b + QADR + 1]), int(p[b + QADR + 2])
    z = qpos[heave]
    theta = qpos[pitch]
    phi = qpos[roll]
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    ax = userdata[UD_AX]
    ay = userdata[UD_AY]
    tau = time - userdata[UD_STEP_TIME]
    road_input = p[b + ROAD_INPUT] > 0.5

    s_fl, s_fr = qpos[int(p[b + QADR + 3])], qpos[int(p[b + QADR + 4])]
    s_rl, s_rr = qpos[int(p[b + QADR + 5])], qpos[int(p[b + QADR + 6])]
    roll_centre_front = table_value(p, b + table_slot(0, T_ROLL_CENTRE), -(s_fl + s_fr) / 2)
    roll_centre_rear = table_value(p, b + table_slot(1, T_ROLL_CENTRE), -(s_rl + s_rr) / 2)
    m_s = p[b + SPRUNG_MASS]
    wheelbase = p[b + WHEELBASE]
    q_b = roll_centre_front + (roll_centre_rear - roll_centre_front) * p[b + A1] / wheelbase
    qfrc[roll] += -m_s * ay * (q_b - p[b + DESIGN_ROLL_AXIS])
    # the aeroloaders: the front one on the front axle's centre line, the rear pair on the rear axle's track
    front, rear_left, rear_right = userdata[aero_at], userdata[aero_at + 1], userdata[aero_at + 2]
    qfrc[heave] += (front + rear_left + rear_right) * ct * cp
    qfrc[pitch] -= (p[b + A1] * front - (wheelbase - p[b + A1]) * (rear_left + rear_right)) * cp
    qfrc[roll] += 0.5 * p[b + TRACK + 1] * (rear_left - rear_right)
    longitudinal = (
        ax
        * (
            m_s * p[b + PITCH_CENTRE]
            + p[b + AXLE_UNSPRUNG_MASS] * p[b + UNSPRUNG_COG]
            + p[b + AXLE_UNSPRUNG_MASS + 1] * p[b + UNSPRUNG_COG + 1]
        )
        / wheelbase
    )

    road_front_sum = 0.0  # what the tyres stand on, summed per axle: the road under the floor's reference points
    road_rear_sum = 0.0
    road_rate_front_sum = 0.0
    road_rate_rear_sum = 0.0
    for i in range(4):
        j = i // 2
        right = i % 2
        travel_dof = int(p[b + QADR + 3 + i])
        s = qpos[travel_dof]
        s_left = s_fl if j == 0 else s_rl
        s_right = s_fr if j == 0 else s_rr
        roll_centre = roll_centre_front if j == 0 else roll_centre_rear
        s_rate = qvel[travel_dof]
        force = suspension_force(
            p,
            b + corner_table_slot(i),
            p[b + SPRING_MR + i],
            p[b + SPRING_PRELOAD + i],
            b + COIL_ONSET + i,
            BUMP_ONSET - COIL_ONSET,
            p[b + DAMPER_MR + i],
            s,
            s_rate,
        )
        arb = p[b + ARB_RATE + j] * (s_left - s_right) + p[b + ARB_PRELOAD + j]
        force += -arb if right else arb
        qfrc[travel_dof] -= force

        # wheel height and its Jacobian, exact in the body angles
        x = p[b + CORNER_X + i]
        y = p[b + CORNER_Y + i]
        lateral = y * sp + s * cp
        height = z - x * st + ct * lateral
        j_theta = -x * ct - st * lateral
        j_phi = ct * (y * cp - s * sp)
        j_s = ct * cp
        height_rate = qvel[heave] + j_theta * qvel[pitch] + j_phi * qvel[roll] + j_s * s_rate
        post = int(p[b + QADR + 7 + i])
        road, road_rate = tyre_base(road_input, post, i, qpos, qvel, userdata, tau)
        if j == 0:
            road_front_sum += road
            road_rate_front_sum += road_rate
        else:
            road_rear_sum += road
            road_rate_rear_sum += road_rate
        tyre = tyre_load(
            p[b + TYRE_STATIC + i],
            p[b + TYRE_K + i],
            p[b + TYRE_C + i],
            road - height,
            road_rate - height_rate,
            p[b + TYRE_LINEAR + i] > 0.5,
        )

        # load the links and unsprung masses move onto the tyre (it bypasses the springs)
        lateral_transfer = (
            ay
            * (p[b + AXLE_SPRUNG_MASS + j] * roll_centre + p[b + AXLE_UNSPRUNG_MASS + j] * p[b + UNSPRUNG_COG + j])
            / p[b + TRACK + j]
        )
        transfer = lateral_transfer if right else -lateral_transfer
        transfer += 0.5 * longitudinal if j == 1 else -0.5 * longitudinal
        wheel_force = tyre - transfer
        qfrc[heave] += wheel_force
        qfrc[pitch] += j_theta * wheel_force
        qfrc[roll] += j_phi * wheel_force
        qfrc[travel_dof] += j_s * wheel_force

        qfrc[post] += post_feed_forward(p[b + POST_KP], p[b + POST_KV], p[b + POST_MASS], i, userdata, tau)

    heave_stop_forces(p, b, qpos, qfrc)
    ride_front = floor_height(p, b, 0, z, st, ct, cp, 0.5 * road_front_sum)
    ride_rear = floor_height(p, b, 1, z, st, ct, cp, 0.5 * road_rear_sum)
    skid_plank(p, b, 0, ride_front, 0.5 * road_rate_front_sum, qvel, heave, pitch, roll, st, ct, sp, cp, qfrc)
    skid_plank(p, b, 1, ride_rear, 0.5 * road_rate_rear_sum, qvel, heave, pitch, roll, st, ct, sp, cp, qfrc)
    if p[b + AERO_MAP] > 0.5:
        aero_map_force(p, b, ride_front, ride_rear, ct, cp, userdata[UD_SPEED], qfrc, heave, pitch)


@functools.cache
def compiled_callback():
    """The IndyCar's passive-force cfunc and its ctypes pointer (:func:`replay.engine.callback.compile_passive`)."""
    return compile_passive(KIND, CAR_BLOCK, car_forces, userdata_words_per_car=AEROLOADER_WORDS)
