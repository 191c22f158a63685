"""The paper's first-order example ẋ = cos(x) + u + d(t) (§1–3, Figs. 1–2)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dtdc_twin import building
from dtdc_twin.config import ScenarioBase
from dtdc_twin.controllers.base import ControlAffineModel
from dtdc_twin.machines.first_order.config import FirstOrderScenario
from dtdc_twin.machines.first_order.plant import FirstOrderPlant
from dtdc_twin.machines.spec import ChannelUnits, MachineSpec, View
from dtdc_twin.plant import Vector
from dtdc_twin.plugin_config import PluginControllerConfig
from dtdc_twin.simulation import Parts


def _zero_drift(x: Vector) -> Vector:
    return np.zeros_like(x)


def _unit_input(x: Vector) -> Vector:
    return np.ones((x.shape[0], 1, 1))


#: The design model of the paper's example: cos(x) is treated as unknown, f = 0, B = 1.
DESIGN_MODEL = ControlAffineModel(f=_zero_drift, B=_unit_input)


def build(scenarios: Sequence[ScenarioBase], sources: Sequence[str]) -> Parts:
    """The plant of the scenarios' simulations (each from its own x0) and the first
    scenario's controller and reference."""
    typed = [s for s in scenarios if isinstance(s, FirstOrderScenario)]
    assert len(typed) == len(scenarios)
    first = typed[0]
    d = first.plant.disturbance
    plant = FirstOrderPlant(
        [s.plant.x0 for s in typed], first.period, disturbance=d,
        breakpoints=d.breakpoints() if d else (), max_step=first.plant.max_step,
        filter_time_constant=first.sensors.lowpass_time_constant)
    reference = building.reference(first, 1, sources[0])
    config = first.controller
    controller = (
        building.plugin(config, plant, reference, "first_order", first.period, sources[0])
        if isinstance(config, PluginControllerConfig) else
        building.tdc(config, DESIGN_MODEL, reference, 1, first.period, sources[0]))
    return Parts(plant, controller, reference)


#: x is dimensionless, so u, d, h = cos x + d and δ̂ are in 1/s.
UNITS = ChannelUnits(inputs={"u": "1/s"}, sensors={"x": "1"}, tracked={"x": "1"},
                     truth={"disturbance": ("1/s", "1/s")}, diagnostics={"delta_hat": ("1/s",)})

VIEWS = (
    View("State vs desired", ("tracked", "desired", "measured", "input"), "1"),
    View("Tracking error", ("error",), "1"),
    View("Control", ("control",), "1/s"),
    View("Disturbance and its estimate", ("truth/disturbance", "controller/delta_hat"), "1/s"),
)

SPEC = MachineSpec(kind="first_order", scenario=FirstOrderScenario, build=build, units=UNITS,
                   error_scales={"x": 0.01},
                   headline=("peak_error_after_x", "peak_error_x", "final_error_x"),
                   batch_keys=("plant.x0",), views=VIEWS)
