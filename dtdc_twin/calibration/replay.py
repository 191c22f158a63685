"""Open-loop replay of logged commands through the twin, as one batch of simulations.

A log is cut into segments (the whole log for the excavator, whose cylinders integrate flow
and do not run away; windows of a few seconds for the arm, whose gravity makes an open-loop
torque replay diverge exponentially). Each segment is replayed from its own initial state
z_j (strokes; angles and rates), a nuisance parameter fitted with the machine's parameters
θ. One call of `Replay.simulate` steps every (parameter set, segment) pair of a batch
together: the finite-difference Jacobian of all parameters is one batch.

Residuals are in display units per measured channel (mm of stroke, mrad of angle) and, for a
logged pressure, bar times the pressure weight [mm/bar]: the cost adds the two with that
stated weight, the reported RMS values never do.
"""

from __future__ import annotations

import importlib
import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dtdc_twin.calibration.logs import LogError, LogSchema, MachineLog
from dtdc_twin.config import ScenarioBase
from dtdc_twin.errors import ScenarioError
from dtdc_twin.plant import Plant

Vector = NDArray[np.float64]
#: A set of values of the fitted keys: scenario key → scalar or per-component tuple.
Values = Mapping[str, float | tuple[float, ...]]


@dataclass(frozen=True)
class KeySpec:
    """A scenario key the twin can be fitted on.

    Attributes:
      key: the scenario key, e.g. ``plant.hydraulics.pump_flow``.
      unit: its unit.
      components: names of a vector's components (each a parameter of its own), or None.
      bounds: initial value → the (low, high) the fit keeps it in.
      scale_floor: the least scale of the parameter (its initial value otherwise), so that a
        zero initial value still has a scale.
    """

    key: str
    unit: str
    components: tuple[str, ...] | None
    bounds: Callable[[float], tuple[float, float]]
    scale_floor: float


class Machine(Protocol):
    """What the calibration needs of a machine (one implementation per machine folder).

    Attributes:
      kind: its ``plant.kind``.
      keys: the keys it can fit.
      window: the segment length [s], None for whole logs.
      output_unit, output_factor: the residuals' display unit and the factor from the
        measurement's SI unit to it.
      state_names, state_scale: the segment initial state's components and their scales (SI).
      timestep: the model's physics timestep [s]: a log's period must be a multiple of it.
    """

    kind: str
    keys: Mapping[str, KeySpec]
    window: float | None
    output_unit: str
    output_factor: float
    state_names: tuple[str, ...]
    state_scale: Vector
    timestep: float

    def schema(self, base: ScenarioBase) -> LogSchema:
        """The columns of this machine's logs (ranges from the base scenario's twin)."""
        ...

    def values(self, base: ScenarioBase, source: str) -> dict[str, float | tuple[float, ...]]:
        """The current value of every key in `keys` in the base scenario (or its model's)."""
        ...

    def state_guess(self, log: MachineLog, start: int, stop: int) -> tuple[Vector, Vector,
                                                                         Vector]:
        """The initial state of samples start … stop − 1 estimated from the log, and its
        bounds: (z0, low, high), (m,) each."""
        ...

    def build(self, base: ScenarioBase, source: str, values: Sequence[Values],
              payloads: Vector, states: Vector, period: float) -> Plant:
        """The twin of n simulations: key values per simulation, payload [kg] (n,), initial
        states (n, m), period [s]. The plant is reset."""
        ...

    def observe(self, plant: Plant) -> tuple[Vector, Vector | None]:
        """The measurements (n, ny) in SI units and the logged pressure [Pa] (n,) or None."""
        ...


#: The machines that can be calibrated: plant kind → their `Machine` class.
MACHINES = {"excavator": ("dtdc_twin.machines.excavator.replay", "ExcavatorReplay"),
            "two_link_arm": ("dtdc_twin.machines.two_link.replay", "TwoLinkReplay")}


def machine_for(scenario: ScenarioBase, source: str) -> Machine:
    """The calibration interface of the scenario's machine."""
    kind = scenario.plant.kind
    if kind not in MACHINES:
        raise ScenarioError(source, "plant.kind", f"a {kind} twin cannot be calibrated "
                            f"(allowed: {', '.join(MACHINES)})")
    module, name = MACHINES[kind]
    machine: Machine = getattr(importlib.import_module(module), name)()
    return machine


@dataclass(frozen=True)
class Segment:
    """Samples start … stop − 1 of log `log`, replayed from their own initial state."""

    log: int
    start: int
    stop: int

    @property
    def length(self) -> int:
        return self.stop - self.start


def segments(logs: Sequence[MachineLog], window: float | None) -> list[Segment]:
    """The logs cut into windows of `window` [s] (None: whole logs); a short last window
    is merged into the one before."""
    out = []
    for i, log in enumerate(logs):
        n = log.n_samples
        size = n if window is None else max(2, round(window / log.period))
        starts = list(range(0, n, size))
        if len(starts) > 1 and n - starts[-1] < size // 2:
            starts.pop()
        bounds = [*starts, n]
        out += [Segment(i, a, b) for a, b in itertools.pairwise(bounds)]
    return out


@dataclass(frozen=True)
class Prediction:
    """What the twin gives for one segment: outputs (L, ny) in SI units, pressure (L,) or
    None."""

    y: Vector
    pressure: Vector | None


class Replay:
    """The logs, their segments and the twin that replays them.

    Args:
      machine: the machine's calibration interface.
      base: the base scenario (the twin's other parameters, sensors' low-pass, substeps).
      source: its file, for errors.
      logs: the validated logs, one period.
      pressure_weight: weight of the pressure residual [mm per bar, or the output unit per
        bar]; 0 ignores logged pressures.
    """

    def __init__(self, machine: Machine, base: ScenarioBase, source: str,
                 logs: Sequence[MachineLog], pressure_weight: float) -> None:
        self.machine, self.base, self.source = machine, base, source
        self.logs = list(logs)
        self.period = self.logs[0].period
        ratio = self.period / machine.timestep
        if abs(ratio - round(ratio)) > 1e-6 * ratio or round(ratio) < 1:
            raise LogError(self.logs[0].source, "time", f"the log's period {self.period:g} s "
                           "is not an integer multiple of the twin's physics timestep "
                           f"{machine.timestep:g} s")
        self.segments = segments(self.logs, machine.window)
        self.use_pressure = pressure_weight > 0 and all(
            log.pressure is not None for log in self.logs)
        self.pressure_weight = pressure_weight
        guesses = [machine.state_guess(self.logs[s.log], s.start, s.stop)
                   for s in self.segments]
        self.state0 = np.array([g[0] for g in guesses])
        self.state_low = np.array([g[1] for g in guesses])
        self.state_high = np.array([g[2] for g in guesses])
        self._length = max(s.length for s in self.segments)

    @property
    def n_residuals(self) -> int:
        ny = self.logs[0].y.shape[1] + (1 if self.use_pressure else 0)
        return sum(s.length for s in self.segments) * ny

    def simulate(self, values: Sequence[Values], payloads: Sequence[Vector],
                 states: Sequence[Vector]) -> list[list[Prediction]]:
        """Replay every segment under each of K parameter sets, as one batch of
        K × (segments) simulations.

        Args:
          values: K sets of key values.
          payloads: per set, the payload of each log [kg], (n_logs,).
          states: per set, the initial state of each segment, (n_segments, m).
        Returns:
          per set, per segment, the prediction.
        """
        segs, k = self.segments, len(values)
        n = k * len(segs)
        sim_values = [values[c] for c in range(k) for _ in segs]
        sim_payloads = np.array([payloads[c][s.log] for c in range(k) for s in segs])
        sim_states = np.concatenate([np.asarray(states[c]) for c in range(k)])
        lengths = np.array([s.length for _ in range(k) for s in segs])
        commands = np.zeros((n, self._length, self.logs[0].u.shape[1]))
        for i, s in enumerate(segs * k):
            commands[i, :s.length] = self.logs[s.log].u[s.start:s.stop]
        plant = self.machine.build(self.base, self.source, sim_values, sim_payloads,
                                   sim_states, self.period)
        ys = np.full((n, self._length, self.logs[0].y.shape[1]), np.nan)
        ps = np.full((n, self._length), np.nan)
        for step in range(self._length):
            y, pressure = self.machine.observe(plant)
            ys[:, step] = y
            if pressure is not None:
                ps[:, step] = pressure
            active = step + 1 < lengths
            if not active.any():
                break
            plant.advance(commands[:, step], active)
        out = []
        for c in range(k):
            row = []
            for j, s in enumerate(segs):
                i = c * len(segs) + j
                row.append(Prediction(ys[i, :s.length],
                                      ps[i, :s.length] if self.use_pressure else None))
            out.append(row)
        return out

    def residuals(self, predictions: Sequence[Prediction]) -> Vector:
        """The residual vector of one parameter set's predictions (all segments):
        per sample the output channels [output unit], then the pressure [bar] × weight."""
        parts = []
        factor = self.machine.output_factor
        for s, p in zip(self.segments, predictions, strict=True):
            log = self.logs[s.log]
            r = (p.y - log.y[s.start:s.stop]) * factor
            if self.use_pressure:
                assert p.pressure is not None and log.pressure is not None
                dp = (p.pressure - log.pressure[s.start:s.stop]) * 1e-5 * self.pressure_weight
                r = np.concatenate([r, dp[:, None]], axis=1)
            parts.append(r.reshape(-1))
        return np.concatenate(parts)

    def rows(self) -> list[slice]:
        """The slice of the residual vector each segment holds."""
        ny = self.logs[0].y.shape[1] + (1 if self.use_pressure else 0)
        out, at = [], 0
        for s in self.segments:
            out.append(slice(at, at + s.length * ny))
            at += s.length * ny
        return out

    def rms(self, predictions: Sequence[Prediction]) -> tuple[list[float], list[float]]:
        """Per log, the RMS output residual [output unit] and the RMS pressure residual
        [bar] (NaN without pressures)."""
        sums = np.zeros((len(self.logs), 4))
        for s, p in zip(self.segments, predictions, strict=True):
            log = self.logs[s.log]
            r = (p.y - log.y[s.start:s.stop]) * self.machine.output_factor
            sums[s.log, :2] += (np.sum(r * r), r.size)
            if p.pressure is not None and log.pressure is not None:
                dp = (p.pressure - log.pressure[s.start:s.stop]) * 1e-5
                sums[s.log, 2:] += (np.sum(dp * dp), dp.size)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.sqrt(sums[:, [0, 2]] / sums[:, [1, 3]])
        return out[:, 0].tolist(), out[:, 1].tolist()

    def traces(self, predictions: Sequence[Prediction]) -> list[Vector]:
        """Per log, the twin's outputs over the whole log (N, ny) [SI], segments joined."""
        out = [np.full(log.y.shape, np.nan) for log in self.logs]
        for s, p in zip(self.segments, predictions, strict=True):
            out[s.log][s.start:s.stop] = p.y
        return out
