"""Speed of dtdc_twin, measured in one run and printed as ratios (a script, not a test).

1. Single runs (a batch of one), per shipped scenario: the real-time factor of
   `dtdc-twin run SCENARIO --out TMP.rrd` end to end (new process: import, model build,
   run, recording); the closed loop's cost per sample (sensors, controller, hydraulics,
   logs) against bare `mj_step(m, d, nstep)` of the same model for the same samples with
   a constant control (`overhead`); the controller's cost per sample; the recording's cost
   per sample and the `.rrd` size.
2. The controller parts alone, µs per sample at n = 1 and per simulation at n = 256.
3. Monte-Carlo batches per machine: N runs of a scenario with uncertain parameters, run as
   batches (`simulate_batch`, one process, the batch's thread pool) against the per-run loop
   (each run a batch of one, one after the other): the throughput ratio; and the batch's
   cost per simulated sample against bare batched stepping of the same model
   (`Batch.step(nstep=…)` with constant controls) for the same samples.
4. A sweep (processes) on 2 local workers against 1.

Run: `.venv/bin/python benchmarks/bench.py [--repeat 3] [--runs 256]`.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from dtdc_twin import recording, scenario
from dtdc_twin.assemble import assemble, simulate_batch, spec_of
from dtdc_twin.config import ScenarioBase
from dtdc_twin.controllers.base import Controller
from dtdc_twin.machines.excavator.controllers import JoystickCascade
from dtdc_twin.machines.excavator.plant import ExcavatorPlant
from dtdc_twin.machines.mujoco_plant import MujocoPlant, threads
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.simulation import Simulation, run, run_batch
from dtdc_twin.sweep import sweep
from dtdc_twin.trajectory import Trajectory

SCENARIOS = [
    "first_order/fig2_dt_tdc_T004.yaml",
    "two_link/fig5_dt_tdc_300kg.yaml",
    "two_link/steps_pid_300kg.yaml",
    "excavator/levelling_dt_tdc_0kg.yaml",
    "excavator/digging_dt_tdc.yaml",
]

#: Monte-Carlo benchmarks: scenario, and the uncertain keys (uniform LOW, HIGH; per element
#: for a list).
MONTE_CARLO: dict[str, dict[str, tuple[Any, Any]]] = {
    "excavator/levelling_dt_tdc_0kg.yaml": {
        "plant.payload_mass": (0.0, 0.2), "plant.hydraulics.pump_flow": (6.7e-6, 1.0e-5),
        "plant.hydraulics.dead_zone": ((0.15, 0.10, 0.20), (0.25, 0.20, 0.30))},
    "two_link/fig5_dt_tdc_300kg.yaml": {"plant.payload_mass": (0.0, 1000.0)},
    "first_order/fig2_dt_tdc_T004.yaml": {"plant.x0": (-0.5, 0.5)},
}


def best(f: Callable[[], object], repeat: int) -> float:
    """Smallest wall time [s] of `repeat` calls of f()."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return min(times)


def cli_rtf(path: Path, duration: float, repeat: int) -> float:
    """Simulated time over the wall time of `dtdc-twin run` as a new process."""
    cli = Path(sys.executable).parent / "dtdc-twin"
    with tempfile.TemporaryDirectory() as tmp:
        wall = best(lambda: subprocess.run(
            [str(cli), "run", str(path), "--out", f"{tmp}/run.rrd"], check=True,
            capture_output=True), repeat)
    return duration / wall


def held_control(simulation: Simulation, trajectory: Trajectory) -> np.ndarray:
    """The MuJoCo ctrl a bare stepping holds, (nu,): the excavator's valves closed (rod
    speed 0), the arm's torque at the middle of the run (holding its pose rather than
    falling onto its joint limits, whose contacts would change the work per step)."""
    model = simulation.plant.model
    assert model is not None
    if isinstance(simulation.plant, ExcavatorPlant):
        return np.zeros(model.nu)
    return np.asarray(trajectory["control"][len(trajectory.t) // 2])


def bare_single(simulation: Simulation, samples: int, ctrl: np.ndarray, repeat: int) -> float:
    """Wall time [s] of `samples` calls of mj_step(m, d, nstep) from the initial state."""
    plant = simulation.plant
    assert isinstance(plant, MujocoPlant)
    model, data = plant.model, mujoco.MjData(plant.model)

    def bare() -> None:
        plant.reset()
        data.qpos[:], data.qvel[:], data.act[:] = plant.qpos[0], plant.qvel[0], \
            plant.batch.bind("act")[0]
        data.ctrl[:] = ctrl
        for _ in range(samples):
            mujoco.mj_step(model, data, plant.nstep)
    return best(bare, repeat)


def bare_batch(simulation: Simulation, samples: int, ctrl: np.ndarray, repeat: int) -> float:
    """Wall time [s] of `samples` calls of the batch's step(nstep=…) for all its simulations
    from their initial states, constant controls."""
    plant = simulation.plant
    assert isinstance(plant, MujocoPlant)

    def bare() -> None:
        plant.reset()
        plant.ctrl[:] = ctrl
        for _ in range(samples):
            plant.batch.step(nstep=plant.nstep)
    return best(bare, repeat)


def controller_us(controller: Controller, measured: np.ndarray, inputs: np.ndarray,
                  repeat: int) -> float:
    """µs per sample of `controller.step` replayed over measured (N, n, ny) and inputs
    (N, n, m)."""
    def replay() -> None:
        controller.reset(measured.shape[1])
        for y, r in zip(measured, inputs, strict=True):
            controller.step(y, r)
    return best(replay, repeat) / len(measured) * 1e6


def tiled(values: np.ndarray, n: int) -> np.ndarray:
    """A run's series (N, k) as n identical simulations, (N, n, k)."""
    return np.repeat(values[:, None, :], n, axis=1)


def single_runs(repeat: int) -> dict[str, tuple[float, float]]:
    """Section 1: one line per scenario; returns the controller parts' costs."""
    header = (f"{'scenario':<38} {'rtf_cli':>7} {'overhead':>8} {'loop_us':>8} "
              f"{'bare_us':>8} {'ctrl_us':>8} {'record_us':>9} {'rrd_kib':>7}")
    print(header)
    print("-" * len(header))
    parts: dict[str, tuple[float, float]] = {}
    for name in SCENARIOS:
        parts |= single_run(name, repeat)
    return parts


def single_run(name: str, repeat: int) -> dict[str, tuple[float, float]]:
    """Section 1's line of one scenario; returns its controller parts' costs."""
    path = SCENARIOS_DIR / name
    sc = scenario.load(path)
    simulation = assemble(sc, str(path))
    trajectory = run(simulation, poses=True)
    n = len(trajectory.t)
    loop = best(lambda: run(simulation), repeat)
    if simulation.plant.model is not None:
        bare = bare_single(simulation, n - 1, held_control(simulation, trajectory), repeat)
        overhead, bare_us = f"{loop / bare:8.2f}", f"{bare / n * 1e6:8.1f}"
    else:
        overhead, bare_us = f"{'-':>8}", f"{'-':>8}"
    measured, inputs = trajectory["measured"], trajectory["input"]
    ctrl = controller_us(simulation.controller, measured[:, None], inputs[:, None], repeat)
    content = recording.RecordingContent(sc.name, scenario.dump(sc),
                                         views=spec_of(sc).views, model=simulation.plant.model)
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "run.rrd"
        rec = best(lambda: recording.write(trajectory, content, rrd), repeat)
        size = rrd.stat().st_size / 1024
    rtf = cli_rtf(path, sc.duration, repeat)
    print(f"{name:<38} {rtf:7.1f} {overhead} {loop / n * 1e6:8.1f} {bare_us} "
          f"{ctrl:8.1f} {rec / n * 1e6:9.1f} {size:7.0f}", flush=True)
    return controller_parts(name, simulation, trajectory, repeat)


def controller_parts(name: str, simulation: Simulation, trajectory: Trajectory,
                     repeat: int) -> dict[str, tuple[float, float]]:
    """The controller parts' µs per sample at n = 1 and per simulation at n = 256."""
    controller = simulation.controller
    measured, inputs = trajectory["measured"], trajectory["input"]
    out: dict[str, tuple[float, float]] = {}

    def both(label: str, part: Controller, y: np.ndarray, r: np.ndarray) -> None:
        one = controller_us(part, tiled(y, 1), tiled(r, 1), repeat)
        many = controller_us(part, tiled(y, 256), tiled(r, 256), repeat) / 256
        out[label] = (one, many)

    if isinstance(controller, JoystickCascade):
        both("two-stage excavator controller", controller, measured, inputs)
        velocity = np.diff(measured, axis=0, prepend=measured[:1]) / simulation.period
        both("per-cylinder DT-TDC loop (eq 16)", _Loop(controller), velocity,
             trajectory["controller/setpoint"])
        both("joystick layer (eq 18)", _Joystick(controller), measured, inputs)
    elif "two_link" in name:
        label = "DT-TDC manipulator form" if "dt_tdc" in name else "PID + gravity"
        both(label, controller, measured, inputs)
    return out


class _Loop:
    """The velocity loops of a cascade stepped on (velocity, set point) like a controller."""

    def __init__(self, cascade: JoystickCascade) -> None:
        self.loop, self.period = cascade.loop, cascade.period
        self.channels: Mapping[str, tuple[str, ...]] = {}

    def reset(self, n: int) -> None:
        self.loop.reset(n)

    def step(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        return self.loop.step(y, r)

    @property
    def diagnostics(self) -> dict[str, np.ndarray]:
        return {}


class _Joystick(_Loop):
    """The joystick layer of a cascade stepped on (strokes, command) like a controller."""

    def __init__(self, cascade: JoystickCascade) -> None:
        super().__init__(cascade)
        self.joystick = cascade.joystick

    def reset(self, n: int) -> None:
        """Stateless."""

    def step(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        return self.joystick.step(y, r)[0]


def monte_carlo(name: str, keys: dict[str, tuple[Any, Any]], runs: int, per_run: int,
                repeat: int) -> None:
    """Section 3 for one scenario: throughput of batches against the per-run loop, and the
    batch's cost per simulated sample against bare batched stepping."""
    path = SCENARIOS_DIR / name
    base = scenario.load(path)
    rng = np.random.default_rng(0)
    scenarios: list[ScenarioBase] = [
        scenario.with_overrides(base, [f"{k}={np.asarray(rng.uniform(lo, hi)).tolist()!r}"
                                       for k, (lo, hi) in keys.items()] + [f"seed={i}"],
                                "bench") for i in range(runs)]
    start = time.perf_counter()
    for sc in scenarios[:per_run]:
        simulate_batch([sc])
    alone = (time.perf_counter() - start) / per_run  # s per run
    start = time.perf_counter()
    trajectories = simulate_batch(scenarios)
    batched = (time.perf_counter() - start) / runs
    samples = base.n_samples
    line = (f"{name:<38} {runs:4d} runs: per-run loop {alone * 1e3:7.1f} ms/run (of "
            f"{per_run}), batched {batched * 1e3:6.2f} ms/run: throughput x{alone / batched:5.1f}")
    simulation = assemble(scenarios[:min(runs, 256)], ["bench"] * min(runs, 256))
    if simulation.plant.model is not None:
        loop = best(lambda: run_batch(simulation), repeat) / simulation.n
        ctrl = held_control(simulation, trajectories[0])
        bare = bare_batch(simulation, samples, ctrl, repeat) / simulation.n
        line += (f"; batch {loop / samples * 1e6:6.1f} us per simulated sample vs bare "
                 f"batched stepping {bare / samples * 1e6:6.1f}: x{loop / bare:4.2f}")
    print(line + f" ({threads(simulation.n)} threads)", flush=True)


def sweep_speedup(repeat: int) -> None:
    """Section 4: a two-link sweep on 2 worker processes against 1."""
    grid: dict[str, Sequence[float]] = {
        "plant.payload_mass": [0, 100, 200, 300, 400, 600, 800, 1000], "period": [0.02, 0.05]}
    base = scenario.load(SCENARIOS_DIR / "two_link/fig5_dt_tdc_300kg.yaml", ["duration=60"])
    serial = best(lambda: sweep(base, grid, "bench", jobs=1), repeat)
    parallel = best(lambda: sweep(base, grid, "bench", jobs=2), repeat)
    print(f"sweep of 16 two-link runs (60 s each, 2 batches): {serial:.2f} s on 1 worker, "
          f"{parallel:.2f} s on 2: speed-up {serial / parallel:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--runs", type=int, default=256, help="Monte-Carlo runs per machine")
    parser.add_argument("--per-run", type=int, default=32,
                        help="runs timed one by one for the per-run throughput")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "disable")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, " + ", ".join(
              f"{k} {v}" for k, v in recording.package_versions().items()))
    print("\n1. single runs (batch of one)")
    parts = single_runs(args.repeat)
    print("\n2. controller parts: us per sample, n = 1 | per simulation at n = 256")
    for label, (one, many) in parts.items():
        print(f"{label:<38} {one:8.1f} | {many:6.2f}")
    print("\n3. Monte-Carlo batches")
    for name, keys in MONTE_CARLO.items():
        monte_carlo(name, keys, args.runs, min(args.per_run, args.runs), args.repeat)
    print("\n4. sweeps")
    sweep_speedup(max(1, args.repeat - 1))


if __name__ == "__main__":
    main()
