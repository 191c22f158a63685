"""Tests of the two-link arm MJCF, its payload handling and the point-mass design model."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest

from dtdc_twin.machines.two_link import names, point_mass
from dtdc_twin.machines.two_link.model import SCENE_XML, build_model, set_payload_mass
from dtdc_twin.machines.two_link.point_mass import PointMassArm, point_mass_mjcf_model

PAYLOADS = (0.0, 300.0, 1000.0)


def _random_q(model: mujoco.MjModel, rng: np.random.Generator) -> np.ndarray:
    """Joint angles drawn uniformly inside the joint limits [rad], (2,)."""
    return rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])


def _full_inertia(model: mujoco.MjModel, body: str) -> tuple[float, ...]:
    """Body inertia about its centre of mass in the body frame, as MJCF `fullinertia`."""
    b = model.body(body)
    flat = np.empty(9)
    mujoco.mju_quat2Mat(flat, b.iquat)
    rot = flat.reshape(3, 3)
    inertia = rot @ np.diag(b.inertia) @ rot.T
    return (*np.diag(inertia), inertia[0, 1], inertia[0, 2], inertia[1, 2])


def test_scene_compiles() -> None:
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    assert model.nq == model.nv == model.nu == 2


@pytest.mark.parametrize("payload", PAYLOADS)
def test_random_controls_step_without_warnings(payload: float) -> None:
    model = build_model(payload)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(names.HOME_KEY).id)
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange.T
    for _ in range(round(0.1 / model.opt.timestep)):
        data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


def test_every_element_named() -> None:
    model = build_model()
    for objtype, count in (
        (mujoco.mjtObj.mjOBJ_BODY, model.nbody),
        (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
        (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom),
        (mujoco.mjtObj.mjOBJ_SITE, model.nsite),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu),
        (mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor),
    ):
        first = 1 if objtype == mujoco.mjtObj.mjOBJ_BODY else 0  # body 0 is the world
        for i in range(first, count):
            assert mujoco.mj_id2name(model, objtype, i), f"unnamed {objtype.name} {i}"


def test_names_resolve_and_cover_the_model() -> None:
    model = build_model()
    for accessor, group, count in (
        (model.body, names.BODIES, model.nbody - 1),
        (model.joint, names.JOINTS, model.njnt),
        (model.geom, names.GEOMS, model.ngeom),
        (model.site, names.SITES, model.nsite),
        (model.actuator, names.ACTUATORS, model.nu),
        (model.sensor, names.SENSORS, model.nsensor),
        (model.key, (names.HOME_KEY,), model.nkey),
    ):
        assert len(set(group)) == len(group) == count
        for name in group:
            accessor(name)  # raises KeyError when missing
    assert model.jnt_qposadr[[model.joint(j).id for j in names.JOINTS]].tolist() == [0, 1]
    assert [model.actuator(a).trnid[0] for a in names.ACTUATORS] == [
        model.joint(j).id for j in names.JOINTS
    ]


@pytest.mark.parametrize("payload", PAYLOADS)
def test_payload_mass(payload: float) -> None:
    model = build_model(payload)
    assert model.body(names.PAYLOAD_BODY).mass[0] == payload
    arm_mass = point_mass.BOOM_MASS + point_mass.STICK_MASS + point_mass.BUCKET_MASS
    assert model.body_subtreemass[model.body(names.BOOM_BODY).id] == pytest.approx(
        arm_mass + payload
    )


@pytest.mark.parametrize("bad", [-1.0, -1e-9, math.nan, math.inf])
def test_bad_payload_raises(bad: float) -> None:
    with pytest.raises(ValueError, match=f"payload mass must be finite and >= 0 kg, got {bad}"):
        build_model(bad)
    model = build_model()
    with pytest.raises(ValueError, match="payload mass"):
        set_payload_mass(model, mujoco.MjData(model), bad)


def test_set_payload_mass_matches_a_rebuilt_model() -> None:
    model = build_model(0.0)
    data = mujoco.MjData(model)
    data.qpos[:] = [0.4, -1.2]
    data.qvel[:] = [0.1, -0.3]
    set_payload_mass(model, data, 1000.0)
    np.testing.assert_array_equal(data.qpos, [0.4, -1.2])
    np.testing.assert_array_equal(data.qvel, [0.1, -0.3])

    reference = build_model(1000.0)
    ref_data = mujoco.MjData(reference)
    ref_data.qpos[:] = data.qpos
    ref_data.qvel[:] = data.qvel
    mujoco.mj_forward(reference, ref_data)
    np.testing.assert_allclose(model.body_subtreemass, reference.body_subtreemass)
    np.testing.assert_allclose(model.dof_invweight0, reference.dof_invweight0, rtol=1e-12)
    mass, ref_mass = np.empty((2, 2)), np.empty((2, 2))
    mujoco.mj_fullM(model, data, mass)
    mujoco.mj_fullM(reference, ref_data, ref_mass)
    np.testing.assert_allclose(mass, ref_mass, rtol=1e-12)
    np.testing.assert_allclose(data.qfrc_bias, ref_data.qfrc_bias, rtol=1e-12)
    np.testing.assert_allclose(data.sensordata, ref_data.sensordata, rtol=1e-12)


def test_design_model_matches_mujoco_point_masses() -> None:
    arm = PointMassArm.from_published()
    model = point_mass_mjcf_model(arm)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    q = rng.uniform(-math.pi, math.pi, size=(50, 2))
    D, G = arm.mass_matrix(q), arm.gravity(q)  # one batch of 50 configurations
    assert D.shape == (50, 2, 2) and G.shape == (50, 2)
    mass = np.empty((2, 2))
    for q_i, d_q, g_q in zip(q, D, G, strict=True):
        data.qpos[:] = q_i
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, mass)
        np.testing.assert_allclose(d_q, mass, rtol=1e-9, atol=1e-9 * np.abs(mass).max())
        np.testing.assert_allclose(g_q, data.qfrc_bias, rtol=1e-9, atol=1e-9 * np.abs(g_q).max())
        np.testing.assert_array_equal(d_q, d_q.T)
        assert np.all(np.linalg.eigvalsh(d_q) > 0.0)


def test_design_gravity_is_exact_for_the_arm_without_payload() -> None:
    """Point masses at the true centres of mass give the true G(q); only D(q) differs."""
    arm = PointMassArm.from_published()
    model = build_model(0.0)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    for _ in range(20):
        data.qpos[:] = _random_q(model, rng)
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(arm.gravity(data.qpos[None])[0], data.qfrc_bias, rtol=1e-9)


def test_published_numbers_match_the_xml() -> None:
    model = build_model()
    for body, mass, com, inertia in (
        (names.BOOM_BODY, point_mass.BOOM_MASS, point_mass.BOOM_COM, point_mass.BOOM_INERTIA),
        (names.STICK_BODY, point_mass.STICK_MASS, point_mass.STICK_COM, point_mass.STICK_INERTIA),
        (
            names.BUCKET_BODY,
            point_mass.BUCKET_MASS,
            point_mass.BUCKET_COM,
            point_mass.BUCKET_INERTIA,
        ),
    ):
        b = model.body(body)
        assert b.mass[0] == mass
        np.testing.assert_allclose(b.ipos, [com[0], 0.0, com[1]], atol=1e-12)
        np.testing.assert_allclose(_full_inertia(model, body), inertia, atol=1e-9)
    np.testing.assert_allclose(
        model.body(names.STICK_BODY).pos, [point_mass.BOOM_LENGTH, 0.0, 0.0], atol=1e-12
    )
    for body in (names.BUCKET_BODY, names.PAYLOAD_BODY):
        np.testing.assert_allclose(
            model.body(body).pos, [point_mass.STICK_LENGTH, 0.0, 0.0], atol=1e-12
        )
    np.testing.assert_allclose(
        model.site(names.PAYLOAD_SITE).pos, [point_mass.STICK_LENGTH, 0.0, 0.0], atol=1e-12
    )
    half = point_mass.BUCKET_ANGLE / 2.0
    np.testing.assert_allclose(
        model.body(names.BUCKET_BODY).quat, [math.cos(half), 0.0, -math.sin(half), 0.0], atol=1e-12
    )
    np.testing.assert_allclose(model.opt.gravity, [0.0, 0.0, -point_mass.GRAVITY])


def test_design_model_lumps_stick_and_bucket() -> None:
    arm = PointMassArm.from_published()
    model = build_model()
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0  # q = 0: link frames aligned with the world
    mujoco.mj_forward(model, data)
    stick = model.body(names.STICK_BODY).id
    bucket = model.body(names.BUCKET_BODY).id
    masses = model.body_mass[[stick, bucket]]
    com = masses @ data.xipos[[stick, bucket]] / masses.sum() - data.xpos[stick]
    assert arm.m1 == point_mass.BOOM_MASS
    assert arm.m2 == pytest.approx(masses.sum())
    np.testing.assert_allclose(arm.c2, com[[0, 2]], atol=1e-12)
    assert arm.c1 == point_mass.BOOM_COM
    assert arm.l1 == point_mass.BOOM_LENGTH


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("m1", 0.0, "m1 must be finite and > 0, got 0.0"),
        ("m2", -1.0, "m2 must be finite and > 0, got -1.0"),
        ("l1", math.nan, "l1 must be finite and > 0, got nan"),
        ("c2", (0.0, 0.0), r"c2 must be finite and off the joint axis, got \(0.0, 0.0\)"),
        ("g", -9.81, "g must be finite and >= 0, got -9.81"),
    ],
)
def test_design_model_validation(field: str, value: object, message: str) -> None:
    params: dict[str, object] = {"m1": 1.0, "m2": 1.0, "c1": (1.0, 0.0), "c2": (1.0, 0.0)}
    params["l1"] = 1.0
    params[field] = value
    with pytest.raises(ValueError, match=message):
        PointMassArm(**params)  # type: ignore[arg-type]


@pytest.mark.parametrize("shape", [(2,), (3,), (4, 3)])
def test_design_model_rejects_wrong_shape(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match=re.escape(f"q must have shape (n, 2), got {shape}")):
        PointMassArm.from_published().mass_matrix(np.zeros(shape))


def test_home_under_gravity_with_zero_control() -> None:
    """Gravity (77 kN·m at the boom) beats friction (2 kN·m): the boom falls onto its lower
    limit within 1 s; the stick swings down and creeps (MuJoCo's friction loss is a soft
    constraint) toward hanging straight down, q1 + q2 + φ2 = -π/2."""
    model = build_model(0.0)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(names.HOME_KEY).id)
    mujoco.mj_step(model, data, nstep=round(5.0 / model.opt.timestep))
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert all(w.number == 0 for w in data.warning)
    boom, stick = model.jnt_range
    assert data.qpos[0] == pytest.approx(boom[0], abs=1e-3)
    assert stick[0] < data.qpos[1] < stick[1]
    np.testing.assert_allclose(data.qvel, 0.0, atol=1e-3)
