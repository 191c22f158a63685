"""What every controller is, and the a-priori design model the TDC laws start from.

A controller is a plain object stepped once per sample at its period. It sees only what the
real machine's sensors give (sampled, possibly noisy measurements) and the reference input;
it never touches the simulator.

Every per-sample array has a leading batch axis of n simulations, (n, k) even for n = 1:
one step serves all n simulations, which share one controller configuration (gains, design
model). Row i of every result depends only on row i of the inputs (bit for bit), so a
simulation gives the same numbers alone or in any batch, and a row gone NaN/inf never
raises nor touches the other rows.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dtdc_twin.rows import rows_times

Vector = NDArray[np.float64]
Matrix = NDArray[np.float64]


class Controller(Protocol):
    """One sample of n simulations: ``u = step(y, r)``.

    Attributes:
      period: control period T [s].
      channels: diagnostic name → names of its channels ({} allowed; unnamed diagnostics
        get default names).
    """

    period: float
    channels: Mapping[str, tuple[str, ...]]

    def reset(self, n: int) -> None:
        """Forget all past samples; n simulations from now on. Called before the first
        step of a run."""

    def step(self, y: Vector, r: Vector) -> Vector:
        """Control u(k), (n, p), from the measurements y(k), (n, ny), and the reference
        inputs r(k), (n, m)."""
        ...

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """Internal signals of the last step worth logging (e.g. the δ̂ estimate).

        name → (n, k); same keys and shapes at every step, defined from `reset` on; empty
        if there are none.
        """
        ...


@dataclass(frozen=True)
class ControlAffineModel:
    """The designer's a-priori model ẋ = f(x) + B(x)·u + η, η unknown (paper eq 1).

    All maps take the states of n simulations, x (n, nx), and work row by row.

    Attributes:
      f: x (n, nx) → (n, nx), the known drift.
      B: x (n, nx) → (n, nx, p), the input matrix.
      pinv: optional x (n, nx) → (n, p, nx), a closed form of B⁺ = (BᵀB)⁻¹Bᵀ; least squares
        (a stacked pseudo-inverse) otherwise.
      u_min, u_max: optional input bounds (p,) the controller respects, as the machine does.
    """

    f: Callable[[Vector], Vector]
    B: Callable[[Vector], Matrix]
    pinv: Callable[[Vector], Matrix] | None = None
    u_min: Vector | None = None
    u_max: Vector | None = None

    def solve(self, x: Vector, B: Matrix, rho: Vector) -> Vector:
        """u = B⁺ ρ (paper eq 5), (n, p), for B = B(x), (n, nx, p), and ρ (n, nx), clipped
        to the input bounds.

        Without a closed form, B⁺ is the stacked Moore-Penrose pseudo-inverse (the
        least-squares solution); a row whose B is not finite gets u = NaN instead of
        stopping the batch.
        """
        if self.pinv is not None:
            u = rows_times(self.pinv(x), rho)
        else:
            bad = np.logical_not(np.isfinite(B).all(axis=(1, 2)))
            u = rows_times(np.linalg.pinv(np.where(bad[:, None, None], 0.0, B)), rho)
            u[bad] = np.nan
        if self.u_min is not None:
            u = np.maximum(u, self.u_min)
        if self.u_max is not None:
            u = np.minimum(u, self.u_max)
        return u


def saturate_with_antiwindup(base: Vector, e: Vector, ki: Vector, integral: Vector,
                             period: float, u_min: Vector | float, u_max: Vector | float
                             ) -> tuple[Vector, Vector]:
    """u = clip(base + k_i·I⁺, u_min, u_max) with I⁺ = I + T·e, and the integral to keep:
    I⁺, or I where the output saturates in the direction the error pushes (conditional
    integration, against wind-up).

    Elementwise on (n, k) arrays: base, e, integral (n, k); ki, u_min, u_max (k,), (n, k)
    or scalars; period T [s]. Returns (u, integral), both (n, k).
    """
    candidate = integral + period * e
    raw = base + ki * candidate
    u = np.minimum(np.maximum(raw, u_min), u_max)
    winding = np.sign(raw - u) * e > 0.0  # clipped, and e pushes further out
    return u, np.where(winding, integral, candidate)
