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
from dtdc_twin.machines.excavator.crossing import DeadZoneCrossing
from dtdc_twin.machines.excavator.joystick import JoystickLayer
from dtdc_twin.machines.excavator.servo import ServoModel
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

    With a first-order desired velocity dynamics (F = a, G = 1 − a) the general law
    reduces to an integrator in the Γ domain:

        T·δ(k−1) = v(k) − w(k−1),   w(k) = a v(k) + (1 − a) v_sp(k) − T·δ(k−1) + K e(k)
                                          = w(k−1) + (1 − a)[v_sp(k) − v(k)] + K e(k)

    with e = v − v_d the error against the desired velocity; w clipped to [Γ(−1), Γ(1)].
    The error dynamics are e(k+1) = (a + K) e(k) + ε(k): B = I/T reaches every cylinder, so
    any K acts; K = 0 is the paper's.

    With a `crossing` (`crossing.DeadZoneCrossing`, an extra beyond the paper), a start
    from standstill through the dead zone ramps the command instead, and the DT-TDC's δ
    estimate takes the spool the crossing predicts as the applied Γ(u).

    With a `servo` model (`servo.ServoModel`, an extra), the command Γ⁻¹(w) (or the
    crossing's) is the spool wanted at the end of the period: the command sent leads the
    predicted spool onto it, and δ is estimated from the predicted spool,

        u(k) = lead(s*(k)),   T·δ(k) = v(k+1) − Γ(ŝ(k+1))   instead of   v(k+1) − w(k);

    the crossing's own spool prediction is then not used.

    Args:
      characteristic: the identified Γ (the design model; never the truth).
      reference: first-order desired velocity dynamics per cylinder at the period T.
      gain: K, (3, 3), or None for 0.
      crossing: the dead-zone crossing, or None (the paper's law).
      servo: the servo model, or None (the paper's: Γ(u) is applied at once).
    """

    def __init__(self, characteristic: ValveCharacteristic, reference: LinearReference,
                 gain: ArrayLike | None = None,
                 crossing: DeadZoneCrossing | None = None,
                 servo: ServoModel | None = None) -> None:
        self.characteristic = characteristic
        self.period = reference.period
        self.tdc = DiscreteTDC(velocity_design_model(characteristic, reference.period),
                               reference, gain)
        self.crossing = crossing
        self.servo = servo
        names = ("delta_hat", "w", *(("crossing",) if crossing is not None else ()),
                 *(("spool_model",) if servo is not None else ()))
        self.channels: Mapping[str, tuple[str, ...]] = MappingProxyType(
            dict.fromkeys(names, CYLINDERS))
        self.reset(1)

    def reset(self, n: int) -> None:
        """Forget the past; n simulations from now on."""
        self.tdc.reset(n)
        if self.crossing is not None:
            self.crossing.reset(n)
        if self.servo is not None:
            self.servo.reset(n)
        self._w = np.zeros((n, 3))

    def step(self, v: Vector, setpoint: Vector) -> Vector:
        """u(k), (n, 3), from the measured velocities v(k) and set points, (n, 3) [m/s]."""
        self._w = self.tdc.step(v, setpoint)
        u = self.characteristic.inverse(self._w)
        crossing = spool = None
        if self.crossing is not None:
            u, crossing, spool = self.crossing.step(v, setpoint, u)
        if self.servo is not None:
            u = self.servo.lead(u)
            self.tdc.applied(self.characteristic(self.servo.advance(u)))
        elif crossing is not None and spool is not None and crossing.any():
            self.tdc.applied(np.where(crossing, spool, self._w))
        return u

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``delta_hat``: δ(k−1) [m/s²], T·δ the velocity Γ missed, (n, 3); ``w`` = Γ(u)
        asked by the law [m/s], (n, 3); with a crossing, ``crossing`` (1 where a cylinder
        is crossing its dead zone); with a servo model, ``spool_model`` (the predicted
        spool [-])."""
        out = {"delta_hat": self.tdc.diagnostics["delta_hat"], "w": self._w}
        for part in (self.crossing, self.servo):
            if part is not None:
                out |= dict(part.diagnostics)
        return out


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
