"""One loop for every plant: sample sensors → controller → hold → advance the plant."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from dtdc_twin.assemble import Assembly, assemble, reference_inputs
from dtdc_twin.metrics import final_error
from dtdc_twin.plant import Plant
from dtdc_twin.reference import LinearReference
from dtdc_twin.scenario import Scenario
from dtdc_twin.sensors import SampledSensor
from dtdc_twin.trajectory import Series, Trajectory


def run(scenario: Scenario, source: str = "scenario",
        assembly: Assembly | None = None) -> Trajectory:
    """Simulate `scenario` and return its trajectory.

    At each t_k = k·T, k = 0 … N: the sensors are sampled (noise, quantization), the
    controller computes u(k) from y(k) and r(k), and for k < N the plant is advanced over
    one period with u(k) held. The run stops early as ``diverged`` when the tracked state is
    not finite or |e| exceeds `metrics.max_abs_error`; everything up to that sample is kept.
    The same scenario and seed give bit-identical results.
    """
    parts = assembly or assemble(scenario, source)
    plant, controller, reference = parts.plant, parts.controller, parts.reference
    T, n = scenario.period, scenario.n_samples
    t = sample_times(scenario)
    plant.reset()
    controller.reset()
    sensor = SampledSensor(scenario.sensors.noise_std, scenario.sensors.quantization,
                           scenario.seed)
    r = reference_inputs(scenario, plant, t)
    desired = desired_output(reference, plant, r)

    buffers: dict[str, np.ndarray] = {}
    diagnostics: dict[str, np.ndarray] = {}

    def record(name: str, k: int, value: np.ndarray, into: dict[str, np.ndarray]) -> None:
        if name not in into:
            into[name] = np.full((n + 1, value.size), np.nan)
        into[name][k] = value

    body_poses = getattr(plant, "body_poses", None)
    poses = None if body_poses is None else np.full((n + 1, *body_poses().shape), np.nan)
    bound = scenario.metrics.max_abs_error
    last, diverged_at = n, None
    start = time.perf_counter()
    for k in range(n + 1):
        y = sensor.sample(plant.measure())
        tracked = plant.tracked()
        u = controller.step(y, r[k])
        record("measured", k, y, buffers)
        record("tracked", k, tracked, buffers)
        record("control", k, u, buffers)
        record("truth", k, plant.truth(), buffers)
        if poses is not None and body_poses is not None:
            poses[k] = body_poses()
        for name, value in controller.diagnostics.items():
            record(name, k, value, diagnostics)
        if diverged(tracked - desired[k], bound):
            last, diverged_at = k, float(t[k])
            break
        if k < n:
            plant.advance(u, T)
    wall_time = time.perf_counter() - start

    rows = slice(0, last + 1)
    names = {"measured": plant.sensor_names, "tracked": plant.tracked_names,
             "control": plant.input_names}
    series = {name: Series(tuple(names[name]), buffers[name][rows]) for name in names}
    start_column = 0
    for group, channels in plant.truth_groups.items():
        columns = slice(start_column, start_column + len(channels))
        series[f"truth/{group}"] = Series(channels, buffers["truth"][rows, columns])
        start_column += len(channels)
    series["input"] = Series(tuple(plant.tracked_names), r[rows])
    series["desired"] = Series(tuple(plant.tracked_names), desired[rows])
    series["error"] = Series(tuple(plant.tracked_names),
                             series["tracked"].values - desired[rows])
    named = getattr(controller, "channels", {})
    for name, values in diagnostics.items():
        channels = named.get(name) or _state_names(plant.tracked_names, values.shape[1])
        series[f"controller/{name}"] = Series(tuple(channels), values[rows])
    status = "diverged" if diverged_at is not None else "completed"
    trajectory = Trajectory(t[rows], series, status, diverged_at, wall_time,
                            None if poses is None else poses[rows])
    analyse = getattr(plant, "analyse", None)
    if analyse is not None:
        metrics, derived = analyse(trajectory, reference)
        trajectory = dataclasses.replace(trajectory, metrics=metrics,
                                         series={**trajectory.series, **derived})
    if diverged_at is None and final_error(trajectory, scenario.metrics) <= \
            scenario.metrics.tolerance:
        trajectory = dataclasses.replace(trajectory, status="converged")
    return trajectory


def sample_times(scenario: Scenario) -> np.ndarray:
    """t_k = k·T for k = 0 … N [s], (N + 1,)."""
    return np.arange(scenario.n_samples + 1, dtype=float) * scenario.period


def desired_output(reference: LinearReference, plant: Plant, r: np.ndarray) -> np.ndarray:
    """The reference-model output for inputs r (N+1, m), from the plant's (reset) tracked
    state at rest: x_d(0) = (tracked(0), 0): (N + 1, m)."""
    x_d0 = np.zeros(reference.n_states)
    x_d0[: len(plant.tracked_names)] = plant.tracked()
    return reference.simulate(r, x_d0) @ reference.C.T


def diverged(error: np.ndarray, bound: float) -> bool:
    """A run has diverged once |e| exceeds `bound` or e is not finite (NaN fails too)."""
    return not bool(np.all(np.abs(error) <= bound))


def _state_names(tracked: tuple[str, ...], n: int) -> tuple[str, ...]:
    """Names of a reference-model state of size n: the tracked quantities, then their rates."""
    if n == len(tracked):
        return tracked
    if n == 2 * len(tracked):
        return (*tracked, *(f"{name}_dot" for name in tracked))
    return tuple(f"x{i}" for i in range(n))
