"""The two-link heavy arm: boom and stick of a heavy excavator (paper §4, Figs. 3–6)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dtdc_twin import building
from dtdc_twin.config import ScenarioBase
from dtdc_twin.controllers.base import Controller
from dtdc_twin.errors import ScenarioError
from dtdc_twin.machines.spec import ChannelUnits, MachineSpec, View
from dtdc_twin.machines.two_link import names
from dtdc_twin.machines.two_link.baselines import ComputedTorque, JointPID
from dtdc_twin.machines.two_link.config import ComputedTorqueConfig, PIDConfig, TwoLinkScenario
from dtdc_twin.machines.two_link.design import manipulator_design_model
from dtdc_twin.machines.two_link.model import build_model
from dtdc_twin.machines.two_link.payload_estimate import PayloadEstimate
from dtdc_twin.machines.two_link.plant import TwoLinkArmPlant, home
from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.plugin_config import PluginControllerConfig
from dtdc_twin.reference import LinearReference
from dtdc_twin.simulation import Parts


def build(scenarios: Sequence[ScenarioBase], sources: Sequence[str]) -> Parts:
    """The arm of the scenarios' simulations (payloads, their changes and initial poses
    per simulation), the first scenario's controller and reference."""
    typed = [s for s in scenarios if isinstance(s, TwoLinkScenario)]
    assert len(typed) == len(scenarios)
    first = typed[0]
    arm = PointMassArm.from_published()
    q0 = np.array([s.plant.q0 or home() for s in typed])
    with building.keyed(sources, {"period": "period"}):
        plant = TwoLinkArmPlant(
            [s.plant.payload_mass for s in typed], q0, first.period,
            arm, first.sensors.lowpass_time_constant,
            [[(c.time, c.mass) for c in s.plant.payload_changes]
             for s in typed],
            _per_joint(typed, "joint_damping", "dof_damping"),
            _per_joint(typed, "joint_friction", "dof_frictionloss"))
    lo, hi = plant.model.jnt_range.T
    for q, source in zip(q0, sources, strict=True):
        if np.any(q < lo) or np.any(q > hi):
            raise ScenarioError(source, "plant.q0", f"{q.tolist()} is outside the joint limits "
                                f"(allowed: q1 in [{lo[0]}, {hi[0]}], q2 in [{lo[1]}, {hi[1]}])")
    reference = building.reference(first, 2, sources[0])
    return Parts(plant, _controller(first, arm, plant, reference, sources[0]), reference)


def _per_joint(scenarios: Sequence[TwoLinkScenario], key: str,
               field: str) -> np.ndarray | None:
    """Per simulation and joint, the scenarios' `plant.<key>` or the MJCF's `field` where a
    scenario leaves it unset, (n, 2); None if none sets it."""
    values = [getattr(s.plant, key) for s in scenarios]
    if all(v is None for v in values):
        return None
    model = build_model()
    default = getattr(model, field)[[model.joint(j).dofadr[0] for j in names.JOINTS]]
    return np.array([default if v is None else v for v in values], dtype=float)


def _controller(scenario: TwoLinkScenario, arm: PointMassArm, plant: TwoLinkArmPlant,
                reference: LinearReference, source: str) -> Controller:
    config, m = scenario.controller, reference.n_inputs
    if isinstance(config, PluginControllerConfig):
        return building.plugin(config, plant, reference, "two_link_arm", scenario.period,
                               source)
    if isinstance(config, PIDConfig):
        kp, ki, kd = (building.per_channel(g, m, f"controller.{k}", source)
                      for k, g in (("kp", config.kp), ("ki", config.ki), ("kd", config.kd)))
        return JointPID(reference, kp, ki, kd, arm if config.gravity_feedforward else None,
                        plant.u_min, plant.u_max)
    if isinstance(config, ComputedTorqueConfig):
        kp, kd = (building.per_channel(g, m, f"controller.{k}", source)
                  for k, g in (("kp", config.kp), ("kd", config.kd)))
        return ComputedTorque(reference, arm, kp, kd, plant.u_min, plant.u_max)
    estimate = config.payload_estimate
    with building.keyed([source], {"payload_estimate.time_constant":
                                   "controller.payload_estimate.time_constant"}):
        payload = None if estimate is None else PayloadEstimate(
            arm, scenario.period, estimate.time_constant)
    model = manipulator_design_model(arm, plant.u_min, plant.u_max, payload)
    return building.tdc(config, model, reference, len(plant.sensor_names), scenario.period,
                        plant.tracked_names, source, payload)


UNITS = ChannelUnits(
    inputs={"tau1": "N·m", "tau2": "N·m"}, sensors={"q1": "rad", "q2": "rad"},
    tracked={"q1": "rad", "q2": "rad"},
    truth={"disturbance": ("rad/s²", "rad/s²"), "rates": ("rad/s", "rad/s"),
           "torque": ("N·m", "N·m"), "payload": ("m", "m", "kg")},
    # δ̂ of the state (q, q̇): its rows are of q̇ [rad/s] and of q̈ [rad/s²]
    diagnostics={"delta_hat": ("rad/s", "rad/s", "rad/s²", "rad/s²"),
                 "payload_estimate": ("kg",)})

VIEWS = (
    View("Joint angles vs desired", ("tracked", "desired", "measured", "input"), "rad"),
    View("Tracking error", ("error",), "rad"),
    View("Joint torques", ("control", "truth/torque"), "N·m"),
    View("Lumped unknown δ₂ and its estimate δ̂", ("truth/disturbance", "controller/delta_hat"),
         "rad/s²"),
    View("Joint rates", ("truth/rates",), "rad/s", figure=False),
    View("δ̂, rows of the angles", ("controller/delta_hat",), "rad/s", figure=False),
    View("Payload position", ("truth/payload",), "m", figure=False),
    View("Payload mass and its estimate", ("truth/payload", "controller/payload_estimate"),
         "kg", figure=False),
)

SPEC = MachineSpec(kind="two_link_arm", scenario=TwoLinkScenario, build=build, units=UNITS,
                   error_scales={"q1": 0.01, "q2": 0.01},
                   headline=("peak_error_q1", "peak_error_q2", "peak_error_after_q1",
                             "peak_error_after_q2"),
                   batch_keys=("plant.payload_mass", "plant.payload_changes", "plant.q0",
                               "plant.joint_damping", "plant.joint_friction"),
                   views=VIEWS)
