"""The excavator's side of a calibration: its log columns, the keys it fits (the hydraulic
truth parameters and the payload) and its twin for an open-loop replay.

A log is replayed whole (a flow-fed cylinder integrates its flow: the replay drifts, it does
not run away), from the strokes at its first sample; the three initial strokes are fitted
with the parameters (first guess: their mean over the samples before the first command
change, at most 10). The twin starts with the spools centred and the circuit at rest, as a
log that starts with the machine standing still does. No external force acts at the tip.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from dtdc_twin.calibration.logs import Column, LogSchema, MachineLog
from dtdc_twin.calibration.replay import KeySpec, Values, Vector
from dtdc_twin.config import ScenarioBase
from dtdc_twin.machines.excavator import UNITS, hydraulic_params, names
from dtdc_twin.machines.excavator.config import ExcavatorScenario
from dtdc_twin.machines.excavator.hydraulics import HydraulicParams
from dtdc_twin.machines.excavator.kinematics import (
    ExcavatorGeometry,
    joint_angles,
    strokes_to_lengths,
)
from dtdc_twin.machines.excavator.model import build_model
from dtdc_twin.machines.excavator.plant import ExcavatorPlant
from dtdc_twin.plant import Plant
from dtdc_twin.units import factor

#: Units of the scalar hydraulic parameters.
HYDRAULIC_UNITS = {k: v for k, v in HydraulicParams.UNITS.items() if k != "dead_zone"}
#: How far beyond its stroke range a measured stroke may be (sensor offset, noise) [m].
STROKE_MARGIN = 0.005
#: How far the fitted initial strokes may be from their first guess [m]: a measured stroke at
#: rest is known to about the sensor noise; wider bounds would let it absorb model errors.
STATE_RANGE = 0.0005
#: Samples at most averaged for the first guess of the initial strokes.
REST_SAMPLES = 10


def _factor_bounds(initial: float) -> tuple[float, float]:
    return initial / 3.0, initial * 3.0


def _dead_zone_bounds(initial: float) -> tuple[float, float]:
    return max(0.0, initial - 0.3), min(0.9, initial + 0.3)


def _payload_bounds(initial: float) -> tuple[float, float]:
    return 0.0, 2.0


def _keys() -> dict[str, KeySpec]:
    keys = {f"plant.hydraulics.{f}": KeySpec(f"plant.hydraulics.{f}", unit, None,
                                             _factor_bounds, 0.0)
            for f, unit in HYDRAULIC_UNITS.items()}
    keys["plant.hydraulics.dead_zone"] = KeySpec("plant.hydraulics.dead_zone", "1",
                                                 names.HINGES, _dead_zone_bounds, 0.05)
    keys["plant.payload_mass"] = KeySpec("plant.payload_mass", "kg", None, _payload_bounds, 0.1)
    return keys


class ExcavatorReplay:
    """The excavator's `dtdc_twin.calibration.replay.Machine`."""

    kind = "excavator"
    keys: Mapping[str, KeySpec] = _keys()
    window = None
    output_unit = "mm"
    output_factor = 1e3
    state_names = tuple(f"{c} initial stroke" for c in names.HINGES)
    state_scale = np.full(3, 1e-3)

    def __init__(self) -> None:
        model = build_model()
        self.geometry = ExcavatorGeometry.from_model(model)
        self.timestep = float(model.opt.timestep)

    def schema(self, base: ScenarioBase) -> LogSchema:
        strokes = self.geometry.stroke_range
        supply = ExcavatorPlant.truth_groups["pressure"].index("supply")
        what = f"the stroke range of the twin's cylinder ±{STROKE_MARGIN * 1e3:g} mm"
        return LogSchema(
            machine=self.kind,
            inputs=tuple(Column(f"u_{c}", "1", -1.0, 1.0, "the PWM command range")
                         for c in names.HINGES),
            outputs=tuple(Column(f"s_{c}", "m", lo - STROKE_MARGIN, hi + STROKE_MARGIN, what)
                          for c, (lo, hi) in zip(names.HINGES, strokes, strict=True)),
            pressure=Column("p_supply", "Pa", 0.0, 1e8, "0 … 1000 bar absolute"),
            payload=Column("payload", "kg", 0.0, 2.0, "the excavator's payload range"),
            pressure_truth=("truth/pressure", supply, factor(UNITS.truth["pressure"][supply],
                                                             "Pa")))

    def values(self, base: ScenarioBase, source: str) -> dict[str, float | tuple[float, ...]]:
        assert isinstance(base, ExcavatorScenario)
        params = hydraulic_params(base.plant, source)
        out: dict[str, float | tuple[float, ...]] = {
            f"plant.hydraulics.{f}": float(getattr(params, f)) for f in HYDRAULIC_UNITS}
        out["plant.hydraulics.dead_zone"] = tuple(params.dead_zone)
        out["plant.payload_mass"] = base.plant.payload_mass
        return out

    def state_guess(self, log: MachineLog, start: int, stop: int) -> tuple[Vector, Vector,
                                                                         Vector]:
        u = log.u[start:stop]
        changed = np.flatnonzero(np.any(u != u[0], axis=1))
        rest = min(REST_SAMPLES, int(changed[0]) if changed.size else u.shape[0])
        z0 = log.y[start:start + max(1, rest)].mean(axis=0)
        lo, hi = self.geometry.stroke_range.T
        z0 = np.clip(z0, lo, hi)
        return z0, np.maximum(z0 - STATE_RANGE, lo), np.minimum(z0 + STATE_RANGE, hi)

    def build(self, base: ScenarioBase, source: str, values: Sequence[Values],
              payloads: Vector, states: Vector, period: float) -> Plant:
        assert isinstance(base, ExcavatorScenario)
        nominal = hydraulic_params(base.plant, source)
        hydraulics = [_hydraulics(nominal, v) for v in values]
        q0 = joint_angles(self.geometry, strokes_to_lengths(self.geometry, states))
        plant = ExcavatorPlant(payloads, list(q0), period, hydraulics,
                               base.plant.hydraulic_substeps, base.plant.load_time_constant,
                               None, base.sensors.lowpass_time_constant)
        plant.reset()
        return plant

    def observe(self, plant: Plant) -> tuple[Vector, Vector | None]:
        assert isinstance(plant, ExcavatorPlant)
        return plant.measure(), plant.supply_pressure


def _hydraulics(nominal: HydraulicParams, values: Values) -> HydraulicParams:
    changes = {key.removeprefix("plant.hydraulics."): value for key, value in values.items()
               if key.startswith("plant.hydraulics.")}
    return dataclasses.replace(nominal, **changes)  # type: ignore[arg-type]
