"""Honest baselines for the arm, on the same plant and sensors as the DT-TDC: a discrete
PID per joint with gravity feed-forward, and computed torque with the point-mass model.

Both see only the sampled joint angles (velocities by first differences), follow the same
reference-model trajectory x_d the DT-TDC is judged against, run it from x_d(0) = (q(0), 0),
and respect the actuator range. Both step n simulations at once: q, r, u are (n, 2), with
gains, model and range shared by the batch.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike

from dtdc_twin.controllers.base import Vector, saturate_with_antiwindup
from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.reference import LinearReference
from dtdc_twin.rows import rows_times


class _ReferenceFollower:
    """Runs the reference model alongside the plant: x_d(k), and q̈_d(k) = [A x_d + B r]₂,
    both from one product per row, [q̈_d; x_d(k+1)] = [[A₂, B₂], [F, G]] [x_d(k); r(k)]."""

    channels: Mapping[str, tuple[str, ...]] = MappingProxyType({})
    diagnostics: Mapping[str, Vector] = MappingProxyType({})

    def __init__(self, reference: LinearReference) -> None:
        self.reference = reference
        self.period = reference.period
        self.m = m = reference.n_inputs
        ref = reference
        self._law = np.block([[ref.A[m:], ref.B[m:]], [ref.F, ref.G]])
        self._law.setflags(write=False)

    def reset(self, n: int) -> None:
        """Forget the past; n simulations from now on."""
        self._x_d: Vector | None = None
        self._q_prev: Vector | None = None

    def _advance(self, q: Vector, r: Vector) -> tuple[Vector, Vector, Vector]:
        """(q_d, q̇_d, q̈_d), each (n, m), at this sample; the reference steps once."""
        if self._x_d is None:
            self._x_d = np.concatenate([q, np.zeros_like(q)], axis=1)
        x_d, m = self._x_d, self.m
        w = rows_times(self._law, np.concatenate([x_d, r], axis=1))
        self._x_d = w[:, m:]
        return x_d[:, :m], x_d[:, m:], w[:, :m]

    def _velocity(self, q: Vector) -> Vector:
        """q̇(k) = [q(k) − q(k−1)]/T, (n, m); zero at the first sample."""
        q_prev = q if self._q_prev is None else self._q_prev
        self._q_prev = q.copy()
        v: Vector = (q - q_prev) / self.period
        return v


class JointPID(_ReferenceFollower):
    """Per joint, e = q_d − q:

        u(k) = G(q) + K_p e(k) + K_i T Σ_{j≤k} e(j) + K_d [e(k) − e(k−1)]/T

    clipped to [u_min, u_max]; the integral is frozen while the output saturates in the
    direction of the error (conditional integration, against wind-up). G from the point-mass
    model, or zero without feed-forward. The derivative term is zero at the first sample.

    Args:
      reference: the desired dynamics (second order per joint).
      kp [N·m/rad], ki [N·m/(rad·s)], kd [N·m·s/rad]: scalar or per joint.
      gravity: the model whose G(q) is fed forward, or None.
      u_min, u_max: actuator range [N·m], (m,).
    """

    def __init__(self, reference: LinearReference, kp: ArrayLike, ki: ArrayLike,
                 kd: ArrayLike, gravity: PointMassArm | None, u_min: Vector,
                 u_max: Vector) -> None:
        super().__init__(reference)
        self.kp, self.ki, self.kd = (np.broadcast_to(np.asarray(g, float), (self.m,))
                                     for g in (kp, ki, kd))
        self.gravity = gravity
        self.u_min, self.u_max = u_min, u_max
        self.reset(1)

    def reset(self, n: int) -> None:
        """Forget the past; n simulations from now on."""
        super().reset(n)
        self._integral = np.zeros((n, self.m))
        self._e_prev: Vector | None = None

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k) [N·m], (n, m), from the joint angles q(k) = y [rad], (n, m), and r(k)."""
        q_d, _, _ = self._advance(y, r)
        e = q_d - y
        e_prev = e if self._e_prev is None else self._e_prev
        self._e_prev = e
        g = 0.0 if self.gravity is None else self.gravity.terms(y)[:, 9:]
        base = g + self.kp * e + self.kd * ((e - e_prev) / self.period)
        u, self._integral = saturate_with_antiwindup(
            base, e, self.ki, self._integral, self.period, self.u_min, self.u_max)
        return u


class ComputedTorque(_ReferenceFollower):
    """u = G(q) + D(q)[q̈_d + K_d (q̇_d − q̇) + K_p (q_d − q)] with the point-mass D, G and
    no estimate of what they leave out (payload, distributed inertia, friction, Coriolis),
    q̇ by first differences (zero at the first sample); clipped to the actuator range.

    Args:
      reference: the desired dynamics, giving q_d, q̇_d, q̈_d.
      arm: the point-mass design model.
      kp [1/s²], kd [1/s]: scalar or per joint.
      u_min, u_max: actuator range [N·m], (m,).
    """

    def __init__(self, reference: LinearReference, arm: PointMassArm, kp: ArrayLike,
                 kd: ArrayLike, u_min: Vector, u_max: Vector) -> None:
        super().__init__(reference)
        self.arm = arm
        self.kp, self.kd = (np.broadcast_to(np.asarray(g, float), (self.m,)) for g in (kp, kd))
        self.u_min, self.u_max = u_min, u_max
        self.reset(1)

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k) [N·m], (n, m), from the joint angles q(k) = y [rad], (n, m), and r(k)."""
        q_d, v_d, a_d = self._advance(y, r)
        a = a_d + self.kd * (v_d - self._velocity(y)) + self.kp * (q_d - y)
        w = self.arm.terms(y)  # [D, adj D, det D, G]
        u = w[:, 9:] + rows_times(w[:, :4].reshape(-1, 2, 2), a)
        return np.minimum(np.maximum(u, self.u_min), self.u_max)
