"""Honest baselines for the arm, on the same plant and sensors as the DT-TDC: a discrete
PID per joint with gravity feed-forward, and computed torque with the point-mass model.

Both see only the sampled joint angles (velocities by first differences), follow the same
reference-model trajectory x_d the DT-TDC is judged against, run it from x_d(0) = (q(0), 0),
and respect the actuator range.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from dtdc_twin.controllers.base import Vector, saturate_with_antiwindup
from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.reference import LinearReference


class _ReferenceFollower:
    """Runs the reference model alongside the plant: x_d(k), and q̈_d(k) = [A x_d + B r]₂."""

    def __init__(self, reference: LinearReference) -> None:
        self.reference = reference
        self.period = reference.period
        self.m = reference.n_inputs

    def reset(self) -> None:
        self._x_d: Vector | None = None
        self._q_prev: Vector | None = None

    def _advance(self, q: Vector, r: Vector) -> tuple[Vector, Vector, Vector, Vector]:
        """(q_d, q̇_d, q̈_d, q̇) at this sample; the reference steps once."""
        if self._x_d is None:
            self._x_d = np.concatenate([q, np.zeros(self.m)])
        v = np.zeros(self.m) if self._q_prev is None else (q - self._q_prev) / self.period
        self._q_prev = q.copy()
        x_d, ref = self._x_d, self.reference
        acc_d = (ref.A @ x_d + ref.B @ r)[self.m:]
        self._x_d = ref.F @ x_d + ref.G @ r
        return x_d[: self.m], x_d[self.m:], acc_d, v


class JointPID(_ReferenceFollower):
    """Per joint, e = q_d − q:

        u(k) = G(q) + K_p e(k) + K_i T Σ_{j≤k} e(j) + K_d [e(k) − e(k−1)]/T

    clipped to [u_min, u_max]; the integral is frozen while the output saturates in the
    direction of the error (conditional integration, against wind-up). G from the point-mass
    model, or zero without feed-forward.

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
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._integral = np.zeros(self.m)
        self._e_prev: Vector | None = None

    def step(self, y: Vector, r: Vector) -> Vector:
        q_d, _, _, _ = self._advance(y, r)
        e = q_d - y
        de = np.zeros(self.m) if self._e_prev is None else (e - self._e_prev) / self.period
        self._e_prev = e
        g = self.gravity.gravity(y) if self.gravity is not None else np.zeros(self.m)
        u, self._integral = saturate_with_antiwindup(
            g + self.kp * e + self.kd * de, e, self.ki, self._integral, self.period,
            self.u_min, self.u_max)
        return u

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        return {}


class ComputedTorque(_ReferenceFollower):
    """u = G(q) + D(q)[q̈_d + K_d (q̇_d − q̇) + K_p (q_d − q)] with the point-mass D, G and
    no estimate of what they leave out (payload, distributed inertia, friction, Coriolis),
    q̇ by first differences; clipped to the actuator range.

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
        self.reset()

    def step(self, y: Vector, r: Vector) -> Vector:
        q_d, v_d, a_d, v = self._advance(y, r)
        a = a_d + self.kd * (v_d - v) + self.kp * (q_d - y)
        u = self.arm.gravity(y) + self.arm.mass_matrix(y) @ a
        return np.clip(u, self.u_min, self.u_max)

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        return {}
