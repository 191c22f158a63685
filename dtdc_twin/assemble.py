"""Turns a validated `Scenario` into the objects a run needs: plant, controller, reference."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from dtdc_twin.controllers.base import ControlAffineModel, Controller
from dtdc_twin.controllers.dt_tdc import DiscreteTDC, FiniteDifferenceState
from dtdc_twin.controllers.tdc import TimeDelayControl
from dtdc_twin.errors import ScenarioError
from dtdc_twin.plants import first_order
from dtdc_twin.plants.base import Plant
from dtdc_twin.reference import LinearReference
from dtdc_twin.scenario import (
    ContinuousTDCConfig,
    DiscreteTDCConfig,
    FirstOrderPlantConfig,
    FirstOrderReferenceConfig,
    NaiveTDCConfig,
    Scenario,
)


@dataclass(frozen=True)
class Assembly:
    """Everything one run is made of.

    Attributes:
      plant: the truth model.
      controller: the control law, stepped at the scenario period.
      reference: the desired dynamics at the scenario period (also used for the metrics).
    """

    plant: Plant
    controller: Controller
    reference: LinearReference


def assemble(scenario: Scenario, source: str = "scenario") -> Assembly:
    """Build the plant, reference and controller of `scenario`; `source` names it in errors."""
    plant, design = _plant(scenario)
    reference = _reference(scenario, n_channels=len(plant.tracked_names), source=source)
    missing = set(plant.tracked_names) ^ set(scenario.inputs)
    if missing:
        raise ScenarioError(source, "inputs", f"must name exactly the plant's reference "
                            f"channels (allowed: {', '.join(plant.tracked_names)})")
    controller = _controller(scenario, design, reference, plant, source)
    return Assembly(plant, controller, reference)


def reference_inputs(scenario: Scenario, plant: Plant, t: np.ndarray) -> np.ndarray:
    """r(t_k) for every sample, channels in the plant's tracked order: (N, m)."""
    return np.stack([scenario.inputs[name](t) for name in plant.tracked_names], axis=1)


def _plant(scenario: Scenario) -> tuple[Plant, ControlAffineModel]:
    config = scenario.plant
    if isinstance(config, FirstOrderPlantConfig):
        d = config.disturbance
        plant: Plant = first_order.FirstOrderPlant(
            x0=config.x0, disturbance=d, breakpoints=d.breakpoints() if d else (),
            max_step=config.max_step,
            filter_time_constant=scenario.sensors.lowpass_time_constant)
        return plant, first_order.DESIGN_MODEL
    raise AssertionError(f"unhandled plant {config!r}")


def _reference(scenario: Scenario, n_channels: int, source: str) -> LinearReference:
    config = scenario.reference
    if isinstance(config, FirstOrderReferenceConfig):
        tau = _per_channel(config.time_constant, n_channels, "reference.time_constant", source)
        return LinearReference.first_order(tau, scenario.period, config.discretization)
    wn = _per_channel(config.natural_frequency, n_channels, "reference.natural_frequency",
                      source)
    zeta = _per_channel(config.damping, n_channels, "reference.damping", source)
    return LinearReference.second_order(wn, zeta, scenario.period, config.discretization)


def _per_channel(value: float | tuple[float, ...], n: int, key: str,
                 source: str) -> np.ndarray:
    values = np.atleast_1d(np.asarray(value, dtype=float))
    if values.size not in (1, n):
        raise ScenarioError(source, key, f"needs 1 or {n} values, got {values.size}")
    return np.broadcast_to(values, (n,)).copy()


def _controller(scenario: Scenario, design: ControlAffineModel, reference: LinearReference,
                plant: Plant, source: str) -> Controller:
    config = scenario.controller
    n = reference.n_states
    full_state = n == len(plant.sensor_names)
    if isinstance(config, DiscreteTDCConfig):
        gain = np.asarray(config.gain, dtype=float)
        gain = gain * np.eye(n) if gain.ndim == 0 else gain
        if gain.shape != (n, n):
            raise ScenarioError(source, "controller.gain",
                                f"must be a scalar or a {n}x{n} matrix, got shape {gain.shape}")
        inner: Controller = DiscreteTDC(design, reference, gain)
    elif isinstance(config, ContinuousTDCConfig | NaiveTDCConfig):
        if reference.n_states != reference.n_inputs:
            raise ScenarioError(source, "controller.kind",
                                f"{config.kind} is implemented for first-order references only")
        delay = round(config.delay / scenario.period) if isinstance(
            config, ContinuousTDCConfig) else 1
        derivative: Literal["forward", "backward"] = (
            "forward" if isinstance(config, ContinuousTDCConfig) else "backward")
        inner = TimeDelayControl(design, reference, delay, derivative)
    else:
        raise AssertionError(f"unhandled controller {config!r}")
    if full_state:
        return inner
    if not isinstance(inner, DiscreteTDC):
        raise AssertionError("position-only plants need a DiscreteTDC inner law")
    return FiniteDifferenceState(inner)
