"""The two-link heavy arm (boom + stick) in MuJoCo, torque-driven, payload at the stick tip."""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from types import MappingProxyType

import numpy as np
from mujoco import batch as mj_batch
from numpy.typing import ArrayLike

from dtdc_twin.machines.mujoco_plant import Event, MujocoPlant
from dtdc_twin.machines.two_link import names
from dtdc_twin.machines.two_link.model import build_model
from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.plant import Vector


class TwoLinkArmPlant(MujocoPlant):
    """Boom and stick with torque motors, n simulations; only the joint angles are measured.

    Truth groups: ``disturbance``, the lumped unknown in the design model's terms,
    δ₂ = q̈ − D(q)⁻¹(u − G(q)) [rad/s²] (what the DT-TDC's δ̂₂ estimates), with the true
    q̈ at the sample instant under the torque held over the last sample; ``rates`` [rad/s];
    ``torque``, the applied torques [N·m]; ``payload``, its position in the arm plane [m]
    and its mass [kg].

    Args:
      payload_mass: point mass at the stick tip per simulation [kg], (n,).
      q0: initial joint angles per simulation [rad], (n, 2), at rest.
      period: control period [s].
      design: the point-mass model, used only for the δ₂ truth channel.
      filter_time_constant: sensor low-pass τ_f [s] or None.
      payload_changes: per simulation, (time [s], new mass [kg]) pairs: payload picked up or
        dropped.
      joint_damping: viscous damping per simulation and joint [N·m·s/rad], (n, 2) (the
        MJCF's ``dof_damping``); None: the model's values.
      joint_friction: Coulomb friction per simulation and joint [N·m], (n, 2) (the MJCF's
        ``dof_frictionloss``); None: the model's values.
      qd0: initial joint rates per simulation [rad/s], (n, 2); None: at rest.
    """

    input_names: tuple[str, ...] = ("tau1", "tau2")
    sensor_names: tuple[str, ...] = ("q1", "q2")
    tracked_names: tuple[str, ...] = ("q1", "q2")
    truth_groups: Mapping[str, tuple[str, ...]] = MappingProxyType({
        "disturbance": ("q1_dot", "q2_dot"),  # δ₂ = q̈ − D⁻¹(u − G) [rad/s²]
        "rates": ("q1_dot", "q2_dot"),
        "torque": ("tau1", "tau2"),
        "payload": ("x", "z", "mass"),
    })

    def __init__(self, payload_mass: ArrayLike, q0: ArrayLike, period: float,
                 design: PointMassArm, filter_time_constant: float | None,
                 payload_changes: Sequence[Sequence[tuple[float, float]]] = (),
                 joint_damping: ArrayLike | None = None, joint_friction: ArrayLike | None = None,
                 qd0: ArrayLike | None = None) -> None:
        self.payload_mass = np.asarray(payload_mass, dtype=float).reshape(-1)
        n = self.payload_mass.size
        model = build_model()
        self.q0 = np.broadcast_to(np.asarray(q0, dtype=float), (n, 2)).copy()
        self.design = design
        self._payload_body = model.body(names.PAYLOAD_BODY).id
        events = [[Event(t, functools.partial(self._set_payload, mass=mass))
                   for t, mass in changes] for changes in payload_changes]
        super().__init__(model, n, period, names.JOINTS, filter_time_constant, events)
        self._qpos = np.array([model.joint(j).qposadr[0] for j in names.JOINTS])
        self._dof = np.array([model.joint(j).dofadr[0] for j in names.JOINTS])
        self._payload_site = model.site(names.PAYLOAD_SITE).id
        self.u_min, self.u_max = model.actuator_ctrlrange.T.copy()
        self._qacc = self.batch.bind("qacc")
        self._force = self.batch.bind("actuator_force")
        self._site_xpos = self.batch.bind("site_xpos")
        self._mass = self.batch.expand("body_mass")
        self.qd0 = np.zeros((n, 2)) if qd0 is None else np.broadcast_to(
            np.asarray(qd0, dtype=float), (n, 2)).copy()
        for field, values in (("dof_damping", joint_damping),
                              ("dof_frictionloss", joint_friction)):
            if values is not None:  # per-simulation model fields, kept by every reset
                self.batch.expand(field)[:, self._dof] = np.broadcast_to(
                    np.asarray(values, dtype=float), (n, 2))

    def _set_masses(self) -> None:
        self._mass[:, self._payload_body] = self.payload_mass

    def _set_payload(self, batch: mj_batch.Batch, i: int, mass: float) -> None:
        """Simulation i's payload becomes `mass` [kg] (a point mass: no inertia to rescale);
        the mass-derived constants follow, the state is kept."""
        self._mass[i, self._payload_body] = mass
        batch.set_const(ids=[i])

    def _initial_state(self) -> None:
        self.qpos[:, self._qpos] = self.q0
        self.qvel[:, self._dof] = self.qd0

    def tracked(self) -> Vector:
        return self.qpos[:, self._qpos]

    def truth(self) -> Vector:
        q = self.qpos[:, self._qpos]
        u = self._force
        D = self.design.mass_matrix(q)
        a, b, c = D[:, 0, 0], D[:, 0, 1], D[:, 1, 1]
        rhs = u - self.design.gravity(q)  # D⁻¹ rhs by the 2×2 inverse
        det = a * c - b * b
        delta = self._qacc[:, self._dof] - np.stack(
            [c * rhs[:, 0] - b * rhs[:, 1], a * rhs[:, 1] - b * rhs[:, 0]], axis=1) / det[:, None]
        tip = self._site_xpos[:, self._payload_site]
        return np.concatenate([delta, self.qvel[:, self._dof], u, tip[:, [0, 2]],
                               self._mass[:, [self._payload_body]]], axis=1)


def home() -> tuple[float, float]:
    """The `home` keyframe's joint angles [rad]."""
    model = build_model()
    key = model.key(names.HOME_KEY)
    q = key.qpos[[model.joint(j).qposadr[0] for j in names.JOINTS]]
    return float(q[0]), float(q[1])
