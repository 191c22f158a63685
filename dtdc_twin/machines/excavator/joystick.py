"""Joystick layer: bucket velocity command to cylinder speed set points (paper eq. 18)."""

from __future__ import annotations

import enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dtdc_twin.machines.excavator.kinematics import ExcavatorGeometry

Vector = NDArray[np.float64]


def _row(x: ArrayLike) -> Vector:
    """x as a (1, k) float array."""
    return np.array(x, dtype=float).reshape(1, -1)


class JoystickStatus(enum.Flag):
    """What `JoystickLayer.step` did to the command; flags combine (bitwise or)."""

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

    The 3x3 algebra is in closed form on the (n,) columns of a batch (kinematics.py's
    conventions; phi_i = theta_i + delta_i the segment angles, s_i = l_i sin phi_i,
    c_i = l_i cos phi_i). The tip moves as xdot = -sum_i s_i omega_i, zdot = sum_i c_i omega_i,
    with omega_i = qdot_0 + ... + qdot_i the segments' world rates, and Omega = omega_2, so

        det J = l_0 l_1 sin(phi_1 - phi_0)        (singular when the stick lines up)
        [omega_0, omega_1] = [[c_1, s_1], [-c_0, -s_0]] [V_x + s_2 Omega, V_z - c_2 Omega]
                             / det J
        qdot = (omega_0, omega_1 - omega_0, Omega - omega_1)

    and sin(q_i + c_i) = branch_i sin(arccos(...)) in B(q). sigma_min is bounded below by
    2 |det Jw| / ||Jw||_F^2 (as sigma_min = |det| / (sigma_max sigma_mid) and
    2 sigma_max sigma_mid <= ||Jw||_F^2); only the rows where that bound falls below sigma_0
    get an SVD, which gives sigma_min and the damped solution
    qdot = V diag(sigma / (sigma^2 + lambda^2)) U^T W v.

    Every row of a batch is computed on its own (bit-identical alone or in any batch); a
    row with NaN strokes or commands gives NaN set points, never an error.

    Args:
        geometry: arm geometry.
        stroke_limits: usable stroke range per cylinder [m], (3, 2).
        max_cylinder_speed: speed limit v_max per cylinder [m/s], scalar or (3,).
        sigma_threshold: sigma_0, damping starts below it [m]. Over the joint range of the
            shipped model sigma_min is 0.048 to 0.111 m, so the default acts only outside it.
        max_damping: lambda_max, damping at sigma_min = 0 [m].
        end_margin: distance from a stroke end where the slow-down starts [m].
    """

    #: the flag values of SCALED and STROKE_END, (2,)
    _FLAGS = np.array([JoystickStatus.SCALED.value, JoystickStatus.STROKE_END.value])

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
        g = geometry
        self._weight = np.array([1.0, 1.0, g.link_lengths[2]])
        # Constants of the closed forms, shaped (1, 3) per cylinder or segment and (1,) per
        # scalar: numpy broadcasts those against (n, 3) and (n,) far faster than (3,) or
        # Python floats, and a per-sample step is a few dozen calls on tiny arrays.
        self._length_min = _row(g.length_min)
        self._a2b2, self._inv_2ab = _row(g.a**2 + g.b**2), _row(0.5 / (g.a * g.b))
        self._ab_branch, self._branch = _row(g.a * g.b * g.branch), _row(g.branch)
        # phi_i = sum_{j <= i} branch_j alpha_j + phi0_i, phi0_i = delta_i - sum_{j <= i} c_j
        self._phi0 = _row(g.link_offsets - np.cumsum(g.c))
        self._lengths_rev = _row(g.link_lengths[::-1])  # bucket first
        self._lb = float(g.link_lengths[2])
        self._3lb2 = np.array([3.0 * self._lb**2])
        self._low, self._high = _row(limits[:, 0]), _row(limits[:, 1])
        self._inv_speed, self._margin = _row(1.0 / speed), np.array([[self.end_margin]])
        # strokes beyond these may be near an end (a margin of safety over end_margin, so
        # that rounding never hides a row that needs the slow-down from the test)
        self._inner = _row(limits[:, 0] + 1.5 * self.end_margin), _row(
            limits[:, 1] - 1.5 * self.end_margin)
        self._zeros, self._ones, self._minus_ones = (np.zeros((1, 3)), np.ones((1, 3)),
                                                     -np.ones((1, 3)))
        self._sigma_per_2lb = np.array([self.sigma_threshold / (2.0 * self._lb)])

    def step(self, strokes: Vector, command: Vector) -> tuple[Vector, NDArray[np.int64]]:
        """Cylinder speed set points for one control sample of n simulations.

        Args:
            strokes: measured strokes s [m], (n, 3).
            command: bucket velocity (V_x [m/s], V_z [m/s], Omega [rad/s]), (n, 3).

        Returns:
            Ldot set points [m/s], (n, 3), and per row the `JoystickStatus` flag values
            of what was done to reach them (1 damped, 2 scaled, 4 stroke end, or-ed), (n,).
        """
        if strokes.ndim != 2 or strokes.shape[1] != 3 or command.shape != strokes.shape:
            raise ValueError(f"strokes {strokes.shape} and command {command.shape}: "
                             "expected (n, 3) each")
        with np.errstate(divide="ignore", invalid="ignore"):
            return self._step(strokes, command)

    def _step(self, strokes: Vector, command: Vector) -> tuple[Vector, NDArray[np.int64]]:
        n = strokes.shape[0]
        # eq (17) inverted: alpha = branch (q + c) in [0, pi], on the clipped cosine
        length = strokes + self._length_min
        cos_alpha = np.minimum(np.maximum(
            (self._a2b2 - length * length) * self._inv_2ab, self._minus_ones), self._ones)
        alpha = np.arccos(cos_alpha)
        # B(q) = a b sin(q + c) / L, sin(q + c) = branch sin(alpha)
        b_diag = self._ab_branch * np.sin(alpha) / length
        phi = np.add.accumulate(self._branch * alpha, axis=1) + self._phi0
        # (s_2, s_1, s_0) and (c_2, c_1, c_0), bucket first, and their tail sums
        trig = np.empty((n, 2, 3))
        np.sin(phi[:, ::-1], out=trig[:, 0])
        np.cos(phi[:, ::-1], out=trig[:, 1])
        trig *= self._lengths_rev
        s2, s1, s0, c2, c1, c0 = trig.reshape(n, 6).T
        det = s1 * c0 - s0 * c1
        # ||Jw||_F^2: Jw's x and z rows are (minus) those tail sums, its phi row l_b (1, 1, 1)
        tails = np.add.accumulate(trig, axis=2)
        frobenius = np.square(tails).reshape(n, 6).sum(axis=1) + self._3lb2
        damped = np.abs(det) < self._sigma_per_2lb * frobenius  # 2 |det Jw| / ||Jw||^2 < s0

        vx, vz, omega = command.T
        px, pz = vx + s2 * omega, vz - c2 * omega
        inv_det = np.reciprocal(det)
        omega0 = (c1 * px + s1 * pz) * inv_det
        omega1 = (c0 * px + s0 * pz) * -inv_det
        qdot = np.empty((n, 3))
        qdot[:, 0] = omega0
        np.subtract(omega1, omega0, out=qdot[:, 1])
        np.subtract(omega, omega1, out=qdot[:, 2])
        if damped.any():  # NaN rows: not damped
            damped = self._damp(damped, tails, command, qdot)
        ldot = b_diag * qdot

        status = damped.astype(np.int64)
        # one common factor per row, k = 1 / max(1, |Ldot_i| / v_max,i, |Ldot_i| / v_end,i),
        # only worked out if a row may need it (k = 1 exactly for the others either way)
        over_speed = np.abs(ldot) * self._inv_speed
        low, high = self._inner
        if ((over_speed > self._ones) | (strokes < low) | (strokes > high)).any():
            ldot = self._slow_down(strokes, ldot, over_speed, status)
        return ldot, status

    def _slow_down(self, strokes: Vector, ldot: Vector, over_speed: Vector,
                   status: NDArray[np.int64]) -> Vector:
        """Ldot k, (n, 3), for the set points ldot (n, 3) with |Ldot_i| / v_max,i =
        over_speed (n, 3); adds the SCALED and STROKE_END flags to status (n,) in place.

        |Ldot_i| / v_end,i = over_speed_i end_margin / max(d_i, 0) where d_i < end_margin.
        """
        n = strokes.shape[0]
        over = np.empty((n, 2, 3))
        over[:, 0] = over_speed
        to_end = np.where(ldot > self._zeros, self._high - strokes, strokes - self._low)
        end_factor = self._margin / np.maximum(to_end, self._zeros)
        np.multiply(over_speed * end_factor, end_factor > self._ones, out=over[:, 1])
        worst = np.fmax.reduce(over, axis=2)  # fmax skips the NaN of 0 * inf (standing)
        status += (worst > 1.0) @ self._FLAGS
        scale = np.reciprocal(np.fmax.reduce(worst, axis=1, initial=1.0))
        out: Vector = ldot * scale[:, None]
        return out

    def _damp(self, rows: NDArray[np.bool_], tails: Vector, command: Vector,
              qdot: Vector) -> NDArray[np.bool_]:
        """Overwrite ``qdot`` with the damped least-squares solution on the rows (n,) where
        the SVD of Jw finds sigma_min < sigma_0; returns those rows, (n,).

        tails: (sum_{i >= 2 - j} s_i, sum_{i >= 2 - j} c_i), (n, 2, 3): Jw's x and z rows
        (the first negated), in reverse order.
        """
        index = np.flatnonzero(rows)
        jw = np.empty((index.size, 3, 3))
        jw[:, 0] = -tails[index, 0, ::-1]
        jw[:, 1] = tails[index, 1, ::-1]
        jw[:, 2] = self._lb
        u, sigma, vt = np.linalg.svd(jw)
        sigma_min = sigma[:, -1]
        damp = sigma_min < self.sigma_threshold
        lambda_sq = (1.0 - (sigma_min / self.sigma_threshold) ** 2) * self.max_damping**2
        gains = sigma / (sigma * sigma + lambda_sq[:, None])
        wv = (self._weight * command[index])[:, :, None]
        solution = np.matmul(np.swapaxes(vt, 1, 2),
                             gains[:, :, None] * np.matmul(np.swapaxes(u, 1, 2), wv))[:, :, 0]
        qdot[index[damp]] = solution[damp]
        out = np.zeros_like(rows)
        out[index[damp]] = True
        return out
