"""The baseline dampers' knee, as the search space's damper family takes it, is where the sheet's curves bend."""

from __future__ import annotations

import re

import numpy as np
import pytest

from learn.space import load_space
from replay.conventions import AXLES
from replay.full_car.setup import SETUPS_DIR


def branch_slopes(curve, sign: float) -> tuple[np.ndarray, np.ndarray]:
    """The points of one branch away from zero (bump: sign 1, rebound: -1) and the slope of each segment before them,
    as |force| against |velocity|."""
    keep = sign * curve.x >= 0
    v, f = np.abs(curve.x[keep]), np.abs(curve.y[keep])
    order = np.argsort(v)
    v, f = v[order], f[order]
    return v[1:], np.diff(f) / np.diff(v)


@pytest.mark.parametrize("axle", AXLES)
@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["bump", "rebound"])
def test_the_knee_is_where_the_slope_first_falls(axle, sign):
    """Below the knee the slope rises (3000 then 5000 N s/m at the front), above it it falls: the knee of
    ``baseline_damper_knee_mps`` is the first point where a segment is less steep than the one before."""
    space = load_space()
    velocity, slope = branch_slopes(getattr(space.baseline, axle).damper, sign)
    falls = np.flatnonzero(slope[1:] < slope[:-1])
    assert velocity[falls[0]] == pytest.approx(space.knee0_mps)
    assert np.all(np.diff(slope[: falls[0] + 1]) >= 0)  # not digressive below it
    assert np.all(np.diff(slope[falls[0] :]) < 0)  # digressive above it


def test_the_sheet_says_the_knee_the_space_uses():
    """The baseline sheet's notes name the knee the space's damper family is built on."""
    said = re.findall(r"knee at ([0-9.]+) m/s", (SETUPS_DIR / "baseline.toml").read_text())
    assert said and all(float(v) == load_space().knee0_mps for v in said)
