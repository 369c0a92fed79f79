"""Optional groups of search-space parameters beyond the paper's: heave elements, inerters, the aero map, the
wedge and heave inerters.

A space file names the groups it adds, in the order its parameters follow the paper's (``extras = ["heave",
"inerters"]``, ``learn/space_heave.toml``; ``extras = ["aero_map", "wedge"]``, ``learn/space_aero.toml``); the
default space has none, so its sweeps, datasets and maps are unchanged. Each group is a tuple of
:class:`learn.bounds.Parameter` (:data:`GROUPS`), the values a baseline setup has (:func:`baseline_values`), and
how a point's values make a setup (:func:`apply`):

- ``heave``: the heave elements' ``heave_spring_rate_{axle}_n_per_m`` and ``heave_damping_{axle}_ns_per_m`` (at
  the element) and ``heave_packer_gap_{axle}_m`` (the baseline's heave stop moved to that first contact). The
  baseline sheet must have a heave element with a stop on both axles (``replay/full_car/setups/heave.toml``).
- ``inerters``: the corner inerters' ``inerter_{axle}_kg`` (at the inerter); the baseline must have them.
- ``heave_inerters``: the heave inerters' ``heave_inerter_{axle}_kg`` (at the heave element); the baseline must have
  a heave element on both axles, with or without an inerter (0 is no inerter, so its bounds are the space file's).
- ``aero_map``: a planar map about the baseline's static ride heights h_k,static,
  (Cl A)_k = max(0, level_k + slope_k (h_k - h_k,static)) on a grid of
  h_k,static +- :data:`MAP_HALF_SPAN_M`, front on the front ride height, rear on the rear. Its baseline is the
  baseline's constant ``[aero]``: levels Cl A x share and Cl A x (1 - share), slopes 0, a flat map that replays
  as the constant Cl A does.
- ``wedge``: ``spring_perch_offset_{corner}_m`` per corner (:class:`replay.full_car.setup.CornerOverride`) and
  ``arb_preload_{axle}_n`` per axle (:attr:`replay.full_car.setup.AxleSetup.arb_preload_n`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from learn.bounds import Parameter, SpaceError
from learn.families import bump_stop_curve
from replay.conventions import AXLES, Range
from replay.full_car.setup import CORNER_SECTIONS, Aero, AeroMap, AxleSetup, CornerOverride, Setup
from replay.sheets.limits import RANGES

HEAVE = tuple(
    p
    for axle in AXLES
    for p in (
        Parameter(
            f"heave_spring_rate_{axle}_n_per_m",
            f"{axle} third (heave) spring rate, at the element, N/m",
            RANGES["heave_spring_rate_n_per_m"],
        ),
        Parameter(
            f"heave_damping_{axle}_ns_per_m",
            f"{axle} third (heave) damper rate, at the element, N s/m",
            RANGES["heave_damping_ns_per_m"],
        ),
        Parameter(
            f"heave_packer_gap_{axle}_m",
            f"{axle} heave-element compression to heave bump-stop contact, m",
            Range(0.0, 0.5, "m"),
        ),
    )
)
INERTERS = tuple(
    Parameter(f"inerter_{axle}_kg", f"{axle} corner inerter, at the inerter, kg", RANGES["inerter_kg"])
    for axle in AXLES
)
HEAVE_INERTERS = tuple(
    Parameter(f"heave_inerter_{axle}_kg", f"{axle} heave inerter, at the heave element, kg", RANGES["heave_inerter_kg"])
    for axle in AXLES
)
MAP_HALF_SPAN_M = 0.05
"""The aero map's grid reaches this far above and below each static ride height (the map holds beyond it)."""
SLOPE = Range(-50.0, 50.0, "m^2/m")

AERO_MAP = tuple(
    p
    for axle in ("front", "rear")
    for p in (
        Parameter(f"aero_cl_a_{axle}_m2", f"{axle} axle Cl A at the static ride heights, m^2", RANGES["cl_a_m2"]),
        Parameter(
            f"aero_cl_a_{axle}_slope_m2_per_m",
            f"{axle} axle Cl A change per m of its own aero ride height (> 0: it falls as the floor drops)",
            SLOPE,
        ),
    )
)
WEDGE = (
    *(
        Parameter(
            f"spring_perch_offset_{corner}_m",
            f"{corner.replace('_', ' ')} coil compressed this much more at design (the wedge), m at the coil",
            RANGES["spring_perch_offset_m"],
        )
        for corner in CORNER_SECTIONS
    ),
    *(
        Parameter(
            f"arb_preload_{axle}_n",
            f"{axle} anti-roll bar force at level travel, N, > 0 loading the left wheel",
            RANGES["arb_preload_n"],
        )
        for axle in AXLES
    ),
)
GROUPS = {"heave": HEAVE, "inerters": INERTERS, "aero_map": AERO_MAP, "wedge": WEDGE, "heave_inerters": HEAVE_INERTERS}
"""The optional parameter groups a space file may name in ``extras``, each added after the paper's parameters."""


def parameters(extras) -> tuple[Parameter, ...]:
    return tuple(p for group in extras for p in GROUPS[group])


def check_extras(source: str, extras, baseline: Setup) -> tuple[str, ...]:
    """The space file's ``extras``: a list of :data:`GROUPS` names, each at most once, each of which the baseline
    sheet has what it varies."""
    if not isinstance(extras, list) or not all(isinstance(g, str) and g in GROUPS for g in extras):
        raise SpaceError(f"{source}: extras: expected a list of {', '.join(GROUPS)}, got {extras!r:.60}")
    if len(set(extras)) != len(extras):
        raise SpaceError(f"{source}: extras: expected each group once, got {extras}")
    for axle_name, axle in zip(AXLES, baseline.axles, strict=True):
        if "heave" in extras and (axle.heave is None or axle.heave.bump_stop is None):
            raise SpaceError(
                f'{source}: extras: "heave" varies the baseline\'s heave elements, but its {axle_name} axle has no '
                f"heave element with a heave_bump_stop_force_n_vs_compression_m"
            )
        if "inerters" in extras and axle.inerter_kg <= 0:
            raise SpaceError(
                f'{source}: extras: "inerters" varies the baseline\'s corner inerters, but its '
                f"{axle_name}.inerter_kg is {axle.inerter_kg:g}"
            )
        if "heave_inerters" in extras and axle.heave is None:
            raise SpaceError(
                f'{source}: extras: "heave_inerters" varies the inerters on the baseline\'s heave elements, but its '
                f"{axle_name} axle has no heave element"
            )
    if "aero_map" in extras and not isinstance(baseline.aero, Aero):
        raise SpaceError(f"{source}: extras: aero_map is built around the baseline's constant [aero], which it lacks")
    return tuple(extras)


def baseline_values(extras, baseline: Setup) -> dict[str, float]:
    """Each of the ``extras``' parameters' value in ``baseline``."""
    values = {}
    for name, axle in zip(AXLES, baseline.axles, strict=True):
        if "heave" in extras:
            values[f"heave_spring_rate_{name}_n_per_m"] = axle.heave.spring_rate_n_per_m
            values[f"heave_damping_{name}_ns_per_m"] = axle.heave.damping_ns_per_m
            values[f"heave_packer_gap_{name}_m"] = float(axle.heave.bump_stop.x[0])
        if "inerters" in extras:
            values[f"inerter_{name}_kg"] = axle.inerter_kg
        if "heave_inerters" in extras:
            values[f"heave_inerter_{name}_kg"] = axle.heave.inerter_kg
        if "wedge" in extras:
            values[f"arb_preload_{name}_n"] = axle.arb_preload_n
    if "aero_map" in extras:
        aero = baseline.aero
        levels = {"front": aero.cl_a_m2 * aero.front_share, "rear": aero.cl_a_m2 * (1 - aero.front_share)}
        for axle, level in levels.items():
            values[f"aero_cl_a_{axle}_m2"] = level
            values[f"aero_cl_a_{axle}_slope_m2_per_m"] = 0.0
    if "wedge" in extras:
        for corner, offset in zip(CORNER_SECTIONS, baseline.spring_perch_offset_m, strict=True):
            values[f"spring_perch_offset_{corner}_m"] = float(offset)
    return values


def apply(extras, setup: Setup, values: Mapping[str, float], map_ride_height_m: np.ndarray) -> Setup:
    """``setup`` with the extras' values of one point of the space; an aero map is built about the baseline's static
    ride heights ``map_ride_height_m`` (front, rear), so that a ride-height change moves the car along it."""
    setup = dataclasses.replace(
        setup, **{name: _axle(extras, axle, name, values) for name, axle in zip(AXLES, setup.axles, strict=True)}
    )
    if "aero_map" in extras:
        static_m = map_ride_height_m
        axes = [tuple(h + np.array([-MAP_HALF_SPAN_M, MAP_HALF_SPAN_M])) for h in static_m]
        grids = []
        for k, axle in enumerate(("front", "rear")):
            level, slope = values[f"aero_cl_a_{axle}_m2"], values[f"aero_cl_a_{axle}_slope_m2_per_m"]
            own = np.array(axes[k]) - static_m[k]
            line = np.maximum(0.0, level + slope * own)
            grid = line[:, None] * np.ones(2) if k == 0 else np.ones(2)[:, None] * line
            grids.append(tuple(tuple(float(v) for v in row) for row in grid))
        density = setup.aero.air_density_kg_per_m3
        setup = dataclasses.replace(setup, aero=AeroMap(*(tuple(map(float, a)) for a in axes), *grids, density))
    if "wedge" in extras:
        kept = setup.corners or (CornerOverride(),) * 4
        setup = dataclasses.replace(
            setup,
            corners=tuple(
                dataclasses.replace(c, spring_perch_offset_m=values[f"spring_perch_offset_{corner}_m"])
                for c, corner in zip(kept, CORNER_SECTIONS, strict=True)
            ),
        )
    return setup


def _axle(extras, axle: AxleSetup, name: str, values: Mapping[str, float]) -> AxleSetup:
    """``axle`` (the ``name`` one) with what the ``extras`` set on it at a point: heave element, inerters, preload,
    heave inerter."""
    fields = {}
    if "heave" in extras:
        fields["heave"] = dataclasses.replace(
            axle.heave,
            spring_rate_n_per_m=values[f"heave_spring_rate_{name}_n_per_m"],
            damping_ns_per_m=values[f"heave_damping_{name}_ns_per_m"],
            bump_stop=bump_stop_curve(axle.heave.bump_stop, values[f"heave_packer_gap_{name}_m"]),
        )
    if "inerters" in extras:
        fields["inerter_kg"] = values[f"inerter_{name}_kg"]
    if "wedge" in extras:
        fields["arb_preload_n"] = values[f"arb_preload_{name}_n"]
    if "heave_inerters" in extras:
        heave = fields.get("heave", axle.heave)
        fields["heave"] = dataclasses.replace(heave, inerter_kg=values[f"heave_inerter_{name}_kg"])
    return dataclasses.replace(axle, **fields)
