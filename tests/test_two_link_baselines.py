"""The arm's baselines (joint PID, computed torque) are the laws their docstrings state."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin.machines.two_link.baselines import ComputedTorque, JointPID
from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.reference import LinearReference
from tests.controller_batch import assert_rows_independent

U_MIN, U_MAX = np.array([-2.5e5, -6e4]), np.array([2.5e5, 6e4])
T = 0.05
REF = LinearReference.second_order([2.0, 1.5], [1.0, 2.0], period=T, discretization="exact")


def _walks(rng: np.random.Generator, n: int, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (N, n, 2) around the home pose with steps of differing sizes (row 0
    still, the last rows large enough to saturate), row 2 NaN from k = 6; references."""
    q = np.array([0.5, -1.2]) + np.cumsum(
        rng.normal(size=(N, n, 2)) * np.geomspace(1e-4, 0.5, n)[None, :, None], axis=0)
    q[:, 0] = q[0, 0]
    q[6:, 2] = np.nan
    return q, q[:1] + rng.normal(scale=0.3, size=(N, n, 2))


def _desired(q0: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x_d(k) from x_d(0) = (q(0), 0), and q̈_d(k) = [A x_d + B r]₂: (N, n, 4), (N, n, 2)."""
    x_d = [np.concatenate([q0, np.zeros_like(q0)], axis=1)]
    for rk in r[:-1]:
        x_d.append(x_d[-1] @ REF.F.T + rk @ REF.G.T)
    x = np.array(x_d)
    return x, (x @ REF.A.T + r @ REF.B.T)[..., 2:]


@pytest.mark.parametrize("feedforward", [True, False])
def test_joint_pid_is_its_law_with_conditional_integration(feedforward: bool) -> None:
    arm, rng = PointMassArm.from_published(), np.random.default_rng(1)
    kp, ki, kd = np.array([4e5, 1e5]), np.array([2e5, 5e4]), np.array([5e4, 1e4])
    pid = JointPID(REF, kp, ki, kd, arm if feedforward else None, U_MIN, U_MAX)
    q, r = _walks(rng, 6, 30)
    q = q[:, [0, 1, 3, 4, 5]]
    r = r[:, [0, 1, 3, 4, 5]]
    pid.reset(5)
    x_d, _ = _desired(q[0], r)
    integral, e_prev = np.zeros((5, 2)), None
    saturated = False
    for k in range(30):
        u = pid.step(q[k], r[k])
        e = x_d[k, :, :2] - q[k]
        de = np.zeros((5, 2)) if e_prev is None else (e - e_prev) / T
        g = arm.gravity(q[k]) if feedforward else 0.0
        candidate = integral + T * e
        raw = g + kp * e + ki * candidate + kd * de
        expected = np.clip(raw, U_MIN, U_MAX)
        np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-6)
        pushing = ((raw > U_MAX) & (e > 0)) | ((raw < U_MIN) & (e < 0))
        saturated |= bool(pushing.any())
        integral = np.where(pushing, integral, candidate)
        e_prev = e
    assert saturated


def test_computed_torque_is_its_law() -> None:
    arm, rng = PointMassArm.from_published(), np.random.default_rng(2)
    kp, kd = np.array([4.0, 9.0]), np.array([4.0, 6.0])
    ct = ComputedTorque(REF, arm, kp, kd, U_MIN, U_MAX)
    q, r = _walks(rng, 5, 20)
    q[:, 2] = q[0, 2]  # no NaN here
    ct.reset(5)
    x_d, a_d = _desired(q[0], r)
    for k in range(20):
        u = ct.step(q[k], r[k])
        v = np.zeros((5, 2)) if k == 0 else (q[k] - q[k - 1]) / T
        a = a_d[k] + kd * (x_d[k, :, 2:] - v) + kp * (x_d[k, :, :2] - q[k])
        expected = arm.gravity(q[k]) + np.einsum("nij,nj->ni", arm.mass_matrix(q[k]), a)
        np.testing.assert_allclose(u, np.clip(expected, U_MIN, U_MAX), rtol=1e-12, atol=1e-6)


@pytest.mark.parametrize("feedforward", [True, False])
def test_joint_pid_rows_are_independent(feedforward: bool) -> None:
    arm, rng = PointMassArm.from_published(), np.random.default_rng(3)
    pid = JointPID(REF, [4e5, 1e5], [2e5, 5e4], [5e4, 1e4], arm if feedforward else None,
                   U_MIN, U_MAX)
    q, r = _walks(rng, 7, 25)
    u = assert_rows_independent(pid, q, r)
    assert np.any(np.isin(u, np.concatenate([U_MIN, U_MAX]))) and np.any(np.abs(u) < 1e4)


def test_computed_torque_rows_are_independent() -> None:
    arm, rng = PointMassArm.from_published(), np.random.default_rng(4)
    ct = ComputedTorque(REF, arm, [4.0, 9.0], [4.0, 6.0], U_MIN, U_MAX)
    q, r = _walks(rng, 7, 25)
    r[3:, 5] *= 1e3  # far references: saturates
    u = assert_rows_independent(ct, q, r)
    assert np.any(np.isin(u, np.concatenate([U_MIN, U_MAX]))) and np.any(np.abs(u) < 5e4)
