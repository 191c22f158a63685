"""Continuous-time TDC (Youcef-Toumi & Ito) and its naive discretization (paper §1)."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Literal

import numpy as np

from dtdc_twin.controllers.base import ControlAffineModel, Vector
from dtdc_twin.reference import LinearReference
from dtdc_twin.rows import rows_times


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

    Steps n simulations at once (rows of x, r, u). The past lives in ring buffers: x(k−N−1)
    … x(k−1) in N + 1 slots of (n, nx), x(j) at slot j mod (N + 1), and u(k−N) … u(k−1) in
    N slots of (n, p), u(j) at slot j mod N.

    Args:
      model: the a-priori design model.
      reference: gives the continuous A_m, B_m (and h = reference.period).
      delay_samples: N = L/h ≥ 1.
      derivative: "forward" or "backward", as above.
    """

    channels: Mapping[str, tuple[str, ...]] = MappingProxyType({})
    """``delta_hat`` has the state's size: its channels are the design model's states."""

    def __init__(self, model: ControlAffineModel, reference: LinearReference,
                 delay_samples: int, derivative: Literal["forward", "backward"]) -> None:
        if delay_samples < 1:
            raise ValueError(f"delay_samples must be >= 1, got {delay_samples}")
        if derivative not in ("forward", "backward"):
            raise ValueError(f"derivative must be 'forward' or 'backward', got {derivative!r}")
        self.model = model
        self.reference = reference
        self.period = reference.period
        self.delay_samples = delay_samples
        self.derivative = derivative
        self._law = np.hstack([reference.A, reference.B])
        self._law.setflags(write=False)
        self.reset(1)

    def reset(self, n: int) -> None:
        """Forget the past; n simulations from now on."""
        self._k = 0
        self._x: Vector | None = None  # (N + 1, n, nx), filled at the first sample
        self._u: Vector | None = None  # (N, n, p)
        self._h_hat = np.zeros((n, self.reference.n_states))

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k), (n, p), from the states x(k) = y, (n, nx), and r(k), (n, m)."""
        x, h, N, k = y, self.period, self.delay_samples, self._k
        if self._x is None or self._u is None:
            self._x = np.repeat(x[None], N + 1, axis=0)
            self._u = np.zeros((N, *self.model.B(x).shape[::2]))
        x_delayed = self._x[(k + 1) % (N + 1)]  # x(k−N)
        if self.derivative == "forward":  # [x(k−N+1) − x(k−N)]/h
            x_dot = ((x if N == 1 else self._x[(k + 2) % (N + 1)]) - x_delayed) / h
        else:  # [x(k−1) − x(k−2)]/h
            x_dot = (self._x[(k - 1) % (N + 1)] - self._x[(k - 2) % (N + 1)]) / h
        u_delayed = self._u[k % N]
        self._h_hat = (x_dot - self.model.f(x_delayed)
                       - rows_times(self.model.B(x_delayed), u_delayed))
        rho = (rows_times(self._law, np.concatenate([x, r], axis=1))
               - self.model.f(x) - self._h_hat)
        u = self.model.solve(x, self.model.B(x), rho)
        self._x[k % (N + 1)] = x
        self._u[k % N] = u
        self._k = k + 1
        return u

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``delta_hat``: ĥ(t), the delayed estimate of the unknown dynamics, (n, nx)."""
        return {"delta_hat": self._h_hat}
