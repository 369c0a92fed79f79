"""The quarter car's force elements (the full car's, on one corner), the reference its kernel must match."""

from __future__ import annotations

import dataclasses

import numpy as np

from replay.engine.forces import CoilSpring, Damper, Tyre, corner_elements
from replay.quarter_car.car import QuarterCar
from replay.quarter_car.setup import QuarterCarSetup


@dataclasses.dataclass(frozen=True)
class QuarterCarForces:
    """The quarter car's force elements (the full car's), and the generalised forces they produce."""

    car: QuarterCar
    setup: QuarterCarSetup
    spring: CoilSpring
    damper: Damper
    tyre: Tyre

    @classmethod
    def build(cls, car: QuarterCar, setup: QuarterCarSetup) -> QuarterCarForces:
        return cls(car, setup, *corner_elements(setup.corner, car.static_spring_load_n, car.static_tyre_load_n))

    def suspension_force_n(self, travel_m, travel_rate_mps):
        """Spring + stops + damper at the wheel, > 0 pushing the body up."""
        return self.spring.force_n(travel_m) + self.damper.force_n(None, travel_rate_mps)

    def generalised_force(self, q, v, road_m, road_rate_mps, ax_mps2=0.0, ay_mps2=0.0, *, speed_mps=0.0):
        """Generalised forces on (heave, travel) (..., 2) and the tyre load (..., 1), for coordinates ``q``,
        velocities ``v`` (..., 2) and the road under the wheel (..., 1). The body loads a_x, a_y and the speed do
        not act on a quarter car; they are taken for the rig's common callback signature."""
        wheel_m, wheel_rate_mps = q[..., 0] + q[..., 1], v[..., 0] + v[..., 1]
        tyre_n = self.tyre.force_n(road_m[..., 0] - wheel_m, road_rate_mps[..., 0] - wheel_rate_mps)
        suspension_n = self.suspension_force_n(q[..., 1], v[..., 1])
        return np.stack([tyre_n, tyre_n - suspension_n], axis=-1), tyre_n[..., None]
