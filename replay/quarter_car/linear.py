"""The quarter car linearised about design position: closed-form transfer functions from road to every output,
and its modes, against which the simulated frequency response is checked (:mod:`replay.quarter_car.frf`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from replay.quarter_car.car import QuarterCar
from replay.quarter_car.setup import QuarterCarSetup


@dataclasses.dataclass(frozen=True)
class LinearQuarterCar:
    """The quarter car linearised about design position: the paper's eq. 1-2 with the sheet's rates at design.

    Attributes: masses m_s, m_u (kg); k, c, b between body and wheel (N/m, N s/m, kg); tyre p, c_t.
    """

    sprung_mass_kg: float
    unsprung_mass_kg: float
    stiffness_n_per_m: float
    damping_ns_per_m: float
    inerter_kg: float
    tyre_stiffness_n_per_m: float
    tyre_damping_ns_per_m: float

    @classmethod
    def from_setup(cls, car: QuarterCar, setup: QuarterCarSetup) -> LinearQuarterCar:
        corner = setup.corner
        return cls(
            car.sprung_mass_kg,
            car.unsprung_mass_kg,
            corner.spring_wheel_rate_n_per_m,
            corner.damper.slope_at(0.0) * corner.damper_motion_ratio**2,
            setup.inerter_kg,
            corner.tyre_stiffness_n_per_m,
            corner.tyre_damping_ns_per_m,
        )

    def transfer(self, freq_hz) -> dict[str, np.ndarray]:
        """Complex gains per unit road displacement at ``freq_hz``: body, wheel, travel (wheel - body) and tyre
        deflection (road - wheel), from Cramer's rule on the Laplace transform of eq. 1-2 at s = i 2 pi f."""
        s = 2j * np.pi * np.asarray(freq_hz, dtype=float)
        link = self.stiffness_n_per_m + self.damping_ns_per_m * s + self.inerter_kg * s**2
        tyre = self.tyre_stiffness_n_per_m + self.tyre_damping_ns_per_m * s
        body_row = self.sprung_mass_kg * s**2 + link
        det = body_row * (self.unsprung_mass_kg * s**2 + link + tyre) - link**2
        body = link * tyre / det
        wheel = body_row * tyre / det
        return {"body_m": body, "wheel_m": wheel, "travel_m": wheel - body, "tyre_deflection_m": 1.0 - wheel}

    def modes(self) -> list[tuple[float, float]]:
        """(undamped natural frequency Hz, damping ratio) of the body and wheel-hop modes, lowest first, from the
        eigenvalues of the free system (road held still). An oscillating mode is a complex pair r, conj(r):
        omega_n = |r|, zeta = -Re r / |r|; an overdamped one (zeta > 1) is a pair of real roots r1, r2 < 0:
        omega_n = sqrt(r1 r2), zeta = -(r1 + r2) / (2 sqrt(r1 r2))."""
        b = self.inerter_kg
        mass = np.array([[self.sprung_mass_kg + b, -b], [-b, self.unsprung_mass_kg + b]])  # body, wheel
        k, c = self.stiffness_n_per_m, self.damping_ns_per_m
        stiffness = np.array([[k, -k], [-k, k + self.tyre_stiffness_n_per_m]])
        damping = np.array([[c, -c], [-c, c + self.tyre_damping_ns_per_m]])
        inverse = np.linalg.inv(mass)
        state = np.block([[np.zeros((2, 2)), np.eye(2)], [-inverse @ stiffness, -inverse @ damping]])
        roots = np.linalg.eigvals(state)
        tolerance = 1e-9 * np.abs(roots).max()
        modes = [(abs(r), -r.real / abs(r)) for r in roots if r.imag > tolerance]
        real = np.sort(roots[np.abs(roots.imag) <= tolerance].real)
        modes += [(np.sqrt(r1 * r2), -(r1 + r2) / (2 * np.sqrt(r1 * r2))) for r1, r2 in real.reshape(-1, 2)]
        return sorted((float(w / (2 * np.pi)), float(z)) for w, z in modes)


def resonances(linear: LinearQuarterCar, output: str, *, max_hz: float = 40.0) -> list[tuple[float, float]]:
    """(frequency Hz, |gain|) of each local maximum of ``output``'s gain up to ``max_hz`` (a 0.01 Hz grid)."""
    freq_hz = np.arange(0.05, max_hz, 0.01)
    gain = np.abs(linear.transfer(freq_hz)[output])
    peaks = np.flatnonzero((gain[1:-1] > gain[:-2]) & (gain[1:-1] >= gain[2:])) + 1
    return [(float(freq_hz[k]), float(gain[k])) for k in peaks]
