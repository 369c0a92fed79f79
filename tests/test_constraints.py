"""The limits every search keeps (learn/constraints.py): each margin from the run's own columns, and how CMA-ES sees
a setup beyond one."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from learn.constraints import NAMES, Constraints, add_arguments, from_arguments
from learn.models import INDYCAR
from learn.optimize import penalised
from replay.conventions import AXLES, CORNERS

COLUMNS = INDYCAR.metric_columns


def row(**values: float) -> np.ndarray:
    """One metric row of zeros but for ``values`` by column name."""
    out = np.zeros((1, len(COLUMNS)))
    for name, value in values.items():
        out[0, COLUMNS.index(name)] = value
    return out


def test_each_limit_reads_the_worst_axle_or_corner_of_the_run():
    limits = Constraints(strike_depth_m=0.004, floor_contact_share=0.01, airborne_share=0.05, stop_travel_m=0.010)
    metrics = row(
        floor_strike_depth_m_front=0.001,
        floor_strike_depth_m_rear=0.003,  # the worst axle: 3 of 4 mm
        floor_strike_s_rear=0.30,  # 0.3 s of a 20 s run: 1.5 % of 1 %
        tyre_rl_airborne_s=0.5,  # 0.5 s of 20 s: 2.5 % of 5 %
        bump_stop_travel_fr_m_max=0.004,
        packer_travel_rear_m_max=0.012,  # a packer 2 mm beyond the 10 mm the stops may take
    )
    margins = dict(zip(NAMES, limits.margins(metrics, COLUMNS, 20.0)[0], strict=True))
    assert margins == pytest.approx({"floor": 0.25, "floor_contact": -0.5, "airborne": 0.5, "stops": -0.2})


def test_a_clean_run_keeps_every_limit_in_full():
    columns = [f"floor_strike_depth_m_{a}" for a in AXLES] + [f"tyre_{c}_airborne_s" for c in CORNERS]
    assert set(columns) <= set(COLUMNS)
    assert np.all(Constraints().margins(row(), COLUMNS, 10.0) == 1.0)


def test_cma_es_ranks_any_setup_beyond_a_limit_behind_the_baseline():
    """The baseline scores 1: a setup within the limits keeps its objective, one beyond any scores above
    1 + its own objective, worse the further beyond."""
    values = np.array([0.8, 0.5, 0.5, 0.5])
    margins = np.array([[0.2, 0.1, 0.3, 0.0], [0.2, -0.01, 0.3, 0.5], [-0.5, 0.1, 0.3, 0.5], [np.nan] * 4])
    scored = penalised(values, margins)
    assert scored[0] == 0.8
    assert 1.0 < 1.5 < scored[1] < scored[2]
    assert scored[3] > 1.0  # a setup that did not run breaks them all


@pytest.mark.parametrize("flag", ["--max-strike-mm", "--max-floor-contact", "--max-airborne", "--max-stop-mm"])
def test_a_limit_that_is_not_a_positive_number_is_refused_naming_the_flag(flag):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    with pytest.raises(ValueError, match=f"{flag}: expected a positive number, got -1"):
        from_arguments(parser.parse_args([flag, "-1"]), ValueError)
    assert from_arguments(parser.parse_args([]), ValueError) == Constraints()
