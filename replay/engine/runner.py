"""The runner: several rigs stepped at once in ``mujoco.rollout``'s threads, surviving a car that diverges.

MuJoCo resets the WHOLE ``mjData`` when one acceleration goes bad, so one car would poison every
other car of its model. :func:`rollout_rigs` steps in time chunks; after each chunk every car is
checked (MuJoCo's warnings, a reset clock, non-finite or absurd coordinates); a car that failed is
held still from the start of that chunk (:meth:`replay.engine.rig.PostRig.hold`) and the chunk is run again.
Cars do not interact, so the others come out bit for bit as if it had never been there. The rigs of
one call are of one vehicle, whose compiled callback is installed for the call.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Protocol

import mujoco
import numpy as np
from mujoco import rollout

from replay.engine import callback


class SteppedRig(Protocol):
    """What the runner needs of a rig of cars (every vehicle's :class:`replay.engine.rig.PostRig` is one): its
    model, its callbacks, where each car's coordinates are and how its state is checked, and holding a car still."""

    model: mujoco.MjModel
    prefixes: tuple[str, ...]

    @property
    def n_cars(self) -> int: ...

    @property
    def timestep_s(self) -> float: ...

    @property
    def car_qadr(self) -> np.ndarray: ...

    def callbacks(self, *, compiled: bool = True) -> tuple: ...

    def check_state(self, qpos: np.ndarray, qvel: np.ndarray) -> dict[int, tuple[int, str]]: ...

    def hold(self, car: int) -> None: ...

    def release(self) -> None: ...


CHUNK_STEPS = 5000
"""Steps per rollout call: bounds the control array's memory, paces the progress bar, and is how far back a
diverged car's neighbours are rerun."""
BAD_STATE_WARNINGS = {
    mujoco.mjtWarning.mjWARN_BADQPOS: "position",
    mujoco.mjtWarning.mjWARN_BADQVEL: "velocity",
    mujoco.mjtWarning.mjWARN_BADQACC: "acceleration",
}
"""The warnings with which MuJoCo resets the whole mjData, and what each found bad."""
CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_USERDATA
"""What a row of :meth:`replay.engine.rig.PostRig.controls` sets: the actuators' controls and the callback's
userdata."""


class DivergedError(RuntimeError):
    """The integration blew up (MuJoCo reset the data); the message names the car and the time."""


@dataclasses.dataclass(frozen=True)
class Divergence:
    """A car whose integration failed: from ``time_s`` on it is held still and its states mean nothing.

    Attributes:
        car: index of the car in its rig.
        time_s: the first output time at which it was found bad, s.
        reason: what was found, e.g. ``"fl_travel = 0.31 m, beyond ±0.25"``.
    """

    car: int
    time_s: float
    reason: str


def rollout_rigs(
    rigs: Sequence[SteppedRig],
    controls: Sequence[np.ndarray],
    initial_states: Sequence[np.ndarray],
    *,
    threads: int = 1,
    compiled: bool = True,
    hold_diverged: bool = True,
    progress: Callable[[int], None] | None = None,
) -> list[tuple[np.ndarray, np.ndarray, dict[int, Divergence]]]:
    """Step several rigs (same size signature: as many cars each) through their controls, ``threads`` at a time.

    Args:
        rigs: the rigs; their models go to one ``mujoco.rollout`` call per time chunk.
        controls: per rig, (n_steps, nu + nuserdata) (:meth:`replay.engine.rig.PostRig.controls`), all of the same
        length. initial_states: per rig, the full physics state at t = 0
        (:meth:`replay.engine.rig.PostRig.initial_state`). threads: ``mujoco.rollout`` threads (one ``MjData`` each);
        the compiled callback needs no GIL. compiled: the numba callback (else the plain-Python reference: one rig, no
        holding). hold_diverged: hold a car that diverges still (:meth:`replay.engine.rig.PostRig.hold`) and go on;
        False raises
            :class:`DivergedError` instead. Either way MuJoCo's warnings are silenced: the divergence says what
            went wrong, in one line.
        progress: called with the number of steps done after each chunk.
    Returns:
        per rig: qpos and qvel, each (n_steps, nq), row 0 the initial state, and car -> :class:`Divergence` for
        the cars held; a held car's rows from the start of the chunk in which it diverged are its held state.
    """
    if not compiled and (hold_diverged or len(rigs) > 1):
        raise ValueError("compiled: the plain-Python callback serves one rig and cannot hold a car; use compiled=True")
    kinds = {type(rig).KIND for rig in rigs}
    if len(kinds) > 1:
        raise ValueError(f"rigs: expected rigs of one vehicle (one callback serves a rollout), got kinds {kinds}")
    n_steps, nq = controls[0].shape[0], rigs[0].model.nq
    states = np.array(initial_states, dtype=float)
    out = [(np.empty((n_steps, nq)), np.empty((n_steps, nq)), {}) for _ in rigs]
    for (qpos, qvel, _), state in zip(out, states, strict=True):
        qpos[0], qvel[0] = state[1 : 1 + nq], state[1 + nq : 1 + 2 * nq]
    datas = [mujoco.MjData(rigs[0].model) for _ in range(max(1, min(threads, len(rigs))))]
    for rig in rigs:
        rig.release()
    with callback.warnings_silenced(), callback.installed(*rigs[0].callbacks(compiled=compiled)):
        for start in range(0, n_steps - 1, CHUNK_STEPS):
            stop = min(start + CHUNK_STEPS, n_steps - 1)
            pending = list(range(len(rigs)))
            while pending:
                chunk = [controls[b][start:stop] for b in pending]
                result, reset = _step_chunk([rigs[b] for b in pending], chunk, states[pending], datas, start)
                again = []
                for i, b in enumerate(pending):
                    found = _divergences(rigs[b], result[i], start, reset[i], chunk[i], states[b])
                    if not found:
                        qpos, qvel, _ = out[b]
                        qpos[start + 1 : stop + 1] = result[i, :, 1 : 1 + nq]
                        qvel[start + 1 : stop + 1] = result[i, :, 1 + nq : 1 + 2 * nq]
                        states[b] = result[i, -1]
                        continue
                    if not hold_diverged:
                        car, divergence = next(iter(found.items()))
                        raise DivergedError(
                            f"car {car} ({rigs[b].prefixes[car]}) diverged at t = {divergence.time_s:.3f} s: "
                            f"{divergence.reason}"
                        )
                    for car, divergence in found.items():
                        out[b][2][car] = divergence
                        rigs[b].hold(car)
                        states[b, 1 + rigs[b].car_qadr[car]] = 0.0
                        states[b, 1 + nq + rigs[b].car_qadr[car]] = 0.0
                    again.append(b)
                pending = again
            if progress:
                progress(stop - start)
    return out


def _step_chunk(rigs: list[SteppedRig], chunk: list[np.ndarray], states: np.ndarray, datas, start: int):
    """One chunk of ``rigs`` in one ``mujoco.rollout`` call from ``states``: the states it gives (n_rigs, n, nstate),
    and per rig the first row at which MuJoCo reset its data (None where it did not)."""
    for data in datas:
        data.warning.number[:] = 0
    models = [rig.model for rig in rigs]
    result, _ = rollout.rollout(models, datas[: len(rigs)], states, np.array(chunk), control_spec=CONTROL_SPEC)
    warned = any(data.warning[w].number for data in datas for w in BAD_STATE_WARNINGS)
    reset = [_reset_row(result[i], start, rig.timestep_s) for i, rig in enumerate(rigs)]
    if warned and all(row is None for row in reset):
        reset = [0] * len(rigs)  # a reset that left no trace in the clock: look at every rig
    return result, reset


def _reset_row(states: np.ndarray, start: int, dt_s: float) -> int | None:
    """First row of a chunk's states (n, nstate) whose clock is not where it should be (MuJoCo reset the data)."""
    expected = (start + 1 + np.arange(states.shape[0])) * dt_s
    off = np.flatnonzero(~(np.abs(states[:, 0] - expected) < 0.5 * dt_s))
    return int(off[0]) if off.size else None


def _divergences(
    rig: SteppedRig, states, start: int, reset: int | None, control, initial_state
) -> dict[int, Divergence]:
    """Cars that diverged in one chunk of a rig's rollout (states (n, nstate)), with when and why.

    Rows before a reset are checked against :meth:`replay.engine.rig.PostRig.check_state`; a reset is pinned on its car
    by stepping the chunk again alone and reading which degree of freedom MuJoCo's warning names.
    """
    dt, nq = rig.timestep_s, rig.model.nq
    rows = slice(None, reset)
    found = {
        car: Divergence(car, (start + 1 + row) * dt, reason)
        for car, (row, reason) in rig.check_state(states[rows, 1 : 1 + nq], states[rows, 1 + nq : 1 + 2 * nq]).items()
    }
    if reset is None:
        return found
    data = mujoco.MjData(rig.model)
    alone, _ = rollout.rollout(rig.model, data, initial_state[None], control[None], control_spec=CONTROL_SPEC)
    for warning, what in BAD_STATE_WARNINGS.items():
        if data.warning[warning].number:
            dof = data.warning[warning].lastinfo
            name = rig.model.joint(rig.model.dof_jntid[dof]).name
            car = next(k for k, prefix in enumerate(rig.prefixes) if name.startswith(prefix))
            row = _reset_row(alone[0], start, dt)
            time_s = (start + 1 + (row or 0)) * dt
            joint = name.removeprefix(rig.prefixes[car])
            reason = f"MuJoCo found a bad {what} of {joint} and reset the model"
            if car not in found or found[car].time_s > time_s:
                found[car] = Divergence(car, time_s, reason)
            break
    if not found and _reset_row(alone[0], start, dt) is not None:
        raise DivergedError(
            f"MuJoCo reset a rig of {rig.n_cars} cars at t = {(start + reset) * dt:.3f} s, naming no car"
        )
    return found
