"""The optional search space with the aero map and the wedge (learn/space_aero.toml, learn/space_extras.py); the
heave and inerter groups of the same mechanism are tests/test_heave.py's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_callback import random_drive

from learn.space import DEFAULT_SPACE, NAMES, SearchSpace, SpaceError, load_space, space_from_record
from replay.full_car.rig import Rig
from replay.full_car.setup import AeroMap

AERO_SPACE = Path(__file__).resolve().parent.parent / "learn" / "space_aero.toml"


def test_the_default_space_has_no_extras():
    space = load_space(DEFAULT_SPACE)
    assert space.names == NAMES
    assert "extras" not in space.to_dict()  # a default sweep's manifest is what it was


def test_the_aero_space_adds_the_map_and_the_wedge_after_the_paper_parameters():
    space = load_space(AERO_SPACE)
    assert space.names[: len(NAMES)] == NAMES
    assert "aero_cl_a_front_slope_m2_per_m" in space.names and "spring_perch_offset_rear_right_m" in space.names
    again = space_from_record(space.to_dict())
    assert again.names == space.names
    np.testing.assert_array_equal(again.lower, space.lower)
    assert space.sample(8, seed=1).shape == (8, len(space.names))


def test_the_aero_space_baseline_replays_as_the_baseline_sheet():
    space = load_space(AERO_SPACE)
    setup = space.setup(space.baseline_values(), name="base")
    assert isinstance(setup.aero, AeroMap)
    rig = Rig([space.baseline, setup])
    drive = random_drive(1000, seed=6)
    constant, mapped = rig.responses(drive, *rig.run(drive))
    np.testing.assert_allclose(mapped.tyre_load_n, constant.tyre_load_n, rtol=0, atol=1e-9 * 5000.0)


def test_a_point_of_the_aero_space_sets_the_map_slope_and_the_wedge():
    space = load_space(AERO_SPACE)
    values = dict(zip(space.names, space.baseline_values(), strict=True))
    values |= {"aero_cl_a_front_slope_m2_per_m": 10.0, "spring_perch_offset_front_right_m": 0.004}
    values |= {"arb_preload_rear_n": 150.0}
    setup = space.setup(values)
    level = values["aero_cl_a_front_m2"]
    # the grid spans the static front ride height +- 50 mm: Cl A there is the level -+ 10 x 0.05
    assert np.array(setup.aero.cl_a_front_m2)[:, 0] == pytest.approx([level - 0.5, level + 0.5])
    assert np.ptp(setup.aero.cl_a_rear_m2) == 0.0
    assert setup.spring_perch_offset_m.tolist() == [0.0, 0.004, 0.0, 0.0]
    assert (setup.front.arb_preload_n, setup.rear.arb_preload_n) == (0.0, 150.0)


@pytest.mark.parametrize(
    ("extras", "message"),
    [
        (["aero"], "extras: expected a list of heave, inerters, aero_map, wedge"),
        (["wedge", "wedge"], "expected each group once"),
    ],
)
def test_bad_extras_are_refused(extras, message):
    with pytest.raises(SpaceError, match=message):
        SearchSpace.from_dict({"extras": extras}, source="x.toml", relative_to=AERO_SPACE.parent)
