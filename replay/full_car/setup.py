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


def cog_height_at_ride_heights_m(car: Car, ride_height_m) -> float:
    """h of ``car`` standing at static ride heights (front, rear), m. The floor is rigid with the body and lies
    ``floor_below_cog_m`` under the COG at the car's reference attitude, so ride-height changes d_f, d_r from it
    (pushrods, perches) raise the COG by their value at the COG's x, (a2 d_f + a1 d_r) / l: the COG follows the
    floor (docs/physics.md section 13)."""
    at_cog = np.asarray(ride_height_m, dtype=float) + car.floor_below_cog_m
    return float((car.a2_m * at_cog[0] + car.a1_m * at_cog[1]) / car.wheelbase_m)


def check_floor(source: str, key: str, ride_height_m, car: Car, error: type = SetupError) -> None:
    """Raise ``error`` naming ``key`` and ``car``'s sheet unless, at static ride heights ``ride_height_m`` (front,
    rear), the floor lies above the road at rest and under the COG (:func:`cog_height_at_ride_heights_m`) at both
    aero reference points. A car standing on its floor is no setup an engineer can run: its ride heights and aero
    would mean nothing."""
    below = cog_height_at_ride_heights_m(car, ride_height_m) - np.asarray(ride_height_m, dtype=float)
    for axle_name, height_m, below_m, sheet_m in zip(AXLES, ride_height_m, below, car.floor_below_cog_m, strict=True):
        if not height_m > 0:
            raise error(
                f"{source}: {key}: puts the floor at or below the road at rest at the {axle_name} axle (static ride "
                f"height {height_m * 1e3:.1f} mm, {car.source}: {axle_name}.floor_below_cog_m = {sheet_m:g} m); "
                "expected a ride height above 0"
            )
        if not below_m > 0:
            raise error(
                f"{source}: {key}: puts the COG at or below the floor at the {axle_name} axle ({-below_m * 1e3:.1f} mm "
                f"above it, {car.source}: {axle_name}.floor_below_cog_m = {sheet_m:g} m); expected the floor under "
                "the COG"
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
    static_ride_height_m: tuple[float, float] | None = None
    """Front and rear static ride heights, m (the floor above the road at rest at the aero reference points), where
    the sheet sets them (each axle's ``static_ride_height_m``): ``cog_height_m`` then follows them
    (:func:`cog_height_at_ride_heights_m`). None: the car's floor at ``cog_height_m``, h - floor_below_cog_m."""

    @property
    def axles(self) -> tuple[AxleSetup, AxleSetup]:
        return (self.front, self.rear)

    def corner(self, i: int) -> AxleSetup:
        """Corner ``i``'s (fl, fr, rl, rr) setup: its axle's, with what its own section overrides."""
        axle = self.axles[i // 2]
        return dataclasses.replace(axle, **self.corners[i].fields()) if self.corners else axle

    def ride_heights_m(self, car: Car) -> np.ndarray:
        """(2,) static ride heights front and rear on ``car``, m."""
        if self.static_ride_height_m is not None:
            return np.array(self.static_ride_height_m, dtype=float)
        return self.cog_height_m - car.floor_below_cog_m

    def floor_below_cog_m(self, car: Car) -> np.ndarray:
        """(2,) how far under the COG the floor's reference points lie on ``car`` with this setup, m: the car's,
        changed by the rake the ride heights give (small angles: a lean of 0.1 degree is 5 mm over the wheelbase)."""
        return self.cog_height_m - self.ride_heights_m(car)

    @property
    def spring_perch_offset_m(self) -> np.ndarray:
        """(4,) each corner's perch offset, m at the coil (:class:`CornerOverride`)."""
        return np.array([c.spring_perch_offset_m for c in self.corners] if self.corners else np.zeros(4))

    def scalars(self, car: Car | None = None) -> dict[str, float]:
        """The scalar setup parameters, in the sheet's units, on ``car`` (default: the IndyCar): the static ride
        heights, the COG height that follows them (the paper's h), and the paper's roll stiffnesses."""
        ride_height = self.ride_heights_m(car or Car.default())
        return {
            "static_ride_height_front_m": float(ride_height[0]),
            "static_ride_height_rear_m": float(ride_height[1]),
            "cog_height_m": self.cog_height_m,
            "roll_stiffness_front_nm_per_deg": math.radians(self.front.roll_stiffness_nm_per_rad),
            "roll_stiffness_rear_nm_per_deg": math.radians(self.rear.roll_stiffness_nm_per_rad),
        }

    def check_feasible(self, car: Car, source: str = "setup") -> None:
        """Raise :class:`SetupError` if the ride heights put ``car``'s floor in the road or over the COG
        (:func:`check_floor`) or a k_phi is below what the springs alone give (a negative ARB)."""
        key = "cog_height_m" if self.static_ride_height_m is None else "static_ride_height_m"
        check_floor(source, key, self.ride_heights_m(car), car)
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
        out = {"name": self.name, "description": self.description}
        if self.static_ride_height_m is None:
            out["cog_height_m"] = self.cog_height_m
        out["pitch_centre_height_m"] = self.pitch_centre_height_m
        for k, (axle_name, axle) in enumerate(zip(AXLES, self.axles, strict=True)):
            out[axle_name] = axle.to_dict()
            if self.static_ride_height_m is not None:
                out[axle_name][_RIDE_HEIGHT_KEY] = self.static_ride_height_m[k]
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
_ARB_PRELOAD_KEY = "arb_preload_n"
_RIDE_HEIGHT_KEY = "static_ride_height_m"  # per axle; the COG height follows (the sheet then gives none)


def _axle(source: str, axle_name: str, data) -> AxleSetup:
    fields = corner_fields(
        source,
        axle_name,
        data,
        (_ROLL_STIFFNESS_KEY, _ROLL_CENTRE_KEY),
        (_ARB_PRELOAD_KEY, _RIDE_HEIGHT_KEY, *HEAVE_AND_INERTER_KEYS),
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
    """A validated :class:`Setup` from parsed TOML; ``car`` (default: the IndyCar) checks feasibility and, for a
    sheet that gives static ride heights, sets the COG height that follows them."""
    check_model(source, data, "full car")
    vehicle_sections = sorted({"sprung", "rig"} & set(data))
    if vehicle_sections:
        raise SetupError(
            f"{source}: a vehicle sheet (it has [{vehicle_sections[0]}]), not a setup sheet: give it as --car"
        )
    check_keys(
        source,
        "",
        data,
        ["name", "pitch_centre_height_m", *AXLES],
        ("description", "cog_height_m", "aero", "aero_map", *CORNER_SECTIONS),
    )
    name, description = name_and_description(source, data)
    car = car or Car.default()
    aero = aero_from_dict(source, data)
    front, rear = _axle(source, "front", data["front"]), _axle(source, "rear", data["rear"])
    ride_height = _static_ride_heights(source, data)
    setup = Setup(
        name=name,
        description=description,
        cog_height_m=(
            sheet_number(source, "cog_height_m", data["cog_height_m"])
            if ride_height is None
            else cog_height_at_ride_heights_m(car, ride_height)
        ),
        pitch_centre_height_m=sheet_number(source, "pitch_centre_height_m", data["pitch_centre_height_m"]),
        front=front,
        rear=rear,
        aero=aero,
        static_ride_height_m=ride_height,
    )
    if any(section in data for section in CORNER_SECTIONS):
        setup = dataclasses.replace(setup, corners=corner_overrides(source, data, setup.axles))
    setup.check_feasible(car, source)
    return setup


def _static_ride_heights(source: str, data: dict) -> tuple[float, float] | None:
    """The sheet's static ride heights (front, rear), or None where it gives the COG height instead: one or the
    other, since the COG follows the floor."""
    given = [axle for axle in AXLES if isinstance(data[axle], dict) and _RIDE_HEIGHT_KEY in data[axle]]
    if not given:
        if "cog_height_m" not in data:
            raise SetupError(
                f"{source}: missing key cog_height_m (or front.{_RIDE_HEIGHT_KEY} and rear.{_RIDE_HEIGHT_KEY})"
            )
        return None
    if "cog_height_m" in data:
        raise SetupError(
            f"{source}: cog_height_m: not with {given[0]}.{_RIDE_HEIGHT_KEY}: the COG height follows the ride heights; "
            "give one or the other"
        )
    if len(given) < len(AXLES):
        missing = next(axle for axle in AXLES if axle not in given)
        raise SetupError(f"{source}: missing key {missing}.{_RIDE_HEIGHT_KEY} (the sheet gives {given[0]}'s)")
    heights = [sheet_number(source, f"{axle}.{_RIDE_HEIGHT_KEY}", data[axle][_RIDE_HEIGHT_KEY]) for axle in AXLES]
    return (heights[0], heights[1])


def load_setup(path: Path = BASELINE, *, car: Car | None = None) -> Setup:
    """Read and validate a setup sheet (TOML)."""
    path = Path(path)
    return setup_from_dict(read_sheet(path, SETUPS_DIR), source=str(path), car=car)
