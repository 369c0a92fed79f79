"""Credibility of a replay: a physical one passes; roll, travel beyond the stroke and a wheel long in the air
are each named with a likely cause."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import constant_drive

from replay.conventions import STANDARD_GRAVITY_MPS2
from replay.fit.credibility import MAX_AIRBORNE_SHARE, MAX_ROLL_DEG, not_credible
from replay.full_car.rig import Rig


@pytest.fixture(scope="module")
def cornering(baseline):
    """2 s at 2 g of steady cornering and 60 m/s on the baseline car: hard, and what a race car does."""
    rig = Rig([baseline])
    drive = rig.prepare(constant_drive(2.0, ay_mps2=2 * STANDARD_GRAVITY_MPS2, speed_mps=60.0))
    return rig.responses(drive, *rig.run(drive))[0]


def test_a_physical_replay_is_credible(cornering, baseline):
    assert 0.1 < np.degrees(np.abs(cornering.roll_rad)).max() < MAX_ROLL_DEG
    assert not_credible(cornering, baseline) == []


def test_roll_stroke_and_flight_beyond_a_car_are_each_named(cornering, baseline):
    n = cornering.time_s.size
    roll = cornering.roll_rad.copy()
    roll[n // 2] = np.radians(MAX_ROLL_DEG + 1)
    travel = cornering.travel_m.copy()
    travel[n // 3, 2] = baseline.rear.bump_stop.x[-1] + 0.005  # rl: 5 mm past the end of its bump stop
    load = cornering.tyre_load_n.copy()
    load[: int(2 * MAX_AIRBORNE_SHARE * n), 1] = 0.0  # fr: in the air for twice the limit
    odd = dataclasses.replace(cornering, roll_rad=roll, travel_m=travel, tyre_load_n=load)
    problems = not_credible(odd, baseline)
    assert len(problems) == 3
    assert problems[0].startswith(f"the body rolls {MAX_ROLL_DEG + 1:.1f} deg") and "not the logged car" in problems[0]
    assert problems[1].startswith("travel_rl_m reaches 55 mm, beyond the stroke [-65, 50] mm")
    assert problems[2].startswith("the fr wheel is in the air 10% of the run")
