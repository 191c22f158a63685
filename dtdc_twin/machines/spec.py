"""What a machine is to the rest of the package: one `MachineSpec` per machine folder."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, NamedTuple

from dtdc_twin.config import ScenarioBase

if TYPE_CHECKING:
    from dtdc_twin.simulation import Parts
    from dtdc_twin.trajectory import Analysis


class View(NamedTuple):
    """A panel of the figures and recordings: a title and the series drawn in it (those
    of them that a run has)."""

    title: str
    series: tuple[str, ...]


DEFAULT_VIEWS = (
    View("State vs desired", ("tracked", "desired", "measured", "input")),
    View("Tracking error", ("error",)),
    View("Control", ("control", "truth/torque")),
    View("Disturbance and its estimate", ("truth/disturbance", "controller/delta_hat")),
)


@dataclass(frozen=True)
class MachineSpec:
    """Everything the package knows of one machine.

    Attributes:
      kind: its ``plant.kind`` in scenario files.
      scenario: its scenario type (a `ScenarioBase` whose plant, controller and reference
        sections take only what this machine runs).
      build: (scenarios, sources) → `Parts`: the plant of those scenarios' simulations (one
        per scenario, a batch), the controller and the reference of the first (they are the
        same for every scenario of a batch); `sources` name the files in errors.
      batch_keys: scenario keys (dotted, a key covers its sub-keys) that may differ between
        the simulations of one batch; scenarios that differ elsewhere run in separate batches.
      views: the panels of its figures and recordings.
      metric_units: the unit of each figure of merit its `analyse` adds.
      units: the unit of each channel of its inputs, sensors and tracked quantities
        (``1`` for dimensionless).
      analyse: its own metrics and derived series of a finished run, or None.
    """

    kind: str
    scenario: type[ScenarioBase]
    build: Callable[[Sequence[ScenarioBase], Sequence[str]], Parts]
    batch_keys: tuple[str, ...] = ()
    views: tuple[View, ...] = DEFAULT_VIEWS
    metric_units: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    units: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    analyse: Analysis | None = None
