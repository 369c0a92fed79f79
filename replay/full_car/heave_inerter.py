"""The IndyCar's heave inerters: its control callback and the kernel it runs (:func:`heave_inerter_forces`).

An inerter's force is a mass times the acceleration, which the passive callback cannot know: MuJoCo calls the
control callback once the passive and bias forces are known and the mass matrix is factorised, and it adds the
force that makes MuJoCo's acceleration that of the car with their mass (docs/physics.md section 4b). It reads the
inerters from the car's block (:data:`replay.full_car.kernel.CAR_BLOCK`).
"""

from __future__ import annotations

import functools

import numba

from replay.engine.blocks import HEADER
from replay.engine.callback import compile_control
from replay.engine.mujoco_access import free_stack, half_solve_tree, mark_stack, stack_doubles
from replay.full_car.kernel import HEAVE_INERTER, HEAVE_MR, HELD, KIND, N_CAR_DOF, QADR


@numba.njit
def has_heave_inerters(p, b):
    """Whether the car whose block starts at ``p[b]`` has a heave inerter and moves (is not held)."""
    return p[b + HELD] < 0.5 and (p[b + HEAVE_INERTER] > 0.0 or p[b + HEAVE_INERTER + 1] > 0.0)


@numba.njit
def heave_inerter_forces(data, p, n_cars, block_size, qfrc_passive, qfrc_bias, qfrc_applied, factor):
    """Add each car's heave-inerter forces -C lambda to ``qfrc_passive``, so that MuJoCo's M^-1 of the summed forces
    is the acceleration of the car with them (docs/physics.md section 4b).

    Axle j's inerter b_j acts on x_j = c_j . q, c_j = MR_j / 2 on its two travels: the true mass matrix is
    M + C B C^T and, with f = qfrc_passive - qfrc_bias + qfrc_applied (no actuator acts on a car's dofs), the
    inerters' forces are lambda = B C^T qacc, which solve (I + B A) lambda = B g with A = C^T M^-1 C and
    g = C^T M^-1 f (Woodbury): 2 x 2 per car. M is block-diagonal over the cars' trees, so A and g come from the
    car's own rows of MuJoCo's factorisation of M (:func:`replay.engine.mujoco_access.half_solve_tree`)."""
    moving = False
    for c in range(n_cars):
        moving = moving or has_heave_inerters(p, HEADER + c * block_size)
    if not moving:
        return
    mark_stack(data)
    work = stack_doubles(data, 3 * N_CAR_DOF)  # f, the front column, the rear column on the car's dofs
    for c in range(n_cars):
        b = HEADER + c * block_size
        if not has_heave_inerters(p, b):
            continue
        first = int(p[b + QADR])  # the car's dofs are first .. first + 6 (pack_car checks)
        if first < 0 or first + N_CAR_DOF > qfrc_passive.size:
            continue  # a block naming dofs the model does not have: nothing past its arrays is touched
        for i in range(N_CAR_DOF):
            dof = first + i
            work[i] = qfrc_passive[dof] - qfrc_bias[dof] + qfrc_applied[dof]
            work[N_CAR_DOF + i] = 0.0
            work[2 * N_CAR_DOF + i] = 0.0
        for j in range(2):
            half = 0.5 * p[b + HEAVE_MR + j]
            work[(1 + j) * N_CAR_DOF + 3 + 2 * j] = half
            work[(1 + j) * N_CAR_DOF + 4 + 2 * j] = half
        half_solve_tree(factor, first, N_CAR_DOF, work)
        # g_j = c_j . M^-1 f and A_jk = c_j . M^-1 c_k as sums of (L^-T u)_i (L^-T v)_i / D_i
        diag_inv = factor[1]
        g_f = g_r = a_ff = a_fr = a_rr = 0.0
        for i in range(N_CAR_DOF):
            f_i, front_i, rear_i = work[i], work[N_CAR_DOF + i], work[2 * N_CAR_DOF + i]
            weight = diag_inv[first + i]
            g_f += front_i * weight * f_i
            g_r += rear_i * weight * f_i
            a_ff += front_i * weight * front_i
            a_fr += front_i * weight * rear_i
            a_rr += rear_i * weight * rear_i
        a_rf = a_fr
        b_f, b_r = p[b + HEAVE_INERTER], p[b + HEAVE_INERTER + 1]
        m_ff, m_fr, m_rf, m_rr = 1.0 + b_f * a_ff, b_f * a_fr, b_r * a_rf, 1.0 + b_r * a_rr
        determinant = m_ff * m_rr - m_fr * m_rf  # >= 1: B C^T M^-1 C has no negative eigenvalue
        front_n = (b_f * g_f * m_rr - m_fr * b_r * g_r) / determinant
        rear_n = (m_ff * b_r * g_r - m_rf * b_f * g_f) / determinant
        for side in range(2):
            qfrc_passive[first + 3 + side] -= 0.5 * p[b + HEAVE_MR] * front_n
            qfrc_passive[first + 5 + side] -= 0.5 * p[b + HEAVE_MR + 1] * rear_n
    free_stack(data)


@functools.cache
def compiled_control():
    """The IndyCar's heave-inerter control cfunc and its ctypes pointer
    (:func:`replay.engine.callback.compile_control`)."""
    return compile_control(KIND, heave_inerter_forces)
