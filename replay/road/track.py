"""The embedded default lap: a synthetic street-circuit lap, generated as a :class:`~replay.road.drive.Drive`.

The lap is SYNTHETIC: no telemetry went into it. It stands in for the Houston street-circuit
telemetry of the paper (D'Andrea et al. 2021, docs/physics.md section 1), which is not public, and is
built in the spirit of that circuit: a closed, clockwise street course of 2.41 km whose nine
corners are 90-degree street corners of 14-35 m radius, except a 180-degree hairpin of 12 m and a
fast sweeper of 150 m, with long straights of 500 m and 394 m, laid partly on rough concrete
(parking-lot slabs with expansion joints) and partly on smoother asphalt, with a few bumps and
kerbs. :data:`TRACK` describes it; :func:`default_lap` drives it. Its road is faded in over the first
:data:`FADE_IN_S`, and the rig starts the car in its steady state under the lap's first inputs
(:meth:`replay.engine.rig.PostRig.initial_state`), so that t = 0 carries no transient.

Speed: a quasi-steady-state lap-time simulation on the track's curvature (forward pass limited by
power and traction, backward pass by braking, both inside a friction ellipse), over a periodic
(flying) lap. Curvature is averaged over :data:`CLOTHOID_LENGTH_M` of distance, which turns every
joint between a straight and an arc into a linear curvature ramp (a clothoid), so a_y has no steps;
speed is smoothed in time over :data:`BRAKE_RISE_S` (a brake pressure or throttle rise time) and
a_x = dv/dt of that speed, so a_x has no impulses. a_y = v^2 * curvature, curvature > 0 to the left.

Vehicle limits (plausible IndyCar road/street-course numbers, chosen for the resulting lateral,
braking and top-speed figures, not fitted to any car or taken from published team data):

- mass 730 kg: Table 1's 673.44 kg vehicle plus a driver (docs/physics.md section 3);
- power 550 kW at the wheels, about 740 hp: the top of the range quoted for IndyCar's 2.2 l
  twin-turbo V6 with push-to-pass;
- downforce C_L A = 1.5 m^2, the baseline setup's (replay/full_car/setups/baseline.toml), and drag C_D A =
  1.2 m^2 at air density 1.2 kg/m^3: about 0.6 g of downforce at 70 m/s. The lap asks of the car
  no more lateral force than its own tyres and downforce give: a lap driven on more downforce than
  the rig applies leaves the inside wheels without load in every fast corner;
- tyre friction mu = 1.5 laterally and 1.6 longitudinally on the normal load m g + downforce, so
  a_y_max(v) = g (mu_lat + k_aero v^2) with k_aero = mu_lat rho C_L A / (2 m g): about 1.5 g at
  walking pace, 2.4 g at 70 m/s (2.1 g in the 150 m sweeper); braking about -3.3 g from 78 m/s with drag;
- traction on the driven rear axle, which carries a1 / l = 58.4 % of the load (Table 1).

Road: one absolute height profile per wheel track (left, right) as a function of distance,
periodic over the lap, sampled at each wheel's distance: front wheels at the car's distance s(t),
rear wheels at s(t) - wheelbase, i.e. the front road delayed by wheelbase / speed. The same left
and right profiles serve the front (1.70 m track) and rear (1.58 m) axles. The profile is

- an ISO 8608 random profile with displacement PSD Gd(n) = Gd(n0) (n / n0)^-2, n0 = 0.1 cycles/m,
  Gd(n0) = 8e-6 m^3 on asphalt (half class A's geometric mean: a street circuit's resurfaced
  asphalt) and 32e-6 m^3 on the concrete (the class A/B boundary), over 0.01-10 cycles/m, by random
  phases on the lap's own frequency grid (k / lap length, one inverse FFT; seeded): 2.8 and 5.7 mm
  RMS over that band. At speed this puts the travels' 5-10 Hz and 10-30 Hz levels on those of a
  logged lap of a permanent circuit (Calder Park, docs/tyre_contact.md); a rougher road threw the
  lightly loaded inside front wheel off the road all through the corners.
  The class changes over :data:`SURFACE_BLEND_M` so the road has no steps;
- left/right coherence: the right track takes the left track's phase with weight gamma(n) and an
  independent phase with weight sqrt(1 - gamma^2), so both tracks keep the same PSD and their
  magnitude-squared coherence is gamma^2, with gamma(n) = exp(-n B / :data:`COHERENCE_LENGTH_M`),
  B the mean track width. This simple exponential is a stand-in for the measured shapes (Bogsch,
  Ammon: near 1 at long wavelengths, falling with wavenumber times track width): gamma^2 is about
  0.85 at 20 m wavelengths and 0.04 at 1 m. It was chosen for having one parameter, not fitted to
  a measured road;
- concrete expansion joints every :data:`SEAM_SPACING_M` on concrete, across both tracks: raised
  cosine dips or ridges 3-6 mm high (seeded) and :data:`SEAM_WIDTH_M` long, the width of a tyre
  contact patch that envelopes the sharp joint;
- the bumps (:class:`Bump`) of :data:`TRACK`: raised-cosine humps across both tracks;
- kerbs at chosen corners, under the inside wheels only (the right track in a right-hand corner),
  trapezoidal with :data:`KERB_RAMP_M` ramps, centred on the apex.

Nothing is removed: the random part has zero mean over the lap before the class gain is applied,
and the lap mean of the whole road stays well under a millimetre.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.ndimage import gaussian_filter1d, uniform_filter1d

from replay.conventions import GRAVITY_MPS2
from replay.road.drive import Drive, DriveError

WHEELBASE_M = 3.084
TRACK_WIDTH_M = (1.70 + 1.58) / 2
"""Mean of the front and rear track widths (docs/physics.md section 3), m: the left/right spacing of the road."""

MASS_KG = 730.0
POWER_W = 550e3
MU_LAT = 1.5
MU_LONG = 1.6
CLA_M2 = 1.5
CDA_M2 = 1.2
AIR_DENSITY_KGPM3 = 1.2
REAR_LOAD_SHARE = 1.836 / 3.084
"""a1 / l (mjcf/full_car/car.xml): the driven rear axle's share of the normal load."""

CLOTHOID_LENGTH_M = 10.0
"""Curvature is averaged over this distance: the length of the curvature ramp at every segment joint."""
BRAKE_RISE_S = 0.03
"""Standard deviation of the Gaussian that smooths speed in time: throttle and brake pressure do not jump."""
SPEED_STEP_M = 0.5
"""Distance step of the lap-time simulation."""

N0_CYCLES_PER_M = 0.1
GD_N0_M3 = {"asphalt": 8e-6, "concrete": 32e-6}
"""ISO 8608 Gd(n0) per surface, m^3: asphalt in class A (half its geometric mean), concrete at the A/B boundary."""
BAND_CYCLES_PER_M = (0.01, 10.0)
COHERENCE_LENGTH_M = 1.0
ROAD_STEP_M = 0.025
"""Distance step of the road profile: four points per shortest generated wavelength (0.1 m)."""
SURFACE_BLEND_M = 10.0
SEAM_SPACING_M = 17.0
SEAM_WIDTH_M = 0.3
SEAM_HEIGHT_M = (0.003, 0.006)
KERB_RAMP_M = 0.5
FADE_IN_S = 1.0
"""The road comes in over the lap's first second (a quintic smoothstep, zero height, rate and acceleration at
t = 0), as a rig's drive file is faded in: the car starts at rest in its steady state on level posts."""


@dataclasses.dataclass(frozen=True)
class Bump:
    """A smooth hump across both wheel tracks: a raised cosine ``length_m`` long, ``height_m`` high.

    ``at_m`` is the distance of its crest from the start of its straight.
    """

    at_m: float
    length_m: float
    height_m: float


def _check_surface(surface: str) -> None:
    if surface not in GD_N0_M3:
        raise ValueError(f"surface: expected one of {', '.join(GD_N0_M3)}, got {surface!r}")


@dataclasses.dataclass(frozen=True)
class Straight:
    """A straight of ``length_m`` on ``surface`` ("asphalt" or "concrete"), with optional bumps."""

    length_m: float
    surface: str = "asphalt"
    bumps: tuple[Bump, ...] = ()

    def __post_init__(self):
        _check_surface(self.surface)

    @property
    def curvature_1pm(self) -> float:
        return 0.0


@dataclasses.dataclass(frozen=True)
class Corner:
    """A constant-radius arc turning ``angle_deg`` to the ``direction`` ("left" or "right").

    A kerb (``kerb_height_m`` > 0) lies under the inside wheels only, centred on the apex (the
    middle of the arc), ``kerb_length_m`` long including its ramps.
    """

    radius_m: float
    angle_deg: float
    direction: str
    surface: str = "asphalt"
    kerb_height_m: float = 0.0
    kerb_length_m: float = 0.0

    def __post_init__(self):
        _check_surface(self.surface)
        if self.direction not in ("left", "right"):
            raise ValueError(f"direction: expected 'left' or 'right', got {self.direction!r}")

    @property
    def length_m(self) -> float:
        return self.radius_m * math.radians(self.angle_deg)

    @property
    def curvature_1pm(self) -> float:
        """1 / radius, > 0 turning left (ISO 8855)."""
        return (1.0 if self.direction == "left" else -1.0) / self.radius_m


TRACK = (
    Straight(170.0, "concrete"),  # start/finish straight over the parking-lot slabs, continuing from T9
    Corner(14.0, 90.0, "right", "concrete", kerb_height_m=0.040, kerb_length_m=4.0),  # T1
    Straight(190.0, "concrete"),
    Corner(30.0, 90.0, "left", kerb_height_m=0.025, kerb_length_m=5.0),  # T2
    Straight(190.0),
    Corner(150.0, 90.0, "right"),  # T3: the fast sweeper
    Straight(60.0, bumps=(Bump(30.0, 2.0, 0.015),)),
    Corner(20.0, 90.0, "right"),  # T4
    Straight(500.0, bumps=(Bump(180.0, 3.0, 0.012), Bump(360.0, 1.5, 0.018))),  # the longest straight
    Corner(20.0, 90.0, "right"),  # T5
    Straight(120.0),
    Corner(20.0, 90.0, "left", kerb_height_m=0.050, kerb_length_m=3.0),  # T6
    Straight(100.0),
    Corner(25.0, 90.0, "right"),  # T7
    Straight(394.0, "concrete"),
    Corner(12.0, 180.0, "right", "concrete", kerb_height_m=0.030, kerb_length_m=6.0),  # T8: the hairpin
    Straight(80.0, "concrete"),
    Corner(35.0, 90.0, "left", "concrete"),  # T9
    Straight(72.0, "concrete"),
)
"""The default circuit, in driving order from the start/finish line: clockwise, about 2.4 km."""


def _segment_starts_m() -> np.ndarray:
    """(len(TRACK) + 1,), m: distance of each segment's start, then the lap length."""
    return np.concatenate([[0.0], np.cumsum([seg.length_m for seg in TRACK])])


def _per_segment(s_m: np.ndarray, values: list) -> np.ndarray:
    """The value of the segment each distance in ``s_m`` (within one lap) lies on."""
    index = np.searchsorted(_segment_starts_m(), s_m, side="right") - 1
    return np.asarray(values)[np.clip(index, 0, len(TRACK) - 1)]


def _speed_mps(abs_curvature_1pm: np.ndarray, step_m: float) -> np.ndarray:
    """Quasi-steady-state speed on a periodic distance grid, m/s: min of a forward and a backward pass."""
    downforce_1pm = 0.5 * AIR_DENSITY_KGPM3 * CLA_M2 / MASS_KG  # downforce / (m v^2)
    drag_1pm = 0.5 * AIR_DENSITY_KGPM3 * CDA_M2 / MASS_KG
    # v^2 k = mu_lat (g + downforce v^2): no limit where the downforce alone holds the curvature
    excess_1pm = abs_curvature_1pm - MU_LAT * downforce_1pm
    v_limit = np.where(excess_1pm > 0, np.sqrt(MU_LAT * GRAVITY_MPS2 / np.maximum(excess_1pm, 1e-12)), np.inf)

    def grip_left(v: float, k: float) -> float:
        """Share of the longitudinal grip the friction ellipse leaves at lateral acceleration v^2 k."""
        ratio = v * v * k / (MU_LAT * (GRAVITY_MPS2 + downforce_1pm * v * v))
        return math.sqrt(max(1.0 - ratio * ratio, 0.0))

    # start at the slowest point, where the speed is at its limit, and close the loop there (plain floats: fast)
    start = int(np.argmin(v_limit))
    k_1pm = np.roll(abs_curvature_1pm, -start).tolist()
    k_1pm.append(k_1pm[0])
    v_mps = np.roll(v_limit, -start).tolist()
    v_mps.append(v_mps[0])
    for i in range(len(v_mps) - 1):
        v = v_mps[i]
        drive_mps2 = min(POWER_W / (MASS_KG * v), MU_LONG * REAR_LOAD_SHARE * (GRAVITY_MPS2 + downforce_1pm * v * v))
        a_mps2 = drive_mps2 * grip_left(v, k_1pm[i]) - drag_1pm * v * v
        v_mps[i + 1] = min(v_mps[i + 1], math.sqrt(max(v * v + 2.0 * a_mps2 * step_m, 0.0)))
    for i in range(len(v_mps) - 2, -1, -1):
        v = v_mps[i + 1]
        brake_mps2 = MU_LONG * (GRAVITY_MPS2 + downforce_1pm * v * v) * grip_left(v, k_1pm[i + 1])
        v_mps[i] = min(v_mps[i], math.sqrt(v * v + 2.0 * (brake_mps2 + drag_1pm * v * v) * step_m))
    return np.roll(np.asarray(v_mps[:-1]), start)


_Shape = Callable[[np.ndarray, float], np.ndarray]
"""A feature's height profile, 0 to 1, from (distance from its centre in m, its length in m)."""


def _add_shape(
    profile_m: np.ndarray, step_m: float, centre_m: float, length_m: float, height_m: float, shape: _Shape
) -> None:
    """Add ``height_m * shape(d_m, length_m)`` around ``centre_m`` to a periodic profile of step ``step_m``."""
    first, last = math.floor((centre_m - length_m / 2) / step_m), math.ceil((centre_m + length_m / 2) / step_m)
    index = np.arange(first, last + 1)
    profile_m[index % profile_m.size] += height_m * shape(index * step_m - centre_m, length_m)


def _raised_cosine(d_m: np.ndarray, length_m: float) -> np.ndarray:
    return np.where(np.abs(d_m) < length_m / 2, 0.5 * (1.0 + np.cos(2.0 * np.pi * d_m / length_m)), 0.0)


def _trapezoid(d_m: np.ndarray, length_m: float) -> np.ndarray:
    return np.clip((length_m / 2 - np.abs(d_m)) / KERB_RAMP_M, 0.0, 1.0)


def random_profile_m(rng: np.random.Generator, lap_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ISO 8608 part of the road: distance grid (n,) over one lap with a step near ROAD_STEP_M, and the
    left and right random profiles on it (coherent at long wavelengths, one class rougher on concrete), m."""
    n = round(lap_m / ROAD_STEP_M)
    step_m = lap_m / n
    s_m = np.arange(n) * step_m
    n_cpm = np.arange(n // 2 + 1) / lap_m
    band = (n_cpm >= BAND_CYCLES_PER_M[0]) & (n_cpm <= BAND_CYCLES_PER_M[1])
    # asphalt-class cosine amplitudes sqrt(2 Gd(n) dn), dn = 1 / lap; irfft wants them times n / 2
    amplitude_m = np.zeros(n_cpm.size)
    amplitude_m[band] = np.sqrt(2.0 * GD_N0_M3["asphalt"] * (n_cpm[band] / N0_CYCLES_PER_M) ** -2 / lap_m)
    gamma = np.exp(-n_cpm * TRACK_WIDTH_M / COHERENCE_LENGTH_M)
    common = np.exp(2j * np.pi * rng.random(n_cpm.size))
    own = np.exp(2j * np.pi * rng.random(n_cpm.size))
    left_m = np.fft.irfft(n / 2 * amplitude_m * common, n)
    right_m = np.fft.irfft(n / 2 * amplitude_m * (gamma * common + np.sqrt(1.0 - gamma**2) * own), n)

    is_concrete = [seg.surface == "concrete" for seg in TRACK]
    concrete_gain = math.sqrt(GD_N0_M3["concrete"] / GD_N0_M3["asphalt"])
    blend = uniform_filter1d(_per_segment(s_m, is_concrete).astype(float), round(SURFACE_BLEND_M / step_m), mode="wrap")
    gain = 1.0 + (concrete_gain - 1.0) * blend
    return s_m, left_m * gain, right_m * gain


def _road_m(rng: np.random.Generator, lap_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance grid (n,) over one lap, and the left and right road on it: random profile plus features, m."""
    s_m, left_m, right_m = random_profile_m(rng, lap_m)
    step_m = s_m[1] - s_m[0]
    is_concrete = [seg.surface == "concrete" for seg in TRACK]
    seams_m = np.arange(SEAM_SPACING_M / 2, lap_m, SEAM_SPACING_M)
    seams_m = seams_m[_per_segment(seams_m, is_concrete)]
    seam_heights_m = rng.uniform(*SEAM_HEIGHT_M, seams_m.size) * rng.choice([-1.0, 1.0], seams_m.size)
    for centre_m, height_m in zip(seams_m, seam_heights_m, strict=True):
        for profile_m in (left_m, right_m):
            _add_shape(profile_m, step_m, centre_m, SEAM_WIDTH_M, height_m, _raised_cosine)
    for start_m, seg in zip(_segment_starts_m(), TRACK, strict=False):
        if isinstance(seg, Straight):
            for bump in seg.bumps:
                for profile_m in (left_m, right_m):
                    _add_shape(profile_m, step_m, start_m + bump.at_m, bump.length_m, bump.height_m, _raised_cosine)
        elif seg.kerb_height_m > 0:
            inside_m = left_m if seg.direction == "left" else right_m
            apex_m = start_m + seg.length_m / 2
            _add_shape(inside_m, step_m, apex_m, seg.kerb_length_m, seg.kerb_height_m, _trapezoid)
    return s_m, left_m, right_m


def default_lap(*, seed: int = 2021, dt_s: float = 0.001) -> Drive:
    """One flying lap of :data:`TRACK` (about 64 s), starting on the start/finish line.

    Args:
        seed: seeds the road (random profile and seam heights); the same seed gives the same road.
            Speed, a_x and a_y do not depend on it.
        dt_s: s, step of the uniform time grid, which starts at 0.

    Returns:
        A :class:`~replay.road.drive.Drive` named "default_lap"; its rear wheels see the front road
        a wheelbase later (at the lap start, the end of the lap: it is a flying lap).

    Raises:
        DriveError: ``dt_s`` is not positive.
    """
    if not dt_s > 0:
        raise DriveError(f"dt_s: expected a positive step, got {dt_s}")
    starts_m = _segment_starts_m()
    lap_m = float(starts_m[-1])
    n = round(lap_m / SPEED_STEP_M)
    step_m = lap_m / n
    s_grid_m = np.arange(n) * step_m
    curvature_1pm = uniform_filter1d(
        _per_segment(s_grid_m, [seg.curvature_1pm for seg in TRACK]),
        size=round(CLOTHOID_LENGTH_M / step_m),
        mode="wrap",
    )
    v_grid = _speed_mps(np.abs(curvature_1pm), step_m)
    v_grid = np.append(v_grid, v_grid[0])  # closed: the lap ends where it started
    t_grid_s = np.concatenate([[0.0], np.cumsum(2.0 * step_m / (v_grid[1:] + v_grid[:-1]))])
    time_s = np.arange(math.floor(t_grid_s[-1] / dt_s) + 1) * dt_s
    speed_mps = gaussian_filter1d(np.interp(time_s, t_grid_s, v_grid), BRAKE_RISE_S / dt_s, mode="wrap")
    s_m = cumulative_trapezoid(speed_mps, dx=dt_s, initial=0.0)
    road_grid_m, left_m, right_m = _road_m(np.random.default_rng(seed), lap_m)
    road_m = np.column_stack(
        [np.interp(x, road_grid_m, side, period=lap_m) for x in (s_m, s_m - WHEELBASE_M) for side in (left_m, right_m)]
    )
    fade = np.clip(time_s / FADE_IN_S, 0.0, 1.0)
    road_m *= (fade**3 * (10.0 - 15.0 * fade + 6.0 * fade**2))[:, None]
    return Drive(
        name="default_lap",
        time_s=time_s,
        road_m=road_m,
        ax_mps2=np.gradient(speed_mps, dt_s),
        ay_mps2=speed_mps**2 * np.interp(s_m, s_grid_m, curvature_1pm, period=lap_m),
        speed_mps=speed_mps,
    )
