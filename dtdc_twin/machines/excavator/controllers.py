"""Controllers of the excavator: the joystick layer above per-cylinder velocity loops.

A two-stage sampled-data system (paper §5): the joystick layer turns the bucket velocity
command into cylinder velocity set points from the measured strokes (eq 18); a velocity
loop per cylinder turns set point and measured velocity into the valve's PWM command. The
measured velocity is the first difference of the displacement sensor.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Protocol

import numpy as np

from dtdc_twin.controllers.base import ControlAffineModel, Vector, saturate_with_antiwindup
from dtdc_twin.controllers.dt_tdc import DiscreteTDC
from dtdc_twin.machines.excavator.characteristic import ValveCharacteristic
from dtdc_twin.machines.excavator.joystick import JoystickLayer
from dtdc_twin.reference import LinearReference

CYLINDERS = ("boom", "stick", "bucket")


class VelocityLoop(Protocol):
    """u(k) ∈ [−1, 1]³ from the measured cylinder velocities v(k) and set points (m/s)."""

    def reset(self) -> None: ...

    def step(self, v: Vector, setpoint: Vector) -> Vector: ...

    @property
    def diagnostics(self) -> Mapping[str, Vector]: ...


def velocity_design_model(characteristic: ValveCharacteristic,
                          period: float) -> ControlAffineModel:
    """Eq (16), v(k+1) = Γ(u(k)) + δ(k), in the general form with the virtual input w = Γ(u):
    x = v, f(x) = −x/T, B = I/T, so that Euler's x + T(f + Bw + δ) = w + Tδ; w is bounded by
    the identified range [Γ(−1), Γ(1)]."""
    return ControlAffineModel(f=lambda x: -x / period,
                              B=lambda x: np.eye(3) / period,
                              pinv=lambda x: period * np.eye(3),
                              u_min=characteristic.v_min, u_max=characteristic.v_max)


class CylinderTDC:
    """The paper's eq (16) per cylinder: the general DT-TDC on v(k+1) = Γ(u(k)) + δ(k),
    then u = Γ⁻¹(w) across the dead zone.

    With a first-order desired velocity dynamics (F = a, G = 1 − a) and K = 0, the general
    law reduces to an integrator in the Γ domain:

        T·δ(k−1) = v(k) − w(k−1),   w(k) = a v(k) + (1 − a) v_sp(k) − T·δ(k−1)
                                          = w(k−1) + (1 − a)[v_sp(k) − v(k)]

    Args:
      characteristic: the identified Γ (the design model; never the truth).
      reference: first-order desired velocity dynamics per cylinder at the period T.
    """

    def __init__(self, characteristic: ValveCharacteristic, reference: LinearReference) -> None:
        self.characteristic = characteristic
        self.tdc = DiscreteTDC(velocity_design_model(characteristic, reference.period),
                               reference)

    def reset(self) -> None:
        self.tdc.reset()
        self._w = np.zeros(3)

    def step(self, v: Vector, setpoint: Vector) -> Vector:
        self._w = self.tdc.step(v, setpoint)
        return self.characteristic.inverse(self._w)

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``delta_hat`` (T·δ is the velocity Γ missed [m/s]) and ``w`` = Γ(u) asked [m/s]."""
        return {"delta_hat": self.tdc.diagnostics["delta_hat"], "w": self._w}


class ValvePI:
    """Baselines: u = Γ⁻¹(v_sp) + k_p e + k_i T Σ e, e = v_sp − v, clipped to [−1, 1]; the
    integral is frozen while the output saturates (conditional integration). k_p = k_i = 0
    is feed-forward through the identified characteristic alone.

    Args:
      characteristic: the identified Γ; None for no feed-forward.
      kp [1/(m/s)], ki [1/m]: scalar or per cylinder.
      period: T [s].
    """

    def __init__(self, characteristic: ValveCharacteristic | None, kp: Vector, ki: Vector,
                 period: float) -> None:
        self.characteristic = characteristic
        self.kp, self.ki, self.period = kp, ki, period
        self.reset()

    def reset(self) -> None:
        self._integral = np.zeros(3)

    def step(self, v: Vector, setpoint: Vector) -> Vector:
        e = setpoint - v
        feedforward = (self.characteristic.inverse(setpoint) if self.characteristic is not None
                       else np.zeros(3))
        u, self._integral = saturate_with_antiwindup(
            feedforward + self.kp * e, e, self.ki, self._integral, self.period, -1.0, 1.0)
        return u

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        return {}


class JoystickCascade:
    """Joystick (V_x, V_z, Ω) → set points L̇ (eq 18) → velocity loops → PWM commands.

    Args:
      joystick: the inverse-Jacobian layer (works on the measured strokes).
      loop: the per-cylinder velocity loops.
      period: T [s]; velocities are [s(k) − s(k−1)]/T (zero at the first sample).
    """

    #: channel names of the diagnostics
    channels: Mapping[str, tuple[str, ...]] = MappingProxyType({
        name: CYLINDERS for name in ("setpoint", "velocity", "delta_hat", "w")
    } | {"joystick_status": ("flags",)})

    def __init__(self, joystick: JoystickLayer, loop: VelocityLoop, period: float) -> None:
        self.joystick, self.loop, self.period = joystick, loop, period
        self.reset()

    def reset(self) -> None:
        self.loop.reset()
        self._s_prev: Vector | None = None
        self._setpoint, self._v, self._status = np.zeros(3), np.zeros(3), np.zeros(1)

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k) from the measured strokes y [m] (3,) and the joystick command r (3,)."""
        v = np.zeros(3) if self._s_prev is None else (y - self._s_prev) / self.period
        self._s_prev = y.copy()
        self._setpoint, status = self.joystick.step(y, r)
        self._status = np.array([float(status.value)])
        self._v = v
        return self.loop.step(v, self._setpoint)

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``setpoint`` L̇ [m/s] (3,), ``velocity`` measured [m/s] (3,), ``joystick_status``
        (the `JoystickStatus` flags as a number: 1 damped, 2 scaled, 4 stroke end), and the
        velocity loop's own."""
        return {"setpoint": self._setpoint, "velocity": self._v,
                "joystick_status": self._status, **self.loop.diagnostics}
