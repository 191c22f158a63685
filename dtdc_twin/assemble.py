"""Scenarios → the `Simulation` of a batch, through their machine's spec; and the Python API
to simulate scenarios (`simulate`, `simulate_batch`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dtdc_twin import machines
from dtdc_twin.config import ScenarioBase
from dtdc_twin.controllers.per_row import PerRow, is_batched
from dtdc_twin.errors import DtdcError, ScenarioError
from dtdc_twin.machines.spec import MachineSpec
from dtdc_twin.sensors import SampledSensors
from dtdc_twin.simulation import Judge, Simulation, run, run_batch
from dtdc_twin.trajectory import Trajectory
from dtdc_twin.units import UnitError, to_si

#: Scenario keys that may differ between the simulations of a batch, whatever the machine:
#: names, the sensor noise and its seed, the reference inputs, the declared uncertainty.
COMMON_BATCH_KEYS = ("name", "description", "seed", "sensors.noise_std",
                     "sensors.quantization", "inputs", "uncertainty")
#: Most simulations in one batch (a sweep's chunks are no larger).
MAX_BATCH = 256
#: Memory a batch's logs may take [bytes].
BATCH_MEMORY = 2 << 30


def spec_of(scenario: ScenarioBase) -> MachineSpec:
    """The machine a validated scenario runs on."""
    return machines.spec_of(scenario.plant.kind)


def batch_signature(scenario: ScenarioBase) -> str:
    """What must be equal for scenarios to run in one batch: the scenario without the keys
    that may differ between the simulations of a batch (`COMMON_BATCH_KEYS` and the
    machine's `batch_keys`)."""
    raw = scenario.model_dump(mode="json")
    for key in (*COMMON_BATCH_KEYS, *spec_of(scenario).batch_keys):
        node: Any = raw
        *path, last = key.split(".")
        for part in path:
            node = node.get(part, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(last, None)
    return repr(raw)


def assemble(scenarios: ScenarioBase | Sequence[ScenarioBase],
             sources: str | Sequence[str] = "scenario") -> Simulation:
    """The simulation of one scenario, or of a batch of scenarios (one simulation each) that
    share their `batch_signature`; `sources` name them in errors (or the ``--set`` override
    behind the key at fault)."""
    batch = [scenarios] if isinstance(scenarios, ScenarioBase) else list(scenarios)
    names = [sources] * len(batch) if isinstance(sources, str) else list(sources)
    if not batch or len(names) != len(batch):
        raise DtdcError(f"assemble needs scenarios and one source each, got {len(batch)} "
                        f"scenarios and {len(names)} sources")
    if len({batch_signature(s) for s in batch}) > 1:
        raise DtdcError("these scenarios cannot share a batch: they differ in more than "
                        "the keys a batch may vary (see dtdc_twin.assemble.batch_signature)")
    try:
        return _assemble(batch, names)
    except ScenarioError as exc:
        for scenario, source in zip(batch, names, strict=True):
            if source == exc.source:
                origin = scenario.origin(exc.key, source)
                if origin != exc.source:
                    raise ScenarioError(origin, exc.key, exc.message) from None
        raise


def _assemble(batch: list[ScenarioBase], sources: list[str]) -> Simulation:
    first, spec = batch[0], spec_of(batch[0])
    parts = spec.build(batch, sources)
    _check_units(spec, parts.plant)
    tracked = parts.plant.tracked_names
    for scenario, source in zip(batch, sources, strict=True):
        if set(tracked) != set(scenario.inputs):
            raise ScenarioError(source, "inputs", "must name exactly the plant's reference "
                                f"channels (allowed: {', '.join(tracked)})")
    t = np.arange(first.n_samples + 1, dtype=float) * first.period
    inputs = np.stack([np.stack([s.inputs[name](t) for name in tracked], axis=1)
                       for s in batch])
    sensors = SampledSensors([s.sensors.noise_std for s in batch],
                             [s.sensors.quantization for s in batch], [s.seed for s in batch])

    def single(i: int) -> Simulation:
        return _assemble([batch[i]], [sources[i]])

    return Simulation(parts.plant, parts.controller, parts.reference, inputs, first.period,
                      sensors, judge(first, spec, sources[0]), spec.analyse, spec.units,
                      controller_name=first.controller.kind,
                      single=single if len(batch) > 1 else None)


def judge(scenario: ScenarioBase, spec: MachineSpec, source: str) -> Judge:
    """The scenario's stop rule and convergence test, one bound per tracked channel in its
    unit (`MetricsConfig`: a number for every channel, or a mapping naming each)."""
    metrics = scenario.metrics
    bounds = {key: error_bound(getattr(metrics, key), spec.units.tracked, f"metrics.{key}",
                               source)
              for key in ("max_abs_error", "tolerance")}
    return Judge(bounds["max_abs_error"], bounds["tolerance"], metrics.final_window,
                 metrics.transient)


def error_bound(bound: float | Mapping[str, float | str], units: Mapping[str, str],
                key: str, source: str) -> np.ndarray:
    """An `ErrorBound` as one positive number per tracked channel, each in its unit."""
    if not isinstance(bound, Mapping):
        return np.full(len(units), float(bound))
    if set(bound) != set(units):
        raise ScenarioError(source, key, "must name every tracked channel, each with its "
                            "bound (allowed: " + ", ".join(f"{c} [{u}]" for c, u in
                                                           units.items()) + ")")
    out = []
    for channel, unit in units.items():
        try:
            value = float(to_si(bound[channel], unit))
        except UnitError as exc:
            raise ScenarioError(source, f"{key}.{channel}", str(exc)) from None
        if not (value > 0 and np.isfinite(value)):
            raise ScenarioError(source, f"{key}.{channel}", f"must be positive, got {value:g}")
        out.append(value)
    return np.array(out)


def _check_units(spec: MachineSpec, plant: Any) -> None:
    """The spec gives a unit for every channel of the plant, under the plant's names."""
    units = spec.units
    pairs = [("inputs", plant.input_names, tuple(units.inputs)),
             ("sensors", plant.sensor_names, tuple(units.sensors)),
             ("tracked", plant.tracked_names, tuple(units.tracked)),
             ("truth groups", tuple(plant.truth_groups), tuple(units.truth))]
    pairs += [(f"truth/{group}", channels, units.truth[group])
              for group, channels in plant.truth_groups.items() if group in units.truth]
    for what, names, declared in pairs:
        if len(names) != len(declared) or (what in ("inputs", "sensors", "tracked",
                                                    "truth groups") and names != declared):
            raise DtdcError(f"{spec.kind}: the units of its {what} ({', '.join(declared)}) "
                            f"do not match the plant's channels ({', '.join(names)})")



def simulate(scenario: ScenarioBase, source: str = "scenario", poses: bool = False,
             controller: Any = None) -> Trajectory:
    """Run one scenario (a batch of one). `poses`: log the body poses (3D recordings).

    `controller`: an object to run instead of the scenario's controller, of the batched
    protocol (`dtdc_twin.controllers.base.Controller`, stepped with (1, k) arrays) or a
    single-run one (``batched = False``, 1-D arrays); its ``period`` must be the
    scenario's.
    """
    if controller is None:
        return simulate_batch([scenario], [source], poses)[0]
    return run(with_controller(assemble(scenario, source), controller), poses)


def with_controller(simulation: Simulation, controller: Any) -> Simulation:
    """The simulation with `controller` (an object, see `simulate`) instead of its own."""
    missing = [a for a in ("period", "reset", "step") if not hasattr(controller, a)]
    if missing:
        raise DtdcError(f"controller {type(controller).__name__} has no "
                        f"{', '.join(missing)} (see dtdc_twin.controllers.base.Controller)")
    if not is_batched(controller):
        controller = PerRow(controller)
    name = type(controller.first if isinstance(controller, PerRow) else controller).__name__
    return dataclasses.replace(simulation, controller=controller, controller_name=name,
                               single=None)


def simulate_batch(scenarios: Sequence[ScenarioBase], sources: Sequence[str] | None = None,
                   poses: bool = False) -> list[Trajectory]:
    """Run many scenarios, in input order: those that can share a batch
    (`batch_signature`) run as batches of at most `batch_size` simulations; simulation i of
    a batch gives what it gives alone, bit for bit."""
    names = list(sources) if sources is not None else ["scenario"] * len(scenarios)
    out: list[Trajectory | None] = [None] * len(scenarios)
    for group in batches(scenarios):
        chunk = [scenarios[i] for i in group]
        trajectories = run_batch(assemble(chunk, [names[i] for i in group]), poses)
        for i, trajectory in zip(group, trajectories, strict=True):
            out[i] = trajectory
    return [t for t in out if t is not None]


def batches(scenarios: Sequence[ScenarioBase]) -> list[list[int]]:
    """The indices of `scenarios` grouped into batches: same `batch_signature`, at most
    `batch_size` each, in first-seen order."""
    groups: dict[str, list[int]] = {}
    for i, scenario in enumerate(scenarios):
        groups.setdefault(batch_signature(scenario), []).append(i)
    out = []
    for members in groups.values():
        size = batch_size(scenarios[members[0]])
        out += [members[i:i + size] for i in range(0, len(members), size)]
    return out


def batch_size(scenario: ScenarioBase) -> int:
    """How many simulations of this scenario a batch takes: `MAX_BATCH`, or fewer when
    their logs (about 100 channels of float64 per sample) would exceed `BATCH_MEMORY`."""
    per_simulation = 100 * 8 * (scenario.n_samples + 1)
    return max(1, min(MAX_BATCH, BATCH_MEMORY // per_simulation))
