"""The discrete-time TDC behaves as the paper's theory says (eqs 2–6), row by row of a batch."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
import pytest

from dtdc_twin.controllers.base import ControlAffineModel, saturate_with_antiwindup
from dtdc_twin.controllers.dt_tdc import DiscreteTDC, FiniteDifferenceState
from dtdc_twin.reference import LinearReference
from tests.controller_batch import assert_rows_independent


def euler_plant_error(model: ControlAffineModel, ref: LinearReference, gain: np.ndarray,
                      delta: np.ndarray, x0: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Closes DT-TDC on the Euler model x(k+1) = x + T[f + B u + δ] itself, δ constant,
    for a batch: δ and x0 (n, nx), r (N, n, m).

    Returns the error e(k) = x(k) − x_d(k), (N, n, nx), x_d from x_d(0) = x(0).
    """
    T = ref.period
    ctrl = DiscreteTDC(model, ref, gain)
    ctrl.reset(x0.shape[0])
    x, x_d = x0.copy(), x0.copy()
    errors = []
    for rk in r:
        errors.append(x - x_d)
        u = ctrl.step(x, rk)
        x = x + T * (model.f(x) + (model.B(x) @ u[:, :, None])[:, :, 0] + delta)
        x_d = x_d @ ref.F.T + rk @ ref.G.T
    return np.array(errors)


def test_scalar_designed_error_dynamics() -> None:
    """nx = p = 1: e(k+1) = (F + K) e(k) exactly from the second sample on, in every row."""
    model = ControlAffineModel(f=np.sin, B=lambda x: (2.0 + np.cos(x))[:, :, None])
    ref = LinearReference.first_order(0.5, period=0.05, discretization="exact")
    gain = np.array([[-0.3]])
    r = np.tile([[1.0], [-0.5], [2.0]], (60, 1, 1))
    e = euler_plant_error(model, ref, gain, np.array([[0.7], [-1.2], [0.4]]),
                          np.array([[0.2], [0.0], [-1.0]]), r)
    # the first sample has no δ estimate yet (δ(−1) = 0): start the check at k = 1
    predicted = e[1:-1] @ (ref.F + gain).T
    np.testing.assert_allclose(e[2:], predicted, atol=1e-12)
    assert np.all(np.abs(e[1]) > 1e-3)  # the first step really did carry an error


def _coupled_input(x: np.ndarray) -> np.ndarray:
    """[0; B₂(x)], B₂ = [[1 + 0.2 cos x₁, 0.1], [0.1, 0.8]]: (n, 4, 2)."""
    B = np.zeros((x.shape[0], 4, 2))
    B[:, 2:] = [[1.0, 0.1], [0.1, 0.8]]
    B[:, 2, 0] += 0.2 * np.cos(x[:, 0])
    return B


def test_multi_state_designed_error_dynamics_with_fewer_inputs() -> None:
    """nx = 4, p = 2 (a double integrator per axis, coupled B): exact designed dynamics
    when δ and the reference lie in range(B) and K acts on the velocity block."""
    m = 2
    model = ControlAffineModel(
        f=lambda x: np.concatenate([x[:, m:], -0.5 * np.sin(x[:, :m])], axis=1),
        B=_coupled_input)
    ref = LinearReference.second_order([2.0, 3.0], [0.9, 1.2], period=0.02,
                                       discretization="euler")
    gain = np.zeros((4, 4))
    gain[m:, :] = [[-0.05, 0.0, -0.1, 0.0], [0.0, -0.02, 0.0, -0.08]]
    delta = np.array([[0.0, 0.0, 3.0, -1.5], [0.0, 0.0, -2.0, 0.5]])
    r = np.tile([[0.5, -0.3], [-1.0, 0.2]], (80, 1, 1))
    e = euler_plant_error(model, ref, gain, delta,
                          np.array([[0.1, -0.2, 0.0, 0.0], [-0.4, 0.3, 0.5, -0.1]]), r)
    predicted = e[1:-1] @ (ref.F + gain).T
    np.testing.assert_allclose(e[2:], predicted, atol=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(ref.F + gain))) < 1.0


@pytest.mark.parametrize("T", [0.04, 0.1, 0.4])
def test_first_order_reduces_to_paper_closed_form(T: float) -> None:
    """f = 0, B = 1, K = 0, exact a = e^{−T}:
    u(k) = u(k−1) − [x(k) − x(k−1)]/T + (1 − a)[r(k) − x(k)]/T, in each of 4 rows."""
    model = ControlAffineModel(f=np.zeros_like, B=lambda x: np.ones((x.shape[0], 1, 1)))
    ref = LinearReference.first_order(1.0, period=T, discretization="exact")
    a = np.exp(-T)
    ctrl = DiscreteTDC(model, ref)
    ctrl.reset(4)
    rng = np.random.default_rng(3)
    xs, rs = rng.normal(size=(30, 4, 1)), rng.normal(size=(30, 4, 1))
    us = np.array([ctrl.step(x, r) for x, r in zip(xs, rs, strict=True)])
    closed = us[:-1] - (xs[1:] - xs[:-1]) / T + (1 - a) * (rs[1:] - xs[1:]) / T
    np.testing.assert_allclose(us[1:], closed, rtol=1e-12, atol=1e-12)


def test_closed_form_pinv_equals_least_squares() -> None:
    """The manipulator form's B⁺ = [0 D] is the least-squares solution for B = [0; D⁻¹];
    a row whose B is not finite gets NaN from least squares and leaves the others alone."""
    D = np.array([[[3.0, 0.4], [0.4, 1.5]], [[1.0, -0.2], [-0.2, 0.5]],
                  [[2.0, 0.0], [0.0, 4.0]]])
    B = np.concatenate([np.zeros((3, 2, 2)), np.linalg.inv(D)], axis=1)
    closed = ControlAffineModel(f=np.zeros_like, B=lambda x: B,
                                pinv=lambda x: np.concatenate([np.zeros((3, 2, 2)), D], axis=2))
    lstsq = ControlAffineModel(f=np.zeros_like, B=lambda x: B)
    rho = np.array([[0.3, -2.0, 1.0, 0.5], [0.0, 0.0, -1.0, 2.0], [1.0, 1.0, 1.0, 1.0]])
    x = np.zeros((3, 4))
    np.testing.assert_allclose(closed.solve(x, B, rho), lstsq.solve(x, B, rho), atol=1e-12)
    broken = B.copy()
    broken[1, 3, 0] = np.nan
    u = lstsq.solve(x, broken, rho)
    assert np.all(np.isnan(u[1]))
    np.testing.assert_array_equal(u[[0, 2]], lstsq.solve(x, B, rho)[[0, 2]])


def test_solve_respects_the_input_bounds() -> None:
    model = ControlAffineModel(f=np.zeros_like, B=lambda x: np.ones((x.shape[0], 1, 1)),
                               u_min=np.array([-1.0]), u_max=np.array([2.0]))
    rho = np.array([[-5.0], [0.5], [7.0], [np.nan]])
    np.testing.assert_array_equal(model.solve(rho, model.B(rho), rho),
                                  [[-1.0], [0.5], [2.0], [np.nan]])


def test_antiwindup_freezes_the_integral_only_while_pushing_into_the_bound() -> None:
    """Per element: free, saturated with e pushing out (frozen), saturated with e pulling
    back (integrates), at the lower bound pushing out (frozen), NaN (no raise)."""
    e = np.array([[1.0, 1.0, -1.0, -1.0, np.nan]])
    base = np.array([[0.0, 5.0, 5.0, -5.0, 0.0]])
    integral = np.full((1, 5), 0.5)
    u, kept = saturate_with_antiwindup(base, e, np.ones(5), integral, 0.1, -2.0, 2.0)
    np.testing.assert_array_equal(u, [[0.6, 2.0, 2.0, -2.0, np.nan]])
    np.testing.assert_array_equal(kept, [[0.6, 0.5, 0.4, 0.5, np.nan]])


def test_finite_difference_state_feeds_velocity_differences() -> None:
    seen = []

    class Spy:
        period = 0.1
        channels: Mapping[str, tuple[str, ...]] = MappingProxyType({})
        diagnostics: Mapping[str, np.ndarray] = MappingProxyType({})

        def reset(self, n: int) -> None:
            seen.append(n)

        def step(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
            seen.append(y.copy())
            return np.zeros((y.shape[0], 1))

    ctrl = FiniteDifferenceState(Spy())
    ctrl.reset(2)
    for q in ([1.0, 0.0], [1.5, -1.0], [1.25, -1.0]):
        ctrl.step(np.array(q)[:, None], np.zeros((2, 1)))
    assert seen[:2] == [1, 2]
    np.testing.assert_allclose(seen[2:], [[[1.0, 0.0], [0.0, 0.0]],
                                          [[1.5, 5.0], [-1.0, -10.0]],
                                          [[1.25, -2.5], [-1.0, 0.0]]])


def _nonlinear_model(pinv: bool) -> ControlAffineModel:
    """nx = 4, p = 2, B(x) state dependent; bounds that some rows hit."""
    def pinv_of(x: np.ndarray) -> np.ndarray:  # [0  B₂⁻¹], B₂⁻¹ by the 2×2 adjugate
        (a, b), (c, d) = _coupled_input(x)[:, 2:].transpose(1, 2, 0)
        inverse = np.array([[d, -b], [-c, a]]) / (a * d - b * c)
        return np.concatenate([np.zeros((x.shape[0], 2, 2)), inverse.transpose(2, 0, 1)],
                              axis=2)
    return ControlAffineModel(
        f=lambda x: np.concatenate([x[:, 2:], -0.5 * np.sin(x[:, :2])], axis=1),
        B=_coupled_input, pinv=pinv_of if pinv else None,
        u_min=np.array([-3.0, -2.0]), u_max=np.array([3.0, 2.5]))


def _measurements(rng: np.random.Generator, shape: tuple[int, int, int]) -> np.ndarray:
    """Random walks of differing scales per row; row 1 NaN from k = 6, row 3 inf at k = 9."""
    steps = rng.normal(size=shape) * np.geomspace(0.01, 3.0, shape[1])[None, :, None]
    y = np.cumsum(steps, axis=0)
    y[6:, 1] = np.nan
    y[9, 3, 0] = np.inf
    return y


@pytest.mark.parametrize("pinv", [True, False], ids=["closed_form", "least_squares"])
def test_discrete_tdc_rows_are_independent(pinv: bool) -> None:
    rng = np.random.default_rng(7)
    ref = LinearReference.second_order([2.0, 3.0], [0.9, 1.2], period=0.02,
                                       discretization="exact")
    gain = np.zeros((4, 4))
    gain[2:] = -0.05 * np.eye(4)[2:]  # inside range(B): the velocity rows
    ctrl = DiscreteTDC(_nonlinear_model(pinv), ref, gain)
    y = _measurements(rng, (25, 6, 4))
    r = rng.normal(size=(25, 6, 2))
    u = assert_rows_independent(ctrl, y, r)
    assert np.any(u == 3.0) and np.any(np.abs(u) < 2.0)  # both branches of the bounds
    assert np.all(np.isnan(u[7:, 1])) and np.all(np.isfinite(u[:, [0, 2, 4, 5]]))


def test_finite_difference_dt_tdc_rows_are_independent() -> None:
    rng = np.random.default_rng(8)
    ref = LinearReference.second_order([2.0, 2.0], 2.0, period=0.05,
                                       discretization="euler")
    ctrl = FiniteDifferenceState(DiscreteTDC(_nonlinear_model(True), ref))
    assert_rows_independent(ctrl, _measurements(rng, (25, 7, 2)), rng.normal(size=(25, 7, 2)))


def test_reset_sets_the_batch_size_and_defines_the_diagnostics() -> None:
    ref = LinearReference.first_order(1.0, period=0.1, discretization="exact")
    ctrl = DiscreteTDC(ControlAffineModel(f=np.zeros_like,
                                          B=lambda x: np.ones((x.shape[0], 1, 1))), ref)
    ctrl.reset(3)
    np.testing.assert_array_equal(ctrl.diagnostics["delta_hat"], np.zeros((3, 1)))
    assert ctrl.step(np.ones((3, 1)), np.ones((3, 1))).shape == (3, 1)
    ctrl.reset(5)
    assert ctrl.step(np.ones((5, 1)), np.ones((5, 1))).shape == (5, 1)
    assert ctrl.diagnostics["delta_hat"].shape == (5, 1)
