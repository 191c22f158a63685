"""Scenario types of the paper's first-order example ẋ = cos(x) + u + d(t)."""

from __future__ import annotations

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
                    f"period {self.period} s")
        return self
