"""What the compiled callbacks read, word by word: the shared userdata words, ``rig_parameters``' header, each car's
block and the tables packed into it.

The rig writes the userdata words before every step (:meth:`replay.engine.rig.PostRig.controls`) and packs the
header and the cars' blocks into the model once (:func:`pack_rig`); a vehicle declares its block field by field
(:class:`BlockLayout`) and its kernel reads it at the offsets that follow.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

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
"""A corner's tables, in the order :func:`replay.engine.corner_helpers.suspension_force` reads them."""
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
