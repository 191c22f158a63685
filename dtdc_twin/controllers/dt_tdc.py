"""The paper's discrete-time Time Delay Control (DT-TDC), general form (Vidolov, §3)."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike

from dtdc_twin.controllers.base import ControlAffineModel, Controller, Matrix, Vector
from dtdc_twin.reference import LinearReference
from dtdc_twin.rows import rows_times


class DiscreteTDC:
    """DT-TDC for ẋ = f(x) + B(x)u + η, x ∈ Rⁿ, u ∈ Rᵖ, designed on the Euler model.

    Euler model with the lumped unknown δ (eq 1):  x(k+1) = x(k) + T[f_k + B_k u_k + δ(k)].
    The previous δ is computable from the measurements (eq 2):

        T·δ(k−1) = x(k) − x(k−1) − T·[f_{k−1} + B_{k−1} u_{k−1}]

    and predicts the next one, δ̂(k) = δ(k−1) (eq 3). With the desired trajectory
    x_d(k+1) = F x_d(k) + G r(k) and e = x − x_d, asking x̂(k+1) − x_d(k+1) = (F + K) e(k):

        ρ_k = [K e(k) + (F − I) x(k) + G r(k)] / T − f_k − δ(k−1)          (eq 6)
        u_k = B_k⁺ ρ_k                                                     (eq 5)

    so that e(k+1) = (F + K) e(k) + ε(k), ε from the part of ρ outside range(B) and from
    T·BB⁺(δ(k) − δ(k−1)). At the first sample δ(−1) = 0 and x_d(0) = x(0) (assumed).

    Steps n simulations at once (rows of x, r, u); they share K, F, G and the model. The
    bracket of eq 6 over T and the next x_d come from one product per row,

        [(K e + (F − I) x + G r)/T;  F x_d + G r]
            = [[(F − I + K)/T, −K/T, G/T], [0, F, G]] [x; x_d; r].

    Args:
      model: the a-priori design model (f, B, optional closed-form B⁺ and input bounds).
      reference: the desired dynamics (F, G) at the control period T.
      gain: the error feedback K, (nx, nx); zero by default (allowed when F is stable).
    """

    channels: Mapping[str, tuple[str, ...]] = MappingProxyType({})
    """``delta_hat`` has the state's size: its channels are the design model's states."""

    def __init__(self, model: ControlAffineModel, reference: LinearReference,
                 gain: ArrayLike | None = None) -> None:
        nx = reference.n_states
        self.model = model
        self.reference = reference
        self.period = reference.period
        self.gain: Matrix = np.zeros((nx, nx)) if gain is None else np.asarray(gain, float)
        if self.gain.shape != (nx, nx):
            raise ValueError(f"gain must be ({nx}, {nx}), got {self.gain.shape}")
        F, G, K, T = reference.F, reference.G, self.gain, self.period
        self._law = np.block([[(F - np.eye(nx) + K) / T, -K / T, G / T],
                              [np.zeros((nx, nx)), F, G]])
        self._law.setflags(write=False)
        self.reset(1)

    def reset(self, n: int) -> None:
        """Forget the past; n simulations from now on."""
        nx = self.reference.n_states
        self._first = True
        self._x_prev = np.zeros((n, nx))
        self._drift_prev = np.zeros((n, nx))  # f_{k−1} + B_{k−1} u_{k−1}
        self._x_d = np.zeros((n, nx))
        self._delta = np.zeros((n, nx))

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k), (n, p), from the full states x(k) = y, (n, nx), and the reference inputs
        r(k), (n, m)."""
        x, T, nx = y, self.period, self._x_d.shape[1]
        if self._first:
            self._first = False
            self._x_d = x.copy()
        else:
            self._delta = (x - self._x_prev) / T - self._drift_prev
        f, B = self.model.f(x), self.model.B(x)
        w = rows_times(self._law, np.concatenate([x, self._x_d, r], axis=1))
        rho = w[:, :nx] - f - self._delta
        u = self.model.solve(x, B, rho)
        self._x_prev = x.copy()
        self._drift_prev = f + rows_times(B, u)
        self._x_d = w[:, nx:]
        return u

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``delta_hat``: δ(k−1), the estimate used at this sample, (n, nx)."""
        return {"delta_hat": self._delta}


class FiniteDifferenceState:
    """Feeds a state-feedback controller from position measurements only.

    x(k) = (q(k), [q(k) − q(k−1)]/T): velocities are first-order differences of the
    sampled positions (paper §4); at the first sample the velocity is taken as zero (the
    machine starts at rest, assumed).

    Args:
      inner: a controller of the state (q, q̇), e.g. `DiscreteTDC`.
    """

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.period = inner.period
        self.channels = inner.channels
        self.reset(1)

    def reset(self, n: int) -> None:
        """Forget the past; n simulations from now on."""
        self.inner.reset(n)
        self._q_prev: Vector | None = None

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k), (n, p), from positions q(k) = y, (n, m), and r(k), (n, m)."""
        q_prev = y if self._q_prev is None else self._q_prev
        self._q_prev = y.copy()
        return self.inner.step(np.concatenate([y, (y - q_prev) / self.period], axis=1), r)

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        return self.inner.diagnostics
