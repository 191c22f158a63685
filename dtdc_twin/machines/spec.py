"""What a machine is to the rest of the package: one `MachineSpec` per machine folder."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING

from dtdc_twin.config import ScenarioBase
from dtdc_twin.views import View

if TYPE_CHECKING:
    from dtdc_twin.simulation import Parts
    from dtdc_twin.trajectory import Analysis

__all__ = ["DEFAULT_VIEWS", "ChannelUnits", "MachineSpec", "View"]

#: Views of any machine: each splits into one panel per unit of its channels.
DEFAULT_VIEWS = (
    View("State vs desired", ("tracked", "desired", "measured", "input")),
    View("Tracking error", ("error",)),
    View("Control", ("control", "truth/torque")),
    View("Disturbance and its estimate", ("truth/disturbance", "controller/delta_hat")),
)


def _empty() -> Mapping[str, tuple[str, ...]]:
    return MappingProxyType({})


@dataclass(frozen=True)
class ChannelUnits:
    """The SI unit of every channel of a machine's runs (``1`` for dimensionless).

    Attributes:
      inputs: the plant's inputs u, name → unit, in the plant's `input_names` order.
      sensors: the measured channels y, name → unit, in `sensor_names` order.
      tracked: the tracked quantities, name → unit, in `tracked_names` order (also the
        unit of their reference input, desired value and error).
      truth: truth group → the unit of each of its channels (the plant's `truth_groups`).
      diagnostics: controller diagnostic → the unit of each of its channels, for every
        controller the machine runs.
    """

    inputs: Mapping[str, str]
    sensors: Mapping[str, str]
    tracked: Mapping[str, str]
    truth: Mapping[str, tuple[str, ...]] = field(default_factory=_empty)
    diagnostics: Mapping[str, tuple[str, ...]] = field(default_factory=_empty)

    def channels(self) -> dict[str, str]:
        """Every input, sensor and tracked channel → its unit (their names do not collide
        within a machine: a sensor and a tracked channel of one name are one quantity)."""
        return {**self.inputs, **self.sensors, **self.tracked}

    def of_series(self, name: str, size: int) -> tuple[str, ...]:
        """The units of the channels of the trajectory series `name` with `size` channels,
        () if unknown."""
        if name in ("tracked", "desired", "input", "error"):
            units = tuple(self.tracked.values())
        elif name == "measured":
            units = tuple(self.sensors.values())
        elif name == "control":
            units = tuple(self.inputs.values())
        elif name.startswith("truth/"):
            units = self.truth.get(name.removeprefix("truth/"), ())
        else:
            units = self.diagnostics.get(name.removeprefix("controller/"), ())
        return units if len(units) == size else ()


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
      units: the unit of every channel (`ChannelUnits`); the plant's names must match.
      error_scales: per tracked channel, the size of an error that matters, in the
        channel's unit: the scale of the dm_env reward (`dtdc_twin.environment`).
      error_norms: figures of merit over a group of tracked channels of one unit, by name:
        the Euclidean norm of their errors (the excavator's ``tip_speed``: V_x, V_z).
      headline: the figures `compare` and `sweep` print and `sweep --metric` defaults to
        (the first), each a `dtdc_twin.metrics.Summary` figure name.
      batch_keys: scenario keys (dotted, a key covers its sub-keys) that may differ between
        the simulations of one batch; scenarios that differ elsewhere run in separate batches.
      views: the panels of its figures and recordings.
      metric_units: the unit of each figure of merit its `analyse` adds.
      analyse: its own metrics and derived series of a finished run, or None.
    """

    kind: str
    scenario: type[ScenarioBase]
    build: Callable[[Sequence[ScenarioBase], Sequence[str]], Parts]
    units: ChannelUnits
    error_scales: Mapping[str, float]
    headline: tuple[str, ...]
    error_norms: Mapping[str, tuple[str, ...]] = field(default_factory=_empty)
    batch_keys: tuple[str, ...] = ()
    views: tuple[View, ...] = DEFAULT_VIEWS
    metric_units: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    analyse: Analysis | None = None

    def __post_init__(self) -> None:
        tracked = self.units.tracked
        if set(self.error_scales) != set(tracked) or not all(
                s > 0 for s in self.error_scales.values()):
            raise ValueError(f"{self.kind}: error_scales must give a positive scale for each "
                             f"tracked channel ({', '.join(tracked)})")
        for name, channels in self.error_norms.items():
            if not channels or len({tracked.get(c) for c in channels} - {None}) != 1 \
                    or not set(channels) <= set(tracked):
                raise ValueError(f"{self.kind}: error norm {name} must group tracked "
                                 f"channels of one unit, got {channels}")
