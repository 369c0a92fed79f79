"""The rig's linearised modes against an independent linear 7-DOF state-space model.

MuJoCo side: the rig at design position (every qpos, qvel, ctrl and userdata zero) with the force
callback installed, linearised by central differences of ``qacc`` (``mj_forward``) over the car's 7
coordinates (heave, pitch, roll, four travels; the posts stay put: they are ideal motion sources).
A = [[0, I], [dqacc/dq, dqacc/dv]] and its eigenvalues are the rig's modes.

Reference side, built here from the car's and the setup's numbers only (no force code of
``replay``): the paper's coordinates q = (z, theta, phi, y_fl, y_fr, y_rl, y_rr) with ABSOLUTE wheel
displacements y_i (docs/physics.md section 4), body corner z_i = z - x_i theta + y_i phi (x_i = a1 front,
-a2 rear; y_i = +-t_j / 2), travel s_i = y_i - z_i, and

    V = sum_i k_w,i s_i^2 / 2 + sum_j k_arb,j (s_lj - s_rj)^2 / 2 + sum_i k_t,i y_i^2 / 2,
    R = sum_i c_d,i s_i'^2 / 2 + sum_i c_t,i y_i'^2 / 2,
    T = (m_s z'^2 + J_y theta'^2 + J_x phi'^2 + sum_i m_u,i y_i'^2) / 2,

with k_w = coil slope x MR_s^2, k_arb = k_phi / t^2 - k_w / 2 (from k_phi = (k_w + 2 k_arb) t^2 / 2),
c_d = damper-table slope x MR_d^2. Modes: eigenvalues of [[0, I], [-M^-1 K, -M^-1 C]].

Two variants: undamped (flat zero damper, no tyre damping: 7 natural frequencies) and damped with a
symmetric linear damper (3000 N s/m at the shaft, the baseline's low-speed bump slope) and the
baseline tyre damping (14 eigenvalues, matched one to one; four are real: at this damping the rear
wheel hops are overdamped). Each within 2 %. ``pytest -s`` prints the tables. M, K and C are also
compared entry by entry in travel coordinates, which says where a mode disagreement comes from.

Found on the way: the roll mode is at 6.7 Hz, above ``BODY_BAND_HZ`` (0-5 Hz, where a race car's
heave and pitch live): Table 1's J_x = 120 kg m^2 is small for its roll stiffness. It is checked
for what it is, between the two bands.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from replay.engine import callback
from replay.engine.response import BODY_BAND_HZ, WHEEL_HOP_BAND_HZ
from replay.full_car.rig import Rig
from replay.full_car.setup import load_setup
from replay.sheets.tables import Table

TOLERANCE = 0.02
"""Relative agreement asked of every frequency / eigenvalue."""
MATRIX_TOLERANCE = 1e-3
"""Entry-wise agreement of M, K, C in travel coordinates, relative to the diagonal scale. The one known
difference is the wheels' spin inertias (4 x 0.01 kg m^2 in car.xml) that MuJoCo adds to J_x and J_y and
the point-mass model leaves out: 2e-4 of the roll entry. K and C agree to round-off."""
EPS_Q = 1e-6  # m or rad
EPS_V = 1e-6  # m/s
N = 7
BODY = ("heave", "pitch", "roll")
SYMMETRIC_DAMPER_NS_PER_M = 3000.0  # at the damper shaft, bump = rebound
BASELINE_TYRE_DAMPING_NS_PER_M = 2000.0


# -- setups -----------------------------------------------------------------------------------------


def _with_dampers(setup, damper_points, tyre_damping):
    axles = {}
    for name in ("front", "rear"):
        axle = getattr(setup, name)
        damper = Table.from_points(f"{name}.damper_force_n_vs_velocity_mps", damper_points)
        axles[name] = dataclasses.replace(axle, damper=damper, tyre_damping_ns_per_m=tyre_damping)
    return dataclasses.replace(setup, **axles)


def undamped_setup():
    """Baseline with a flat zero damper table and no tyre damping."""
    return _with_dampers(load_setup(), [[-1.0, 0.0], [1.0, 0.0]], 0.0)


def damped_setup():
    """Baseline with a symmetric linear damper and the baseline tyre damping."""
    c = SYMMETRIC_DAMPER_NS_PER_M
    return _with_dampers(load_setup(), [[-1.0, -c], [1.0, c]], BASELINE_TYRE_DAMPING_NS_PER_M)


# -- the independent reference model -----------------------------------------------------------------


def _slope_through_zero(table) -> float:
    """dy/dx of a table at x = 0, by hand from its points (the two points around zero)."""
    x, y = np.asarray(table.x), np.asarray(table.y)
    i = int(np.clip(np.searchsorted(x, 0.0, side="right") - 1, 0, x.size - 2))
    return float((y[i + 1] - y[i]) / (x[i + 1] - x[i]))


def reference_matrices(car, setup):
    """M, K, C of the linear 7-DOF model in the paper's coordinates (z, theta, phi, y_fl..y_rr)."""
    a1, a2 = car.a1_m, car.a2_m
    t1, t2 = car.track_m
    corner_x = np.array([a1, a1, -a2, -a2])
    corner_y = np.array([t1 / 2, -t1 / 2, t2 / 2, -t2 / 2])
    axle_of = (0, 0, 1, 1)
    tracks = (t1, t2)

    k_w, k_arb, c_d, k_t, c_t = [], [], [], [], []
    for j, axle in enumerate((setup.front, setup.rear)):
        wheel_rate = _slope_through_zero(axle.spring) * axle.spring_motion_ratio**2
        k_w.append(wheel_rate)
        k_arb.append(axle.roll_stiffness_nm_per_rad / tracks[j] ** 2 - wheel_rate / 2)
        c_d.append(_slope_through_zero(axle.damper) * axle.damper_motion_ratio**2)
        k_t.append(axle.tyre_stiffness_n_per_m)
        c_t.append(axle.tyre_damping_ns_per_m)

    # d s_i / d q: s_i = y_i - z + x_i theta - y_i phi
    ds = np.zeros((4, N))
    for i in range(4):
        ds[i, 0] = -1.0
        ds[i, 1] = corner_x[i]
        ds[i, 2] = -corner_y[i]
        ds[i, 3 + i] = 1.0

    M = np.diag([car.sprung_mass_kg, car.pitch_inertia_kgm2, car.roll_inertia_kgm2, *np.asarray(car.unsprung_mass_kg)])
    K = np.zeros((N, N))
    C = np.zeros((N, N))
    for i in range(4):
        j = axle_of[i]
        K += k_w[j] * np.outer(ds[i], ds[i])
        C += c_d[j] * np.outer(ds[i], ds[i])
        K[3 + i, 3 + i] += k_t[j]
        C[3 + i, 3 + i] += c_t[j]
    for j in range(2):
        roll_travel = ds[2 * j] - ds[2 * j + 1]  # d (s_left - s_right) / dq
        K += k_arb[j] * np.outer(roll_travel, roll_travel)
    return M, K, C


def state_matrix(M, K, C):
    inv = np.linalg.inv(M)
    return np.block([[np.zeros((N, N)), np.eye(N)], [-inv @ K, -inv @ C]])


def travel_to_absolute(car) -> np.ndarray:
    """G with q_paper = G q_rig: y_i = z_i + s_i, z_i = z - x_i theta + y_i phi."""
    G = np.eye(N)
    for i in range(4):
        G[3 + i, 0] = 1.0
        G[3 + i, 1] = -car.corner_x_m[i]
        G[3 + i, 2] = car.corner_y_m[i]
    return G


# -- the rig, linearised --------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Linearised:
    A: np.ndarray  # (14, 14), rig coordinates (z, theta, phi, s_fl..s_rr)
    M: np.ndarray  # (7, 7), MuJoCo's mass matrix of the car's dofs
    dqacc_dq: np.ndarray
    dqacc_dv: np.ndarray


def linearise(rig: Rig, callbacks) -> Linearised:
    """The rig's car 0 linearised at design position by central differences of mj_forward's qacc, with ``callbacks``
    ((passive, control), :meth:`replay.engine.rig.PostRig.callbacks`) installed: the heave inerters' control callback
    too."""
    model = rig.model
    data = mujoco.MjData(model)
    dofs = rig.qadr[0, :N]
    # every joint here is a slide or hinge: qpos and dof addresses coincide
    assert np.array_equal(dofs, [model.joint(int(model.dof_jntid[d])).qposadr[0] for d in dofs])

    def qacc(dq=None, dv=None):
        data.qpos[:] = 0.0
        data.qvel[:] = 0.0
        data.ctrl[:] = 0.0
        data.userdata[:] = 0.0
        data.time = 0.0
        if dq is not None:
            data.qpos[dofs] += dq
        if dv is not None:
            data.qvel[dofs] += dv
        mujoco.mj_forward(model, data)
        return data.qacc[dofs].copy()

    with callback.installed(*callbacks):
        at_rest = qacc()
        dq = np.zeros((N, N))
        dv = np.zeros((N, N))
        for k in range(N):
            e = np.zeros(N)
            e[k] = EPS_Q
            dq[:, k] = (qacc(dq=e) - qacc(dq=-e)) / (2 * EPS_Q)
            e[k] = EPS_V
            dv[:, k] = (qacc(dv=e) - qacc(dv=-e)) / (2 * EPS_V)
        qacc()
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
    # design position is an equilibrium (springs preloaded for the static corner loads)
    assert np.max(np.abs(at_rest)) < 1e-6, f"design position is not at rest: qacc = {at_rest}"
    A = np.block([[np.zeros((N, N)), np.eye(N)], [dq, dv]])
    return Linearised(A, full[np.ix_(dofs, dofs)], dq, dv)


# -- modes ------------------------------------------------------------------------------------------------


def modes(A: np.ndarray):
    """Eigenvalues with Im >= 0 (one of each conjugate pair), their position eigenvectors, sorted by |lambda|."""
    values, vectors = np.linalg.eig(A)
    keep = values.imag >= -1e-9
    values, vectors = values[keep], vectors[:N, keep]
    order = np.argsort(np.abs(values))
    return values[order], vectors[:, order]


def label(vector: np.ndarray, M_paper: np.ndarray) -> str:
    """Name a mode from its eigenvector in paper coordinates by where its kinetic energy sits."""
    energy = np.real(np.conj(vector) * (M_paper @ vector))
    energy = energy / energy.sum()
    body = energy[:3].sum()
    if body > 0.5:
        return BODY[int(np.argmax(energy[:3]))]
    front = energy[3:5].sum() >= energy[5:7].sum()
    left, right = (vector[3], vector[4]) if front else (vector[5], vector[6])
    in_phase = np.real(left * np.conj(right)) > 0
    return f"{'front' if front else 'rear'} hop {'in phase' if in_phase else 'anti-phase'}"


def hz(value) -> float:
    return float(abs(value) / (2 * np.pi))


def matched(mj_values, ref_values) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (mj, ref) that minimise the total distance between the two sets of eigenvalues."""
    cost = np.abs(np.asarray(mj_values)[:, None] - np.asarray(ref_values)[None, :])
    return linear_sum_assignment(cost)


def matrices_report(lin: Linearised, car, M_ref, K_ref, C_ref) -> str:
    """Both sides' M, K, C in the rig's travel coordinates (q_paper = G q_rig), for failure messages."""
    G = travel_to_absolute(car)
    M_ref_t, K_ref_t, C_ref_t = (G.T @ X @ G for X in (M_ref, K_ref, C_ref))
    K_mj = -lin.M @ lin.dqacc_dq
    C_mj = -lin.M @ lin.dqacc_dv
    with np.printoptions(precision=5, suppress=False, linewidth=200):
        return (
            f"\nM mujoco (mj_fullM):\n{lin.M}\nM reference (travel coords):\n{M_ref_t}"
            f"\nK mujoco (-M dqacc/dq):\n{K_mj}\nK reference:\n{K_ref_t}"
            f"\nC mujoco (-M dqacc/dv):\n{C_mj}\nC reference:\n{C_ref_t}"
        )


# -- fixtures -------------------------------------------------------------------------------------------


CALLBACKS = ("compiled", "python")


def _callbacks(rig: Rig, which: str):
    return rig.callbacks(compiled=which == "compiled")


@pytest.fixture(scope="module")
def undamped():
    rig = Rig([undamped_setup()])
    return rig, {which: linearise(rig, _callbacks(rig, which)) for which in CALLBACKS}


@pytest.fixture(scope="module")
def damped():
    rig = Rig([damped_setup()])
    return rig, {which: linearise(rig, _callbacks(rig, which)) for which in CALLBACKS}


# -- tests ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("which", CALLBACKS)
def test_undamped_natural_frequencies_match_reference(undamped, which):
    rig, lins = undamped
    lin = lins[which]
    car, setup = rig.car, rig.setups[0]
    M_ref, K_ref, C_ref = reference_matrices(car, setup)
    assert np.all(C_ref == 0.0)
    G = travel_to_absolute(car)

    mj_values, mj_vectors = modes(lin.A)
    ref_values, ref_vectors = modes(state_matrix(M_ref, K_ref, C_ref))
    assert mj_values.size == ref_values.size == N, (mj_values, ref_values)
    # undamped: purely imaginary eigenvalues on both sides
    assert np.all(np.abs(ref_values.real) <= 1e-9 * np.abs(ref_values))
    assert np.all(np.abs(mj_values.real) <= 1e-4 * np.abs(mj_values)), mj_values

    mj_hz = np.sort([hz(v) for v in mj_values])
    ref_hz = np.sort([hz(v) for v in ref_values])
    ref_labels = [label(v, M_ref) for v in ref_vectors.T]  # already in frequency order
    mj_labels = [label(G @ v, M_ref) for v in mj_vectors.T]
    error = np.abs(mj_hz - ref_hz) / ref_hz

    lines = [
        f"undamped natural frequencies ({which} callback)",
        f"{'mode':<22}{'mujoco Hz':>11}{'ref Hz':>11}{'err':>10}",
    ]
    for name, name_mj, f_mj, f_ref, e in zip(ref_labels, mj_labels, mj_hz, ref_hz, error, strict=True):
        mark = "" if name == name_mj else f"  (mujoco: {name_mj})"
        lines.append(f"{name:<22}{f_mj:11.4f}{f_ref:11.4f}{e:10.2e}{mark}")
    table = "\n".join(lines)
    print("\n" + table)

    assert sorted(ref_labels) == sorted([*BODY, *HOPS]), table
    assert mj_labels == ref_labels, table
    assert np.all(error < TOLERANCE), table + matrices_report(lin, car, M_ref, K_ref, C_ref)


@pytest.mark.parametrize("which", CALLBACKS)
def test_damped_eigenvalues_match_reference(damped, which):
    rig, lins = damped
    lin = lins[which]
    car, setup = rig.car, rig.setups[0]
    M_ref, K_ref, C_ref = reference_matrices(car, setup)
    assert np.all(np.diag(C_ref)[3:] > 0)
    G = travel_to_absolute(car)

    mj_all = np.linalg.eigvals(lin.A)
    ref_all = np.linalg.eigvals(state_matrix(M_ref, K_ref, C_ref))
    assert mj_all.size == ref_all.size == 2 * N
    rows, cols = matched(mj_all, ref_all)
    error = np.abs(mj_all[rows] - ref_all[cols]) / np.abs(ref_all[cols])

    # table of the upper half plane, labelled from the reference eigenvectors
    ref_values, ref_vectors = modes(state_matrix(M_ref, K_ref, C_ref))
    mj_values, mj_vectors = modes(lin.A)
    lines = [
        f"damped eigenvalues ({which} callback; symmetric damper {SYMMETRIC_DAMPER_NS_PER_M:g} N s/m at the shaft, "
        f"tyre {BASELINE_TYRE_DAMPING_NS_PER_M:g} N s/m)",
        f"{'mode':<22}{'mujoco lambda 1/s':>24}{'ref lambda 1/s':>24}{'|l|/2pi':>9}{'zeta':>7}{'err':>10}",
    ]
    for v, vec in zip(ref_values, ref_vectors.T, strict=True):
        k = int(np.argmin(np.abs(mj_values - v)))
        e = abs(mj_values[k] - v) / abs(v)
        name, name_mj = label(vec, M_ref), label(G @ mj_vectors[:, k], M_ref)
        mark = "" if name == name_mj else f"  (mujoco: {name_mj})"
        lines.append(
            f"{name:<22}{mj_values[k]:>24.3f}{v:>24.3f}{hz(v):9.3f}{-v.real / abs(v):7.3f}{e:10.2e}"
            + (" (real: overdamped)" if abs(v.imag) < 1e-9 else "")
            + mark
        )
    table = "\n".join(lines)
    print("\n" + table)

    assert np.all(error < TOLERANCE), table + matrices_report(lin, car, M_ref, K_ref, C_ref)


@pytest.mark.parametrize("variant", ["undamped", "damped"])
def test_matrices_match_reference_in_travel_coordinates(request, variant):
    """Where a mode disagreement would come from: M, K, C side by side (q_paper = G q_rig)."""
    rig, lins = request.getfixturevalue(variant)
    car = rig.car
    M_ref, K_ref, C_ref = reference_matrices(car, rig.setups[0])
    G = travel_to_absolute(car)
    for which, lin in lins.items():
        report = f"({variant}, {which} callback)" + matrices_report(lin, car, M_ref, K_ref, C_ref)
        for name, mj, ref in (
            ("M", lin.M, G.T @ M_ref @ G),
            ("K", -lin.M @ lin.dqacc_dq, G.T @ K_ref @ G),
            ("C", -lin.M @ lin.dqacc_dv, G.T @ C_ref @ G),
        ):
            # each entry against the geometric mean of its row's and column's diagonal (scale-free)
            scale = np.sqrt(np.outer(np.abs(np.diag(ref)), np.abs(np.diag(ref))))
            scale = np.where(scale > 0, scale, 1.0)
            worst = float(np.max(np.abs(mj - ref) / scale))
            assert worst < MATRIX_TOLERANCE, f"{name} differs by {worst:.3g} of its diagonal scale {report}"


HOPS = tuple(f"{axle} hop {phase}" for axle in ("front", "rear") for phase in ("in phase", "anti-phase"))


def reference_natural_frequencies_hz(setup) -> dict[str, float]:
    """Undamped natural frequency of each labelled mode of the reference model (M, K only)."""
    car = Rig([setup]).car
    M, K, _ = reference_matrices(car, setup)
    values, vectors = modes(state_matrix(M, K, np.zeros((N, N))))
    return {label(v, M): hz(value) for value, v in zip(values, vectors.T, strict=True)}


@pytest.mark.parametrize(
    "mode",
    [
        "heave",
        "pitch",
        *HOPS,
    ],
)
def test_reference_modes_lie_in_named_bands(mode):
    """Heave and pitch sit in BODY_BAND_HZ, the wheel hops in WHEEL_HOP_BAND_HZ."""
    frequencies = reference_natural_frequencies_hz(load_setup())
    assert sorted(frequencies) == sorted([*BODY, *HOPS]), frequencies
    low, high = WHEEL_HOP_BAND_HZ if mode in HOPS else BODY_BAND_HZ
    f = frequencies[mode]
    assert low < f < high, f"{mode} at {f:.2f} Hz is outside the band {low}-{high} Hz"


def test_roll_mode_sits_between_the_body_and_wheel_hop_bands():
    """J_x = 120 kg m^2 on k_phi = 5568 N m/deg (in series with the tyres) rolls at about 6.7 Hz."""
    f = reference_natural_frequencies_hz(load_setup())["roll"]
    assert BODY_BAND_HZ[1] < f < WHEEL_HOP_BAND_HZ[0], f
