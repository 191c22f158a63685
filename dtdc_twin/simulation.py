"""The one stepping core: sample the sensors → control → hold → advance, for n simulations.

`Simulation` is what a batch of runs is made of, independent of any scenario file (build it
from scenarios with `dtdc_twin.assemble.assemble`). `Stepper` steps its plant and sensors
sample by sample and keeps the logs; `run_batch` closes the loop with the simulation's
controller, and the dm_env and Gymnasium interfaces step the same `Stepper` with the agent's
actions. Simulation i of a batch gives the same trajectory as it does alone, bit for bit.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from dtdc_twin.controllers.base import Controller
from dtdc_twin.errors import DtdcError
from dtdc_twin.plant import Plant, Vector
from dtdc_twin.reference import LinearReference
from dtdc_twin.rows import rows_times
from dtdc_twin.sensors import SampledSensors
from dtdc_twin.trajectory import Analysis, Series, Trajectory

if TYPE_CHECKING:
    from dtdc_twin.machines.spec import ChannelUnits


@dataclass(frozen=True)
class Parts:
    """What a machine builds for a batch: the plant (n simulations), the controller and the
    reference (the desired dynamics at the control period, also used for the metrics)."""

    plant: Plant
    controller: Controller
    reference: LinearReference


@dataclass(frozen=True)
class Judge:
    """How runs end and are judged, channel by channel of the tracked quantities:
    ``diverged`` once any channel's |e| > its `max_abs_error` at t ≥ `transient` [s], or as
    soon as the measurement or e is not finite; ``failed`` once the controller raises or
    returns a control of the wrong shape or not finite; ``converged`` if every channel's
    |e| ≤ its `tolerance` over the last `final_window` [s]. The bound waits for the
    transient: a sampled loop's first overshoot (the naive TDC's at T ≥ 0.4 s reaches the
    size of the step) is not a divergence, an error that keeps growing is.

    `max_abs_error` and `tolerance` are in each channel's unit: (m,) arrays, or one number
    for every channel."""

    max_abs_error: Vector | float
    tolerance: Vector | float
    final_window: float
    transient: float = 0.0


@dataclass(frozen=True)
class Simulation:
    """A batch of n runs of one machine, sample k at t_k = k·T, k = 0 … N.

    Attributes:
      plant: the n simulations' truth.
      controller: the control law (the same for all n), stepped at the period.
      reference: the desired dynamics at the period.
      inputs: the reference input r(t_k), (n, N + 1, m).
      period: T [s]; plant, controller and reference must all have it.
      sensors: the sampling noise and quantization of each simulation.
      judge: the stop rule and the convergence test.
      analyse: the machine's own metrics of a finished run, or None.
      units: the unit of every channel, given to the trajectories' series, or None.
      controller_name: names the controller in the status of a run it failed (default:
        its class name).
      single: i → the simulation of run i alone, or None. When the controller fails in a
        batch (it raised, or returned the wrong shape), no run can be blamed, so
        `run_batch` runs each stopped one again alone with it.
    """

    plant: Plant
    controller: Controller
    reference: LinearReference
    inputs: Vector
    period: float
    sensors: SampledSensors
    judge: Judge
    analyse: Analysis | None = None
    units: ChannelUnits | None = None
    controller_name: str = ""
    single: Callable[[int], Simulation] | None = None

    def __post_init__(self) -> None:
        periods = {"plant": self.plant.period, "controller": self.controller.period,
                   "reference": self.reference.period}
        wrong = {k: v for k, v in periods.items() if abs(v - self.period) > 1e-12 * self.period}
        if wrong:
            raise DtdcError("the parts of a simulation disagree on the control period: "
                            f"{self.period} s, but " + ", ".join(
                                f"{k} {v} s" for k, v in wrong.items()))
        n, m = self.plant.n, len(self.plant.tracked_names)
        if self.inputs.ndim != 3 or self.inputs.shape[0] != n or self.inputs.shape[2] != m:
            raise DtdcError(f"inputs must be (n={n}, N+1, m={m}), got {self.inputs.shape}")

    @property
    def n(self) -> int:
        """Number of simulations."""
        return self.plant.n

    @property
    def n_samples(self) -> int:
        """N: the last sample index."""
        return self.inputs.shape[1] - 1

    @property
    def times(self) -> Vector:
        """t_k = k·T for k = 0 … N [s], (N + 1,)."""
        return np.arange(self.n_samples + 1, dtype=float) * self.period


class Stepper:
    """Steps a simulation's plant and sensors sample by sample and logs every sample.

    At each t_k: `observe` samples the sensors and the truth, records them, and stops a
    simulation as ``diverged`` when its measurement or tracking error is not finite, or its
    error is beyond the bound after the transient (`Judge`);
    `record` logs u(k) (and the controller's diagnostics) and stops a simulation whose u is
    not finite as ``failed``; `advance` holds u(k) over one period on the simulations still
    running. A stopped simulation keeps its data and is not advanced any more; the others
    go on.

    Args:
      simulation: what to step.
      poses: also log every body's pose (for the recordings' 3D scene; memory-hungry).
    """

    def __init__(self, simulation: Simulation, poses: bool = False) -> None:
        self.simulation = simulation
        self.poses = poses

    def reset(self) -> Vector:
        """Everything back to t = 0; returns the first measurement y(0), (n, ny)."""
        sim, plant = self.simulation, self.simulation.plant
        n, size = sim.n, sim.n_samples + 1
        plant.reset()
        sim.sensors.reset()
        x_d0 = np.zeros((n, sim.reference.n_states))
        x_d0[:, : len(plant.tracked_names)] = plant.tracked()
        self.desired = _output(sim.reference, sim.reference.simulate(sim.inputs, x_d0))
        self.k = 0
        self.active = np.ones(n, dtype=bool)
        self.last = np.full(n, sim.n_samples)
        self.reason = [""] * n
        self.status = ["completed"] * n
        self.shared_fault = np.zeros(n, dtype=bool)
        self.logs: dict[str, Vector] = {}
        self.diagnostics: dict[str, Vector] = {}
        self._size = size
        self._pose_log: Vector | None = None
        self._u = np.zeros((n, len(plant.input_names)))
        self.wall_time = 0.0
        return self.observe()

    @property
    def done(self) -> bool:
        """The last sample is reached, or no simulation is running any more."""
        return self.k >= self.simulation.n_samples or not self.active.any()

    @property
    def reference_input(self) -> Vector:
        """r(t_k), (n, m)."""
        return self.simulation.inputs[:, self.k]

    def observe(self) -> Vector:
        """Sample the sensors and the truth at t_k; returns y(k), (n, ny)."""
        sim, plant, k = self.simulation, self.simulation.plant, self.k
        y = sim.sensors.sample(plant.measure())
        tracked = plant.tracked()
        self._log(self.logs, "measured", y)
        self._log(self.logs, "tracked", tracked)
        self._log(self.logs, "truth", plant.truth())
        if self.poses:
            poses = plant.body_poses()
            if poses is not None:
                if self._pose_log is None:
                    self._pose_log = np.full((sim.n, self._size, *poses.shape[1:]), np.nan)
                self._pose_log[:, k] = poses
        self.error = tracked - self.desired[:, k]
        finite = np.all(np.isfinite(self.error), axis=1) & np.all(np.isfinite(y), axis=1)
        self._stop(self.active & ~finite, "the measurement or the tracking error is not finite")
        if k * sim.period >= sim.judge.transient - 1e-12:
            inside = np.abs(self.error) <= sim.judge.max_abs_error
            for i in np.flatnonzero(self.active & ~np.all(inside, axis=1)):
                self._stop(np.arange(sim.n) == i, self._beyond(int(np.argmin(inside[i]))))
        return y

    def _beyond(self, channel: int) -> str:
        """Why a simulation stops whose tracking error left the bound in `channel`."""
        sim = self.simulation
        name = sim.plant.tracked_names[channel]
        bound = float(np.broadcast_to(sim.judge.max_abs_error, (len(self.error[0]),))[channel])
        unit = f" {sim.units.of_series('error', len(self.error[0]))[channel]}" \
            if sim.units is not None and sim.units.of_series("error", len(self.error[0])) \
            else ""
        return (f"the tracking error of {name} left the bound metrics.max_abs_error = "
                f"{bound:g}{unit} after the transient")

    def record(self, u: Vector, diagnostics: Mapping[str, Vector] | None = None,
               source: str = "the agent") -> None:
        """Record u(k), (n, p), and the controller's diagnostics at t_k; a simulation whose
        u is not finite stops there as ``failed``, the reason naming `source`."""
        u = np.asarray(u, dtype=float)
        plant = self.simulation.plant
        if u.shape != (self.simulation.n, len(plant.input_names)):
            raise DtdcError(f"the control must be (n={self.simulation.n}, "
                            f"p={len(plant.input_names)}), got {u.shape}")
        self._u = u
        self._log(self.logs, "control", u)
        for name, value in (diagnostics or {}).items():
            self._log(self.diagnostics, name, value)
        bad = self.active & ~np.all(np.isfinite(u), axis=1)
        for i in np.flatnonzero(bad):
            self._stop(np.arange(self.simulation.n) == i, f"{source} returned a non-finite "
                       f"control at sample {self.k}: u = {u[i].tolist()}", "failed")

    def fail(self, reason: str) -> None:
        """Stop every running simulation at t_k as ``failed``: the controller failed the
        whole batch (it raised, or returned the wrong shape); u(k) is not recorded."""
        self.shared_fault |= self.active
        self._stop(self.active.copy(), reason, "failed")

    def advance(self) -> Vector:
        """Hold the recorded u(k) over [t_k, t_k+1) on the running simulations and observe
        y(k + 1), (n, ny)."""
        self.simulation.plant.advance(np.where(self.active[:, None], self._u, 0.0),
                                      self.active)
        self.k += 1
        return self.observe()

    def _stop(self, which: NDArray[np.bool_], reason: str, status: str = "diverged") -> None:
        for i in np.flatnonzero(which):
            self.active[i] = False
            self.last[i] = self.k
            self.reason[i] = reason
            self.status[i] = status

    def _log(self, into: dict[str, Vector], name: str, value: Vector) -> None:
        log = into.get(name)
        if log is None:
            log = into[name] = np.full((self.simulation.n, self._size, value.shape[1]), np.nan)
        log[:, self.k] = value

    def trajectories(self) -> list[Trajectory]:
        """The run of each simulation up to its last sample, judged and analysed."""
        sim, plant = self.simulation, self.simulation.plant
        t = sim.times
        names = {"measured": plant.sensor_names, "tracked": plant.tracked_names,
                 "control": plant.input_names}
        channels = sim.controller.channels
        out = []
        for i in range(sim.n):
            rows = slice(0, self.last[i] + 1)
            series = {name: Series(tuple(names[name]), self.logs[name][i, rows])
                      for name in names if name in self.logs}
            column = 0
            for group, group_channels in plant.truth_groups.items():
                columns = slice(column, column + len(group_channels))
                series[f"truth/{group}"] = Series(group_channels,
                                                  self.logs["truth"][i, rows, columns])
                column += len(group_channels)
            tracked = tuple(plant.tracked_names)
            series["input"] = Series(tracked, sim.inputs[i, rows])
            series["desired"] = Series(tracked, self.desired[i, rows])
            series["error"] = Series(tracked, series["tracked"].values - self.desired[i, rows])
            for name, values in self.diagnostics.items():
                named = channels.get(name) if isinstance(channels, Mapping) else None
                if not isinstance(named, tuple | list) or len(named) != values.shape[2]:
                    named = _state_names(tracked, values.shape[2])
                series[f"controller/{name}"] = Series(tuple(named), values[i, rows])
            stopped = bool(self.reason[i])
            trajectory = Trajectory(
                t=t[rows], series=series, status=self.status[i],
                diverged_at=float(t[self.last[i]]) if stopped else None,
                wall_time=self.wall_time / sim.n, reason=self.reason[i],
                body_poses=None if self._pose_log is None else self._pose_log[i, rows])
            if sim.units is not None:
                units = sim.units
                trajectory = dataclasses.replace(trajectory, series={
                    name: dataclasses.replace(s, units=units.of_series(name, len(s.channels)))
                    for name, s in trajectory.series.items()})
            out.append(_judged(trajectory, sim))
        return out


def _judged(trajectory: Trajectory, sim: Simulation) -> Trajectory:
    """The trajectory with the machine's metrics and, if it holds, ``converged``."""
    if sim.analyse is not None:
        metrics, derived = sim.analyse(trajectory, sim.reference)
        trajectory = dataclasses.replace(trajectory, metrics=metrics,
                                         series={**trajectory.series, **derived})
    if trajectory.diverged_at is None and np.all(
            final_error(trajectory, sim.judge.final_window) <= sim.judge.tolerance):
        trajectory = dataclasses.replace(trajectory, status="converged")
    return trajectory


def final_error(trajectory: Trajectory, final_window: float) -> Vector:
    """Per tracked channel, max |e| over t ≥ t_end − final_window, (m,), each in its
    channel's unit."""
    t, e = trajectory.t, trajectory["error"]
    return np.max(np.abs(e[t >= t[-1] - final_window + 1e-12]), axis=0)


def run_batch(simulation: Simulation, poses: bool = False,
              progress: Callable[[int], None] | None = None) -> list[Trajectory]:
    """Close the loop with the simulation's controller; one trajectory per simulation.

    A controller that raises, returns a control or a diagnostic of the wrong shape, or a
    control that is not finite stops the simulations concerned as ``failed``, the reason
    naming the controller and the sample; what was logged before stays as it was. When
    that is the whole batch's fault, the runs it stopped are run again alone
    (`Simulation.single`), so that each run's status is its own.

    The controller's wall time is included in each trajectory's `wall_time` (the batch's
    loop time divided by n). `poses`: log the body poses (for 3D recordings). `progress`
    is told the sample index k about every 1 % of the run, and at its end.
    """
    controller = simulation.controller
    name = f"controller {simulation.controller_name or type(controller).__name__!r}"
    stepper = Stepper(simulation, poses)
    every = max(1, simulation.n_samples // 100)
    start = time.perf_counter()
    y = stepper.reset()
    try:
        controller.reset(simulation.n)
        running = True
    except Exception as exc:  # the controller's bug: the run's status says so
        stepper.fail(f"{name} raised {type(exc).__name__} in reset: {exc}")
        running = False
    while running:
        try:
            u = controller.step(y, stepper.reference_input)
            diagnostics = controller.diagnostics
        except Exception as exc:
            stepper.fail(f"{name} raised {type(exc).__name__} at sample {stepper.k}: {exc}")
            break
        fault = _malformed(u, diagnostics, stepper)
        if fault:
            stepper.fail(f"{name} {fault} at sample {stepper.k}")
            break
        stepper.record(u, diagnostics, name)
        if stepper.done:
            break
        y = stepper.advance()
        if progress is not None and stepper.k % every == 0:
            progress(stepper.k)
    if progress is not None:
        progress(simulation.n_samples)
    stepper.wall_time = time.perf_counter() - start
    trajectories = stepper.trajectories()
    if simulation.n > 1 and simulation.single is not None:
        for i in np.flatnonzero(stepper.shared_fault):
            trajectories[i] = run(simulation.single(int(i)), poses)
    return trajectories


def _malformed(u: object, diagnostics: object, stepper: Stepper) -> str:
    """What is wrong with a controller's output at a sample ("" if nothing): u must be
    (n, p) numbers, the diagnostics a mapping of (n, k) numbers, k the same at every
    sample."""
    sim = stepper.simulation
    shape = (sim.n, len(sim.plant.input_names))
    u_shape = _shape(u)
    if u_shape is None:
        return f"returned a control that is not an array of numbers ({type(u).__name__})"
    if u_shape != shape:
        return f"returned a control of shape {u_shape}, expected (n, p) = {shape}"
    if not isinstance(diagnostics, Mapping):
        return f"has diagnostics that are not a mapping ({type(diagnostics).__name__})"
    for key, value in diagnostics.items():
        d_shape = _shape(value)
        if d_shape is None:
            return f"returned a diagnostic {key!r} that is not an array of numbers"
        known = stepper.diagnostics.get(key)
        if len(d_shape) != 2 or d_shape[0] != sim.n or (
                known is not None and d_shape[1] != known.shape[2]):
            expected = f"({sim.n}, {known.shape[2]})" if known is not None else f"({sim.n}, k)"
            return f"returned a diagnostic {key!r} of shape {d_shape}, expected {expected}"
    return ""


def run(simulation: Simulation, poses: bool = False,
        progress: Callable[[int], None] | None = None) -> Trajectory:
    """The trajectory of a simulation of one run (a batch of one); `progress` as
    `run_batch`'s."""
    if simulation.n != 1:
        raise DtdcError(f"run takes a simulation of one run, got {simulation.n}: use "
                        "run_batch")
    return run_batch(simulation, poses, progress)[0]


def _shape(value: object) -> tuple[int, ...] | None:
    """The shape of an array of numbers (float64 arrays without a copy), else None."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        return value.shape
    try:
        return np.shape(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        return None


def _output(reference: LinearReference, states: Vector) -> Vector:
    """The tracked outputs C x_d of reference states (n, N + 1, ns): (n, N + 1, m)."""
    return rows_times(reference.C, states)


def _state_names(tracked: tuple[str, ...], n: int) -> tuple[str, ...]:
    """Names of a reference-model state of size n: the tracked quantities, then their rates."""
    if n == len(tracked):
        return tracked
    if n == 2 * len(tracked):
        return (*tracked, *(f"{name}_dot" for name in tracked))
    return tuple(f"x{i}" for i in range(n))
