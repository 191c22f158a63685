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
from types import UnionType
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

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

PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
FloatOrList = float | tuple[float, ...]
SecondsOrList = Seconds | tuple[Seconds, ...]

#: Most control samples a run may have (its buffers are held in memory).
MAX_SAMPLES = 10_000_000


class Strict(BaseModel):
    """Base of every scenario section: unknown keys are errors, values frozen, finite."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class KeyedError(ValueError):
    """A cross-field error raised inside validation, with the key path it is about."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(message)
        self.key = key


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
    gain: float | tuple[tuple[float, ...], ...] = 0.0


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


#: A bound on the tracking error: one number, the same in each tracked channel's SI unit, or
#: one per channel (channel → a number in its unit, or a string with a unit: ``"5 mm/s"``).
ErrorBound = PositiveFloat | dict[str, float | str]


class MetricsConfig(Strict):
    """How a run is judged, channel by channel of the tracked quantities.

    transient: the errors "after the transient" are taken for t ≥ transient [s].
    tolerance: the run has `converged` if every channel's |e| ≤ its tolerance over the
      final window.
    final_window: length [s] of the final window.
    max_abs_error: the run `diverged` once any channel's |e| exceeds its bound (or the state
      is not finite).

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
    low: float
    high: float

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
    mean: float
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

    name: str = Field(min_length=1)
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
    seed: int = Field(0, ge=0)
    _overrides: dict[str, str] = PrivateAttr(default_factory=dict)  # key → "key=value"

    @model_validator(mode="after")
    def _times(self) -> ScenarioBase:
        if self.duration < self.period:
            raise KeyedError("duration", f"must be at least one period ({self.period} s)")
        if self.metrics.final_window > self.duration:
            raise KeyedError("metrics.final_window",
                             f"must not exceed duration ({self.duration} s)")
        if self.duration / self.period > MAX_SAMPLES:
            raise KeyedError("duration", f"gives {self.duration / self.period:.3g} samples "
                             f"of period {self.period} s (allowed: at most {MAX_SAMPLES:,})")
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
    """``--set ITEM`` if `key` lies under an overridden key, else `source`."""
    return next((f"--set {o}" for k, o in overridden.items()
                 if key == k or key.startswith(k + ".")), source)
