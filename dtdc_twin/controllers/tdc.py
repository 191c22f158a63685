"""Continuous-time TDC (Youcef-Toumi & Ito) and its naive discretization (paper §1)."""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from typing import Literal

import numpy as np

from dtdc_twin.controllers.base import ControlAffineModel, Vector
from dtdc_twin.reference import LinearReference


class TimeDelayControl:
    """TDC with time delay L = N·h for ẋ = f(x) + B(x)u + h(x, t):

        ĥ(t) = ẋ(t − L) − f(x(t − L)) − B(x(t − L)) u(t − L)
        u(t) = B(x)⁺ [A_m x(t) + B_m r(t) − f(x(t)) − ĥ(t)]

    so that ẋ = A_m x + B_m r + h(t) − h(t − L): the reference model (A_m, B_m) is imposed on
    the state. For the paper's plant (f = 0, B = 1, A_m = −1, B_m = 1) this is
    u(t) = u(t−L) − ẋ(t−L) − x(t) + r(t).

    The law runs at the sample period h; the delayed derivative comes from the stored samples:

    * ``derivative="forward"`` — ẋ(t−L) ≈ [x(k−N+1) − x(k−N)]/h, the mean slope over the
      interval during which u(k−N) was held: with h ≪ L this is the continuous law with its
      exact delayed derivative (the delay is what makes the derivative available);
    * ``derivative="backward"`` with N = 1 (T = L) — ẋ(t−L) ≈ [x(k−1) − x(k−2)]/L: the naive
      discretization u(k) = u(k−1) − [x(k−1) − x(k−2)]/L − x(k) + r(k), which diverges.

    Before the first N samples the past is taken as the initial state at rest with u = 0.

    Args:
      model: the a-priori design model.
      reference: gives the continuous A_m, B_m (and h = reference.period).
      delay_samples: N = L/h ≥ 1.
      derivative: "forward" or "backward", as above.
    """

    def __init__(self, model: ControlAffineModel, reference: LinearReference,
                 delay_samples: int, derivative: Literal["forward", "backward"]) -> None:
        if delay_samples < 1:
            raise ValueError(f"delay_samples must be >= 1, got {delay_samples}")
        self.model = model
        self.reference = reference
        self.period = reference.period
        self.delay_samples = delay_samples
        self.derivative = derivative
        self.reset()

    def reset(self) -> None:
        # x(k−N−1) … x(k−1) and u(k−N) … u(k−1), oldest first; filled at the first sample.
        self._x: deque[Vector] = deque(maxlen=self.delay_samples + 1)
        self._u: deque[Vector] = deque(maxlen=self.delay_samples)
        self._h_hat = np.zeros(self.reference.n_states)

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k) from the state x(k) = y, (n,), and r(k), (m,)."""
        x, h = y, self.period
        if not self._x:
            self._x.extend([x.copy()] * (self.delay_samples + 1))
            p = self.model.B(x).shape[1]
            self._u.extend([np.zeros(p)] * self.delay_samples)
        history = [*self._x, x]  # x(k−N−1) … x(k)
        x_delayed = history[1]  # x(k−N)
        if self.derivative == "forward":
            x_dot = (history[2] - history[1]) / h
        else:
            x_dot = (history[-2] - history[-3]) / h
        u_delayed = self._u[0]
        self._h_hat = (x_dot - self.model.f(x_delayed)
                       - self.model.B(x_delayed) @ u_delayed)
        rho = self.reference.A @ x + self.reference.B @ r - self.model.f(x) - self._h_hat
        u = self.model.solve(x, self.model.B(x), rho)
        self._x.append(x.copy())
        self._u.append(u)
        return u

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``delta_hat``: ĥ(t), the delayed estimate of the unknown dynamics, (n,)."""
        return {"delta_hat": self._h_hat}
