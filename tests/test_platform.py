"""The aero platform and grip metrics (replay/engine/platform.py) against answers known in closed form."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from conftest import constant_drive
from test_record import make_response

from learn import report
from learn.metrics import PLATFORM_COLUMNS
from learn.models import INDYCAR
from replay.engine.platform import (
    LOW_LOAD_SHARE,
    PLATFORM_METRICS,
    aero_balance_front,
    aero_ride_height_m,
    axle_downforce_n,
    platform_metrics,
)
from replay.full_car.car import Car
from replay.full_car.rig import Rig
from replay.full_car.setup import Aero, load_setup
from replay.output import record

CAR = Car.default()
SETUP = load_setup()  # the baseline sheet: it gives h, so its floor lies the car's floor_below_cog_m under the COG
H_M = SETUP.cog_height_m
STATIC_M = H_M - CAR.floor_below_cog_m  # its static ride heights, front and rear
N = 20_000
DT_S = 0.001
TIME_S = np.arange(N) * DT_S  # 20 s: whole periods of every sine below


def body(heave_m=0.0, pitch_rad=0.0, roll_rad=0.0) -> np.ndarray:
    return np.column_stack([np.broadcast_to(v, N) for v in (heave_m, pitch_rad, roll_rad)])


def test_a_sine_pitch_moves_each_ride_height_by_its_lever_arm():
    amplitude_rad = 0.005
    pitch = amplitude_rad * np.sin(2 * np.pi * 2.0 * TIME_S)
    height = aero_ride_height_m(body(pitch_rad=pitch), np.zeros((N, 4)), CAR, SETUP)
    static = STATIC_M
    for k, lever_m in enumerate((CAR.a1_m, CAR.a2_m)):
        assert np.std(height[:, k]) == pytest.approx(lever_m * amplitude_rad / np.sqrt(2), rel=1e-4)
        assert height[:, k].mean() == pytest.approx(static[k], abs=1e-5)
        assert height[:, k].min() == pytest.approx(static[k] - lever_m * amplitude_rad, rel=1e-3)
    # nose down (pitch > 0) lowers the front and raises the rear
    quarter = round(0.125 / DT_S)
    assert height[quarter, 0] < static[0] < static[1] < height[quarter, 1]


def test_heave_and_the_road_under_an_axle_move_its_ride_height_one_for_one():
    heave_m, road_m = 0.004 * np.sin(2 * np.pi * 1.0 * TIME_S), 0.01
    post = np.zeros((N, 4))
    post[:, :2] = road_m  # both front posts up: the road under the front axle rises
    height = aero_ride_height_m(body(heave_m=heave_m), post, CAR, SETUP)
    static = STATIC_M
    np.testing.assert_allclose(height[:, 0], static[0] + heave_m - road_m, atol=1e-12)
    np.testing.assert_allclose(height[:, 1], static[1] + heave_m, atol=1e-12)


def test_roll_and_a_twisted_road_leave_the_centreline_ride_height_to_second_order():
    roll_rad = 0.01
    post = np.tile([0.01, -0.01, -0.01, 0.01], (N, 1))
    height = aero_ride_height_m(body(roll_rad=roll_rad), post, CAR, SETUP)
    # the floor point below the COG swings up by b (1 - cos(roll)) only
    np.testing.assert_allclose(height, np.tile(H_M - CAR.floor_below_cog_m * np.cos(roll_rad), (N, 1)), atol=1e-12)


def test_downforce_follows_dynamic_pressure_and_its_front_share():
    aero = Aero(cl_a_m2=1.5, front_share=0.4, air_density_kg_per_m3=1.2)
    downforce = axle_downforce_n(aero, np.array([0.0, 50.0]), np.zeros((2, 2)))
    np.testing.assert_allclose(downforce, [[0.0, 0.0], [900.0, 1350.0]])
    assert not axle_downforce_n(None, np.array([50.0]), np.zeros((1, 2))).any()


def response_with(tyre_load_n=None, downforce_n=None, ride_height_m=None, aero_balance_front=None):
    base = make_response(N)
    return dataclasses.replace(
        base,
        time_s=TIME_S,
        tyre_load_n=base.tyre_load_n if tyre_load_n is None else tyre_load_n,
        downforce_n=base.downforce_n if downforce_n is None else downforce_n,
        aero_balance_front=base.aero_balance_front if aero_balance_front is None else aero_balance_front,
        ride_height_m=base.ride_height_m if ride_height_m is None else ride_height_m,
        static_tyre_load_n=np.full(4, 2000.0),
    )


def test_the_load_variation_and_the_time_near_lift_off_of_a_sine_load():
    depth = np.array([0.5, 0.95, 1.2, 0.0])  # load = static (1 + depth sin): the rl wheel lifts, the rr never moves
    load = np.maximum(2000.0 * (1 + depth * np.sin(2 * np.pi * 1.0 * TIME_S)[:, None]), 0.0)
    metrics = platform_metrics(response_with(tyre_load_n=load))
    assert metrics["tyre_load_variation_fl_over_static"] == pytest.approx(0.5 / np.sqrt(2), rel=1e-6)
    assert metrics["tyre_load_variation_fr_over_static"] == pytest.approx(0.95 / np.sqrt(2), rel=1e-6)
    assert metrics["tyre_load_variation_rr_over_static"] == 0.0
    # below 10 % of static where sin < -(1 - 0.1) / depth: a share (pi - 2 asin(c)) / (2 pi) of each period
    for c, d in (("fl", 0.5), ("fr", 0.95), ("rl", 1.2)):
        share = 0.0 if d < 1 - LOW_LOAD_SHARE else (np.pi - 2 * np.arcsin((1 - LOW_LOAD_SHARE) / d)) / (2 * np.pi)
        assert metrics[f"tyre_load_{c}_below_10pct_static_s"] == pytest.approx(share * N * DT_S, abs=2 * 20 * DT_S)
    assert metrics["tyre_load_rl_below_10pct_static_s"] > metrics["tyre_load_fr_below_10pct_static_s"] > 0.5


def test_downforce_and_balance_variation_of_a_speed_that_swings():
    speed, swing = 60.0, 10.0
    speed_mps = speed + swing * np.sin(2 * np.pi * 0.5 * TIME_S)
    aero = Aero(cl_a_m2=1.5, front_share=0.4)
    ride_height_m = np.zeros((N, 2))
    metrics = platform_metrics(
        response_with(
            downforce_n=axle_downforce_n(aero, speed_mps, ride_height_m),
            aero_balance_front=aero_balance_front(aero, ride_height_m),
        )
    )
    q = 0.5 * 1.2 * 1.5  # downforce per (m/s)^2
    # v^2 = V^2 + a^2 / 2 + 2 V a sin - (a^2 / 2) cos 2x
    assert metrics["downforce_n_mean"] == pytest.approx(q * (speed**2 + swing**2 / 2), rel=1e-9)
    assert metrics["downforce_n_rms_variation"] == pytest.approx(q * np.sqrt(2 * (speed * swing) ** 2 + swing**4 / 8))
    assert metrics["aero_balance_front_mean"] == pytest.approx(0.4)
    assert metrics["aero_balance_front_rms_variation"] == pytest.approx(0.0, abs=1e-12)
    none = platform_metrics(
        response_with(downforce_n=np.zeros((N, 2)), aero_balance_front=aero_balance_front(None, ride_height_m))
    )
    assert none["downforce_n_mean"] == 0.0 and none["aero_balance_front_mean"] is None


def test_a_rear_floor_that_dips_into_the_road_twice_counts_two_strikes_and_their_deepest():
    # two narrow dips of the rear floor, 40 and 50 mm deep from 30 mm: 10 and 20 mm into the road; the front stays up
    dips = ((5.0, 0.04), (12.0, 0.05))
    width_s, level_m = 0.1, 0.03
    rear = level_m - sum(depth * np.exp(-(((TIME_S - at_s) / width_s) ** 2)) for at_s, depth in dips)
    metrics = platform_metrics(response_with(ride_height_m=np.column_stack([np.full(N, level_m), rear])))
    assert metrics["floor_strikes_rear"] == 2
    assert metrics["floor_strike_depth_m_rear"] == pytest.approx(0.05 - level_m, abs=1e-9)
    assert metrics["floor_strike_at_s_rear"] == pytest.approx(12.0, abs=DT_S)
    # each dip is in the road while exp(-x^2) >= level / depth: for 2 width sqrt(ln(depth / level))
    in_road_s = sum(2 * width_s * np.sqrt(np.log(depth / level_m)) for _, depth in dips)
    assert metrics["floor_strike_s_rear"] == pytest.approx(in_road_s, abs=2 * 2 * DT_S)
    assert metrics["floor_strikes_front"] == 0 and metrics["floor_strike_depth_m_front"] == 0.0
    assert metrics["floor_strike_at_s_front"] is None and metrics["floor_strike_s_front"] == 0.0


def test_on_the_rig_downforce_lowers_each_axle_by_its_load_over_spring_and_tyre_in_series(baseline):
    speed_mps = 50.0
    rig = Rig([baseline], visuals=False)
    drive = rig.prepare(constant_drive(0.5, speed_mps=speed_mps))
    response = rig.responses(drive, *rig.run(drive))[0]
    axle_n = axle_downforce_n(baseline.aero, np.array([speed_mps]), np.zeros((1, 2)))[0]
    for k, axle in enumerate(baseline.axles):
        compliance_m_per_n = 1 / axle.spring_wheel_rate_n_per_m + 1 / axle.tyre_stiffness_n_per_m
        drop_m = axle_n[k] / 2 * compliance_m_per_n
        static_m = baseline.cog_height_m - CAR.floor_below_cog_m[k]
        assert response.ride_height_m[-1, k] == pytest.approx(static_m - drop_m, abs=0.01 * drop_m)
    np.testing.assert_allclose(response.downforce_n[-1], axle_n)


def test_the_summary_and_the_dataset_carry_every_platform_number(tmp_path):
    response = make_response()
    path = tmp_path / "lap.summary.json"
    record.write_summary_json(path, setup_name="b", setup_scalars={}, response=response)
    summary = json.loads(path.read_text())["platform"]
    assert tuple(summary) == PLATFORM_METRICS == PLATFORM_COLUMNS
    assert summary["ride_height_front_m_mean"] == pytest.approx(0.03)
    assert summary["ride_height_rear_m_rms_variation"] == pytest.approx(0.005 / np.sqrt(2))
    assert INDYCAR.metric_columns[-len(PLATFORM_COLUMNS) :] == PLATFORM_COLUMNS
    assert list(INDYCAR.metrics(response)) == list(INDYCAR.metric_columns)


def test_the_comparison_report_tables_each_setups_platform_against_the_baseline(tmp_path, baseline):
    steady = make_response()
    moving = dataclasses.replace(steady, ride_height_m=0.0375 + 2 * (steady.ride_height_m - 0.0375))
    report.write_comparison(
        tmp_path,
        title="t",
        notes=[],
        parameters={"baseline": {"cog_height_m": 0.3}},
        metrics={"target": {"roll_rad_rms": 0.01}},
        setups={"baseline": baseline, "predicted": baseline},
        responses={"baseline": steady, "predicted": moving},
        reference="baseline",
        model=INDYCAR,
    )
    text = (tmp_path / "report.md").read_text()
    platform = text.split("## Platform and grip")[1].split("##")[0]
    front_rms = next(line for line in platform.splitlines() if "`ride_height_front_m_rms_variation`" in line)
    assert "(+100.00 %)" in front_rms
    assert all(f"`{name}`" in platform for name in PLATFORM_METRICS)
