"""Joystick layer: bucket velocity command to cylinder speed set points (paper eq. 18)."""

from __future__ import annotations

import enum

import numpy as np
from numpy.typing import ArrayLike

from dtdc_twin.machines.excavator.kinematics import (
    ExcavatorGeometry,
    jacobian,
    joint_angles,
    length_jacobian,
    strokes_to_lengths,
)


class JoystickStatus(enum.Flag):
    """What `JoystickLayer.step` did to the command; flags combine."""

    OK = 0
    DAMPED = enum.auto()  # Near a singularity: damped least squares instead of J^-1.
    SCALED = enum.auto()  # A cylinder set point hit the speed limit: all axes scaled down.
    STROKE_END = enum.auto()  # A cylinder near a stroke end: all axes scaled down.


class JoystickLayer:
    """Inverse-Jacobian layer from a bucket velocity command to cylinder speed set points.

    The controller only has the displacement sensors, so the input is the measured strokes s:

        q    = joint_angles(L_min + s)                        (17)
        qdot = J(q)^-1 v,  v = (V_x, V_z, Omega)
        Ldot = B(q) qdot                                      (18)

    Near a singularity the inverse is damped (Nakamura; Maciejewski & Klein): with the
    weighted Jacobian Jw = W J, W = diag(1, 1, l_bucket), whose rows are all in m/s,

        qdot = Jw^T (Jw Jw^T + lambda^2 I)^-1 W v,
        lambda^2 = (1 - (sigma_min / sigma_0)^2) lambda_max^2  if sigma_min < sigma_0, else 0,

    sigma_min the smallest singular value of Jw [m]. Then the whole set point is scaled by one
    factor k = min(1, k_speed, k_end), so the bucket keeps its commanded direction and only
    slows down:

        k_speed = min_i  v_max,i / |Ldot_i|
        k_end   = min_i  v_end,i / |Ldot_i|  over cylinders moving towards a stroke end
                  closer than ``end_margin``, v_end,i = v_max,i * max(d_i, 0) / end_margin,

    d_i the distance to that end. A cylinder thus slows linearly to zero at its end, and
    the whole arm stops with it; a command that backs the cylinder off the end is free.
    Blocking the one cylinder alone would bend the bucket path. With control period T,
    ``end_margin >= T * v_max`` keeps the approach from overshooting the end.

    Args:
        geometry: arm geometry.
        stroke_limits: usable stroke range per cylinder [m], (3, 2).
        max_cylinder_speed: speed limit v_max per cylinder [m/s], scalar or (3,).
        sigma_threshold: sigma_0, damping starts below it [m]. Over the joint range of the
            shipped model sigma_min is 0.048 to 0.111 m, so the default acts only outside it.
        max_damping: lambda_max, damping at sigma_min = 0 [m].
        end_margin: distance from a stroke end where the slow-down starts [m].
    """

    def __init__(
        self,
        geometry: ExcavatorGeometry,
        stroke_limits: ArrayLike,
        max_cylinder_speed: ArrayLike,
        *,
        sigma_threshold: float = 0.03,
        max_damping: float = 0.03,
        end_margin: float = 0.005,
    ) -> None:
        limits = np.array(stroke_limits, dtype=float)
        if limits.shape != (3, 2) or np.any(limits[:, 1] <= limits[:, 0]):
            raise ValueError(f"stroke_limits must be (3, 2) with low < high, got {limits}")
        speed = np.array(np.broadcast_to(np.asarray(max_cylinder_speed, dtype=float), (3,)))
        if not np.all(speed > 0.0):
            raise ValueError(f"max_cylinder_speed must be > 0 m/s, got {speed}")
        for name, value in (
            ("sigma_threshold", sigma_threshold),
            ("max_damping", max_damping),
            ("end_margin", end_margin),
        ):
            if not value > 0.0:
                raise ValueError(f"{name} must be > 0, got {value}")
        limits.setflags(write=False)
        speed.setflags(write=False)
        self.geometry = geometry
        self.stroke_limits = limits
        self.max_cylinder_speed = speed
        self.sigma_threshold = float(sigma_threshold)
        self.max_damping = float(max_damping)
        self.end_margin = float(end_margin)
        self._weight = np.array([1.0, 1.0, geometry.link_lengths[2]])

    def step(self, strokes: ArrayLike, command: ArrayLike) -> tuple[np.ndarray, JoystickStatus]:
        """Cylinder speed set points for one control sample.

        Args:
            strokes: measured strokes s [m], (3,).
            command: bucket velocity (V_x [m/s], V_z [m/s], Omega [rad/s]), (3,).

        Returns:
            Ldot set points [m/s], (3,), and what was done to reach them.
        """
        strokes = np.asarray(strokes, dtype=float)
        command = np.asarray(command, dtype=float)
        if strokes.shape != (3,) or command.shape != (3,):
            raise ValueError(f"strokes {strokes.shape} and command {command.shape}: expected (3,)")
        status = JoystickStatus.OK
        q = joint_angles(self.geometry, strokes_to_lengths(self.geometry, strokes))

        jw = self._weight[:, None] * jacobian(self.geometry, q)
        # σ_min = |det| / (σ_max σ_mid) ≥ 2|det| / ‖Jw‖_F² (as 2 σ_max σ_mid ≤ ‖Jw‖_F²): a
        # cheap proof that no damping is needed; the SVD only runs when the bound is too low.
        bound = 2.0 * abs(np.linalg.det(jw)) / float(np.sum(jw * jw))
        sigma_min = bound if bound >= self.sigma_threshold else float(
            np.linalg.svd(jw, compute_uv=False)[-1])
        if sigma_min < self.sigma_threshold:
            status |= JoystickStatus.DAMPED
            lambda_sq = (1.0 - (sigma_min / self.sigma_threshold) ** 2) * self.max_damping**2
            qdot = jw.T @ np.linalg.solve(jw @ jw.T + lambda_sq * np.eye(3),
                                          self._weight * command)
        else:
            qdot = np.linalg.solve(jw, self._weight * command)
        ldot = length_jacobian(self.geometry, q) * qdot

        speed = np.abs(ldot)
        moving = speed > 0.0
        k_speed = np.min(self.max_cylinder_speed[moving] / speed[moving], initial=1.0)
        low, high = self.stroke_limits.T
        to_end = np.where(ldot > 0.0, high - strokes, strokes - low)
        near = moving & (to_end < self.end_margin)
        allowed = self.max_cylinder_speed * np.maximum(to_end, 0.0) / self.end_margin
        k_end = np.min(allowed[near] / speed[near], initial=1.0)
        if k_speed < 1.0:
            status |= JoystickStatus.SCALED
        if k_end < 1.0:
            status |= JoystickStatus.STROKE_END
        return min(1.0, k_speed, k_end) * ldot, status
