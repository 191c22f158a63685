"""Scenario files: typed, validated, frozen.

A scenario is a YAML mapping (see `scenarios/` and the README for the keys). `load()` reads
it, applies ``key.path=value`` overrides, validates it and returns a frozen `Scenario`; any
problem raises `ScenarioError` naming the file, the key path and what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import UnionType
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import numpy as np
import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)

from dtdc_twin.errors import ScenarioError
from dtdc_twin.signals import Signal

PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
FloatOrList = float | tuple[float, ...]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# --- plants -------------------------------------------------------------------------------


class FirstOrderPlantConfig(_Strict):
    """The paper's example ẋ = cos(x) + u + d(t)."""

    kind: Literal["first_order"]
    x0: float = 0.0
    disturbance: Signal | None = None
    max_step: PositiveFloat = 5e-3


class PayloadChange(_Strict):
    """At `time` [s] the payload becomes `mass` [kg] (picked up or dropped)."""

    time: NonNegativeFloat
    mass: Annotated[float, Field(ge=0.0, le=5000.0)]


class TwoLinkPlantConfig(_Strict):
    """The two-link heavy arm in MuJoCo (`models/two_link_arm`)."""

    kind: Literal["two_link_arm"]
    payload_mass: Annotated[float, Field(ge=0.0, le=5000.0)] = 0.0
    payload_changes: tuple[PayloadChange, ...] = ()
    q0: tuple[float, float] | None = None  # joint angles [rad]; None: the `home` keyframe


class TipForceConfig(_Strict):
    """An external force at the bucket tip, world x and z components [N] (e.g. digging)."""

    x: Signal | None = None
    z: Signal | None = None


class ExcavatorPlantConfig(_Strict):
    """The small-scale excavator in MuJoCo (`models/excavator`) with its hydraulics.

    hydraulics: overrides of `HydraulicParams` fields (pump_flow [m³/s], relief_pressure
    [Pa], dead_zone (3,), servo_time_constant [s], …). hydraulic_substeps: hydraulic updates
    per control period. load_time_constant: pressure build-up lag [s]."""

    kind: Literal["excavator"]
    payload_mass: Annotated[float, Field(ge=0.0, le=2.0)] = 0.0
    q0: tuple[float, float, float] | None = None  # hinge angles [rad]; None: `home`
    hydraulics: dict[str, float | tuple[float, ...]] = Field(default_factory=dict)
    hydraulic_substeps: Annotated[int, Field(ge=1)] = 4
    load_time_constant: PositiveFloat = 0.05
    tip_force: TipForceConfig | None = None


PlantConfig = Annotated[FirstOrderPlantConfig | TwoLinkPlantConfig | ExcavatorPlantConfig,
                        Field(discriminator="kind")]


# --- controllers --------------------------------------------------------------------------


class DiscreteTDCConfig(_Strict):
    """The paper's DT-TDC, eqs (2)–(6); `gain` is K: a scalar (K = k·I) or an n×n matrix."""

    kind: Literal["dt_tdc"]
    gain: float | tuple[tuple[float, ...], ...] = 0.0
    characteristic: str | None = None  # excavator: identified Γ file (default: shipped)


class ContinuousTDCConfig(_Strict):
    """Youcef-Toumi & Ito's TDC with delay L, run at the (fine) scenario period."""

    kind: Literal["continuous_tdc"]
    delay: PositiveFloat


class NaiveTDCConfig(_Strict):
    """The continuous law discretized with T = L and a delayed backward difference."""

    kind: Literal["naive_tdc"]


class PIDConfig(_Strict):
    """Discrete PID per joint on e = q_d − q, gravity feed-forward from the point-mass model.

    kp [N·m/rad], ki [N·m/(rad·s)], kd [N·m·s/rad], scalar or per joint."""

    kind: Literal["pid"]
    kp: FloatOrList
    ki: FloatOrList = 0.0
    kd: FloatOrList = 0.0
    gravity_feedforward: bool = True


class ValvePIConfig(_Strict):
    """Excavator baseline: Γ⁻¹ feed-forward plus PI on each cylinder's velocity error;
    kp [1/(m/s)], ki [1/m] (kp = ki = 0: feed-forward alone)."""

    kind: Literal["valve_pi"]
    kp: FloatOrList = 0.0
    ki: FloatOrList = 0.0
    feedforward: bool = True
    characteristic: str | None = None


class ComputedTorqueConfig(_Strict):
    """Computed torque with the point-mass model, no δ estimate. kp [1/s²], kd [1/s]."""

    kind: Literal["computed_torque"]
    kp: FloatOrList
    kd: FloatOrList


ControllerConfig = Annotated[
    DiscreteTDCConfig | ContinuousTDCConfig | NaiveTDCConfig | PIDConfig
    | ComputedTorqueConfig | ValvePIConfig, Field(discriminator="kind")]


class JoystickConfig(_Strict):
    """The inverse-Jacobian joystick layer of the excavator (eq 18): speed limit per cylinder
    [m/s], slow-down distance before a stroke end [m], damping threshold and maximum [m]."""

    max_cylinder_speed: FloatOrList = 0.035

    @field_validator("max_cylinder_speed")
    @classmethod
    def _positive(cls, v: FloatOrList) -> FloatOrList:
        return _all_positive(v)
    end_margin: PositiveFloat = 0.005
    sigma_threshold: PositiveFloat = 0.03
    max_damping: PositiveFloat = 0.03


# --- reference, sensors, metrics ------------------------------------------------------------


class FirstOrderReferenceConfig(_Strict):
    """ẋ_d = (r − x_d)/τ per channel."""

    kind: Literal["first_order"]
    time_constant: FloatOrList = 1.0
    discretization: Literal["exact", "euler"] = "exact"

    @field_validator("time_constant")
    @classmethod
    def _positive(cls, v: FloatOrList) -> FloatOrList:
        return _all_positive(v)


class SecondOrderReferenceConfig(_Strict):
    """q̈_d = ωₙ²(r − q_d) − 2ζωₙ q̇_d per channel."""

    kind: Literal["second_order"]
    natural_frequency: FloatOrList
    damping: FloatOrList
    discretization: Literal["exact", "euler"] = "euler"

    @field_validator("natural_frequency", "damping")
    @classmethod
    def _positive(cls, v: FloatOrList) -> FloatOrList:
        return _all_positive(v)


ReferenceConfig = Annotated[
    FirstOrderReferenceConfig | SecondOrderReferenceConfig, Field(discriminator="kind")]


def _all_positive(v: FloatOrList) -> FloatOrList:
    values = v if isinstance(v, tuple) else (v,)
    if not values or any(not (x > 0 and math.isfinite(x)) for x in values):
        raise ValueError(f"must be positive and finite, got {v}")
    return v


class SensorConfig(_Strict):
    """What the controller's measurement goes through, in order: an analog first-order
    low-pass before sampling (time constant [s], none if null), additive Gaussian noise
    (standard deviation, sensor units), then quantization (step, sensor units; 0 = none)."""

    lowpass_time_constant: PositiveFloat | None = None
    noise_std: NonNegativeFloat = 0.0
    quantization: NonNegativeFloat = 0.0


class MetricsConfig(_Strict):
    """How a run is judged.

    transient: the errors "after the transient" are taken for t ≥ transient [s].
    tolerance: the run has `converged` if |e| ≤ tolerance over the final window.
    final_window: length [s] of the final window.
    max_abs_error: the run `diverged` once |e| exceeds it (or the state is not finite).
    """

    transient: NonNegativeFloat = 0.0
    tolerance: PositiveFloat = 1e-2
    final_window: PositiveFloat = 0.5
    max_abs_error: PositiveFloat = 10.0


class UniformUncertainty(_Strict):
    """The scenario key `key` drawn uniformly from [low, high] per Monte-Carlo sample."""

    key: str = Field(min_length=1)
    kind: Literal["uniform"]
    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self) -> UniformUncertainty:
        if self.high < self.low:
            raise ValueError(f"high ({self.high}) must not be below low ({self.low})")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))


class NormalUncertainty(_Strict):
    """The scenario key `key` drawn from N(mean, std²) per Monte-Carlo sample."""

    key: str = Field(min_length=1)
    kind: Literal["normal"]
    mean: float
    std: NonNegativeFloat

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.normal(self.mean, self.std))


Uncertainty = Annotated[UniformUncertainty | NormalUncertainty, Field(discriminator="kind")]


# --- the scenario -------------------------------------------------------------------------

#: Most control samples a run may have (its buffers are held in memory).
MAX_SAMPLES = 10_000_000


class Scenario(_Strict):
    """A complete, validated run description; times in seconds."""

    name: str = Field(min_length=1)
    description: str = ""
    plant: PlantConfig
    controller: ControllerConfig
    reference: ReferenceConfig
    inputs: dict[str, Signal] = Field(min_length=1)
    period: PositiveFloat
    duration: PositiveFloat
    sensors: SensorConfig = SensorConfig()
    metrics: MetricsConfig = MetricsConfig()
    joystick: JoystickConfig | None = None
    uncertainty: tuple[Uncertainty, ...] = ()
    seed: int = Field(0, ge=0)
    _overrides: dict[str, str] = PrivateAttr(default_factory=dict)  # key → "key=value"

    @model_validator(mode="after")
    def _combinations(self) -> Scenario:
        if self.duration < self.period:
            raise _KeyedError("duration", f"must be at least one period ({self.period} s)")
        c = self.controller
        if isinstance(c, ContinuousTDCConfig):
            ratio = c.delay / self.period
            if round(ratio) < 2 or abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise _KeyedError(
                    "controller.delay",
                    f"must be an integer multiple (>= 2) of period: delay {c.delay} s, "
                    f"period {self.period} s")
        if self.metrics.final_window > self.duration:
            raise _KeyedError("metrics.final_window",
                              f"must not exceed duration ({self.duration} s)")
        return self

    @model_validator(mode="after")
    def _sizes_and_times(self) -> Scenario:
        if self.duration / self.period > MAX_SAMPLES:
            raise _KeyedError("duration", f"gives {self.duration / self.period:.3g} samples "
                              f"of period {self.period} s (allowed: at most {MAX_SAMPLES:,})")
        changes = getattr(self.plant, "payload_changes", ())
        for i, change in enumerate(changes):
            if change.time > self.duration:
                raise _KeyedError(f"plant.payload_changes.{i}.time", f"{change.time} s is "
                                  f"after the end of the run (duration {self.duration} s)")
        return self

    def origin(self, key: str, source: str) -> str:
        """Where the value at `key` came from: the ``--set`` override that set it, or
        `source` (the file), for errors found after validation."""
        return _origin(self._overrides, key, source)

    @property
    def n_samples(self) -> int:
        """Number of control samples N: t_k = k·T for k = 0 … N−1, plus the final state."""
        return math.floor(self.duration / self.period + 1e-9)


class _KeyedError(ValueError):
    """A cross-field error raised inside validation, with the key it is about."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(message)
        self.key = key


# --- loading ------------------------------------------------------------------------------


def load(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read, override and validate a scenario file.

    Args:
      path: the YAML file.
      overrides: ``key.path=value`` strings; value is parsed as YAML (``period=0.02``,
        ``controller.kind=naive_tdc``, ``plant.payload_mass=300``).
    """
    source = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ScenarioError(source, "", f"cannot read file ({exc.strerror})") from None
    return parse(text, source, overrides)


def parse(text: str, source: str, overrides: Sequence[str] = ()) -> Scenario:
    """Validate scenario YAML `text`; `source` names it in error messages."""
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise ScenarioError(source, "", f"not valid YAML{where}: {problem}") from None
    if not isinstance(raw, dict):
        raise ScenarioError(source, "", "must be a YAML mapping of scenario keys "
                            f"(allowed: {_names(Scenario.model_fields)})")
    overridden = {}
    for item in overrides:
        key, _ = _apply_override(raw, item)
        overridden[key] = item
    return validate(raw, source, overridden)


def validate(raw: Mapping[str, Any], source: str,
             overridden: Mapping[str, str] | None = None) -> Scenario:
    """Validate a raw mapping; errors at an overridden key name the override as the source."""
    overridden = dict(overridden or {})
    try:
        scenario = Scenario.model_validate(raw)
    except ValidationError as exc:
        error = exc.errors(include_url=False)[0]
        key, message = _describe(error, raw)
        raise ScenarioError(_origin(overridden, key, source), key, message) from None
    scenario._overrides = overridden
    return scenario


def _origin(overridden: Mapping[str, str], key: str, source: str) -> str:
    """``--set ITEM`` if `key` lies under an overridden key, else `source`."""
    return next((f"--set {o}" for k, o in overridden.items()
                 if key == k or key.startswith(k + ".")), source)


def dump(scenario: Scenario) -> str:
    """The scenario as YAML, every default filled in (what a run actually used)."""
    return yaml.safe_dump(scenario.model_dump(mode="json", by_alias=True), sort_keys=False)


def with_overrides(scenario: Scenario, overrides: Sequence[str], source: str) -> Scenario:
    """A copy of `scenario` with ``key.path=value`` overrides applied and re-validated."""
    raw = scenario.model_dump(mode="json", by_alias=True, exclude_unset=True)
    overridden = {}
    for item in overrides:
        key, _ = _apply_override(raw, item)
        overridden[key] = item
    return validate(raw, source, overridden)


def _apply_override(raw: dict[str, Any], item: str) -> tuple[str, Any]:
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError(f"--set {item}", "", "expected key.path=value")
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        raise ScenarioError(f"--set {item}", key, "value is not valid YAML") from None
    node = raw
    parts = key.split(".")
    for depth, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ScenarioError(f"--set {item}", ".".join(parts[: depth + 1]),
                                "is not a mapping, cannot set a key inside it")
        node = child
    node[parts[-1]] = value
    return key, value


# --- turning pydantic's errors into one line ---------------------------------------------


def _describe(error: Mapping[str, Any], raw: Any) -> tuple[str, str]:
    """(key path, message) for one pydantic error on `raw`, allowed values spelt out."""
    kind, ctx, value = error["type"], error.get("ctx") or {}, error.get("input")
    if kind == "value_error" and isinstance(ctx.get("error"), _KeyedError):
        return ctx["error"].key, str(ctx["error"])
    loc = list(error["loc"])
    path, holder = _locate(loc[:-1] if kind == "missing" else loc, raw)
    if kind == "missing":
        path.append(str(loc[-1]))
    key = ".".join(path)
    if kind == "extra_forbidden":
        allowed = _names(holder.model_fields) if holder else "none"
        where = f" in {'.'.join(path[:-1])}" if len(path) > 1 else ""
        return key, f"unknown key{where} (allowed: {allowed})"
    if kind == "missing":
        return key, "required key is missing"
    if kind == "union_tag_invalid":
        allowed = str(ctx.get("expected_tags", "")).replace("'", "")
        return f"{key}.kind" if key else "kind", (
            f"unknown kind {ctx.get('tag')!r} (allowed: {allowed})")
    if kind == "union_tag_not_found":
        return key, "needs a 'kind' key"
    message = str(error["msg"]).removeprefix("Value error, ").replace("Input should be", "must be")
    if kind.endswith(("_type", "_parsing")):
        message = f"{message}, got {value!r}"
    return key, message


def _locate(loc: Sequence[Any], raw: Any) -> tuple[list[str], type[BaseModel] | None]:
    """Follow pydantic's `loc` through the raw data: the user's key path (union-member
    labels dropped) and the model class holding the last key."""
    path: list[str] = []
    node: Any = raw
    annotation: Any = Scenario
    holder: type[BaseModel] | None = None
    for part in loc:
        if isinstance(node, dict) and part in node:
            model = _model_of(annotation, node)
            holder = model
            if model is not None:
                field = next((f for n, f in model.model_fields.items()
                              if (f.alias or n) == part), None)
                annotation = field.annotation if field else Any
            else:
                annotation = _mapping_value(annotation)
            path.append(str(part))
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            path.append(str(part))
            node, annotation = node[part], Any
    return path, holder


def _members(annotation: Any) -> list[Any]:
    """The alternatives of a (possibly Annotated, Optional) union annotation."""
    if get_origin(annotation) is Annotated:
        return _members(get_args(annotation)[0])
    if get_origin(annotation) in (Union, UnionType):
        return [m for a in get_args(annotation) for m in _members(a)]
    return [annotation]


def _model_of(annotation: Any, node: Mapping[str, Any]) -> type[BaseModel] | None:
    """The model class among `annotation`'s alternatives that validates `node`."""
    models = [m for m in _members(annotation) if isinstance(m, type) and issubclass(m, BaseModel)]
    if len(models) == 1:
        return models[0]
    for model in models:
        tag = model.model_fields.get("kind")
        if tag is not None and node.get("kind") in get_args(tag.annotation):
            return model
    return None


def _mapping_value(annotation: Any) -> Any:
    for member in _members(annotation):
        if get_origin(member) is dict:
            return get_args(member)[1]
    return Any


def _names(fields: Mapping[str, Any]) -> str:
    return ", ".join(f.alias or name for name, f in fields.items())
