"""What the user knows of the logged car, and what identification then need not guess (docs/identify.md, "Known
facts").

A team knows much of its car: the scales give the corner weights, the setup sheet the springs, motion ratios
and ride heights; a simulator's log comes with the garage setup that made it
(:mod:`replay.telemetry.sim_setups`). A known-facts file (TOML) says so, every key optional. A plain number fixes
the quantity: it is set in the sheets identification starts from and is not fitted. ``{value = x, uncertainty =
u}`` gives it a prior instead: it starts at x and, where the log's slow response sees it, is fitted with a 1-sigma
prior of u (the quantity's own unit) in place of the usual :data:`replay.fit.identification.PRIOR_SPREAD`::

    source = "garage sheet, 12 May"
    corner_weights_n = [2950, 2950, 3410, 3410]   # FL FR RL RR on the scales, driver in
    [front]
    spring_rate_n_per_m = 134000                  # the coil
    spring_motion_ratio = 0.8
    static_ride_height_m = {value = 0.055, uncertainty = 0.002}

:data:`KEYS` lists every key with its unit. The sheets' own keys are the vehicle and setup sheets'
(docs/vehicle_sheet.md, docs/inputs.md); the rest say what a team measures (the whole car's mass and weight
share, the coil's rate) and are turned into the sheets' quantities here.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

from replay.cli import closest
from replay.conventions import AXLES, GRAVITY_MPS2
from replay.fit.slow_response import raise_cog_over_floor, scaled_curve, shifted_bump_stop
from replay.full_car.car import Car, CarError
from replay.full_car.setup import Setup, cog_height_at_ride_heights_m, setup_from_dict
from replay.input_files import read_toml
from replay.sheets.heave import HEAVE_STOP_KEY
from replay.sheets.sheet import SetupError
from replay.sheets.tables import Table

KEYS = {
    "mass_kg": ("kg", "the whole car on its wheels (sprung and unsprung), driver and fuel in", (50.0, 5000.0)),
    "front_weight_share": ("", "the whole car's static weight on the front axle, a share", (0.2, 0.8)),
    "corner_weights_n": ("N", "the scales' four corner loads, FL FR RL RR", (50.0, 30000.0)),
    "wheelbase_m": ("m", "the wheelbase", (0.6, 6.0)),
    "cog_height_m": ("m", "the sprung mass's COG height at static ride heights", (0.05, 1.0)),
    "roll_inertia_kgm2": ("kg m^2", "the sprung mass's roll inertia", (1.0, 20000.0)),
    "pitch_inertia_kgm2": ("kg m^2", "the sprung mass's pitch inertia", (1.0, 20000.0)),
    "yaw_inertia_kgm2": ("kg m^2", "the sprung mass's yaw inertia", (1.0, 20000.0)),
    **{
        f"{axle}.{key}": (unit, f"the {axle} axle's {what}", limits)
        for axle in AXLES
        for key, (unit, what, limits) in {
            "track_m": ("m", "track", (0.5, 2.5)),
            "unsprung_mass_kg": ("kg", "unsprung mass per corner", (1.0, 200.0)),
            "spring_rate_n_per_m": ("N/m", "coil rate, at the coil", (1e3, 2e6)),
            "spring_motion_ratio": ("", "coil travel per wheel travel", (0.1, 2.0)),
            "damper_motion_ratio": ("", "damper travel per wheel travel", (0.1, 2.0)),
            "damper_force_n_vs_velocity_mps": ("N vs m/s", "damper's dyno curve, at the shaft", (-1e5, 1e5)),
            "wheel_rate_n_per_m": ("N/m", "spring rate at the wheel (coil x motion ratio^2)", (1e3, 2e6)),
            "static_ride_height_m": ("m", "static ride height", (0.005, 0.5)),
            "bump_stop_gap_m": ("m", "wheel travel from static to where the bump stops begin", (0.002, 0.15)),
            "heave_packer_gap_m": (
                "m",
                "heave element's compression from static to where its packers begin",
                (0.002, 0.15),
            ),
            "roll_stiffness_nm_per_deg": ("N m/deg", "roll stiffness, springs and anti-roll bar", (1.0, 20000.0)),
            "travel_gain": ("", "log channel's travel per wheel travel (a damper pot's motion ratio)", (0.2, 5.0)),
        }.items()
    },
    "aero.cl_a_m2": ("m^2", "downforce coefficient times frontal area", (0.01, 10.0)),
    "aero.front_share": ("", "downforce's share on the front axle", (0.05, 0.95)),
}
"""Every key a known-facts file may give: unit, what it is, the values accepted (a curve's: its forces'; its
velocities and shape are checked as a setup sheet's are)."""
CURVES = {f"{axle}.damper_force_n_vs_velocity_mps" for axle in AXLES}
"""The facts that are curves, ``[[x, y], ...]`` as in a setup sheet: exact, never with an uncertainty."""


PINNED_AS_GIVEN = (
    "cog_height_m",
    "aero.cl_a_m2",
    "aero.front_share",
    *(
        f"{axle}.{key}"
        for axle in AXLES
        for key in ("roll_stiffness_nm_per_deg", "travel_gain", "bump_stop_gap_m", "heave_packer_gap_m")
    ),
)
"""The facts that are identification's parameters as they stand (the rest are turned into them, or set only)."""


class KnownFactsError(ValueError):
    """A known-facts file that cannot be used: the message names the file and the key."""


@dataclasses.dataclass(frozen=True)
class Fact:
    """One known quantity: its value in :data:`KEYS`' unit, its 1-sigma uncertainty there (None: exact, fixed), and
    where it was read."""

    name: str
    value: float | tuple[float, ...]
    uncertainty: float | None
    source: str

    @property
    def fixed(self) -> bool:
        return self.uncertainty is None

    @property
    def unit(self) -> str:
        return KEYS[self.name][0]

    def relative_spread(self, reference: float | None = None) -> float:
        """The uncertainty as a share of ``reference`` (default: the value): the prior spread of a log factor."""
        return self.uncertainty / abs(reference if reference is not None else self.value)


@dataclasses.dataclass(frozen=True)
class KnownFacts:
    """The facts of one or more files, by name (:data:`KEYS`)."""

    facts: dict[str, Fact]
    source: str

    @classmethod
    def load(cls, path: Path) -> KnownFacts:
        return cls.from_dict(read_toml(path, "known-facts file", KnownFactsError), str(path))

    @classmethod
    def from_dict(cls, data: dict, source: str) -> KnownFacts:
        """The facts of a parsed file: sections flattened to ``front.track_m``, each checked against :data:`KEYS`."""
        if not isinstance(data, dict):
            raise KnownFactsError(f"{source}: expected a table of keys, got {data!r:.60}")
        label = str(data.get("source", source))
        facts = {}
        for name, entry in _flattened(data).items():
            if name == "source":
                continue
            if name not in KEYS:
                raise KnownFactsError(f"{source}: {name}: not a known fact, expected one of {closest(name, KEYS)}")
            facts[name] = _fact(source, name, entry, label)
        return cls(_with_corner_weights(source, facts), source)

    def merged(self, later: KnownFacts) -> KnownFacts:
        """These facts and ``later``'s, ``later``'s where both give a quantity (the user's file after a sim's setup);
        a mass or share of one that disagrees with the other's corner weights is refused, naming both."""
        source = f"{self.source} + {later.source}"
        return KnownFacts(_with_corner_weights(source, self.facts | later.facts), source)

    def __contains__(self, name: str) -> bool:
        return name in self.facts

    def get(self, name: str) -> Fact | None:
        return self.facts.get(name)

    def value(self, name: str) -> float:
        return self.facts[name].value

    @property
    def ride_heights_known(self) -> bool:
        """Both axles' static ride heights are given: the floor stands there (a COG height, known or fitted,
        moves the COG over the floor wherever it stands: replay/fit/slow_response.py, ``scale_cog_height``)."""
        return all(f"{axle}.static_ride_height_m" in self for axle in AXLES)

    def applied(self, car: Car, setup: Setup) -> tuple[Car, Setup]:
        """``car`` and ``setup`` with every known value set: what identification starts from (they themselves where
        nothing is known)."""
        if not self.facts:
            return car, setup
        car_data = copy.deepcopy(car.to_dict())
        self._apply_car(car_data)
        known_car = self._car(car_data, car.source)
        if "cog_height_m" in self:  # the COG over the floor at the static ride heights, known or the sheet's
            ride_height = (
                [self.value(f"{axle}.static_ride_height_m") for axle in AXLES]
                if self.ride_heights_known
                else setup.ride_heights_m(known_car)
            )
            raise_cog_over_floor(
                car_data, self.value("cog_height_m") - cog_height_at_ride_heights_m(known_car, ride_height)
            )
            known_car = self._car(car_data, car.source)
        setup_data = copy.deepcopy(setup.to_dict())
        self._apply_setup(setup_data, known_car)
        try:
            known_setup = setup_from_dict(setup_data, source=f"{setup.name} with {self.source}", car=known_car)
        except SetupError as err:
            raise KnownFactsError(f"{self.source}: the setup it gives is no setup: {err}") from None
        return known_car, known_setup

    def _car(self, data: dict, source: str) -> Car:
        try:
            return Car.from_dict(data, source=f"{source} with {self.source}")
        except CarError as err:
            raise KnownFactsError(f"{self.source}: the car it gives is no car: {err}") from None

    def _apply_car(self, data: dict) -> None:
        sprung = data["sprung"]
        for axle in AXLES:
            for key in ("track_m", "unsprung_mass_kg"):
                if f"{axle}.{key}" in self:
                    data[axle][key] = self.value(f"{axle}.{key}")
        wheelbase_m = sprung["cog_to_front_axle_m"] + sprung["cog_to_rear_axle_m"]
        sprung_share = sprung["cog_to_rear_axle_m"] / wheelbase_m
        if "wheelbase_m" in self:
            wheelbase_m = self.value("wheelbase_m")
        unsprung_kg = [2 * data[axle]["unsprung_mass_kg"] for axle in AXLES]
        if "mass_kg" in self:
            sprung_kg = self.value("mass_kg") - sum(unsprung_kg)
            if sprung_kg <= 0.1 * self.value("mass_kg"):
                raise KnownFactsError(
                    f"{self.source}: mass_kg: {self.value('mass_kg'):g} kg leaves {sprung_kg:.0f} kg sprung over "
                    f"the unsprung masses ({sum(unsprung_kg):g} kg); expected the whole car's mass"
                )
            for axis in ("roll", "pitch", "yaw"):  # the same radii of gyration
                sprung[f"{axis}_inertia_kgm2"] *= sprung_kg / sprung["mass_kg"]
            sprung["mass_kg"] = sprung_kg
        if "front_weight_share" in self:
            total_kg = sprung["mass_kg"] + sum(unsprung_kg)
            sprung_share = (self.value("front_weight_share") * total_kg - unsprung_kg[0]) / sprung["mass_kg"]
            if not 0.05 < sprung_share < 0.95:
                raise KnownFactsError(
                    f"{self.source}: front_weight_share: {self.value('front_weight_share'):g} puts "
                    f"{sprung_share:.0%} of the sprung mass on the front axle; expected a share the unsprung masses "
                    "allow"
                )
        sprung["cog_to_rear_axle_m"] = sprung_share * wheelbase_m
        sprung["cog_to_front_axle_m"] = wheelbase_m - sprung["cog_to_rear_axle_m"]
        for axis in ("roll", "pitch", "yaw"):
            if f"{axis}_inertia_kgm2" in self:
                sprung[f"{axis}_inertia_kgm2"] = self.value(f"{axis}_inertia_kgm2")

    def _apply_setup(self, data: dict, car: Car) -> None:
        for axle in AXLES:
            section = data[axle]
            for key in ("spring_motion_ratio", "damper_motion_ratio"):
                if f"{axle}.{key}" in self:
                    section[key] = self.value(f"{axle}.{key}")
            if f"{axle}.damper_force_n_vs_velocity_mps" in self:
                curve = self.value(f"{axle}.damper_force_n_vs_velocity_mps")
                section["damper_force_n_vs_velocity_mps"] = [list(point) for point in curve]
            coil_rate = self._coil_rate_n_per_m(axle, section["spring_motion_ratio"])
            if coil_rate is not None:
                curve = section["spring_force_n_vs_compression_m"]
                factor = coil_rate / Table.from_points(axle, curve).slope_at(0.0)
                section["spring_force_n_vs_compression_m"] = scaled_curve(curve, factor)
            if f"{axle}.roll_stiffness_nm_per_deg" in self:
                section["roll_stiffness_nm_per_deg"] = self.value(f"{axle}.roll_stiffness_nm_per_deg")
            for fact, key in (
                ("bump_stop_gap_m", "bump_stop_force_n_vs_travel_m"),
                ("heave_packer_gap_m", HEAVE_STOP_KEY),
            ):
                if f"{axle}.{fact}" not in self:
                    continue
                if key not in section:  # every axle has bump stops; a heave element's packers, only where it has one
                    raise KnownFactsError(
                        f"{self.source}: {axle}.{fact}: expected a setup whose {axle} axle has a heave element with "
                        f"packers ({key}), got a setup without them"
                    )
                section[key] = shifted_bump_stop(section[key], self.value(f"{axle}.{fact}"))
        if self.ride_heights_known:
            data.pop("cog_height_m", None)
            for axle in AXLES:
                data[axle]["static_ride_height_m"] = self.value(f"{axle}.static_ride_height_m")
        elif any(f"{axle}.static_ride_height_m" in self for axle in AXLES):
            given = next(axle for axle in AXLES if f"{axle}.static_ride_height_m" in self)
            raise KnownFactsError(
                f"{self.source}: {given}.static_ride_height_m: expected both axles' static ride heights (a car's "
                "attitude is two numbers), got one"
            )
        if "cog_height_m" in self and "cog_height_m" in data:  # a sheet that gives h: the floor's depth moved with it
            data["cog_height_m"] = self.value("cog_height_m")
        for key in ("cl_a_m2", "front_share"):
            if f"aero.{key}" not in self:
                continue
            if not isinstance(data.get("aero"), dict) or key not in data["aero"]:
                raise KnownFactsError(
                    f"{self.source}: aero.{key}: the setup it is applied to has no plain [aero] table (none, or an "
                    "aero map): give a setup with one"
                )
            data["aero"][key] = self.value(f"aero.{key}")

    def _coil_rate_n_per_m(self, axle: str, motion_ratio: float) -> float | None:
        """The coil rate the facts give on ``axle``: the coil's own, or the wheel rate's at ``motion_ratio``."""
        if f"{axle}.wheel_rate_n_per_m" in self:
            if f"{axle}.spring_rate_n_per_m" in self:
                raise KnownFactsError(
                    f"{self.source}: {axle}.wheel_rate_n_per_m and {axle}.spring_rate_n_per_m: give one (the wheel "
                    "rate is the coil's times the motion ratio squared)"
                )
            return self.value(f"{axle}.wheel_rate_n_per_m") / motion_ratio**2
        if f"{axle}.spring_rate_n_per_m" in self:
            return self.value(f"{axle}.spring_rate_n_per_m")
        return None

    @property
    def stiffness_known(self) -> bool:
        """A spring's wheel rate or an axle's roll stiffness is given: the slow travels see the sprung mass against
        it (:data:`replay.fit.slow_response.SPRUNG_MASS`)."""
        return any(
            self.wheel_rate_spread(axle) is not False or f"{axle}.roll_stiffness_nm_per_deg" in self for axle in AXLES
        )

    def pinned(self, car: Car) -> dict[str, float | None]:
        """Identification's parameters (replay/fit/slow_response.py) the facts give, on ``car`` as they set it: None
        where fixed (not fitted), else the prior spread of its log factor."""
        out = {}
        for name in PINNED_AS_GIVEN:
            fact = self.get(name)
            if fact is not None:
                out[name] = None if fact.fixed else fact.relative_spread()
        mass, share = self.get("mass_kg"), self.get("front_weight_share")
        if mass is not None:
            out["sprung_mass_kg"] = None if mass.fixed else mass.relative_spread(car.sprung_mass_kg)
        if share is not None:  # the sprung share a2 / l moves by the whole car's share times M / m_s
            sprung_share = car.a2_m / car.wheelbase_m
            spread = share.uncertainty * car.mass_kg / car.sprung_mass_kg / sprung_share if not share.fixed else None
            out["front_weight_share"] = spread
        for axle in AXLES:
            spread = self.wheel_rate_spread(axle)
            if spread is not False:
                out[f"{axle}.spring_wheel_rate_n_per_m"] = spread
        return out

    def coil_without_ratio(self, axle: str) -> bool:
        """The coil's rate is given on ``axle`` and its motion ratio is not: identification fits the ratio
        (:data:`replay.fit.slow_response.SPRING_MOTION_RATIOS`), the wheel rate with it."""
        return f"{axle}.spring_rate_n_per_m" in self and f"{axle}.spring_motion_ratio" not in self

    def informs(self, name: str) -> str | None:
        """The identification parameter fact ``name`` gives its start and prior to, None where it gives none."""
        axle, _, key = name.rpartition(".")
        if name in PINNED_AS_GIVEN or name == "front_weight_share":
            return name
        if name == "mass_kg":
            return "sprung_mass_kg"
        if key in ("wheel_rate_n_per_m", "spring_rate_n_per_m", "spring_motion_ratio") and axle in AXLES:
            return f"{axle}.spring_wheel_rate_n_per_m" if self.wheel_rate_spread(axle) else None
        return None

    def wheel_rate_spread(self, axle: str) -> float | None | bool:
        """What the facts say of ``axle``'s spring wheel rate, identification's parameter: None where it is fixed
        (the wheel rate given exactly, or the coil's rate and the motion ratio), a relative prior spread where they
        give it with an uncertainty, False where they do not pin it (the coil's rate without the motion ratio leaves
        the ratio, so the wheel rate, to the fit)."""
        wheel = self.get(f"{axle}.wheel_rate_n_per_m")
        if wheel is not None:
            return None if wheel.fixed else wheel.relative_spread()
        coil, ratio = self.get(f"{axle}.spring_rate_n_per_m"), self.get(f"{axle}.spring_motion_ratio")
        if coil is None or ratio is None:
            return False
        if coil.fixed and ratio.fixed:
            return None
        coil_spread = 0.0 if coil.fixed else coil.relative_spread()
        ratio_spread = 0.0 if ratio.fixed else ratio.relative_spread()
        return math.hypot(coil_spread, 2 * ratio_spread)


def _flattened(data: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        is_prior = isinstance(value, dict) and {"value", "uncertainty"} >= set(value) and "value" in value
        if isinstance(value, dict) and not is_prior:
            out |= _flattened(value, f"{name}.")
        else:
            out[name] = value
    return out


def _fact(source: str, name: str, entry, label: str) -> Fact:
    unit, what, (low, high) = KEYS[name]
    shown = f" [{unit}]" if unit else ""
    value, uncertainty = (entry["value"], entry.get("uncertainty")) if isinstance(entry, dict) else (entry, None)
    if isinstance(entry, dict) and uncertainty is None:
        raise KnownFactsError(f"{source}: {name}: a table needs value and uncertainty, got {entry!r:.80}")
    if name in CURVES:
        return Fact(name, _curve(source, name, entry, (low, high)), None, label)
    count = 4 if name == "corner_weights_n" else 1
    values = value if isinstance(value, list) else [value]
    if len(values) != count or not all(_is_number(v) and low <= v <= high for v in values):
        expected = f"four numbers in [{low:g}, {high:g}]" if count == 4 else f"a number in [{low:g}, {high:g}]"
        raise KnownFactsError(f"{source}: {name}{shown} ({what}): expected {expected}, got {value!r:.80}")
    if uncertainty is not None and not (_is_number(uncertainty) and uncertainty > 0):
        raise KnownFactsError(f"{source}: {name}.uncertainty{shown}: expected a positive number, got {uncertainty!r}")
    if uncertainty is not None and count == 4:
        raise KnownFactsError(f"{source}: {name}: the scales' corner weights are taken as exact: give four numbers")
    parsed = tuple(float(v) for v in values) if count == 4 else float(values[0])
    return Fact(name, parsed, None if uncertainty is None else float(uncertainty), label)


def _curve(source: str, name: str, entry, force_limits: tuple[float, float]) -> tuple[tuple[float, float], ...]:
    pairs = entry if isinstance(entry, list) else []
    if len(pairs) < 2 or not all(
        isinstance(p, list) and len(p) == 2 and all(map(_is_number, p)) and force_limits[0] <= p[1] <= force_limits[1]
        for p in pairs
    ):
        raise KnownFactsError(
            f"{source}: {name}: expected a measured curve, [[velocity m/s, force N], ...] (at least two points, "
            f"forces in [{force_limits[0]:g}, {force_limits[1]:g}]) and no uncertainty, got {entry!r:.80}"
        )
    return tuple((float(x), float(y)) for x, y in pairs)


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


CORNER_WEIGHT_TOLERANCE = 0.01
"""How far the whole car's mass or front share may be from what its corner weights give (a share of it)."""


def _with_corner_weights(source: str, facts: dict[str, Fact]) -> dict[str, Fact]:
    """``facts`` with the whole car's mass and front weight share that its corner weights give; a mass or share
    given beside them must agree within :data:`CORNER_WEIGHT_TOLERANCE`."""
    corners = facts.get("corner_weights_n")
    if corners is None:
        return facts
    total_n = sum(corners.value)
    derived = {"mass_kg": total_n / GRAVITY_MPS2, "front_weight_share": (corners.value[0] + corners.value[1]) / total_n}
    for name, value in derived.items():
        given = facts.get(name)
        if given is not None and abs(given.value - value) > CORNER_WEIGHT_TOLERANCE * value:
            raise KnownFactsError(
                f"{source}: {name}: {given.value:g} where corner_weights_n gives {value:.4g}; give one of them"
            )
    return facts | {name: Fact(name, value, None, corners.source) for name, value in derived.items()}
