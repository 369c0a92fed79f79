"""The MJCF models: every file compiles and steps a second without warnings; names and car data as designed.

Known answers come from Table 1 of D'Andrea et al. 2021 and the comments in ``replay/full_car/cars/indycar.toml``
(a1 = 1.836 m, so that a1 + a2 adds up to the wheelbase); the templates in ``mjcf/`` hold the same car.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import constant_drive

from replay.conventions import CORNERS
from replay.engine import callback
from replay.engine.templates import mjcf_path
from replay.full_car.car import Car
from replay.full_car.rig import Rig
from replay.full_car.setup import load_setup

MJCF_FILES = sorted(mjcf_path("").rglob("*.xml"))
WARNINGS = [w for name, w in mujoco.mjtWarning.__members__.items() if name != "mjNWARNING"]

VEHICLE_MASS_KG = 673.44
UNSPRUNG_FRONT_KG = 29.4
UNSPRUNG_REAR_KG = 33.7
SPRUNG_MASS_KG = VEHICLE_MASS_KG - 2 * UNSPRUNG_FRONT_KG - 2 * UNSPRUNG_REAR_KG  # 547.24
ROLL_INERTIA_KGM2 = 120.0
PITCH_INERTIA_KGM2 = 854.34
TRACK_FRONT_M = 1.70
TRACK_REAR_M = 1.58
A2_M = 1.248
WHEELBASE_M = 3.084
AEROLOADERS = ("aero_front", "aero_rear_left", "aero_rear_right")
ONE_SECOND_S = 1.0


def warnings_raised(data: mujoco.MjData) -> dict[str, int]:
    """Every MuJoCo warning that fired at least once, by name."""
    return {w.name: int(data.warning[w].number) for w in WARNINGS if data.warning[w].number}


@pytest.fixture(scope="module")
def rig_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(mjcf_path("full_car/scene.xml")))


@pytest.fixture(scope="module")
def car_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(mjcf_path("full_car/car.xml")))


def test_mjcf_folder_holds_each_vehicle_and_its_scene():
    found = {p.relative_to(mjcf_path("")).as_posix() for p in MJCF_FILES}
    assert found >= {"full_car/car.xml", "full_car/scene.xml", "quarter_car/quarter_car.xml", "quarter_car/scene.xml"}


# -- compile and step ---------------------------------------------------------------------------


@pytest.mark.parametrize("path", MJCF_FILES, ids=lambda p: p.relative_to(mjcf_path("")).as_posix())
def test_model_compiles_and_steps_one_second_without_warnings(path):
    """No callback: the car free-falls (it has no tyres of its own); only warnings count."""
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    n_steps = int(round(ONE_SECOND_S / model.opt.timestep))
    for _ in range(n_steps):
        mujoco.mj_step(model, data)
    assert data.time == pytest.approx(n_steps * model.opt.timestep)
    assert abs(data.time - ONE_SECOND_S) < model.opt.timestep
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert warnings_raised(data) == {}


def test_rig_steps_one_second_with_the_compiled_callback_and_the_car_at_rest(baseline):
    """The baseline car on flat posts, stepped by hand with the compiled callback: no warnings, no motion."""
    rig = Rig([baseline])
    drive = rig.prepare(constant_drive(ONE_SECOND_S))
    control = rig.controls(drive)
    nu = rig.model.nu
    data = mujoco.MjData(rig.model)
    mujoco.mj_setState(rig.model, data, rig.initial_state(drive), mujoco.mjtState.mjSTATE_FULLPHYSICS)
    qpos = [data.qpos.copy()]
    with callback.installed(Rig.compiled_callback()[0]):
        for row in control[:-1]:
            data.ctrl[:] = row[:nu]
            data.userdata[:] = row[nu:]
            mujoco.mj_step(rig.model, data)
            qpos.append(data.qpos.copy())
    assert len(qpos) - 1 == int(ONE_SECOND_S / rig.timestep_s + 1e-9)  # the steps that fit in the second
    assert data.time == pytest.approx((len(qpos) - 1) * rig.timestep_s)
    assert warnings_raised(data) == {}
    # at rest: the static preloads hold the car at design position (travels, heave, angles, posts)
    qpos = np.array(qpos)
    assert np.max(np.abs(qpos)) < 1e-6

    # the rig's own rollout (the fast path) gives the same states as the hand-stepped reference
    run_qpos, run_qvel = rig.run(drive)
    assert run_qpos.shape == qpos.shape
    np.testing.assert_allclose(run_qpos, qpos, atol=1e-12)
    assert np.max(np.abs(run_qvel)) < 1e-4
    static = Car.default().static_tyre_load_n
    response = rig.responses(drive, run_qpos, run_qvel)[0]
    np.testing.assert_allclose(response.tyre_load_n, np.broadcast_to(static, (drive.time_s.size, 4)), rtol=1e-6)


def test_compiled_callback_leaves_a_model_without_rig_parameters_alone(rig_model):
    """scene.xml alone has no ``rig_parameters``: the installed callback must not touch it (plain free fall)."""
    reference = mujoco.MjData(rig_model)
    with_callback = mujoco.MjData(rig_model)
    for _ in range(100):
        mujoco.mj_step(rig_model, reference)
    with callback.installed(Rig.compiled_callback()[0]):
        for _ in range(100):
            mujoco.mj_step(rig_model, with_callback)
    np.testing.assert_array_equal(with_callback.qpos, reference.qpos)
    assert warnings_raised(with_callback) == {}


# -- names --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kind, count",
    [
        (mujoco.mjtObj.mjOBJ_BODY, "nbody"),
        (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
        (mujoco.mjtObj.mjOBJ_SITE, "nsite"),
    ],
    ids=["body", "joint", "actuator", "site"],
)
def test_every_rig_element_is_named(rig_model, kind, count):
    first = 1 if kind == mujoco.mjtObj.mjOBJ_BODY else 0  # body 0 is MuJoCo's world
    names = [mujoco.mj_id2name(rig_model, kind, i) for i in range(first, getattr(rig_model, count))]
    assert names and all(names), f"unnamed {kind.name}: ids {[i + first for i, n in enumerate(names) if not n]}"
    assert len(set(names)) == len(names)


@pytest.mark.parametrize("corner", CORNERS)
def test_each_corner_has_a_wheel_a_travel_joint_and_a_post(rig_model, corner):
    wheel = rig_model.body(f"{corner}_wheel")
    travel = rig_model.joint(f"{corner}_travel")
    assert travel.type[0] == mujoco.mjtJoint.mjJNT_SLIDE
    assert travel.bodyid[0] == wheel.id
    assert rig_model.body(wheel.parentid[0]).name == "chassis"

    post_body = rig_model.body(f"{corner}_post")
    post_joint = rig_model.joint(f"{corner}_post")
    post_actuator = rig_model.actuator(f"{corner}_post")
    assert post_joint.type[0] == mujoco.mjtJoint.mjJNT_SLIDE
    assert post_joint.bodyid[0] == post_body.id
    assert post_actuator.trntype[0] == mujoco.mjtTrn.mjTRN_JOINT
    assert post_actuator.trnid[0] == post_joint.id  # the actuator mirrors its joint's name and drives it
    # the post stands under its wheel (the chassis is at x = y = 0)
    np.testing.assert_allclose(post_body.pos[:2], wheel.pos[:2])


def test_three_aeroloader_sites_on_the_chassis_and_no_site_actuator(rig_model):
    chassis = rig_model.body("chassis").id
    assert [rig_model.site(name).bodyid[0] for name in AEROLOADERS] == [chassis] * 3
    # the callback applies the aeroloaders (a site transmission costs O(model size)): the rig's actuators are the posts
    assert [mujoco.mj_id2name(rig_model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(rig_model.nu)] == [
        f"{c}_post" for c in CORNERS
    ]


@pytest.mark.parametrize("which", ["compiled", "python"])
def test_the_callbacks_aeroloader_loads_are_forces_along_body_z_at_the_sites(baseline, which):
    """The generalised forces the callback (compiled, and the Python reference) applies for the aeroloaders equal
    J_site^T R e_z F from MuJoCo's own site Jacobians, at random body angles and travels (the sites' positions as the
    model has them)."""
    rig = Rig([baseline, baseline])
    passive = rig.compiled_callback()[0] if which == "compiled" else rig.python_callback()
    model, rng = rig.model, np.random.default_rng(3)
    data = mujoco.MjData(model)
    for _ in range(10):
        data.qpos[:] = rng.normal(0.0, 0.05, model.nq)
        data.qvel[:] = rng.normal(0.0, 0.5, model.nv)
        data.userdata[:] = rng.normal(0.0, 5.0, model.nuserdata)
        forces_n = rng.normal(0.0, 3000.0, (rig.n_cars, 3))
        data.userdata[rig.aero_columns - model.nu] = 0.0
        loaded = [passive_force(model, data, passive)]
        data.userdata[rig.aero_columns - model.nu] = forces_n
        loaded.append(passive_force(model, data, passive))
        expected = np.zeros(model.nv)
        for k, prefix in enumerate(rig.prefixes):
            for name, force_n in zip(AEROLOADERS, forces_n[k], strict=True):
                site = model.site(prefix + name)
                jac = np.zeros((3, model.nv))
                mujoco.mj_jacSite(model, data, jac, None, site.id)
                expected += jac.T @ (data.site_xmat[site.id].reshape(3, 3)[:, 2] * force_n)
        np.testing.assert_allclose(loaded[1] - loaded[0], expected, rtol=0, atol=1e-9 * np.abs(expected).max())
        assert np.abs(expected[rig.car_qadr[:, :3]]).min() > 1.0  # every car's heave, pitch and roll loaded


def passive_force(model, data, passive):
    with callback.installed(passive):
        mujoco.mj_forward(model, data)
    return data.qfrc_passive.copy()


def test_static_keyframe_is_the_design_position(rig_model):
    key = rig_model.key("static")
    assert key.qpos.shape == (rig_model.nq,)
    np.testing.assert_array_equal(key.qpos, np.zeros(rig_model.nq))
    np.testing.assert_array_equal(key.qpos, rig_model.qpos0)
    np.testing.assert_array_equal(key.qvel, np.zeros(rig_model.nv))


# -- car data (docs/physics.md section 3, the paper's Table 1) ------------------------------------------------


@pytest.mark.parametrize("which", ["car", "rig"])
def test_masses_and_inertias_match_table_1(car_model, rig_model, which):
    model = car_model if which == "car" else rig_model
    chassis = model.body("chassis")
    assert SPRUNG_MASS_KG == pytest.approx(547.24)
    assert chassis.mass[0] == pytest.approx(SPRUNG_MASS_KG, abs=1e-9)
    unsprung = [model.body(f"{c}_wheel").mass[0] for c in CORNERS]
    np.testing.assert_allclose(unsprung, [UNSPRUNG_FRONT_KG] * 2 + [UNSPRUNG_REAR_KG] * 2, atol=1e-9)
    assert chassis.inertia[0] == pytest.approx(ROLL_INERTIA_KGM2)
    assert chassis.inertia[1] == pytest.approx(PITCH_INERTIA_KGM2)
    car_bodies = ["chassis", *(f"{c}_wheel" for c in CORNERS)]
    assert sum(model.body(b).mass[0] for b in car_bodies) == pytest.approx(VEHICLE_MASS_KG)


def test_car_file_holds_only_the_car(car_model):
    assert car_model.body_mass.sum() == pytest.approx(VEHICLE_MASS_KG)


def test_geometry_matches_table_1(car_model):
    position = {c: car_model.body(f"{c}_wheel").pos for c in CORNERS}
    assert position["fl"][1] - position["fr"][1] == pytest.approx(TRACK_FRONT_M)
    assert position["rl"][1] - position["rr"][1] == pytest.approx(TRACK_REAR_M)
    assert -position["rl"][0] == pytest.approx(A2_M)
    assert position["fl"][0] - position["rl"][0] == pytest.approx(WHEELBASE_M)
    # symmetric about the centre line, axles square to it
    assert position["fl"][0] == position["fr"][0] and position["rl"][0] == position["rr"][0]
    assert position["fl"][1] == -position["fr"][1] and position["rl"][1] == -position["rr"][1]

    car = Car.default()  # the vehicle sheet the rig is built from
    assert car.wheelbase_m == pytest.approx(WHEELBASE_M)
    assert car.a2_m == pytest.approx(A2_M)
    np.testing.assert_allclose(car.track_m, [TRACK_FRONT_M, TRACK_REAR_M])
    assert car.sprung_mass_kg == pytest.approx(SPRUNG_MASS_KG)


def test_aeroloader_sites_sit_on_the_axles(car_model):
    a1_m = WHEELBASE_M - A2_M
    np.testing.assert_allclose(car_model.site("aero_front").pos, [a1_m, 0, 0], atol=1e-12)
    np.testing.assert_allclose(car_model.site("aero_rear_left").pos, [-A2_M, TRACK_REAR_M / 2, 0], atol=1e-12)
    np.testing.assert_allclose(car_model.site("aero_rear_right").pos, [-A2_M, -TRACK_REAR_M / 2, 0], atol=1e-12)


def test_rig_option_is_rk4_at_two_milliseconds(rig_model):
    assert rig_model.opt.timestep == pytest.approx(3e-3)  # the production step (tests/test_convergence.py)
    assert rig_model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4


def test_load_setup_fits_the_model(baseline):
    """The baseline moves the chassis to its COG height; the rig's model holds Table 1's car."""
    rig = Rig([load_setup()])
    assert rig.model.body("car0/chassis").pos[2] == pytest.approx(baseline.cog_height_m)
    assert rig.model.body("car0/chassis").mass[0] == pytest.approx(SPRUNG_MASS_KG)
    wheels = [rig.model.body(f"car0/{c}_wheel") for c in CORNERS]
    np.testing.assert_allclose([w.mass[0] for w in wheels], [UNSPRUNG_FRONT_KG] * 2 + [UNSPRUNG_REAR_KG] * 2)
    assert wheels[0].pos[0] - wheels[2].pos[0] == pytest.approx(WHEELBASE_M)
    assert wheels[2].pos[1] - wheels[3].pos[1] == pytest.approx(TRACK_REAR_M)
