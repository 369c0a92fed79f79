"""Setup sheets: the baseline against the paper's Tables 1-2, the write/load round trip, and bad sheets."""

from __future__ import annotations

import dataclasses
import math
import pathlib
import re
import tomllib

import numpy as np
import pytest
import tomli_w

from replay import files
from replay.conventions import AXLES
from replay.full_car.car import Car
from replay.full_car.setup import BASELINE, load_setup
from replay.sheets.sheet import SetupError

TABLE_FIELDS = ("spring", "bump_stop", "rebound_stop", "damper", "roll_centre")


@pytest.fixture(scope="module")
def car() -> Car:
    return Car.default()


def baseline_dict() -> dict:
    return tomllib.loads(BASELINE.read_text())


def test_baseline_loads(baseline):
    assert baseline.name == "baseline"
    assert baseline.aero is not None
    assert baseline.aero.front_share == 0.40


def test_baseline_scalars_are_table_2(baseline):
    assert baseline.cog_height_m == 0.30
    assert baseline.pitch_centre_height_m == 0.15
    scalars = baseline.scalars()
    assert scalars["cog_height_m"] == 0.30
    assert scalars["roll_stiffness_front_nm_per_deg"] == pytest.approx(3297.5, rel=1e-12)
    assert scalars["roll_stiffness_rear_nm_per_deg"] == pytest.approx(2270.5, rel=1e-12)


def test_roll_stiffness_stored_in_nm_per_rad(baseline):
    # 1 rad = 57.29578 deg: a stiffness per radian is 57.3 times the one per degree.
    assert baseline.front.roll_stiffness_nm_per_rad == pytest.approx(3297.5 * 180 / math.pi, rel=1e-12)
    assert baseline.rear.roll_stiffness_nm_per_rad == pytest.approx(2270.5 * 180 / math.pi, rel=1e-12)
    assert baseline.front.roll_stiffness_nm_per_rad == pytest.approx(188932.8, abs=0.05)


def test_car_tracks_are_table_1(car):
    np.testing.assert_allclose(car.track_m, [1.70, 1.58], rtol=1e-12)


def test_spring_wheel_rates(baseline):
    # coil rate x MR^2: 127,650 x 0.8^2 and 63,270 x 0.9^2
    assert baseline.front.spring_wheel_rate_n_per_m == pytest.approx(81696.0, rel=1e-12)
    assert baseline.rear.spring_wheel_rate_n_per_m == pytest.approx(51248.7, rel=1e-12)


@pytest.mark.parametrize("axle, table_1_arb_n_per_m", [(0, 24525.0), (1, 26487.0)])
def test_arb_wheel_rate_matches_table_1(baseline, car, axle, table_1_arb_n_per_m):
    arb = baseline.axles[axle].arb_wheel_rate_n_per_m(car.track_m[axle])
    assert arb == pytest.approx(table_1_arb_n_per_m, rel=1e-3)


@pytest.mark.parametrize(
    "axle, k_phi_nm_per_deg, coil_n_per_m, motion_ratio, track_m",
    [(0, 3297.5, 127650.0, 0.8, 1.70), (1, 2270.5, 63270.0, 0.9, 1.58)],
)
def test_roll_stiffness_from_springs_and_arb(baseline, axle, k_phi_nm_per_deg, coil_n_per_m, motion_ratio, track_m):
    """k_phi = (k_w + 2 k_arb) t^2 / 2, every term recomputed by hand from the sheet's numbers."""
    k_w = coil_n_per_m * motion_ratio**2
    k_arb = baseline.axles[axle].arb_wheel_rate_n_per_m(track_m)
    k_phi_nm_per_rad = (k_w + 2 * k_arb) * track_m**2 / 2
    assert k_phi_nm_per_rad * math.pi / 180 == pytest.approx(k_phi_nm_per_deg, rel=1e-12)
    # a real bar: positive, and the same order as the coil wheel rate
    assert 0 < k_arb < 1e5


def test_write_load_round_trip(baseline, tmp_path):
    path = tmp_path / "copy.toml"
    baseline.write(path)
    again = load_setup(path)
    assert again.to_dict() == baseline.to_dict()
    for axle_name in AXLES:
        for field in TABLE_FIELDS:
            a, b = getattr(getattr(baseline, axle_name), field), getattr(getattr(again, axle_name), field)
            np.testing.assert_array_equal(a.x, b.x)
            np.testing.assert_array_equal(a.y, b.y)
            assert a.extrapolate == b.extrapolate
    assert again.aero == baseline.aero
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.toml"]


def test_round_trip_matches_the_sheet(baseline):
    """to_dict gives back what baseline.toml says (degrees in, degrees out)."""
    sheet, out = baseline_dict(), baseline.to_dict()
    for axle_name in AXLES:
        assert out[axle_name]["roll_stiffness_nm_per_deg"] == pytest.approx(
            sheet[axle_name]["roll_stiffness_nm_per_deg"]
        )
        out[axle_name]["roll_stiffness_nm_per_deg"] = sheet[axle_name]["roll_stiffness_nm_per_deg"]
    assert out == sheet


def test_equal_setups_compare_equal():
    assert load_setup() == load_setup()


def test_write_goes_through_a_temporary_name(baseline, tmp_path, monkeypatch):
    renames = []
    original = files.os.replace

    def recording_replace(source, target):
        renames.append((pathlib.Path(source), pathlib.Path(target), pathlib.Path(source).is_file()))
        return original(source, target)

    monkeypatch.setattr(files.os, "replace", recording_replace)
    path = tmp_path / "sheet.toml"
    baseline.write(path)
    assert len(renames) == 1
    source, target, source_existed = renames[0]
    assert target == path
    assert source != path and source.parent == path.parent and source_existed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sheet.toml"]


def test_failed_write_leaves_the_old_sheet_and_no_temporary(baseline, tmp_path, monkeypatch):
    path = tmp_path / "sheet.toml"
    path.write_text("old")

    def failing_replace(source, target):
        raise OSError("disk full")

    monkeypatch.setattr(files.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        baseline.write(path)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["sheet.toml"]


def test_write_into_a_new_folder_creates_it(baseline, tmp_path):
    path = tmp_path / "new" / "sheet.toml"
    baseline.write(path)
    assert [p.name for p in path.parent.iterdir()] == ["sheet.toml"]
    assert load_setup(path).to_dict() == baseline.to_dict()


def _set(*keys_and_value):
    *keys, value = keys_and_value

    def mutate(d):
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value

    return mutate


def _delete(*keys):
    def mutate(d):
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]

    return mutate


def _scale_roll_stiffness(axle, factor):
    def mutate(d):
        d[axle]["roll_stiffness_nm_per_deg"] *= factor

    return mutate


FRONT_SPRING = [[-0.1, -12765.0], [0.0, 0.0], [0.1, 12765.0]]
FRONT_DAMPER = [[-0.5, -1575.0], [-0.05, -225.0], [0.0, 0.0], [0.05, 150.0], [0.5, 1050.0]]

BAD_SHEETS = {
    "unknown top-level key": (_set("colour", "red"), "unknown key colour"),
    "unknown front key": (_set("front", "spring_rate_n_per_m", 1.0), "unknown key front.spring_rate_n_per_m"),
    "unknown aero key": (_set("aero", "cd_a_m2", 1.0), "unknown key aero.cd_a_m2"),
    "missing top-level key": (_delete("cog_height_m"), "missing key cog_height_m"),
    "missing front key": (_delete("front", "damper_motion_ratio"), "missing key front.damper_motion_ratio"),
    "missing rear table": (
        _delete("rear", "bump_stop_force_n_vs_travel_m"),
        "missing key rear.bump_stop_force_n_vs_travel_m",
    ),
    "missing aero key": (_delete("aero", "front_share"), "missing key aero.front_share"),
    "non-numeric scalar": (_set("cog_height_m", "high"), "cog_height_m: expected a number in [0.05, 0.6] m, got 'hi"),
    "boolean scalar": (_set("rear", "tyre_stiffness_n_per_m", True), "rear.tyre_stiffness_n_per_m: expected a number"),
    "infinite scalar": (_set("front", "spring_motion_ratio", math.inf), "front.spring_motion_ratio: expected a number"),
    "empty name": (_set("name", ""), "name: expected a plain file name"),
    "negative tyre stiffness": (
        _set("front", "tyre_stiffness_n_per_m", -294737.0),
        "front.tyre_stiffness_n_per_m: expected a value in [50000, 2e+06] N/m, got -294737",
    ),
    "negative roll stiffness": (
        _set("rear", "roll_stiffness_nm_per_deg", -2270.5),
        "rear.roll_stiffness_nm_per_deg: expected a value in (0, 20000] N m/deg, got -2270.5",
    ),
    "zero motion ratio": (
        _set("rear", "spring_motion_ratio", 0.0),
        "rear.spring_motion_ratio: expected a value in [0.25, 2], got 0",
    ),
    "negative tyre damping": (
        _set("front", "tyre_damping_ns_per_m", -1.0),
        "front.tyre_damping_ns_per_m: expected a value in [0, 10000] N s/m, got -1",
    ),
    "negative pitch centre": (
        _set("pitch_centre_height_m", -0.1),
        "pitch_centre_height_m: expected a value in [0, 1] m, got -0.1",
    ),
    "non-increasing x": (
        _set("front", "damper_force_n_vs_velocity_mps", [[-0.5, -1575.0], [0.0, 0.0], [0.0, 10.0], [0.5, 1050.0]]),
        "front.damper_force_n_vs_velocity_mps: expected strictly increasing x",
    ),
    "NaN in a table": (
        _set("front", "spring_force_n_vs_compression_m", [[-0.1, -12765.0], [0.0, 0.0], [0.1, math.nan]]),
        "front.spring_force_n_vs_compression_m: expected finite numbers",
    ),
    "one-point table": (
        _set("rear", "roll_centre_height_m_vs_ride_height_change_m", [[0.0, 0.045]]),
        "rear.roll_centre_height_m_vs_ride_height_change_m: expected 2 to",
    ),
    "triples in a table": (
        _set("rear", "damper_force_n_vs_velocity_mps", [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]),
        r"rear.damper_force_n_vs_velocity_mps: expected a list of [x, y] pairs",
    ),
    "softening spring": (
        _set("rear", "spring_force_n_vs_compression_m", [[-0.1, -6327.0], [0.0, 0.0], [0.05, 3000.0], [0.1, 2000.0]]),
        "rear.spring_force_n_vs_compression_m: expected non-negative stiffness (y never falling), "
        "got y=3000 at x=0.05 then y=2000 at x=0.1",
    ),
    "negative damping": (
        _set("front", "damper_force_n_vs_velocity_mps", [[-0.5, -1575.0], [0.0, 0.0], [0.25, 750.0], [0.5, 700.0]]),
        "front.damper_force_n_vs_velocity_mps: expected non-negative damping",
    ),
    "softening bump stop": (
        _set("front", "bump_stop_force_n_vs_travel_m", [[0.025, 0.0], [0.03, 1000.0], [0.035, 500.0]]),
        "front.bump_stop_force_n_vs_travel_m: expected non-negative stiffness",
    ),
    "spring not through (0, 0)": (
        _set("front", "spring_force_n_vs_compression_m", [[p[0], p[1] + 100.0] for p in FRONT_SPRING]),
        "front.spring_force_n_vs_compression_m: expected y = 0 at x = 0, got 100",
    ),
    "spring table not reaching 0, offset": (
        # points only in bump; continued linearly they pass through (0, 500), not (0, 0)
        _set("front", "spring_force_n_vs_compression_m", [[0.01, 1776.5], [0.1, 13265.0]]),
        "front.spring_force_n_vs_compression_m: expected y = 0 at x = 0, got 500",
    ),
    "damper not through (0, 0)": (
        _set("rear", "damper_force_n_vs_velocity_mps", [[p[0], p[1] - 20.0] for p in FRONT_DAMPER]),
        "rear.damper_force_n_vs_velocity_mps: expected y = 0 at x = 0, got -20",
    ),
    "bump stop gap < 0": (
        _set("front", "bump_stop_force_n_vs_travel_m", [[-0.005, 0.0], [0.03, 1000.0]]),
        r"front.bump_stop_force_n_vs_travel_m: expected a first point [gap >= 0, 0], got [-0.005, 0]",
    ),
    "bump stop preloaded": (
        _set("rear", "bump_stop_force_n_vs_travel_m", [[0.03, 200.0], [0.035, 1000.0]]),
        r"rear.bump_stop_force_n_vs_travel_m: expected a first point [gap >= 0, 0], got [0.03, 200]",
    ),
    "rebound stop limit > 0": (
        _set("front", "rebound_stop_force_n_vs_travel_m", [[-0.05, -5000.0], [0.01, 0.0]]),
        r"front.rebound_stop_force_n_vs_travel_m: expected a last point [limit <= 0, 0], got [0.01, 0]",
    ),
    "rebound stop preloaded": (
        _set("rear", "rebound_stop_force_n_vs_travel_m", [[-0.055, -5000.0], [-0.045, -100.0]]),
        r"rear.rebound_stop_force_n_vs_travel_m: expected a last point [limit <= 0, 0], got [-0.045, -100]",
    ),
    "aero front share > 1": (_set("aero", "front_share", 1.2), "aero.front_share: expected a value in [0, 1], got 1.2"),
    "negative aero": (_set("aero", "cl_a_m2", -1.5), "aero.cl_a_m2: expected a value in [0, 10] m^2, got -1.5"),
    # values beyond a race car's range, and values of the wrong kind, are refused by key
    "name is a path": (_set("name", "../../escape"), "name: expected a plain file name"),
    "name with a slash": (_set("name", "a/b"), "name: expected a plain file name"),
    "description is a table": (_set("description", {"a": 1}), "description: expected a string, got {'a': 1}"),
    "401-digit integer": (_set("cog_height_m", 10**400), "cog_height_m: expected a number in [0.05, 0.6] m, got 1000"),
    "huge lift": (_set("aero", "cl_a_m2", 1e308), "aero.cl_a_m2: expected a value in [0, 10] m^2, got 1e+308"),
    "huge air density": (
        _set("aero", "air_density_kg_per_m3", 1e308),
        "aero.air_density_kg_per_m3: expected a value in [0.5, 1.5] kg/m^3, got 1e+308",
    ),
    "huge tyre": (_set("rear", "tyre_stiffness_n_per_m", 1e308), "rear.tyre_stiffness_n_per_m: expected a value in"),
    "huge COG height": (_set("cog_height_m", 1e308), "cog_height_m: expected a value in [0.05, 0.6] m, got 1e+308"),
    "strings as curve points": (
        _set("front", "spring_force_n_vs_compression_m", [["-0.1", "-12765"], ["0", "0"], ["0.1", "12765"]]),
        "front.spring_force_n_vs_compression_m: expected numbers in the [x, y] pairs, got '-0.1'",
    ),
    "spring curve ending at 1e308": (
        _set("front", "spring_force_n_vs_compression_m", [[-0.1, -12765.0], [0.0, 0.0], [0.1, 1e308]]),
        "front.spring_force_n_vs_compression_m: expected y in [-200000, 200000] N, got y = 1e+308",
    ),
    "roll centre at 1e308": (
        _set("rear", "roll_centre_height_m_vs_ride_height_change_m", [[-0.03, 0.02], [0.03, 1e308]]),
        "rear.roll_centre_height_m_vs_ride_height_change_m: expected y in [-1, 1] m, got y = 1e+308",
    ),
    "near-vertical spring": (
        _set("front", "spring_force_n_vs_compression_m", [[-1e-6, -100.0], [0.0, 0.0], [1e-6, 100.0]]),
        "front.spring_force_n_vs_compression_m: expected slopes |dy/dx| up to 2e+06 N/m, got 1e+08 from x = -1e-06",
    ),
    "springs alone exceed front k_phi": (
        _scale_roll_stiffness("front", 0.2),
        "front.roll_stiffness_nm_per_deg: expected at least .* N m/deg .*the anti-roll bar would need a negative rate",
    ),
    "springs alone exceed rear k_phi": (
        _scale_roll_stiffness("rear", 0.3),
        "rear.roll_stiffness_nm_per_deg: expected at least .* N m/deg .*the anti-roll bar would need a negative rate",
    ),
}
_REGEX_KEYS = {"springs alone exceed front k_phi", "springs alone exceed rear k_phi"}


def _write_sheet(tmp_path, mutate) -> pathlib.Path:
    data = baseline_dict()
    mutate(data)
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(data))
    return path


@pytest.mark.parametrize("case", list(BAD_SHEETS))
def test_bad_sheet(tmp_path, case):
    mutate, message = BAD_SHEETS[case]
    path = _write_sheet(tmp_path, mutate)
    pattern = message if case in _REGEX_KEYS else re.escape(message)
    with pytest.raises(SetupError, match="^" + re.escape(str(path)) + ": " + pattern):
        load_setup(path)


def test_infeasible_limit_is_what_the_springs_give(tmp_path):
    """The error's lower limit is k_w t^2 / 2 of the front springs: 81,696 x 1.7^2 / 2 N m/rad = 2060.4 N m/deg."""
    path = _write_sheet(tmp_path, _scale_roll_stiffness("front", 0.5))
    with pytest.raises(SetupError, match=r"expected at least 2060\.4 N m/deg .*got 1648\.8"):
        load_setup(path)


def test_sheet_without_aero(tmp_path):
    path = _write_sheet(tmp_path, _delete("aero"))
    assert load_setup(path).aero is None


def test_invalid_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "baseline"\ncog_height_m = = 0.3\n')
    with pytest.raises(SetupError, match="^" + re.escape(str(path)) + ": not valid TOML"):
        load_setup(path)


def test_missing_file(tmp_path):
    path = tmp_path / "absent.toml"
    with pytest.raises(SetupError, match="^" + re.escape(str(path)) + ": setup file not found"):
        load_setup(path)


@pytest.mark.parametrize(
    "mutate, key",
    [
        (_set("front", "spring_force_n_vs_compression_m", 5.0), "front.spring_force_n_vs_compression_m"),
        (_set("rear", "damper_force_n_vs_velocity_mps", [[0.0, 0.0], [1.0]]), "rear.damper_force_n_vs_velocity_mps"),
        (_set("front", "bump_stop_force_n_vs_travel_m", [["gap", 0.0], [0.03, 1.0]]), "front.bump_stop_force"),
        (_set("aero", 5.0), "aero"),
    ],
    ids=["table is a number", "ragged table", "string in table", "aero is a number"],
)
def test_malformed_value_names_key(tmp_path, mutate, key):
    path = _write_sheet(tmp_path, mutate)
    with pytest.raises(SetupError, match="^" + re.escape(str(path)) + ": " + re.escape(key)):
        load_setup(path)


def test_byte_order_mark_is_read(tmp_path):
    """A sheet saved by an editor that writes a UTF-8 byte-order mark reads as the same sheet."""
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + BASELINE.read_bytes())
    assert load_setup(path) == load_setup(BASELINE)


def test_quarter_car_sheet_is_a_model_mismatch(tmp_path):
    from replay.quarter_car.setup import QUARTER_CAR_BASELINE, load_quarter_car_setup

    with pytest.raises(SetupError, match="a quarter car's setup sheet .*but a full car's is expected"):
        load_setup(QUARTER_CAR_BASELINE)
    with pytest.raises(SetupError, match="a full car's setup sheet .*but a quarter car's is expected"):
        load_quarter_car_setup(BASELINE)


def test_docs_inputs_states_the_ranges_the_code_checks():
    """docs/inputs.md tables every range the readers check: each key's row gives the code's range."""
    from learn.quarter_car_space import QUARTER_CAR_PARAMETERS
    from learn.space import PARAMETERS
    from learn.space_extras import GROUPS
    from replay.conventions import SIGNAL_RANGES as TELEMETRY_RANGES
    from replay.road.drive import COLUMN_RANGES
    from replay.sheets.limits import CURVE_RANGES, RANGES

    rows = [line for line in (pathlib.Path(__file__).parent.parent / "docs" / "inputs.md").read_text().splitlines()]

    def row(section: str, key: str) -> str:
        start = next(i for i, line in enumerate(rows) if line.startswith("## ") and section in line)
        for line in rows[start + 1 :]:
            if line.startswith("## "):
                break
            if line.startswith("|") and f"`{key}`" in line:
                return line
        raise AssertionError(f"docs/inputs.md, {section}: no row for {key}")

    for key, limits in RANGES.items():
        assert f"| {limits} |" in row("Setup sheets", key)
    for key, limits in CURVE_RANGES.items():
        assert f"| {limits.x} | {limits.y} | {limits.max_slope:g} {limits.slope_unit} |" in row("Setup sheets", key)
    for key, limits in COLUMN_RANGES.items():
        assert f"| {limits} |" in row("Road-profile CSVs", key)
    for key, limits in TELEMETRY_RANGES.items():
        assert f"| {limits} |" in row("Telemetry", key)
    for parameter in (*PARAMETERS, *QUARTER_CAR_PARAMETERS, *(p for group in GROUPS.values() for p in group)):
        key = re.sub(r"_(front|rear)(_|$)", r"_{front,rear}\2", parameter.name)
        assert f"| {parameter.limits} |" in row("Search spaces", key)


# -- sheets on sheets --------------------------------------------------------------------------------------


def test_the_papers_sheet_is_the_baseline_with_the_linear_tyre_and_no_aero(baseline):
    paper = load_setup(BASELINE.parent / "paper.toml")
    assert [axle.tyre_model for axle in paper.axles] == ["linear", "linear"]
    assert paper.aero.cl_a_m2 == 0.0 and paper.name == "paper"
    as_baseline = dataclasses.replace(
        paper,
        name=baseline.name,
        description=baseline.description,
        front=dataclasses.replace(paper.front, tyre_model=baseline.front.tyre_model),
        rear=dataclasses.replace(paper.rear, tyre_model=baseline.rear.tyre_model),
        aero=baseline.aero,
    )
    assert as_baseline == baseline  # nothing else changed


def test_a_sheet_on_a_sheet_by_path_merges_its_tables_key_by_key(tmp_path, baseline):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "soft_rear.toml").write_text(
        f'base = "{BASELINE}"\nname = "soft_rear"\n[rear]\nroll_stiffness_nm_per_deg = 1500.0\n'
    )
    (tmp_path / "mine" / "softer.toml").write_text('base = "soft_rear.toml"\nname = "softer"\ncog_height_m = 0.32\n')
    softer = load_setup(tmp_path / "mine" / "softer.toml")
    assert softer.name == "softer" and softer.cog_height_m == 0.32
    assert softer.rear.roll_stiffness_nm_per_rad == pytest.approx(math.degrees(1500.0))  # N m/deg in, N m/rad kept
    assert softer.rear.spring == baseline.rear.spring and softer.front == baseline.front


@pytest.mark.parametrize(
    "sheets, expected",
    [
        ({"a.toml": "base = 3\n"}, r"a.toml: base: expected a setup sheet's name or path, got 3$"),
        (
            {"a.toml": 'base = "missing.toml"\n'},
            r"a.toml: base: no setup sheet 'missing.toml' \(looked for .*missing.toml\)$",
        ),
        (
            {"a.toml": 'base = "b.toml"\n', "b.toml": 'base = "a.toml"\n'},
            r"a.toml: base: .*a.toml is its own base, through 2 sheets$",
        ),
    ],
    ids=["not a name", "missing", "a cycle"],
)
def test_a_bad_base_is_one_line_naming_the_sheet(tmp_path, sheets, expected):
    for name, text in sheets.items():
        (tmp_path / name).write_text(text)
    with pytest.raises(SetupError, match=expected):
        load_setup(tmp_path / "a.toml")


def test_a_chain_of_sheets_deeper_than_the_limit_is_refused(tmp_path):
    from replay.sheets.sheet import MAX_BASES

    for k in range(MAX_BASES + 2):
        (tmp_path / f"s{k}.toml").write_text(f'base = "s{k + 1}.toml"\n')
    (tmp_path / f"s{MAX_BASES + 2}.toml").write_text(BASELINE.read_text())
    with pytest.raises(SetupError, match=rf"s0.toml: base: expected at most {MAX_BASES} sheets under it"):
        load_setup(tmp_path / "s0.toml")


def test_a_misspelt_key_is_answered_with_the_nearest_and_a_vehicle_sheet_is_named_as_such():
    """One line that says what was meant: the closest key of the section, and a sheet of the wrong kind by its kind."""
    from replay.full_car.car import DEFAULT_CAR, CarError, load_car
    from replay.full_car.setup import setup_from_dict

    sheet = load_setup().to_dict()
    sheet["front"]["spring_motion_ratoi"] = sheet["front"].pop("spring_motion_ratio")
    with pytest.raises(SetupError, match=r"front\.spring_motion_ratoi \(did you mean spring_motion_ratio\?\)"):
        setup_from_dict(sheet, source="typo.toml")
    with pytest.raises(SetupError, match=r"indycar\.toml: a vehicle sheet \(it has \[rig\]\), not a setup sheet"):
        load_setup(DEFAULT_CAR)
    with pytest.raises(CarError, match=r"baseline\.toml: a setup sheet \(it has cog_height_m\), not a vehicle sheet"):
        load_car(BASELINE)
