"""Arm geometry, the law-of-cosines cylinder maps (paper eq. 17) and the bucket kinematics.

Conventions (index i = 0, 1, 2 for boom, stick, bucket):

- The arm moves in the world x-z plane; every hinge turns about -y, so a positive angle turns
  a link's x axis from +x towards +z. q_i is link i relative to link i-1 (the boom relative to
  the base): boom up, stick out and bucket open are positive. The link's world angle is
  theta_i = q_0 + ... + q_i.
- L_i is the pin-to-pin length of cylinder i: from its base pin (on link i-1) to its rod pin
  (on link i). The stroke s_i is the cylinder slide joint position, the quantity the linear
  displacement sensor measures: s_i = L_i - L_min,i, with s_i in [0, s_max,i].
- a_i, b_i are the distances from hinge i to the base pin and to the rod pin, c_i the angle
  from the hinge-to-base-pin ray to the hinge-to-rod-pin ray at q_i = 0, so the angle between
  the rays is q_i + c_i and

      L_i^2 = a_i^2 + b_i^2 - 2 a_i b_i cos(q_i + c_i)                                 (17)

  Over the joint range q_i + c_i stays inside one half-turn, (0, pi) (``branch`` +1: the
  cylinder extends as q_i grows, the boom) or (-pi, 0) (``branch`` -1: it extends as q_i
  falls, the stick and bucket cylinders); that is the branch `joint_angles` returns.
- The bucket pose is (x, z, phi): the bucket tip in the world x-z plane [m] and phi, the world
  angle of the hinge-to-tip line of the bucket [rad], phi = q_0 + q_1 + q_2 + delta_2.

Every function takes arrays whose last axis has length 3 and broadcasts over the others.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from dtdc_twin.errors import ModelError
from dtdc_twin.machines.excavator import names


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angle(s) wrapped into [-pi, pi) [rad]."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def _planar(v: np.ndarray) -> np.ndarray:
    """(x, z) components of 3-D world vector(s)."""
    return v[..., [0, 2]]


def _angle(v: np.ndarray) -> np.ndarray:
    """World angle of planar vector(s) (x, z), counter-clockwise from +x towards +z [rad]."""
    return np.arctan2(v[..., 1], v[..., 0])


@dataclass(frozen=True)
class ExcavatorGeometry:
    """Planar geometry of the arm and its three cylinders; every array is read-only.

    Attributes:
        a: hinge i to the base pin of cylinder i [m], (3,).
        b: hinge i to the rod pin of cylinder i [m], (3,).
        c: offset of eq. (17), q_i + c_i = angle between the two pin rays [rad], (3,).
        branch: sign of q_i + c_i over the joint range, +1 or -1, (3,).
        length_min: pin-to-pin length at zero stroke, L_min [m], (3,).
        stroke_range: stroke ends (slide joint range) [m], (3, 2).
        base: boom hinge (x, z) in the world [m], (2,).
        link_lengths: hinge 0 to hinge 1, hinge 1 to hinge 2, hinge 2 to the tip [m], (3,).
        link_offsets: world angles delta_i of those segments at q = 0 [rad], (3,).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    branch: np.ndarray
    length_min: np.ndarray
    stroke_range: np.ndarray
    base: np.ndarray
    link_lengths: np.ndarray
    link_offsets: np.ndarray

    def __post_init__(self) -> None:
        shapes = {
            "a": (3,),
            "b": (3,),
            "c": (3,),
            "branch": (3,),
            "length_min": (3,),
            "stroke_range": (3, 2),
            "base": (2,),
            "link_lengths": (3,),
            "link_offsets": (3,),
        }
        for field, shape in shapes.items():
            value = np.array(getattr(self, field), dtype=float)
            if value.shape != shape:
                raise ValueError(f"ExcavatorGeometry.{field}: shape {value.shape}, not {shape}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"ExcavatorGeometry.{field}: not finite: {value}")
            value.setflags(write=False)
            object.__setattr__(self, field, value)
        if np.any(self.a <= 0.0) or np.any(self.b <= 0.0):
            raise ValueError(f"pin distances must be positive: a={self.a}, b={self.b}")
        if not np.all(np.abs(self.branch) == 1.0):
            raise ValueError(f"branch must be +1 or -1, got {self.branch}")
        if np.any(self.stroke_range[:, 1] <= self.stroke_range[:, 0]):
            raise ValueError(f"empty stroke range: {self.stroke_range}")

    @classmethod
    def from_model(cls, m: mujoco.MjModel) -> ExcavatorGeometry:
        """Read the geometry from the pin sites and joints of a compiled excavator model.

        Positions are taken at the zero configuration (every joint at 0, not qpos0, which is
        the home pose), where all link frames are at q = 0 and each rod end is at L_min from its
        base pin; the cylinder bodies need not close their loops there.

        Raises:
            ModelError: if a hinge axis is not (0, -1, 0) or a joint range holds a cylinder
                dead point (q + c crossing 0 or pi).
        """
        d = mujoco.MjData(m)
        d.qpos[:] = 0.0
        mujoco.mj_kinematics(m, d)
        hinge_ids = [m.joint(name).id for name in names.HINGES]
        for name, jid in zip(names.HINGES, hinge_ids, strict=True):
            if not np.allclose(d.xaxis[jid], (0.0, -1.0, 0.0)):
                raise ModelError(f"joint {name!r}: world axis {d.xaxis[jid]}, expected (0, -1, 0)")
        hinges = _planar(d.xanchor[hinge_ids])
        base_pins = _planar(np.array([d.site(n).xpos for n in names.BASE_PINS]))
        rod_pins = _planar(np.array([d.site(n).xpos for n in names.ROD_PINS]))
        rod_ends = _planar(np.array([d.site(n).xpos for n in names.ROD_ENDS]))
        to_base, to_rod = base_pins - hinges, rod_pins - hinges
        q_range = m.jnt_range[hinge_ids]
        q_mid = q_range.mean(axis=1)
        # The 2*pi representative of c that puts q + c in [-pi, pi) mid-range.
        c = _wrap(_angle(to_rod) - _angle(to_base) + q_mid) - q_mid
        alpha_lo, alpha_hi = q_range[:, 0] + c, q_range[:, 1] + c
        positive = (alpha_lo > 0.0) & (alpha_hi < np.pi)
        negative = (alpha_lo > -np.pi) & (alpha_hi < 0.0)
        if not np.all(positive | negative):
            bad = [names.HINGES[i] for i in np.flatnonzero(~(positive | negative))]
            raise ModelError(
                f"joints {bad}: q + c crosses 0 or pi over the joint range (a cylinder dead "
                f"point); q + c spans {np.stack([alpha_lo, alpha_hi], axis=1)}"
            )

        tip = _planar(d.site(names.TIP).xpos)
        segments = np.vstack([hinges[1:] - hinges[:-1], tip - hinges[2]])
        return cls(
            a=np.linalg.norm(to_base, axis=1),
            b=np.linalg.norm(to_rod, axis=1),
            c=c,
            branch=np.where(positive, 1.0, -1.0),
            length_min=np.linalg.norm(rod_ends - base_pins, axis=1),
            stroke_range=m.jnt_range[[m.joint(n).id for n in names.SLIDES]],
            base=hinges[0],
            link_lengths=np.linalg.norm(segments, axis=1),
            link_offsets=_angle(segments),
        )

    @property
    def length_range(self) -> np.ndarray:
        """Pin-to-pin lengths at the stroke ends [m], (3, 2)."""
        return self.length_min[:, None] + self.stroke_range

    @property
    def joint_range(self) -> np.ndarray:
        """Hinge angles at the stroke ends, sorted low to high [rad], (3, 2)."""
        return np.sort(joint_angles(self, self.length_range.T).T, axis=1)


def cylinder_lengths(geom: ExcavatorGeometry, q: ArrayLike) -> np.ndarray:
    """Pin-to-pin lengths L = sqrt(a^2 + b^2 - 2 a b cos(q + c)), eq. (17) [m], (..., 3).

    q: hinge angles [rad], (..., 3).
    """
    q = np.asarray(q, dtype=float)
    a, b = geom.a, geom.b
    return np.sqrt(a**2 + b**2 - 2.0 * a * b * np.cos(q + geom.c))


def joint_angles(geom: ExcavatorGeometry, lengths: ArrayLike) -> np.ndarray:
    """Hinge angles q = branch * arccos((a^2 + b^2 - L^2) / (2 a b)) - c [rad], (..., 3).

    The inverse of eq. (17) on the branch of the joint range (module docstring). The arccos
    argument is clipped to [-1, 1], so lengths outside [|a - b|, a + b] (sensor noise at a dead
    point) map to the nearest dead point instead of NaN.

    lengths: pin-to-pin lengths L [m], (..., 3).
    """
    lengths = np.asarray(lengths, dtype=float)
    a, b = geom.a, geom.b
    cos_alpha = np.clip((a**2 + b**2 - lengths**2) / (2.0 * a * b), -1.0, 1.0)
    return geom.branch * np.arccos(cos_alpha) - geom.c


def length_jacobian(geom: ExcavatorGeometry, q: ArrayLike) -> np.ndarray:
    """Diagonal of B(q), dL_i/dq_i = a_i b_i sin(q_i + c_i) / L_i [m/rad], (..., 3).

    q: hinge angles [rad], (..., 3). Cylinder speeds are Ldot = B(q) * qdot elementwise.
    """
    q = np.asarray(q, dtype=float)
    return geom.a * geom.b * np.sin(q + geom.c) / cylinder_lengths(geom, q)


def strokes_to_lengths(geom: ExcavatorGeometry, strokes: ArrayLike) -> np.ndarray:
    """L = L_min + s [m], (..., 3). strokes: slide joint positions s [m], (..., 3)."""
    return geom.length_min + np.asarray(strokes, dtype=float)


def lengths_to_strokes(geom: ExcavatorGeometry, lengths: ArrayLike) -> np.ndarray:
    """s = L - L_min [m], (..., 3). lengths: pin-to-pin lengths L [m], (..., 3)."""
    return np.asarray(lengths, dtype=float) - geom.length_min


def _segment_angles(geom: ExcavatorGeometry, q: ArrayLike) -> np.ndarray:
    """World angles theta_i + delta_i of the three segments [rad], (..., 3)."""
    return np.cumsum(np.asarray(q, dtype=float), axis=-1) + geom.link_offsets


def bucket_pose(geom: ExcavatorGeometry, q: ArrayLike) -> np.ndarray:
    """Bucket pose (x, z, phi): tip position [m] and bucket angle [rad], (..., 3).

        x   = x_0 + sum_i l_i cos(theta_i + delta_i)
        z   = z_0 + sum_i l_i sin(theta_i + delta_i)
        phi = theta_2 + delta_2,   theta_i = q_0 + ... + q_i

    q: hinge angles [rad], (..., 3).
    """
    angles = _segment_angles(geom, q)
    x = geom.base[0] + np.sum(geom.link_lengths * np.cos(angles), axis=-1)
    z = geom.base[1] + np.sum(geom.link_lengths * np.sin(angles), axis=-1)
    return np.stack([x, z, angles[..., 2]], axis=-1)


def jacobian(geom: ExcavatorGeometry, q: ArrayLike) -> np.ndarray:
    """Analytic Jacobian d(x, z, phi)/dq [m/rad; m/rad; 1], (..., 3, 3).

        dx/dq_j   = -sum_{i >= j} l_i sin(theta_i + delta_i)
        dz/dq_j   =  sum_{i >= j} l_i cos(theta_i + delta_i)
        dphi/dq_j =  1

    q: hinge angles [rad], (..., 3). Singular when the stick lines up with the boom.
    """
    angles = _segment_angles(geom, q)
    # tail sums, sum over i >= j, as one product with a lower-triangular matrix of ones
    dx = -(geom.link_lengths * np.sin(angles)) @ _TAIL
    dz = (geom.link_lengths * np.cos(angles)) @ _TAIL
    return np.stack([dx, dz, np.ones_like(dx)], axis=-2)


_TAIL = np.tril(np.ones((3, 3)))
