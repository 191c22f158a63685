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


def strokes_at(geom: kin.ExcavatorGeometry, q: np.ndarray) -> np.ndarray:
    """Strokes [m] of hinge angles q [rad], (n, 3) -> (n, 3)."""
    return kin.lengths_to_strokes(geom, kin.cylinder_lengths(geom, np.atleast_2d(q)))


def achieved(geom: kin.ExcavatorGeometry, q: np.ndarray, ldot: np.ndarray) -> np.ndarray:
    """Bucket velocity J(q) B(q)^-1 Ldot that set points ldot (n, 3) give at q (n, 3)."""
    qdot = ldot / kin.length_jacobian(geom, q)
    return np.einsum("nij,nj->ni", kin.jacobian(geom, q), qdot)


def test_joystick_follows_the_command(geom: kin.ExcavatorGeometry, joystick: JoystickLayer) -> None:
    rng = np.random.default_rng(1)
    q = joint_grid(geom, n=4, inset=0.15)
    command = np.array([0.01, 0.0, 0.0])  # The paper's horizontal bucket motion.
    q = np.vstack([q, q])
    v = np.vstack([np.tile(command, (len(q) // 2, 1)), rng.uniform(-0.01, 0.01, (len(q) // 2, 3))])
    ldot, status = joystick.step(strokes_at(geom, q), v)
    assert ldot.shape == (len(q), 3) and status.shape == (len(q),) and status.dtype == np.int64
    np.testing.assert_array_equal(status, JoystickStatus.OK.value)
    np.testing.assert_allclose(achieved(geom, q, ldot), v, atol=1e-12)


def test_speed_limit_scales_all_axes_together(
    geom: kin.ExcavatorGeometry, joystick: JoystickLayer
) -> None:
    q = np.array([[0.25, -1.65, -0.6]])
    command = np.array([[0.3, -0.2, 0.5]])
    ldot, status = joystick.step(strokes_at(geom, q), command)
    assert status[0] == JoystickStatus.SCALED.value
    assert np.max(np.abs(ldot)) == pytest.approx(V_MAX)
    tip = achieved(geom, q, ldot)[0]
    scale = tip @ command[0] / (command[0] @ command[0])
    assert 0.0 < scale < 1.0
    np.testing.assert_allclose(tip, scale * command[0], atol=1e-12)


def test_damped_near_a_singularity(geom: kin.ExcavatorGeometry) -> None:
    # Stick folded back onto the boom (q1 -> -pi, the singularity on the stick cylinder's
    # branch), far outside the stroke range: wide limits.
    layer = JoystickLayer(geom, [[-1.0, 1.0]] * 3, 10.0)
    command = np.array([0.01, 0.0, 0.0])
    q = np.array([0.2, 1e-4 - np.pi, -0.5])
    ldot, status = layer.step(strokes_at(geom, q), command[None])
    assert status[0] == JoystickStatus.DAMPED.value
    qdot = ldot[0] / kin.length_jacobian(geom, q)
    exact = np.linalg.solve(kin.jacobian(geom, q), command)
    assert np.linalg.norm(qdot) < 0.01 * np.linalg.norm(exact)
    # Damped least squares keeps the part of the command the arm can do: the tip along x.
    assert kin.jacobian(geom, q)[0] @ qdot > 0.0


def test_damped_solution_is_the_damped_least_squares(geom: kin.ExcavatorGeometry) -> None:
    sigma0, lam = 1.0, 0.05
    layer = JoystickLayer(geom, geom.stroke_range, 10.0, sigma_threshold=sigma0, max_damping=lam)
    q = joint_grid(geom, n=3, inset=0.1)
    command = np.tile([0.01, 0.005, 0.02], (len(q), 1))
    ldot, status = layer.step(strokes_at(geom, q), command)
    np.testing.assert_array_equal(status, JoystickStatus.DAMPED.value)
    w = np.diag([1.0, 1.0, geom.link_lengths[2]])
    for qi, v, li in zip(q, command, ldot, strict=True):
        jw = w @ kin.jacobian(geom, qi)
        sigma_min = np.linalg.svd(jw, compute_uv=False)[-1]
        damping = (1 - (sigma_min / sigma0) ** 2) * lam**2
        expected = jw.T @ np.linalg.solve(jw @ jw.T + damping * np.eye(3), w @ v)
        np.testing.assert_allclose(li / kin.length_jacobian(geom, qi), expected, atol=1e-12)


def test_damping_starts_where_sigma_min_falls_below_the_threshold(
    geom: kin.ExcavatorGeometry,
) -> None:
    """The cheap bound 2 |det Jw| / ||Jw||_F^2 only decides when to run the SVD: a row is
    damped exactly when Jw's smallest singular value is below sigma_0 (here mid-range)."""
    sigma0 = 0.08
    layer = JoystickLayer(geom, geom.stroke_range, 10.0, sigma_threshold=sigma0)
    q = joint_grid(geom, n=6, inset=0.05)  # away from the stroke ends
    ldot, status = layer.step(strokes_at(geom, q), np.tile([0.01, 0.0, 0.0], (len(q), 1)))
    jw = np.diag([1.0, 1.0, geom.link_lengths[2]]) @ kin.jacobian(geom, q)
    sigma_min = np.linalg.svd(jw, compute_uv=False)[:, -1]
    assert 0 < np.sum(sigma_min < sigma0) < len(q)
    np.testing.assert_array_equal(status == JoystickStatus.DAMPED.value, sigma_min < sigma0)
    exact = ~(sigma_min < sigma0)
    tip = achieved(geom, q[exact], ldot[exact])
    np.testing.assert_allclose(tip, np.broadcast_to([0.01, 0.0, 0.0], tip.shape), atol=1e-12)


def test_stroke_end_blocks_motion_into_the_end(
    geom: kin.ExcavatorGeometry, joystick: JoystickLayer
) -> None:
    strokes = strokes_at(geom, np.array([0.25, -1.65, -0.6]))
    up = np.array([[0.0, 0.01, 0.0]])  # Lifting the bucket extends the boom cylinder.
    free, _ = joystick.step(strokes, up)
    assert free[0, 0] > 0.0

    at_end = strokes.copy()
    at_end[0, 0] = geom.stroke_range[0, 1]
    ldot, status = joystick.step(at_end, up)
    assert status[0] == JoystickStatus.STROKE_END.value
    np.testing.assert_array_equal(ldot, 0.0)  # The whole arm stops, on its path.
    away, status = joystick.step(at_end, -up)
    assert status[0] == JoystickStatus.OK.value and away[0, 0] < 0.0

    in_margin = strokes.copy()
    in_margin[0, 0] = geom.stroke_range[0, 1] - 0.02 * joystick.end_margin
    ldot, status = joystick.step(in_margin, up)
    assert status[0] == JoystickStatus.STROKE_END.value
    assert ldot[0, 0] == pytest.approx(0.02 * V_MAX)  # Slowed linearly towards the end.
    unscaled, _ = JoystickLayer(geom, geom.stroke_range, 10.0).step(in_margin, up)
    np.testing.assert_allclose(np.cross(ldot, unscaled), 0.0, atol=1e-15)


def test_joystick_rejects_bad_shapes(joystick: JoystickLayer) -> None:
    with pytest.raises(ValueError, match=r"expected \(n, 3\) each"):
        joystick.step(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match=r"expected \(n, 3\) each"):
        joystick.step(np.zeros((2, 3)), np.zeros((1, 3)))


@pytest.mark.filterwarnings("error")
def test_joystick_rows_are_bit_identical_alone_and_in_a_batch(
    geom: kin.ExcavatorGeometry,
) -> None:
    """Every branch in one batch (sigma_0 mid-range, so that some poses of the stroke range
    are damped): each row equals, bit for bit, the same row stepped alone, in any order and
    next to NaN and inf rows, without a warning."""
    sigma0 = 0.07
    layer = JoystickLayer(geom, geom.stroke_range, V_MAX, sigma_threshold=sigma0)
    poses = np.array([[0.3, -2.0, -1.2], [-0.2, -1.1, -0.5], [-0.01, -2.39, -0.64]])
    jw = np.diag([1.0, 1.0, geom.link_lengths[2]]) @ kin.jacobian(geom, poses)
    sigma_min = np.linalg.svd(jw, compute_uv=False)[:, -1]
    bound = 2 * np.abs(np.linalg.det(jw)) / np.sum(jw**2, axis=(1, 2))
    # well-conditioned (no SVD), damped, and an SVD that finds no damping needed
    assert bound[0] >= sigma0 and sigma_min[1] < sigma0 and bound[2] < sigma0 <= sigma_min[2]
    ok, folded, checked = strokes_at(geom, poses)
    low, high = geom.stroke_range.T
    rows = [  # (strokes, command, expected status)
        (ok, [0.01, 0.0, 0.0], 0),  # nothing to do
        (folded, [0.01, 0.0, 0.0], 1),  # damped
        (checked, [0.01, 0.0, 0.0], 0),
        (folded, [0.3, 0.1, 0.0], 1 | 2),  # damped and scaled
        (ok, [0.3, -0.2, 0.5], 2),  # speed-scaled
        (np.where([True, False, False], high, ok), [0.0, 0.01, 0.0], 4),  # at the end
        (np.where([True, False, False], high - 1e-4, ok), [0.0, 0.01, 0.0], 4),  # in margin
        (np.where([True, False, False], high - 1e-4, ok), [0.0, 0.5, 0.0], 2 | 4),
        (np.where([True, False, False], high, ok), [0.0, -0.01, 0.0], 0),  # backs off
        (np.where([True, False, False], high + 1e-3, ok), [0.0, 0.01, 0.0], 4),  # beyond
        (np.where([False, True, False], low, ok), [0.0, 0.0, 0.0], None),  # standing at an end
        (np.where([False, False, True], low - 0.5, ok), [0.01, 0.0, 0.0], None),  # arccos clip
        (ok, [np.nan, 0.0, 0.0], 0),
        (np.array([np.nan, 0.02, 0.03]), [0.01, 0.0, 0.0], 0),
        (ok, [np.inf, 0.0, 0.0], None),
        (np.array([np.inf, 0.02, 0.03]), [0.01, 0.0, 0.0], None),
    ]
    strokes = np.array([r[0] for r in rows], dtype=float)
    command = np.array([r[1] for r in rows], dtype=float)
    ldot, status = layer.step(strokes, command)
    for i, (_, _, expected) in enumerate(rows):
        if expected is not None:
            assert status[i] == expected, i
    np.testing.assert_array_equal(ldot[10], 0.0)
    assert np.all(np.isnan(ldot[-4:-2])) and not np.any(np.isnan(ldot[:-4]))
    for order in (np.arange(len(rows)), np.random.default_rng(0).permutation(len(rows))):
        batch, flags = layer.step(strokes[order], command[order])
        for j, i in enumerate(order):
            alone, flag = layer.step(strokes[i : i + 1], command[i : i + 1])
            assert np.array_equal(alone[0], ldot[i], equal_nan=True), i
            assert np.array_equal(batch[j], ldot[i], equal_nan=True), i
            assert flag[0] == status[i] == flags[j], i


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
