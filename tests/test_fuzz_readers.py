"""The readers' side of the contract of docs/inputs.md, case by case: whatever a file holds, each reader gives a
result or refuses in one line naming the file, with no traceback, no Python or numpy warning, and no unbounded
read or hang.

- every TOML reader (setup and vehicle sheets, channel maps, search spaces): numbers beyond Python's int-string
  limit, arrays, inline tables and dotted keys nested thousands deep, a byte-order mark;
- every reader given a FIFO or ``/dev/zero`` (in a subprocess with a timeout, so that a hang fails), or a file
  beyond its size limit (sparse, so that nothing is written);
- CSV headers: 100k column names, a header after a million blank lines;
- the log formats: a MoTeC ``.ld`` decimal-places field that overflows, a short fast channel, an iRacing ``.ibt``
  with no tick rate and no SessionTime; a channel map's scale beyond a float or flattening a travel;
- an OpenCRG header that contradicts its own ``U:`` line or long sections.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_crg import changed_crg
from test_log_sanity import fs_map, write_fs_csv
from test_telemetry import iracing_columns, motec_channels, write_ibt, write_ld

from learn.bounds import SpaceError
from learn.dataset import DatasetError, read_manifest
from learn.features import FeatureError, response_metrics
from learn.space import DEFAULT_SPACE, load_space
from replay.full_car.car import DEFAULT_CAR, CarError, load_car
from replay.full_car.setup import BASELINE, load_setup
from replay.input_files import MAX_DATA_BYTES, MAX_HEADER_LINE, MAX_SHEET_BYTES, MAX_TOML_DEPTH
from replay.road.crg import CrgError, read_crg
from replay.road.drive import DriveError, read_road_csv
from replay.sheets.sheet import SetupError
from replay.telemetry.log_formats import TelemetryError
from replay.telemetry.read import CHANNEL_MAPS, read_telemetry

ROOT = Path(__file__).resolve().parent.parent
ROAD_HEADER = "time_s,road_fl_m,road_fr_m,road_rl_m,road_rr_m"


def refused(read, path: Path, error: type[Exception], *phrases: str) -> str:
    """``read(path)``'s error: one line of ``error`` naming the file and holding ``phrases``, no warning raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(error) as raised:
            read(path)
    message = str(raised.value)
    assert "\n" not in message and path.name in message, message
    assert all(phrase in message for phrase in phrases), message
    noise = [str(w.message) for w in caught if not issubclass(w.category, UserWarning)]
    assert not noise, noise
    return message


# -- TOML ----------------------------------------------------------------------------------------------


def _log(tmp_path: Path) -> Path:
    return write_ld(tmp_path / "log.ld", motec_channels(duration_s=4.0))


TOML_READERS = {
    "setup sheet": (lambda tmp: load_setup, SetupError, BASELINE),
    "vehicle sheet": (lambda tmp: load_car, CarError, DEFAULT_CAR),
    "channel map": (
        lambda tmp: lambda path: read_telemetry(_log(tmp), channel_map=path),
        TelemetryError,
        CHANNEL_MAPS / "motec.toml",
    ),
    "search space": (lambda tmp: load_space, SpaceError, DEFAULT_SPACE),
}
DEPTH = 5000
BAD_TOML = {
    "a 5000-digit integer": ("x = " + "7" * 5000, "digits"),
    "arrays nested 5000 deep": ("x = " + "[" * DEPTH + "]" * DEPTH, f"nested at most {MAX_TOML_DEPTH} deep"),
    "inline tables nested 5000 deep": ("x = " + "{a = " * DEPTH + "1" + "}" * DEPTH, "nested at most"),
    "dotted keys 5000 deep": ("x" + ".x" * DEPTH + " = 1", "nested at most"),
    "a table header 5000 deep": ("[x" + ".x" * DEPTH + "]", "nested at most"),
}


@pytest.mark.parametrize("reader", TOML_READERS)
@pytest.mark.parametrize("case", BAD_TOML)
def test_every_toml_reader_refuses_what_the_parser_cannot_hold(tmp_path, reader, case):
    make, error, _ = TOML_READERS[reader]
    text, phrase = BAD_TOML[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    refused(make(tmp_path), path, error, "not valid TOML", phrase)


@pytest.mark.parametrize("reader", TOML_READERS)
def test_every_toml_reader_reads_a_byte_order_mark(tmp_path, reader):
    make, _, good = TOML_READERS[reader]
    path = tmp_path / good.name
    path.write_bytes(b"\xef\xbb\xbf" + good.read_bytes())
    if reader == "search space":  # its baseline sheet is named relative to the file
        path = good.parent / f".bom_{os.getpid()}_{good.name}"
        path.write_bytes(b"\xef\xbb\xbf" + good.read_bytes())
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # the per-car map's note on the .ld log
            make(tmp_path)(path)
    finally:
        if reader == "search space":
            path.unlink()


def test_a_vehicle_sheet_with_a_byte_order_mark_is_the_same_car(tmp_path):
    path = tmp_path / "car.toml"
    path.write_bytes(b"\xef\xbb\xbf" + DEFAULT_CAR.read_bytes())
    bom, plain = load_car(path).record(), load_car(DEFAULT_CAR).record()
    assert bom.pop("source") == str(path) and plain.pop("source") == str(DEFAULT_CAR) and bom == plain


# -- special files and sizes ---------------------------------------------------------------------------

SPECIAL_FILE_READERS = """
import json, sys, warnings
from replay.full_car.car import load_car
from replay.road.crg import read_crg
from replay.road.drive import read_road_csv
from replay.full_car.setup import load_setup
from replay.telemetry.read import read_telemetry
from learn.space import load_space
from learn.dataset import read_manifest
from learn.features import response_metrics

warnings.simplefilter("error")
path, log = sys.argv[1], sys.argv[2]
readers = {
    "setup sheet": load_setup,
    "vehicle sheet": load_car,
    "search space": load_space,
    "channel map": lambda p: read_telemetry(log, channel_map=p),
    "road CSV": read_road_csv,
    "telemetry file": read_telemetry,
    "CRG road": read_crg,
    "sweep manifest": read_manifest,
    "response file": response_metrics,
}
out = {}
for name, read in readers.items():
    try:
        read(path)
        out[name] = "accepted"
    except ValueError as err:
        out[name] = str(err)
print(json.dumps(out))
"""


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
@pytest.mark.parametrize(("special", "kind"), [("fifo", "a FIFO (named pipe)"), ("/dev/zero", "a character device")])
def test_every_reader_refuses_a_special_file_without_opening_it(tmp_path, special, kind):
    """A FIFO nobody writes blocks an open(); /dev/zero never ends: each reader refuses either at once."""
    if special == "fifo":
        path = tmp_path / "input.fifo"
        os.mkfifo(path)
    else:
        path = Path(special)
        if not path.exists():
            pytest.skip("no /dev/zero here")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-c", SPECIAL_FILE_READERS, str(path), str(_log(tmp_path))]
    done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=60)
    assert done.returncode == 0, done.stderr
    verdicts = json.loads(done.stdout)
    for reader, message in verdicts.items():
        assert message.startswith(f"{path}: ") and f"to be a regular file, got {kind}" in message, (reader, message)


@pytest.mark.parametrize(
    "text",
    ["[" * 5000 + "]" * 5000, '{"metrics": ' + "7" * 5000 + "}", '{"metrics": {"a": 1', "\ufeff[]", "\x00\xff"],
    ids=["nested 5000 deep", "5000 digits", "cut short", "a byte-order mark", "not text"],
)
@pytest.mark.parametrize(
    ("read", "error"), [(read_manifest, DatasetError), (response_metrics, FeatureError)], ids=["manifest", "response"]
)
def test_every_json_reader_refuses_what_the_parser_cannot_hold(tmp_path, text, read, error):
    """A sweep's manifest and a response file: whatever the JSON parser raises is one error naming the file."""
    path = tmp_path / "input.json"
    path.write_text(text, encoding="utf-8", errors="surrogateescape")
    with pytest.raises(error) as caught:
        read(path)
    assert str(caught.value).startswith(f"{path}: ") and "\n" not in str(caught.value)


def test_a_name_too_long_for_the_file_system_is_refused_as_missing(tmp_path):
    """A space naming a baseline sheet of 10,000 characters: refused in one line that quotes only its start."""
    space = tmp_path / "space.toml"
    space.write_text(DEFAULT_SPACE.read_text().replace('baseline = "baseline"', f'baseline = "{"x" * 10_000}"'))
    with pytest.raises(SpaceError, match="baseline: no setup sheet") as caught:
        load_space(space)
    assert len(str(caught.value)) < 600


def _sparse(path: Path, size: int) -> Path:
    with path.open("wb") as f:
        f.truncate(size)
    return path


@pytest.mark.parametrize(
    ("read", "error", "limit"),
    [
        (load_setup, SetupError, MAX_SHEET_BYTES),
        (load_car, CarError, MAX_SHEET_BYTES),
        (load_space, SpaceError, MAX_SHEET_BYTES),
        (read_road_csv, DriveError, MAX_DATA_BYTES),
        (read_telemetry, TelemetryError, MAX_DATA_BYTES),
        (read_crg, CrgError, MAX_DATA_BYTES),
    ],
    ids=["setup sheet", "vehicle sheet", "search space", "road CSV", "telemetry file", "CRG road"],
)
def test_a_file_beyond_its_size_limit_is_refused_before_it_is_read(tmp_path, read, error, limit):
    path = _sparse(tmp_path / "huge.dat", limit + 1)
    refused(read, path, error, f"of at most {limit:,} bytes, got {limit + 1:,} bytes")


def test_a_channel_map_beyond_its_size_limit_is_refused(tmp_path):
    path = _sparse(tmp_path / "huge.toml", MAX_SHEET_BYTES + 1)
    log = _log(tmp_path)
    refused(lambda p: read_telemetry(log, channel_map=p), path, TelemetryError, f"at most {MAX_SHEET_BYTES:,} bytes")


# -- CSV headers ---------------------------------------------------------------------------------------


def _timed(read, path: Path, error: type[Exception], *phrases: str, within_s: float = 10.0) -> str:
    start = time.perf_counter()
    message = refused(read, path, error, *phrases)
    assert time.perf_counter() - start < within_s, f"took {time.perf_counter() - start:.1f} s: {message[:200]}"
    return message


@pytest.mark.parametrize("repeat", [False, True], ids=["distinct", "repeated"])
def test_a_road_header_of_100k_names_is_checked_in_linear_time(tmp_path, repeat):
    names = [f"c{k % 50_000 if repeat else k}" for k in range(100_000)]
    path = tmp_path / "wide.csv"
    path.write_text(",".join([*ROAD_HEADER.split(","), *names]) + "\n" + ",".join(["0"] * (5 + len(names))) + "\n")
    message = _timed(read_road_csv, path, DriveError, "appear more than once" if repeat else "unknown column(s)")
    assert len(message) < 1000


def test_a_road_header_after_a_million_blank_lines_is_refused_at_the_limit(tmp_path):
    path = tmp_path / "late.csv"
    path.write_text("\n" * 1_000_000 + ROAD_HEADER + "\n0,0,0,0,0\n0.1,0,0,0,0\n")
    _timed(read_road_csv, path, DriveError, f"expected a header row within the first {MAX_HEADER_LINE:,} lines")


def test_blank_lines_around_a_road_header_are_skipped_and_line_numbers_kept(tmp_path):
    path = tmp_path / "blanks.csv"
    path.write_text("\n" * 3 + ROAD_HEADER + "\n0,0,0,0,0\n" + "\n" * 100_000 + "0.1,0,0,0,x\n")
    refused(read_road_csv, path, DriveError, "line 100006, column road_rr_m: expected a number")
    path.write_text("\n" * 3 + ROAD_HEADER + "\n0,0,0,0,0\n" + "\n" * 100_000 + "0.1,0,0,0,0.001\n")
    drive = read_road_csv(path)
    assert drive.time_s.tolist() == [0.0, 0.1] and drive.road_m[-1, 3] == 0.001


@pytest.mark.parametrize("suffix", [".csv", ".txt"])
def test_a_telemetry_csv_header_after_the_limit_is_refused(tmp_path, suffix):
    """A header the first bytes do not show: a .csv is read as a MoTeC export, anything else as unknown."""
    log = write_fs_csv(tmp_path / "fs.csv")
    path = tmp_path / f"late{suffix}"
    path.write_bytes(b"\n" * 1_000_000 + log.read_bytes())
    phrase = f"within the first {MAX_HEADER_LINE:,} lines" if suffix == ".csv" else "unknown telemetry format"
    _timed(lambda p: read_telemetry(p, channel_map=fs_map()), path, TelemetryError, phrase)


def test_a_plain_csv_of_100k_columns_is_read_in_linear_time(tmp_path):
    log = write_fs_csv(tmp_path / "fs.csv")
    header, *rows = log.read_text().splitlines()
    extra = [f"x{k}" for k in range(100_000)]
    path = tmp_path / "wide.csv"
    zeros = ",0" * len(extra)
    path.write_text("\n".join([header + "," + ",".join(extra), *(row + zeros for row in rows[:50])]) + "\n")
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # no speed channel: one line in the program's voice
        try:
            read_telemetry(path, channel_map=fs_map())
        except TelemetryError as err:
            assert "\n" not in str(err)
    assert time.perf_counter() - start < 10.0


# -- log formats ---------------------------------------------------------------------------------------


def test_an_ld_decimal_places_field_beyond_a_float_is_refused(tmp_path):
    for dec in (-32768, -400, 400):
        channels = motec_channels(duration_s=4.0)
        unit, rate, values, _, shift, mul, scale, _ = channels["Susp Pos FL"]
        channels["Susp Pos FL"] = (unit, rate, values, "<f4", shift, mul, scale, dec)
        path = write_ld(tmp_path / f"dec{dec}.ld", channels)
        if dec > 0:  # 10**-400 is 0: a flat channel, read as such
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                assert np.all(read_telemetry(path).travel_m[:, 0] == 0)
        else:
            refused(read_telemetry, path, TelemetryError, "Susp Pos FL", f"decimal places {dec}", "beyond a float")


@pytest.mark.parametrize("samples", [2, 3, 5, 15, 16])
def test_a_short_fast_ld_channel_is_resampled(tmp_path, samples):
    """Faster than the grid, so low-passed before the spline; too short for the filter's usual padding. Two
    samples at 2 kHz span less than one 1 ms step of the grid: the log is refused as shorter than two steps."""
    speed = ("km/h", 2000, np.full(samples, 36.0), "<f4", 0, 1, 1, 0)
    path = write_ld(tmp_path / "short.ld", motec_channels(duration_s=4.0, **{"Ground Speed": speed}))
    if samples == 2:
        refused(read_telemetry, path, TelemetryError, "time_s: expected at least 2 samples, got 1")
        return
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lap = read_telemetry(path)
    assert all(issubclass(w.category, UserWarning) for w in caught), [str(w.message) for w in caught]
    assert np.allclose(lap.speed_mps, 10.0) and lap.time_s.size >= 2


def test_a_one_sample_ld_channel_is_refused(tmp_path):
    channels = motec_channels(duration_s=4.0, **{"Ground Speed": ("km/h", 10, np.full(1, 36.0), "<f4", 0, 1, 1, 0)})
    refused(read_telemetry, write_ld(tmp_path / "one.ld", channels), TelemetryError, "Ground Speed", "at least 2")


def test_an_ibt_without_tick_rate_or_session_time_is_refused(tmp_path):
    columns = iracing_columns(n=240)
    del columns["SessionTime"]
    path = write_ibt(tmp_path / "untimed.ibt", columns, tick_hz=0)
    refused(read_telemetry, path, TelemetryError, "tick rate: expected a positive rate", "got 0")


def test_ibt_session_times_beyond_a_clock_are_refused(tmp_path):
    columns = iracing_columns(n=240)
    columns["SessionTime"] = ("s", np.r_[-1e308, np.linspace(0, 4, 238), 1e308])
    refused(read_telemetry, write_ibt(tmp_path / "far.ibt", columns), TelemetryError, "SessionTime: expected times")


# -- channel maps: conversion --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("entry", "column", "phrases"),
    [
        ({"ax_mps2": {"channels": "AccX", "scale": 1e300}}, None, ("ax_mps2 (AccX)", "scale 1e+300")),
        ({"ax_mps2": {"channels": "AccX", "offset": 1e308, "scale": 10}}, None, ("ax_mps2 (AccX)",)),
        ({}, ("AccY", "1e308"), ("ay_mps2 (AccY)", "1e+308 as logged")),
        ({}, ("Pot_FL_mm", "-1e308"), ("travel_fl_m (Pot_FL_mm)",)),
        ({"time_s": {"channels": "Time_s", "unit": "ms", "scale": 1e306}}, None, ("time_s (Time_s)",)),
    ],
    ids=["scale x value", "offset", "a value of 1e308", "a travel of -1e308", "a time scale"],
)
def test_an_si_conversion_beyond_a_float_is_one_line_without_warnings(tmp_path, entry, column, phrases):
    path = write_fs_csv(tmp_path / "fs.csv")
    if column is not None:  # every other sample set to the value, so that it is no single-sample spike
        name, value = column
        header, *rows = path.read_text().splitlines()
        k = header.split(",").index(name)
        cells = [row.split(",") for row in rows]
        for cell in cells[::2]:
            cell[k] = value
        path.write_text("\n".join([header, *(",".join(c) for c in cells)]) + "\n")
    refused(lambda p: read_telemetry(p, channel_map=fs_map(**entry)), path, TelemetryError, *phrases)


@pytest.mark.parametrize("offset", [0.0, 5.0], ids=["tiny", "tiny plus an offset"])
def test_a_scale_that_flattens_a_travel_is_refused(tmp_path, offset):
    path = write_fs_csv(tmp_path / "fs.csv")
    travel = {"channels": "Pot_FL_mm", "unit": "mm", "zero": 30.0, "scale": 1e-30, "offset": offset}
    message = refused(
        lambda p: read_telemetry(p, channel_map=fs_map(travel_fl_m=travel)),
        path,
        TelemetryError,
        "travel_fl_m (Pot_FL_mm)",
        "scale 1e-30 leaves the travel a spread of",
    )
    assert "expected at least 1 um" in message


def test_a_travel_the_log_holds_flat_is_read_as_flat(tmp_path):
    """The synthetic .ld's FR, RL and RR pots read 0 throughout: a flat channel, whatever the scale."""
    cmap = {"travel_fr_m": {"channels": "Susp Pos FR", "unit": "mm", "scale": 1e-3}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        lap = read_telemetry(_log(tmp_path), channel_map=cmap)
    assert np.all(lap.travel_m[:, 1] == 0)


# -- OpenCRG: the header against itself ----------------------------------------------------------------


U_LINE = b"U:reference line u,m,100.000,0.050"


@pytest.mark.parametrize(
    ("u_line", "key"),
    [
        (b"U:reference line u,m,101.000,0.050", "reference_line_start_u = 100 m contradicts the U: line"),
        (b"U:reference line u,m,100.000,0.060", "reference_line_increment = 0.05 m contradicts the U: line"),
        (b"U:reference line u,m,100.000,0_05", "expected numbers in 'U:"),
    ],
    ids=["start", "increment", "not a plain decimal"],
)
def test_a_crg_header_contradicting_its_u_line_is_refused(tmp_path, u_line, key):
    refused(read_crg, changed_crg(tmp_path, lambda b: b.replace(U_LINE, u_line)), CrgError, key)


def test_a_u_line_rounded_to_the_millimetre_agrees(tmp_path):
    surface = read_crg(changed_crg(tmp_path, lambda b: b.replace(U_LINE, b"U:reference line u,m,100.0004,0.0504")))
    assert surface.u_m[1] - surface.u_m[0] == pytest.approx(0.05)  # $ROAD_CRG's increment, the more precise


def _placed(data: bytes, last_v: str) -> bytes:
    for k in range(1, 10):
        v = f"{-0.4 + 0.1 * (k - 1):.1f}" if k < 9 else last_v
        data = data.replace(f"D:long section {k},m".encode(), f"D:long section at v = {v},m".encode())
    return data


def test_long_sections_placed_against_the_header(tmp_path):
    surface = read_crg(changed_crg(tmp_path, lambda b: _placed(b, "0.4")))
    assert surface.v_m[0] == pytest.approx(-0.4) and surface.v_m[-1] == pytest.approx(0.4)
    refused(
        read_crg,
        changed_crg(tmp_path, lambda b: _placed(b, "0.5")),
        CrgError,
        "long_section_v_left = 0.4 m contradicts the long sections",
        "left one is at v = 0.5 m",
    )


def test_the_limits_are_stated_in_docs_inputs():
    """docs/inputs.md names each limit of the readers with its value, as the code has it."""
    from replay import input_files
    from replay.road import crg
    from replay.telemetry import log_formats
    from replay.telemetry import read as telemetry

    text = (ROOT / "docs" / "inputs.md").read_text()
    stated = {
        "MAX_SHEET_BYTES": f"{input_files.MAX_SHEET_BYTES:,} bytes",
        "MAX_DATA_BYTES": f"{input_files.MAX_DATA_BYTES:,} bytes",
        "MAX_TOML_DEPTH": f"{input_files.MAX_TOML_DEPTH} deep",
        "MAX_HEADER_LINE": f"{input_files.MAX_HEADER_LINE:,}",
        "MAX_LOG_VALUE": f"+-{log_formats.MAX_LOG_VALUE:.0e}".replace("e+", "e"),
        "MIN_TRAVEL_SPREAD_M": f"{telemetry.MIN_TRAVEL_SPREAD_M * 1e6:g} um",
        "HEADER_TOLERANCE_M": f"{crg.HEADER_TOLERANCE_M * 1e3:g} mm",
    }
    for name, value in stated.items():
        assert f"`{name}`" in text and value in text, (name, value)
