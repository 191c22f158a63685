"""The two-link heavy arm (boom + stick) in MuJoCo, torque-driven, payload at the stick tip."""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from types import MappingProxyType

import mujoco
import numpy as np

from dtdc_twin.machines.mujoco_plant import Event, MujocoPlant
from dtdc_twin.machines.two_link import names
from dtdc_twin.machines.two_link.model import build_model, set_payload_mass
from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.plant import Vector


class TwoLinkArmPlant(MujocoPlant):
    """Boom and stick with torque motors; only the joint angles are measured.

    Truth groups: ``disturbance``, the lumped unknown in the design model's terms,
    δ₂ = q̈ − D(q)⁻¹(u − G(q)) [rad/s²] (what the DT-TDC's δ̂₂ estimates), with the true
    q̈ at the sample instant under the torque held over the last sample; ``rates`` [rad/s];
    ``torque``, the applied torques [N·m]; ``payload``, its position in the arm plane [m]
    and its mass [kg].

    Args:
      payload_mass: point mass at the stick tip [kg].
      q0: initial joint angles [rad], (2,), at rest.
      period: control period [s].
      design: the point-mass model, used only for the δ₂ truth channel.
      filter_time_constant: sensor low-pass τ_f [s] or None.
      payload_changes: (time [s], new mass [kg]) pairs: payload picked up or dropped.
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

    def __init__(self, payload_mass: float, q0: Sequence[float], period: float,
                 design: PointMassArm, filter_time_constant: float | None,
                 payload_changes: Sequence[tuple[float, float]] = ()) -> None:
        model = build_model(payload_mass)
        self.q0 = np.asarray(q0, dtype=float)
        self.design = design
        events = [Event(t, functools.partial(_set_payload, mass=mass))
                  for t, mass in payload_changes]
        super().__init__(model, period, names.JOINT_POS_SENSORS, filter_time_constant, events)
        self._qpos = np.array([model.joint(j).qposadr[0] for j in names.JOINTS])
        self._dof = np.array([model.joint(j).dofadr[0] for j in names.JOINTS])
        self._payload_body = model.body(names.PAYLOAD_BODY).id
        self._payload_site = model.site(names.PAYLOAD_SITE).id
        self.u_min, self.u_max = model.actuator_ctrlrange.T.copy()

    def _initial_state(self) -> None:
        self.data.qpos[self._qpos] = self.q0

    def tracked(self) -> Vector:
        return self.data.qpos[self._qpos].copy()

    def truth(self) -> Vector:
        d = self.data
        q = d.qpos[self._qpos]
        u = d.actuator_force
        (a, b), (_, c) = self.design.mass_matrix(q)
        rhs = u - self.design.gravity(q)  # D⁻¹ rhs by the 2×2 inverse
        delta = d.qacc[self._dof] - np.array([c * rhs[0] - b * rhs[1],
                                              a * rhs[1] - b * rhs[0]]) / (a * c - b * b)
        x, _, z = d.site_xpos[self._payload_site]
        return np.concatenate([delta, d.qvel[self._dof], u,
                               [x, z, self.model.body_mass[self._payload_body]]])


def _set_payload(model: mujoco.MjModel, data: mujoco.MjData, mass: float) -> None:
    set_payload_mass(model, data, mass)


def home() -> tuple[float, float]:
    """The `home` keyframe's joint angles [rad]."""
    model = build_model()
    key = model.key(names.HOME_KEY)
    q = key.qpos[[model.joint(j).qposadr[0] for j in names.JOINTS]]
    return float(q[0]), float(q[1])
