"""The designed error feedback K: on a plant equal to the design model the closed loop has
exactly the poles asked for (fitted from the simulated error), and K stays in range(B)."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import assemble
from dtdc_twin.controllers.base import ControlAffineModel
from dtdc_twin.controllers.dt_tdc import DiscreteTDC, FiniteDifferenceState
from dtdc_twin.controllers.error_design import input_range, place_error_poles
from dtdc_twin.errors import ParameterError, ScenarioError
from dtdc_twin.machines.excavator.characteristic import SHIPPED, ValveCharacteristic
from dtdc_twin.machines.excavator.controllers import velocity_design_model
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.reference import LinearReference

ARM = SCENARIOS_DIR / "two_link" / "fig3_dt_tdc_0kg.yaml"


def _arm_like_model() -> ControlAffineModel:
    """nx = 4, p = 2: a pendulum-like drift and a pose-dependent, coupled B = [0; B₂(x)]."""
    def B(x: np.ndarray) -> np.ndarray:
        out = np.zeros((x.shape[0], 4, 2))
        out[:, 2:] = [[1.0, 0.1], [0.1, 0.8]]
        out[:, 2, 0] += 0.2 * np.cos(x[:, 0])
        return out
    return ControlAffineModel(
        f=lambda x: np.concatenate([x[:, 2:], -0.5 * np.sin(x[:, :2])], axis=1), B=B)


def fitted_poles(error: np.ndarray, order: int) -> np.ndarray:
    """The roots of the AR polynomial that a scalar error sequence (N,) follows,
    e(k+n) + a₁ e(k+n−1) + … + a_n e(k) = 0, fitted by least squares."""
    rows = np.array([error[k:k + order][::-1] for k in range(len(error) - order)])
    coefficients, *_ = np.linalg.lstsq(rows, -error[order:], rcond=None)
    return np.sort(np.roots(np.concatenate([[1.0], coefficients])).real)


def closed_loop_errors(model: ControlAffineModel, ref: LinearReference, gain: np.ndarray,
                       positions_only: bool, kick: int = 10, steps: int = 40) -> np.ndarray:
    """The error x − x_d of DT-TDC closed on the design model itself, reference at rest,
    the unknown δ constant but for a jump at sample `kick`: (steps, nx).

    Full state: x(k+1) = x + T[f + Bu + δ] (Euler, eq 1). Positions only: the velocity rows
    as Euler's, the positions integrating them, q(k+1) = q + T v(k+1), so that the first
    differences the controller takes are exactly v.
    """
    T, nx, m = ref.period, ref.n_states, ref.n_inputs
    inner = DiscreteTDC(model, ref, gain)
    ctrl = FiniteDifferenceState(inner) if positions_only else inner
    ctrl.reset(1)
    x = np.zeros((1, nx))
    x[0, :m] = np.linspace(0.3, -0.2, m)
    x_d = x.copy()
    r = x[:, :m].copy()  # at rest where it starts
    errors = []
    for k in range(steps):
        delta = np.zeros((1, nx))
        delta[0, nx - m:] = [0.4, -0.7][:m] if k < kick else [-1.1, 0.5][:m]
        errors.append((x - x_d)[0])
        u = ctrl.step(x[:, :m] if positions_only else x, r)
        drift = model.f(x) + (model.B(x) @ u[:, :, None])[:, :, 0] + delta
        if positions_only:
            v = x[:, m:] + T * drift[:, m:]
            x = np.concatenate([x[:, :m] + T * v, v], axis=1)
        else:
            x = x + T * drift
        x_d = x_d @ ref.F.T + r @ ref.G.T
    return np.array(errors)


@pytest.mark.parametrize("positions_only", [False, True], ids=["full_state", "differences"])
def test_closed_loop_on_the_design_model_has_the_requested_poles(positions_only: bool
                                                                  ) -> None:
    ref = LinearReference.second_order([2.0, 3.0], [2.0, 1.2], period=0.05,
                                       discretization="euler")
    model = _arm_like_model()
    poles = [[0.7, 0.7], [0.8, 0.55]]
    gain = place_error_poles(ref, input_range(model, 4), poles, positions_only, ("q1", "q2"))
    assert np.all(gain[:2] == 0.0)  # inside range(B): the velocity rows only
    e = closed_loop_errors(model, ref, gain, positions_only)
    assert np.abs(e[11]).max() > 1e-4  # the jump of δ did kick the error
    for j, wanted in enumerate(poles):
        np.testing.assert_allclose(fitted_poles(e[12:, j], 2), np.sort(wanted), atol=1e-5)
    if not positions_only:  # and the error follows e(k+1) = (F + K) e(k) exactly
        np.testing.assert_allclose(e[12:], e[11:-1] @ (ref.F + gain).T, atol=1e-12)


def test_the_paper_law_k0_keeps_the_reference_poles_and_the_design_moves_them() -> None:
    """K = 0: the error decays at the reference's own poles (those of F); the design puts
    them where asked, here far faster than the reference's slow pole."""
    ref = LinearReference.second_order(2.0, 2.0, period=0.05, discretization="euler")
    model = ControlAffineModel(f=lambda x: np.concatenate([x[:, 1:], -np.sin(x[:, :1])], 1),
                               B=lambda x: np.broadcast_to([[[0.0], [2.0]]], (x.shape[0], 2, 1)))
    paper = closed_loop_errors(model, ref, np.zeros((2, 2)), False)
    np.testing.assert_allclose(fitted_poles(paper[12:, 0], 2),
                               np.sort(np.linalg.eigvals(ref.F).real), atol=1e-6)
    gain = place_error_poles(ref, input_range(model, 2), [[0.6, 0.6]], False, ("q",))
    designed = closed_loop_errors(model, ref, gain, False)
    np.testing.assert_allclose(fitted_poles(designed[12:, 0], 2), [0.6, 0.6], atol=1e-5)
    assert np.abs(designed[30:]).max() < 0.05 * np.abs(paper[30:]).max()


def test_first_order_channels_get_one_pole_each() -> None:
    """Eq (16)'s model, v(k+1) = w + Tδ per cylinder: e(k+1) = (a + K) e(k) per cylinder."""
    ref = LinearReference.first_order(0.04, period=0.02, discretization="exact")
    ref3 = LinearReference.first_order([0.04] * 3, period=0.02, discretization="exact")
    model = velocity_design_model(ValveCharacteristic.load(SHIPPED), 0.02)
    poles = [[0.3], [0.0], [-0.2]]
    gain = place_error_poles(ref3, input_range(model, 3), poles, False,
                             ("boom", "stick", "bucket"))
    np.testing.assert_allclose(np.diag(gain), np.array(poles)[:, 0] - ref.F[0, 0], atol=1e-12)
    np.testing.assert_array_equal(gain, np.diag(np.diag(gain)))


def test_requested_poles_that_cannot_be_had_are_refused() -> None:
    ref = LinearReference.second_order([2.0, 2.0], 2.0, period=0.05, discretization="euler")
    basis = input_range(_arm_like_model(), 4)
    with pytest.raises(ParameterError, match=r"^error_poles: channel q2: poles must lie in "
                       r"\(−1, 1\) \(a stable error\), got \[1\.2, 0\.5\]$"):
        place_error_poles(ref, basis, [[0.7, 0.7], [1.2, 0.5]], False, ("q1", "q2"))
    with pytest.raises(ParameterError, match=r"^error_poles: channel q1 has 2 error states: "
                       r"give 2 poles, got 3$"):
        place_error_poles(ref, basis, [[0.7, 0.7, 0.7], [0.5, 0.5]], True, ("q1", "q2"))
    position_input = np.eye(4)[:, :2]  # an input on the positions, not the velocities
    with pytest.raises(ParameterError, match=r"velocity rows"):
        place_error_poles(ref, position_input, [[0.7, 0.7]] * 2, True, ("q1", "q2"))
    with pytest.raises(ParameterError, match=r"^error_poles: channel q1: the input cannot "
                       r"move every error state"):
        place_error_poles(ref, np.zeros((4, 0)), [[0.7, 0.7]] * 2, False, ("q1", "q2"))


def test_a_gain_outside_range_b_is_refused_not_cut() -> None:
    """A scalar K = k·I on the arm puts k on the position rows, which u = B⁺ρ drops."""
    sc = scenario.load(ARM, ["controller.gain=-0.2"])
    with pytest.raises(ScenarioError, match=r"^--set controller\.gain=-0\.2: controller\.gain: "
                       r"the rows q1, q2 of K lie outside range\(B\) and cannot act"):
        assemble(sc, str(ARM))
    with pytest.raises(ParameterError, match=r"^gain: the rows x1 of K lie outside"):
        DiscreteTDC(ControlAffineModel(f=np.zeros_like, B=lambda x: np.broadcast_to(
            [[[0.0], [1.0]]], (x.shape[0], 2, 1))),
            LinearReference.second_order(1.0, 1.0, 0.1, "euler"), np.eye(2))


@pytest.mark.parametrize(("override", "expected"), [
    ("controller.error_poles=[0.7, 0.7]", [[0.7, 0.7], [0.7, 0.7]]),
    ("controller.error_poles=[[0.8, 0.7], [0.6, 0.5]]", [[0.8, 0.7], [0.6, 0.5]]),
    ("controller.error_bandwidth=[5.0, 8.0]",
     [[np.exp(-0.25)] * 2, [np.exp(-0.4)] * 2]),
])
def test_arm_scenarios_design_k_for_differences(override: str, expected: list) -> None:
    """The arm measures angles only: K gives the requested poles to the loop with
    v = Δq/T, i.e. velocity rows a = −(1 − p₁)(1 − p₂)/T, b = p₁p₂ (F + K per joint)."""
    sc = scenario.load(ARM, [override])
    controller = assemble(sc, str(ARM)).controller
    assert isinstance(controller, FiniteDifferenceState)
    inner = controller.inner
    assert isinstance(inner, DiscreteTDC)
    closed = inner.reference.F + inner.gain
    T = sc.period
    for j, (p1, p2) in enumerate(expected):
        np.testing.assert_allclose(closed[2 + j, [j, 2 + j]],
                                   [-(1 - p1) * (1 - p2) / T, p1 * p2], atol=1e-9)
    assert np.all(inner.gain[:2] == 0.0)


@pytest.mark.parametrize(("override", "message"), [
    ("controller.error_poles=[0.7]", r"controller\.error_poles: channel q1 has 2 error "
     r"states: give 2 poles, got 1"),
    ("controller.error_poles=[[0.7, 0.7]]", r"controller\.error_poles: needs the poles of 2 "
     r"channels \(q1, q2\), got 1"),
    ("controller.error_bandwidth=-3", r"controller\.error_bandwidth: must be positive"),
    ("controller={kind: dt_tdc, gain: 0.1, error_poles: [0.5, 0.5]}",
     r"controller\.error_poles: give one of gain, error_poles, error_bandwidth"),
])
def test_bad_error_designs_are_one_line_errors(override: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        assemble(scenario.load(ARM, [override]), str(ARM))
