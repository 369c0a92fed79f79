"""The classes of car the project ships sheets for (replay/full_car/cars/, docs/vehicle_sheet.md): each loads, stands
on its posts with its weight where its sheet puts it, has a race car's natural frequencies, and the proposal from a
log (replay/fit/car_class.py) finds each class in a lap made by replaying its sheets; ``--class`` and its refusals.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib

import numpy as np
import pytest
import tomli_w
from test_modes import HOPS, N, hz, label, modes, reference_matrices, state_matrix

from replay import identify, lap
from replay.conventions import GRAVITY_MPS2
from replay.engine.response import BODY_BAND_HZ, WHEEL_HOP_BAND_HZ
from replay.fit import car_class
from replay.fit.credibility import not_credible
from replay.fit.slow_response import replayed_lap
from replay.full_car.car import CLASS_RANGES, CarError, car_classes, class_ranges, class_sheets
from replay.full_car.rig import PRODUCTION_STEP_S, Rig
from replay.road.drive import Drive

CLASSES = ("f3", "formula_student", "gt3", "gt4", "lmp2")
"""The classes beside the paper's IndyCar."""

TOTAL_MASS_KG = {"f3": 673.0, "gt3": 1300.0, "gt4": 1400.0, "lmp2": 1005.0, "formula_student": 290.0}
"""Each class's weight with its driver, typed in from docs/vehicle_sheet.md's sources, not read from the sheets: the
FIA F3 minimum, the top of GT3's balance-of-performance span, a GT4 and its driver, the LMP2 minimum of 930 kg and
a 75 kg driver, a 220 kg Formula Student car and its 70 kg driver."""


def test_every_class_has_its_two_sheets_and_its_figures():
    assert set(car_classes()) == {*CLASSES, "indycar"}
    assert set(car_class.CLASS_FIGURES) == set(car_classes())
    for name in car_classes():
        car_sheet, setup_sheet = class_sheets(name)
        assert car_sheet.is_file() and setup_sheet.is_file(), name


def _at_rest(car, setup) -> np.ndarray:
    """Each tyre's mean load over the last second of 3 s on flat, still posts with no loads, N."""
    time_s = np.arange(0.0, 3.0, PRODUCTION_STEP_S)
    zeros = np.zeros_like(time_s)
    still = Drive("still", time_s, np.zeros((time_s.size, 4)), zeros, zeros, zeros)
    rig = Rig([setup], car=car, visuals=False)
    response = rig.responses(still, *rig.run(still))[0]
    return response.tyre_load_n[time_s > 2.0].mean(axis=0)


@pytest.mark.parametrize("name", CLASSES)
def test_a_class_weighs_what_its_sources_say_and_rests_on_its_corners_as_its_sheet_puts_it(name):
    car, setup = car_class.class_car_and_setup(name)
    loads = _at_rest(car, setup)
    assert loads.sum() / GRAVITY_MPS2 == pytest.approx(TOTAL_MASS_KG[name], rel=1e-3)
    # the sprung mass on each axle in proportion to the COG's distance from the other axle, a2 / l front
    sprung_front_n = loads[:2].sum() - 2 * car.unsprung_mass_kg[0] * GRAVITY_MPS2
    assert sprung_front_n / (car.sprung_mass_kg * GRAVITY_MPS2) == pytest.approx(car.a2_m / car.wheelbase_m, abs=2e-3)
    assert loads[0] == pytest.approx(loads[1], rel=1e-3) and loads[2] == pytest.approx(loads[3], rel=1e-3)


@pytest.mark.parametrize("name", CLASSES)
def test_a_class_has_a_race_cars_natural_frequencies(name):
    """By the independent linear 7-DOF model (tests/test_modes.py): heave and pitch in 1.5-5 Hz, the wheel hops in
    WHEEL_HOP_BAND_HZ (10-25 Hz), roll below the hops (the IndyCar's 6.7 Hz is above the body band too)."""
    car, setup = car_class.class_car_and_setup(name)
    M, K, _ = reference_matrices(car, setup)
    values, vectors = modes(state_matrix(M, K, np.zeros((N, N))))
    frequencies = {label(v, M): hz(value) for value, v in zip(values, vectors.T, strict=True)}
    assert sorted(frequencies) == sorted(["heave", "pitch", "roll", *HOPS]), frequencies
    for mode in ("heave", "pitch"):
        assert 1.5 <= frequencies[mode] <= BODY_BAND_HZ[1], (mode, frequencies)
    for mode in HOPS:
        assert WHEEL_HOP_BAND_HZ[0] <= frequencies[mode] <= WHEEL_HOP_BAND_HZ[1], (mode, frequencies)
    assert frequencies["heave"] < frequencies["roll"] < WHEEL_HOP_BAND_HZ[0], frequencies


def _class_lap(name: str):
    """45 s of the default lap with its speed and accelerations scaled to class ``name``'s figures, replayed on its
    sheets: a log of that class's car on the road of the default lap. The replay's response too."""
    drive = car_class.class_drive(name, 45.0)
    car, setup = car_class.class_car_and_setup(name)
    rig = Rig([setup], car=car, visuals=False)
    prepared = rig.prepare(drive)
    response = rig.responses(prepared, *rig.run(prepared))[0]
    return replayed_lap(car, setup, drive, name), not_credible(response, setup)


@pytest.mark.parametrize("name", car_classes())
def test_the_proposal_finds_the_class_of_a_lap_its_sheets_made_and_that_lap_is_credible(name):
    logged, problems = _class_lap(name)
    assert problems == []
    proposal = car_class.propose_class(logged)
    assert proposal.name == name, car_class.distances(proposal.figures)
    assert (proposal.car_sheet, proposal.setup_sheet) == class_sheets(name)


def test_a_classs_drive_runs_its_rear_wheels_on_the_front_road_a_wheelbase_later():
    """At the class's speed, not the IndyCar's for which the default lap made its rear road: the Formula Student's
    rear wheels meet what its fronts met wheelbase / (mean speed over that time) earlier (a time delay here, where
    the drive builds it along the distance run)."""
    drive = car_class.class_drive("formula_student", 20.0)
    wheelbase_m = car_class.class_car_and_setup("formula_student")[0].wheelbase_m
    time_s, speed_mps = drive.time_s, drive.speed_mps
    later = time_s > 1.0  # past the first wheelbase
    delay_s = wheelbase_m / speed_mps[later]
    for _ in range(3):  # the speed varies within the delay: the mean over it
        span = time_s[later, None] - delay_s[:, None] * np.linspace(0.0, 1.0, 9)
        delay_s = wheelbase_m / np.interp(span, time_s, speed_mps).mean(axis=1)
    for front, rear in ((0, 2), (1, 3)):
        met = np.interp(time_s[later] - delay_s, time_s, drive.road_m[:, front])
        np.testing.assert_allclose(drive.road_m[later, rear], met, atol=2e-4)  # measured 0.11 mm at the most
    indycar = car_class.class_drive("indycar", 20.0)
    assert np.abs(drive.road_m[later, 2] - indycar.road_m[later, 2]).max() > 1e-3  # not the lap's own rear road


def test_a_lap_read_by_pots_is_judged_without_its_travels():
    logged, _ = _class_lap("gt3")
    assert "travel" in car_class.lap_figures(logged)
    by_pots = dataclasses.replace(logged, travel_m=logged.travel_m * 3.0, fit_travel_gains=True)
    assert "travel" not in car_class.lap_figures(by_pots)
    assert car_class.propose_class(by_pots).name == "gt3"


def test_the_calder_log_looks_like_a_touring_car_and_the_note_says_so(examples):
    """Calder's 2005 MoTeC log: 239 km/h, 1.3 g lateral, 0.9 g braking (at the 99th percentile) is nearest GT4 /
    touring car; its damper pots' gains are fitted, so its travels do not decide."""
    from replay.telemetry.read import read_telemetry, select_lap

    with pytest.warns(UserWarning):
        logged = select_lap(read_telemetry(examples / "motec_calder_2005.ld"))
    proposal = car_class.propose_class(logged)
    assert proposal.name == "gt4"
    assert proposal.figures["top speed"] == pytest.approx(239, abs=2)
    note = proposal.note()
    assert note.startswith("the log looks like a GT4 / touring car (--class gt4): top speed 239 km/h, 1.3 g lateral")
    assert "cars/gt4.toml" in note and "--class to choose another" in note


@pytest.mark.parametrize("command", [lap.main, identify.main])
@pytest.mark.parametrize("other", ["--car", "--setup"])
def test_class_with_car_or_setup_is_refused_naming_both(command, other, tmp_path, capsys):
    argv = ["--telemetry", str(tmp_path / "none.csv"), "--class", "gt3", other, "x.toml", "--out", str(tmp_path)]
    assert command(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: --class gt3 and {other}: give one of them") and err.count("\n") == 1


@pytest.mark.parametrize("command", [lap.main, identify.main])
def test_an_unknown_class_lists_the_closest_ones(command, tmp_path, capsys):
    assert command(["--telemetry", str(tmp_path / "none.csv"), "--class", "gt", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    expected = "expected one of gt3, gt4, formula_student (the closest 3 of 6)"
    assert err == f"error: --class gt: no such class of car; {expected}\n"


def test_replay_with_a_class_replays_its_car_and_setup(tmp_path):
    argv = ["--class", "formula_student", "--duration", "2", "--headless", "--out", str(tmp_path), "--name", "fs"]
    assert lap.main(argv) == 0
    summary = json.loads((tmp_path / "fs.summary.json").read_text())
    assert summary["car"]["name"] == "formula_student"
    assert summary["setup_name"] == "formula_student"


def _sheet_values(name: str) -> dict[str, float]:
    """Class ``name``'s own value of each quantity it must have a range of (docs/vehicle_sheet.md, Class ranges),
    from its sheets; the travel gain a wheel travel channel's, 1."""
    car, setup = car_class.class_car_and_setup(name)
    values = {
        "sprung_mass_kg": car.sprung_mass_kg,
        "cog_height_m": setup.cog_height_m,
        "front_weight_share": car.a2_m / (car.a1_m + car.a2_m),
    }
    for axle_name, axle in (("front", setup.front), ("rear", setup.rear)):
        values[f"{axle_name}.roll_stiffness_nm_per_deg"] = axle.roll_stiffness_nm_per_rad * math.pi / 180.0
        values[f"{axle_name}.spring_wheel_rate_n_per_m"] = axle.spring_wheel_rate_n_per_m
        values[f"{axle_name}.travel_gain"] = 1.0
    if setup.aero is not None:
        values.update({"aero.cl_a_m2": setup.aero.cl_a_m2, "aero.front_share": setup.aero.front_share})
    return values


@pytest.mark.parametrize("name", car_classes())
def test_a_class_has_a_range_of_every_quantity_and_its_sheets_lie_inside_them(name):
    values = _sheet_values(name)
    ranges = class_ranges(name)
    assert set(ranges) == set(values), name
    for key, (low, high) in ranges.items():
        assert low < values[key] < high, (name, key, values[key], (low, high))
    assert ranges["front.travel_gain"] == ranges["rear.travel_gain"] == (0.5, 2.0)


def test_the_ranges_tell_the_classes_apart():
    """An IndyCar's sprung mass is no Formula Student car's and the other way round; a GT's COG height is no formula
    car's or prototype's, and theirs no GT's."""
    assert not _inside("formula_student", "sprung_mass_kg", _sheet_values("indycar"))
    assert not _inside("indycar", "sprung_mass_kg", _sheet_values("formula_student"))
    formula, gt = ("indycar", "f3", "lmp2", "formula_student"), ("gt3", "gt4")
    for one, other in [*((f, g) for f in formula for g in gt), *((g, f) for f in formula for g in gt)]:
        assert not _inside(one, "cog_height_m", _sheet_values(other)), (one, other)


def _inside(name: str, key: str, values: dict[str, float]) -> bool:
    low, high = class_ranges(name)[key]
    return low <= values[key] <= high


def _bad_ranges(tmp_path, change) -> str:
    """The error of reading the GT3's ranges from a copy of the shipped file with ``change`` made to it (a function
    of the parsed file)."""
    data = tomllib.loads(CLASS_RANGES.read_text())
    change(data)
    path = tmp_path / "ranges.toml"
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(CarError) as err:
        class_ranges("gt3", path)
    assert str(err.value).startswith(f"{path}: gt3")
    return str(err.value)


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (
            lambda d: d["gt3"].update(sprung_mass_kg=[1400.0, 950.0]),
            ".sprung_mass_kg: expected low below high, got [1400, 950]",
        ),
        (lambda d: d["gt3"].update(cog_height_m=[0.4, 0.4]), ".cog_height_m: expected low below high, got [0.4, 0.4]"),
        (
            lambda d: d["gt3"]["front"].update(travel_gain=[0.5]),
            ".front.travel_gain: expected a [low, high] pair of numbers",
        ),
        (
            lambda d: d["gt3"].update(cog_height_m=["0.33", 0.52]),
            ".cog_height_m: expected a [low, high] pair of numbers",
        ),
        (
            lambda d: d["gt3"].update(cog_height_m=0.42),
            ".cog_height_m: expected a [low, high] pair of numbers, got 0.42",
        ),
        (lambda d: d["gt3"].pop("cog_height_m"), ": missing quantity cog_height_m"),
        (lambda d: d["gt3"]["aero"].pop("front_share"), ": missing quantity aero.front_share"),
        (
            lambda d: d["gt3"]["front"].update(roll_stifness_nm_per_deg=[1.0, 2.0]),
            ".front.roll_stifness_nm_per_deg: unknown quantity; expected one of front.roll_stiffness_nm_per_deg, "
            "rear.roll_stiffness_nm_per_deg, front.spring_wheel_rate_n_per_m (the closest 3 of 11)",
        ),
    ],
)
def test_a_bad_ranges_file_is_refused_naming_the_key(tmp_path, change, expected):
    message = _bad_ranges(tmp_path, change)
    assert expected in message and message.count("\n") == 0, message


def test_a_class_without_a_table_of_ranges_and_an_unknown_class_are_refused(tmp_path):
    message = _bad_ranges(tmp_path, lambda d: d.pop("gt3"))
    assert message.endswith(": gt3: expected a table of the class's ranges, got None"), message
    with pytest.raises(CarError, match=r"^--class gt: no such class of car; expected one of gt3, gt4, formula_student"):
        class_ranges("gt")
