"""Law-of-cosines maps (17), bucket kinematics and the joystick layer (18) against theory."""

from __future__ import annotations

import dataclasses
import itertools

import mujoco
import numpy as np
import pytest

from dtdc_twin.errors import ModelError
from dtdc_twin.machines.excavator import kinematics as kin
from dtdc_twin.machines.excavator import names
from dtdc_twin.machines.excavator.joystick import JoystickLayer, JoystickStatus
from dtdc_twin.machines.excavator.model import SCENE_XML, build_model

V_MAX = 0.04  # Cylinder speed limit in these tests [m/s].


@pytest.fixture(scope="module")
def geom() -> kin.ExcavatorGeometry:
    return kin.ExcavatorGeometry.from_model(build_model())


@pytest.fixture(scope="module")
def joystick(geom: kin.ExcavatorGeometry) -> JoystickLayer:
    return JoystickLayer(geom, geom.stroke_range, V_MAX)


def joint_grid(geom: kin.ExcavatorGeometry, n: int = 7, inset: float = 0.0) -> np.ndarray:
    """Hinge angles on an n^3 grid over the joint range shrunk by inset [rad], (n^3, 3)."""
    axes = [np.linspace(lo + inset, hi - inset, n) for lo, hi in geom.joint_range]
    return np.array(list(itertools.product(*axes)))


def test_geometry_numbers(geom: kin.ExcavatorGeometry) -> None:
    np.testing.assert_allclose(geom.link_lengths, [0.40, 0.21, 0.10])
    np.testing.assert_allclose(geom.link_offsets, 0.0, atol=1e-12)
    np.testing.assert_allclose(geom.length_min, [0.14, 0.13, 0.12], atol=1e-12)
    np.testing.assert_array_equal(geom.branch, [1.0, -1.0, -1.0])
    # The hinge backup stops sit just outside the angles at the cylinder ends.
    m = build_model()
    hinge_range = m.jnt_range[[m.joint(n).id for n in names.HINGES]]
    assert np.all(hinge_range[:, 0] < geom.joint_range[:, 0])
    assert np.all(geom.joint_range[:, 1] < hinge_range[:, 1])


def test_geometry_arrays_are_frozen(geom: kin.ExcavatorGeometry) -> None:
    with pytest.raises(ValueError, match="read-only"):
        geom.a[0] = 1.0
    with pytest.raises(ValueError, match=r"ExcavatorGeometry.c: shape \(2,\)"):
        dataclasses.replace(geom, c=np.zeros(2))


def test_from_model_rejects_a_flipped_hinge_axis() -> None:
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    spec.joint(names.STICK).axis = [0.0, 1.0, 0.0]
    with pytest.raises(ModelError, match="joint 'stick': world axis"):
        kin.ExcavatorGeometry.from_model(spec.compile())


def test_angles_to_lengths_round_trip(geom: kin.ExcavatorGeometry) -> None:
    q = joint_grid(geom)
    np.testing.assert_allclose(kin.joint_angles(geom, kin.cylinder_lengths(geom, q)), q, atol=1e-12)


def test_lengths_to_angles_round_trip(geom: kin.ExcavatorGeometry) -> None:
    axes = [np.linspace(lo, hi, 7) for lo, hi in geom.length_range]
    lengths = np.array(list(itertools.product(*axes)))
    q = kin.joint_angles(geom, lengths)
    np.testing.assert_allclose(kin.cylinder_lengths(geom, q), lengths, atol=1e-12)
    strokes = kin.lengths_to_strokes(geom, lengths)
    np.testing.assert_allclose(kin.strokes_to_lengths(geom, strokes), lengths, atol=1e-15)


def test_joint_range_maps_to_the_stroke_ends(geom: kin.ExcavatorGeometry) -> None:
    lengths = np.sort(kin.cylinder_lengths(geom, geom.joint_range.T).T, axis=1)
    np.testing.assert_allclose(lengths, geom.length_range, atol=1e-12)


def test_length_jacobian_matches_finite_differences(geom: kin.ExcavatorGeometry) -> None:
    q, h = joint_grid(geom, n=5), 1e-6
    fd = (kin.cylinder_lengths(geom, q + h) - kin.cylinder_lengths(geom, q - h)) / (2 * h)
    np.testing.assert_allclose(kin.length_jacobian(geom, q), fd, atol=1e-9)
    # Signs follow the branches: the boom cylinder extends as q0 grows, the others shrink.
    assert np.all(np.sign(kin.length_jacobian(geom, q)) == geom.branch)


def test_jacobian_matches_finite_differences(geom: kin.ExcavatorGeometry) -> None:
    h = 1e-6
    for q in joint_grid(geom, n=4):
        fd = np.column_stack(
            [
                (kin.bucket_pose(geom, q + h * e) - kin.bucket_pose(geom, q - h * e)) / (2 * h)
                for e in np.eye(3)
            ]
        )
        np.testing.assert_allclose(kin.jacobian(geom, q), fd, atol=1e-9)
    batch = joint_grid(geom, n=3)
    np.testing.assert_allclose(kin.jacobian(geom, batch), [kin.jacobian(geom, q) for q in batch])


def test_joystick_follows_the_command(geom: kin.ExcavatorGeometry, joystick: JoystickLayer) -> None:
    rng = np.random.default_rng(1)
    command = np.array([0.01, 0.0, 0.0])  # The paper's horizontal bucket motion.
    for q in joint_grid(geom, n=4, inset=0.15):
        strokes = kin.lengths_to_strokes(geom, kin.cylinder_lengths(geom, q))
        for v in (command, rng.uniform(-0.01, 0.01, 3)):
            ldot, status = joystick.step(strokes, v)
            assert status == JoystickStatus.OK
            qdot = ldot / kin.length_jacobian(geom, q)
            np.testing.assert_allclose(kin.jacobian(geom, q) @ qdot, v, atol=1e-12)


def test_speed_limit_scales_all_axes_together(
    geom: kin.ExcavatorGeometry, joystick: JoystickLayer
) -> None:
    q = np.array([0.25, -1.65, -0.6])
    strokes = kin.lengths_to_strokes(geom, kin.cylinder_lengths(geom, q))
    command = np.array([0.3, -0.2, 0.5])
    ldot, status = joystick.step(strokes, command)
    assert status == JoystickStatus.SCALED
    assert np.max(np.abs(ldot)) == pytest.approx(V_MAX)
    achieved = kin.jacobian(geom, q) @ (ldot / kin.length_jacobian(geom, q))
    scale = achieved @ command / (command @ command)
    assert 0.0 < scale < 1.0
    np.testing.assert_allclose(achieved, scale * command, atol=1e-12)


def test_damped_near_a_singularity(geom: kin.ExcavatorGeometry) -> None:
    # Stick folded back onto the boom (q1 -> -pi, the singularity on the stick cylinder's
    # branch), far outside the stroke range: wide limits.
    layer = JoystickLayer(geom, [[-1.0, 1.0]] * 3, 10.0)
    command = np.array([0.01, 0.0, 0.0])
    q = np.array([0.2, 1e-4 - np.pi, -0.5])
    strokes = kin.lengths_to_strokes(geom, kin.cylinder_lengths(geom, q))
    ldot, status = layer.step(strokes, command)
    assert status == JoystickStatus.DAMPED
    qdot = ldot / kin.length_jacobian(geom, q)
    exact = np.linalg.solve(kin.jacobian(geom, q), command)
    assert np.linalg.norm(qdot) < 0.01 * np.linalg.norm(exact)
    # Damped least squares keeps the part of the command the arm can do: the tip along x.
    assert kin.jacobian(geom, q)[0] @ qdot > 0.0


def test_damped_solution_is_the_damped_least_squares(geom: kin.ExcavatorGeometry) -> None:
    sigma0, lam = 1.0, 0.05
    layer = JoystickLayer(geom, geom.stroke_range, 10.0, sigma_threshold=sigma0, max_damping=lam)
    q = np.array([0.25, -1.65, -0.6])
    strokes = kin.lengths_to_strokes(geom, kin.cylinder_lengths(geom, q))
    command = np.array([0.01, 0.005, 0.02])
    ldot, status = layer.step(strokes, command)
    assert status == JoystickStatus.DAMPED
    w = np.diag([1.0, 1.0, geom.link_lengths[2]])
    jw = w @ kin.jacobian(geom, q)
    sigma_min = np.linalg.svd(jw, compute_uv=False)[-1]
    damping = (1 - (sigma_min / sigma0) ** 2) * lam**2
    expected = jw.T @ np.linalg.solve(jw @ jw.T + damping * np.eye(3), w @ command)
    np.testing.assert_allclose(ldot / kin.length_jacobian(geom, q), expected, atol=1e-12)


def test_stroke_end_blocks_motion_into_the_end(
    geom: kin.ExcavatorGeometry, joystick: JoystickLayer
) -> None:
    q = np.array([0.25, -1.65, -0.6])
    strokes = kin.lengths_to_strokes(geom, kin.cylinder_lengths(geom, q))
    up = np.array([0.0, 0.01, 0.0])  # Lifting the bucket extends the boom cylinder.
    free, _ = joystick.step(strokes, up)
    assert free[0] > 0.0

    at_end = strokes.copy()
    at_end[0] = geom.stroke_range[0, 1]
    ldot, status = joystick.step(at_end, up)
    assert status == JoystickStatus.STROKE_END
    np.testing.assert_array_equal(ldot, 0.0)  # The whole arm stops, on its path.
    away, status = joystick.step(at_end, -up)
    assert status == JoystickStatus.OK and away[0] < 0.0

    in_margin = strokes.copy()
    in_margin[0] = geom.stroke_range[0, 1] - 0.02 * joystick.end_margin
    ldot, status = joystick.step(in_margin, up)
    assert status == JoystickStatus.STROKE_END
    assert ldot[0] == pytest.approx(0.02 * V_MAX)  # Slowed linearly towards the end.
    unscaled, _ = JoystickLayer(geom, geom.stroke_range, 10.0).step(in_margin, up)
    np.testing.assert_allclose(np.cross(ldot, unscaled), 0.0, atol=1e-15)


@pytest.mark.parametrize(
    ("limits", "speed", "margin", "match"),
    [
        ([[0.0, 0.09]] * 2, V_MAX, 0.005, "stroke_limits"),
        ([[0.09, 0.0]] * 3, V_MAX, 0.005, "stroke_limits"),
        (None, 0.0, 0.005, "max_cylinder_speed"),
        (None, [0.04, -0.04, 0.04], 0.005, "max_cylinder_speed"),
        (None, V_MAX, 0.0, "end_margin"),
    ],
)
def test_joystick_rejects_bad_parameters(
    geom: kin.ExcavatorGeometry,
    limits: list[list[float]] | None,
    speed: float | list[float],
    margin: float,
    match: str,
) -> None:
    stroke_limits = geom.stroke_range if limits is None else np.array(limits)
    with pytest.raises(ValueError, match=match):
        JoystickLayer(geom, stroke_limits, np.asarray(speed), end_margin=margin)
