"""Scenario types of the two-link heavy arm (paper §4)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from dtdc_twin.config import (
    ErrorFeedback,
    Flag,
    KeyedError,
    Kilograms,
    NonNegativeSeconds,
    PositiveSeconds,
    Radians,
    ScenarioBase,
    SecondOrderReferenceConfig,
    Strict,
    Unit,
)
from dtdc_twin.plugin_config import ControllerKinds, PluginControllerConfig

PayloadMass = Annotated[Kilograms, Field(ge=0.0, le=5000.0)]

_Kp = Annotated[float, Unit("N·m/rad")]
_Ki = Annotated[float, Unit("N·m/(rad·s)")]
_Kd = Annotated[float, Unit("N·m·s/rad")]
_PerSecondSquared = Annotated[float, Unit("1/s²")]
_PerSecond = Annotated[float, Unit("1/s")]
_Damping = Annotated[float, Unit("N·m·s/rad"), Field(ge=0.0)]
_Friction = Annotated[float, Unit("N·m"), Field(ge=0.0)]


class PayloadChange(Strict):
    """At `time` [s] the payload becomes `mass` [kg] (picked up or dropped)."""

    time: NonNegativeSeconds
    mass: PayloadMass


class TwoLinkPlantConfig(Strict):
    """The two-link heavy arm in MuJoCo (`models/two_link_arm`): payload [kg] at the stick
    tip, its changes during the run, initial joint angles [rad] (None: the `home` keyframe),
    joint viscous damping [N·m·s/rad] and Coulomb friction [N·m] per joint (boom, stick;
    None: the MJCF's values, e.g. calibrated ones from `dtdc-twin calibrate`)."""

    kind: Literal["two_link_arm"]
    payload_mass: PayloadMass = 0.0
    payload_changes: tuple[PayloadChange, ...] = ()
    q0: tuple[Radians, Radians] | None = None
    joint_damping: tuple[_Damping, _Damping] | None = None
    joint_friction: tuple[_Friction, _Friction] | None = None


class PayloadEstimateConfig(Strict):
    """The payload at the stick tip estimated from δ and carried by the design model
    (`payload_estimate.PayloadEstimate`): the estimate converges with `time_constant` [s]."""

    time_constant: PositiveSeconds


class ArmDiscreteTDCConfig(ErrorFeedback):
    """The paper's DT-TDC in its manipulator form, eqs (10)–(15), with its error feedback K
    (K = 0: the paper's) and, optionally, the payload estimated into the design model (none:
    the paper's fixed point-mass model)."""

    kind: Literal["dt_tdc"]
    payload_estimate: PayloadEstimateConfig | None = None


class PIDConfig(Strict):
    """Discrete PID per joint on e = q_d − q, gravity feed-forward from the point-mass model.

    kp [N·m/rad], ki [N·m/(rad·s)], kd [N·m·s/rad], scalar or per joint."""

    kind: Literal["pid"]
    kp: _Kp | tuple[_Kp, ...]
    ki: _Ki | tuple[_Ki, ...] = 0.0
    kd: _Kd | tuple[_Kd, ...] = 0.0
    gravity_feedforward: Flag = True


class ComputedTorqueConfig(Strict):
    """Computed torque with the point-mass model, no δ estimate. kp [1/s²], kd [1/s]."""

    kind: Literal["computed_torque"]
    kp: _PerSecondSquared | tuple[_PerSecondSquared, ...]
    kd: _PerSecond | tuple[_PerSecond, ...]


TwoLinkController = Annotated[
    ArmDiscreteTDCConfig | PIDConfig | ComputedTorqueConfig | PluginControllerConfig,
    ControllerKinds("two_link_arm")]


class TwoLinkScenario(ScenarioBase):
    """A scenario of the heavy arm: joint-angle steps under a second-order reference."""

    plant: TwoLinkPlantConfig
    controller: TwoLinkController
    reference: SecondOrderReferenceConfig

    @model_validator(mode="after")
    def _changes_inside_the_run(self) -> TwoLinkScenario:
        for i, change in enumerate(self.plant.payload_changes):
            if change.time > self.duration:
                raise KeyedError(f"plant.payload_changes.{i}.time", f"{change.time} s is "
                                 f"after the end of the run (duration {self.duration} s)")
        return self
