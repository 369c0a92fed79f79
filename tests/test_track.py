"""The embedded default lap: determinism, lap-time simulation limits, sign conventions and the road."""

import math
import time

import numpy as np
import pytest
from scipy import integrate, signal

from replay.road.drive import DriveError
from replay.road.track import FADE_IN_S, TRACK, Corner, Straight, default_lap, random_profile_m

G_MPS2 = 9.81
WHEELBASE_M = 3.084  # docs/physics.md section 3
DT_S = 0.001


@pytest.fixture(scope="module")
def lap():
    start_s = time.perf_counter()
    drive = default_lap()
    print(f"default_lap generated in {time.perf_counter() - start_s:.3f} s")
    return drive


def front_distance_m(drive) -> np.ndarray:
    """Distance of the front axle along the lap, from integrating the speed channel."""
    return integrate.cumulative_trapezoid(drive.speed_mps, drive.time_s, initial=0.0)


def segment_starts_m() -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum([seg.length_m for seg in TRACK])])


def on_distance_grid(drive, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The front road (n, 2: left, right) resampled on a uniform distance grid over the lap."""
    s_m = front_distance_m(drive)
    grid_m = np.arange(0.0, s_m[-1], step_m)
    return grid_m, np.column_stack([np.interp(grid_m, s_m, drive.road_m[:, i]) for i in (0, 1)])


def test_track_is_a_closed_clockwise_street_circuit():
    x_m = y_m = heading_rad = 0.0
    for seg in TRACK:
        if isinstance(seg, Straight):
            x_m += seg.length_m * math.cos(heading_rad)
            y_m += seg.length_m * math.sin(heading_rad)
        else:
            turn_rad = math.radians(seg.angle_deg) * (1.0 if seg.direction == "left" else -1.0)
            centre_x_m = x_m - seg.radius_m * math.sin(heading_rad) * np.sign(turn_rad)
            centre_y_m = y_m + seg.radius_m * math.cos(heading_rad) * np.sign(turn_rad)
            heading_rad += turn_rad
            x_m = centre_x_m + seg.radius_m * math.sin(heading_rad) * np.sign(turn_rad)
            y_m = centre_y_m - seg.radius_m * math.cos(heading_rad) * np.sign(turn_rad)
    assert math.degrees(heading_rad) == pytest.approx(-360.0)
    assert math.hypot(x_m, y_m) < 1.0
    assert 2200.0 < segment_starts_m()[-1] < 2600.0


def test_same_seed_same_lap_other_seed_other_road():
    first, again, other = default_lap(seed=5), default_lap(seed=5), default_lap(seed=6)
    assert first.name == "default_lap"
    for name in ("time_s", "road_m", "ax_mps2", "ay_mps2", "speed_mps"):
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
    assert np.abs(first.road_m - other.road_m).max() > 0.005
    np.testing.assert_array_equal(first.speed_mps, other.speed_mps)


def test_uniform_time_grid_from_zero():
    drive = default_lap(dt_s=0.002)
    assert drive.time_s[0] == 0.0
    np.testing.assert_allclose(np.diff(drive.time_s), 0.002, rtol=1e-9)


def test_bad_step_is_refused():
    with pytest.raises(DriveError, match="dt_s"):
        default_lap(dt_s=0.0)


def test_lap_time_and_top_speed(lap):
    print(f"lap time {lap.duration_s:.2f} s, top speed {lap.speed_mps.max():.1f} m/s")
    assert 60.0 <= lap.duration_s <= 70.0
    assert 70.0 <= lap.speed_mps.max() <= 85.0
    assert front_distance_m(lap)[-1] == pytest.approx(segment_starts_m()[-1], abs=1.0)


def test_accelerations_within_limits(lap):
    ay_g, ax_g = lap.ay_mps2 / G_MPS2, lap.ax_mps2 / G_MPS2
    print(f"peak |a_y| {np.abs(ay_g).max():.2f} g, a_x {ax_g.min():.2f} to {ax_g.max():.2f} g")
    # the 150 m sweeper at its grip limit on the baseline's downforce (C_L A 1.5 m^2, 730 kg, mu 1.5):
    # v^2 = mu g / (1 / R - mu rho C_L A / (2 m)) = 3054 m^2/s^2, a_y = v^2 / R = 20.4 m/s^2 = 2.08 g
    assert np.abs(ay_g).max() == pytest.approx(2.08, abs=0.03)
    # braking from the 78 m/s top speed: mu_long (g + 7.5 m/s^2 of downforce) + 6.0 m/s^2 of drag = 3.43 g
    assert -3.45 <= ax_g.min() < -3.0 and ax_g.max() <= 1.5


def test_ax_is_the_derivative_of_speed(lap):
    speed_mps = lap.speed_mps[0] + integrate.cumulative_trapezoid(lap.ax_mps2, lap.time_s, initial=0.0)
    np.testing.assert_allclose(speed_mps, lap.speed_mps, atol=0.05)


def test_signals_have_no_steps(lap):
    assert np.abs(np.diff(lap.ay_mps2)).max() < 0.1 * G_MPS2  # per 1 ms step
    assert np.abs(np.diff(lap.ax_mps2)).max() < 0.2 * G_MPS2


def test_corner_direction_gives_the_sign_of_ay(lap):
    s_m = front_distance_m(lap)
    starts_m = segment_starts_m()
    corners = [(i, seg) for i, seg in enumerate(TRACK) if isinstance(seg, Corner)]
    assert {seg.direction for _, seg in corners} == {"left", "right"}
    for i, seg in corners:
        middle = (s_m > starts_m[i] + seg.length_m / 3) & (s_m < starts_m[i + 1] - seg.length_m / 3)
        assert middle.any()
        if seg.direction == "right":
            assert np.all(lap.ay_mps2[middle] < 0.0), f"segment {i}"
        else:
            assert np.all(lap.ay_mps2[middle] > 0.0), f"segment {i}"


@pytest.mark.parametrize(("surface", "gd_n0_m3"), [("asphalt", 8e-6), ("concrete", 32e-6)])
def test_road_rms_matches_iso_8608_class(lap, surface, gd_n0_m3):
    """Gd(n) = Gd(n0) (n / 0.1)^-2 over 0.01-10 cycles/m, Gd(n0) of the surface (class A, and the A/B boundary)."""
    expected_m = math.sqrt(integrate.quad(lambda n: gd_n0_m3 * (n / 0.1) ** -2, 0.01, 10.0)[0])
    grid_m, road_m = on_distance_grid(lap, 0.05)
    starts_m = segment_starts_m()
    index = np.searchsorted(starts_m, grid_m, side="right") - 1
    on_surface = np.array([seg.surface == surface for seg in TRACK])[index]
    rms_m = np.sqrt(np.mean(road_m[on_surface] ** 2))
    print(f"{surface}: road RMS {rms_m * 1e3:.1f} mm, ISO 8608 {expected_m * 1e3:.1f} mm")
    # within 30 %: a lap holds only some tens of the longest (50-100 m) wavelengths, which carry most of the RMS;
    # a factor sqrt(2) in Gd(n0) (half a class) is outside it
    assert 0.7 * expected_m < rms_m < 1.3 * expected_m


def test_concrete_is_one_class_rougher_than_asphalt(lap):
    """A class step is a factor 4 in PSD, 2 in RMS: what the factor-2 band above cannot tell apart."""
    grid_m, road_m = on_distance_grid(lap, 0.05)
    index = np.searchsorted(segment_starts_m(), grid_m, side="right") - 1
    concrete = np.array([seg.surface == "concrete" for seg in TRACK])[index]
    ratio = np.sqrt(np.mean(road_m[concrete] ** 2) / np.mean(road_m[~concrete] ** 2))
    assert 1.5 < ratio < 2.7


def test_road_fades_in_from_level_at_rest(lap):
    assert np.all(lap.road_m[0] == 0.0)
    rate_mps = np.diff(lap.road_m[:3], axis=0) / DT_S
    assert np.abs(rate_mps).max() < 1e-6  # the quintic fade starts with zero rate and acceleration
    full = lap.time_s >= FADE_IN_S
    assert np.sqrt(np.mean(lap.road_m[full] ** 2)) > 0.002


def test_road_mean_near_zero(lap):
    assert np.all(np.abs(lap.road_m.mean(axis=0)) < 0.002)


def test_rear_wheels_see_the_front_road_a_wheelbase_later(lap):
    fastest = int(np.argmax(lap.speed_mps))
    window = slice(fastest - 300, fastest + 300)
    expected_delay_s = WHEELBASE_M / lap.speed_mps[window].mean()
    for front, rear in ((0, 2), (1, 3)):
        front_rate = np.diff(lap.road_m[window, front])
        rear_rate = np.diff(lap.road_m[window, rear])
        correlation = signal.correlate(rear_rate, front_rate, mode="full")
        lags = signal.correlation_lags(rear_rate.size, front_rate.size, mode="full")
        delay_s = lags[np.argmax(correlation)] * DT_S
        assert delay_s == pytest.approx(expected_delay_s, abs=0.002)


def test_left_right_coherence_falls_with_wavenumber():
    """On the random profile alone: the one-sided kerbs are incoherent by design."""
    s_m, left_m, right_m = random_profile_m(np.random.default_rng(2021), 2400.0)
    n_cpm, coherence = signal.coherence(left_m, right_m, fs=1.0 / (s_m[1] - s_m[0]), nperseg=2048)
    low = coherence[(n_cpm >= 0.02) & (n_cpm <= 0.1)].mean()
    high = coherence[(n_cpm >= 1.0) & (n_cpm <= 3.0)].mean()
    print(f"left/right coherence: {low:.2f} at 0.02-0.1 cycles/m, {high:.2f} at 1-3 cycles/m")
    assert low > 0.6
    assert high < 0.3


def test_kerbs_lie_under_the_inside_wheels_only(lap):
    grid_m, road_m = on_distance_grid(lap, 0.05)
    starts_m = segment_starts_m()
    kerbs = [(i, seg) for i, seg in enumerate(TRACK) if isinstance(seg, Corner) and seg.kerb_height_m > 0]
    assert {seg.direction for _, seg in kerbs} == {"left", "right"}
    for i, seg in kerbs:
        assert 0.025 <= seg.kerb_height_m <= 0.060
        inside, outside = (0, 1) if seg.direction == "left" else (1, 0)
        lift_m = road_m[:, inside] - road_m[:, outside]
        from_apex_m = np.abs(grid_m - (starts_m[i] + seg.length_m / 2))
        top = lift_m[from_apex_m < seg.kerb_length_m / 2 - 0.5].mean()
        around = lift_m[(from_apex_m > seg.kerb_length_m / 2 + 1.0) & (from_apex_m < seg.kerb_length_m / 2 + 6.0)]
        kerb_m = top - around.mean()
        assert 0.6 * seg.kerb_height_m < kerb_m < 1.4 * seg.kerb_height_m, f"segment {i}: {kerb_m * 1e3:.1f} mm"


# -- road-profile CSVs: each bad cell named by line and column ---------------------------------------------

ROAD_HEADER = "time_s,road_fl_m,road_fr_m,road_rl_m,road_rr_m,speed_mps"


def _road_file(tmp_path, rows: list[str], header: str = ROAD_HEADER):
    path = tmp_path / "road.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def _flat_rows(n: int = 100, speed: str = "40") -> list[str]:
    return [f"{k * 1e-3:.3f},0,0,0,0,{speed}" for k in range(n)]


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda rows: rows.__setitem__(5, "0.005,nan,0,0,0,40"), r"line 7, column road_fl_m: expected a number"),
        (
            lambda rows: rows.__setitem__(5, "0.005,4_0,0,0,0,40"),
            r"line 7, column road_fl_m: expected a number .* '4_0'",
        ),
        (
            lambda rows: rows.__setitem__(5, "0.005,1e308,0,0,0,40"),
            r"line 7, column road_fl_m: expected a value in \[-1",
        ),
        (lambda rows: rows.__setitem__(5, '0.005,"0,0,0,0,40'), r"cannot read as CSV text \(unexpected end of data\)"),
        (
            lambda rows: rows.__setitem__(5, "0.005," + "1" * 200_000 + ",0,0,0,40"),
            r"cannot read as CSV text \(field larger",
        ),
        (
            lambda rows: rows.__setitem__(slice(None), _flat_rows(speed="-40")),
            r"column speed_mps: expected a value in \[-2, 120\] m/s",
        ),
        (lambda rows: rows.__setitem__(slice(None), _flat_rows(speed="1e6")), r"column speed_mps: expected a value"),
    ],
    ids=["NaN", "underscore", "1e308", "unterminated quote", "200 kB cell", "speed -40", "speed 1e6"],
)
def test_bad_road_cell_is_named_by_line_and_column(tmp_path, change, match):
    from replay.road.drive import read_road_csv

    rows = _flat_rows()
    change(rows)
    path = _road_file(tmp_path, rows)
    with pytest.raises(DriveError, match=match) as err:
        read_road_csv(path)
    assert str(err.value).startswith(f"{path}: ") and "\n" not in str(err.value)


def test_road_in_nanoseconds_says_so(tmp_path):
    """3,001 rows 1 ns apart span 3 microseconds: less than one 1 ms step, most likely time in ns."""
    from replay.road.drive import read_road_csv

    rows = [f"{k * 1e-9!r},0,0,0,0,40" for k in range(3001)]
    with pytest.raises(DriveError, match=r"time_s: 3001 samples span 3e-06 s, less than one step of 0.001 s"):
        read_road_csv(_road_file(tmp_path, rows)).resampled(1e-3)


@pytest.mark.parametrize("end_s", [1e6, 9e6])
def test_a_long_road_is_refused_before_it_is_resampled(tmp_path, end_s):
    """Two rows 0 and 1e6 s would be 1e9 steps (8 GB per channel): refused, naming the limit and its option."""
    from replay.road.drive import read_road_csv

    drive = read_road_csv(_road_file(tmp_path, ["0,0,0,0,0,40", f"{end_s:g},0,0,0,0,40"]))
    with pytest.raises(DriveError, match=r"more than the limit of 2,000,000 \(raise it with --max-steps\)"):
        drive.resampled(1e-3)
    assert drive.resampled(100.0).time_s.size == int(end_s / 100) + 1  # the limit is on steps, not on seconds


def test_road_with_a_byte_order_mark_reads(tmp_path):
    from replay.road.drive import read_road_csv

    path = _road_file(tmp_path, _flat_rows())
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert read_road_csv(path).time_s.size == 100
