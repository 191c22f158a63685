"""Scalar input signals of time: references, joystick profiles, disturbances.

Every signal is a frozen pydantic model (so a scenario file validates it) with
calling `signal(t)` vectorised over t [s] and `breakpoints()`, the times where it is not smooth, so
that integrators can split their steps there.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field, Strict, model_validator

from dtdc_twin.units import Hertz, NonNegativeSeconds, Seconds

#: A number: an int or a float, never a bool nor a string.
Real = Annotated[float, Strict()]


class _Signal(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    def __call__(self, t: ArrayLike) -> NDArray[np.float64]:
        """Signal value at times t [s], same shape as t."""
        raise NotImplementedError

    def breakpoints(self) -> tuple[float, ...]:
        """Times [s] where the signal or its derivative jumps."""
        return ()


class Constant(_Signal):
    """s(t) = value."""

    kind: Literal["constant"]
    value: Real

    def __call__(self, t: ArrayLike) -> NDArray[np.float64]:
        return np.full(np.shape(t), self.value, dtype=float)


class Step(_Signal):
    """s(t) = initial for t < time, final afterwards (the step is taken at t = time)."""

    kind: Literal["step"]
    time: NonNegativeSeconds = 0.0
    initial: Real = 0.0
    final: Real

    def __call__(self, t: ArrayLike) -> NDArray[np.float64]:
        return np.where(np.asarray(t, dtype=float) >= self.time, self.final, self.initial)

    def breakpoints(self) -> tuple[float, ...]:
        return (self.time,)


class Ramp(_Signal):
    """Goes linearly from `initial` at `start` to `final` at `end`, constant outside."""

    kind: Literal["ramp"]
    start: NonNegativeSeconds
    end: Seconds
    initial: Real = 0.0
    final: Real

    @model_validator(mode="after")
    def _ordered(self) -> Ramp:
        if self.end <= self.start:
            raise ValueError(f"end ({self.end}) must be after start ({self.start})")
        return self

    def __call__(self, t: ArrayLike) -> NDArray[np.float64]:
        return np.interp(np.asarray(t, dtype=float), [self.start, self.end],
                         [self.initial, self.final])

    def breakpoints(self) -> tuple[float, ...]:
        return (self.start, self.end)


class Piecewise(_Signal):
    """Through the points (times[i], values[i]); `linear` interpolates, `hold` keeps each
    value until the next time. Before times[0] and after times[-1] the end values hold."""

    kind: Literal["piecewise"]
    times: tuple[Seconds, ...] = Field(min_length=1)
    values: tuple[Real, ...] = Field(min_length=1)
    interpolation: Literal["linear", "hold"] = "linear"

    @model_validator(mode="after")
    def _consistent(self) -> Piecewise:
        if len(self.times) != len(self.values):
            raise ValueError(
                f"times has {len(self.times)} entries but values has {len(self.values)}")
        if any(b <= a for a, b in zip(self.times, self.times[1:], strict=False)):
            raise ValueError("times must be strictly increasing")
        return self

    def __call__(self, t: ArrayLike) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=float)
        if self.interpolation == "linear":
            return np.interp(t, self.times, self.values)
        index = np.searchsorted(self.times, t, side="right") - 1
        return np.asarray(self.values)[np.clip(index, 0, len(self.values) - 1)]

    def breakpoints(self) -> tuple[float, ...]:
        return self.times


class Sine(_Signal):
    """s(t) = offset + amplitude·sin(2π·frequency·(t − start)) for t ≥ start, else offset."""

    kind: Literal["sine"]
    amplitude: Real
    frequency: Hertz
    offset: Real = 0.0
    start: NonNegativeSeconds = 0.0

    def __call__(self, t: ArrayLike) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=float)
        wave = self.amplitude * np.sin(2.0 * np.pi * self.frequency * (t - self.start))
        return self.offset + np.where(t >= self.start, wave, 0.0)

    def breakpoints(self) -> tuple[float, ...]:
        return (self.start,)


Signal = Annotated[Constant | Step | Ramp | Piecewise | Sine, Field(discriminator="kind")]
