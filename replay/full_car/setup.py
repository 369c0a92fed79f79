"""Setup sheets: the adjustable part of the car, read from and written to TOML, validated on load.

A sheet has the scalars (COG height h, pitch-centre height b), per axle the roll stiffness and the
characteristic curves as ``[[x, y], ...]`` tables (coil spring, bump and rebound stops, damper,
roll-centre height), the tyre, optionally its corner inerters and a heave element, and optionally an
aero map. ``replay/full_car/setups/baseline.toml`` is the documented baseline. Every error names the file and
the key, what was expected and what came in. Roll stiffness is entered in N m/deg and stored in N m/rad.

Every quantity has a race car's range, stated once in :mod:`replay.sheets.limits` (tabled in docs/inputs.md): a
value outside it is refused before it can reach the integrator, where it would diverge or overflow far
from the key that caused it. A sheet's ``name`` becomes part of output file names, so it must be a plain
file name (:data:`replay.sheets.limits.SAFE_NAME`), never a path.

This module holds the sheet as a whole and its axles; each optional section's reading is its own module, imported
here: the corner keys and per-corner sections (:mod:`replay.sheets.corner_setup`), the heave element and inerters
(:mod:`replay.sheets.heave`), the aerodynamics (:mod:`replay.sheets.aero_map`), and what every section's reading shares
(:mod:`replay.sheets.sheet`).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import tomli_w

from replay.conventions import AXLES
from replay.files import write_atomically
from replay.full_car.car import Car
from replay.sheets.aero_map import AERO_MAP_MAX_POINTS as AERO_MAP_MAX_POINTS
from replay.sheets.aero_map import Aero, AeroMap, aero_from_dict
from replay.sheets.corner_setup import CORNER_SECTIONS, CornerOverride, CornerSetup, corner_fields, corner_overrides
from replay.sheets.heave import HEAVE_AND_INERTER_KEYS, HeaveSetup, heave_and_inerter_fields
from replay.sheets.limits import CURVE_RANGES, RANGES
from replay.sheets.limits import SAFE_NAME as SAFE_NAME
from replay.sheets.sheet import (
    SetupError,
    check_keys,
    check_model,
    leaves,
    name_and_description,
    read_sheet,
    sheet_curve,
    sheet_number,
)
from replay.sheets.tables import Table

SETUPS_DIR = Path(__file__).resolve().parent / "setups"
BASELINE = SETUPS_DIR / "baseline.toml"


def springs_roll_stiffness_nm_per_rad(spring_wheel_rate_n_per_m, track_m: float):
    """Roll stiffness of an axle's springs alone, k_w t^2 / 2 (docs/physics.md section 4): the least k_phi a
    setup can ask for, since the anti-roll bar adds 2 k_arb t^2 / 2 and its rate cannot be negative."""
    return spring_wheel_rate_n_per_m * track_m**2 / 2


def check_floor_above_road(source: str, key: str, cog_height_m: float, car: Car, error: type = SetupError) -> None:
    """Raise ``error`` naming ``key`` unless, at COG height ``cog_height_m``, ``car``'s floor lies above the road at
    rest at both aero reference points: a static ride height h - floor_below_cog_m > 0 on each axle. A car standing
    on its floor is no car the rig models (it has no floor contact): its ride heights and aero would mean nothing."""
    for axle_name, floor_m in zip(AXLES, car.floor_below_cog_m, strict=True):
        ride_height_m = cog_height_m - floor_m
        if not ride_height_m > 0:
            raise error(
                f"{source}: {key}: {cog_height_m:g} m puts the floor at or below the road at rest at the {axle_name} "
                f"axle (static ride height {ride_height_m * 1e3:.1f} mm: {car.source}: {axle_name}.floor_below_cog_m "
                f"= {floor_m:g} m); expected a COG height above {max(car.floor_below_cog_m):g} m"
            )


@dataclasses.dataclass(frozen=True)
class AxleSetup(CornerSetup):
    """One axle's setup: both corners alike, plus what only an axle has.

    Attributes:
        roll_stiffness_nm_per_rad: k_phi of the axle (springs plus anti-roll bar).
        roll_centre: roll-centre height above the ground vs axle ride-height change (m vs m).
        inerter_kg, inerter_motion_ratio: each corner's inerter between body and wheel, b at the inerter and
            its travel / wheel travel (b MR^2 at the wheel); 0: none.
        heave: the axle's third element (:class:`HeaveSetup`), or None.
        arb_preload_n: the anti-roll bar's force at level travel, N at the wheel, > 0 loading the left wheel (the
            wedge).
    """

    roll_stiffness_nm_per_rad: float
    roll_centre: Table
    inerter_kg: float = 0.0
    inerter_motion_ratio: float = 1.0
    heave: HeaveSetup | None = None
    arb_preload_n: float = 0.0

    @property
    def inerter_wheel_kg(self) -> float:
        """The corner inerter at the wheel, b MR^2 (the travel joint's armature)."""
        return self.inerter_kg * self.inerter_motion_ratio**2

    def arb_wheel_rate_n_per_m(self, track_m: float) -> float:
        """Anti-roll-bar wheel rate that realises k_phi: k_phi = (k_w + 2 k_arb) t^2 / 2 (may be negative)."""
        return self.roll_stiffness_nm_per_rad / track_m**2 - self.spring_wheel_rate_n_per_m / 2

    def to_dict(self) -> dict:
        return {
            "roll_stiffness_nm_per_deg": math.radians(self.roll_stiffness_nm_per_rad),
            **super().to_dict(),
            _ROLL_CENTRE_KEY: self.roll_centre.points(),
            **self._optional_dict(),
        }

    def _optional_dict(self) -> dict:
        """The optional keys, written only where they set something: a sheet without them round-trips unchanged."""
        out = {_ARB_PRELOAD_KEY: self.arb_preload_n} if self.arb_preload_n else {}
        if self.inerter_kg > 0:
            out.update(inerter_kg=self.inerter_kg, inerter_motion_ratio=self.inerter_motion_ratio)
        if self.heave is not None:
            out.update(self.heave.to_dict())
        return out


@dataclasses.dataclass(frozen=True)
class Setup:
    """A whole setup sheet. ``front`` and ``rear`` are :class:`AxleSetup`; ``aero`` may be None."""

    name: str
    description: str
    cog_height_m: float
    pitch_centre_height_m: float
    front: AxleSetup
    rear: AxleSetup
    aero: Aero | AeroMap | None = None
    corners: tuple[CornerOverride, ...] = ()
    """Empty (the symmetric short form), or one :class:`CornerOverride` per corner, fl, fr, rl, rr."""

    @property
    def axles(self) -> tuple[AxleSetup, AxleSetup]:
        return (self.front, self.rear)

    def corner(self, i: int) -> AxleSetup:
        """Corner ``i``'s (fl, fr, rl, rr) setup: its axle's, with what its own section overrides."""
        axle = self.axles[i // 2]
        return dataclasses.replace(axle, **self.corners[i].fields()) if self.corners else axle

    @property
    def spring_perch_offset_m(self) -> np.ndarray:
        """(4,) each corner's perch offset, m at the coil (:class:`CornerOverride`)."""
        return np.array([c.spring_perch_offset_m for c in self.corners] if self.corners else np.zeros(4))

    def scalars(self) -> dict[str, float]:
        """The paper's scalar setup parameters, in the sheet's units."""
        return {
            "cog_height_m": self.cog_height_m,
            "roll_stiffness_front_nm_per_deg": math.radians(self.front.roll_stiffness_nm_per_rad),
            "roll_stiffness_rear_nm_per_deg": math.radians(self.rear.roll_stiffness_nm_per_rad),
        }

    def check_feasible(self, car: Car, source: str = "setup") -> None:
        """Raise :class:`SetupError` if the COG height puts ``car``'s floor in the road (:func:`check_floor_above_road`)
        or a k_phi is below what the springs alone give (a negative ARB)."""
        check_floor_above_road(source, "cog_height_m", self.cog_height_m, car)
        for axle_name, axle, track_m in zip(AXLES, self.axles, car.track_m, strict=True):
            if axle.arb_wheel_rate_n_per_m(track_m) < 0:
                springs_only = springs_roll_stiffness_nm_per_rad(axle.spring_wheel_rate_n_per_m, track_m)
                raise SetupError(
                    f"{source}: {axle_name}.roll_stiffness_nm_per_deg: expected at least "
                    f"{math.radians(springs_only):.1f} N m/deg (what the springs alone give), got "
                    f"{math.radians(axle.roll_stiffness_nm_per_rad):.1f}: the anti-roll bar would need a negative rate"
                )

    def nearest_limit(self) -> tuple[float, str]:
        """(share, "key = value") of the scalar or curve rate nearest the end of its range (:meth:`Range.share`): the
        most likely parameter to blame when the integration of this setup fails."""
        candidates = []
        for key, value in leaves(self.to_dict()):
            leaf = key.rsplit(".", 1)[-1]
            if leaf in RANGES:
                limits = RANGES[leaf]
                worst = max(np.ravel(value), key=limits.share)  # an aero map's axis or grid: its worst entry
                candidates.append((limits.share(worst), f"{key} = {worst:g} (range {limits})"))
            elif leaf in CURVE_RANGES:
                points = np.array(value)
                rate = float(np.max(np.abs(np.diff(points[:, 1]) / np.diff(points[:, 0]))))
                limits = CURVE_RANGES[leaf]
                share = rate / limits.max_slope
                candidates.append(
                    (share, f"{key}: a rate of {rate:.4g} {limits.slope_unit} (up to {limits.max_slope:g})")
                )
        return max(candidates)

    def to_dict(self) -> dict:
        """The sheet as TOML-ready data (the inverse of :func:`setup_from_dict`)."""
        out = {
            "name": self.name,
            "description": self.description,
            "cog_height_m": self.cog_height_m,
            "pitch_centre_height_m": self.pitch_centre_height_m,
        }
        for axle_name, axle in zip(AXLES, self.axles, strict=True):
            out[axle_name] = axle.to_dict()
        if isinstance(self.aero, Aero):
            out["aero"] = dataclasses.asdict(self.aero)
        elif isinstance(self.aero, AeroMap):
            out["aero_map"] = self.aero.to_dict()
        for section, override in zip(CORNER_SECTIONS, self.corners, strict=False):
            if override.to_dict():
                out[section] = override.to_dict()
        return out

    def write(self, path: Path) -> None:
        """Write the sheet as TOML (temporary name, then rename: never half-written)."""
        write_atomically(Path(path), tomli_w.dumps(self.to_dict()))


_ROLL_STIFFNESS_KEY = "roll_stiffness_nm_per_deg"  # stored in N m/rad
_ROLL_CENTRE_KEY = "roll_centre_height_m_vs_ride_height_change_m"  # held constant outside its points
_TOP_SCALARS = ("cog_height_m", "pitch_centre_height_m")
_ARB_PRELOAD_KEY = "arb_preload_n"


def _axle(source: str, axle_name: str, data) -> AxleSetup:
    fields = corner_fields(
        source,
        axle_name,
        data,
        (_ROLL_STIFFNESS_KEY, _ROLL_CENTRE_KEY),
        (_ARB_PRELOAD_KEY, *HEAVE_AND_INERTER_KEYS),
    )
    k_phi = sheet_number(source, f"{axle_name}.{_ROLL_STIFFNESS_KEY}", data[_ROLL_STIFFNESS_KEY])
    preload = (
        sheet_number(source, f"{axle_name}.{_ARB_PRELOAD_KEY}", data[_ARB_PRELOAD_KEY])
        if _ARB_PRELOAD_KEY in data
        else 0.0
    )
    return AxleSetup(
        **fields,
        roll_stiffness_nm_per_rad=math.degrees(k_phi),
        roll_centre=sheet_curve(source, f"{axle_name}.{_ROLL_CENTRE_KEY}", data[_ROLL_CENTRE_KEY], "hold"),
        arb_preload_n=preload,
        **heave_and_inerter_fields(source, axle_name, data, fields),
    )


def setup_from_dict(data: dict, *, source: str = "setup", car: Car | None = None) -> Setup:
    """A validated :class:`Setup` from parsed TOML; ``car`` (default: the IndyCar) checks feasibility."""
    check_model(source, data, "full car")
    check_keys(source, "", data, ["name", *_TOP_SCALARS, *AXLES], ("description", "aero", "aero_map", *CORNER_SECTIONS))
    name, description = name_and_description(source, data)
    aero = aero_from_dict(source, data)
    setup = Setup(
        name=name,
        description=description,
        cog_height_m=sheet_number(source, "cog_height_m", data["cog_height_m"]),
        pitch_centre_height_m=sheet_number(source, "pitch_centre_height_m", data["pitch_centre_height_m"]),
        front=_axle(source, "front", data["front"]),
        rear=_axle(source, "rear", data["rear"]),
        aero=aero,
    )
    if any(section in data for section in CORNER_SECTIONS):
        setup = dataclasses.replace(setup, corners=corner_overrides(source, data, setup.axles))
    setup.check_feasible(car or Car.default(), source)
    return setup


def load_setup(path: Path = BASELINE, *, car: Car | None = None) -> Setup:
    """Read and validate a setup sheet (TOML)."""
    path = Path(path)
    return setup_from_dict(read_sheet(path, SETUPS_DIR), source=str(path), car=car)
