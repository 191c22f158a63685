"""The controller's design model of the two-link arm: both links as point masses.

The published parameter set (the single source of truth for `models/two_link_arm/arm.xml`,
checked by `tests/test_two_link_model.py`) is the module constants below. Source: the
public MJCF model KennyVilella/excavator_simulator_mujoco, `model/excavator/excavator.xml`
(bodies `boom`, `arm`, `bucket`); see `models/two_link_arm/README.md`.

Frames and signs (same as the MJCF): the arm moves in the world x-z plane, gravity along
-z, origin at the boom foot pin. Each link frame has x along its pin-to-pin line and z
perpendicular to it in the arm plane (upper side); hinges turn about -y, so a positive angle
turns x toward +z. q1 is the boom line angle above horizontal, q2 the stick line angle
relative to the boom line (negative when the stick folds down). A point (a, b) in a link
frame means a [m] along x and b [m] along z. Inertia tuples are MJCF `fullinertia`
(Ixx, Iyy, Izz, Ixy, Ixz, Iyz) [kg·m²] about the centre of mass, in these link frames (the
source uses x along the line, y up, z the hinge axis: its (Ixx, Iyy, Izz, Ixy, Ixz, Iyz)
maps to (Ixx, Izz, Iyy, -Ixz, Ixy, -Iyz) here).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from dtdc_twin.machines.two_link import names
from dtdc_twin.rows import rows_times

GRAVITY = 9.81
"""Gravitational acceleration [m/s²] (MuJoCo's default, as in `arm.xml`)."""

BOOM_LENGTH = 3.845
"""Boom foot pin to boom-stick pin [m] (source point H)."""
BOOM_MASS = 1600.0
"""[kg]"""
BOOM_COM = (1.729, 0.463)
"""Boom centre of mass in the boom frame [m]."""
BOOM_INERTIA = (87.0, 1768.0, 1690.0, -0.2, -14.0, 0.02)
"""Boom inertia about its centre of mass, boom frame [kg·m²]."""

STICK_LENGTH = 1.996
"""Boom-stick pin to stick-bucket pin [m] (source point M); the payload sits there."""
STICK_MASS = 880.0
"""[kg]"""
STICK_COM = (0.476, 0.119)
"""Stick centre of mass in the stick frame [m]."""
STICK_INERTIA = (15.0, 302.0, 290.0, -0.2, 23.0, 0.02)
"""Stick inertia about its centre of mass, stick frame [kg·m²]."""

BUCKET_ANGLE = math.radians(70.0)
"""Bucket frame rotation from the stick frame about -y, at the stick tip [rad]: the
source's bucket reference pose, at which the bucket is welded here."""
BUCKET_MASS = 450.0
"""[kg]"""
BUCKET_COM = (0.231, -0.468)
"""Bucket centre of mass in the bucket frame [m]."""
BUCKET_INERTIA = (77.0, 65.0, 55.0, -0.2, -11.0, 0.02)
"""Bucket inertia about its centre of mass, bucket frame [kg·m²]."""

_POINT_INERTIA = 1e-9
"""Rotational inertia [kg·m²] given to each point mass in `point_mass_mjcf_model`: MuJoCo
refuses moving bodies with inertia below mjMINVAL = 1e-15; this shifts D by at most 2e-9."""

Point = tuple[float, float]


@dataclass(frozen=True)
class PointMassArm:
    """Two links as point masses: D(q) q̈ + G(q) = u (paper §4, the a-priori model).

    Link 1 carries m1 at c1 = r1 (cos φ1, sin φ1) in the boom frame; link 2 carries m2 at
    c2 = r2 (cos φ2, sin φ2) in the stick frame, whose origin is l1 along the boom line.
    In the world x-z plane, p1 = R(q1) c1 and p2 = l1 (cos q1, sin q1) + R(q1 + q2) c2, so

        D11 = m1 r1² + m2 (l1² + r2² + 2 l1 r2 cos(q2 + φ2))
        D12 = D21 = m2 (r2² + l1 r2 cos(q2 + φ2))
        D22 = m2 r2²
        G1 = g [m1 r1 cos(q1 + φ1) + m2 (l1 cos q1 + r2 cos(q1 + q2 + φ2))]
        G2 = g m2 r2 cos(q1 + q2 + φ2)

    det D = m1 m2 r1² r2² + m2² l1² r2² sin²(q2 + φ2) > 0: D is positive definite for
    every q. Left out (left to the TDC's estimate η): distributed inertia, Coriolis and
    centrifugal terms, joint friction and the payload.

    Attributes:
        m1: link-1 point mass [kg].
        m2: link-2 point mass [kg].
        c1: position of m1 in the boom frame [m].
        c2: position of m2 in the stick frame [m].
        l1: link-1 length, pin to pin [m].
        g: gravitational acceleration [m/s²].
    """

    m1: float
    m2: float
    c1: Point
    c2: Point
    l1: float
    g: float = GRAVITY

    def __post_init__(self) -> None:
        for label, value in (("m1", self.m1), ("m2", self.m2), ("l1", self.l1)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{label} must be finite and > 0, got {value}")
        for label, c in (("c1", self.c1), ("c2", self.c2)):
            if not (all(map(math.isfinite, c)) and math.hypot(*c) > 0.0):
                raise ValueError(f"{label} must be finite and off the joint axis, got {c}")
        if not (math.isfinite(self.g) and self.g >= 0.0):
            raise ValueError(f"g must be finite and >= 0, got {self.g}")

    @classmethod
    def from_published(cls) -> PointMassArm:
        """Boom at its centre of mass; stick and bucket lumped at their joint one."""
        bucket_com = _in_parent_frame(BUCKET_COM, (STICK_LENGTH, 0.0), BUCKET_ANGLE)
        m2 = STICK_MASS + BUCKET_MASS
        c2 = (
            (STICK_MASS * STICK_COM[0] + BUCKET_MASS * bucket_com[0]) / m2,
            (STICK_MASS * STICK_COM[1] + BUCKET_MASS * bucket_com[1]) / m2,
        )
        return cls(m1=BOOM_MASS, m2=m2, c1=BOOM_COM, c2=c2, l1=BOOM_LENGTH)

    @functools.cached_property
    def _coefficients(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(P (6, 2), φ (6,), M (11, 6)), computed once: the cosines c = cos(P q + φ),

            c = [cos(q1 + φ1), cos q1, cos(q2 + φ2), cos(q1 + q2 + φ2), cos 2(q2 + φ2), 1],

        and `terms` = M c, every entry of which is linear in c (det D by
        sin²(q2 + φ2) = [1 − cos 2(q2 + φ2)]/2).
        """
        (r1, phi1), (r2, phi2) = _polar(self.c1), _polar(self.c2)
        m1, m2, l1, g = self.m1, self.m2, self.l1, self.g
        P = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.0, 2.0], [0.0, 0.0]])
        phase = np.array([phi1, 0.0, phi2, phi2, 2.0 * phi2, 0.0])
        d11 = [0.0, 0.0, 2.0 * m2 * l1 * r2, 0.0, 0.0, m1 * r1**2 + m2 * (l1**2 + r2**2)]
        d12 = [0.0, 0.0, m2 * l1 * r2, 0.0, 0.0, m2 * r2**2]
        d22 = [0.0, 0.0, 0.0, 0.0, 0.0, m2 * r2**2]
        s2 = (m2 * l1 * r2) ** 2 / 2.0  # m2² l1² r2² sin²(q2 + φ2) = s2 (1 − c5)
        det = [0.0, 0.0, 0.0, 0.0, -s2, m1 * m2 * (r1 * r2) ** 2 + s2]
        g2 = [0.0, 0.0, 0.0, g * m2 * r2, 0.0, 0.0]
        g1 = [g * m1 * r1, g * m2 * l1, 0.0, g * m2 * r2, 0.0, 0.0]
        neg = [-v for v in d12]
        M = np.array([d11, d12, d12, d22, d22, neg, neg, d11, det, g1, g2])
        for a in (P, phase, M):
            a.setflags(write=False)
        return P, phase, M

    def terms(self, q: np.ndarray) -> np.ndarray:
        """Everything the design model needs at q (n, 2) [rad], unchecked: (n, 11) rows

            [D11, D12, D21, D22,  D22, −D12, −D21, D11,  det D,  G1, G2]

        (D row-major, its adjugate, its determinant, G), from one product per row (the
        per-sample path of `mass_matrix`, `gravity` and the design model)."""
        P, phase, M = self._coefficients
        return rows_times(M, np.cos(rows_times(P, q) + phase))

    def mass_matrix(self, q: npt.ArrayLike) -> np.ndarray:
        """D(q) [kg·m²], (n, 2, 2), symmetric positive definite; q: joint angles [rad],
        (n, 2). One configuration is a batch of one: ``mass_matrix(q[None])[0]``."""
        return self.terms(_joint_angles(q))[:, :4].reshape(-1, 2, 2)

    def gravity(self, q: npt.ArrayLike) -> np.ndarray:
        """G(q) [N·m], (n, 2): joint torques that hold the arm still; q: [rad], (n, 2)."""
        return self.terms(_joint_angles(q))[:, 9:]


def point_mass_mjcf_model(arm: PointMassArm) -> mujoco.MjModel:
    """A MuJoCo model of exactly `arm`'s point masses, with the arm's joint names and signs.

    No damping, friction, limits, armature or actuators: its `mj_fullM` and `qfrc_bias`
    at zero velocity are D(q) and G(q) (up to `_POINT_INERTIA`).
    """
    spec = mujoco.MjSpec()
    spec.option.gravity = [0.0, 0.0, -arm.g]
    parent = spec.worldbody
    for body, joint, pos, mass, com in (
        (names.BOOM_BODY, names.BOOM_JOINT, (0.0, 0.0), arm.m1, arm.c1),
        (names.STICK_BODY, names.STICK_JOINT, (arm.l1, 0.0), arm.m2, arm.c2),
    ):
        parent = parent.add_body(
            name=body,
            pos=[pos[0], 0.0, pos[1]],
            mass=mass,
            ipos=[com[0], 0.0, com[1]],
            inertia=[_POINT_INERTIA] * 3,
            explicitinertial=True,
        )
        parent.add_joint(name=joint, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, -1.0, 0.0])
    return spec.compile()


def _joint_angles(q: npt.ArrayLike) -> np.ndarray:
    q_arr = np.asarray(q, dtype=float)
    if q_arr.ndim != 2 or q_arr.shape[1] != 2:
        raise ValueError(f"q must have shape (n, 2), got {q_arr.shape}")
    return q_arr


def _polar(c: Point) -> tuple[float, float]:
    return math.hypot(*c), math.atan2(c[1], c[0])


def _in_parent_frame(p: Point, origin: Point, angle: float) -> Point:
    """Point p of a child frame at `origin`, rotated by `angle` [rad], in the parent frame."""
    cos, sin = math.cos(angle), math.sin(angle)
    return (origin[0] + cos * p[0] - sin * p[1], origin[1] + sin * p[0] + cos * p[1])
