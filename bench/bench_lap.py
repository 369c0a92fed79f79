"""Replay of the default lap for one setup, against the bare MuJoCo engine in the same run.

The bare engine steps the same rig (bodies, joints, posts, integrator, step, controls) with the
suspension as MuJoCo's own linear elements: joint stiffness and damping on the travels, a fixed
tendon per anti-roll bar, a spatial tendon spring per tyre; and the aeroloaders' body loads, which
the full model's callback applies at their sites, as its cheapest native equivalent: a motor on
each of heave, pitch and roll (joint transmissions, no site Jacobians), at the design angles.
Ratios, not absolute times, are what to compare: the machine is shared and noisy. A row times the car
with the optional elements (``replay/full_car/setups/heave.toml``: heave springs, dampers and stops, corner
inerters) on the same lap, against today's model in the same run, and one with heave inerters added
(``replay/full_car/setups/heave_inerter.toml``: the control callback's mass correction, docs/physics.md section 4b).
``--cars N`` puts N cars of each kind in one model, as a sweep's batch does.

With ``--levels`` it prints instead what the default lap does to the car per corner and band: travel
RMS beside the Calder log's (``examples/motec_calder_2005.ld``, another car on a permanent
circuit), tyre-load variation RMS as a share of the mean load, and the flights.

    python bench/bench_lap.py [--repeat 3] [--cars 8] [--levels]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout
from scipy import signal

from replay.conventions import CORNERS
from replay.engine.response import BODY_BAND_HZ, MID_BAND_HZ, WHEEL_HOP_BAND_HZ, band_rms, flights, summary_metrics
from replay.engine.rig import batched_model
from replay.full_car.forces import CarForces, aeroloader_generalised_force
from replay.full_car.rig import POST_JOINTS, RIG_XML, Rig, car_spec
from replay.full_car.setup import SETUPS_DIR, load_setup
from replay.road.track import default_lap
from replay.telemetry.read import CHANNEL_MAPS, read_telemetry, select_lap

BODY_JOINTS = ("heave", "pitch", "roll")


def native_car_spec(forces: CarForces, *, visuals: bool = True) -> mujoco.MjSpec:
    """One car on its posts with linear native elements in place of the callback (springs at their design rates)."""
    car, setup = forces.car, forces.setup
    spec = car_spec(setup, car, visuals=visuals)
    for i, c in enumerate(CORNERS):
        axle = setup.axles[i // 2]
        joint = spec.joint(f"{c}_travel")
        joint.stiffness = [axle.spring_wheel_rate_n_per_m, 0.0, 0.0]  # linear term only
        joint.springref = car.static_spring_load_n[i] / axle.spring_wheel_rate_n_per_m
        joint.damping = [axle.damper.slope_at(0.0) * axle.damper_motion_ratio**2, 0.0, 0.0]
        spec.body(f"{c}_wheel").add_site(name=f"{c}_hub")
        spec.body(f"{c}_post").add_site(name=f"{c}_pan")
        tyre = spec.add_tendon(
            name=f"{c}_tyre",
            stiffness=[axle.tyre_stiffness_n_per_m, 0.0, 0.0],
            damping=[axle.tyre_damping_ns_per_m, 0.0, 0.0],
        )
        tyre.wrap_site(f"{c}_pan")
        tyre.wrap_site(f"{c}_hub")
        tyre.springlength = [setup.cog_height_m - car.static_tyre_load_n[i] / axle.tyre_stiffness_n_per_m] * 2
    for j, (left, right) in enumerate((("fl", "fr"), ("rl", "rr"))):
        arb = spec.add_tendon(name=f"arb_{j}", stiffness=[forces.arbs[j].wheel_rate_n_per_m, 0.0, 0.0])
        arb.wrap_joint(f"{left}_travel", 1.0)
        arb.wrap_joint(f"{right}_travel", -1.0)
    for joint in BODY_JOINTS:
        spec.add_actuator(name=f"{joint}_load", target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    return spec


def native_rig(rig: Rig, *, visuals: bool = True) -> mujoco.MjModel:
    """The rig's batched model with every car's callback replaced by native linear elements (its controls:
    :func:`native_controls`)."""
    specs = [native_car_spec(forces, visuals=visuals) for forces in rig.forces]
    return batched_model(
        specs,
        template_xml=RIG_XML,
        block_size=Rig.LAYOUT.size,
        timestep_s=rig.timestep_s,
        integrator=int(rig.model.opt.integrator),
    )


def native_controls(rig: Rig, native: mujoco.MjModel, control: np.ndarray) -> np.ndarray:
    """The rig's controls (:meth:`Rig.controls`) for its :func:`native_rig`: the same post commands and userdata, and
    each car's aeroloader forces as heave, pitch and roll loads at the design angles."""
    out = np.zeros((control.shape[0], native.nu + native.nuserdata))
    out[:, native.nu :] = control[:, rig.model.nu : rig.model.nu + native.nuserdata]
    for k, prefix in enumerate(rig.prefixes):
        out[:, [native.actuator(prefix + name).id for name in POST_JOINTS]] = control[:, rig.post_actuators[k]]
        loads = aeroloader_generalised_force(rig.car, 0.0, 0.0, control[:, rig.aero_columns[k]].T)
        out[:, [native.actuator(f"{prefix}{joint}_load").id for joint in BODY_JOINTS]] = loads.T
    return out


def time_rollout(model, control, state, repeat):
    data = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_USERDATA
    best = np.inf
    for _ in range(repeat):
        started = time.perf_counter()
        rollout.rollout(model, data, state[None], control[None], control_spec=spec)
        best = min(best, time.perf_counter() - started)
    return best


BANDS = {"body_band_rms": BODY_BAND_HZ, "mid_band_rms": MID_BAND_HZ, "wheel_hop_band_rms": WHEEL_HOP_BAND_HZ}
"""summary_metrics' band keys: 0-5, 5-10 and 10-30 Hz."""
CALDER = Path(__file__).resolve().parents[1] / "examples" / "motec_calder_2005.ld"


def welch_band_rms(values: np.ndarray, dt_s: float) -> dict[str, float]:
    """Band RMS as :func:`replay.engine.response.summary_metrics` takes it (Welch, 4 s segments, mean removed)."""
    freq_hz, psd = signal.welch(values, fs=1.0 / dt_s, nperseg=int(round(4.0 / dt_s)), detrend="constant")
    return {name: band_rms(freq_hz, psd, band) for name, band in BANDS.items()}


def print_levels() -> None:
    rig = Rig([load_setup()])
    drive = rig.prepare(default_lap())
    response = rig.responses(drive, *rig.run(drive))[0]
    metrics = summary_metrics(response)
    log = select_lap(read_telemetry(CALDER, channel_map=CHANNEL_MAPS / "motec_calder_2005.toml"))
    dt_log = float(log.time_s[1] - log.time_s[0])
    count = flights(response)
    print(f"default lap at {rig.timestep_s * 1e3:g} ms, baseline; Calder: fastest lap of {CALDER.name}")
    print("travel RMS per band, mm (default lap / Calder)")
    for i, c in enumerate(CORNERS):
        ours = metrics[f"travel_{c}_m"]
        theirs = welch_band_rms(log.travel_m[:, i], dt_log)
        cells = [f"{band[0]:g}-{band[1]:g} Hz {1e3 * ours[k]:.2f} / {1e3 * theirs[k]:.2f}" for k, band in BANDS.items()]
        print(f"  {c}: " + ", ".join(cells))
    print("tyre-load variation RMS per band, % of the corner's mean load; flights")
    for i, c in enumerate(CORNERS):
        mean_n = float(response.tyre_load_n[:, i].mean())
        variation = metrics[f"tyre_load_variation_{c}_n"]
        cells = [f"{band[0]:g}-{band[1]:g} Hz {100 * variation[k] / mean_n:.1f}" for k, band in BANDS.items()]
        print(
            f"  {c}: mean {mean_n:.0f} N, all {100 * variation['rms'] / mean_n:.1f}, "
            + ", ".join(cells)
            + f"; {count['flights'][i]} flights, {count['airborne_s'][i]:.2f} s in the air"
        )


def best_runs(rigs: list[Rig], drive, repeat: int) -> list[float]:
    """Each rig's fastest of ``repeat`` replays of ``drive``, s, the rigs taking turns (a shared machine's load
    falls on all alike)."""
    best = [np.inf] * len(rigs)
    for _ in range(repeat):
        for k, rig in enumerate(rigs):
            started = time.perf_counter()
            rig.run(drive)
            best[k] = min(best[k], time.perf_counter() - started)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    parser.add_argument("--levels", action="store_true", help="print the lap's levels beside the Calder log's")
    parser.add_argument("--cars", type=int, default=1, help="cars in one model, alike (Python callback: one car)")
    args = parser.parse_args()
    if args.levels:
        print_levels()
        return

    started = time.perf_counter()
    rig = Rig([load_setup()] * args.cars)
    drive = rig.prepare(default_lap())
    prepare_s = time.perf_counter() - started
    control = rig.controls(drive)
    n_steps = drive.time_s.size - 1
    state = rig.initial_state(drive)
    rig.run(drive)  # compile the callback once before timing

    elements = [Rig([load_setup(SETUPS_DIR / f"{name}.toml")] * args.cars) for name in ("heave", "heave_inerter")]
    best, elements_s, heave_inerters_s = best_runs([rig, *elements], drive, args.repeat)
    qpos, qvel = rig.run(drive)
    started = time.perf_counter()
    rig.responses(drive, qpos, qvel)
    responses_s = time.perf_counter() - started

    native = native_rig(rig)
    native_s = time_rollout(native, native_controls(rig, native, control), state, args.repeat)

    print(
        f"default lap: {drive.duration_s:.1f} s, {n_steps} steps of {rig.timestep_s * 1e3:g} ms, RK4, "
        f"{args.cars} car{'s' * (args.cars > 1)} in the model"
    )
    print(f"  bare engine, native linear elements : {native_s:6.3f} s  ({n_steps / native_s:9.0f} steps/s)  1.00x")
    ratio = best / native_s
    print(f"  full model, compiled callback       : {best:6.3f} s  ({n_steps / best:9.0f} steps/s)  {ratio:.2f}x")
    print(
        f"  + heave elements and inerters       : {elements_s:6.3f} s  ({n_steps / elements_s:9.0f} steps/s)  "
        f"{elements_s / native_s:.2f}x  ({elements_s / best:.2f}x the full model)"
    )
    print(
        f"  + heave inerters                    : {heave_inerters_s:6.3f} s  ({n_steps / heave_inerters_s:9.0f} "
        f"steps/s)  {heave_inerters_s / native_s:.2f}x  ({heave_inerters_s / best:.2f}x the full model)"
    )
    if args.cars == 1:
        short = 2000
        started = time.perf_counter()
        rig.rollout(control[:short], state, compiled=False)
        python_steps_per_s = (short - 1) / (time.perf_counter() - started)
        print(
            f"  full model, Python callback         : {n_steps / python_steps_per_s:6.1f} s  "
            f"({python_steps_per_s:9.0f} steps/s)  {n_steps / python_steps_per_s / native_s:.0f}x  "
            f"(timed on {short} steps)"
        )
    print(f"  lap generation and drive preparation: {prepare_s:6.3f} s; responses from the states: {responses_s:.3f} s")


if __name__ == "__main__":
    main()
