"""The paper's quarter car (D'Andrea et al. 2021, section 2.2, eq. 1-2) on one post of the rig.

It is a second model of the same machinery, not a copy: its setup sheet has the full car's corner keys
(:class:`replay.setup.QuarterCarSetup`), its spring, damper and tyre are the full car's force elements
(:func:`replay.forces.corner_elements`), the compiled callback serves it with its own small kernel over
the same helpers (:func:`replay.callback.quarter_car_forces`), and :class:`QuarterCarRig` is a
:class:`replay.rig.PostRig`: the same post servo with feed-forward, drive preparation, batched
rollout and divergence handling as the seven-post rig. A drive's first road column (front left) is
the road under its wheel.

Coordinates: heave z of the sprung mass and travel s = wheel - body (> 0 in bump); the wheel is at
z + s. With road r, spring k, damper c, inerter b, tyre stiffness p and damping c_t, the paper's
eq. 1-2 (written about the static equilibrium) are

    m_s z'' = k s + c s' + b s''
    m_u (z + s)'' = -(k s + c s' + b s'') + p (r - z - s) + c_t (r' - z' - s')

and :class:`LinearQuarterCar` gives their closed-form transfer functions from road to every output,
against which the simulated frequency response is checked (:func:`frequency_response`).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from replay import callback
from replay.car import GRAVITY_MPS2, mjcf_path
from replay.drive import Drive
from replay.forces import CoilSpring, Damper, Tyre, corner_elements
from replay.inputs import sine_drive
from replay.rig import RIG_BANDWIDTH_HZ, DivergedError, PostRig, rollout_rigs
from replay.setup import QuarterCarSetup

QUARTER_CAR_XML = mjcf_path("quarter_car.xml")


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

    def generalised_force(self, q, v, road_m, road_rate_mps, ax_mps2=0.0, ay_mps2=0.0):
        """Generalised forces on (heave, travel) (..., 2) and the tyre load (..., 1), for coordinates ``q``,
        velocities ``v`` (..., 2) and the road under the wheel (..., 1). The body loads a_x, a_y do not act
        on a quarter car; they are taken for the rig's common callback signature."""
        wheel_m, wheel_rate_mps = q[..., 0] + q[..., 1], v[..., 0] + v[..., 1]
        tyre_n = self.tyre.force_n(road_m[..., 0] - wheel_m, road_rate_mps[..., 0] - wheel_rate_mps)
        suspension_n = self.suspension_force_n(q[..., 1], v[..., 1])
        return np.stack([tyre_n, tyre_n - suspension_n], axis=-1), tyre_n[..., None]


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


# -- the simulated quarter car -------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class QuarterCarResponse:
    """Time histories of one quarter car over one drive (n output steps), SI, > 0 up or in bump.

    Attributes:
        time_s: (n,). road_m: (n,) commanded road. post_m: (n,) the post the tyre stands on.
        body_m, wheel_m: (n,) displacements from design. travel_m: (n,) wheel - body.
        damper_velocity_mps: (n,) shaft velocity (motion ratio applied).
        tyre_deflection_m: (n,) post - wheel, the dynamic deflection (about the static one).
        tyre_load_n: (n,) total tyre load, never negative. body_accel_mps2: (n,) the sprung mass's acceleration.
    """

    time_s: np.ndarray
    road_m: np.ndarray
    post_m: np.ndarray
    body_m: np.ndarray
    wheel_m: np.ndarray
    travel_m: np.ndarray
    damper_velocity_mps: np.ndarray
    tyre_deflection_m: np.ndarray
    tyre_load_n: np.ndarray
    body_accel_mps2: np.ndarray

    def channels(self) -> dict[str, np.ndarray]:
        """Every channel by its name with unit, plus the tyre-load variation about its mean."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["tyre_load_variation_n"] = self.tyre_load_n - self.tyre_load_n.mean()
        return out


def quarter_car_spec(setup: QuarterCarSetup, *, visuals: bool = True) -> mujoco.MjSpec:
    """The quarter car on its post (``mjcf/quarter_car.xml``), the inerter as the travel joint's armature."""
    spec = mujoco.MjSpec.from_file(str(QUARTER_CAR_XML))
    spec.joint("travel").armature = setup.inerter_kg
    if not visuals:
        for element in [*spec.geoms, *spec.lights]:
            spec.delete(element)
    return spec


class QuarterCarRig(PostRig):
    """Quarter cars on their posts, ``setups[k]`` car k's :class:`QuarterCarSetup`; the rig's machinery and
    arguments (:class:`replay.rig.PostRig`)."""

    XML = QUARTER_CAR_XML
    CAR_JOINTS = ("heave", "travel")
    POST_JOINTS = ("post",)
    SANE_LIMITS = np.array([0.5, 0.25])
    SANE_UNITS = ("m", "m")
    BLOCK_SIZE = callback.QC_BLOCK_SIZE
    HELD_WORD = callback.QC_HELD

    MAGIC = callback.QUARTER_CAR_MAGIC
    CAR_SPACING_M = 1.0
    spec = staticmethod(quarter_car_spec)

    @functools.cached_property
    def car(self) -> QuarterCar:
        return QuarterCar.from_model(self.model, self.prefixes[0])

    def car_forces(self, prefix: str, setup: QuarterCarSetup) -> QuarterCarForces:
        return QuarterCarForces.build(QuarterCar.from_model(self.model, prefix), setup)

    def block(self, forces: QuarterCarForces, qadr: np.ndarray, hold_force: np.ndarray) -> np.ndarray:
        return callback.pack_quarter_car(
            forces, qadr, self.servo, tyre_on_road_input=self.tyre_on_road_input, hold_force=hold_force
        )

    def response(self, drive: Drive, qpos: np.ndarray, qvel: np.ndarray, car: int) -> QuarterCarResponse:
        """Car ``car``'s response from the states of :meth:`run`."""
        heave, travel = self.car_qadr[car]
        road = drive.road_m[:, 0]
        if self.tyre_on_road_input:  # the road and its rate as the callback had them at each step's start
            post, post_rate = road, callback.road_over_steps(road[:, None], self.timestep_s)[0][:, 0]
        else:
            post, post_rate = qpos[:, self.post_qadr[car, 0]], qvel[:, self.post_qadr[car, 0]]
        forces = self.forces[car]
        q = qpos[:, [heave, travel]]
        v = qvel[:, [heave, travel]]
        _, tyre = forces.generalised_force(q, v, post[:, None], post_rate[:, None])
        wheel = q[:, 0] + q[:, 1]
        return QuarterCarResponse(
            time_s=drive.time_s,
            road_m=road,
            post_m=post,
            body_m=q[:, 0],
            wheel_m=wheel,
            travel_m=q[:, 1],
            damper_velocity_mps=v[:, 1] * forces.damper.motion_ratio,
            tyre_deflection_m=post - wheel,
            tyre_load_n=tyre[:, 0],
            body_accel_mps2=np.gradient(v[:, 0], self.timestep_s),
        )


# -- frequency response from simulation ---------------------------------------------------------------

FIT_WINDOW_S = 2.0
"""Stepped-sine steady state is fitted over the whole cycles in the last this-many seconds."""
SETTLE_S = 6.0
"""Before that the start-up transient dies out: the body mode (zeta 0.19 at 5.25 Hz) decays by e in 0.16 s."""


def phasor(time_s: np.ndarray, values: np.ndarray, frequency_hz: float) -> complex:
    """Complex amplitude X of values ~ Re(X exp(i 2 pi f t)) + offset, by least squares."""
    w = 2 * np.pi * frequency_hz * time_s
    basis = np.column_stack([np.cos(w), np.sin(w), np.ones_like(w)])
    (a, b, _), *_ = np.linalg.lstsq(basis, values, rcond=None)
    return complex(a, -b)


def frequency_response(
    setup: QuarterCarSetup, freq_hz: Sequence[float], *, amplitude_m: float = 1e-3
) -> dict[str, np.ndarray]:
    """Complex gains of body, wheel, travel and tyre deflection per unit post displacement, measured on the rig:
    one stepped sine per frequency (one quarter car each, all in one rollout), its steady state fitted over
    :data:`FIT_WINDOW_S` after :data:`SETTLE_S`. Small ``amplitude_m`` keeps the tyre on the ground."""
    freq_hz = np.asarray(freq_hz, dtype=float)
    rigs = [QuarterCarRig([setup], visuals=False) for _ in freq_hz]
    drives = [
        rig.prepare(sine_drive(f, amplitude_m, SETTLE_S + FIT_WINDOW_S, dt_s=rig.timestep_s))
        for rig, f in zip(rigs, freq_hz, strict=True)
    ]
    rolled = rollout_rigs(
        rigs,
        [rig.controls(d) for rig, d in zip(rigs, drives, strict=True)],
        [rig.initial_state(d) for rig, d in zip(rigs, drives, strict=True)],
        hold_diverged=False,
    )
    out = {
        name: np.empty(freq_hz.size, dtype=complex) for name in ("body_m", "wheel_m", "travel_m", "tyre_deflection_m")
    }
    for k, (rig, drive, (qpos, qvel, _), f) in enumerate(zip(rigs, drives, rolled, freq_hz, strict=True)):
        response = rig.response(drive, qpos, qvel, 0)
        window_s = np.floor(FIT_WINDOW_S * f) / f if FIT_WINDOW_S * f >= 1 else 1.0 / f
        inside = response.time_s >= response.time_s[-1] - window_s
        t = response.time_s[inside]
        post = phasor(t, response.post_m[inside], f)
        for name in out:
            out[name][k] = phasor(t, getattr(response, name)[inside], f) / post
    return out


# -- python -m replay.quarter_car ------------------------------------------------------------------------

FRF_CHECK_HZ = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 13.0, 16.0, 20.0, 25.0, 30.0)
"""Where the CLI measures the simulated frequency response against the closed form."""
TIME_CHANNELS = {
    "road_m": ("road", "mm", 1e3),
    "travel_m": ("suspension travel", "mm", 1e3),
    "tyre_deflection_m": ("tyre deflection", "mm", 1e3),
    "body_accel_mps2": ("body acceleration", "m/s^2", 1.0),
}


def frequency_response_png(path, setup: QuarterCarSetup, measured_hz, measured: dict[str, np.ndarray]) -> None:
    """Closed-form gain and phase of travel and tyre deflection (lines) and the simulated stepped sines (dots)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from replay.files import atomic_path

    linear = LinearQuarterCar.from_setup(QuarterCar.from_model(quarter_car_spec(setup).compile()), setup)
    freq_hz = np.geomspace(0.3, 40.0, 400)
    closed = linear.transfer(freq_hz)
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for column, output in enumerate(("travel_m", "tyre_deflection_m")):
        gain, phase = axes[0, column], axes[1, column]
        gain.loglog(freq_hz, np.abs(closed[output]), color="0.3", label="closed form (eq. 1-2)")
        gain.loglog(measured_hz, np.abs(measured[output]), "o", color="tab:red", ms=4, label="simulated on the rig")
        phase.semilogx(freq_hz, np.degrees(np.angle(closed[output])), color="0.3")
        phase.semilogx(measured_hz, np.degrees(np.angle(measured[output])), "o", color="tab:red", ms=4)
        for f_hz, zeta in linear.modes():
            for ax in (gain, phase):
                ax.axvline(f_hz, color="tab:blue", alpha=0.4, lw=0.8)
            gain.text(f_hz, gain.get_ylim()[0] * 1.5, f" {f_hz:.1f} Hz, zeta {zeta:.2f}", fontsize=7, rotation=90)
        gain.set_title(f"{output} / road displacement", fontsize=9)
        gain.set_ylabel("gain [m/m]")
        phase.set_ylabel("phase [deg]")
        phase.set_xlabel("frequency [Hz]")
        gain.legend(fontsize=7)
        for ax in (gain, phase):
            ax.grid(alpha=0.3, which="both")
    fig.suptitle(
        f"{setup.name}: k {linear.stiffness_n_per_m:.0f} N/m, c {linear.damping_ns_per_m:.0f} N s/m, "
        f"b {linear.inerter_kg:g} kg"
    )
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def time_png(path, response: QuarterCarResponse, title: str) -> None:
    """Road, travel, tyre deflection and body acceleration against time (the paper's Figures 16-17)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from replay.files import atomic_path

    channels = response.channels()
    fig, axes = plt.subplots(len(TIME_CHANNELS), 1, figsize=(11, 9), sharex=True)
    for ax, (name, (label, unit, factor)) in zip(axes, TIME_CHANNELS.items(), strict=True):
        ax.plot(response.time_s, channels[name] * factor, lw=0.8)
        ax.set_ylabel(f"{label} [{unit}]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def build_parser():
    import argparse

    from replay.inputs import BELGIAN_BLOCK_SPEED_MPS, INPUTS, PAPER_SINE_HZ

    parser = argparse.ArgumentParser(
        prog="python -m replay.quarter_car",
        description="Replay the paper's quarter car on one post over a road input, and check its frequency "
        "response against the closed form.",
    )
    choices = [name for name in INPUTS if name != "default-lap"] + ["belgian-block"]
    parser.add_argument("--input", choices=choices, default="sine", help="road input. Default: %(default)s")
    parser.add_argument("--frequency", type=float, default=PAPER_SINE_HZ, help="sine frequency, Hz. Default: 1")
    parser.add_argument("--crg", type=Path, help="OpenCRG road file for --input belgian-block")
    parser.add_argument(
        "--speed", type=float, default=BELGIAN_BLOCK_SPEED_MPS, help="speed over the CRG road, m/s. Default: 8.33"
    )
    parser.add_argument("--setup", type=Path, help="quarter-car setup sheet. Default: replay/setups/quarter_car.toml")
    parser.add_argument("--inerter", type=float, help="override the sheet's inerter, kg")
    parser.add_argument(
        "--out", type=Path, default=Path("logs") / "quarter_car", help="output folder. Default: %(default)s"
    )
    return parser


def main(argv=None) -> int:
    import json
    import sys

    from replay.crg import CrgError
    from replay.drive import DriveError
    from replay.files import append_suffix, write_atomically
    from replay.inputs import INPUTS, belgian_block_drive, sine_drive
    from replay.record import channel_units, format_summary_table, write_parquet
    from replay.response import summary_metrics
    from replay.setup import QUARTER_CAR_BASELINE, SetupError, load_quarter_car_setup

    args = build_parser().parse_args(argv)
    try:
        setup = load_quarter_car_setup(args.setup or QUARTER_CAR_BASELINE)
        if args.inerter is not None:
            if not args.inerter >= 0:
                raise SetupError(f"--inerter: expected a non-negative inerter, kg, got {args.inerter}")
            setup = dataclasses.replace(setup, name=f"{setup.name}_inerter_{args.inerter:g}kg", inerter_kg=args.inerter)
        if args.input == "sine" and not 0 < args.frequency <= RIG_BANDWIDTH_HZ:
            raise ValueError(
                f"--frequency: expected a sine frequency in (0, {RIG_BANDWIDTH_HZ:g}] Hz (the rig's bandwidth), "
                f"got {args.frequency:g}"
            )
        if args.input == "belgian-block":
            if args.crg is None:
                raise CrgError(
                    "--crg: --input belgian-block needs the road file (e.g. ../shared/data/belgian_block.crg)"
                )
            drive = belgian_block_drive(args.crg, speed_mps=args.speed)
        elif args.input == "sine":
            drive = sine_drive(args.frequency)
        else:
            drive = INPUTS[args.input]()
        rig = QuarterCarRig([setup])
        drive = rig.prepare(drive)
        qpos, qvel = rig.run(drive)
        measured = frequency_response(setup, FRF_CHECK_HZ)
    except (SetupError, CrgError, DriveError, DivergedError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    response = rig.response(drive, qpos, qvel, 0)
    linear = LinearQuarterCar.from_setup(rig.car, setup)
    closed = linear.transfer(np.array(FRF_CHECK_HZ))
    error = {name: float(np.max(np.abs(np.abs(measured[name]) / np.abs(closed[name]) - 1))) for name in closed}
    metrics = summary_metrics(response)
    record = {
        "setup_name": setup.name,
        "input": drive.name,
        "linear": dataclasses.asdict(linear),
        "modes": [{"frequency_hz": f, "damping_ratio": z} for f, z in linear.modes()],
        "resonances": {o: [{"frequency_hz": f, "gain": g} for f, g in resonances(linear, o)] for o in closed},
        "frequency_response_max_error": error,
        "metrics": metrics,
        "units": channel_units(metrics),
    }
    stem = args.out / f"{setup.name}_{drive.name}"
    paths = {suffix: append_suffix(stem, suffix) for suffix in (".summary.json", ".time.png", ".response.parquet")}
    frf_path = append_suffix(args.out / setup.name, ".frequency_response.png")
    write_atomically(paths[".summary.json"], json.dumps(record, indent=1, allow_nan=False) + "\n")
    time_png(paths[".time.png"], response, f"{setup.name} over {drive.name}")
    write_parquet(paths[".response.parquet"], response)
    frequency_response_png(frf_path, setup, np.array(FRF_CHECK_HZ), measured)
    print(format_summary_table({k: metrics[k] for k in ("travel_m", "tyre_deflection_m", "body_accel_mps2")}))
    for (f_hz, zeta), mode in zip(linear.modes(), ("body", "wheel hop"), strict=True):
        print(f"{mode} mode: {f_hz:.2f} Hz, damping ratio {zeta:.3f}")
    for output in closed:
        peaks = ", ".join(f"peak {g:.3f} at {f:.2f} Hz" for f, g in resonances(linear, output))
        print(f"{output} / road: {peaks or 'no peak'}")
    print(
        "simulated vs closed-form gain, 0.5-30 Hz, worst: "
        + ", ".join(f"{k} {100 * v:.3f} %" for k, v in error.items())
    )
    print("wrote " + ", ".join(str(path) for path in [*paths.values(), frf_path]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
