"""Bump stops and heave packers identified from a log (replay/fit/slow_response.py, ``STOP_GAPS``;
replay/fit/identification.py).

The known answers: a GT3 whose bump stops begin 12 / 13 mm from static (its class sheet's begin at 30 / 35 mm), so
that the downforce puts it on them at speed, logs 40 s of the class's lap with the road withheld. Identified from the
class sheets and what the team knows of its setup (corner weights, coils, dampers, ride heights), the gaps come out
where they are, and the downforce and COG height with them; with the sheet's gaps held, the same fit puts the
stops' work on a smaller downforce. The class sheet's own car, which stays off its rear stops, keeps the sheet's gap
there. An F3 whose front heave element meets its packers at 6 mm of compression (its sheet's at 10 mm) is
identified the same way.
"""

from __future__ import annotations

import copy
import dataclasses
import sys
from pathlib import Path

import pytest

from replay.fit import identification
from replay.fit.car_class import class_car_and_setup, class_drive
from replay.fit.known_facts import KnownFacts, KnownFactsError
from replay.fit.slow_response import replayed_lap, shifted_bump_stop
from replay.full_car.setup import setup_from_dict

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
import bench_setup_change as bench  # noqa: E402 (bench/ is not a package)

ON_STOPS_GAPS_M = (0.012, 0.013)
"""Front and rear: inside the 25 / 15 mm the class sheet's car travels in slow motion at speed (its 99.5th
percentile)."""


def _gt3_with_gaps(gaps_m) -> tuple:
    gaps = {axle: {"bump_stop_gap_m": gap_m} for axle, gap_m in zip(("front", "rear"), gaps_m, strict=True)}
    return KnownFacts.from_dict(gaps, "the logged car's stops").applied(*class_car_and_setup("gt3"))


def _identified(car, setup, extra: dict | None = None) -> identification.Identification:
    log = dataclasses.replace(replayed_lap(car, setup, class_drive("gt3", 40.0), "gt3_log"), road_m=None)
    facts = bench.known_facts(car, setup)
    for axle, more in (extra or {}).items():
        facts[axle] |= more
    return identification.identify(log, *class_car_and_setup("gt3"), known=KnownFacts.from_dict(facts, "the team's"))


def _estimates(result: identification.Identification) -> dict:
    return {e.name: e for e in result.estimates}


@pytest.fixture(scope="module")
def on_stops():
    car, setup = _gt3_with_gaps(ON_STOPS_GAPS_M)
    return car, setup, _identified(car, setup)


def test_a_car_the_downforce_puts_on_its_bump_stops_has_them_identified_where_they_are(on_stops):
    car, setup, result = on_stops
    estimates = _estimates(result)
    for axle, gap_m in zip(("front", "rear"), ON_STOPS_GAPS_M, strict=True):
        estimate = estimates[f"{axle}.bump_stop_gap_m"]
        assert estimate.determined, estimate
        assert estimate.identified == pytest.approx(gap_m, abs=1e-3), estimate  # measured 11.6 and 12.4 mm
        assert getattr(result.setup, axle).bump_stop.x[0] == pytest.approx(estimate.identified)
    for name, truth in (("aero.cl_a_m2", setup.aero.cl_a_m2), ("cog_height_m", setup.cog_height_m)):
        assert estimates[name].identified == pytest.approx(truth, rel=0.03), name  # measured 1.0 % and 0.4 %


def test_with_the_sheets_gaps_held_the_stops_work_goes_to_a_smaller_downforce(on_stops):
    """What identification did before it fitted the stops: the gaps known (wrongly) at the sheet's."""
    car, setup, _ = on_stops
    sheet = class_car_and_setup("gt3")[1]
    held = {axle: {"bump_stop_gap_m": float(getattr(sheet, axle).bump_stop.x[0])} for axle in ("front", "rear")}
    result = _identified(car, setup, held)
    estimates = _estimates(result)
    assert "front.bump_stop_gap_m" not in estimates
    assert estimates["aero.cl_a_m2"].identified < 0.95 * setup.aero.cl_a_m2  # measured 13 % low
    assert max(result.error_pct) > 3 * max(on_stops[2].error_pct)  # measured 27.6 % against 7.4 %


def test_stops_the_log_does_not_show_the_car_on_keep_the_sheets_gaps():
    car, setup = class_car_and_setup("gt3")
    result = _identified(car, setup)
    for axle in ("front", "rear"):
        estimate = _estimates(result).get(f"{axle}.bump_stop_gap_m")
        assert estimate is None or "its start kept" in estimate.prior, estimate
        assert getattr(result.setup, axle).bump_stop.x[0] == getattr(setup, axle).bump_stop.x[0]


def test_a_known_gap_is_set_and_not_fitted():
    known = KnownFacts.from_dict({"front": {"bump_stop_gap_m": 0.018}}, "known.toml")
    _, setup = known.applied(*class_car_and_setup("gt3"))
    assert setup.front.bump_stop.x[0] == pytest.approx(0.018)
    sheet = class_car_and_setup("gt3")[1]
    # the curve is moved whole: its shape is the sheet's
    assert setup.front.bump_stop.x[-1] - setup.front.bump_stop.x[0] == pytest.approx(
        sheet.front.bump_stop.x[-1] - sheet.front.bump_stop.x[0]
    )
    assert known.pinned(class_car_and_setup("gt3")[0]) == {"front.bump_stop_gap_m": None}


def test_a_stop_that_begins_at_static_is_left_as_it_is():
    """A gap of nothing has no log factor to fit: the car identifies on it, its stops where the sheet has them."""
    car, setup = class_car_and_setup("gt3")
    data = copy.deepcopy(setup.to_dict())
    front = data["front"]
    front["bump_stop_force_n_vs_travel_m"] = shifted_bump_stop(front["bump_stop_force_n_vs_travel_m"], 0.0)
    at_static = setup_from_dict(data, source="gt3, front bump stops at static", car=car)
    log = dataclasses.replace(replayed_lap(car, at_static, class_drive("gt3", 20.0), "gt3_log"), road_m=None)
    result = identification.identify(log, car, at_static)
    assert "front.bump_stop_gap_m" not in _estimates(result)
    assert result.setup.front.bump_stop.x[0] == 0.0


ON_PACKERS_GAP_M = 0.006
"""The F3's front heave packers: inside the 8.4 mm its heave element's compression reaches at its 95th percentile,
slow, on 40 s of the class's lap with them there (10.8 mm on the class sheet's 10 mm packers)."""


def _identified_f3(known_gap_m: float | None = None) -> tuple:
    """The F3 on :data:`ON_PACKERS_GAP_M` front packers, and its identification from 40 s of its log, the road
    withheld, with what its team knows (and the front packers' gap, where ``known_gap_m`` is given)."""
    packers = {"front": {"heave_packer_gap_m": ON_PACKERS_GAP_M}}
    car, setup = KnownFacts.from_dict(packers, "the logged car's packers").applied(*class_car_and_setup("f3"))
    log = dataclasses.replace(replayed_lap(car, setup, class_drive("f3", 40.0), "f3_log"), road_m=None)
    facts = bench.known_facts(car, setup)
    if known_gap_m is not None:
        facts["front"] |= {"heave_packer_gap_m": known_gap_m}
    known = KnownFacts.from_dict(facts, "the team's")
    return setup, identification.identify(log, *class_car_and_setup("f3"), known=known)


def test_a_heave_element_the_downforce_puts_on_its_packers_has_them_identified_where_they_are():
    setup, result = _identified_f3()
    estimates = _estimates(result)
    estimate = estimates["front.heave_packer_gap_m"]
    assert estimate.determined, estimate
    assert estimate.identified == pytest.approx(ON_PACKERS_GAP_M, abs=1e-3), estimate  # measured 5.8 mm
    assert result.setup.front.heave.bump_stop.x[0] == pytest.approx(estimate.identified)
    for name, truth in (("aero.cl_a_m2", setup.aero.cl_a_m2), ("cog_height_m", setup.cog_height_m)):
        assert estimates[name].identified == pytest.approx(truth, rel=0.03), name  # measured 1.0 % and 0.2 %

    sheet_gap_m = class_car_and_setup("f3")[1].front.heave.bump_stop.x[0]
    _, held = _identified_f3(sheet_gap_m)  # what identification did before it fitted the packers
    assert "front.heave_packer_gap_m" not in _estimates(held)
    assert _estimates(held)["aero.cl_a_m2"].identified < 0.95 * setup.aero.cl_a_m2  # measured 9.5 % low
    assert max(held.error_pct[:2]) > 1.5 * max(result.error_pct[:2])  # measured 18.0 % against 9.5 %


def test_a_known_packer_gap_needs_a_heave_element_with_packers():
    known = KnownFacts.from_dict({"rear": {"heave_packer_gap_m": 0.01}}, "known.toml")
    with pytest.raises(KnownFactsError, match=r"known.toml: rear.heave_packer_gap_m: expected a setup whose rear"):
        known.applied(*class_car_and_setup("f3"))  # the F3's heave element is at the front only
    _, setup = KnownFacts.from_dict({"front": {"heave_packer_gap_m": 0.004}}, "known.toml").applied(
        *class_car_and_setup("f3")
    )
    sheet = class_car_and_setup("f3")[1].front.heave.bump_stop
    assert setup.front.heave.bump_stop.x[0] == pytest.approx(0.004)
    assert setup.front.heave.bump_stop.x[-1] - 0.004 == pytest.approx(sheet.x[-1] - sheet.x[0])  # moved whole
