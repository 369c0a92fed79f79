"""The compiled callback against the plain-Python reference, and cars in a batch against cars alone."""

from __future__ import annotations

import ctypes
import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import with_axles

from replay.engine import blocks, callback, mujoco_access, mujoco_structs
from replay.engine.runner import rollout_rigs
from replay.full_car import kernel
from replay.full_car.car import Car
from replay.full_car.rig import PRODUCTION_STEP_S, Rig
from replay.full_car.setup import Aero, cog_height_at_ride_heights_m
from replay.quarter_car.rig import QuarterCarRig
from replay.quarter_car.setup import load_quarter_car_setup
from replay.road.drive import Drive


def other_setups(baseline):
    softer = with_axles(baseline, spring=[[-0.1, -9000.0], [0.0, 0.0], [0.1, 9000.0]])
    return [
        dataclasses.replace(softer, name="soft", cog_height_m=0.28),
        dataclasses.replace(baseline, name="more_aero", aero=Aero(cl_a_m2=2.5, front_share=0.45)),
        dataclasses.replace(with_axles(baseline, tyre_model="linear"), name="linear_tyres"),
        # a raked car low enough that the random states below strike its floor (the skid acts)
        dataclasses.replace(
            baseline,
            name="low_rake",
            static_ride_height_m=(0.004, 0.015),
            cog_height_m=cog_height_at_ride_heights_m(Car.default(), (0.004, 0.015)),
        ),
    ]


def random_drive(n_steps: int, seed: int = 0) -> Drive:
    rng = np.random.default_rng(seed)
    time_s = np.arange(n_steps) * PRODUCTION_STEP_S
    road = np.cumsum(rng.normal(0.0, 2e-4, (n_steps, 4)), axis=0)
    return Drive(
        "random",
        time_s,
        road,
        8.0 * np.sin(3.0 * time_s),
        20.0 * np.sin(2.0 * time_s + 0.5),
        50.0 + 10.0 * time_s,
    )


def passive_force(rig: Rig, fn, qpos, qvel, userdata):
    data = mujoco.MjData(rig.model)
    data.qpos[:], data.qvel[:], data.userdata[:] = qpos, qvel, userdata
    data.time = userdata[blocks.UD_STEP_TIME] + 3e-4
    with callback.installed(fn):
        mujoco.mj_forward(rig.model, data)
    return data.qfrc_passive.copy()


def assert_compiled_is_the_reference_at_random_states(rig: Rig, seed: int, *, speed_mps=None) -> None:
    """At 20 random states the compiled callback's forces are the plain-Python reference's to round-off, and
    forces did act; ``speed_mps`` (low, high): a uniform speed in the userdata (an aero map's dynamic pressure)."""
    rng = np.random.default_rng(seed)
    compiled, reference = rig.compiled_callback()[0], rig.python_callback()
    for _ in range(20):
        qpos = rng.normal(0.0, 0.02, rig.model.nq)  # travels into the stops, wheels off the posts
        qvel = rng.normal(0.0, 0.5, rig.model.nv)
        userdata = rng.normal(0.0, 10.0, rig.model.nuserdata)
        if speed_mps is not None:
            userdata[blocks.UD_SPEED] = rng.uniform(*speed_mps)
        fast = passive_force(rig, compiled, qpos, qvel, userdata)
        slow = passive_force(rig, reference, qpos, qvel, userdata)
        np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12 * np.abs(slow).max())  # round-off
        assert np.abs(fast).max() > 100.0  # forces did act


def test_compiled_forces_equal_the_python_reference_at_random_states(baseline):
    assert_compiled_is_the_reference_at_random_states(Rig([baseline, *other_setups(baseline)]), 1)


def test_compiled_replay_equals_the_python_reference(baseline):
    rig = Rig([baseline, *other_setups(baseline)])
    drive = random_drive(400)
    fast = rig.run(drive)
    slow = rig.run(drive, compiled=False)
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)


def test_a_car_in_a_batch_moves_as_it_does_alone(baseline):
    setups = [baseline, *other_setups(baseline)]
    drive = random_drive(3000, seed=2)
    batch = Rig(setups)
    together = batch.responses(drive, *batch.run(drive))
    for k, setup in enumerate(setups):
        alone_rig = Rig([setup])
        alone = alone_rig.responses(drive, *alone_rig.run(drive))[0]
        for name, values in alone.channels().items():
            scale = max(np.abs(values).max(), 1e-12)
            np.testing.assert_allclose(together[k].channels()[name], values, rtol=0, atol=1e-9 * scale, err_msg=name)
    # and the setups do differ: the batch is not three copies of one car
    assert np.abs(together[0].heave_m - together[1].heave_m).max() > 1e-4


@pytest.mark.parametrize("vehicle", [Rig, QuarterCarRig], ids=["indycar", "quarter_car"])
def test_compiled_callback_leaves_other_models_alone(vehicle):
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint type='slide' axis='0 0 1'/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    with_callback, without = mujoco.MjData(model), mujoco.MjData(model)
    with callback.installed(vehicle.compiled_callback()[0]):
        mujoco.mj_step(model, with_callback, 100)
    mujoco.mj_step(model, without, 100)
    np.testing.assert_array_equal(with_callback.qpos, without.qpos)


@pytest.mark.parametrize(("vehicle", "other"), [(Rig, QuarterCarRig), (QuarterCarRig, Rig)], ids=["qc_cb", "car_cb"])
def test_a_vehicles_callback_leaves_the_other_vehicles_rig_alone(vehicle, other, baseline):
    """The header's kind is the guard: one vehicle's kernel never reads another vehicle's blocks."""
    rig = other([baseline if other is Rig else load_quarter_car_setup()])
    data = mujoco.MjData(rig.model)
    data.qpos[:] = 0.01  # away from design: the rig's own callback pushes back

    def passive(fn):
        with callback.installed(fn):
            mujoco.mj_forward(rig.model, data)
        return data.qfrc_passive.copy()

    without = passive(None)  # the model's own passive forces (the posts' gravity compensation)
    np.testing.assert_array_equal(passive(vehicle.compiled_callback()[0]), without)
    assert np.abs(passive(rig.compiled_callback()[0]) - without).max() > 1.0


def test_a_rollout_takes_rigs_of_one_vehicle(baseline):
    rigs = [Rig([baseline]), QuarterCarRig([load_quarter_car_setup()])]
    with pytest.raises(ValueError, match="one vehicle"):
        rollout_rigs(rigs, [np.zeros((3, 1))] * 2, [np.zeros(1)] * 2)


CACHE_PROBE = """
import mujoco
import numpy as np
from replay.engine import callback, mujoco_structs
from replay.full_car import heave_inerter
from replay.full_car.rig import Rig
from replay.quarter_car.rig import QuarterCarRig
from replay.full_car.setup import load_setup
from replay.quarter_car.setup import load_quarter_car_setup

print(heave_inerter.compiled_control()[1].cache_hits)
for rig in (Rig([load_setup()]), QuarterCarRig([load_quarter_car_setup()])):
    hits = rig.compiled_callback()[1].cache_hits
    forces = []
    for passive in (rig.compiled_callback()[0], rig.python_callback()):
        data = mujoco.MjData(rig.model)
        data.qpos[:] = 0.01
        data.userdata[:] = np.linspace(-500.0, 500.0, rig.model.nuserdata)
        with callback.installed(passive):
            mujoco.mj_forward(rig.model, data)
        forces.append(data.qfrc_passive.copy())
    print(hits, np.allclose(forces[0], forces[1], rtol=1e-12, atol=1e-9))
"""


def test_each_vehicles_callback_comes_from_numbas_cache_in_a_new_process():
    """A new process (a sweep's worker, a learn command) loads each vehicle's cfunc and the IndyCar's control cfunc
    from the disk cache instead of compiling them, and the entries do not collide: what each vehicle's passive one
    loads computes its own vehicle's forces."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    runs = [
        subprocess.run([sys.executable, "-c", CACHE_PROBE], capture_output=True, text=True, env=env, timeout=300)
        for _ in range(2)  # the first compiles what it does not find yet
    ]
    assert runs[1].returncode == 0, runs[1].stderr
    assert runs[1].stdout.split() == ["1", "1", "True", "1", "True"]


def test_installed_restores_the_previous_callbacks(baseline):
    def previous(model, data):
        pass

    def previous_control(model, data):
        pass

    callbacks = Rig([baseline]).callbacks()  # before: compiling a model runs the installed callbacks
    mujoco.set_mjcb_passive(previous)
    mujoco.set_mjcb_control(previous_control)
    try:
        with pytest.raises(RuntimeError), callback.installed(*callbacks):
            assert mujoco.get_mjcb_passive() is not previous
            assert mujoco.get_mjcb_control() is not previous_control
            raise RuntimeError("a failing replay")
        assert mujoco.get_mjcb_passive() is previous and mujoco.get_mjcb_control() is previous_control
    finally:
        mujoco.set_mjcb_passive(None)
        mujoco.set_mjcb_control(None)


def test_struct_offsets_hold_the_fields_of_another_model(baseline):
    """The offsets come from MuJoCo's description of its structs, checked on a probe; they must hold the fields of
    any model's structs, each read inside its struct."""
    offsets = mujoco_access.struct_offsets()
    model = Rig([baseline, baseline]).model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    data.time = 42.125
    sizes = {name: ctypes.sizeof(mujoco_structs.mirror(name)) for name in ("mjData", "mjModel")}

    def word(struct, offset, kind=ctypes.c_uint64):
        assert 0 <= offset <= sizes[struct] - ctypes.sizeof(kind)
        address = data._address if struct == "mjData" else model._address
        return kind.from_address(address + offset).value

    for name in mujoco_access.DATA_FIELDS:
        if name != "time":
            assert word("mjData", offsets[name]) == getattr(data, name).ctypes.data, name
    for name in ("numeric_data", "M_rownnz", "M_rowadr", "M_colind"):
        assert word("mjModel", offsets[name]) == getattr(model, name).ctypes.data, name
    assert word("mjModel", offsets["nv"], ctypes.c_int64) == model.nv == 22
    assert word("mjModel", offsets["nq"], ctypes.c_int64) == model.nq
    assert word("mjModel", offsets["nnumericdata"], ctypes.c_int64) == model.numeric_data.size
    assert word("mjModel", offsets["nuserdata"], ctypes.c_int64) == model.nuserdata
    assert word("mjData", offsets["time"], ctypes.c_double) == 42.125


def test_a_layout_that_disagrees_with_the_library_is_refused(monkeypatch):
    """A header that does not describe the library (here: one more double before ``time``, so that every later
    offset is 8 bytes off) is refused in one line naming the first field found to disagree, not read."""
    fields = list(mujoco_structs.structs.STRUCTS["mjData"].fields)
    k = next(i for i, field in enumerate(fields) if field.name == "time")
    extra = dataclasses.replace(fields[k], name="not_in_the_library")
    struct = dataclasses.replace(mujoco_structs.structs.STRUCTS["mjData"], fields=(*fields[:k], extra, *fields[k:]))
    monkeypatch.setitem(mujoco_structs.structs.STRUCTS, "mjData", struct)
    mujoco_structs.mirror.cache_clear()
    mujoco_structs._probe_checked.cache_clear()
    try:
        with pytest.raises(mujoco_structs.StructLayoutError, match=r"mjData\.\w+ \(offset \d+\): expected"):
            mujoco_structs.field_offsets("mjData", ("qpos",))
    finally:
        monkeypatch.undo()
        mujoco_structs.mirror.cache_clear()
        mujoco_structs._probe_checked.cache_clear()
    assert mujoco_structs.field_offsets("mjData", ("qpos",))["qpos"] == mujoco_access.struct_offsets()["qpos"]


def test_a_model_that_is_not_a_rig_is_left_alone_by_the_installed_callbacks(baseline):
    """Callbacks are global: a model with no custom numerics, or one too short for the header it names, is
    stepped with them installed and gets no force from them (nothing past its arrays is read)."""
    callbacks = Rig([baseline]).callbacks()
    plain = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint type='slide'/><geom size='.1'/></body></worldbody></mujoco>"
    )
    short = mujoco.MjModel.from_xml_string(
        f"<mujoco><custom><numeric name='rig_parameters' data='{kernel.KIND:g} 5 1000'/></custom>"
        "<worldbody><body><joint type='slide'/><geom size='.1'/></body></worldbody></mujoco>"
    )
    for model in (plain, short):
        data = mujoco.MjData(model)
        with callback.installed(*callbacks):
            mujoco.mj_step(model, data)
        assert np.all(data.qfrc_passive == 0.0)


@pytest.mark.parametrize("layout", [Rig.LAYOUT, QuarterCarRig.LAYOUT], ids=["car", "quarter_car"])
def test_block_layout_fields_tile_the_block_and_pack_where_the_kernel_reads(layout):
    sizes = layout.sizes
    ends = [layout.offset[name] + size for name, size in layout.fields]
    starts = [layout.offset[name] for name, _ in layout.fields]
    assert starts[0] == 0 and starts[1:] == ends[:-1] and ends[-1] == layout.size  # contiguous, no overlap
    values = {name: np.arange(size) + 1000.0 * k for k, (name, size) in enumerate(layout.fields)}
    block = layout.pack(values)
    for name, value in values.items():
        assert np.array_equal(block[layout.offset[name] : layout.offset[name] + sizes[name]], value)
    with pytest.raises(KeyError, match="not_a_field"):
        layout.pack({"not_a_field": 1.0})
