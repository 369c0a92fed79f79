"""Every registered vehicle has the same parts, in the same places, so that a new one can be built by copying
the pattern and the generic code (runner, sweeps, training, reports) never has to ask which vehicle it has.

The registry is :data:`learn.models.MODELS`; a vehicle's package is the one that defines its rig.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from learn.models import MODELS, VehicleModel
from replay.engine.rig import PostRig
from replay.engine.runner import SteppedRig
from replay.engine.templates import mjcf_path

PARTS = ("car", "setup", "forces", "kernel", "rig")
"""The modules every vehicle's package has: its fixed data, its setup sheet type, its reference forces, its compiled
kernel and block, its rig."""
RIG_DECLARATIONS = ("XML", "CAR_JOINTS", "POST_JOINTS", "SANE_LIMITS", "SANE_UNITS", "LAYOUT", "KIND")
RIG_METHODS = ("spec", "car_forces", "block", "compiled_callback", "response")


def package_of(model: VehicleModel) -> str:
    return inspect.getmodule(model.rig).__name__.rpartition(".")[0]


VEHICLES = {name: package_of(model) for name, model in MODELS.items()}


def test_the_registry_holds_the_two_vehicles_of_the_paper():
    assert set(VEHICLES.values()) == {"replay.full_car", "replay.quarter_car"}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_each_vehicle_package_has_every_part(name):
    package = importlib.import_module(VEHICLES[name])
    folder = Path(package.__file__).parent
    for part in PARTS:
        assert (folder / f"{part}.py").is_file(), f"{VEHICLES[name]} has no {part}.py"
    assert "May import:" in package.__doc__, f"{VEHICLES[name]}: its docstring does not say what it may import"


@pytest.mark.parametrize("name", sorted(MODELS))
def test_each_vehicle_has_a_setups_folder_whose_sheets_its_model_reads(name):
    folder = Path(importlib.import_module(VEHICLES[name]).__file__).parent / "setups"
    sheets = sorted(folder.glob("*.toml"))
    assert sheets, f"{folder}: no setup sheet"
    for sheet in sheets:
        setup = MODELS[name].load_sheet(sheet)
        assert setup.name, sheet


@pytest.mark.parametrize("name", sorted(MODELS))
def test_each_vehicle_has_its_mjcf_folder_with_a_scene_that_includes_its_model(name):
    vehicle = VEHICLES[name].rpartition(".")[2]
    scene = mjcf_path(f"{vehicle}/scene.xml")
    assert MODELS[name].rig.XML == scene, f"{name}'s rig is built from {MODELS[name].rig.XML}, not {scene}"
    included = [element.get("file") for element in ET.parse(scene).iter("include")]
    assert included, f"{scene} includes no model"
    for file in included:
        assert (scene.parent / file).is_file() and file != "scene.xml", f"{scene}: includes {file}"


def baseline_of(name: str):
    folder = Path(importlib.import_module(VEHICLES[name]).__file__).parent / "setups"
    return MODELS[name].load_sheet(sorted(folder.glob("*.toml"))[0])


@pytest.mark.parametrize("name", sorted(MODELS))
def test_each_vehicle_rig_declares_and_implements_what_the_machinery_needs(name):
    rig_class = MODELS[name].rig
    assert issubclass(rig_class, PostRig)
    for declaration in RIG_DECLARATIONS:
        assert hasattr(rig_class, declaration), f"{rig_class.__name__} does not declare {declaration}"
    for method in RIG_METHODS:
        own = getattr(rig_class, method) is not getattr(PostRig, method, None)
        assert own, f"{rig_class.__name__} does not define its own {method}"
    rig = rig_class([baseline_of(name)])
    needed = {*SteppedRig.__annotations__, *(n for n in vars(SteppedRig) if not n.startswith("_"))}
    for member in needed:
        assert hasattr(rig, member), f"{rig_class.__name__} lacks {member}, which the runner uses"


def test_each_vehicle_has_its_own_callback_kind():
    kinds = [model.rig.KIND for model in MODELS.values()]
    assert len(set(kinds)) == len(kinds), kinds


@pytest.mark.parametrize("name", sorted(MODELS))
def test_each_vehicle_model_fills_every_field_the_generic_code_reads(name):
    model = MODELS[name]
    optional = {"road_gains", "platform"}
    for field in dataclasses.fields(model):
        if field.name not in optional:
            value = getattr(model, field.name)
            assert value is not None and value != (), f"{name}: {field.name} is empty"
    curves = model.setup_curves(baseline_of(name))
    assert curves and all(grid.shape == values.shape for grid, values in curves.values()), name
