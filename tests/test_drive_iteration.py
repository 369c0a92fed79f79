"""Drive-file iteration: the identified frequency response, and the road found from travels alone."""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np
import pytest
from conftest import with_axles
from scipy import signal

from learn.families import scaled_curve
from replay.conventions import CORNERS, GRAVITY_MPS2
from replay.engine import blocks, callback
from replay.fit import drive_iteration, pipeline
from replay.full_car.car import DEFAULT_CAR, Car
from replay.full_car.rig import Rig
from replay.full_car.setup import BASELINE, load_setup
from replay.road.drive import Drive, read_road_csv
from replay.road.track import default_lap
from replay.telemetry.logged_lap import Lap, write_lap_csv
from replay.telemetry.read import CHANNEL_MAPS, read_telemetry, select_lap

BAND_HZ = (2.0, 20.0)


@pytest.fixture(scope="module")
def linear_setup(baseline):
    """The baseline with a symmetric linear damper, stops out of reach and no aero: a linear car."""
    setup = with_axles(
        baseline,
        damper=[[-1.0, -3000.0], [1.0, 3000.0]],
        bump_stop=[[0.5, 0.0], [0.6, 1.0]],
        rebound_stop=[[-0.6, -1.0], [-0.5, 0.0]],
    )
    return dataclasses.replace(setup, aero=None)


def linearised_frequency_response(setup, freq_hz):
    """Travel / road from the model linearised at design position: C (jw - A)^-1 (B_r + jw B_v)."""
    rig = Rig([setup], tyre_on_road_input=True)
    model, data = rig.model, mujoco.MjData(rig.model)
    car = rig.car_qadr[0]

    def qacc(x):  # x = q (7), v (7), road (4), road rate (4)
        data.qpos[:], data.qvel[:], data.userdata[:], data.ctrl[:] = 0.0, 0.0, 0.0, 0.0
        data.qpos[car], data.qvel[car] = x[:7], x[7:14]
        data.userdata[blocks.UD_ROAD : blocks.UD_ROAD + 4] = x[14:18]
        data.userdata[blocks.UD_ROAD_RATE : blocks.UD_ROAD_RATE + 4] = x[18:22]
        data.time = 0.0
        mujoco.mj_forward(model, data)
        return data.qacc[car].copy()

    eps = 1e-6
    with callback.installed(rig.compiled_callback()[0]):
        jac = np.column_stack([(qacc(eps * e) - qacc(-eps * e)) / (2 * eps) for e in np.eye(22)])
    a = np.block([[np.zeros((7, 7)), np.eye(7)], [jac[:, :7], jac[:, 7:14]]])
    out = np.empty((freq_hz.size, 4, 4), complex)
    for k, f in enumerate(freq_hz):
        s = 2j * np.pi * f
        b = np.vstack([np.zeros((7, 4)), jac[:, 14:18] + s * jac[:, 18:22]])
        out[k] = np.linalg.solve(s * np.eye(14) - a, b)[3:7]
    return out


@pytest.fixture(scope="module")
def linear_lap(linear_setup):
    """20 s of the default lap's road (half height, so that no wheel leaves it) with no body loads."""
    rig = Rig([linear_setup])
    lap = rig.prepare(default_lap(), duration_s=20.0)
    zeros = np.zeros_like(lap.ax_mps2)
    return rig, dataclasses.replace(lap, road_m=0.5 * lap.road_m, ax_mps2=zeros, ay_mps2=zeros)


def test_identified_frequency_response_matches_the_linearised_model(linear_setup, linear_lap):
    rig, lap = linear_lap
    flat = dataclasses.replace(lap, road_m=np.zeros_like(lap.road_m))
    identified, plain_travel = drive_iteration.identify_frequency_response(rig, flat)
    np.testing.assert_array_equal(plain_travel, rig.travel_m(rig.run(flat)[0]))  # the run beside the shaken one
    inside = (identified.freq_hz >= BAND_HZ[0]) & (identified.freq_hz <= BAND_HZ[1])
    exact = linearised_frequency_response(linear_setup, identified.freq_hz[inside])
    road_part = identified.matrix[inside][:, :, :4]
    error = np.linalg.norm(road_part - exact, axis=(1, 2)) / np.linalg.norm(exact, axis=(1, 2))
    # seven inputs from 60 s of random drive: measured 10 % at worst (2-3 Hz), 1-3 % above 5 Hz
    assert error.max() < 0.12, f"worst {100 * error.max():.1f} % at {identified.freq_hz[inside][error.argmax()]} Hz"
    assert np.median(error) < 0.05
    # and the physics of it: the posts move their own corner's travel most at the wheel hop
    hop = np.argmin(np.abs(identified.freq_hz - 17.0))
    at_hop = identified.matrix[hop, :, :4]
    assert np.all(np.abs(np.diag(at_hop)) > np.abs(at_hop - np.diag(np.diag(at_hop))).max(axis=1))


def test_iteration_finds_a_road_that_reproduces_the_travels(linear_lap):
    rig, lap = linear_lap
    qpos, _ = rig.run(lap)
    target = rig.travel_m(qpos)
    loads = dataclasses.replace(lap, road_m=np.zeros_like(lap.road_m))  # the iteration never sees the road
    result = drive_iteration.identify_drive(rig, loads, target, band_hz=BAND_HZ, max_iterations=8)
    errors = [it.error_pct.max() for it in result.history]
    print(errors, result.stop_line())
    assert errors[0] > 90  # the loads alone do not move this car
    assert result.best.error_pct.max() < 5.0, errors
    # while its passes improve it keeps going: all 8 of them
    assert result.stop_line() == f"ran all 8 passes; best pass {result.best.number}", errors
    dt = rig.timestep_s
    true_road = drive_iteration.band_passed(lap.road_m, dt, BAND_HZ)
    found_road = drive_iteration.band_passed(result.drive.road_m, dt, BAND_HZ)
    road_error = np.std(found_road - true_road, axis=0) / np.std(true_road, axis=0)
    # the road comes nowhere near the travels' 5 %: travels alone pin a road down slowly (measured 17-31 % in
    # 10-20 Hz at the front)
    assert road_error.max() < 0.35, road_error


def test_an_iteration_that_cannot_improve_stops_after_its_patience(linear_lap):
    """A target the car reaches on the loads alone (6 s of the default lap's a_x and a_y on a flat road): pass 0
    matches it, over the whole band and in band, and no pass can do better, so the iteration stops after
    ``PATIENCE`` passes without a new best rather than run its ``WHOLE_BAND_ITERATIONS``, and says why."""
    rig, _ = linear_lap
    loads = rig.prepare(default_lap(), duration_s=6.0)
    loads = dataclasses.replace(loads, road_m=np.zeros_like(loads.road_m))
    target = rig.travel_m(rig.run(loads)[0])
    result = drive_iteration.identify_drive(
        rig,
        loads,
        target,
        band_hz=drive_iteration.WHOLE_BAND_HZ,
        max_iterations=drive_iteration.WHOLE_BAND_ITERATIONS,
    )
    patience = drive_iteration.PATIENCE
    assert patience < drive_iteration.WHOLE_BAND_ITERATIONS
    assert [it.number for it in result.history] == list(range(patience + 1))
    assert result.stop_line() == f"stopped at pass {patience}: no better pass in the last {patience}; best pass 0"
    np.testing.assert_allclose(result.best.error_pct, 0.0, atol=1e-9)
    np.testing.assert_allclose(result.best.in_band_pct, 0.0, atol=1e-9)


def test_a_logged_drive_prints_and_records_both_errors_of_the_drive_it_saves(tmp_path, capsys):
    """``replay.lap --telemetry`` with the logged car given (nothing identified), on 8 s of a log of the default
    lap: it prints each pass with its error in 0.2-30 Hz too, why it stopped, and the saved drive's travel error per
    corner over the whole band and in 0.2-30 Hz, and writes both into ``<name>.drive.json`` with their units and
    band. The saved drive file, replayed, leaves the errors written."""
    rig = Rig([load_setup()])
    drive = rig.prepare(default_lap(), duration_s=8.0)
    travel_m = rig.travel_m(rig.run(drive)[0])
    zeros = np.zeros_like(drive.time_s)
    logged = Lap(
        source="logged",
        time_s=drive.time_s,
        ax_mps2=drive.ax_mps2,
        ay_mps2=drive.ay_mps2,
        az_mps2=zeros,
        speed_mps=drive.speed_mps,
        travel_m=travel_m,
    )
    log = tmp_path / "logged.csv"
    write_lap_csv(logged, log)
    pipeline.drive_from_telemetry(
        log, BASELINE, tmp_path, lap_number=None, channel_map=None, name="found", car_sheet=DEFAULT_CAR, progress=False
    )
    said = capsys.readouterr()
    assert said.err == ""  # progress off: no bar
    record = json.loads((tmp_path / "found.drive.json").read_text())["travel_error"]
    assert record["in_band_hz"] == list(drive_iteration.TRAVEL_BAND_HZ) and record["units"]["in_band_hz"] == "Hz"
    assert {"whole_band_pct", "in_band_pct"} <= set(record["units"])
    lines = said.out.splitlines()
    passes = [line for line in lines if line.startswith("iteration ")]
    assert len(passes) == record["last_pass"] + 1 and all("; in 0.2-30 Hz " in line for line in passes), passes
    assert record["stopped"] in lines
    heading = lines.index(
        f"travel error of pass {record['best_pass']} (the saved drive), % of the log's travel RMS, "
        "the first 2 s left out (fl, fr, rl, rr):"
    )
    for row, key in zip(lines[heading + 1 : heading + 3], ("whole_band_pct", "in_band_pct"), strict=True):
        assert row.endswith(", ".join(f"{record[key][c]:4.1f}" for c in CORNERS) + " %"), row

    rig = Rig([load_setup()], timestep_s=drive_iteration.STEP_S)
    saved = read_road_csv(tmp_path / "found.drive.csv")  # on the iteration's step: replayed as it was found
    replayed = rig.travel_m(rig.run(saved)[0])
    read = select_lap(read_telemetry(log))  # the log as the command read it (on a finer step)
    target = np.column_stack([np.interp(saved.time_s, read.time_s, read.travel_m[:, i]) for i in range(4)])
    window = drive_iteration.settled_window(saved.time_s)
    in_band = [
        drive_iteration.band_passed(v, rig.timestep_s, drive_iteration.TRAVEL_BAND_HZ) for v in (target, replayed)
    ]
    for key, (target_part, replayed_part) in {"whole_band_pct": (target, replayed), "in_band_pct": in_band}.items():
        error_pct = drive_iteration.windowed_error_pct(target_part, replayed_part, window)[1]
        assert [record[key][c] for c in CORNERS] == pytest.approx(error_pct, abs=0.01), key


def test_frequency_response_applied_delays_and_its_inverse_undoes_it():
    """F = a 10 ms delay from each post to its own travel: applied, a band-limited road comes out 10 steps
    later; the regularised inverse of that, inside its band, gives the road back (Tikhonov shrinks it by
    lambda^2 / sigma^2 = 0.25 %) with no body load (dearer than road above SPLIT_HZ)."""
    dt, delay_s = 0.001, 0.010
    freq = np.arange(0.0, 500.25, 0.25)
    matrix = np.zeros((freq.size, 4, 7), complex)
    matrix[:, :, :4] = np.exp(-2j * np.pi * freq * delay_s)[:, None, None] * np.eye(4)
    response = drive_iteration.FrequencyResponse(freq, matrix)
    band = (2.0, 20.0)
    n = 8000
    spectrum = np.random.default_rng(3).standard_normal((n // 2 + 1, 4)) * (1 + 1j)
    spectrum[(np.fft.rfftfreq(n, dt) < 3.0) | (np.fft.rfftfreq(n, dt) > 15.0)] = 0.0
    # 3-15 Hz, well inside both bands; starting and ending at rest, so that no step rings through them
    road = np.fft.irfft(spectrum, n, axis=0) * signal.windows.tukey(n, 0.2)[:, None]
    travel = response.applied(np.pad(road, ((0, 0), (0, 3))), dt)
    inner = slice(1000, -1000)
    np.testing.assert_allclose(travel[inner], np.roll(road, 10, axis=0)[inner], atol=0.005 * road.std())
    found = response.inverse_applied(travel, dt, band)
    np.testing.assert_allclose(found[inner, :4], road[inner], atol=0.01 * road.std())
    assert np.abs(found[:, 4:]).max() < 1e-3 * np.abs(found[:, :4]).max()


def test_secant_mix_recovers_a_linear_car_from_its_past_passes():
    """A car that answers inputs u with travels u A (memoryless, linear; the mix fits it per block): where the
    target is a fixed mix of past passes' inputs, secant_mix finds those inputs and predicts zero error."""
    rng = np.random.default_rng(4)
    n, answer = 6000, rng.standard_normal((7, 4))
    inputs = rng.standard_normal((n, 7))
    past_inputs = [inputs + rng.standard_normal((n, 7)) for _ in range(5)]
    wanted = inputs + sum(c * (u - inputs) for c, u in zip((0.5, -1.0, 0.25, 2.0, 0.0), past_inputs, strict=True))
    target = wanted @ answer
    others = [(u, target - u @ answer) for u in past_inputs]
    mixed_inputs, mixed_error = drive_iteration.secant_mix(inputs, target - inputs @ answer, others, 2000)
    np.testing.assert_allclose(mixed_inputs, wanted, atol=1e-9)
    np.testing.assert_allclose(mixed_error, 0.0, atol=1e-9)
    same = drive_iteration.secant_mix(inputs, target - inputs @ answer, [], 2000)
    assert same[0] is inputs  # no past pass: nothing to mix


CLEAR_FLOOR = dataclasses.replace(
    Car.default(), floor_below_cog_m=Car.default().floor_below_cog_m - 0.010, source="indycar, floor 10 mm higher"
)
"""The IndyCar with its floor 10 mm higher under the same COG, so that no setup below strikes it on the default lap.
A found drive is the road under the tyres; the road under the floor, which a strike meets, is not in the travels,
so a setup that strikes on the true road strikes differently on the found drive."""


@pytest.fixture(scope="module")
def identified_default_lap(baseline):
    """The hard case: the drive found for the whole nonlinear car from the default lap's travels alone."""
    rig = Rig([baseline], car=CLEAR_FLOOR, timestep_s=drive_iteration.STEP_S)
    lap = rig.prepare(default_lap())
    qpos, _ = rig.run(lap)
    loads = dataclasses.replace(lap, road_m=np.zeros_like(lap.road_m))  # the iteration never sees the road
    return lap, drive_iteration.identify_drive(rig, loads, rig.travel_m(qpos))


def test_default_lap_travels_are_reproduced_from_travels_alone(identified_default_lap):
    _, result = identified_default_lap
    print([np.round(it.error_pct, 1) for it in result.history])
    assert result.best.error_pct.max() < 2.0  # travels within 2 %; measured 1.4-1.5 % front, 0.9-1.0 % rear


def scaled_setup(setup, factor: float):
    """Coils, dampers and roll stiffness of both axles ``factor`` times the setup's."""
    axles = {
        name: dataclasses.replace(
            axle,
            spring=scaled_curve(axle.spring, factor * axle.spring.slope_at(0.0)),
            damper=scaled_curve(axle.damper, factor * axle.damper.slope_at(0.0)),
            roll_stiffness_nm_per_rad=factor * axle.roll_stiffness_nm_per_rad,
        )
        for name, axle in (("front", setup.front), ("rear", setup.rear))
    }
    return dataclasses.replace(setup, name=f"{setup.name}_x{factor}", **axles)


@pytest.mark.parametrize("factor", [0.7, 1.4])
def test_the_found_drive_replays_other_setups_as_the_true_road_does(baseline, identified_default_lap, factor):
    """What the drive is for: any setup replayed on it without iterating again. A car 30 % softer or 40 %
    stiffer in coils, dampers and roll on the drive found with the baseline moves as on the true road, though
    that road is not the true one (the tests below): its travels' and tyre loads' band RMS within 1 and 2 %
    (measured 0.1-0.4 % and 0.4-1.0 %), its travels in time within 6 % of their RMS (measured 2-5 %)."""
    lap, result = identified_default_lap
    rig = Rig([scaled_setup(baseline, factor)], car=CLEAR_FLOOR, timestep_s=drive_iteration.STEP_S)
    window = drive_iteration.settled_window(lap.time_s)[:, None]
    on_true_road, on_found_drive = (rig.responses(d, *rig.run(d))[0] for d in (lap, result.drive))
    for channel, rms_tolerance in (("travel_m", 0.01), ("tyre_load_n", 0.02)):
        true_road, found_drive = (
            window * drive_iteration.band_passed(getattr(r, channel), rig.timestep_s, result.band_hz)
            for r in (on_true_road, on_found_drive)
        )
        np.testing.assert_allclose(found_drive.std(axis=0), true_road.std(axis=0), rtol=rms_tolerance, err_msg=channel)
        if channel == "travel_m":
            assert np.all(np.std(found_drive - true_road, axis=0) < 0.06 * np.std(true_road, axis=0))


def test_the_road_under_an_airborne_wheel_leaves_no_trace_in_the_travels(baseline):
    """Why no iteration can give the default lap's road within 5 %: where a wheel flies (over kerbs, 3-5 %
    of the lap at the front) any road below it gives the same travels, to 0.1 nm (the road's spline carries a
    change a few samples beyond it, shrinking 0.27 times a sample). Here the road dips 20 mm under every flight of
    160 ms or more, from 40 ms after its take-off to 80 ms before its landing (the post servo's lag)."""
    rig = Rig([baseline])
    lap = rig.prepare(default_lap())
    qpos, qvel = rig.run(lap)
    airborne = rig.responses(lap, qpos, qvel)[0].tyre_load_n <= 0.0
    road = lap.road_m.copy()
    for corner in range(4):
        edges = np.diff(np.r_[0, airborne[:, corner].astype(int), 0])
        for takeoff, landing in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
            if (landing - takeoff) * rig.timestep_s >= 0.160:
                rows = np.arange(takeoff + round(0.040 / rig.timestep_s), landing - round(0.080 / rig.timestep_s))
                road[rows, corner] -= 0.020 * np.sin(np.pi * (rows - rows[0]) / rows.size) ** 2
    other_qpos, _ = rig.run(dataclasses.replace(lap, road_m=road))
    np.testing.assert_allclose(rig.travel_m(other_qpos), rig.travel_m(qpos), rtol=0, atol=1e-10)
    band = (0.5, 20.0)
    true_road = drive_iteration.band_passed(lap.road_m, rig.timestep_s, band)
    other_road = drive_iteration.band_passed(road, rig.timestep_s, band)
    apart = np.std(other_road - true_road, axis=0) / np.std(true_road, axis=0)
    assert apart[:2].min() > 0.10, apart  # measured 17 % at both fronts: travels cannot tell the road to 5 %


def test_a_slow_road_plane_barely_moves_the_travels(linear_setup):
    """Why travels alone cannot give the road's slow part: below its body modes the car rides a road that
    heaves, pitches or rolls as a plane like a rigid body, so the travels it adds fall as f^2 towards zero;
    only warp, the one shape a plane cannot take, twists the car. A travel matched to 2 % of its RMS (about
    0.05 mm on the default lap) then still hides a 0.5 Hz road heave of about 2 mm (the lap's own: 3 mm RMS
    in 0.5-1 Hz)."""
    car = Rig([linear_setup]).car
    gain = linearised_frequency_response(linear_setup, np.array([0.25, 0.5]))
    for name, shape in {"heave": np.ones(4), "pitch": car.corner_x_m, "roll": car.corner_y_m}.items():
        travel = np.abs(gain @ (shape / np.abs(shape).max())).max(axis=1)  # worst corner, per metre of road
        assert travel[1] < 0.04, (name, travel)  # measured 0.031 heave, 0.014 pitch, 0.004 roll
        assert travel[1] / travel[0] == pytest.approx(4.0, rel=0.05), (name, travel)
    warp = np.abs(gain @ np.array([1.0, -1.0, -1.0, 1.0])).max(axis=1)
    assert warp.min() > 0.5, warp  # measured 0.81


def test_real_motec_lap_comes_as_close_as_this_car_can(examples, baseline):
    """The Calder log's fastest lap on the IndyCar comes to 22-31 %, not 5 %, and the log says why. Its car
    rolls 15-25 mm per g of lateral acceleration and pitches 16-22 mm per g of longitudinal; this one, under
    the loads of the same accelerations, 3.5-3.9 and 1.6-2.2. Rolling this car four to six times more takes a
    roll moment that lifts its inside front wheel (387 N left at the front from the loads alone), and a
    wheel in the air has no travel a road can set."""
    with pytest.warns(UserWarning, match="Ride Height FL found but not"):
        log = read_telemetry(examples / "motec_calder_2005.ld", channel_map=CHANNEL_MAPS / "motec_calder_2005.toml")
    log = select_lap(log)
    rig = Rig([baseline], timestep_s=drive_iteration.STEP_S)
    flat = np.zeros((log.time_s.size, 4))
    loads = rig.prepare(Drive("calder", log.time_s, flat, log.ax_mps2, log.ay_mps2, log.speed_mps))
    target = np.column_stack([np.interp(loads.time_s, log.time_s, log.travel_m[:, i]) for i in range(4)])
    result = drive_iteration.identify_drive(rig, loads, target)
    print([np.round(it.error_pct, 1) for it in result.history])
    assert result.history[0].error_pct.min() > 85.0  # the loads alone: measured 88-92 %
    assert result.best.error_pct.max() < 35.0  # measured 22-31 %

    fast = loads.speed_mps > 10.0
    accelerations = np.column_stack([loads.ax_mps2, loads.ay_mps2, loads.speed_mps**2, np.ones_like(loads.speed_mps)])[
        fast
    ] / [GRAVITY_MPS2, GRAVITY_MPS2, 1.0, 1.0]

    def per_g(travel_m):  # travel per g of a_x and of a_y, aero (speed^2) and the offset fitted beside them
        return np.linalg.lstsq(accelerations, travel_m[fast], rcond=None)[0][:2]

    this_car = per_g(rig.travel_m(rig.run(loads)[0]))
    assert np.all(np.abs(this_car) < 0.005)
    assert np.all(np.abs(per_g(target)) > 3.0 * np.abs(this_car))  # measured 4-10 times
    on_found_drive = rig.responses(result.drive, *rig.run(result.drive))[0]
    assert (on_found_drive.tyre_load_n[:, :2] <= 0.0).mean(axis=0).max() > 0.03  # measured 11 % front right


def test_a_tied_road_is_one_road_a_wheelbase_apart():
    """--tie-rear-road: whatever road the iteration asks for, each rear wheel gets its front wheel's road a wheelbase
    later (delay = wheelbase / speed, here 3 m at 20 m/s: 150 steps of 1 ms); a road that is one road already is
    left as it is."""
    dt, n, wheelbase_m, speed_mps = 0.001, 4000, 3.0, 20.0
    time_s, speed = np.arange(n) * dt, np.full(n, speed_mps)
    delay = round(wheelbase_m / speed_mps / dt)
    rng = np.random.default_rng(5)
    asked = drive_iteration.band_passed(rng.standard_normal((n, 4)), dt, (1.0, 30.0))
    tied = drive_iteration.one_road(asked, time_s, speed, wheelbase_m)
    np.testing.assert_allclose(tied[delay:, 2:], tied[:-delay, :2], atol=1e-12)
    # the front is the mean of what the front and, a wheelbase on, the rear were asked for
    np.testing.assert_allclose(tied[: n - delay, :2], 0.5 * (asked[: n - delay, :2] + asked[delay:, 2:]), atol=1e-12)
    np.testing.assert_allclose(drive_iteration.one_road(tied, time_s, speed, wheelbase_m), tied, atol=1e-12)


def test_the_whole_band_error_leaves_out_the_logs_zero_only():
    """Whole-band matching chases everything but the mean (the logger's zero): a travel offset costs nothing, the
    same travel at half its slow swing costs half of it."""
    time_s = np.arange(20000) * 0.001
    slow = 0.01 * np.sin(2 * np.pi * 0.1 * time_s)[:, None] * np.ones(4)
    window = drive_iteration.settled_window(time_s)
    _, offset_pct = drive_iteration.windowed_error_pct(slow, slow + 0.005, window)
    _, half_pct = drive_iteration.windowed_error_pct(slow, 0.5 * slow, window)
    np.testing.assert_allclose(offset_pct, 0.0, atol=1e-9)
    np.testing.assert_allclose(half_pct, 50.0, rtol=1e-6)


def test_a_logged_vertical_acceleration_is_matched_when_weighed(linear_lap):
    """Where the log has the body's vertical acceleration, a weight above 0 makes the heave it integrates to a target
    beside the travels: in 0.2-2 Hz, where a road that heaves barely moves the travels (above), travels alone leave
    the body's vertical acceleration 51 % off. Weighed 1, 33 % after 8 passes, the travels 4.4 % over the whole
    band where alone they come to 0.5 % (measured): a trade, and not a steady one (after 4 passes 3.6 % and 14 %)."""
    rig, lap = linear_lap
    qpos, _ = rig.run(lap)
    heave = qpos[:, rig.car_qadr[0][0]]
    az = np.gradient(np.gradient(heave, rig.timestep_s), rig.timestep_s)
    loads = dataclasses.replace(lap, road_m=np.zeros_like(lap.road_m))
    window = drive_iteration.settled_window(lap.time_s)

    def errors_pct(weight: float) -> tuple[float, float]:
        result = drive_iteration.identify_drive(
            rig,
            loads,
            rig.travel_m(qpos),
            band_hz=drive_iteration.WHOLE_BAND_HZ,
            max_iterations=8,
            vertical_acceleration_mps2=az,
            vertical_acceleration_weight=weight,
        )
        found = rig.run(result.drive)[0][:, rig.car_qadr[0][0]]
        found_az = np.gradient(np.gradient(found, rig.timestep_s), rig.timestep_s)
        slow = [drive_iteration.band_passed(a[:, None], rig.timestep_s, (0.2, 2.0)) for a in (az, found_az)]
        return float(drive_iteration.windowed_error_pct(*slow, window)[1][0]), float(result.best.error_pct.max())

    (az_alone, travel_alone), (az_weighed, travel_weighed) = errors_pct(0.0), errors_pct(1.0)
    print(az_alone, travel_alone, az_weighed, travel_weighed)
    assert az_alone > 30.0 and travel_alone < 2.0
    assert az_weighed < 0.8 * az_alone
    assert travel_weighed < 6.0


def _slow_travels_log(path, speed_mps: float):
    """A 12 s log CSV of travels at 0.5 Hz, at a constant speed, nothing else: enough to be read, and refused."""
    from replay.telemetry.logged_lap import Lap, write_lap_csv

    time_s = np.arange(0.0, 12.0, 0.01)
    zeros = np.zeros_like(time_s)
    travel = 0.002 * np.sin(2 * np.pi * 0.5 * time_s)[:, None] * np.ones(4)
    write_lap_csv(Lap(path.stem, time_s, zeros, zeros, zeros, zeros + speed_mps, travel), path)
    return path


def test_a_tied_road_without_speed_is_refused_in_one_line(tmp_path, capsys):
    """A wheelbase later is a time only at speed: --tie-rear-road on a log with no speed is refused before anything
    is identified or written."""
    from replay import lap as lap_cli

    log, out = _slow_travels_log(tmp_path / "no_speed.csv", speed_mps=0.0), tmp_path / "out"
    assert lap_cli.main(["--telemetry", str(log), "--tie-rear-road", "--out", str(out), "--headless"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {log}: speed_mps: --tie-rear-road needs"), err
    assert not out.exists()


def test_a_ride_height_weight_on_a_log_without_ride_heights_is_refused_in_one_line(tmp_path, capsys):
    from replay import lap as lap_cli

    log, out = _slow_travels_log(tmp_path / "no_ride_heights.csv", speed_mps=30.0), tmp_path / "out"
    argv = ["--telemetry", str(log), "--ride-height-weight", "3", "--out", str(out), "--headless"]
    assert lap_cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {log}: ride_height_fl_m, "), err
    assert "--ride-height-weight" in err
    assert not out.exists()
