"""The car's fixed data (masses, inertias, geometry), read from its MJCF so that the model is the one source.

Table 1 of the paper lists a "dynamic tyre radius" of 0.66 m front and 0.70 m rear. A 0.66 m radius
is a 1.32 m wheel, twice an IndyCar's; we read those numbers as diameters, so the unsprung COG
height used in load transfer is 0.33 / 0.35 m (``mjcf/car.xml`` custom numerics).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np

from replay.drive import CORNERS

MJCF_DIR = Path(__file__).resolve().parent.parent / "mjcf"
CAR_XML = MJCF_DIR / "car.xml"
RIG_XML = MJCF_DIR / "rig.xml"
GRAVITY_MPS2 = 9.81


@dataclasses.dataclass(frozen=True)
class Car:
    """What does not change with the setup. Axle arrays are (front, rear); corner arrays fl, fr, rl, rr.

    Attributes:
        sprung_mass_kg: m_s.
        unsprung_mass_kg: (4,), per corner.
        roll_inertia_kgm2, pitch_inertia_kgm2: J_x, J_y of the sprung body about its COG.
        a1_m, a2_m: COG to front and rear axle.
        track_m: (2,), t_1, t_2.
        unsprung_cog_height_m: (2,), r_1, r_2.
    """

    sprung_mass_kg: float
    unsprung_mass_kg: np.ndarray
    roll_inertia_kgm2: float
    pitch_inertia_kgm2: float
    a1_m: float
    a2_m: float
    track_m: np.ndarray
    unsprung_cog_height_m: np.ndarray

    @classmethod
    def from_model(cls, model: mujoco.MjModel, prefix: str = "") -> Car:
        chassis = model.body(prefix + "chassis")
        wheels = [model.body(f"{prefix}{c}_wheel") for c in CORNERS]
        position = np.array([w.pos for w in wheels])
        return cls(
            sprung_mass_kg=float(chassis.mass[0]),
            unsprung_mass_kg=np.array([float(w.mass[0]) for w in wheels]),
            roll_inertia_kgm2=float(chassis.inertia[0]),
            pitch_inertia_kgm2=float(chassis.inertia[1]),
            a1_m=float(position[0, 0]),
            a2_m=float(-position[2, 0]),
            track_m=np.array([position[0, 1] - position[1, 1], position[2, 1] - position[3, 1]]),
            unsprung_cog_height_m=np.array(
                [float(model.numeric(f"{prefix}{axle}_unsprung_cog_height_m").data[0]) for axle in ("front", "rear")]
            ),
        )

    @classmethod
    def default(cls) -> Car:
        """The IndyCar of ``mjcf/car.xml``."""
        return cls.from_model(mujoco.MjModel.from_xml_path(str(CAR_XML)))

    @property
    def wheelbase_m(self) -> float:
        return self.a1_m + self.a2_m

    @property
    def mass_kg(self) -> float:
        return self.sprung_mass_kg + float(self.unsprung_mass_kg.sum())

    @property
    def axle_sprung_mass_kg(self) -> np.ndarray:
        """(2,), m_s,1 = m_s a2 / l and m_s,2 = m_s a1 / l."""
        return self.sprung_mass_kg * np.array([self.a2_m, self.a1_m]) / self.wheelbase_m

    @property
    def axle_unsprung_mass_kg(self) -> np.ndarray:
        """(2,), both wheels of each axle."""
        return np.array([self.unsprung_mass_kg[:2].sum(), self.unsprung_mass_kg[2:].sum()])

    @property
    def corner_x_m(self) -> np.ndarray:
        """(4,), corner position ahead of the COG."""
        return np.array([self.a1_m, self.a1_m, -self.a2_m, -self.a2_m])

    @property
    def corner_y_m(self) -> np.ndarray:
        """(4,), corner position left of the COG."""
        half = self.track_m / 2
        return np.array([half[0], -half[0], half[1], -half[1]])

    @property
    def static_spring_load_n(self) -> np.ndarray:
        """(4,), sprung weight carried by each corner's spring at design position."""
        return np.repeat(self.axle_sprung_mass_kg / 2, 2) * GRAVITY_MPS2

    @property
    def static_tyre_load_n(self) -> np.ndarray:
        """(4,), sprung plus unsprung weight on each tyre at rest."""
        return self.static_spring_load_n + self.unsprung_mass_kg * GRAVITY_MPS2
