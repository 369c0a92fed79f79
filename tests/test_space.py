"""The search space: families that give back the baseline, known shapes, seeded sampling, checked bounds."""

from __future__ import annotations

import numpy as np
import pytest

from learn.families import damper_branches
from learn.space import DEFAULT_SPACE, NAMES, SearchSpace, SpaceError, load_space
from replay.conventions import AXLES
from replay.full_car.setup import cog_height_at_ride_heights_m
from replay.sheets.sheet import SetupError

CURVES = ("spring", "bump_stop", "rebound_stop", "damper", "roll_centre")


@pytest.fixture(scope="module")
def space():
    return load_space()


def test_baseline_values_give_back_the_baseline_sheet(space, baseline):
    rebuilt = space.setup(space.baseline_values(), name="again")
    assert rebuilt.cog_height_m == baseline.cog_height_m
    for name in AXLES:
        axle, original = getattr(rebuilt, name), getattr(baseline, name)
        assert axle.roll_stiffness_nm_per_rad == pytest.approx(original.roll_stiffness_nm_per_rad, rel=1e-14)
        for curve in CURVES:
            a, b = getattr(axle, curve), getattr(original, curve)
            np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-15, err_msg=f"{name}.{curve}")
            np.testing.assert_allclose(a.y, b.y, rtol=1e-13, atol=1e-15, err_msg=f"{name}.{curve}")


def test_default_bounds_are_the_papers_plus_minus_50_percent(space):
    base = space.baseline_values()
    np.testing.assert_allclose(space.lower, np.minimum(0.5 * base, 1.5 * base), rtol=1e-12)
    np.testing.assert_allclose(space.upper, np.maximum(0.5 * base, 1.5 * base), rtol=1e-12)
    # the paper's h is varied as the ride heights, the baseline's where its cog_height_m puts the car's floor
    assert len(NAMES) == 20 and NAMES[:2] == ("static_ride_height_front_m", "static_ride_height_rear_m")
    assert "cog_height_m" not in NAMES
    np.testing.assert_allclose(base[:2], space.baseline.cog_height_m - space.car.floor_below_cog_m, rtol=1e-12)


def values_of(space, **changes):
    values = dict(zip(NAMES, space.baseline_values(), strict=True))
    values.update(changes)
    return values


def test_families_have_the_asked_shape(space):
    values = values_of(
        space,
        spring_rate_front_n_per_m=150_000.0,
        bump_stop_gap_front_m=0.020,
        damper_low_speed_slope_front_ns_per_m=4000.0,
        damper_knee_velocity_front_mps=0.07,
        damper_high_speed_slope_front_ns_per_m=1500.0,
        damper_rebound_ratio_front=2.0,
        roll_centre_height_front_m=0.015,
        roll_centre_slope_front_m_per_m=0.6,
    )
    front = space.setup(values).front
    assert front.spring.slope_at(0.0) == pytest.approx(150_000.0)
    assert front.bump_stop.x[0] == pytest.approx(0.020) and front.bump_stop.y[0] == 0.0
    damper = front.damper
    assert damper.slope_at(0.0) == pytest.approx(4000.0)
    assert 0.07 in damper.x and -0.07 in damper.x  # the knee is a point of both branches
    assert damper.slope_at(0.07) == pytest.approx(1500.0)
    assert -damper(-0.07) / damper(0.07) == pytest.approx(2.0)
    assert damper(0.0) == 0.0 and damper.is_monotone_increasing()
    assert front.roll_centre(0.0) == pytest.approx(0.015)
    assert front.roll_centre.slope_at(0.0) == pytest.approx(0.6)
    # above the knee the baseline's shape, its slopes scaled alike
    (v, f), _ = damper_branches(damper)
    (v0, f0), _ = damper_branches(space.baseline.front.damper)
    above, above0 = v >= 0.07, v0 >= 0.10
    scale = 1500.0 / space.baseline.front.damper.slope_at(0.10)
    np.testing.assert_allclose(
        np.diff(f[above]) / np.diff(v[above]), scale * np.diff(f0[above0]) / np.diff(v0[above0]), rtol=1e-12
    )


def test_a_setup_stands_at_its_ride_heights_and_its_cog_follows_the_floor(space):
    """The floor is rigid with the body: its reference points (x = a1 and -a2) stand at the ride heights, the COG
    (x = 0) the car's floor_below_cog_m over them, lerped to its x; lowering the front alone lowers the COG."""
    car = space.car
    ride_height = np.array([0.020, 0.050])
    setup = space.setup(
        values_of(space, static_ride_height_front_m=ride_height[0], static_ride_height_rear_m=ride_height[1])
    )
    over_the_floor = np.interp(0.0, [-car.a2_m, car.a1_m], (ride_height + car.floor_below_cog_m)[::-1])
    assert setup.cog_height_m == pytest.approx(cog_height_at_ride_heights_m(car, tuple(ride_height)), rel=1e-12)
    assert setup.cog_height_m == pytest.approx(over_the_floor, rel=1e-12)
    np.testing.assert_allclose(setup.ride_heights_m(car), ride_height, rtol=1e-12)
    np.testing.assert_allclose(setup.cog_height_m - setup.floor_below_cog_m(car), ride_height, rtol=1e-12)
    # a sample lower at the front than the baseline, its rear as the baseline's: a lower COG, nothing else moved
    base = dict(zip(NAMES, space.baseline_values(), strict=True))
    samples = space.sample(64, seed=5)
    front = samples[:, NAMES.index("static_ride_height_front_m")]
    low_m = front[np.argmax(front < base["static_ride_height_front_m"])]
    assert low_m < base["static_ride_height_front_m"]
    lowered = space.setup(values_of(space, static_ride_height_front_m=low_m))
    assert lowered.cog_height_m < space.baseline.cog_height_m
    drop_m = base["static_ride_height_front_m"] - low_m
    assert space.baseline.cog_height_m - lowered.cog_height_m == pytest.approx(drop_m * car.a2_m / car.wheelbase_m)
    moved, again = lowered.to_dict(), space.setup(space.baseline_values()).to_dict()
    assert moved["front"].pop("static_ride_height_m") == low_m
    again["front"].pop("static_ride_height_m")
    assert moved == again


def test_every_sample_is_physical_or_infeasible_for_a_stated_reason(space):
    corners = np.array([space.lower, space.upper])
    samples = np.vstack([space.sample(256, seed=3), corners])
    reasons = set()
    for k, values in enumerate(samples):
        try:
            setup = space.setup(values, name=f"sample {k}")
        except SetupError as err:
            reasons.add(str(err).split(": ")[1])
            continue
        for axle in setup.axles:  # setup_from_dict checked the shapes; the ARB exists
            assert axle.damper.is_monotone_increasing() and axle.spring.is_monotone_increasing()
    assert reasons <= {"front.roll_stiffness_nm_per_deg", "rear.roll_stiffness_nm_per_deg"}
    assert reasons  # +-50 % on springs and k_phi does reach setups that need a negative ARB


@pytest.mark.parametrize("sampler", ["sobol", "latin-hypercube"])
def test_sampling_is_seeded_and_inside_the_bounds(space, sampler):
    space = SearchSpace.from_dict({"sampler": sampler})
    a, b, c = space.sample(50, seed=7), space.sample(50, seed=7), space.sample(50, seed=8)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)
    assert np.all(a >= space.lower) and np.all(a <= space.upper)
    # space-filling: every parameter covers its range
    spread = (a.max(axis=0) - a.min(axis=0)) / (space.upper - space.lower)
    assert spread.min() > 0.8


def test_a_larger_sobol_design_starts_with_the_smaller_one(space):
    np.testing.assert_array_equal(space.sample(40, seed=1), space.sample(100, seed=1)[:40])


def test_bounds_in_toml_override_and_fix(tmp_path):
    path = tmp_path / "space.toml"
    path.write_text(
        "[bounds]\nstatic_ride_height_front_m = [0.02, 0.02]\nspring_rate_rear_n_per_m = [50000.0, 70000.0]\n"
    )
    space = load_space(path)
    samples = space.sample(16, seed=0)
    assert np.all(samples[:, NAMES.index("static_ride_height_front_m")] == 0.02)
    rear = samples[:, NAMES.index("spring_rate_rear_n_per_m")]
    assert rear.min() >= 50000.0 and rear.max() <= 70000.0


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            "[bounds]\nstatic_ride_height_front_m = [0.04, 0.02]\n",
            r"bounds\.static_ride_height_front_m: expected lower <= upper",
        ),
        ("[bounds]\nspring_rate_front_n_per_m = [-1.0, 5.0]\n", r"bounds\.spring_rate_front_n_per_m: expected its low"),
        ("[bounds]\nwing_angle_deg = [1.0, 2.0]\n", r"bounds\.wing_angle_deg: unknown parameter"),
        (
            "[bounds]\nstatic_ride_height_rear_m = 0.03\n",
            r"bounds\.static_ride_height_rear_m: expected \[lower, upper\]",
        ),
        ("[bounds]\nstatic_ride_height_rear_m = ['a', 0.05]\n", r"static_ride_height_rear_m: expected a finite number"),
        ("sampler = 'grid'\n", r"sampler: expected one of sobol, latin-hypercube"),
        ("default_scale = [1.5, 0.5]\n", r"default_scale: expected lower <= upper"),
        ("baseline_damper_knee_mps = 0.07\n", r"baseline_damper_knee_mps: expected a point of front\.damper"),
        ("baseline = 'no_such_sheet'\n", r"baseline: no setup sheet 'no_such_sheet'"),
        ("bounds = [\n", r"not valid TOML"),
        ("colour = 'red'\n", r"unknown key colour"),
        # a race car's ranges, the wrong types, a model mismatch
        (
            "[bounds]\nstatic_ride_height_front_m = [0.02, 1e308]\n",
            r"bounds\.static_ride_height_front_m: expected its upper bound in \(0, 0\.3\] m",
        ),
        # a floor at or in the road at rest: no ride height an engineer can set
        (
            "[bounds]\nstatic_ride_height_rear_m = [0.0, 0.05]\n",
            r"bounds\.static_ride_height_rear_m: expected its lower bound in \(0, 0\.3\] m, got 0",
        ),
        ("[bounds]\nroll_centre_slope_rear_m_per_m = [-1e3, 1]\n", r"expected its lower bound in \[-20, 20\]"),
        ("default_scale = [0.5, 1%s]\n" % ("0" * 400), r"default_scale: expected a finite number"),
        ("model = ['indycar']\n", r"model: expected one of indycar, quarter-car, got \['indycar'\]"),
        (
            "model = 'quarter-car'\nbaseline_damper_knee_mps = 0.1\n",
            r"model: 'quarter-car', but baseline_damper_knee_mps belongs to the indycar model's space: a model",
        ),
        (
            "model = 'quarter-car'\n[bounds]\nstatic_ride_height_rear_m = [0.03, 0.06]\n",
            r"static_ride_height_rear_m belongs to the indycar",
        ),
        # the COG follows the floor: a space bounds the ride heights, never h alone
        (
            "[bounds]\ncog_height_m = [0.28, 0.45]\n",
            r"bounds\.cog_height_m: not a setup parameter: the COG follows the floor; bound static_ride_height_front_m "
            "and static_ride_height_rear_m instead",
        ),
    ],
)
def test_bad_space_files_name_the_key(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SpaceError, match=match):
        load_space(path)


def test_missing_space_file(tmp_path):
    with pytest.raises(SpaceError, match="search-space file not found"):
        load_space(tmp_path / "nope.toml")


def test_default_space_file_is_the_documented_one():
    assert DEFAULT_SPACE.name == "space.toml" and DEFAULT_SPACE.is_file()


def test_negative_sample_count(space):
    with pytest.raises(SpaceError, match="samples: expected a positive number"):
        space.sample(-3, seed=0)


def test_a_manifest_of_a_space_of_cog_height_is_an_older_sweep_named_as_such():
    """A sweep made when h was a parameter holds cog_height_m bounds: it is refused naming the ride height it lacks
    and what it has instead, not read as a space it is not."""
    from learn.space import space_from_record

    record = load_space().to_dict()
    bounds = record["bounds"]
    del bounds["static_ride_height_front_m"], bounds["static_ride_height_rear_m"]
    record["bounds"] = {"cog_height_m": [0.28, 0.45], **bounds}
    with pytest.raises(SpaceError, match=r"no static_ride_height_front_m.*has cog_height_m instead.*older version"):
        space_from_record(record)
