"""The arm's manipulator-form design model (paper eqs 10–11) and the DT-TDC on it (13–15)."""

from __future__ import annotations

import numpy as np

from dtdc_twin.controllers.dt_tdc import DiscreteTDC, FiniteDifferenceState
from dtdc_twin.machines.two_link.design import manipulator_design_model
from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.reference import LinearReference
from tests.controller_batch import assert_rows_independent

U_MIN, U_MAX = np.array([-2.5e5, -6e4]), np.array([2.5e5, 6e4])


def _states(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.concatenate([rng.uniform([0.2, -1.5], [0.8, -0.8], size=(n, 2)),
                           rng.normal(size=(n, 2))], axis=1)


def test_manipulator_form_is_its_definition() -> None:
    """f = [x₂; −D⁻¹G], B = [0; D⁻¹], B⁺ = [0 D] per row, and B⁺B = I; the shared D, D⁻¹,
    G follow the latest x whatever the order of the calls."""
    arm = PointMassArm.from_published()
    model = manipulator_design_model(arm)
    rng = np.random.default_rng(4)
    x, other = _states(rng, 6), _states(rng, 6)
    assert model.pinv is not None
    model.f(other)
    B, pinv = model.B(x), model.pinv(x)
    model.B(other)
    f = model.f(x)
    D, G = arm.mass_matrix(x[:, :2]), arm.gravity(x[:, :2])
    D_inv = np.linalg.inv(D)
    np.testing.assert_array_equal(f[:, :2], x[:, 2:])
    np.testing.assert_allclose(f[:, 2:], -np.einsum("nij,nj->ni", D_inv, G), rtol=1e-12)
    assert B.shape == (6, 4, 2) and pinv.shape == (6, 2, 4)
    np.testing.assert_array_equal(B[:, :2], 0.0)
    np.testing.assert_allclose(B[:, 2:], D_inv, rtol=1e-12)
    np.testing.assert_array_equal(pinv[:, :, :2], 0.0)
    np.testing.assert_array_equal(pinv[:, :, 2:], D)
    np.testing.assert_allclose(pinv @ B, np.broadcast_to(np.eye(2), (6, 2, 2)), atol=1e-12)


def test_manipulator_dt_tdc_is_eqs_13_to_15() -> None:
    """u(k) = G(q) + D(q)[φ₂(k) − δ₂(k−1)], φ₂ = A_d1 q + A_d2 q̇ + B_d2 r,
    T·δ₂(k−1) = q̇(k) − q̇(k−1) − T·D⁻¹(u(k−1) − G), q̇ by differences; 5 rows at once."""
    arm, T, wn, zeta, n = PointMassArm.from_published(), 0.05, 2.0, 2.0, 5
    ref = LinearReference.second_order([wn, wn], [zeta, zeta], period=T,
                                       discretization="euler")
    controller = FiniteDifferenceState(
        DiscreteTDC(manipulator_design_model(arm, U_MIN, U_MAX), ref))
    controller.reset(n)
    rng = np.random.default_rng(0)
    q_prev, v_prev, u_prev, g_prev, d_prev = None, None, None, None, None
    for _ in range(8):
        q, r = (rng.uniform([0.2, -1.5], [0.8, -0.8], size=(n, 2)) for _ in range(2))
        u = controller.step(q, r)
        v = np.zeros((n, 2)) if q_prev is None else (q - q_prev) / T
        D, G = arm.mass_matrix(q), arm.gravity(q)
        delta2 = np.zeros((n, 2)) if v_prev is None else (
            (v - v_prev) / T - np.linalg.solve(d_prev, (u_prev - g_prev)[:, :, None])[..., 0])
        phi2 = -wn**2 * q - 2 * zeta * wn * v + wn**2 * r
        expected = np.clip(G + np.einsum("nij,nj->ni", D, phi2 - delta2), U_MIN, U_MAX)
        np.testing.assert_allclose(u, expected, rtol=1e-9, atol=1e-6)
        q_prev, v_prev, u_prev, g_prev, d_prev = q, v, u, G, D
    np.testing.assert_allclose(controller.diagnostics["delta_hat"][:, 2:], delta2,
                               rtol=1e-9, atol=1e-9)


def test_manipulator_dt_tdc_rows_are_independent() -> None:
    """Joint-angle walks of differing sizes (some saturate the torques), one row NaN from
    k = 5, one inf at k = 12."""
    arm, rng = PointMassArm.from_published(), np.random.default_rng(5)
    ref = LinearReference.second_order([2.0, 2.5], [2.0, 1.0], period=0.05,
                                       discretization="exact")
    gain = np.zeros((4, 4))
    gain[2:] = -0.1 * np.eye(4)[2:]  # inside range(B) = [0; D⁻¹]: the velocity rows
    controller = FiniteDifferenceState(
        DiscreteTDC(manipulator_design_model(arm, U_MIN, U_MAX), ref, gain))
    n, N = 7, 25
    q = np.array([0.5, -1.2]) + np.cumsum(
        rng.normal(size=(N, n, 2)) * np.geomspace(1e-3, 0.3, n)[None, :, None], axis=0)
    q[5:, 2] = np.nan
    q[12, 4, 1] = np.inf
    r = q[:1] + rng.normal(scale=0.2, size=(N, n, 2))
    u = assert_rows_independent(controller, q, r)
    assert np.any(u == U_MAX) and np.any(u == U_MIN) and np.any(np.abs(u) < U_MAX / 2)
    assert np.all(np.isnan(u[5:, 2])) and np.all(np.isfinite(u[:, [0, 1, 3, 5, 6]]))
