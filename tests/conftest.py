"""Shared fixtures: the baseline setup, simple drives, and the path to the example data in examples/."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from replay.full_car.rig import PRODUCTION_STEP_S
from replay.full_car.setup import load_setup, setup_from_dict
from replay.road.drive import Drive
from replay.sheets.tables import Table

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
"""The real logs and road of the repository's examples/ folder (their sources and licences in its README)."""


@pytest.fixture(autouse=True)
def _quiet_home(tmp_path_factory, monkeypatch):
    """rerun and ray write into the home folder: keep them in a temporary one."""
    home = tmp_path_factory.getbasetemp() / "home"
    home.mkdir(exist_ok=True)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("XDG_CONFIG_HOME", str(home / ".config"))


@pytest.fixture(scope="session")
def baseline():
    return load_setup()


@pytest.fixture
def examples() -> Path:
    """The examples/ folder: a real MoTeC log, a real iRacing log and a measured OpenCRG road, in the repository."""
    return EXAMPLES


def constant_drive(
    duration_s: float, *, dt_s: float = PRODUCTION_STEP_S, ax_mps2=0.0, ay_mps2=0.0, speed_mps=0.0, road_m=None
):
    """A drive on flat posts (or ``road_m`` (n, 4)) with constant body loads, starting at t = 0."""
    time_s = np.arange(int(round(duration_s / dt_s)) + 1) * dt_s
    n = time_s.size
    return Drive(
        "test",
        time_s,
        np.zeros((n, 4)) if road_m is None else road_m,
        np.full(n, float(ax_mps2)),
        np.full(n, float(ay_mps2)),
        np.full(n, float(speed_mps)),
    )


def at_ride_heights(setup, front_m: float, rear_m: float):
    """``setup`` at static ride heights (front, rear), read back as a sheet that gives them (the COG follows)."""
    sheet = setup.to_dict()
    sheet.pop("cog_height_m", None)
    sheet["front"]["static_ride_height_m"], sheet["rear"]["static_ride_height_m"] = front_m, rear_m
    return setup_from_dict(sheet, source=f"{setup.name} at {front_m * 1e3:g} / {rear_m * 1e3:g} mm")


def with_axles(setup, **changes):
    """The setup with the same change applied to both axles (AxleSetup field -> value or Table points)."""
    axles = {}
    for name in ("front", "rear"):
        axle = getattr(setup, name)
        fields = {k: Table.from_points(f"{name}.{k}", v) if isinstance(v, list) else v for k, v in changes.items()}
        axles[name] = dataclasses.replace(axle, **fields)
    return dataclasses.replace(setup, **axles)
