"""Excitation experiments for the excavator: PWM command tables to play open loop on the
machine (or the twin), designed on the twin so that they stay inside the strokes, and what
each experiment excites.

Two designs, each starting and ending with the valves closed for `REST` seconds:

- ``steps`` (the paper's Fig. 10 procedure, one valve at a time, the others closed): per
  valve, for each level |u| = 1/L, 2/L, …, 1, the command +|u| and −|u| held for `hold`
  seconds each (the direction towards mid-stroke first), then, if the cylinder is more than
  1 mm from where the valve's turn began, ∓0.8 until it is back (at most 2 s). It crosses
  every dead zone edge from both sides and settles at every level: the dead zones, the
  servo lag, the pump flow and the valve's static characteristic Γ (``identify --log``).
- ``prbs``: a random valve at a time holding a random level in ±[0.3, 1] for a random
  0.1–0.5 s (towards mid-stroke once its cylinder is beyond a quarter of its range from the
  middle): irregular switching, levels and order, no settling. A different experiment from
  ``steps``, for hold-out validation. One valve at a time: with several valves open at
  once the twin's trajectory is not a continuous function of its initial state (with a
  supply pressure near tank's and an overrunning cylinder, a 1e-12 rad change of the
  initial pose grew to 8–15 mm within 6 s for 2 of 3 such random sequences), so that no
  replay could follow a log of it.

The plan is made on the base scenario's twin (one per payload asked), sample by sample; the
result lists, per parameter of the hydraulic truth model, the RMS stroke change a +1 %
change causes on the twin, and which parameters the experiment does not excite (the predicted
standard deviation at the sensor noise `noise` would exceed `max_sigma` of the value), e.g.
the relief pressure unless a stroke end is held with the valve open.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from dtdc_twin.calibration.logs import LogSchema, MachineLog
from dtdc_twin.errors import ScenarioError
from dtdc_twin.machines.excavator import build_plant, names
from dtdc_twin.machines.excavator.config import ExcavatorScenario
from dtdc_twin.machines.excavator.hydraulics import HydraulicParams
from dtdc_twin.machines.excavator.plant import ExcavatorPlant
from dtdc_twin.output import atomic_path
from dtdc_twin.plant import Vector
from dtdc_twin.trajectory import Trajectory

DESIGNS = ("steps", "prbs")
#: Valves closed at the start and at the end [s].
REST = 0.2
#: Recentring command magnitude and its longest hold [s]; distance that triggers it [m].
RECENTRE_COMMAND, RECENTRE_LIMIT, RECENTRE_DISTANCE = 0.8, 2.0, 1e-3
#: Decimals of the commands of a designed experiment (1e-4: a servo pulse of 0.05 µs).
RESOLUTION_DIGITS = 4
#: prbs: level magnitudes and hold times [s].
PRBS_LEVELS, PRBS_HOLD = (0.3, 1.0), (0.1, 0.5)


@dataclass(frozen=True)
class Run:
    """The command table of one payload: rows (duration [s], u_boom, u_stick, u_bucket),
    each command held for its duration."""

    payload: float
    holds: tuple[tuple[float, float, float, float], ...]

    def commands(self, period: float) -> Vector:
        """u per sample, (N + 1, 3): the held rows, then one closed-valve sample."""
        rows = [np.tile(np.array(h[1:]), (round(h[0] / period), 1)) for h in self.holds]
        return np.concatenate([*rows, np.zeros((1, 3))])

    @property
    def duration(self) -> float:
        return float(sum(h[0] for h in self.holds))


@dataclass(frozen=True)
class Experiment:
    """A designed experiment: runs per payload, and what it excites on the twin.

    Attributes:
      design: ``steps`` or ``prbs``; period: the PWM frame [s].
      runs: one per payload.
      sensitivity: parameter → RMS stroke change for +1 % of it [mm] on the twin (the
        first payload's run).
      not_excited: parameter → why the experiment cannot determine it.
    """

    design: str
    period: float
    runs: tuple[Run, ...]
    sensitivity: Mapping[str, float]
    not_excited: Mapping[str, str]

    def to_yaml(self, source: str) -> str:
        data: dict[str, Any] = {
            "machine": "excavator", "design": self.design, "period": self.period,
            "runs": [{"payload": r.payload, "duration": round(r.duration, 9),
                      "holds": [_Row(float(x) for x in h) for h in r.holds]}
                     for r in self.runs],
            "sensitivity": {k: float(f"{v:.4g}") for k, v in self.sensitivity.items()},
            "not_excited": dict(self.not_excited),
        }
        header = (f"# Excitation experiment ({self.design}) designed by `dtdc-twin excite` on "
                  f"{source}.\n# runs: one per payload [kg]; holds: [duration s, u_boom, "
                  "u_stick, u_bucket], PWM\n# commands in [-1, 1] held for the duration, in "
                  "order, at the period [s].\n# sensitivity: RMS stroke change [mm] for a +1 "
                  "% change of the parameter, on the twin.\n")
        return header + yaml.dump(data, Dumper=_Dumper, sort_keys=False, width=100,
                                  allow_unicode=True, default_flow_style=False)

    def save(self, path: str | Path, source: str) -> None:
        with atomic_path(path) as tmp:
            tmp.write_text(self.to_yaml(source))

    @classmethod
    def load(cls, path: str | Path) -> Experiment:
        source = str(path)
        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ScenarioError(source, "", f"cannot read the experiment ({exc})") from None
        try:
            runs = tuple(Run(float(r["payload"]), tuple(
                (float(h[0]), float(h[1]), float(h[2]), float(h[3])) for h in r["holds"]))
                for r in data["runs"])
            experiment = cls(str(data["design"]), float(data["period"]), runs,
                             dict(data.get("sensitivity", {})),
                             dict(data.get("not_excited", {})))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ScenarioError(source, "runs", f"not an experiment of dtdc-twin excite "
                                f"({type(exc).__name__}: {exc})") from None
        for i, run in enumerate(experiment.runs):
            for j, hold in enumerate(run.holds):
                steps = hold[0] / experiment.period
                if not (abs(steps - round(steps)) < 1e-6 and round(steps) >= 1
                        and all(-1.0 <= u <= 1.0 for u in hold[1:])):
                    raise ScenarioError(source, f"runs.{i}.holds.{j}", "a hold is [duration "
                                        "(a multiple of the period, s), 3 commands in "
                                        f"[-1, 1]], got {list(hold)}")
        return experiment


class _Row(list[float]):
    """A hold, written on one line."""


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(_Row, lambda dumper, row: dumper.represent_sequence(
    "tag:yaml.org,2002:seq", row, flow_style=True))


def _plant(base: ExcavatorScenario, source: str, payload: float) -> ExcavatorPlant:
    config = base.plant.model_copy(update={"payload_mass": payload, "tip_force": None})
    return build_plant([config], base.period, base.sensors.lowpass_time_constant, [source])


class _Planner:
    """Steps one twin while the experiment is written, hold by hold."""

    def __init__(self, plant: ExcavatorPlant) -> None:
        self.plant = plant
        self.period = plant.period
        self.holds: list[tuple[float, float, float, float]] = []
        lo, hi = np.array([plant.model.joint(j).range for j in names.SLIDES]).T
        self.low, self.high = lo, hi
        self.mid = 0.5 * (lo + hi)
        self._active = np.ones(1, dtype=bool)

    @property
    def stroke(self) -> Vector:
        return self.plant.measure()[0]

    def hold(self, u: Sequence[float], samples: int) -> None:
        command = _resolution(u)
        for _ in range(samples):
            self.plant.advance(command[None], self._active)
        self._append(command, samples)

    def hold_until(self, u: Sequence[float], done: Any, limit: int) -> None:
        command, samples = _resolution(u), 0
        while samples < limit and not done(self.stroke):
            self.plant.advance(command[None], self._active)
            samples += 1
        if samples:
            self._append(command, samples)

    def _append(self, u: Vector, samples: int) -> None:
        a, b, c = (float(x) for x in u)
        self.holds.append((round(samples * self.period, 9), a, b, c))


def _resolution(u: Sequence[float]) -> Vector:
    """Commands rounded to `RESOLUTION_DIGITS`, as the experiment file holds them exactly."""
    return np.round(np.asarray(u, dtype=float), RESOLUTION_DIGITS) + 0.0


def _steps(planner: _Planner, levels: int, hold: float) -> None:
    n = max(1, round(hold / planner.period))
    for i in range(3):
        start = planner.stroke[i]
        for level in np.linspace(1.0 / levels, 1.0, levels):
            first = 1.0 if planner.stroke[i] < planner.mid[i] else -1.0
            for sign in (first, -first):
                u = [0.0, 0.0, 0.0]
                u[i] = sign * float(level)
                planner.hold(u, n)
            error = planner.stroke[i] - start
            if abs(error) > RECENTRE_DISTANCE:
                u = [0.0, 0.0, 0.0]
                u[i] = -math.copysign(RECENTRE_COMMAND, error)
                planner.hold_until(u, lambda s, i=i, e=error, a=start: (s[i] - a) * e <= 0.0,
                                   round(RECENTRE_LIMIT / planner.period))


def _prbs(planner: _Planner, duration: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    total, done = round(duration / planner.period), 0
    quarter = 0.25 * (planner.high - planner.low)
    while done < total:
        i = int(rng.integers(3))
        offset = planner.stroke[i] - planner.mid[i]
        sign = -np.sign(offset) if abs(offset) > quarter[i] else rng.choice((-1.0, 1.0))
        u = [0.0, 0.0, 0.0]
        u[i] = float(sign * rng.uniform(*PRBS_LEVELS))
        step = min(round(rng.uniform(*PRBS_HOLD) / planner.period), total - done)
        planner.hold(u, step)
        done += step


def design(base: ExcavatorScenario, source: str, kind: str, payloads: Sequence[float],
           levels: int = 10, hold: float = 0.4, duration: float = 10.0, seed: int = 0,
           noise: float = 0.05, max_sigma: float = 0.1) -> Experiment:
    """Design the `kind` experiment on the twin of `base` for each payload [kg].

    Args:
      levels: ``steps``: command levels per sign.
      hold: ``steps``: hold time per level and sign [s].
      duration: ``prbs``: length of the switching part [s].
      seed: ``prbs``: the draws' seed.
      noise: stroke sensor noise σ_n [mm] for judging excitation.
      max_sigma: a parameter whose predicted σ exceeds this fraction of its value is not
        excited.
    """
    if kind not in DESIGNS:
        raise ScenarioError("--design", kind, f"unknown design (allowed: {', '.join(DESIGNS)})")
    runs = []
    rest = round(REST / base.period)
    for payload in payloads:
        planner = _Planner(_plant(base, source, payload))
        planner.hold([0.0, 0.0, 0.0], rest)
        if kind == "steps":
            _steps(planner, levels, hold)
        else:
            _prbs(planner, duration, seed)
        planner.hold([0.0, 0.0, 0.0], rest)
        runs.append(Run(float(payload), tuple(planner.holds)))
    sensitivity, not_excited = excitation(base, source, runs[0], noise, max_sigma)
    return Experiment(kind, base.period, tuple(runs), sensitivity, not_excited)


def _candidates(params: HydraulicParams) -> dict[str, HydraulicParams]:
    """Each parameter of the truth model +1 %: label → the changed parameters."""
    out = {}
    for f in dataclasses.fields(HydraulicParams):
        value = getattr(params, f.name)
        if f.name == "dead_zone":
            for i, c in enumerate(names.HINGES):
                zones = list(value)
                zones[i] = zones[i] * 1.01 if zones[i] > 0 else 0.001
                out[f"plant.hydraulics.dead_zone.{c}"] = dataclasses.replace(
                    params, dead_zone=tuple(zones))
        else:
            out[f"plant.hydraulics.{f.name}"] = dataclasses.replace(params,
                                                                    **{f.name: value * 1.01})
    return out


def excitation(base: ExcavatorScenario, source: str, run: Run, noise: float,
               max_sigma: float) -> tuple[dict[str, float], dict[str, str]]:
    """What `run` excites on the twin of `base`: per parameter of the truth model (and the
    payload), the RMS stroke change for +1 % [mm], from one batch of the run with each
    parameter changed; the parameters it cannot determine, with the reason."""
    from dtdc_twin.machines.excavator import hydraulic_params

    nominal = hydraulic_params(base.plant, source)
    candidates = _candidates(nominal)
    labels = ["nominal", *candidates, "plant.payload_mass"]
    hydraulics = [nominal, *candidates.values(), nominal]
    payload_step = max(0.01 * run.payload, 0.001)
    payloads = [run.payload] * (len(hydraulics) - 1) + [run.payload + payload_step]
    plant = ExcavatorPlant(payloads, [base.plant.q0] * len(hydraulics), base.period,
                           hydraulics, base.plant.hydraulic_substeps,
                           base.plant.load_time_constant, None,
                           base.sensors.lowpass_time_constant)
    plant.reset()
    u = run.commands(base.period)
    strokes = np.empty((len(u), plant.n, 3))
    supply = np.zeros(plant.n)
    active = np.ones(plant.n, dtype=bool)
    for k in range(len(u)):
        strokes[k] = plant.measure()
        supply = np.maximum(supply, plant.supply_pressure)
        plant.advance(np.tile(u[k], (plant.n, 1)), active)
    change = (strokes[:, 1:] - strokes[:, :1]) * 1e3  # [mm]
    rms = np.sqrt(np.mean(change**2, axis=(0, 2)))
    if run.payload == 0.0:  # 1 g is not 1 % of 0 kg: say it per 1 % of 0.1 kg
        rms[-1] *= 0.01 * 0.1 / payload_step
    sensitivity, not_excited = {}, {}
    samples = change.shape[0] * 3
    for label, value in zip(labels[1:], rms, strict=True):
        sensitivity[label] = float(value)
        sigma = noise / (value * 100 * math.sqrt(samples)) if value > 0 else math.inf
        if sigma <= max_sigma:
            continue
        reason = (f"predicted σ {100 * sigma:.3g} % of its value at a stroke noise of {noise:g} "
                  f"mm (RMS stroke change {value:.2g} mm for +1 %)")
        if label == "plant.hydraulics.relief_pressure":
            reason += (f"; the supply pressure peaks at {supply[0] / 1e5:.2f} bar, below the "
                       f"relief pressure {nominal.relief_pressure / 1e5:g} bar: hold a "
                       "cylinder at its stroke end with its valve open to reach it")
        not_excited[label] = reason
    return sensitivity, not_excited


class Playback:
    """An open-loop 'controller' playing a command table: u(k) = row k (the last row after
    the table). The Controller protocol of `dtdc_twin.controllers.base`."""

    channels: Mapping[str, tuple[str, ...]] = {}

    def __init__(self, period: float, commands: Vector) -> None:
        self.period = period
        self.commands = np.asarray(commands, dtype=float)
        self.reset(1)

    def reset(self, n: int) -> None:
        self.n, self.k = n, 0

    def step(self, y: Vector, r: Vector) -> Vector:
        row = self.commands[min(self.k, len(self.commands) - 1)]
        self.k += 1
        return np.tile(row, (self.n, 1))

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        return {}


def play(base: ExcavatorScenario, source: str, run: Run, period: float) -> tuple[
        ExcavatorScenario, Trajectory, Any]:
    """Run `run` on the twin of `base` (its hydraulics, sensors, noise seed) open loop:
    the scenario that was run, its trajectory and the simulation."""
    from dtdc_twin import scenario
    from dtdc_twin.assemble import assemble
    from dtdc_twin.simulation import Judge, run_batch

    if abs(period - base.period) > 1e-12 * period:
        raise ScenarioError(source, "period", f"{base.period:g} s, but the experiment is "
                            f"designed at {period:g} s (allowed: the experiment's period)")
    commands = run.commands(period)
    duration = (len(commands) - 1) * period
    sc = scenario.with_overrides(base, [f"plant.payload_mass={run.payload!r}",
                                        f"duration={duration!r}", "plant.tip_force=null"],
                                 source)
    assert isinstance(sc, ExcavatorScenario)
    simulation = assemble(sc, source)
    simulation = dataclasses.replace(
        simulation, controller=Playback(period, commands), analyse=None,
        inputs=np.zeros_like(simulation.inputs),
        judge=Judge(math.inf, 0.0, simulation.judge.final_window))
    return sc, run_batch(simulation)[0], simulation


def as_log(trajectory: Trajectory, schema: LogSchema, payload: float | None,
           source: str) -> MachineLog:
    """A run of the twin as a log: its measured series (with the sensors' noise), its
    control, its truth pressure if the schema has one."""
    pressure = None
    if schema.pressure_truth is not None:
        group, index, factor = schema.pressure_truth
        pressure = trajectory[group][:, index] * factor
    return MachineLog(source, trajectory.t.copy(), trajectory["control"].copy(),
                      trajectory["measured"].copy(), pressure, payload)
