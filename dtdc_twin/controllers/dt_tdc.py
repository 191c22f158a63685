"""The paper's discrete-time Time Delay Control (DT-TDC), general form (Vidolov, §3)."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from dtdc_twin.controllers.base import ControlAffineModel, Controller, Matrix, Vector
from dtdc_twin.controllers.error_design import acting_gain, input_range
from dtdc_twin.errors import ParameterError
from dtdc_twin.reference import LinearReference
from dtdc_twin.rows import rows_times


class ModelEstimator(Protocol):
    """Adapts parameters of the design model from the δ it leaves (an extra beyond the
    paper): after δ(k−1) is known, `update` changes the model in place; the DT-TDC then
    computes δ(k−1) again under the changed model, so that δ̂ and the model agree.

    Attributes:
      channels: diagnostic name → its channel names.
    """

    channels: Mapping[str, tuple[str, ...]]

    def reset(self, n: int) -> None:
        """The a-priori parameters again; n simulations."""

    def update(self, x: Vector, delta: Vector) -> None:
        """From the state x(k−1), (n, nx), and δ(k−1), (n, nx), under the current model."""

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """The estimates after the last update, name → (n, k)."""
        ...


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

    Only the part of K inside range(B) can act: B⁺K = B⁺PK with P = BB⁺, so the rows of the
    error outside range(B) keep the design model's own dynamics whatever K says. A K with a
    part outside range(B) (taken at x = 0, assumed the same everywhere) is refused, not
    silently cut; `controllers.error_design` computes a K from the poles wanted.

    Steps n simulations at once (rows of x, r, u); they share K, F, G and the model. The
    bracket of eq 6 over T and the next x_d come from one product per row,

        [(K e + (F − I) x + G r)/T;  F x_d + G r]
            = [[(F − I + K)/T, −K/T, G/T], [0, F, G]] [x; x_d; r].

    With an `estimator` (a `ModelEstimator`, beyond the paper) the design model adapts:
    δ(k−1) by eq 2 under the model of sample k − 1 updates it, and δ(k−1) is then taken
    again under the updated one, T·δ(k−1) = x(k) − x(k−1) − T·[f(x_{k−1}) + B(x_{k−1})u_{k−1}],
    what eq 3 predicts for the model the law now uses.

    Args:
      model: the a-priori design model (f, B, optional closed-form B⁺ and input bounds).
      reference: the desired dynamics (F, G) at the control period T.
      gain: the error feedback K, (nx, nx), inside range(B); zero by default (allowed when
        F is stable).
      estimator: adapts `model` from δ, or None (the paper's fixed model).

    Raises:
      ParameterError: on ``gain``, of the wrong shape or with a part outside range(B).
    """

    channels: Mapping[str, tuple[str, ...]] = MappingProxyType({})
    """``delta_hat`` has the state's size: its channels are the design model's states."""

    def __init__(self, model: ControlAffineModel, reference: LinearReference,
                 gain: ArrayLike | None = None,
                 estimator: ModelEstimator | None = None) -> None:
        nx = reference.n_states
        self.model = model
        self.estimator = estimator
        if estimator is not None:
            self.channels = MappingProxyType(dict(estimator.channels))
        self.reference = reference
        self.period = reference.period
        K = np.zeros((nx, nx)) if gain is None else np.asarray(gain, float)
        if K.shape != (nx, nx):
            raise ParameterError("gain", f"must be ({nx}, {nx}), got {K.shape}")
        self.gain: Matrix = acting_gain(K, input_range(model, nx),
                                        [f"x{i + 1}" for i in range(nx)])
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
        self._u_prev: Vector | None = None
        if self.estimator is not None:
            self.estimator.reset(n)

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k), (n, p), from the full states x(k) = y, (n, nx), and the reference inputs
        r(k), (n, m)."""
        x, T, nx = y, self.period, self._x_d.shape[1]
        if self._first:
            self._first = False
            self._x_d = x.copy()
        else:
            self._delta = (x - self._x_prev) / T - self._drift_prev
            if self.estimator is not None and self._u_prev is not None:
                self.estimator.update(self._x_prev, self._delta)
                x_prev = self._x_prev
                self._delta = (x - x_prev) / T - self.model.f(x_prev) - rows_times(
                    self.model.B(x_prev), self._u_prev)
        f, B = self.model.f(x), self.model.B(x)
        w = rows_times(self._law, np.concatenate([x, self._x_d, r], axis=1))
        rho = w[:, :nx] - f - self._delta
        u = self.model.solve(x, B, rho)
        self._x_prev = x.copy()
        self._f, self._B = f, B
        self._drift_prev = f + rows_times(B, u)
        self._u_prev = u
        self._x_d = w[:, nx:]
        return u

    def applied(self, u: Vector) -> None:
        """The input the plant got at this sample, (n, p), where it is not the one `step`
        returned (a layer below overrode it): the next δ estimate (eq 2) uses it."""
        self._drift_prev = self._f + rows_times(self._B, u)
        self._u_prev = u

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``delta_hat``: δ(k−1), the estimate used at this sample, (n, nx); with an
        estimator, its estimates too."""
        out = {"delta_hat": self._delta}
        return out if self.estimator is None else out | dict(self.estimator.diagnostics)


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
