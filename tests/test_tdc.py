"""Continuous TDC and its naive discretization (paper §1) against their closed forms."""

from __future__ import annotations

from typing import Literal

import numpy as np
import pytest

from dtdc_twin.controllers.base import ControlAffineModel
from dtdc_twin.controllers.tdc import TimeDelayControl
from dtdc_twin.reference import LinearReference
from tests.controller_batch import assert_rows_independent

#: the paper's example as the controllers see it: f = 0, B = 1
PAPER_MODEL = ControlAffineModel(f=np.zeros_like, B=lambda x: np.ones((x.shape[0], 1, 1)))


@pytest.mark.parametrize(("N", "derivative"), [(1, "backward"), (1, "forward"),
                                               (4, "forward"), (3, "backward")])
def test_paper_plant_closed_form(N: int, derivative: Literal["forward", "backward"]) -> None:
    """f = 0, B = 1, A_m = −1, B_m = 1: u(k) = u(k−N) − ẋ(k−N) − x(k) + r(k), with
    ẋ(k−N) = [x(k−N+1) − x(k−N)]/h (forward) or [x(k−1) − x(k−2)]/h (backward), the
    past before k = 0 at x(0) with u = 0; 4 rows at once."""
    h, n, steps = 0.01, 4, 30
    ref = LinearReference.first_order(1.0, period=h, discretization="exact")
    controller = TimeDelayControl(PAPER_MODEL, ref, N, derivative)
    controller.reset(n)
    rng = np.random.default_rng(2)
    xs, rs = rng.normal(size=(steps, n, 1)), rng.normal(size=(steps, n, 1))
    us = np.array([controller.step(x, r) for x, r in zip(xs, rs, strict=True)])

    def x_at(j: int) -> np.ndarray:
        return xs[max(j, 0)]

    for k in range(steps):
        u_delayed = us[k - N] if k >= N else np.zeros((n, 1))
        x_dot = ((x_at(k - N + 1) - x_at(k - N)) if derivative == "forward"
                 else (x_at(k - 1) - x_at(k - 2))) / h
        np.testing.assert_allclose(us[k], u_delayed - x_dot - xs[k] + rs[k],
                                   rtol=1e-12, atol=1e-9)


def test_delay_must_be_positive() -> None:
    ref = LinearReference.first_order(1.0, period=0.01, discretization="exact")
    with pytest.raises(ValueError, match="delay_samples must be >= 1, got 0"):
        TimeDelayControl(PAPER_MODEL, ref, 0, "forward")


@pytest.mark.parametrize(("N", "derivative"), [(1, "backward"), (5, "forward")])
def test_rows_are_independent(N: int, derivative: Literal["forward", "backward"]) -> None:
    """A nonlinear two-state model with bounded inputs; one row NaN from k = 4."""
    model = ControlAffineModel(
        f=lambda x: np.concatenate([x[:, 1:], -np.sin(x[:, :1])], axis=1),
        B=lambda x: np.concatenate([np.zeros((x.shape[0], 1, 1)),
                                    (1.5 + np.cos(x[:, :1]))[:, :, None]], axis=1),
        u_min=np.array([-4.0]), u_max=np.array([4.0]))
    ref = LinearReference.second_order(3.0, 0.8, period=0.01, discretization="exact")
    controller = TimeDelayControl(model, ref, N, derivative)
    rng = np.random.default_rng(9)
    y = np.cumsum(rng.normal(size=(24, 6, 2)) * np.geomspace(0.001, 0.5, 6)[None, :, None],
                  axis=0)
    y[4:, 3] = np.nan
    u = assert_rows_independent(controller, y, rng.normal(size=(24, 6, 1)))
    assert np.any(np.abs(u) == 4.0) and np.any(np.abs(u) < 4.0)
    assert np.all(np.isnan(u[4:, 3])) and np.all(np.isfinite(u[:, [0, 1, 2, 4, 5]]))
