"""A cylinder's start from standstill through its valve's dead zone, within what the servo
and the hydraulics can follow (an extra beyond the paper's eq 16).

The identified Γ has the dead zone of the identification: one pose, one load, the other
valves centred. Under load the open-centre valve starts the cylinder only once the supply
pressure, built up by the centre passages the spools close, exceeds its load pressure: the
dead zone is wider against the load (the boom raising the arm) and narrower with it (the
stick extending under its weight), and the other cylinders' flow moves it further. The
paper's law then jumps the command to the identified edge (Γ⁻¹ across the dead zone) and,
while the cylinder stands, integrates w = Γ(u) through the flat part of Γ at
(1 − a)(v_sp − v) per sample: the cylinder overshoots (edge nearer) or stands for several
samples and then bursts out (edge farther).

Here, when a growing set point asks a cylinder to move while it stands still with its
command inside the identified dead zone (a start, not the end of a stop), the command jumps
to `margin` inside the edge in the asked direction and ramps outward at `rate` until the
cylinder is seen moving that way (or the set point no longer asks); the DT-TDC takes over
from the spool position a first-order servo model predicts, its δ estimate starting from
that spool's Γ rather than from a wound-up w. The law stays the paper's everywhere else.

With `park`, a cylinder standing with no set point has its command moved to the middle of
the identified dead zone, (u_low + u_high)/2, instead of where the law left it, next to the
edge of the direction it last moved in: a start either way, the reversal's included, then
has the same way to go to its edge (the boom's raising edge is 0.55 away from where its
lowering stopped, 0.375 from the middle).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from dtdc_twin.controllers.base import Vector
from dtdc_twin.errors import ParameterError
from dtdc_twin.machines.excavator.characteristic import ValveCharacteristic

#: A set point below this [m/s] asks for no motion.
ASKED = 2e-4


class DeadZoneCrossing:
    """Starts from standstill through the dead zone, n simulations × 3 cylinders.

    Args:
      characteristic: the identified Γ (its dead-zone edges and Γ itself).
      period: control period T [s].
      rate: ramp rate ρ of the command through the uncertain part of the dead zone [1/s].
      margin: how far inside the identified edge the ramp starts [-] (normalised command).
      motion_threshold: |v| [m/s] from which a cylinder counts as moving.
      servo_time_constant: τ̂ [s] of the servo model that predicts the spool (first-order
        lag), the controller's assumption, never the truth's.
      park: whether a cylinder standing (|v| below `motion_threshold`) with no set point
        (|v_sp| ≤ `ASKED`) rests at the middle of the identified dead zone.
    """

    def __init__(self, characteristic: ValveCharacteristic, period: float, rate: float,
                 margin: float = 0.1, motion_threshold: float = 5e-4,
                 servo_time_constant: float = 0.04, park: bool = False) -> None:
        for name, value in (("rate", rate), ("motion_threshold", motion_threshold),
                            ("servo_time_constant", servo_time_constant)):
            if not value > 0.0:
                raise ParameterError(f"crossing.{name}", f"must be positive, got {value}")
        zones = characteristic.dead_zone()
        if not 0.0 <= margin < float(np.min(zones[:, 1] - zones[:, 0])):
            raise ParameterError("crossing.margin", f"must be in [0, the narrowest identified "
                                 f"dead zone {np.min(zones[:, 1] - zones[:, 0]):.3g}), got "
                                 f"{margin}")
        self.characteristic = characteristic
        self.step_size = rate * period
        self.margin = margin
        self.motion_threshold = motion_threshold
        self._low, self._high = zones[None, :, 0].copy(), zones[None, :, 1].copy()
        self.park = park
        self._middle = 0.5 * (self._low + self._high)
        self._decay = float(np.exp(-period / servo_time_constant))
        self.reset(1)

    def reset(self, n: int) -> None:
        """No crossing, commands and predicted spools at 0; n simulations."""
        self.crossing = np.zeros((n, 3), dtype=bool)
        self._ramp = np.zeros((n, 3))
        self._sign = np.zeros((n, 3))
        self._u = np.zeros((n, 3))
        self._spool = np.zeros((n, 3))
        self._setpoint = np.zeros((n, 3))

    def step(self, v: Vector, setpoint: Vector, u_law: Vector
             ) -> tuple[Vector, NDArray[np.bool_], Vector]:
        """The command u, (n, 3), from the measured velocities v and set points [m/s] and
        the command of the law u_law, each (n, 3); which cylinders are crossing or parked,
        (n, 3), where u is not the law's; and Γ of the spool predicted at the end of the
        coming period [m/s], (n, 3), what the DT-TDC should take as applied there."""
        sign = np.where(setpoint > ASKED, 1.0, np.where(setpoint < -ASKED, -1.0, 0.0))
        edge = np.where(sign > 0.0, self._high, self._low)
        growing = np.abs(setpoint) > np.abs(self._setpoint)  # a start, not a stop
        self._setpoint = setpoint.copy()
        start = ((sign != 0.0) & growing & (np.abs(v) < self.motion_threshold)
                 & ~self.crossing & (sign * (self._u - edge) < 0.0))
        inner = edge - sign * self.margin
        self._ramp = np.where(start, np.where(sign * (self._u - inner) > 0.0, self._u, inner),
                              self._ramp)
        self._sign = np.where(start, sign, self._sign)
        ended = self.crossing & ((sign != self._sign) | (self._sign * v >= self.motion_threshold))
        self.crossing = (self.crossing & ~ended) | start
        s = self._sign
        self._ramp = np.where(self.crossing, np.clip(self._ramp + s * self.step_size, -1.0, 1.0),
                              self._ramp)
        u = np.where(self.crossing, s * np.maximum(s * self._ramp, s * u_law), u_law)
        overridden = self.crossing.copy()
        if self.park:
            parked = (sign == 0.0) & (np.abs(v) < self.motion_threshold)
            u = np.where(parked, self._middle, u)
            overridden |= parked
        self._u = u
        self._spool = u + (self._spool - u) * self._decay
        return u, overridden, self.characteristic(self._spool)

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``crossing``: 1 where a cylinder is crossing its dead zone, else 0, (n, 3)."""
        return {"crossing": self.crossing.astype(float)}
