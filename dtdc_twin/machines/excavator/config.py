"""Scenario types of the small-scale excavator (paper §5)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator

from dtdc_twin.config import (
    FirstOrderReferenceConfig,
    FloatOrList,
    PositiveFloat,
    ScenarioBase,
    Strict,
    all_positive,
)
from dtdc_twin.plugin_config import ControllerKinds, PluginControllerConfig
from dtdc_twin.signals import Signal


class TipForceConfig(Strict):
    """An external force at the bucket tip, world x and z components [N] (e.g. digging)."""

    x: Signal | None = None
    z: Signal | None = None


class ExcavatorPlantConfig(Strict):
    """The small-scale excavator in MuJoCo (`models/excavator`) with its hydraulics.

    payload_mass [kg] in the bucket; q0 hinge angles [rad] (None: the `home` keyframe);
    hydraulics: overrides of `HydraulicParams` fields (pump_flow [m³/s], relief_pressure
    [Pa], dead_zone (3,), servo_time_constant [s], …); hydraulic_substeps: hydraulic updates
    per control period; load_time_constant: pressure build-up lag [s]."""

    kind: Literal["excavator"]
    payload_mass: Annotated[float, Field(ge=0.0, le=2.0)] = 0.0
    q0: tuple[float, float, float] | None = None
    hydraulics: dict[str, float | tuple[float, ...]] = Field(default_factory=dict)
    hydraulic_substeps: Annotated[int, Field(ge=1)] = 4
    load_time_constant: PositiveFloat = 0.05
    tip_force: TipForceConfig | None = None


class CylinderTDCConfig(Strict):
    """The paper's eq (16) per cylinder, on the identified valve characteristic Γ
    (`characteristic`: its CSV table; default the shipped one)."""

    kind: Literal["dt_tdc"]
    characteristic: str | None = None


class ValvePIConfig(Strict):
    """Baseline: Γ⁻¹ feed-forward plus PI on each cylinder's velocity error;
    kp [1/(m/s)], ki [1/m] (kp = ki = 0: feed-forward alone)."""

    kind: Literal["valve_pi"]
    kp: FloatOrList = 0.0
    ki: FloatOrList = 0.0
    feedforward: bool = True
    characteristic: str | None = None


class JoystickConfig(Strict):
    """The inverse-Jacobian joystick layer (eq 18): speed limit per cylinder [m/s],
    slow-down distance before a stroke end [m], damping threshold and maximum [m]."""

    max_cylinder_speed: FloatOrList = 0.035
    end_margin: PositiveFloat = 0.005
    sigma_threshold: PositiveFloat = 0.03
    max_damping: PositiveFloat = 0.03

    @field_validator("max_cylinder_speed")
    @classmethod
    def _positive(cls, v: FloatOrList) -> FloatOrList:
        return all_positive(v)


ExcavatorController = Annotated[CylinderTDCConfig | ValvePIConfig | PluginControllerConfig,
                                ControllerKinds("excavator")]


class ExcavatorScenario(ScenarioBase):
    """A scenario of the excavator: a joystick command through the two-stage controller."""

    plant: ExcavatorPlantConfig
    controller: ExcavatorController
    reference: FirstOrderReferenceConfig
    joystick: JoystickConfig = JoystickConfig()
