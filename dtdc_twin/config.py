"""The typed, frozen parts of a scenario that every machine shares.

A machine's scenario type (``dtdc_twin/machines/<machine>/config.py``) subclasses
`ScenarioBase` and fixes the types of ``plant``, ``controller`` and ``reference``, so that a
combination the machine cannot run (a joystick on the arm, a PID on the excavator) cannot be
written: it fails validation with the key and the allowed kinds.

Every number is in SI, its unit given by its type (`dtdc_twin.units`: `Seconds`, `Kilograms`,
`Pascals`, …): a plain number is in that unit, a string with a unit (``period: 20 ms``) is
converted to it, a wrong dimension is an error naming the key and the unit expected.
`unit_of` reads the unit of any scenario key back. Values whose unit is that of a machine's
channel (signals, sensor noise, the tolerance of the tracking error) are plain numbers in
the channel's SI unit (`MachineSpec.units`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from types import UnionType
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator
from pydantic import Strict as _StrictType

from dtdc_twin.inputs import quote
from dtdc_twin.signals import Signal
from dtdc_twin.units import (
    CubicMetresPerSecond,
    Dimensionless,
    Hertz,
    Kilograms,
    KilogramsPerCubicMetre,
    Metres,
    MetresPerSecond,
    Newtons,
    NonNegativeSeconds,
    Pascals,
    PerSecond,
    PositiveMetres,
    PositiveSeconds,
    Radians,
    RadiansPerSecond,
    Seconds,
    SquareMetres,
    Unit,
    unit_in,
)

__all__ = [  # the types of every dimension, used by every section
    "CubicMetresPerSecond", "Dimensionless", "Hertz", "Kilograms", "KilogramsPerCubicMetre",
    "Metres", "MetresPerSecond", "Newtons", "NonNegativeSeconds", "Pascals", "PerSecond",
    "PositiveMetres", "PositiveSeconds", "Radians", "RadiansPerSecond", "Seconds",
    "SquareMetres", "Unit"]

#: A number where a scenario takes one: an int or a float, never a bool (`true` is not 1)
#: nor a string (`'0.02'` is not 0.02).
Real = Annotated[float, _StrictType()]
#: A whole number (not 1.0, not `true`, not `'3'`).
Integer = Annotated[int, _StrictType()]
#: true or false (not 1, not `'yes'`).
Flag = Annotated[bool, _StrictType()]
PositiveFloat = Annotated[Real, Field(gt=0.0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[Real, Field(ge=0.0, allow_inf_nan=False)]
FloatOrList = Real | tuple[Real, ...]
SecondsOrList = Seconds | tuple[Seconds, ...]

#: Most control samples a run may have (its buffers are held in memory).
MAX_SAMPLES = 10_000_000
#: Finest sensor quantization step (sensor units): a finer one makes y/q overflow.
MIN_QUANTIZATION = 1e-12
#: A scenario name names files (``runs/<name>.rrd``): letters, digits, ``_ - . +``, not a
#: leading dot, at most 100 characters.
NAME_PATTERN = re.compile(r"[A-Za-z0-9_+-][A-Za-z0-9_.+-]{0,99}")


class Strict(BaseModel):
    """Base of every scenario section: unknown keys are errors, values frozen, finite."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


@dataclass(frozen=True)
class EntryDefaults:
    """Metadata of a mapping field whose entries override the fields of a dataclass: the
    default of entry `key` is that field's default (``key[i]`` overrides start from it)."""

    factory: Callable[[], Any]

    def default(self, key: str) -> Any:
        return getattr(self.factory(), key, None)


class KeyedError(ValueError):
    """A cross-field error raised inside validation, with the key path it is about and the
    other keys it depends on (an override of any of them is named as its source)."""

    def __init__(self, key: str, message: str, related: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.key = key
        self.related = related


def all_positive(v: FloatOrList) -> FloatOrList:
    """Validator: a positive finite number or a non-empty tuple of them."""
    values = v if isinstance(v, tuple) else (v,)
    if not values or any(not (x > 0 and math.isfinite(x)) for x in values):
        raise ValueError(f"must be positive and finite, got {v}")
    return v


# --- the shared control laws ---------------------------------------------------------------


class DiscreteTDCConfig(Strict):
    """The paper's DT-TDC, eqs (2)–(6); `gain` is K: a scalar (K = k·I) or an n×n matrix."""

    kind: Literal["dt_tdc"]
    gain: Real | tuple[tuple[Real, ...], ...] = 0.0

    @field_validator("gain")
    @classmethod
    def _square(cls, v: float | tuple[tuple[float, ...], ...]) -> Any:
        if isinstance(v, tuple) and any(len(row) != len(v) for row in v):
            raise ValueError(f"must be a scalar or a square matrix (n rows of n numbers), got "
                             f"rows of {', '.join(str(len(row)) for row in v)} numbers")
        return v


class ContinuousTDCConfig(Strict):
    """Youcef-Toumi & Ito's TDC with delay L [s], run at the (fine) scenario period."""

    kind: Literal["continuous_tdc"]
    delay: PositiveSeconds


class NaiveTDCConfig(Strict):
    """The continuous law discretized with T = L and a delayed backward difference."""

    kind: Literal["naive_tdc"]


# --- reference, sensors, metrics, uncertainty -----------------------------------------------


class FirstOrderReferenceConfig(Strict):
    """ẋ_d = (r − x_d)/τ per channel; τ [s]."""

    kind: Literal["first_order"]
    time_constant: SecondsOrList = 1.0
    discretization: Literal["exact", "euler"] = "exact"

    @field_validator("time_constant")
    @classmethod
    def _positive(cls, v: FloatOrList) -> FloatOrList:
        return all_positive(v)


class SecondOrderReferenceConfig(Strict):
    """q̈_d = ωₙ²(r − q_d) − 2ζωₙ q̇_d per channel; ωₙ [rad/s], ζ [-]."""

    kind: Literal["second_order"]
    natural_frequency: RadiansPerSecond | tuple[RadiansPerSecond, ...]
    damping: Dimensionless | tuple[Dimensionless, ...]
    discretization: Literal["exact", "euler"] = "euler"

    @field_validator("natural_frequency", "damping")
    @classmethod
    def _positive(cls, v: FloatOrList) -> FloatOrList:
        return all_positive(v)


class SensorConfig(Strict):
    """What the controller's measurement goes through, in order: an analog first-order
    low-pass before sampling (time constant [s], none if null), additive Gaussian noise
    (standard deviation, sensor units), then quantization (step, sensor units; 0 = none)."""

    lowpass_time_constant: PositiveSeconds | None = None
    noise_std: NonNegativeFloat = 0.0
    quantization: NonNegativeFloat = 0.0

    @field_validator("quantization")
    @classmethod
    def _resolvable(cls, v: float) -> float:
        if 0.0 < v < MIN_QUANTIZATION:
            raise ValueError(f"must be 0 (none) or at least {MIN_QUANTIZATION:g} sensor "
                             f"units, got {v:g}")
        return v


#: A bound on the tracking error: one number, the same in each tracked channel's SI unit, or
#: one per channel (channel → a number in its unit, or a string with a unit: ``"5 mm/s"``).
ErrorBound = PositiveFloat | dict[str, float | str]


class MetricsConfig(Strict):
    """How a run is judged, channel by channel of the tracked quantities.

    transient: the errors "after the transient" are taken for t ≥ transient [s]; it must
      end before the run does.
    tolerance: the run has `converged` if every channel's |e| ≤ its tolerance over the
      final window.
    final_window: length [s] of the final window, at least one period.
    max_abs_error: after the transient, the run has `diverged` once any channel's |e|
      exceeds its bound (a transient may overshoot it: a sampled loop's first overshoot is
      no divergence); at any time, a run whose measurement or error is not finite has
      diverged.

    `tolerance` and `max_abs_error` are `ErrorBound`s: a plain number is in each channel's
    own unit (0.01 is 0.01 m/s for the excavator's V_x and 0.01 rad/s for its Ω); a mapping
    names every tracked channel (`MachineSpec.units.tracked` gives their units).
    """

    transient: NonNegativeSeconds = 0.0
    tolerance: ErrorBound = 1e-2
    final_window: PositiveSeconds = 0.5
    max_abs_error: ErrorBound = 10.0


class UniformUncertainty(Strict):
    """The scenario key `key` drawn uniformly from [low, high] per Monte-Carlo sample."""

    key: str = Field(min_length=1)
    kind: Literal["uniform"]
    low: Real
    high: Real

    @model_validator(mode="after")
    def _ordered(self) -> UniformUncertainty:
        if self.high < self.low:
            raise ValueError(f"high ({self.high}) must not be below low ({self.low})")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))


class NormalUncertainty(Strict):
    """The scenario key `key` drawn from N(mean, std²) per Monte-Carlo sample."""

    key: str = Field(min_length=1)
    kind: Literal["normal"]
    mean: Real
    std: NonNegativeFloat

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.normal(self.mean, self.std))


Uncertainty = Annotated[UniformUncertainty | NormalUncertainty, Field(discriminator="kind")]


# --- the scenario ----------------------------------------------------------------------------


class ScenarioBase(Strict):
    """A complete, validated run description; times in seconds.

    Subclasses (one per machine) declare ``plant``, ``controller``, ``reference`` and any
    machine section (the excavator's ``joystick``) with their machine's types.
    """

    name: str
    description: str = ""
    plant: Any
    controller: Any
    reference: Any
    inputs: dict[str, Signal] = Field(min_length=1)
    period: PositiveSeconds
    duration: PositiveSeconds
    sensors: SensorConfig = SensorConfig()
    metrics: MetricsConfig = MetricsConfig()
    uncertainty: tuple[Uncertainty, ...] = ()
    seed: Integer = Field(0, ge=0)
    _overrides: dict[str, str] = PrivateAttr(default_factory=dict)  # key → "key=value"

    @field_validator("name")
    @classmethod
    def _file_name(cls, v: str) -> str:
        if NAME_PATTERN.fullmatch(v) is None:
            raise ValueError("must be a file name, it names runs/<name>.rrd (allowed: 1 to 100 "
                             "letters, digits, _ - . +, not starting with a dot), got "
                             f"{quote(v)}")
        return v

    @model_validator(mode="after")
    def _times(self) -> ScenarioBase:
        period, duration, metrics = self.period, self.duration, self.metrics
        if duration < period:
            raise KeyedError("duration", f"must be at least one period ({period:g} s)",
                             ("period",))
        ratio = duration / period
        if ratio > MAX_SAMPLES:
            raise KeyedError("duration", f"gives {ratio:.3g} samples of period {period:g} s "
                             f"(allowed: at most {MAX_SAMPLES:,})", ("period",))
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise KeyedError("duration", f"must be a whole number of periods ({period:g} s), "
                             f"got {ratio:.6g} periods: e.g. {math.floor(ratio) * period:g} "
                             f"or {math.ceil(ratio) * period:g} s", ("period",))
        if metrics.transient >= duration:
            raise KeyedError("metrics.transient", f"must end before the run does (duration "
                             f"{duration:g} s), got {metrics.transient:g} s", ("duration",))
        if metrics.final_window > duration:
            raise KeyedError("metrics.final_window",
                             f"must not exceed duration ({duration} s)", ("duration",))
        if metrics.final_window < period * (1 - 1e-9):
            raise KeyedError("metrics.final_window", f"must hold at least one sample: at "
                             f"least period ({period:g} s), got {metrics.final_window:g} s",
                             ("period",))
        return self

    def origin(self, key: str, source: str) -> str:
        """Where the value at `key` came from: the ``--set`` override that set it, or
        `source` (the file), for errors found after validation."""
        return origin(self._overrides, key, source)

    @property
    def n_samples(self) -> int:
        """Number of control samples N: t_k = k·T for k = 0 … N−1, plus the final state."""
        return math.floor(self.duration / self.period + 1e-9)


def unit_of(scenario_type: type[BaseModel], key: str) -> str | None:
    """The SI unit of the values at dotted `key` of a scenario type (``plant.payload_mass``
    → ``kg``), None where the key has no unit of its own (a channel's value, a name)."""
    annotation: Any = scenario_type
    for part in key.split("."):
        field = _field(annotation, part)
        if field is None:
            return None
        unit = unit_in(field.metadata)
        annotation = field.annotation
        if unit is not None:
            return unit
    return _unit_of_annotation(annotation)


def _field(annotation: Any, name: str) -> Any:
    for member in _members(annotation):
        if isinstance(member, type) and issubclass(member, BaseModel):
            field = member.model_fields.get(name)
            if field is not None:
                return field
    return None


def _members(annotation: Any) -> list[Any]:
    if get_origin(annotation) is Annotated:
        return _members(get_args(annotation)[0])
    if get_origin(annotation) in (Union, UnionType, tuple):
        return [m for a in get_args(annotation) if a is not Ellipsis for m in _members(a)]
    return [annotation]


def _unit_of_annotation(annotation: Any) -> str | None:
    """The unit of an annotation (or of the first of its alternatives that has one)."""
    if get_origin(annotation) is Annotated:
        unit = unit_in(get_args(annotation)[1:])
        if unit is not None:
            return unit
        return _unit_of_annotation(get_args(annotation)[0])
    if get_origin(annotation) in (Union, UnionType, tuple):
        return next((u for a in get_args(annotation) if a is not Ellipsis
                     if (u := _unit_of_annotation(a)) is not None), None)
    return None


def origin(overridden: dict[str, str], key: str, source: str) -> str:
    """``--set ITEM`` if `key` lies under an overridden key or an overridden key lies under
    `key` (an error about a section that an override reached into), else `source`."""
    return next((f"--set {o}" for k, o in reversed(overridden.items())
                 if key == k or key.startswith(k + ".") or k.startswith(key + ".")), source)
