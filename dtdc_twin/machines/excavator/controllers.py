"""Controllers of the excavator: the joystick layer above per-cylinder velocity loops.

A two-stage sampled-data system (paper §5): the joystick layer turns the bucket velocity
command into cylinder velocity set points from the measured strokes (eq 18); a velocity
loop per cylinder turns set point and measured velocity into the valve's PWM command. The
measured velocity is the first difference of the displacement sensor.

Everything steps n simulations at once: strokes, commands, velocities and PWM commands are
(n, 3), cylinders (boom, stick, bucket) along the last axis; the batch shares one
configuration (characteristic, gains, joystick layer). Row i depends only on row i.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from dtdc_twin.controllers.base import ControlAffineModel, Vector, saturate_with_antiwindup
from dtdc_twin.controllers.dt_tdc import DiscreteTDC
from dtdc_twin.machines.excavator.characteristic import ValveCharacteristic
from dtdc_twin.machines.excavator.joystick import JoystickLayer
from dtdc_twin.reference import LinearReference

CYLINDERS = ("boom", "stick", "bucket")


class VelocityLoop(Protocol):
    """u(k) ∈ [−1, 1], (n, 3), from the measured cylinder velocities v(k) and the set
    points, (n, 3) each [m/s]."""

    channels: Mapping[str, tuple[str, ...]]

    def reset(self, n: int) -> None: ...

    def step(self, v: Vector, setpoint: Vector) -> Vector: ...

    @property
    def diagnostics(self) -> Mapping[str, Vector]: ...


def velocity_design_model(characteristic: ValveCharacteristic,
                          period: float) -> ControlAffineModel:
    """Eq (16), v(k+1) = Γ(u(k)) + δ(k), in the general form with the virtual input w = Γ(u):
    x = v, f(x) = −x/T, B = I/T, so that Euler's x + T(f + Bw + δ) = w + Tδ; w is bounded by
    the identified range [Γ(−1), Γ(1)].

    Shapes: x (n, 3) → f (n, 3), B (n, 3, 3), B⁺ = T·I (n, 3, 3)."""
    B, B_pinv = np.eye(3) / period, period * np.eye(3)

    def stacked(matrix: Vector) -> Callable[[Vector], Vector]:
        """x (n, 3) → matrix for each row, (n, 3, 3): a read-only view, kept for the last n."""
        cache: dict[int, Vector] = {}

        def of(x: Vector) -> Vector:
            n = x.shape[0]
            if n not in cache:
                cache.clear()
                cache[n] = np.broadcast_to(matrix, (n, 3, 3))
            return cache[n]
        return of

    return ControlAffineModel(f=lambda x: -x / period, B=stacked(B), pinv=stacked(B_pinv),
                              u_min=characteristic.v_min, u_max=characteristic.v_max)


class CylinderTDC:
    """The paper's eq (16) per cylinder: the general DT-TDC on v(k+1) = Γ(u(k)) + δ(k),
    then u = Γ⁻¹(w) across the dead zone.

    With a first-order desired velocity dynamics (F = a, G = 1 − a) and K = 0, the general
    law reduces to an integrator in the Γ domain:

        T·δ(k−1) = v(k) − w(k−1),   w(k) = a v(k) + (1 − a) v_sp(k) − T·δ(k−1)
                                          = w(k−1) + (1 − a)[v_sp(k) − v(k)]

    w clipped to [Γ(−1), Γ(1)].

    Args:
      characteristic: the identified Γ (the design model; never the truth).
      reference: first-order desired velocity dynamics per cylinder at the period T.
    """

    channels: Mapping[str, tuple[str, ...]] = MappingProxyType(
        {"delta_hat": CYLINDERS, "w": CYLINDERS})

    def __init__(self, characteristic: ValveCharacteristic, reference: LinearReference) -> None:
        self.characteristic = characteristic
        self.period = reference.period
        self.tdc = DiscreteTDC(velocity_design_model(characteristic, reference.period),
                               reference)
        self.reset(1)

    def reset(self, n: int) -> None:
        """Forget the past; n simulations from now on."""
        self.tdc.reset(n)
        self._w = np.zeros((n, 3))

    def step(self, v: Vector, setpoint: Vector) -> Vector:
        """u(k), (n, 3), from the measured velocities v(k) and set points, (n, 3) [m/s]."""
        self._w = self.tdc.step(v, setpoint)
        return self.characteristic.inverse(self._w)

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``delta_hat``: δ(k−1) [m/s²], T·δ the velocity Γ missed, (n, 3); ``w`` = Γ(u)
        asked [m/s], (n, 3)."""
        return {"delta_hat": self.tdc.diagnostics["delta_hat"], "w": self._w}


class ValvePI:
    """Baselines: u = Γ⁻¹(v_sp) + k_p e + k_i T Σ e, e = v_sp − v, clipped to [−1, 1]; the
    integral is frozen while the output saturates (conditional integration). k_p = k_i = 0
    is feed-forward through the identified characteristic alone.

    Args:
      characteristic: the identified Γ; None for no feed-forward.
      kp [1/(m/s)], ki [1/m]: scalar or per cylinder (3,).
      period: T [s].
    """

    channels: Mapping[str, tuple[str, ...]] = MappingProxyType({})
    diagnostics: Mapping[str, Vector] = MappingProxyType({})

    def __init__(self, characteristic: ValveCharacteristic | None, kp: ArrayLike,
                 ki: ArrayLike, period: float) -> None:
        self.characteristic = characteristic
        self.kp, self.ki = (np.broadcast_to(np.asarray(g, float), (3,)).reshape(1, 3).copy()
                            for g in (kp, ki))
        self.period = period
        self.reset(1)

    def reset(self, n: int) -> None:
        """Forget the past; n simulations from now on."""
        self._integral = np.zeros((n, 3))

    def step(self, v: Vector, setpoint: Vector) -> Vector:
        """u(k), (n, 3), from the measured velocities v(k) and set points, (n, 3) [m/s]."""
        e = setpoint - v
        base = self.kp * e
        if self.characteristic is not None:
            base += self.characteristic.inverse(setpoint)
        u, self._integral = saturate_with_antiwindup(
            base, e, self.ki, self._integral, self.period, -1.0, 1.0)
        return u


class JoystickCascade:
    """Joystick (V_x, V_z, Ω) → set points L̇ (eq 18) → velocity loops → PWM commands.

    Args:
      joystick: the inverse-Jacobian layer (works on the measured strokes).
      loop: the per-cylinder velocity loops.
      period: T [s]; velocities are [s(k) − s(k−1)]/T (zero at the first sample).
    """

    def __init__(self, joystick: JoystickLayer, loop: VelocityLoop, period: float) -> None:
        self.joystick, self.loop, self.period = joystick, loop, period
        #: channel names of the diagnostics
        self.channels: Mapping[str, tuple[str, ...]] = MappingProxyType(
            {"setpoint": CYLINDERS, "velocity": CYLINDERS, "joystick_status": ("flags",)}
            | dict(loop.channels))
        self._period = np.full((1, 1), period)
        self.reset(1)

    def reset(self, n: int) -> None:
        """Forget the past; n simulations from now on."""
        self.loop.reset(n)
        self._s_prev: Vector | None = None
        self._setpoint, self._v, self._status = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(
            (n, 1))

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k), (n, 3) PWM in [−1, 1], from the measured strokes y [m] and the joystick
        command r = (V_x [m/s], V_z [m/s], Ω [rad/s]), (n, 3) each."""
        s_prev = y if self._s_prev is None else self._s_prev
        self._s_prev = y.copy()
        self._v = (y - s_prev) / self._period
        self._setpoint, status = self.joystick.step(y, r)
        self._status = status[:, None].astype(float)
        return self.loop.step(self._v, self._setpoint)

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``setpoint`` L̇ [m/s] (n, 3), ``velocity`` measured [m/s] (n, 3),
        ``joystick_status`` (the `JoystickStatus` flags as a number: 1 damped, 2 scaled,
        4 stroke end), (n, 1), and the velocity loop's own."""
        return {"setpoint": self._setpoint, "velocity": self._v,
                "joystick_status": self._status, **self.loop.diagnostics}
