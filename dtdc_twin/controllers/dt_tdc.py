"""The paper's discrete-time Time Delay Control (DT-TDC), general form (Vidolov, §3)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from dtdc_twin.controllers.base import ControlAffineModel, Matrix, Vector
from dtdc_twin.reference import LinearReference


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

    Args:
      model: the a-priori design model (f, B, optional closed-form B⁺ and input bounds).
      reference: the desired dynamics (F, G) at the control period T.
      gain: the error feedback K, (n, n); zero by default (allowed when F is stable).
    """

    def __init__(self, model: ControlAffineModel, reference: LinearReference,
                 gain: ArrayLike | None = None) -> None:
        n = reference.n_states
        self.model = model
        self.reference = reference
        self.period = reference.period
        self.gain: Matrix = np.zeros((n, n)) if gain is None else np.asarray(gain, float)
        if self.gain.shape != (n, n):
            raise ValueError(f"gain must be ({n}, {n}), got {self.gain.shape}")
        self._F_minus_I = reference.F - np.eye(n)
        self._feedback = bool(np.any(self.gain))
        self.reset()

    def reset(self) -> None:
        self._x_prev: Vector | None = None
        self._drift_prev: Vector | None = None  # f_{k−1} + B_{k−1} u_{k−1}
        self._x_d: Vector | None = None
        self._delta = np.zeros(self.reference.n_states)

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k) from the full state x(k) = y, (n,), and the reference input r(k), (m,)."""
        x, T = y, self.period
        if self._x_prev is not None and self._drift_prev is not None:
            self._delta = (x - self._x_prev) / T - self._drift_prev
        if self._x_d is None:
            self._x_d = x.copy()
        f, B = self.model.f(x), self.model.B(x)
        target = self._F_minus_I @ x + self.reference.G @ r
        if self._feedback:
            target += self.gain @ (x - self._x_d)
        rho = target / T - f - self._delta
        u = self.model.solve(x, B, rho)
        self._x_prev = x.copy()
        self._drift_prev = f + B @ u
        self._x_d = self.reference.F @ self._x_d + self.reference.G @ r
        return u

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``delta_hat``: δ(k−1), the estimate used at this sample, (n,)."""
        return {"delta_hat": self._delta}


class FiniteDifferenceState:
    """Feeds a state-feedback controller from position measurements only.

    x(k) = (q(k), [q(k) − q(k−1)]/T): velocities are first-order differences of the
    sampled positions (paper §4); at the first sample the velocity is taken as zero (the
    machine starts at rest, assumed).

    Args:
      inner: a controller of the state (q, q̇), e.g. `DiscreteTDC`.
    """

    def __init__(self, inner: DiscreteTDC) -> None:
        self.inner = inner
        self.period = inner.period
        self.reset()

    def reset(self) -> None:
        self.inner.reset()
        self._q_prev: Vector | None = None

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k) from positions q(k) = y, (m,), and r(k)."""
        v = np.zeros_like(y) if self._q_prev is None else (y - self._q_prev) / self.period
        self._q_prev = y.copy()
        return self.inner.step(np.concatenate([y, v]), r)

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        return self.inner.diagnostics
