"""The quarter car's fixed data: its sprung and unsprung masses, read from its MJCF (``mjcf/quarter_car/``), as the
full car's are read from its vehicle sheet."""

from __future__ import annotations

import dataclasses

import mujoco

from replay.conventions import GRAVITY_MPS2
from replay.engine.templates import mjcf_path

QUARTER_CAR_XML = mjcf_path("quarter_car/scene.xml")


@dataclasses.dataclass(frozen=True)
class QuarterCar:
    """The quarter car's fixed data, read from its MJCF."""

    sprung_mass_kg: float
    unsprung_mass_kg: float

    @classmethod
    def from_model(cls, model: mujoco.MjModel, prefix: str = "") -> QuarterCar:
        return cls(float(model.body(prefix + "body").mass[0]), float(model.body(prefix + "wheel").mass[0]))

    @classmethod
    def default(cls) -> QuarterCar:
        return cls.from_model(mujoco.MjModel.from_xml_path(str(QUARTER_CAR_XML)))

    @property
    def static_spring_load_n(self) -> float:
        return self.sprung_mass_kg * GRAVITY_MPS2

    @property
    def static_tyre_load_n(self) -> float:
        return (self.sprung_mass_kg + self.unsprung_mass_kg) * GRAVITY_MPS2
