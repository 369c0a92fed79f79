"""An axle's optional heave (third) element and corner inerters on a setup sheet (docs/physics.md section 4b):
the element's keys (``heave_*``), validated with the heave damper's share of each wheel's damping.
"""

from __future__ import annotations

import dataclasses

from replay.sheets.corner_setup import steepest_wheel_damping_ns_per_m
from replay.sheets.limits import WHEEL_DAMPING_MAX_NS_PER_M
from replay.sheets.sheet import SetupError, sheet_curve, sheet_number
from replay.sheets.tables import Table


@dataclasses.dataclass(frozen=True)
class HeaveSetup:
    """An axle's third (heave) element on its mean travel s_h = (s_left + s_right) / 2 (docs/physics.md section 4b).

    Its compression is x = MR s_h. Attributes:
        motion_ratio: MR, heave-element travel / mean wheel travel.
        spring_rate_n_per_m, damping_ns_per_m: the linear third spring and damper, at the element.
        bump_stop: force at the element vs its compression, zero below its first point (the packer gap); or None.
        inerter_kg: the heave inerter b_3 on the element's own travel x, at the element (0: none).
    """

    motion_ratio: float = 1.0
    spring_rate_n_per_m: float = 0.0
    damping_ns_per_m: float = 0.0
    bump_stop: Table | None = None
    inerter_kg: float = 0.0

    def to_dict(self) -> dict:
        """The element's keys of an axle's section (TOML-ready); the inerter's only where there is one."""
        out = {f"heave_{key}": getattr(self, key) for key in _HEAVE_SCALARS}
        if self.bump_stop is not None:
            out[HEAVE_STOP_KEY] = self.bump_stop.points()
        if self.inerter_kg > 0:
            out["heave_inerter_kg"] = self.inerter_kg
        return out


INERTER_KEYS = ("inerter_kg", "inerter_motion_ratio")
_HEAVE_SCALARS = ("motion_ratio", "spring_rate_n_per_m", "damping_ns_per_m")  # each "heave_" + this, always written
_HEAVE_READ = (*_HEAVE_SCALARS, "inerter_kg")
HEAVE_STOP_KEY = "heave_bump_stop_force_n_vs_compression_m"
HEAVE_KEYS = (*(f"heave_{key}" for key in _HEAVE_READ), HEAVE_STOP_KEY)
HEAVE_AND_INERTER_KEYS = (*INERTER_KEYS, *HEAVE_KEYS)
"""An axle section's optional keys that this module reads (absent: none)."""


def heave_and_inerter_fields(source: str, axle_name: str, data: dict, corner: dict) -> dict:
    """The axle's optional corner inerters and heave element (docs/physics.md section 4b), validated: the heave
    stop sits outside design, and the heave damper's share in an axle's wheel hop keeps the wheel damping within
    what the integrator takes."""
    fields = {key: sheet_number(source, f"{axle_name}.{key}", data[key]) for key in INERTER_KEYS if key in data}
    if not any(key in data for key in HEAVE_KEYS):
        return fields
    heave = {
        key: sheet_number(source, f"{axle_name}.heave_{key}", data[f"heave_{key}"])
        for key in _HEAVE_READ
        if f"heave_{key}" in data
    }
    if HEAVE_STOP_KEY in data:
        stop = sheet_curve(source, f"{axle_name}.{HEAVE_STOP_KEY}", data[HEAVE_STOP_KEY], "linear")
        if stop.x[0] < 0 or stop.y[0] != 0 or not stop.is_monotone_increasing():
            raise SetupError(
                f"{source}: {axle_name}.{HEAVE_STOP_KEY}: expected a first point [packer gap >= 0, 0] and y never "
                f"falling, got [{stop.x[0]:g}, {stop.y[0]:g}] first and y = {stop.y.tolist()}"
            )
        heave["bump_stop"] = stop
    element = HeaveSetup(**heave)
    corner_n_s_per_m = steepest_wheel_damping_ns_per_m(corner)
    # in an axle's in-phase hop each wheel carries half the heave damper's rate at the wheel, c MR^2 / 2
    heave_n_s_per_m = element.damping_ns_per_m * element.motion_ratio**2 / 2
    if corner_n_s_per_m + corner["tyre_damping_ns_per_m"] + heave_n_s_per_m > WHEEL_DAMPING_MAX_NS_PER_M:
        raise SetupError(
            f"{source}: {axle_name}.heave_damping_ns_per_m: expected at most {WHEEL_DAMPING_MAX_NS_PER_M:g} N s/m of "
            f"damping at each wheel in heave with the damper's and the tyre's, got {heave_n_s_per_m:.4g} "
            f"(heave_damping_ns_per_m x heave_motion_ratio^2 / 2) + {corner_n_s_per_m:.4g} + "
            f"{corner['tyre_damping_ns_per_m']:g}"
        )
    return {**fields, "heave": element}
