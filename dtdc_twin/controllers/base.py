"""What every controller is, and the a-priori design model the TDC laws start from.

A controller is a plain object stepped once per sample at its period. It sees only what the
real machine's sensors give (sampled, possibly noisy measurements) and the reference input;
it never touches the simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

Vector = NDArray[np.float64]
Matrix = NDArray[np.float64]


class Controller(Protocol):
    """One sample: ``u = step(y, r)``.

    Attributes:
      period: control period T [s].
    """

    period: float

    def reset(self) -> None:
        """Forget all past samples (back to the state before the first step)."""

    def step(self, y: Vector, r: Vector) -> Vector:
        """Control u(k) from the measurement y(k) and the reference input r(k)."""
        ...

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """Internal signals of the last step worth logging (e.g. the δ̂ estimate).

        Same keys and shapes at every step; empty if there are none.
        """
        ...


@dataclass(frozen=True)
class ControlAffineModel:
    """The designer's a-priori model ẋ = f(x) + B(x)·u + η, η unknown (paper eq 1).

    Attributes:
      f: x (n,) → (n,), the known drift.
      B: x (n,) → (n, p), the input matrix.
      pinv: optional x (n,) → (p, n), a closed form of B⁺ = (BᵀB)⁻¹Bᵀ; least squares otherwise.
      u_min, u_max: optional input bounds (p,) the controller respects, as the machine does.
    """

    f: Callable[[Vector], Vector]
    B: Callable[[Vector], Matrix]
    pinv: Callable[[Vector], Matrix] | None = None
    u_min: Vector | None = None
    u_max: Vector | None = None

    def solve(self, x: Vector, B: Matrix, rho: Vector) -> Vector:
        """u = B⁺ ρ (paper eq 5) for B = B(x), clipped to the input bounds."""
        u: Vector = (self.pinv(x) @ rho if self.pinv is not None
                     else np.asarray(np.linalg.lstsq(B, rho, rcond=None)[0], dtype=float))
        if self.u_min is not None or self.u_max is not None:
            u = np.clip(u, self.u_min, self.u_max)
        return u


def saturate_with_antiwindup(base: Vector, e: Vector, ki: Vector, integral: Vector,
                             period: float, u_min: Vector | float, u_max: Vector | float
                             ) -> tuple[Vector, Vector]:
    """u = clip(base + k_i·I⁺, u_min, u_max) with I⁺ = I + T·e, and the integral to keep:
    I⁺, or I where the output saturates in the direction the error pushes (conditional
    integration, against wind-up). Returns (u, integral)."""
    candidate = integral + period * e
    raw = base + ki * candidate
    u = np.clip(raw, u_min, u_max)
    winding = (u != raw) & (np.sign(e) == np.sign(raw - u))
    return u, np.where(winding, integral, candidate)
