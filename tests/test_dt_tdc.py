"""The discrete-time TDC behaves as the paper's theory says (eqs 2–6)."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin.controllers.base import ControlAffineModel
from dtdc_twin.controllers.dt_tdc import DiscreteTDC, FiniteDifferenceState
from dtdc_twin.reference import LinearReference


def euler_plant_error(model: ControlAffineModel, ref: LinearReference, gain: np.ndarray,
                      delta: np.ndarray, x0: np.ndarray, r: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Closes DT-TDC on the Euler model x(k+1) = x + T[f + B u + δ] itself, δ constant.

    Returns the error e(k) = x(k) − x_d(k) and the controller's x_d, for k = 0 … N.
    """
    T = ref.period
    ctrl = DiscreteTDC(model, ref, gain)
    x, x_d = x0.copy(), x0.copy()
    errors = []
    for rk in r:
        errors.append(x - x_d)
        u = ctrl.step(x, rk)
        x = x + T * (model.f(x) + model.B(x) @ u + delta)
        x_d = ref.F @ x_d + ref.G @ rk
    return np.array(errors), x_d


def test_scalar_designed_error_dynamics() -> None:
    """n = p = 1: e(k+1) = (F + K) e(k) exactly from the second sample on."""
    model = ControlAffineModel(f=lambda x: np.array([np.sin(x[0])]),
                               B=lambda x: np.array([[2.0 + np.cos(x[0])]]))
    ref = LinearReference.first_order(0.5, period=0.05, discretization="exact")
    gain = np.array([[-0.3]])
    r = np.ones((60, 1))
    e, _ = euler_plant_error(model, ref, gain, np.array([0.7]), np.array([0.2]), r)
    # the first sample has no δ estimate yet (δ(−1) = 0): start the check at k = 1
    predicted = e[1:-1] @ (ref.F + gain).T
    np.testing.assert_allclose(e[2:], predicted, atol=1e-12)
    assert np.abs(e[1]).max() > 1e-3  # the first step really did carry an error


def test_multi_state_designed_error_dynamics_with_fewer_inputs() -> None:
    """n = 4, p = 2 (a double integrator per axis, coupled B): exact designed dynamics
    when δ and the reference lie in range(B) and K acts on the velocity block."""
    m = 2
    B2 = lambda x: np.array([[1.0 + 0.2 * np.cos(x[0]), 0.1], [0.1, 0.8]])  # noqa: E731
    model = ControlAffineModel(
        f=lambda x: np.concatenate([x[m:], -0.5 * np.sin(x[:m])]),
        B=lambda x: np.vstack([np.zeros((m, m)), B2(x)]))
    ref = LinearReference.second_order([2.0, 3.0], [0.9, 1.2], period=0.02,
                                       discretization="euler")
    gain = np.zeros((4, 4))
    gain[m:, :] = [[-0.05, 0.0, -0.1, 0.0], [0.0, -0.02, 0.0, -0.08]]
    delta = np.array([0.0, 0.0, 3.0, -1.5])
    r = np.tile([0.5, -0.3], (80, 1))
    e, _ = euler_plant_error(model, ref, gain, delta, np.array([0.1, -0.2, 0.0, 0.0]), r)
    predicted = e[1:-1] @ (ref.F + gain).T
    np.testing.assert_allclose(e[2:], predicted, atol=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(ref.F + gain))) < 1.0


@pytest.mark.parametrize("T", [0.04, 0.1, 0.4])
def test_first_order_reduces_to_paper_closed_form(T: float) -> None:
    """f = 0, B = 1, K = 0, exact a = e^{−T}:
    u(k) = u(k−1) − [x(k) − x(k−1)]/T + (1 − a)[r(k) − x(k)]/T."""
    model = ControlAffineModel(f=lambda x: np.zeros(1), B=lambda x: np.ones((1, 1)))
    ref = LinearReference.first_order(1.0, period=T, discretization="exact")
    a = np.exp(-T)
    ctrl = DiscreteTDC(model, ref)
    rng = np.random.default_rng(3)
    xs, rs = rng.normal(size=30), rng.normal(size=30)
    us = [ctrl.step(np.array([x]), np.array([r]))[0] for x, r in zip(xs, rs, strict=True)]
    for k in range(1, 30):
        closed = us[k - 1] - (xs[k] - xs[k - 1]) / T + (1 - a) * (rs[k] - xs[k]) / T
        assert us[k] == pytest.approx(closed, rel=1e-12, abs=1e-12)


def test_closed_form_pinv_equals_least_squares() -> None:
    """The manipulator form's B⁺ = [0 D] is the least-squares solution for B = [0; D⁻¹]."""
    D = np.array([[3.0, 0.4], [0.4, 1.5]])
    B = lambda x: np.vstack([np.zeros((2, 2)), np.linalg.inv(D)])  # noqa: E731
    closed = ControlAffineModel(f=lambda x: np.zeros(4), B=B,
                                pinv=lambda x: np.hstack([np.zeros((2, 2)), D]))
    lstsq = ControlAffineModel(f=lambda x: np.zeros(4), B=B)
    rho = np.array([0.3, -2.0, 1.0, 0.5])
    x = np.zeros(4)
    np.testing.assert_allclose(closed.solve(x, B(x), rho), lstsq.solve(x, B(x), rho),
                               atol=1e-12)


def test_finite_difference_state_feeds_velocity_differences() -> None:
    seen = []

    class Spy(DiscreteTDC):
        def step(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
            seen.append(y.copy())
            return np.zeros(1)

    model = ControlAffineModel(f=lambda x: np.zeros(2),
                               B=lambda x: np.array([[0.0], [1.0]]))
    ref = LinearReference.second_order(1.0, 1.0, period=0.1, discretization="euler")
    ctrl = FiniteDifferenceState(Spy(model, ref))
    for q in (1.0, 1.5, 1.25):
        ctrl.step(np.array([q]), np.zeros(1))
    np.testing.assert_allclose(seen, [[1.0, 0.0], [1.5, 5.0], [1.25, -2.5]])
