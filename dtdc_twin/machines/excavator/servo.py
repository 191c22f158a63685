"""The controller's model of the valve servos: the spool it predicts, and the command that
puts that spool where the law wants it within one period (an extra beyond the paper's
eq 16).

The paper's law takes Γ(u(k)) as the velocity the valve gives over the coming period. A
micro servo lags the pulse width it is sent (the twin's: τ = 40 ms, two periods of 20 ms):
the spool reaches Γ⁻¹(w) some three time constants later, and the next δ estimate blames
the valve for that lag, which the law then corrects as if it were a load. Near the boom's
start under load, where Γ's slope is several times the valve's, that makes the loop ring.

With a first-order servo model of time constant τ̂ (the controller's assumption, never the
truth's), exactly discretised at the period T, d = exp(−T/τ̂):

    ŝ(k+1) = d ŝ(k) + (1 − d) u(k)                                   (the model)
    u(k) = clip(ŝ(k) + [s*(k) − ŝ(k)] / (1 − d), −1, 1)               (the lead)

so that, unclipped, the predicted spool reaches the target s* = Γ⁻¹(w) at the end of the
period; and the DT-TDC's δ estimate takes Γ(ŝ(k+1)) as the velocity the valve was asked
for, instead of Γ(s*). The servo's rate limit is not modelled: a lead step beyond it
reaches the spool a sample later than predicted.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from dtdc_twin.controllers.base import Vector
from dtdc_twin.errors import ParameterError


class ServoModel:
    """The predicted spools of n simulations × 3 valves, and the lead onto a target.

    Args:
      time_constant: τ̂ [s] of the first-order servo model.
      period: control period T [s].
    """

    def __init__(self, time_constant: float, period: float) -> None:
        if not time_constant > 0.0:
            raise ParameterError("servo_model.time_constant",
                                 f"must be positive, got {time_constant}")
        self.time_constant = float(time_constant)
        self.decay = float(np.exp(-period / time_constant))
        self._gain = 1.0 / (1.0 - self.decay)
        self.reset(1)

    def reset(self, n: int) -> None:
        """Spools centred (the machine starts at rest); n simulations."""
        self.spool = np.zeros((n, 3))

    def lead(self, target: Vector) -> Vector:
        """The command u ∈ [−1, 1], (n, 3), that brings the predicted spool to `target`
        [-], (n, 3), at the end of the period (as near as the clip allows)."""
        out: Vector = np.clip(self.spool + (target - self.spool) * self._gain, -1.0, 1.0)
        return out

    def advance(self, u: Vector) -> Vector:
        """Step the model one period under the command u, (n, 3); the predicted spool at
        its end, (n, 3)."""
        self.spool = u + (self.spool - u) * self.decay
        return self.spool.copy()

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``spool_model``: the spool predicted for the end of the period [-], (n, 3)."""
        return {"spool_model": self.spool}
