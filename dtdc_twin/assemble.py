"""Turns a validated `Scenario` into the objects a run needs: plant, controller, reference."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import numpy as np

from dtdc_twin.controllers.base import ControlAffineModel, Controller
from dtdc_twin.controllers.dt_tdc import DiscreteTDC, FiniteDifferenceState
from dtdc_twin.controllers.tdc import TimeDelayControl
from dtdc_twin.errors import ModelError, ScenarioError
from dtdc_twin.machines.excavator.characteristic import SHIPPED, ValveCharacteristic
from dtdc_twin.machines.excavator.controllers import (
    CylinderTDC,
    JoystickCascade,
    ValvePI,
    VelocityLoop,
)
from dtdc_twin.machines.excavator.hydraulics import HydraulicParams
from dtdc_twin.machines.excavator.joystick import JoystickLayer
from dtdc_twin.machines.excavator.kinematics import ExcavatorGeometry
from dtdc_twin.machines.excavator.plant import ExcavatorPlant
from dtdc_twin.machines.first_order import plant as first_order
from dtdc_twin.machines.two_link import plant as two_link
from dtdc_twin.machines.two_link.baselines import ComputedTorque, JointPID
from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.plant import Plant
from dtdc_twin.reference import LinearReference
from dtdc_twin.scenario import (
    ComputedTorqueConfig,
    ContinuousTDCConfig,
    DiscreteTDCConfig,
    ExcavatorPlantConfig,
    FirstOrderPlantConfig,
    FirstOrderReferenceConfig,
    JoystickConfig,
    NaiveTDCConfig,
    PIDConfig,
    Scenario,
    TwoLinkPlantConfig,
    ValvePIConfig,
)

#: Which controllers make sense on which plant, and the reference order each plant needs.
CONTROLLERS = {
    "first_order": ("dt_tdc", "continuous_tdc", "naive_tdc"),
    "two_link_arm": ("dt_tdc", "pid", "computed_torque"),
    "excavator": ("dt_tdc", "valve_pi"),
}
REFERENCES = {"first_order": "first_order", "two_link_arm": "second_order",
              "excavator": "first_order"}


@dataclass(frozen=True)
class Assembly:
    """Everything one run is made of.

    Attributes:
      plant: the truth model.
      controller: the control law, stepped at the scenario period.
      reference: the desired dynamics at the scenario period (also used for the metrics).
    """

    plant: Plant
    controller: Controller
    reference: LinearReference


@dataclass(frozen=True)
class _Design:
    """The a-priori knowledge the controllers of a plant may use."""

    model: ControlAffineModel
    arm: PointMassArm | None = None


def assemble(scenario: Scenario, source: str = "scenario") -> Assembly:
    """Build the plant, reference and controller of `scenario`; `source` names it in errors
    (or the ``--set`` override behind the key at fault)."""
    try:
        return _assemble(scenario, source)
    except ScenarioError as exc:
        origin = scenario.origin(exc.key, source)
        if origin == exc.source:
            raise
        raise ScenarioError(origin, exc.key, exc.message) from None


def _assemble(scenario: Scenario, source: str) -> Assembly:
    kind = scenario.plant.kind
    if scenario.controller.kind not in CONTROLLERS[kind]:
        raise ScenarioError(source, "controller.kind", f"{scenario.controller.kind!r} is not "
                            f"available for plant {kind} (allowed: {', '.join(CONTROLLERS[kind])})")
    if scenario.reference.kind != REFERENCES[kind]:
        raise ScenarioError(source, "reference.kind", f"plant {kind} needs a "
                            f"{REFERENCES[kind]} reference (allowed: {REFERENCES[kind]})")
    excavator = kind == "excavator"
    if scenario.joystick is not None and not excavator:
        raise ScenarioError(source, "joystick", f"only the excavator has a joystick layer, "
                            f"not plant {kind}")
    if getattr(scenario.controller, "characteristic", None) is not None and not excavator:
        raise ScenarioError(source, "controller.characteristic",
                            f"only the excavator's valves have one, not plant {kind}")
    plant, design = _plant(scenario, source)
    reference = _reference(scenario, n_channels=len(plant.tracked_names), source=source)
    if set(plant.tracked_names) != set(scenario.inputs):
        raise ScenarioError(source, "inputs", f"must name exactly the plant's reference "
                            f"channels (allowed: {', '.join(plant.tracked_names)})")
    if isinstance(plant, ExcavatorPlant):
        controller = _excavator_controller(scenario, reference, plant, source)
    else:
        assert design is not None
        controller = _controller(scenario, design, reference, plant, source)
    return Assembly(plant, controller, reference)


def reference_inputs(scenario: Scenario, plant: Plant, t: np.ndarray) -> np.ndarray:
    """r(t_k) for every sample, channels in the plant's tracked order: (N, m)."""
    return np.stack([scenario.inputs[name](t) for name in plant.tracked_names], axis=1)


def _plant(scenario: Scenario, source: str) -> tuple[Plant, _Design | None]:
    """The plant and, for the plants whose controllers take one, the design model."""
    config = scenario.plant
    tau = scenario.sensors.lowpass_time_constant
    if isinstance(config, FirstOrderPlantConfig):
        d = config.disturbance
        plant: Plant = first_order.FirstOrderPlant(
            x0=config.x0, disturbance=d, breakpoints=d.breakpoints() if d else (),
            max_step=config.max_step, filter_time_constant=tau)
        return plant, _Design(first_order.DESIGN_MODEL)
    if isinstance(config, TwoLinkPlantConfig):
        arm = PointMassArm.from_published()
        q0 = config.q0 or two_link.home()
        try:
            arm_plant = two_link.TwoLinkArmPlant(
                config.payload_mass, q0, scenario.period, arm, tau,
                [(c.time, c.mass) for c in config.payload_changes])
        except ValueError as exc:
            raise ScenarioError(source, "period", str(exc)) from None
        lo, hi = arm_plant.model.jnt_range.T
        if np.any(np.asarray(q0) < lo) or np.any(np.asarray(q0) > hi):
            raise ScenarioError(source, "plant.q0", f"{list(q0)} is outside the joint limits "
                                f"(allowed: q1 in [{lo[0]}, {hi[0]}], q2 in [{lo[1]}, {hi[1]}])")
        model = two_link.manipulator_design_model(arm, arm_plant.u_min, arm_plant.u_max)
        return arm_plant, _Design(model, arm)
    return build_excavator(config, scenario.period, tau, source), None


def build_excavator(config: ExcavatorPlantConfig, period: float, tau: float | None,
                    source: str) -> ExcavatorPlant:
    """The excavator plant of a scenario's plant section (also used by `identify`)."""
    known = {f.name for f in dataclasses.fields(HydraulicParams)}
    for key in config.hydraulics:
        if key not in known:
            raise ScenarioError(source, f"plant.hydraulics.{key}", "unknown key in "
                                f"plant.hydraulics (allowed: {', '.join(sorted(known))})")
    try:
        hydraulics = HydraulicParams(**config.hydraulics)  # type: ignore[arg-type]
    except (ModelError, TypeError) as exc:
        raise ScenarioError(source, "plant.hydraulics", str(exc).removeprefix(
            "hydraulics: ")) from None
    force = config.tip_force
    try:
        plant = ExcavatorPlant(config.payload_mass, config.q0, period, hydraulics,
                               config.hydraulic_substeps, config.load_time_constant,
                               None if force is None else (force.x, force.z), tau)
        plant.reset()  # closes the cylinder loops at q0: a pose out of stroke fails here
        return plant
    except ModelError as exc:
        raise ScenarioError(source, "plant.q0", str(exc)) from None
    except ValueError as exc:
        key = "plant.hydraulic_substeps" if "substeps" in str(exc) else "period"
        raise ScenarioError(source, key, str(exc)) from None


def _excavator_controller(scenario: Scenario, reference: LinearReference,
                          plant: ExcavatorPlant, source: str) -> Controller:
    config = scenario.controller
    assert isinstance(config, DiscreteTDCConfig | ValvePIConfig)
    path = config.characteristic or str(SHIPPED)
    try:
        characteristic = ValveCharacteristic.load(path)
    except ModelError as exc:
        raise ScenarioError(source, "controller.characteristic", str(exc)) from None
    joystick_config = scenario.joystick or JoystickConfig()
    geometry = ExcavatorGeometry.from_model(plant.model)
    joystick = JoystickLayer(
        geometry, geometry.stroke_range,
        _per_channel(joystick_config.max_cylinder_speed, 3, "joystick.max_cylinder_speed",
                     source),
        sigma_threshold=joystick_config.sigma_threshold,
        max_damping=joystick_config.max_damping, end_margin=joystick_config.end_margin)
    tau = np.atleast_1d(np.asarray(getattr(scenario.reference, "time_constant", 0.0)))
    if np.ptp(tau) > 0:
        raise ScenarioError(source, "reference.time_constant", "the excavator's bucket and "
                            "cylinder velocity dynamics share one time constant (allowed: a "
                            f"scalar), got {tau.tolist()}")
    loop: VelocityLoop
    if isinstance(config, DiscreteTDCConfig):
        if np.any(np.asarray(config.gain) != 0):
            raise ScenarioError(source, "controller.gain", "the excavator's velocity loops "
                                "use K = 0 (allowed: 0)")
        loop = CylinderTDC(characteristic, reference)
    else:
        kp = _per_channel(config.kp, 3, "controller.kp", source)
        ki = _per_channel(config.ki, 3, "controller.ki", source)
        loop = ValvePI(characteristic if config.feedforward else None, kp, ki,
                       scenario.period)
    return JoystickCascade(joystick, loop, scenario.period)


def _reference(scenario: Scenario, n_channels: int, source: str) -> LinearReference:
    config = scenario.reference
    if isinstance(config, FirstOrderReferenceConfig):
        tau = _per_channel(config.time_constant, n_channels, "reference.time_constant", source)
        return LinearReference.first_order(tau, scenario.period, config.discretization)
    wn = _per_channel(config.natural_frequency, n_channels, "reference.natural_frequency",
                      source)
    zeta = _per_channel(config.damping, n_channels, "reference.damping", source)
    return LinearReference.second_order(wn, zeta, scenario.period, config.discretization)


def _per_channel(value: float | tuple[float, ...], n: int, key: str,
                 source: str) -> np.ndarray:
    values = np.atleast_1d(np.asarray(value, dtype=float))
    if values.size not in (1, n):
        raise ScenarioError(source, key, f"needs 1 or {n} values, got {values.size}")
    return np.broadcast_to(values, (n,)).copy()


def _controller(scenario: Scenario, design: _Design, reference: LinearReference,
                plant: Plant, source: str) -> Controller:
    config = scenario.controller
    n, m = reference.n_states, reference.n_inputs
    if isinstance(config, PIDConfig | ComputedTorqueConfig):
        assert design.arm is not None and design.model.u_min is not None
        u_min, u_max = design.model.u_min, design.model.u_max
        assert u_max is not None
        if isinstance(config, PIDConfig):
            kp, ki, kd = (_per_channel(g, m, f"controller.{k}", source)
                          for k, g in (("kp", config.kp), ("ki", config.ki), ("kd", config.kd)))
            return JointPID(reference, kp, ki, kd,
                            design.arm if config.gravity_feedforward else None, u_min, u_max)
        kp, kd = (_per_channel(g, m, f"controller.{k}", source)
                  for k, g in (("kp", config.kp), ("kd", config.kd)))
        return ComputedTorque(reference, design.arm, kp, kd, u_min, u_max)
    if isinstance(config, DiscreteTDCConfig):
        gain = np.asarray(config.gain, dtype=float)
        gain = gain * np.eye(n) if gain.ndim == 0 else gain
        if gain.shape != (n, n):
            raise ScenarioError(source, "controller.gain",
                                f"must be a scalar or a {n}x{n} matrix, got shape {gain.shape}")
        inner = DiscreteTDC(design.model, reference, gain)
        return inner if n == len(plant.sensor_names) else FiniteDifferenceState(inner)
    if isinstance(config, ContinuousTDCConfig | NaiveTDCConfig):
        delay = round(config.delay / scenario.period) if isinstance(
            config, ContinuousTDCConfig) else 1
        derivative: Literal["forward", "backward"] = (
            "forward" if isinstance(config, ContinuousTDCConfig) else "backward")
        return TimeDelayControl(design.model, reference, delay, derivative)
    raise AssertionError(f"unhandled controller {config!r}")
