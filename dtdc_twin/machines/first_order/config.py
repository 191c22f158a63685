"""Scenario types of the paper's first-order example ẋ = cos(x) + u + d(t)."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import model_validator

from dtdc_twin.config import (
    ContinuousTDCConfig,
    Dimensionless,
    DiscreteTDCConfig,
    FirstOrderReferenceConfig,
    KeyedError,
    NaiveTDCConfig,
    PositiveSeconds,
    ScenarioBase,
    Strict,
)
from dtdc_twin.plugin_config import ControllerKinds, PluginControllerConfig
from dtdc_twin.signals import Signal


class FirstOrderPlantConfig(Strict):
    """The plant: x0 the initial state [-], d(t) the disturbance [1/s], the RK4 step bound
    [s]."""

    kind: Literal["first_order"]
    x0: Dimensionless = 0.0
    disturbance: Signal | None = None
    max_step: PositiveSeconds = 5e-3


#: Longest delay of the continuous TDC, in samples of the period (its past is stored).
MAX_DELAY_SAMPLES = 10_000
#: Most RK4 steps of one run (each is a few numpy calls: 10⁶ take about 20 s).
MAX_RK4_STEPS = 1_000_000


FirstOrderController = Annotated[
    DiscreteTDCConfig | ContinuousTDCConfig | NaiveTDCConfig | PluginControllerConfig,
    ControllerKinds("first_order")]


class FirstOrderScenario(ScenarioBase):
    """A scenario of the first-order example: the TDC laws of the paper's §1–3."""

    plant: FirstOrderPlantConfig
    controller: FirstOrderController
    reference: FirstOrderReferenceConfig

    @model_validator(mode="after")
    def _delay(self) -> FirstOrderScenario:
        c = self.controller
        if isinstance(c, ContinuousTDCConfig):
            ratio = c.delay / self.period
            if round(ratio) < 2 or abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise KeyedError(
                    "controller.delay",
                    f"must be an integer multiple (>= 2) of period: delay {c.delay} s, "
                    f"period {self.period} s", ("period",))
            if ratio > MAX_DELAY_SAMPLES or c.delay > self.duration:
                raise KeyedError(
                    "controller.delay", f"is {ratio:.3g} samples of period {self.period:g} s "
                    f"(allowed: at most {MAX_DELAY_SAMPLES:,} samples and at most the "
                    f"duration, {self.duration:g} s)", ("period", "duration"))
        return self

    @model_validator(mode="after")
    def _integration_cost(self) -> FirstOrderScenario:
        per_period = math.ceil(self.period / self.plant.max_step - 1e-9)
        steps = per_period * self.n_samples
        if steps > MAX_RK4_STEPS:
            raise KeyedError("plant.max_step", f"gives {steps:.3g} RK4 steps for the run "
                             f"({per_period:.3g} per period; allowed: at most "
                             f"{MAX_RK4_STEPS:,})", ("period", "duration"))
        return self
