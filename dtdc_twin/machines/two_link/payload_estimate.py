"""The payload at the stick tip, estimated from the DT-TDC's δ (an extra beyond the paper).

The paper leaves the payload to δ: D(q) q̈ + G(q) = u + η with η holding its weight and
inertia. δ̂(k) = δ(k−1) then lags δ by one sample, and as the arm moves the payload's
gravity changes with the pose, so the lag ε = T[δ(k) − δ(k−1)] and the error it leaves grow
with the payload (a static K scales both equally). Here the design model carries a point
mass m̂ at the stick tip (the payload site), D(q) = D₀(q) + m̂ D_p(q), G(q) = G₀(q) + m̂ G_p(q),
with D_p, G_p those of 1 kg there:

    D_p = [[l₁² + l₂² + 2 l₁ l₂ cos q₂,  l₂² + l₁ l₂ cos q₂], [·, l₂²]]
    G_p = g [l₁ cos q₁ + l₂ cos(q₁ + q₂),  l₂ cos(q₁ + q₂)]

and m̂ is fitted to what the model misses. Held still with a payload m, the torque the
model misses is r = B⁺δ = D δ₂ = (m̂ − m) G_p (B⁺ = [0 D]); normalised gradient steps on
|r|², one per sample,

    m̂(k) = m̂(k−1) − (T/τ) G_pᵀ r / |G_p|²,   r = D(q_{k−1}) δ₂(k−1)

bring m̂ to m with the time constant τ [s]; whatever the point masses of D₀, G₀ miss in
the direction of G_p is taken up too. The payload's own inertia in the moving arm
((m̂ − m) D_p q̈) and the other model errors disturb the estimate while the arm
accelerates; δ keeps absorbing what m̂ does not. m̂ stays ≥ 0 (a payload has no negative
mass; D₀ + m̂ D_p stays positive definite). Only δ enters, so the controller still sees
the sampled joint angles alone.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

from dtdc_twin.controllers.base import Vector
from dtdc_twin.errors import ParameterError
from dtdc_twin.machines.two_link.point_mass import STICK_LENGTH, PointMassArm
from dtdc_twin.rows import rows_times


class PayloadEstimate:
    """m̂ [kg] per simulation, the design model's point mass at the stick tip.

    Args:
      arm: the design model's point-mass arm (its l₁ and g).
      period: control period T [s].
      time_constant: τ [s] of the estimate's convergence, > T.
      reach: l₂, stick pin to the payload [m] (the stick tip by default).
    """

    channels: Mapping[str, tuple[str, ...]] = MappingProxyType(
        {"payload_estimate": ("payload",)})

    def __init__(self, arm: PointMassArm, period: float, time_constant: float,
                 reach: float = STICK_LENGTH) -> None:
        if not time_constant > period:
            raise ParameterError("payload_estimate.time_constant",
                                 f"must exceed the period {period} s, got {time_constant} s")
        self.arm, self.l2 = arm, reach
        self.step_size = period / time_constant
        # |G_p|² below this [(N·m/kg)²] (the payload's weight acting on neither joint, only
        # at both links vertical) makes no step
        self._floor = 1e-6 * (arm.g * (arm.l1 + reach)) ** 2
        self.reset(1)

    def reset(self, n: int) -> None:
        """m̂ = 0 (no payload assumed); n simulations."""
        self.mass = np.zeros(n)

    def terms(self, q: Vector) -> tuple[Vector, Vector]:
        """D_p(q) [kg·m²/kg], (n, 2, 2), and G_p(q) [N·m/kg], (n, 2): 1 kg at the payload
        site; q [rad], (n, 2)."""
        l1, l2 = self.arm.l1, self.l2
        c2, c1, c12 = np.cos(q[:, 1]), np.cos(q[:, 0]), np.cos(q[:, 0] + q[:, 1])
        d11 = l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * c2
        d12 = l2 * l2 + l1 * l2 * c2
        D = np.stack([d11, d12, d12, np.full_like(c2, l2 * l2)], axis=1).reshape(-1, 2, 2)
        G = self.arm.g * np.stack([l1 * c1 + l2 * c12, l2 * c12], axis=1)
        return D, G

    def inertia_and_gravity(self, q: Vector) -> tuple[Vector, Vector]:
        """The design model's D(q) = D₀ + m̂ D_p [kg·m²], (n, 2, 2), and G(q) = G₀ + m̂ G_p
        [N·m], (n, 2), with the current m̂; q [rad], (n, 2)."""
        return self._with_payload(q, *self.terms(q))

    def _with_payload(self, q: Vector, D_p: Vector, G_p: Vector) -> tuple[Vector, Vector]:
        base = self.arm.terms(q)
        m = self.mass[:, None]
        return (base[:, :4].reshape(-1, 2, 2) + m[:, :, None] * D_p, base[:, 9:] + m * G_p)

    def update(self, x: Vector, delta: Vector) -> None:
        """One gradient step from x(k−1) = (q, q̇), (n, 4), and δ(k−1), (n, 4), under the
        current m̂."""
        q = x[:, :2]
        D_p, G_p = self.terms(q)
        D, _ = self._with_payload(q, D_p, G_p)
        r = rows_times(D, delta[:, 2:])  # the torque the model misses [N·m]
        norm = G_p[:, 0] ** 2 + G_p[:, 1] ** 2
        step = np.where(norm > self._floor, (G_p[:, 0] * r[:, 0] + G_p[:, 1] * r[:, 1])
                        / np.maximum(norm, self._floor), 0.0)
        self.mass = np.maximum(self.mass - self.step_size * step, 0.0)

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        """``payload_estimate``: m̂ [kg], (n, 1)."""
        return {"payload_estimate": self.mass[:, None]}
