"""A setup sheet's aerodynamics: constant coefficients (``[aero]``) or an aero map of the front and rear ride
heights (``[aero_map]``, docs/physics.md, the aero map), read and validated; one of them or neither.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from replay.sheets.sheet import SetupError, check_keys, sheet_number


@dataclasses.dataclass(frozen=True)
class Aero:
    """Downforce = 0.5 rho (Cl A) v^2, ``front_share`` of it on the front axle."""

    cl_a_m2: float
    front_share: float
    air_density_kg_per_m3: float = 1.2

    def downforce_n(self, speed_mps):
        return 0.5 * self.air_density_kg_per_m3 * self.cl_a_m2 * speed_mps**2

    def axle_downforce_n(self, speed_mps, ride_height_m) -> np.ndarray:
        """(..., 2) front and rear axle downforce, N, at each speed; constant coefficients ignore ``ride_height_m``."""
        total_n = self.downforce_n(np.asarray(speed_mps, dtype=float))
        return np.stack([self.front_share * total_n, (1 - self.front_share) * total_n], axis=-1)


AERO_MAP_MAX_POINTS = 16
"""Most grid points an aero map has along each ride-height axis (the compiled callback packs that many)."""


@dataclasses.dataclass(frozen=True)
class AeroMap:
    """Front and rear downforce as tables of the front and rear aero ride heights (docs/physics.md, the aero map).

    D_k = 0.5 rho v^2 (Cl A)_k(h_f, h_r) on axle k, each interpolated bilinearly on the grid and held at its edges
    outside it; the balance is D_f / (D_f + D_r). Rows follow the front ride heights, columns the rear. The
    compiled callback evaluates it at every step from the car's own ride heights (:mod:`replay.engine.platform`).

    Attributes:
        front_ride_height_m, rear_ride_height_m: the grid's axes, strictly increasing, m.
        cl_a_front_m2, cl_a_rear_m2: (front, rear) grids of each axle's Cl A, m^2.
    """

    front_ride_height_m: tuple[float, ...]
    rear_ride_height_m: tuple[float, ...]
    cl_a_front_m2: tuple[tuple[float, ...], ...]
    cl_a_rear_m2: tuple[tuple[float, ...], ...]
    air_density_kg_per_m3: float = 1.2

    def cl_a_m2(self, ride_height_m) -> np.ndarray:
        """(..., 2) front and rear Cl A at (..., 2) ride heights (front, rear): bilinear, held at the grid's edges."""
        ride_height_m = np.asarray(ride_height_m, dtype=float)
        front = _grid_cell(np.asarray(self.front_ride_height_m), ride_height_m[..., 0])
        rear = _grid_cell(np.asarray(self.rear_ride_height_m), ride_height_m[..., 1])
        grids = (self.cl_a_front_m2, self.cl_a_rear_m2)
        return np.stack([bilinear(np.asarray(grid), front, rear) for grid in grids], axis=-1)

    def axle_downforce_n(self, speed_mps, ride_height_m) -> np.ndarray:
        """(..., 2) front and rear axle downforce, N, at each speed and (..., 2) ride heights."""
        dynamic_pressure_pa = 0.5 * self.air_density_kg_per_m3 * np.asarray(speed_mps, dtype=float) ** 2
        return self.cl_a_m2(ride_height_m) * np.asarray(dynamic_pressure_pa)[..., None]

    def to_dict(self) -> dict:
        """The ``[aero_map]`` section (TOML-ready)."""
        return {
            "front_ride_height_m": list(self.front_ride_height_m),
            "rear_ride_height_m": list(self.rear_ride_height_m),
            "cl_a_front_m2": [list(row) for row in self.cl_a_front_m2],
            "cl_a_rear_m2": [list(row) for row in self.cl_a_rear_m2],
            "air_density_kg_per_m3": self.air_density_kg_per_m3,
        }


def _grid_cell(axis: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the grid cell holding each ``x`` (clamped into the grid) and its fraction across the cell."""
    x = np.clip(x, axis[0], axis[-1])
    cell = np.clip(np.searchsorted(axis, x, side="right") - 1, 0, axis.size - 2)
    return cell, (x - axis[cell]) / (axis[cell + 1] - axis[cell])


def bilinear(grid: np.ndarray, front, rear) -> np.ndarray:
    """``grid`` at the cells and fractions of :func:`_grid_cell`, as lerps (a flat grid gives its value exactly)."""
    (i, t), (j, u) = front, rear
    low = grid[i, j] + t * (grid[i + 1, j] - grid[i, j])
    high = grid[i, j + 1] + t * (grid[i + 1, j + 1] - grid[i, j + 1])
    return low + u * (high - low)


_AERO_KEYS = ("cl_a_m2", "front_share", "air_density_kg_per_m3")  # the last optional
_AERO_MAP_AXES = ("front_ride_height_m", "rear_ride_height_m")
_AERO_MAP_GRIDS = ("cl_a_front_m2", "cl_a_rear_m2")


def aero_map_from_dict(source: str, data) -> AeroMap:
    """The ``[aero_map]`` section: two increasing ride-height axes and a grid of each coefficient on them."""
    if not isinstance(data, dict):
        raise SetupError(f"{source}: aero_map: expected a table of keys, got {data!r:.60}")
    check_keys(source, "aero_map", data, [*_AERO_MAP_AXES, *_AERO_MAP_GRIDS], ("air_density_kg_per_m3",))
    axes = []
    for key in _AERO_MAP_AXES:
        values = data[key]
        if not isinstance(values, list) or not 2 <= len(values) <= AERO_MAP_MAX_POINTS:
            raise SetupError(
                f"{source}: aero_map.{key}: expected a list of 2 to {AERO_MAP_MAX_POINTS} ride heights, got "
                f"{values!r:.60}"
            )
        axis = [sheet_number(source, f"aero_map.{key}", v) for v in values]
        steps = np.diff(axis)
        if np.any(steps <= 0):
            i = int(np.flatnonzero(steps <= 0)[0])
            raise SetupError(
                f"{source}: aero_map.{key}: expected strictly increasing values, got {axis[i]:g} then {axis[i + 1]:g}"
            )
        axes.append(tuple(axis))
    grids = {}
    for key in _AERO_MAP_GRIDS:
        rows = data[key]
        shape_ok = isinstance(rows, list) and len(rows) == len(axes[0])
        if not shape_ok or not all(isinstance(row, list) and len(row) == len(axes[1]) for row in rows):
            raise SetupError(
                f"{source}: aero_map.{key}: expected {len(axes[0])} rows (one per front_ride_height_m) of "
                f"{len(axes[1])} numbers (one per rear_ride_height_m), got {rows!r:.60}"
            )
        grids[key] = tuple(tuple(sheet_number(source, f"aero_map.{key}", v) for v in row) for row in rows)
    density = {}
    if "air_density_kg_per_m3" in data:
        density["air_density_kg_per_m3"] = sheet_number(
            source, "aero_map.air_density_kg_per_m3", data["air_density_kg_per_m3"]
        )
    return AeroMap(*axes, **grids, **density)


def aero_from_dict(source: str, data: dict) -> Aero | AeroMap | None:
    """A sheet's ``[aero]`` (constant Cl A) or ``[aero_map]``, validated; None where it has neither."""
    if "aero" in data and "aero_map" in data:
        raise SetupError(f"{source}: aero_map: expected either [aero] (constant Cl A) or [aero_map], got both")
    if "aero_map" in data:
        return aero_map_from_dict(source, data["aero_map"])
    if "aero" not in data:
        return None
    if not isinstance(data["aero"], dict):
        raise SetupError(f"{source}: aero: expected a table of keys, got {data['aero']!r:.60}")
    check_keys(source, "aero", data["aero"], _AERO_KEYS[:2], _AERO_KEYS[2:])
    return Aero(
        **{key: sheet_number(source, f"aero.{key}", data["aero"][key]) for key in _AERO_KEYS if key in data["aero"]}
    )
