"""Linear reference models: the desired closed-loop dynamics, continuous and sampled.

Continuous model ẋ_d = A x_d + B r with output y_d = C x_d (the tracked quantities), sampled
at period T either exactly (zero-order hold on r, matrix exponential) or by Euler:

    exact:  F = e^{AT},  G = ∫₀ᵀ e^{As} ds · B
    euler:  F = I + T·A, G = T·B                                       (paper eq 12)

so that x_d(k+1) = F x_d(k) + G r(k).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from dtdc_twin.rows import rows_times

Discretization = Literal["exact", "euler"]


@dataclass(frozen=True)
class LinearReference:
    """A reference model with m inputs and tracked outputs and n states.

    Attributes:
      A, B: continuous model, (n, n) and (n, m).
      C: output map, (m, n): selects the tracked states (positions for a 2nd-order model).
      F, G: sampled model, (n, n) and (n, m).
      period: sampling period T [s].
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    F: NDArray[np.float64]
    G: NDArray[np.float64]
    period: float

    @classmethod
    def from_continuous(cls, A: ArrayLike, B: ArrayLike, C: ArrayLike, period: float,
                        discretization: Discretization) -> LinearReference:
        A = np.atleast_2d(np.asarray(A, dtype=float))
        B = np.atleast_2d(np.asarray(B, dtype=float))
        n, m = B.shape
        if discretization == "exact":
            block = np.zeros((n + m, n + m))
            block[:n, :n], block[:n, n:] = A, B
            phi = scipy.linalg.expm(block * period)
            F, G = phi[:n, :n], phi[:n, n:]
        else:
            F, G = np.eye(n) + period * A, period * B
        C = np.atleast_2d(np.asarray(C, dtype=float))
        for a in (A, B, C, F, G):
            a.setflags(write=False)
        return cls(A=A, B=B, C=C, F=F, G=G, period=period)

    @classmethod
    def first_order(cls, time_constant: ArrayLike, period: float,
                    discretization: Discretization) -> LinearReference:
        """ẋ_d = (r − x_d)/τ per channel; τ [s], scalar or (m,)."""
        tau = np.atleast_1d(np.asarray(time_constant, dtype=float))
        return cls.from_continuous(np.diag(-1.0 / tau), np.diag(1.0 / tau), np.eye(tau.size),
                                   period, discretization)

    @classmethod
    def second_order(cls, natural_frequency: ArrayLike, damping: ArrayLike, period: float,
                     discretization: Discretization) -> LinearReference:
        """Per channel q̈_d = ωₙ²(r − q_d) − 2ζωₙ q̇_d; state (q_d, q̇_d) stacked in blocks.

        A = [[0, I], [−ωₙ² I, −2ζωₙ I]], B = [0; ωₙ² I] (paper eq 12); ωₙ [rad/s], ζ [-].
        """
        wn, zeta = np.broadcast_arrays(np.atleast_1d(np.asarray(natural_frequency, float)),
                                       np.atleast_1d(np.asarray(damping, float)))
        m = wn.size
        A = np.block([[np.zeros((m, m)), np.eye(m)],
                      [np.diag(-wn**2), np.diag(-2.0 * zeta * wn)]])
        B = np.vstack([np.zeros((m, m)), np.diag(wn**2)])
        C = np.hstack([np.eye(m), np.zeros((m, m))])
        return cls.from_continuous(A, B, C, period, discretization)

    @property
    def n_states(self) -> int:
        return self.F.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.G.shape[1]

    def simulate(self, r: ArrayLike, x0: ArrayLike) -> NDArray[np.float64]:
        """States x_d(k), k = 0 … N−1, for inputs r (…, N, m) from x_d(0) = x0 (…, n):
        (…, N, n), the leading axes (simulations of a batch) each on their own."""
        r = np.asarray(r, dtype=float)
        x0 = np.asarray(x0, dtype=float)
        lead = np.broadcast_shapes(r.shape[:-2], x0.shape[:-1])
        r = np.broadcast_to(r, (*lead, *r.shape[-2:]))
        x = np.empty((*lead, r.shape[-2], self.n_states))
        x[..., 0, :] = x0
        for k in range(r.shape[-2] - 1):
            x[..., k + 1, :] = rows_times(self.F, x[..., k, :]) + rows_times(self.G, r[..., k, :])
        return x

