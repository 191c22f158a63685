"""The first-order plant integrates ẋ = cos x + u + d(t) accurately between samples and
saturates its input at ±U_LIMIT."""

from __future__ import annotations

import numpy as np

from dtdc_twin.machines.first_order.plant import U_LIMIT, FirstOrderPlant
from dtdc_twin.signals import Step
from tests.helpers import FIRST_ORDER, run_file

ONE = np.ones(1, dtype=bool)


def _final(max_step: float, u: float = 0.3) -> float:
    d = Step(kind="step", time=0.27, final=0.5)
    plant = FirstOrderPlant([0.1], 0.1, d, d.breakpoints(), max_step, None)
    for _ in range(10):
        plant.advance(np.array([[u]]), ONE)
    return float(plant.tracked()[0, 0])


def test_default_step_agrees_with_a_fine_solution() -> None:
    assert abs(_final(5e-3) - _final(1e-4)) < 1e-9


def test_constant_input_matches_the_closed_form() -> None:
    """ẋ = cos x (u = d = 0): tan(x/2 + π/4) = tan(x0/2 + π/4)·eᵗ, for every simulation."""
    x0 = np.array([0.2, -0.4, 1.0])
    plant = FirstOrderPlant(x0, 1.3, None, (), 5e-3, None)
    plant.advance(np.zeros((3, 1)), np.ones(3, dtype=bool))
    expected = 2 * (np.arctan(np.tan(x0 / 2 + np.pi / 4) * np.exp(1.3)) - np.pi / 4)
    np.testing.assert_allclose(plant.tracked()[:, 0], expected, rtol=0, atol=1e-10)


def test_disturbance_step_inside_a_sample_is_honoured() -> None:
    """A step at t = 0.05 inside [0, 0.1] acts for exactly 0.05 s: x(0.1) − x_nod(0.1)
    equals the effect of d over its half of the sample (to first order, 0.5·0.05)."""
    d = Step(kind="step", time=0.05, final=0.5)
    with_d = FirstOrderPlant([0.0], 0.1, d, d.breakpoints(), 5e-3, None)
    plain = FirstOrderPlant([0.0], 0.1, None, (), 5e-3, None)
    for p in (with_d, plain):
        p.advance(np.array([[-1.0]]), ONE)  # u = −cos(0) keeps x near 0
    assert abs((with_d.tracked() - plain.tracked())[0, 0] - 0.025) < 1e-3


def test_sensor_lowpass_lags_the_state() -> None:
    plant = FirstOrderPlant([0.0], 0.2, None, (), 1e-3, filter_time_constant=0.05)
    plant.advance(np.zeros((1, 1)), ONE)
    assert 0 < plant.measure()[0, 0] < plant.tracked()[0, 0]


def test_an_inactive_simulation_is_not_advanced() -> None:
    plant = FirstOrderPlant([0.1, 0.2], 0.1, None, (), 5e-3, None)
    plant.advance(np.ones((2, 1)), np.array([True, False]))
    assert plant.tracked()[1, 0] == 0.2 and plant.tracked()[0, 0] > 0.1


def test_the_input_saturates_at_its_limit_which_the_paper_runs_never_reach() -> None:
    """u beyond ±U_LIMIT acts as u at the limit; inside it, u is applied as given (so the
    shipped runs, far inside, are unchanged by the limit)."""
    for sign in (1.0, -1.0):
        assert _final(5e-3, sign * 3 * U_LIMIT) == _final(5e-3, sign * U_LIMIT)
    assert _final(5e-3, 0.9 * U_LIMIT) != _final(5e-3, U_LIMIT)
    for path in sorted(FIRST_ORDER.glob("*.yaml")):
        _, trajectory = run_file(path)
        assert np.max(np.abs(trajectory["control"])) < U_LIMIT / 100, path.name
