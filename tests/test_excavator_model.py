"""The excavator MJCF: compiles, steps cleanly, every element named, loops closed, no sag,
speeds followed, and the cylinder lengths agree with the law of cosines (17)."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
import pytest

from dtdc_twin.errors import ModelError
from dtdc_twin.machines.excavator import kinematics, names
from dtdc_twin.machines.excavator.model import (
    build_model,
    home_angles,
    reset_to_home,
    set_configuration,
)

EQUALITY = mujoco.mjtConstraint.mjCNSTR_EQUALITY
CONTROL_STEPS = 20  # 20 ms control period at the 1 ms physics step.


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_model(0.2)


@pytest.fixture(scope="module")
def geom(model: mujoco.MjModel) -> kinematics.ExcavatorGeometry:
    return kinematics.ExcavatorGeometry.from_model(model)


def sensors(d: mujoco.MjData, group: tuple[str, ...]) -> np.ndarray:
    return np.array([d.sensor(name).data[0] for name in group])


def hinge_angles(d: mujoco.MjData) -> np.ndarray:
    return np.array([d.joint(name).qpos[0] for name in names.HINGES])


def strokes(d: mujoco.MjData) -> np.ndarray:
    return np.array([d.joint(name).qpos[0] for name in names.SLIDES])


def pin_lengths(d: mujoco.MjData, ends: tuple[str, ...]) -> np.ndarray:
    """Distance from each base pin to the given sites (rod pins or rod ends) [m], (3,)."""
    return np.array(
        [
            np.linalg.norm(d.site(end).xpos - d.site(pin).xpos)
            for pin, end in zip(names.BASE_PINS, ends, strict=True)
        ]
    )


def loop_violation(d: mujoco.MjData) -> float:
    return float(np.max(np.abs(d.efc_pos[d.efc_type == EQUALITY]), initial=0.0))


@pytest.mark.parametrize("payload_mass", [0.0, 0.2, 0.5])
def test_scene_compiles_with_payload(payload_mass: float) -> None:
    m = build_model(payload_mass)
    assert m.body(names.PAYLOAD).mass[0] == payload_mass
    assert m.opt.timestep == 0.001
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


@pytest.mark.parametrize("payload_mass", [-0.1, float("nan"), float("inf")])
def test_bad_payload_is_rejected(payload_mass: float) -> None:
    with pytest.raises(ModelError, match="payload_mass"):
        build_model(payload_mass)
    assert issubclass(ModelError, ValueError)


@pytest.mark.parametrize("payload_mass", [0.0, 0.2, 0.5])
def test_random_controls_step_without_warnings(payload_mass: float) -> None:
    m = build_model(payload_mass)
    d = mujoco.MjData(m)
    reset_to_home(m, d)
    rng = np.random.default_rng(0)
    low, high = m.actuator_ctrlrange.T
    for _ in range(round(0.1 / (CONTROL_STEPS * m.opt.timestep))):
        d.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(m, d, nstep=CONTROL_STEPS)
    assert [w.number for w in d.warning] == [0] * len(d.warning)
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
    assert np.all(np.isfinite(d.act))


def test_every_element_is_named(model: mujoco.MjModel) -> None:
    counts = {
        mujoco.mjtObj.mjOBJ_BODY: model.nbody,
        mujoco.mjtObj.mjOBJ_JOINT: model.njnt,
        mujoco.mjtObj.mjOBJ_GEOM: model.ngeom,
        mujoco.mjtObj.mjOBJ_SITE: model.nsite,
        mujoco.mjtObj.mjOBJ_ACTUATOR: model.nu,
        mujoco.mjtObj.mjOBJ_SENSOR: model.nsensor,
        mujoco.mjtObj.mjOBJ_EQUALITY: model.neq,
        mujoco.mjtObj.mjOBJ_EXCLUDE: model.nexclude,
        mujoco.mjtObj.mjOBJ_KEY: model.nkey,
        mujoco.mjtObj.mjOBJ_LIGHT: model.nlight,
        mujoco.mjtObj.mjOBJ_CAMERA: model.ncam,
    }
    unnamed = [
        (obj.name, i)
        for obj, n in counts.items()
        for i in range(1 if obj == mujoco.mjtObj.mjOBJ_BODY else 0, n)  # Skip the world.
        if not mujoco.mj_id2name(model, obj, i)
    ]
    assert unnamed == []


NAMED = [
    (mujoco.mjtObj.mjOBJ_BODY, (names.BASE, names.PAYLOAD, *names.LINKS)),
    (mujoco.mjtObj.mjOBJ_BODY, names.BARRELS + names.RODS),
    (mujoco.mjtObj.mjOBJ_JOINT, names.HINGES + names.PIVOTS + names.SLIDES),
    (mujoco.mjtObj.mjOBJ_SITE, names.BASE_PINS + names.ROD_PINS + names.ROD_ENDS),
    (mujoco.mjtObj.mjOBJ_SITE, (names.TIP, names.PAYLOAD_SITE)),
    (mujoco.mjtObj.mjOBJ_GEOM, names.LINK_GEOMS + names.CYLINDER_GEOMS),
    (mujoco.mjtObj.mjOBJ_GEOM, (names.FLOOR, names.STAND)),
    (mujoco.mjtObj.mjOBJ_EQUALITY, names.LOOPS),
    (mujoco.mjtObj.mjOBJ_EXCLUDE, names.EXCLUDES),
    (mujoco.mjtObj.mjOBJ_ACTUATOR, names.ACTUATORS),
    (mujoco.mjtObj.mjOBJ_SENSOR, names.STROKE_SENSORS + names.ANGLE_SENSORS),
    (mujoco.mjtObj.mjOBJ_SENSOR, names.RATE_SENSORS + names.STROKE_RATE_SENSORS),
    (mujoco.mjtObj.mjOBJ_SENSOR, names.FORCE_SENSORS),
    (mujoco.mjtObj.mjOBJ_SENSOR, (names.TIP_POS_SENSOR, names.BUCKET_XAXIS_SENSOR)),
    (mujoco.mjtObj.mjOBJ_KEY, (names.HOME_KEY,)),
]


@pytest.mark.parametrize(("obj", "group"), NAMED)
def test_names_resolve(model: mujoco.MjModel, obj: mujoco.mjtObj, group: tuple[str, ...]) -> None:
    missing = [name for name in group if mujoco.mj_name2id(model, obj, name) < 0]
    assert missing == []


def test_cylinders_do_not_collide(model: mujoco.MjModel) -> None:
    for name in names.CYLINDER_GEOMS:
        assert model.geom(name).contype[0] == 0 and model.geom(name).conaffinity[0] == 0


def test_force_range_is_10_bar_on_annulus_and_piston(model: mujoco.MjModel) -> None:
    pressure, bore, rod = 10e5, 0.016, 0.008
    retract = -pressure * np.pi / 4 * (bore**2 - rod**2)
    extend = pressure * np.pi / 4 * bore**2
    np.testing.assert_allclose(model.actuator_forcerange, [[retract, extend]] * 3, atol=0.05)
    for actuator, slide in zip(names.ACTUATORS, names.SLIDES, strict=True):
        np.testing.assert_array_equal(model.actuator(actuator).actrange, model.joint(slide).range)


def test_home_keyframe_is_consistent(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    reset_to_home(model, d)
    key = model.key(names.HOME_KEY)
    np.testing.assert_allclose(key.qpos, d.qpos, atol=1e-6)
    np.testing.assert_allclose(key.act, d.act, atol=1e-6)
    np.testing.assert_allclose(hinge_angles(d), home_angles(model))
    np.testing.assert_array_equal(d.act, strokes(d))
    np.testing.assert_array_equal(sensors(d, names.STROKE_SENSORS), strokes(d))
    assert loop_violation(d) < 1e-12


def test_out_of_range_configuration_is_rejected(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    with pytest.raises(ModelError, match="stick_cyl_slide stroke"):
        set_configuration(model, d, np.array([0.2, -0.3, -0.5]))


def test_loop_closure_holds_over_a_motion(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    reset_to_home(model, d)
    worst = 0.0
    for k in range(3000):
        d.ctrl[:] = 0.03 * np.sin(2 * np.pi * k * model.opt.timestep * np.array([0.5, 0.7, 0.9]))
        mujoco.mj_step(model, d)
        worst = max(worst, loop_violation(d))
    mujoco.mj_forward(model, d)
    assert worst < 1e-3
    gap = pin_lengths(d, names.ROD_ENDS) - pin_lengths(d, names.ROD_PINS)
    assert np.max(np.abs(gap)) < 1e-3


def test_flow_fed_cylinders_do_not_sag() -> None:
    m = build_model(0.2)
    d = mujoco.MjData(m)
    reset_to_home(m, d)
    tip = d.site(names.TIP).xpos.copy()
    mujoco.mj_step(m, d, nstep=10_000)
    assert np.linalg.norm(d.site(names.TIP).xpos - tip) < 0.5e-3


def test_commanded_speed_is_followed(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    reset_to_home(model, d)
    d.ctrl[:] = 0.01
    mujoco.mj_step(model, d, nstep=200)  # Let the start-up transient pass.
    start = strokes(d)
    mujoco.mj_step(model, d, nstep=1000)
    np.testing.assert_allclose((strokes(d) - start) / 1.0, 0.01, rtol=0.02)


def test_cylinder_lengths_match_the_law_of_cosines(
    model: mujoco.MjModel, geom: kinematics.ExcavatorGeometry
) -> None:
    d = mujoco.MjData(model)
    inner = geom.joint_range + np.array([0.01, -0.01])
    for q in itertools.product(*(np.linspace(lo, hi, 3) for lo, hi in inner)):
        set_configuration(model, d, np.array(q))
        mujoco.mj_step(model, d, nstep=100)
        mujoco.mj_forward(model, d)
        q_true = hinge_angles(d)
        lengths = kinematics.cylinder_lengths(geom, q_true)
        np.testing.assert_allclose(pin_lengths(d, names.ROD_PINS), lengths, atol=1e-4)
        np.testing.assert_allclose(pin_lengths(d, names.ROD_ENDS), lengths, atol=1e-4)
        measured = kinematics.strokes_to_lengths(geom, sensors(d, names.STROKE_SENSORS))
        np.testing.assert_allclose(measured, lengths, atol=1e-4)
        np.testing.assert_allclose(kinematics.joint_angles(geom, lengths), q_true, atol=1e-9)
        np.testing.assert_allclose(kinematics.joint_angles(geom, measured), q_true, atol=2e-3)


def test_bucket_pose_matches_the_sensors(
    model: mujoco.MjModel, geom: kinematics.ExcavatorGeometry
) -> None:
    d = mujoco.MjData(model)
    for q in ([0.25, -1.65, -0.6], [-0.3, -0.95, 0.25], [0.8, -2.4, -1.5]):
        set_configuration(model, d, np.array(q))
        x, z, phi = kinematics.bucket_pose(geom, np.array(q))
        tip = d.sensor(names.TIP_POS_SENSOR).data
        axis = d.sensor(names.BUCKET_XAXIS_SENSOR).data
        np.testing.assert_allclose(tip[[0, 2]], [x, z], atol=1e-12)
        np.testing.assert_allclose(np.arctan2(axis[2], axis[0]), phi, atol=1e-12)
        np.testing.assert_allclose(sensors(d, names.ANGLE_SENSORS), q, atol=1e-12)
