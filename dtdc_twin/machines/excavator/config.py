"""Scenario types of the small-scale excavator (paper §5)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, field_validator

from dtdc_twin.config import (
    Dimensionless,
    EntryDefaults,
    ErrorFeedback,
    FirstOrderReferenceConfig,
    Flag,
    FloatOrList,
    Integer,
    KeyedError,
    Kilograms,
    MetresPerSecond,
    PerSecond,
    PositiveMetres,
    PositiveSeconds,
    Radians,
    ScenarioBase,
    Strict,
    Unit,
    all_positive,
)
from dtdc_twin.machines.excavator.hydraulics import HydraulicParams
from dtdc_twin.plugin_config import ControllerKinds, PluginControllerConfig
from dtdc_twin.signals import Signal
from dtdc_twin.units import UnitError, to_si


class TipForceConfig(Strict):
    """An external force at the bucket tip, world x and z components [N] (e.g. digging)."""

    x: Signal | None = None
    z: Signal | None = None


class ExcavatorPlantConfig(Strict):
    """The small-scale excavator in MuJoCo (`models/excavator`) with its hydraulics.

    payload_mass [kg] in the bucket; q0 hinge angles [rad] (None: the `home` keyframe);
    hydraulics: overrides of `HydraulicParams` fields (pump_flow [m³/s], relief_pressure
    [Pa above tank], tank_pressure and vapour_pressure [Pa, absolute], dead_zone (3,),
    servo_time_constant [s], …), each in its SI unit (`HydraulicParams.UNITS`) or written
    with a unit (``10 bar``, ``0.5 L/min``), inside its `HydraulicParams.PLAUSIBLE` range;
    hydraulic_substeps: hydraulic updates per control period; load_time_constant: pressure
    build-up lag [s]."""

    kind: Literal["excavator"]
    payload_mass: Annotated[Kilograms, Field(ge=0.0, le=2.0)] = 0.0
    q0: tuple[Radians, Radians, Radians] | None = None
    hydraulics: Annotated[dict[str, float | tuple[float, ...]],
                          EntryDefaults(HydraulicParams)] = Field(default_factory=dict)
    hydraulic_substeps: Annotated[Integer, Field(ge=1, le=100)] = 4
    load_time_constant: PositiveSeconds = 0.05
    tip_force: TipForceConfig | None = None

    @field_validator("hydraulics", mode="before")
    @classmethod
    def _hydraulics_in_si(cls, raw: Any) -> Any:
        return hydraulics_in_si(raw) if isinstance(raw, dict) else raw


def hydraulics_in_si(raw: dict[str, Any]) -> dict[str, Any]:
    """`plant.hydraulics` overrides as SI numbers: known keys only, each value of its
    field's dimension (`HydraulicParams.UNITS`), inside its plausible range, the shape of
    its default (3 values for the per-valve ``dead_zone``)."""
    defaults = HydraulicParams()
    known = sorted(HydraulicParams.UNITS)
    out: dict[str, Any] = {}
    for name, value in raw.items():
        key = f"plant.hydraulics.{name}"
        if name not in HydraulicParams.UNITS:
            raise KeyedError(key, f"unknown key in plant.hydraulics (allowed: {', '.join(known)})")
        unit, default = HydraulicParams.UNITS[name], getattr(defaults, name)
        if isinstance(default, tuple):  # per valve; one value stands for all of them
            value = value if isinstance(value, list | tuple) else [value] * len(default)
            if len(value) != len(default):
                raise KeyedError(key, f"needs {len(default)} values (one per valve: boom, "
                                 f"stick, bucket) or one for all, got {len(value)}")
            out[name] = tuple(_plausible(key, name, v, unit) for v in value)
        else:
            out[name] = _plausible(key, name, value, unit)
    return out


def _plausible(key: str, name: str, value: Any, unit: str) -> float:
    try:
        number = to_si(value, unit)
    except UnitError as exc:
        raise KeyedError(key, str(exc)) from None
    if not isinstance(number, int | float):
        raise KeyedError(key, f"must be a number in {unit} or a string with a unit, "
                         f"got {value!r}")
    low, high = HydraulicParams.PLAUSIBLE[name]
    if not low <= number <= high:
        hint = "" if isinstance(value, str) else " (plain numbers are in SI: write the " \
            "unit, e.g. '10 bar', '0.5 L/min', '16 mm')"
        raise KeyedError(key, f"{number:g} {unit} is outside the plausible range "
                         f"{low:g} … {high:g} {unit}{hint}")
    return float(number)


class CrossingConfig(Strict):
    """A start from standstill through the dead zone (`crossing.DeadZoneCrossing`): the
    command jumps to `margin` [-] inside the identified edge and ramps outward at `rate`
    [1/s] until the cylinder moves faster than `motion_threshold` [m/s]; the spool is
    predicted with a first-order servo model of `servo_time_constant` [s]; with `park`, a
    cylinder standing with no set point rests at the middle of the identified dead zone."""

    rate: Annotated[PerSecond, Field(gt=0.0)]
    margin: Annotated[Dimensionless, Field(ge=0.0, lt=1.0)] = 0.1
    motion_threshold: Annotated[MetresPerSecond, Field(gt=0.0)] = 5e-4
    servo_time_constant: PositiveSeconds = 0.04
    park: Flag = False


class ServoModelConfig(Strict):
    """The controller's first-order model of the valve servos (`servo.ServoModel`), of
    `time_constant` [s]: the command leads the predicted spool onto the law's, and δ is
    estimated from the predicted spool."""

    time_constant: PositiveSeconds


class CylinderTDCConfig(ErrorFeedback):
    """The paper's eq (16) per cylinder, on the identified valve characteristic Γ
    (`characteristic`: its CSV table; default the shipped one), with the error feedback K
    on the cylinder velocity errors (K = 0: the paper's; `error_poles`: one pole per
    cylinder) and, optionally, a dead-zone `crossing` and a `servo_model` (none: the
    paper's law)."""

    kind: Literal["dt_tdc"]
    characteristic: Annotated[str, Field(min_length=1)] | None = None
    crossing: CrossingConfig | None = None
    servo_model: ServoModelConfig | None = None


_ValveKp = Annotated[float, Unit("s/m")]
_ValveKi = Annotated[float, Unit("1/m")]


class ValvePIConfig(Strict):
    """Baseline: Γ⁻¹ feed-forward plus PI on each cylinder's velocity error;
    kp [1/(m/s)], ki [1/m] (kp = ki = 0: feed-forward alone)."""

    kind: Literal["valve_pi"]
    kp: _ValveKp | tuple[_ValveKp, ...] = 0.0
    ki: _ValveKi | tuple[_ValveKi, ...] = 0.0
    feedforward: Flag = True
    characteristic: Annotated[str, Field(min_length=1)] | None = None


class JoystickConfig(Strict):
    """The inverse-Jacobian joystick layer (eq 18): speed limit per cylinder [m/s],
    slow-down distance before a stroke end [m], damping threshold and maximum [m]."""

    max_cylinder_speed: MetresPerSecond | tuple[MetresPerSecond, ...] = 0.035
    end_margin: PositiveMetres = 0.005
    sigma_threshold: PositiveMetres = 0.03
    max_damping: PositiveMetres = 0.03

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
