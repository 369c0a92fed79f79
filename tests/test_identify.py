"""Identification of the logged car from its own log (replay/identify.py), and the whole-band replay on it.

The check: change the IndyCar's setup, replay the default lap on it, write what a logger whose pots
read the wheel travel times a gain per axle would have recorded as a log, and identify from the unchanged sheets.
The lap is cut to its first 45 s to keep the test short: every parameter is still determined there
(docs/identify.md). Then on 30 s, as
``python -m replay.lap --telemetry`` does it: identification, and drive-file iteration on the identified car.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import types

import numpy as np
import pyarrow.parquet as pq
import pytest
import tomli_w
from cases import LOGGED_CAR_FACTORS, RAISED_M, logged_car, logged_ride_heights
from test_telemetry import write_ibt

from replay import identify, lap
from replay.conventions import CORNERS
from replay.fit import drive_iteration, identification, slow_response
from replay.fit.known_facts import KnownFacts
from replay.full_car.car import Car, load_car
from replay.full_car.rig import PRODUCTION_STEP_S
from replay.full_car.setup import cog_height_at_ride_heights_m, load_setup, setup_from_dict
from replay.road.track import default_lap
from replay.telemetry.logged_lap import write_lap_csv

GAINS = {"front.travel_gain": 0.85, "rear.travel_gain": 1.15}
"""Its logger's travel per wheel travel (pots on the dampers, motion ratios the map does not know)."""
LAP_S = 30.0
IDENTIFY_LAP_S = 45.0
"""Identification alone gets the lap's first 45 s: with the travel gains fitted too, on 30 s the rear roll stiffness
lands 0.5 % from the logged car's but at R_bound 0.986, not determined (0.996 on 45 s)."""


def _read_by_pots(lap):
    """``lap`` as a logger whose pots read GAINS times the wheel travel records it."""
    gain = np.array([GAINS["front.travel_gain"]] * 2 + [GAINS["rear.travel_gain"]] * 2)
    return dataclasses.replace(lap, travel_m=lap.travel_m * gain)


def test_identifies_a_changed_indycar_from_its_own_log(tmp_path, capsys):
    car, logged_setup = logged_car()
    drive = default_lap().resampled(PRODUCTION_STEP_S, duration_s=IDENTIFY_LAP_S)
    log = tmp_path / "changed_indycar.csv"
    write_lap_csv(_read_by_pots(slow_response.replayed_lap(car, logged_setup, drive, str(log))), log)

    argv = ["--telemetry", str(log), "--fit-travel-gains", "--out", str(tmp_path / "out"), "--quiet"]
    assert identify.main(argv) == 0
    assert "identify, fit" not in capsys.readouterr().err  # --quiet: no progress bar
    out = tmp_path / "out"
    report = json.loads((out / "changed_indycar_identified.identify.json").read_text())
    found = {p["name"]: p for p in report["parameters"]}
    truth = {p.name: p.value(car, logged_setup) for p in slow_response.PARAMETERS} | GAINS
    determined = {name for name, p in found.items() if p["determined"]}
    assert all(p["verdict"].startswith("determined (R_bound >= 0.99)") for p in found.values() if p["determined"])
    assert set(LOGGED_CAR_FACTORS) | set(GAINS) <= determined, (
        f"not determined: {sorted(set(LOGGED_CAR_FACTORS) - determined)}"
    )
    for name in determined:
        if name.startswith("travel_offset"):  # the log's zero is the design position: offsets ~ 0
            assert abs(found[name]["identified"]) < 0.1e-3, name
        else:
            assert found[name]["identified"] == pytest.approx(truth[name], rel=0.02), name

    # the written sheets are the identified car, and load as replay.lap and learn.sweep load them
    identified_car = load_car(out / "changed_indycar_identified.car.toml")
    identified_setup = load_setup(out / "changed_indycar_identified.setup.toml", car=identified_car)
    for p in slow_response.PARAMETERS:
        assert p.value(identified_car, identified_setup) == pytest.approx(found[p.name]["identified"], rel=1e-9)


def test_a_plain_csv_without_speed_says_so_once_and_fits_no_aero(tmp_path):
    """A plain logger CSV (docs/inputs.md's Formula Student map: pots in mm at a motion ratio, accelerations, no
    speed): the reader warns once that there is no aero, and identified fits none, without saying it again;
    and the command's ``--no-fit-travel-gains`` (False) wins over a map that asks for the gains."""
    import warnings

    from replay.telemetry.read import read_telemetry, select_lap

    drive = default_lap().resampled(PRODUCTION_STEP_S, duration_s=10.0)
    logged = slow_response.replayed_lap(Car.default(), load_setup(), drive, "plain")
    rows = np.column_stack([logged.time_s, 30 + 800 * logged.travel_m, logged.ax_mps2, logged.ay_mps2])
    log = tmp_path / "fs_log.csv"
    header = "Time_s,Pot_FL_mm,Pot_FR_mm,Pot_RL_mm,Pot_RR_mm,AccX,AccY"
    log.write_text(header + "\n" + "\n".join(",".join(f"{v:.7g}" for v in row) for row in rows) + "\n")
    channel_map = {"time_s": {"channels": "Time_s", "unit": "s"}, "ax_mps2": {"channels": "AccX", "unit": "m/s^2"}}
    channel_map |= {"ay_mps2": {"channels": "AccY", "unit": "m/s^2"}, "travel": {"fit_gains": True}}
    for corner in CORNERS:
        pot = {"channels": f"Pot_{corner.upper()}_mm", "unit": "mm", "zero": 30.0, "scale": "1 / 0.8"}
        channel_map[f"travel_{corner}_m"] = pot
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lap_read = select_lap(read_telemetry(log, channel_map=channel_map))
        identified = identification.identify(lap_read, Car.default(), load_setup(), fit_travel_gains=False)
    speed = [str(w.message) for w in caught if "speed" in str(w.message)]
    assert len(speed) == 1 and "no aero loads" in speed[0], speed
    assert not any(e.name.startswith("aero.") for e in identified.estimates)
    assert lap_read.fit_travel_gains and not identified.fitted_travel_gains
    read = np.column_stack([np.interp(logged.time_s, lap_read.time_s, v) for v in lap_read.travel_m.T])
    assert read == pytest.approx(logged.travel_m, abs=2e-6)  # the pots' scale and zero undone


def test_identification_shows_its_fits_rollouts_and_verdicts_as_it_goes(capsys):
    """With progress on, identification (9 s of the default lap logged from the baseline) draws on stderr a bar per
    fit, counting its evaluations up to where the fit ended, with the least cost and the rollouts so far, then one
    over the verdicts, ending on how many are determined; each fit's error is a line on stdout. Off (the default,
    as tests and benches call it), it says nothing."""
    drive = default_lap().resampled(PRODUCTION_STEP_S, duration_s=9.0)
    logged = slow_response.replayed_lap(Car.default(), load_setup(), drive, "baseline")
    identification.identify(logged, Car.default(), load_setup())
    assert capsys.readouterr() == ("", "")
    identified = identification.identify(logged, Car.default(), load_setup(), progress=True)
    said = capsys.readouterr()
    states = [state for line in said.err.splitlines() for state in line.split("\r") if state.strip()]
    fits = [state for state in states if state.startswith("identify, fit ")]
    assert fits and all("evaluation" in state for state in fits), states
    ends = [state for state in fits if "100%" in state]  # each fit's bar ends full, where the fit ended
    assert ends and all("cost " in state and "rollouts " in state for state in ends), ends
    rollouts = [int(state.split("rollouts ")[1].split("]")[0]) for state in ends]
    assert rollouts == sorted(rollouts) and 0 < rollouts[-1] <= identified.rollouts, ends
    assert len(ends) == sum(line.startswith("fit ") for line in said.out.splitlines())
    n, determined = len(identified.estimates), sum(e.determined for e in identified.estimates)
    verdicts = [state for state in states if state.startswith("identify, verdicts")]
    assert verdicts[-1].endswith(f"{n}/{n} quantities, {determined} determined (R_bound >= 0.99)"), verdicts


def test_a_lap_whose_speed_never_reaches_aero_speed_is_told_aero_is_not_identified():
    """A lap made in code (no reader to have warned) whose speed stays under 5 m/s: identification says once that
    it identifies no aero, before it refuses the lap as too short."""
    drive = default_lap().resampled(PRODUCTION_STEP_S, duration_s=6.0)
    lap_made = slow_response.replayed_lap(Car.default(), load_setup(), drive, "slow")
    lap_made = dataclasses.replace(lap_made, speed_mps=np.full(lap_made.time_s.size, 2.0))
    with pytest.warns(UserWarning, match="speed_mps: never reaches 5 m/s .*aero not identified"):
        with pytest.raises(slow_response.IdentifyError, match="expected at least"):
            identification.identify(lap_made, Car.default(), load_setup())


def test_a_short_log_is_refused_in_one_line_and_nothing_is_written(tmp_path, capsys):
    car = Car.default()
    drive = default_lap().resampled(PRODUCTION_STEP_S, duration_s=6.0)
    log = tmp_path / "short.csv"
    write_lap_csv(slow_response.replayed_lap(car, load_setup(), drive, str(log)), log)
    out = tmp_path / "out"

    assert identify.main(["--telemetry", str(log), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {log}: expected at least") and "got 6 s" in err
    assert not out.exists()


def test_correlated_residuals_count_once_per_correlation_length():
    rng = np.random.default_rng(0)
    white = rng.standard_normal((4000, 4))
    assert identification.correlation_samples(white.ravel()) == pytest.approx(1 / slow_response.INDEPENDENT_SHARE)
    # an AR(1) series of coefficient a has tau = (1 + a) / (1 - a): 19 samples at a = 0.9
    a, slow = 0.9, np.zeros((40000, 4))
    for k in range(1, slow.shape[0]):
        slow[k] = a * slow[k - 1] + white[k % 4000]
    assert identification.correlation_samples(slow.ravel()) == pytest.approx((1 + a) / (1 - a), rel=0.15)


def test_a_parameter_the_travels_do_not_see_keeps_its_prior_spread():
    seen = np.linspace(-1.0, 1.0, 400)
    jac = np.column_stack([seen, np.zeros_like(seen)])  # the second parameter moves no travel
    covariance, _, _ = identification.posterior(jac, np.zeros(400), 0)
    bound = identification.r_bound(covariance)
    assert bound[1] == 0.0
    assert math.sqrt(covariance[1, 1]) == pytest.approx(identification.PRIOR_SPREAD)
    assert bound[0] >= identification.DETERMINED_R


def test_replay_lap_on_a_log_of_a_changed_indycar_matches_its_travels_over_the_whole_band(tmp_path, capsys):
    """The whole-band check: the changed IndyCar's log, its road withheld as a real log's is, through ``replay.lap
    --telemetry`` with no car or setup, only the static ride heights its team ran it at (``RAISED_M`` above the
    sheet's, so that its floor stays off the road): it identifies the car (on a flat road its slow travels come to
    6-10 %, not 2 %: the road's slow part is missing), writes its sheets and says so in one line, reports its fit
    stopped on the lift margin at the fronts (they run at 5.5 % of static on a flat road), finds the drive on it
    over the whole band and replays it; the replayed travels match the log's within 2 % of their RMS, nothing
    filtered (the first 2 s, the settling from rest, left out). Replayed at the iteration's step: at the production
    step the drive replays a little worse (``drive_iteration.STEP_S``)."""
    car, setup = logged_car(RAISED_M)
    known = tmp_path / "known.toml"
    known.write_text(tomli_w.dumps(logged_ride_heights(RAISED_M)))
    drive = default_lap().resampled(PRODUCTION_STEP_S, duration_s=LAP_S)
    logged = dataclasses.replace(slow_response.replayed_lap(car, setup, drive, "changed"), road_m=None)
    log = tmp_path / "changed_indycar.csv"
    write_lap_csv(logged, log)
    out = tmp_path / "out"
    argv = ["--telemetry", str(log), "--known", str(known), "--out", str(out), "--name", "found", "--headless"]
    assert lap.main([*argv, "--step", str(drive_iteration.STEP_S)]) == 0
    said = [line for line in capsys.readouterr().out.splitlines() if line.startswith("identified the logged car")]
    assert len(said) == 1 and str(out / "found.setup.toml") in said[0]
    # its fronts run at 5.5 % of their static load on a flat road, under the lift margin: the fit stops on it
    margin = json.loads((out / "found.identify.json").read_text())["lift_margin"]
    fronts = [margin["least_tyre_load_share"][corner] for corner in ("fl", "fr")]
    assert min(fronts) < identification.LIFT_MARGIN + 0.005, margin  # measured 8.00 and 8.22 %
    identified_car = load_car(out / "found.car.toml")
    identified = load_setup(out / "found.setup.toml", car=identified_car)
    ride_height_m = setup.ride_heights_m(car)
    np.testing.assert_allclose(identified.ride_heights_m(identified_car), ride_height_m, rtol=1e-9)  # known: kept
    start_m = cog_height_at_ride_heights_m(Car.default(), ride_height_m)
    assert identified.cog_height_m != pytest.approx(start_m, rel=0.02)  # it moved off the start, over the floor

    replayed = pq.read_table(out / "found.response.parquet")
    time_s = replayed.column("time_s").to_numpy()
    travel = np.column_stack([replayed.column(f"travel_{c}_m").to_numpy() for c in CORNERS])
    target = np.column_stack([np.interp(time_s, logged.time_s, logged.travel_m[:, i]) for i in range(4)])
    _, error_pct = drive_iteration.windowed_error_pct(target, travel, drive_iteration.settled_window(time_s))
    print(np.round(error_pct, 2))
    assert error_pct.max() < 2.0, error_pct


def test_a_wheel_the_log_shows_on_the_road_is_penalised_for_lifting():
    share = np.array([[1.0, identification.LIFT_MARGIN, identification.LIFT_MARGIN / 2, 0.0]])
    on_road = np.ones_like(share, dtype=bool)
    assert identification.lift_residual(share, on_road) == pytest.approx([0.0, 0.0, identification.LIFT_WEIGHT / 2, 10])
    # where the log shows the wheel in the air, the model may lift it
    assert identification.lift_residual(share, ~on_road) == pytest.approx(np.zeros(4))


def test_the_report_says_where_the_lift_margin_holds_the_fit():
    """Two samples of four corners: fl well loaded, fr under the margin once, rl lifted once (judged), rr lifted but
    where the log shows it in the air (not judged)."""
    share = np.array([[0.9, 0.05, 0.5, 0.0], [0.8, 0.5, 0.0, 0.6]])
    judged = np.array([[True, True, True, False], [True, True, True, True]])
    margin = identification.LiftMargin.of(share, judged)
    assert margin.least_share == pytest.approx([0.8, 0.05, 0.0, 0.6])
    assert margin.samples_under.tolist() == [0, 1, 1, 0] and margin.samples_judged.tolist() == [2, 2, 2, 1]
    assert margin.holds_fit
    line = margin.line()
    assert "at fr (50.0 % of the samples), rl (50.0 % of the samples): the fit is held there" in line, line
    assert line.endswith("at rl its wheel leaves the road, which the log does not show"), line
    assert not identification.LiftMargin.of(share.clip(0.5), judged).holds_fit
    assert identification.LiftMargin.of(share, np.zeros_like(judged)) is None  # nothing judged: a log's own road


def test_a_car_that_runs_a_wheel_light_over_its_own_road_is_identified_where_it_is():
    """The changed IndyCar run ``RAISED_M`` higher (its ride heights known) takes its inside fronts to 4-6 % of
    their static load over its road, under the lift margin a model on a flat road must keep. Identified from its
    30 s log with that road, as a synthetic log has it, the model meets the road as the car did and is not held
    to the margin: every fitted quantity within 1 % of the logged car (measured 0.2 %; held to the margin there
    too, the fit stopped 4-9 % low on all but the aero balance, each called determined)."""
    car, setup = logged_car(RAISED_M)
    truth = {p.name: p.value(car, setup) for p in slow_response.PARAMETERS}
    drive = default_lap().resampled(PRODUCTION_STEP_S, duration_s=LAP_S)
    logged = slow_response.replayed_lap(car, setup, drive, "light fronts")
    known = KnownFacts.from_dict(logged_ride_heights(RAISED_M), "its team's ride heights")
    identified = identification.identify(logged, Car.default(), load_setup(), known=known)
    assert identified.lift_margin is None  # its loads were not judged
    off = {e.name: e.identified / truth[e.name] - 1 for e in identified.estimates if e.name in truth}
    assert len(off) == len(truth) and max(map(abs, off.values())) < 0.01, off


def test_a_wheel_whose_travel_loses_the_roads_roughness_is_off_the_road():
    dt = 0.001
    travel = 0.002 * np.random.default_rng(2).standard_normal((6000, 4))
    travel[2000:3500, 1] = 0.0  # fr hangs still for 1.5 s: no road under it
    on_road = slow_response.on_road(travel, dt)
    assert on_road[:, [0, 2, 3]].all()
    assert not on_road[2150:3350, 1].any() and on_road[:1850, 1].all() and on_road[3650:, 1].all()


def test_a_stroke_the_logs_travel_passes_moves_out_to_it_and_the_others_stay():
    car, setup = Car.default(), load_setup()
    u = np.linspace(0.0, 1.0, 10000)
    travel = np.zeros((u.size, 4))
    travel[:, 0] = 0.08 * u**2  # fl: 60 mm above its median, past the end of the front bump stop (45 mm)
    travel[:, 2] = -0.10 * u**2  # rl: 75 mm below its median, past the rear droop limiter's end (-65 mm)
    moved = slow_response.stops_outside_log(car, setup, types.SimpleNamespace(travel_m=travel))
    extreme = np.percentile(
        travel - np.median(travel, axis=0), [100 - slow_response.STOP_PERCENTILE, slow_response.STOP_PERCENTILE], axis=0
    )
    assert moved.front.bump_stop.x[-1] == pytest.approx(extreme[1, 0])
    assert moved.front.bump_stop.x[-1] > 0.055
    assert np.diff(moved.front.bump_stop.x) == pytest.approx(np.diff(setup.front.bump_stop.x))  # its shape kept
    assert moved.rear.rebound_stop.x[0] == pytest.approx(extreme[0, 2])
    assert moved.rear.rebound_stop.x[0] < -0.07
    assert moved.front.rebound_stop.x == pytest.approx(setup.front.rebound_stop.x)
    assert moved.rear.bump_stop.x == pytest.approx(setup.rear.bump_stop.x)


def test_replay_lap_with_travel_gains_iterates_on_the_identified_cars_wheel_travels(tmp_path, capsys):
    """``replay.lap`` on a log whose pots read GAINS times the wheel travel, its channel map saying so (``[travel]
    fit_gains``, as ``--fit-travel-gains`` does, which test_identifies_a_changed_indycar_from_its_own_log takes): the
    drive is found
    for the log's travels divided by the identified gains, so the replayed (wheel) travels times those gains are
    the log's, RMS for RMS (had it chased the log's own travels, they would be off by the gains, 15 %). On 12 s of
    flat road the gains are not determined (identified 1.01 / 1.27 for 0.85 / 1.15) and the replay comes to 1.5-2.6 %
    over the whole band, not the 2 % of the log read as wheel travel: the gains trade against the stiffnesses, and a
    car with the wrong scale has the wrong body modes (docs/identify.md)."""
    drive = default_lap().resampled(PRODUCTION_STEP_S, duration_s=12.0)
    logged = dataclasses.replace(slow_response.replayed_lap(*logged_car(), drive, "gained"), road_m=None)
    logged = _read_by_pots(logged)
    log = tmp_path / "gained.csv"
    write_lap_csv(logged, log)
    out = tmp_path / "out"
    pots = tmp_path / "pots.toml"  # what a per-car map says of pots on the dampers: the same as --fit-travel-gains
    pots.write_text("[travel]\nfit_gains = true\n")
    argv = ["--telemetry", str(log), "--out", str(out), "--name", "found", "--headless", "--channel-map", str(pots)]
    assert lap.main([*argv, "--step", str(drive_iteration.STEP_S)]) == 0
    capsys.readouterr()
    report = json.loads((out / "found.identify.json").read_text())
    gains = {p["name"]: p["identified"] for p in report["parameters"]}
    corner_gain = np.array([gains["front.travel_gain"]] * 2 + [gains["rear.travel_gain"]] * 2)
    replayed = pq.read_table(out / "found.response.parquet")
    time_s = replayed.column("time_s").to_numpy()
    travel = np.column_stack([replayed.column(f"travel_{c}_m").to_numpy() for c in CORNERS]) * corner_gain
    target = np.column_stack([np.interp(time_s, logged.time_s, logged.travel_m[:, i]) for i in range(4)])
    window = drive_iteration.settled_window(time_s)
    _, error_pct = drive_iteration.windowed_error_pct(target, travel, window)
    scale_target, scale_replayed = (drive_iteration.windowed_error_pct(v, 0 * v, window)[0] for v in (target, travel))
    print(np.round(corner_gain, 3), np.round(error_pct, 2))
    assert scale_replayed == pytest.approx(scale_target, rel=0.03)
    assert error_pct.max() < 5.0, error_pct


def test_the_calder_log_replays_on_the_car_identified_from_it(examples):
    """The whole-band check on a real log, as ``python -m replay.lap --telemetry motec_calder_2005.ld`` runs it: its
    shipped map (picked from the log's header) fits the damper pots' gains, and the drive found on the identified
    car reproduces the log's travels within 10 % of their RMS over the whole band and 5 % in 0.2-30 Hz at every
    corner (on the IndyCar's sheets unidentified, 72-88 % and 22-31 %; docs/results.md). Measured 1.2-2.1 % and
    3.9-4.7 %: fr's 4.7 % is 0.3 points from the limit, which a change to identified or iteration that moves
    the found car can take (docs/identify.md, step 3a's table)."""
    from replay.telemetry.read import read_telemetry, select_lap

    with (
        pytest.warns(UserWarning, match="motec_calder_2005.toml applied"),
        pytest.warns(UserWarning, match="Ride Height FL found but not Ride Height FR"),
    ):
        logged = select_lap(read_telemetry(examples / "motec_calder_2005.ld"))
    identified = identification.identify(logged, Car.default(), load_setup())
    assert identified.fitted_travel_gains
    found = drive_iteration.identify_logged_drive(
        identified.wheel_travel_lap(logged), identified.car, identified.setup, "calder"
    )
    whole, in_band = found.travel_error_pct()
    print(np.round(whole, 2), np.round(in_band, 2))
    assert whole.max() < 10.0 and in_band.max() < 5.0, (whole, in_band)


def _a_gt_car() -> tuple[Car, object]:
    """A car the project has not seen: a front-engined GT, twice the IndyCar's sprung mass (1150 kg), its weight
    on the front (55 %), stiffer springs and bars, stronger dampers, a higher COG and little aero."""
    data = Car.default().to_dict()
    data["name"] = "gt"
    data["sprung"].update(
        mass_kg=1150.0,
        roll_inertia_kgm2=380.0,
        pitch_inertia_kgm2=1700.0,
        yaw_inertia_kgm2=1900.0,
        cog_to_front_axle_m=1.20,
        cog_to_rear_axle_m=1.50,
    )
    data["front"].update(track_m=1.62, unsprung_mass_kg=45.0)
    data["rear"].update(track_m=1.60, unsprung_mass_kg=48.0)
    car = Car.from_dict(data, source="gt")
    setup = copy.deepcopy(load_setup().to_dict())
    for axle, spring, roll in (("front", 1.3, 1.4), ("rear", 1.8, 1.3)):
        setup[axle]["roll_stiffness_nm_per_deg"] *= roll
        for curve, factor in (("spring_force_n_vs_compression_m", spring), ("damper_force_n_vs_velocity_mps", 1.4)):
            setup[axle][curve] = [[x, y * factor] for x, y in setup[axle][curve]]
    setup |= {"cog_height_m": 0.42, "aero": setup["aero"] | {"cl_a_m2": 0.9, "front_share": 0.45}}
    return car, setup_from_dict(setup, car=car)


def test_an_unseen_car_logged_by_iracing_replays_on_the_car_identified_from_it(tmp_path):
    """A GT car (:func:`_a_gt_car`) on 40 s of the default lap, logged as iRacing logs: 60 Hz, shock deflections at
    motion ratios 0.62 / 0.70 about a 40 mm zero, a vertical acceleration with gravity in it, a -5.7 g lateral
    sample and a lap marker that never changes. ``replay.lap --telemetry`` (its calls) identifies it from the
    IndyCar's sheets (the shock deflections' gains fitted, as the shipped iRacing map asks) and finds a drive that
    reproduces the log within 10 % over the whole band and 5 % in 0.2-30 Hz at every corner."""
    from replay.telemetry.read import read_telemetry, select_lap

    car, setup = _a_gt_car()
    logged = slow_response.replayed_lap(car, setup, default_lap().resampled(PRODUCTION_STEP_S, duration_s=40.0), "gt")
    time_s = np.arange(0.0, logged.time_s[-1], 1 / 60)

    def at_60_hz(values):
        return np.interp(time_s, logged.time_s, values)

    columns = {"SessionTime": ("s", 300.0 + time_s)}
    for i, (name, motion_ratio) in enumerate(zip(("LF", "RF", "LR", "RR"), (0.62, 0.62, 0.70, 0.70), strict=True)):
        columns[f"{name}shockDefl"] = ("m", 0.04 + motion_ratio * at_60_hz(logged.travel_m[:, i]))
    lateral = at_60_hz(logged.ay_mps2)
    lateral[1234] = -5.7 * 9.80665
    columns |= {
        "LatAccel": ("m/s^2", lateral),
        "LongAccel": ("m/s^2", at_60_hz(logged.ax_mps2)),
        "VertAccel": ("m/s^2", at_60_hz(logged.az_mps2) + 9.80665),
        "Speed": ("m/s", at_60_hz(logged.speed_mps)),
        "Lap": ("", np.full(time_s.size, 7)),
    }
    with pytest.warns(UserWarning, match="bridged 1 single-sample spike"):
        lap_read = select_lap(read_telemetry(write_ibt(tmp_path / "gt.ibt", columns, tick_hz=60)))
    assert lap_read.fit_travel_gains
    identified = identification.identify(lap_read, Car.default(), load_setup())
    assert identified.fitted_travel_gains
    found = drive_iteration.identify_logged_drive(
        identified.wheel_travel_lap(lap_read), identified.car, identified.setup, "gt"
    )
    whole, in_band = found.travel_error_pct()
    print(np.round(identified.travel_gain, 3), np.round(whole, 2), np.round(in_band, 2))
    assert whole.max() < 10.0 and in_band.max() < 5.0, (whole, in_band)
