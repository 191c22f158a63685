"""The small-scale Liebherr excavator: boom, stick and bucket cylinders fed by a hydraulic
truth model, under the joystick layer and per-cylinder DT-TDC (paper §5, Figs. 7–12)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dtdc_twin import building
from dtdc_twin.config import ScenarioBase
from dtdc_twin.errors import ModelError, ScenarioError
from dtdc_twin.machines.excavator.analysis import METRIC_UNITS, excavator_analysis
from dtdc_twin.machines.excavator.characteristic import SHIPPED, ValveCharacteristic
from dtdc_twin.machines.excavator.config import (
    CylinderTDCConfig,
    ExcavatorPlantConfig,
    ExcavatorScenario,
    ValvePIConfig,
)
from dtdc_twin.machines.excavator.controllers import (
    CYLINDERS,
    CylinderTDC,
    JoystickCascade,
    ValvePI,
    VelocityLoop,
    velocity_design_model,
)
from dtdc_twin.machines.excavator.crossing import DeadZoneCrossing
from dtdc_twin.machines.excavator.hydraulics import HydraulicParams
from dtdc_twin.machines.excavator.joystick import JoystickLayer
from dtdc_twin.machines.excavator.kinematics import ExcavatorGeometry
from dtdc_twin.machines.excavator.plant import ExcavatorPlant
from dtdc_twin.machines.excavator.servo import ServoModel
from dtdc_twin.machines.spec import ChannelUnits, MachineSpec, View
from dtdc_twin.plugin_config import PluginControllerConfig
from dtdc_twin.reference import LinearReference
from dtdc_twin.simulation import Parts

#: The keys a component's errors are about, by the component's parameter name.
_KEYS = {"period": "period", "substeps": "plant.hydraulic_substeps", "q0": "plant.q0"}


def build_plant(configs: Sequence[ExcavatorPlantConfig], period: float, tau: float | None,
                sources: Sequence[str]) -> ExcavatorPlant:
    """The excavator of scenarios' plant sections, one simulation each (also used by
    `identify`); the sections differ only in payload, q0 and hydraulics."""
    hydraulics = [hydraulic_params(c, s) for c, s in zip(configs, sources, strict=True)]
    first = configs[0]
    force = first.tip_force
    with building.keyed(sources, _KEYS):
        plant = ExcavatorPlant(
            [c.payload_mass for c in configs], [c.q0 for c in configs], period, hydraulics,
            first.hydraulic_substeps, first.load_time_constant,
            None if force is None else (force.x, force.z), tau)
        plant.reset()  # closes the cylinder loops at q0: a pose out of stroke fails here
    return plant


def hydraulic_params(config: ExcavatorPlantConfig, source: str) -> HydraulicParams:
    """The hydraulic truth parameters of a plant section (its overrides of the defaults,
    validated in SI by `ExcavatorPlantConfig`)."""
    try:
        return HydraulicParams(**config.hydraulics)  # type: ignore[arg-type]
    except (ModelError, TypeError) as exc:
        raise ScenarioError(source, "plant.hydraulics", str(exc).removeprefix(
            "hydraulics: ")) from None


def build(scenarios: Sequence[ScenarioBase], sources: Sequence[str]) -> Parts:
    """The excavator of the scenarios' simulations, the first one's two-stage controller
    and its desired velocity dynamics."""
    typed = [s for s in scenarios if isinstance(s, ExcavatorScenario)]
    assert len(typed) == len(scenarios)
    first, source = typed[0], sources[0]
    plant = build_plant([s.plant for s in typed], first.period,
                        first.sensors.lowpass_time_constant, sources)
    tau = np.atleast_1d(np.asarray(first.reference.time_constant))
    if np.ptp(tau) > 0:
        raise ScenarioError(source, "reference.time_constant", "the excavator's bucket and "
                            "cylinder velocity dynamics share one time constant (allowed: a "
                            f"scalar), got {tau.tolist()}")
    reference = building.reference(first, 3, source)
    config = first.controller
    controller = (
        building.plugin(config, plant, reference, "excavator", first.period, source)
        if isinstance(config, PluginControllerConfig) else
        _controller(first, config, plant, reference, source))
    return Parts(plant, controller, reference)


def _controller(scenario: ExcavatorScenario, config: CylinderTDCConfig | ValvePIConfig,
                plant: ExcavatorPlant, reference: LinearReference,
                source: str) -> JoystickCascade:
    try:
        characteristic = ValveCharacteristic.load(config.characteristic or str(SHIPPED))
    except ModelError as exc:
        raise ScenarioError(source, "controller.characteristic", str(exc)) from None
    joystick_config = scenario.joystick
    geometry = ExcavatorGeometry.from_model(plant.model)
    joystick = JoystickLayer(
        geometry, geometry.stroke_range,
        building.per_channel(joystick_config.max_cylinder_speed, 3,
                             "joystick.max_cylinder_speed", source),
        sigma_threshold=joystick_config.sigma_threshold,
        max_damping=joystick_config.max_damping, end_margin=joystick_config.end_margin)
    loop: VelocityLoop
    if isinstance(config, CylinderTDCConfig):
        gain = building.error_gain(
            config, velocity_design_model(characteristic, scenario.period), reference,
            False, CYLINDERS, source)
        crossing = None
        if config.crossing is not None:
            c = config.crossing
            with building.keyed([source], {f"crossing.{k}": f"controller.crossing.{k}"
                                           for k in ("rate", "margin", "motion_threshold",
                                                     "servo_time_constant")}):
                crossing = DeadZoneCrossing(characteristic, scenario.period, c.rate, c.margin,
                                            c.motion_threshold, c.servo_time_constant, c.park)
        servo = None
        if config.servo_model is not None:
            with building.keyed([source], {"servo_model.time_constant":
                                           "controller.servo_model.time_constant"}):
                servo = ServoModel(config.servo_model.time_constant, scenario.period)
        loop = CylinderTDC(characteristic, reference, gain, crossing, servo)
    else:
        kp = building.per_channel(config.kp, 3, "controller.kp", source)
        ki = building.per_channel(config.ki, 3, "controller.ki", source)
        loop = ValvePI(characteristic if config.feedforward else None, kp, ki,
                       scenario.period)
    return JoystickCascade(joystick, loop, scenario.period)


UNITS = ChannelUnits(
    inputs={"u_boom": "1", "u_stick": "1", "u_bucket": "1"},  # normalised PWM
    sensors={"s_boom": "m", "s_stick": "m", "s_bucket": "m"},
    tracked={"vx": "m/s", "vz": "m/s", "omega": "rad/s"},
    truth={"disturbance": ("N", "N"), "cylinder_velocity": ("m/s",) * 3, "spool": ("1",) * 3,
           "flow": ("m³/s",) * 6, "pressure": ("Pa",) * 7, "force": ("N",) * 3,
           "tip": ("m", "m", "rad"), "constraint": ("m",)},
    diagnostics={"setpoint": ("m/s",) * 3, "velocity": ("m/s",) * 3,
                 "joystick_status": ("1",), "delta_hat": ("m/s²",) * 3, "w": ("m/s",) * 3,
                 "crossing": ("1",) * 3, "spool_model": ("1",) * 3})

VIEWS = (
    View("Bucket tip velocity vs joystick", ("tracked", "desired", "input"), "m/s"),
    View("Bucket angular rate vs joystick", ("tracked", "desired", "input"), "rad/s"),
    View("Cylinder velocity: set point, measured, true, Γ(u) asked",
         ("controller/setpoint", "controller/velocity", "truth/cylinder_velocity",
          "controller/w"), "m/s"),
    View("PWM command and spool",
         ("control", "truth/spool", "controller/crossing", "controller/spool_model"), "1"),
    View("Tip path vs commanded", ("path/tip", "path/commanded"), "m"),
    View("Path error", ("path/error",), "m", "mm"),
    View("Bucket angle drift", ("path/error",), "rad"),
    View("Flows: into the cylinders, bypass, relief, make-up", ("truth/flow",), "m³/s",
         "L/min"),
    View("Pressures: supply and chambers, absolute", ("truth/pressure",), "Pa", "bar"),
    View("External force at the tip", ("truth/disturbance",), "N"),
    View("δ̂: the cylinder acceleration Γ missed", ("controller/delta_hat",), "m/s²"),
    View("Tracking error, tip velocity", ("error",), "m/s", figure=False),
    View("Tracking error, angular rate", ("error",), "rad/s", figure=False),
    View("Cylinder strokes", ("measured",), "m", figure=False),
    View("Cylinder forces", ("truth/force",), "N", figure=False),
    View("Bucket tip position", ("truth/tip",), "m", figure=False),
    View("Bucket angle", ("truth/tip",), "rad", figure=False),
    View("Loop-closure violation", ("truth/constraint",), "m", figure=False),
    View("Joystick layer status (1 damped, 2 scaled, 4 stroke end)",
         ("controller/joystick_status",), "1", figure=False),
)

SPEC = MachineSpec(kind="excavator", scenario=ExcavatorScenario, build=build, units=UNITS,
                   error_scales={"vx": 0.005, "vz": 0.005, "omega": 0.05},
                   error_norms={"tip_speed": ("vx", "vz")},
                   headline=("rms_error_tip_speed", "peak_error_tip_speed",
                             "rms_error_omega", "peak_error_omega", "peak_levelling_error"),
                   batch_keys=("plant.payload_mass", "plant.q0", "plant.hydraulics"),
                   views=VIEWS, metric_units=METRIC_UNITS, analyse=excavator_analysis)
