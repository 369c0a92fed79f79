"""The OpenCRG reader: the real belgian_block.crg, small files written here with known fields, and bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from replay.road.crg import CrgError, read_crg

# The synthetic field: u 100..102 m by 0.05 (41 records), v -0.4..0.4 m by 0.1 (9 long sections),
# z = 1.5 + 0.01 u + 0.002 v plus four bumps of +-H whose sum and u, v moments vanish, so the
# least-squares plane of z is exactly the known plane and detrending leaves exactly the bumps.
U0, DU, NU = 100.0, 0.05, 41
V_RIGHT, DV, NV = -0.4, 0.1, 9
H = 0.02
BUMPS = {(10, 6): H, (10, 8): -H, (30, 6): -H, (30, 8): H}  # (u index, v index) -> m
NAN_CELLS = [(5, 3), (6, 3), (0, 5), (1, 5), (40, 7)] + [(i, 0) for i in range(NU)]  # v = -0.4 has no data


def plane_m(u, v):
    return 1.5 + 0.01 * u + 0.002 * v


def known_field():
    u = U0 + DU * np.arange(NU)
    v = V_RIGHT + DV * np.arange(NV)
    z = plane_m(u[:, None], v[None, :])
    bumps = np.zeros_like(z)
    for cell, height in BUMPS.items():
        bumps[cell] = height
    z = z + bumps
    for cell in NAN_CELLS:
        z[cell] = np.nan
    return u, v, z, bumps


def header(kind, n_sections, *, road=None, u_line=True, order=None):
    road = {
        "reference_line_start_u": f"{U0:g}",
        "reference_line_end_u": f"{U0 + DU * (NU - 1):g}",
        "reference_line_increment": f"{DU:g}",
        "long_section_v_right": f"{V_RIGHT:g}",
        "long_section_v_left": f"{V_RIGHT + DV * (n_sections - 1):g}",
        "long_section_v_increment": f"{DV:g}",
        **(road or {}),
    }
    lines = ["$CT", "written by tests/test_crg.py", "$", "$ROAD_CRG"]
    lines += [f"{key} = {value}  ! inline comment" for key, value in road.items() if value is not None]
    lines += ["$", "$KD_DEFINITION", f"#:{kind}"]
    if u_line:
        lines.append(f"U:reference line u,m,{U0:.3f},{DU:.3f}")
    lines.append("D:reference line phi,rad")
    lines += [f"D:long section {k},m" for k in (order or range(1, n_sections + 1))]
    lines += ["$", "$" * 72]
    return ("\n".join(lines) + "\n").encode("latin-1")


def records(z, order=None):
    """One record per u: phi (0.1 rad, NaN first) then the long sections in ``order`` (numbers from 1)."""
    phi = np.full((z.shape[0], 1), 0.1)
    phi[0] = np.nan
    columns = [k - 1 for k in order] if order else list(range(z.shape[1]))
    return np.hstack([phi, z[:, columns]])


def write_binary(path, z, kind="KRBI", *, road=None, order=None, padding=None):
    dtype = {"KRBI": ">f4", "KDBI": ">f8"}[kind]
    data = records(z, order).astype(dtype).tobytes()
    if padding is None:  # NaN to whole 80-byte blocks, as OpenCRG writes it
        padding = np.full((-len(data) % 80) // np.dtype(dtype).itemsize, np.nan)
    path.write_bytes(header(kind, z.shape[1], road=road, order=order) + data + np.asarray(padding, dtype).tobytes())
    return path


def changed_crg(tmp_path: Path, change, name: str = "road.crg") -> Path:
    """A binary CRG of :func:`known_field` with ``change`` (bytes -> bytes) made to it, at ``tmp_path / name``."""
    _, _, z, _ = known_field()
    good = write_binary(tmp_path / "good.crg", z).read_bytes()
    bad = change(good)
    assert bad != good, "the test's change did not apply"
    path = tmp_path / name
    path.write_bytes(bad)
    return path


def write_text(path, z, kind="LRFI", *, order=None):
    chars, spec = {"LRFI": (10, "{:10.7f}"), "LDFI": (20, "{:20.12e}")}[kind]
    per_line = 80 // chars
    lines = []
    for record in records(z, order):
        fields = ["*missing*".rjust(chars) if np.isnan(x) else spec.format(x) for x in record]
        lines += ["".join(fields[k : k + per_line]) for k in range(0, len(fields), per_line)]
    path.write_bytes(header(kind, z.shape[1], order=order) + ("\n".join(lines) + "\n").encode("latin-1"))
    return path


# ---------------------------------------------------------------- the real file


def test_belgian_block(examples):
    surface = read_crg(examples / "belgian_block.crg")
    assert surface.elevation_m.shape == (1001, 341)
    assert surface.u_m[0] == pytest.approx(730.0) and surface.u_m[-1] == pytest.approx(740.0)
    assert surface.v_m[0] == pytest.approx(-1.7) and surface.v_m[-1] == pytest.approx(1.7)
    assert np.all(np.diff(surface.v_m) > 0)
    assert 0.05 < surface.nan_fraction < 0.08
    finite = np.isfinite(surface.elevation_m)
    assert 2.0 < surface.elevation_m[finite].min() < surface.elevation_m[finite].max() < 2.2
    assert np.isnan(surface.heading_rad[0]) and surface.heading_rad[1] == pytest.approx(2.6528, abs=1e-3)

    flat = surface.detrended()
    residual = flat.elevation_m[finite]
    assert np.isnan(flat.elevation_m[~finite]).all()
    assert abs(residual.mean()) < 1e-9
    assert 0.020 < np.sqrt(np.mean(residual**2)) < 0.030

    centre = flat.long_section_m(0.0)
    assert centre.shape == (1001,) and np.isfinite(centre).all()
    assert 0.015 < np.sqrt(np.mean(centre**2)) < 0.035

    time_s, height_m = flat.profile(0.0, speed_mps=10.0, dt_s=1e-3)
    assert time_s[0] == 0.0 and time_s[-1] == pytest.approx(1.0) and time_s.size == 1001
    np.testing.assert_allclose(height_m, centre, rtol=0, atol=1e-12)  # 10 m/s * 1 ms = 1 cm = the u step

    # The right edge (v = -1.70 .. -1.62 m, long sections 1-9) has no data at all.
    with pytest.raises(CrgError, match=r"v = -1\.7 m.*nearest long section with data is at v = -1\.61 m"):
        surface.long_section_m(-1.7)


def test_belgian_block_truncated(examples, tmp_path):
    blob = (examples / "belgian_block.crg").read_bytes()
    cut = tmp_path / "belgian_block.crg"
    cut.write_bytes(blob[: 9880 + 123456])
    with pytest.raises(CrgError) as error:
        read_crg(cut)
    message = str(error.value)
    assert message.startswith("belgian_block.crg: data: ")
    assert "expected 1001 records of 342 float32 values (1369368 bytes)" in message
    assert "got 123456 bytes" in message and "\n" not in message


# ---------------------------------------------------------------- files written here


@pytest.mark.parametrize(
    ("kind", "atol"),
    [("KRBI", 2e-7), ("KDBI", 1e-12), ("LRFI", 6e-8), ("LDFI", 1e-11)],
)
def test_known_field_round_trip(tmp_path, kind, atol):
    u, v, z, bumps = known_field()
    order = list(range(NV, 0, -1)) if kind in ("KDBI", "LDFI") else None  # D: lines in reverse: sorted on read
    path = tmp_path / f"known_{kind}.crg"
    (write_binary if kind.startswith("K") else write_text)(path, z, kind, order=order)
    surface = read_crg(path)

    np.testing.assert_allclose(surface.u_m, u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(surface.v_m, v, rtol=0, atol=1e-12)
    # long section 1 is the rightmost, v = long_section_v_right < 0; v grows to the left
    assert surface.v_m[0] == pytest.approx(-0.4) and surface.v_m[-1] == pytest.approx(0.4)
    np.testing.assert_array_equal(np.isnan(surface.elevation_m), np.isnan(z))
    np.testing.assert_allclose(surface.elevation_m, z, rtol=0, atol=atol, equal_nan=True)
    if kind == "KRBI":  # float32 is read back bit-exactly
        np.testing.assert_array_equal(surface.elevation_m, z.astype(">f4").astype(float))
    np.testing.assert_allclose(surface.heading_rad[1:], 0.1, atol=atol)
    assert surface.nan_fraction == pytest.approx(len(NAN_CELLS) / (NU * NV))

    # the plane removed leaves the bumps (NaN stay NaN)
    flat = surface.detrended().elevation_m
    np.testing.assert_allclose(flat, np.where(np.isnan(z), np.nan, bumps), rtol=0, atol=5 * atol, equal_nan=True)


def test_long_section_fills_nan_along_u(tmp_path):
    u, v, z, _ = known_field()
    surface = read_crg(write_binary(tmp_path / "known.crg", z, "KDBI"))

    # v = -0.1: cells 5 and 6 are NaN, filled linearly between u[4] and u[7]: on a plane, the plane itself
    np.testing.assert_allclose(surface.long_section_m(-0.1), plane_m(u, -0.1), rtol=0, atol=1e-12)
    # between two long sections: linear in v
    for where in (-0.05, -0.07, -0.02):  # between v = -0.1 (NaN filled) and v = 0
        np.testing.assert_allclose(surface.long_section_m(where), plane_m(u, where), rtol=0, atol=1e-12)
    # v = 0.1: the first two cells are NaN, held at the third; v = 0.3: the last one held at the one before
    line = surface.long_section_m(0.1)
    np.testing.assert_allclose(line[:3], plane_m(u[2], 0.1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(line[2:], plane_m(u[2:], 0.1), rtol=0, atol=1e-12)
    line = surface.long_section_m(0.3)
    np.testing.assert_allclose(line[-2:], plane_m(u[39], 0.3), rtol=0, atol=1e-12)
    # a bump on v = 0.2 at u[10]
    assert surface.long_section_m(0.2)[10] == pytest.approx(plane_m(u[10], 0.2) + H, abs=1e-12)

    # v = -0.4 has no data: at it, and between it and -0.3, an error names the nearest v with data
    for where in (-0.4, -0.35):
        with pytest.raises(
            CrgError, match=r"known\.crg: long section at v = -0\.(4|35) m.*with data is at v = -0\.3 m"
        ):
            surface.long_section_m(where)
    with pytest.raises(CrgError, match=r"expected v in \[-0\.4, 0\.4\] m, got 0\.5 m"):
        surface.long_section_m(0.5)


def test_profile(tmp_path):
    u, _, z, _ = known_field()
    surface = read_crg(write_binary(tmp_path / "known.crg", z, "KDBI"))
    time_s, height_m = surface.profile(0.0, speed_mps=2.0, dt_s=0.01)
    assert time_s.size == 101 and time_s[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(height_m, plane_m(U0 + 2.0 * time_s, 0.0), rtol=0, atol=1e-12)

    time_s, height_m = surface.profile(0.2, speed_mps=2.0, dt_s=0.0125)  # u = 100 + 2 t: the bump at u[10] = 100.5
    k = int(np.flatnonzero(np.isclose(time_s, 0.25))[0])
    assert height_m[k] == pytest.approx(plane_m(100.5, 0.2) + H, abs=1e-12)
    assert height_m[k - 1] == pytest.approx(plane_m(100.475, 0.2) + H / 2, abs=1e-12)  # halfway up, linear in u

    time_s, _ = surface.profile(0.0, speed_mps=3.0, dt_s=0.25)  # 2 m at 3 m/s: 0.667 s, last sample at 0.5 s
    np.testing.assert_allclose(time_s, [0.0, 0.25, 0.5])

    for speed, dt in ((0.0, 0.01), (-1.0, 0.01), (float("nan"), 0.01), (2.0, 0.0), (2.0, -0.1)):
        with pytest.raises(ValueError, match=r"expected (speed_mps|dt_s) > 0"):
            surface.profile(0.0, speed_mps=speed, dt_s=dt)


def test_minimal_header_defaults(tmp_path):
    """Only the two increments: u from 0, the long sections centred on v = 0; records counted from the data."""
    _, _, z, _ = known_field()
    road = dict.fromkeys(
        ["reference_line_start_u", "reference_line_end_u", "long_section_v_right", "long_section_v_left"]
    )
    path = tmp_path / "minimal.crg"
    data = records(z).astype(">f4").tobytes()
    path.write_bytes(
        header("KRBI", NV, road=road, u_line=False).replace(b"$ROAD_CRG", b"$road_crg")
        + data
        + np.full(10, np.nan, ">f4").tobytes()
    )
    surface = read_crg(path)
    np.testing.assert_allclose(surface.u_m, DU * np.arange(NU), atol=1e-12)
    np.testing.assert_allclose(surface.v_m, V_RIGHT + DV * np.arange(NV), atol=1e-12)


# ---------------------------------------------------------------- bad files


def test_truncated_synthetic(tmp_path):
    _, _, z, _ = known_field()
    path = write_binary(tmp_path / "short.crg", z[:30], padding=[])  # the header still says 41 records
    with pytest.raises(
        CrgError,
        match=r"^short\.crg: data: expected 41 records of 10 float32 values \(1640 bytes\) after the header, "
        r"got 1200 bytes: truncated file\?$",
    ):
        read_crg(path)

    text = write_text(tmp_path / "short.txt.crg", z[:30], "LRFI")
    with pytest.raises(
        CrgError, match=r"short\.txt\.crg: data: expected 41 records of 10 values, 2 lines .* got 60 lines"
    ):
        read_crg(text)


def test_padding_must_be_nan(tmp_path):
    _, _, z, _ = known_field()
    path = write_binary(tmp_path / "pad.crg", z, padding=[np.nan, 1.0, np.nan])
    with pytest.raises(
        CrgError, match=r"pad\.crg: data: expected 41 records .* NaN padding .* got 3 more values, 1 of them not NaN"
    ):
        read_crg(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda b: b.replace(b"$" * 72 + b"\n", b""), r"header: expected a line of '\$\$\$\$' ending the header, got "),
        (
            lambda b: b.replace(b"#:KRBI", b"#:KRBX"),
            r"expected a data format #:KRBI, #:KDBI, #:LRFI, #:LDFI, got #:KRBX",
        ),
        (lambda b: b.replace(b"#:KRBI\n", b""), r"expected a data format line .* got none"),
        (
            lambda b: b.replace(b"$ROAD_CRG", b"$ROAD_CRG_OPTS"),
            r"expected blocks \$ROAD_CRG and \$KD_DEFINITION, got \$CT, \$ROAD_CRG_OPTS, \$KD_DEFINITION",
        ),
        (
            lambda b: b.replace(b"long_section_v_increment", b"long_section_v_inc"),
            r"\$ROAD_CRG: expected key long_section_v_increment, got keys",
        ),
        (
            lambda b: b.replace(b"long_section_v_left = 0.4 ", b"long_section_v_left = 0.5 "),
            r"expected long_section_v_left = 0\.4 m .* got 0\.5 m",
        ),
        (
            lambda b: b.replace(b"reference_line_end_u = 102 ", b"reference_line_end_u = 102.01 "),
            r"expected reference_line_end_u = start \+ k \* increment",
        ),
        (
            lambda b: b.replace(b"long section 3,m", b"long section 3,mm"),
            r"expected unit m for 'long section 3', got 'mm'",
        ),
        (lambda b: b.replace(b"long section 3,m", b"long section 12,m"), r"expected long sections numbered 1\.\.9"),
        (
            lambda b: b.replace(b"D:reference line phi", b"D:reference line slope"),
            r"expected no 'reference line slope' channel",
        ),
        (
            lambda b: b.replace(b"reference_line_increment = 0.05 ", b"reference_line_increment = five "),
            r"expected a number for reference_line_increment, got 'five'",
        ),
    ],
)
def test_bad_headers(tmp_path, change, message):
    path = changed_crg(tmp_path, change, "bad.crg")
    with pytest.raises(CrgError, match="^bad\\.crg: .*" + message) as error:
        read_crg(path)
    assert "\n" not in str(error.value)


def test_missing_increment_without_u_channel(tmp_path):
    _, _, z, _ = known_field()
    path = tmp_path / "noinc.crg"
    road = {"reference_line_increment": None}
    path.write_bytes(header("KRBI", NV, road=road, u_line=False) + records(z).astype(">f4").tobytes())
    with pytest.raises(CrgError, match=r"^noinc\.crg: \$ROAD_CRG: expected key reference_line_increment"):
        read_crg(path)


def test_an_end_beyond_a_float_is_refused_not_an_overflow(tmp_path):
    _, _, z, _ = known_field()
    path = write_binary(tmp_path / "far.crg", z, road={"reference_line_end_u": "1e308"})
    with pytest.raises(CrgError, match=r"expected reference_line_end_u = start \+ k \* increment .* got 1e\+308 m"):
        read_crg(path)


def test_a_profile_longer_than_the_step_limit_is_refused(tmp_path):
    """At 1 mm/s the synthetic road's length takes more 1 ms steps than a limit of 1000: refused before allocation."""
    _, _, z, _ = known_field()
    surface = read_crg(write_binary(tmp_path / "slow.crg", z))
    with pytest.raises(CrgError, match=r"more than the limit of 1,000 \(raise it with --max-steps\)"):
        surface.profile(0.0, 1e-3, 1e-3, max_steps=1000)
