"""Speed of dtdc_twin, measured in one run and printed as ratios (a script, not a test).

For each shipped MuJoCo scenario (and the first-order ones for the end-to-end figure):

- rtf_cli: real-time factor of `dtdc-twin run SCENARIO --out TMP.rrd` end to end (process
  start, import, model build, run, recording), simulated time / wall time;
- overhead: the runner's closed loop (sensors, controller, hydraulics, logging buffers)
  against bare `mj_step` of the same model for the same number of physics steps with a
  constant control: the physical limit of this design;
- controller_us: the controller's cost per sample, replayed on the run's measurements;
- record_us, rrd_kib: the recording's cost per sample and the file size.

Then the controllers alone (DT-TDC manipulator form, per-cylinder loop, joystick layer) in
µs per sample, and the speed-up of a sweep on 2 local workers against 1.
Run: `.venv/bin/python benchmarks/bench.py [--repeat 3]`.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from dtdc_twin import recording, scenario
from dtdc_twin.assemble import assemble
from dtdc_twin.cli import versions
from dtdc_twin.machines.excavator.controllers import JoystickCascade
from dtdc_twin.machines.excavator.plant import ExcavatorPlant
from dtdc_twin.machines.mujoco_plant import MujocoPlant
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.runner import run
from dtdc_twin.sweep import sweep

SCENARIOS = [
    "first_order/fig2_dt_tdc_T004.yaml",
    "two_link/fig5_dt_tdc_300kg.yaml",
    "two_link/steps_pid_300kg.yaml",
    "excavator/levelling_dt_tdc_0kg.yaml",
    "excavator/digging_dt_tdc.yaml",
]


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


def bare_mj_step(plant: MujocoPlant, steps: int, ctrl: np.ndarray, repeat: int) -> float:
    """Wall time [s] of `steps` physics steps of the plant's model from its initial state
    with a constant control `ctrl` (the arm holding its pose rather than falling onto its
    joint limits, whose contacts would change the work per step)."""
    def bare() -> None:
        plant.reset()
        plant.data.ctrl[:] = ctrl
        mujoco.mj_step(plant.model, plant.data, steps)
    return best(bare, repeat)


def controller_us(measured: np.ndarray, inputs: np.ndarray, controller: object,
                  repeat: int) -> float:
    """µs per sample of `controller.step` replayed over (measured, inputs)."""
    def replay() -> None:
        controller.reset()  # type: ignore[attr-defined]
        for y, r in zip(measured, inputs, strict=True):
            controller.step(y, r)  # type: ignore[attr-defined]
    return best(replay, repeat) / len(measured) * 1e6


class _JoystickOnly:
    """The joystick layer of a cascade, stepped like a controller (for timing it alone)."""

    def __init__(self, cascade: JoystickCascade) -> None:
        self.cascade = cascade

    def reset(self) -> None:
        """Stateless."""

    def step(self, y: np.ndarray, r: np.ndarray) -> None:
        self.cascade.joystick.step(y, r)


def measure(name: str, repeat: int) -> tuple[str, dict[str, float]]:
    """One table row for a scenario, and the controller parts' costs [µs/sample]."""
    path = SCENARIOS_DIR / name
    sc = scenario.load(path)
    parts = assemble(sc, str(path))
    tr = run(sc, str(path), parts)
    n = len(tr.t)
    loop = min([tr.wall_time] + [run(sc, str(path), assemble(sc, str(path))).wall_time
                                  for _ in range(repeat - 1)])
    model = parts.plant.model if isinstance(parts.plant, MujocoPlant) else None
    if isinstance(parts.plant, MujocoPlant) and model is not None:
        # held ctrl: the excavator's valves closed (rod velocity 0), the arm's torque at the
        # middle of the run
        ctrl = (np.zeros(model.nu) if isinstance(parts.plant, ExcavatorPlant)
                else tr["control"][n // 2])
        bare = bare_mj_step(parts.plant, round(sc.duration / model.opt.timestep), ctrl,
                            repeat)
        overhead, bare_us = f"{loop / bare:9.2f}", f"{bare / n * 1e6:8.1f}"
    else:
        overhead, bare_us = f"{'-':>9}", f"{'-':>8}"
    ctrl = controller_us(tr["measured"], tr["input"], parts.controller, repeat)
    content = recording.RecordingContent(
        sc.name, scenario.dump(sc), versions(),
        views=getattr(parts.plant, "views", recording.DEFAULT_VIEWS), model=model)
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "run.rrd"
        rec = best(lambda: recording.write(tr, content, rrd), repeat)
        size = rrd.stat().st_size / 1024
    rtf = cli_rtf(path, sc.duration, repeat)
    row = (f"{name:<40} {rtf:8.1f} {overhead} {loop / n * 1e6:8.1f} {bare_us} "
           f"{ctrl:8.1f} {rec / n * 1e6:9.1f} {size:8.0f}")
    parts_us: dict[str, float] = {}
    if isinstance(parts.controller, JoystickCascade):
        velocity = np.diff(tr["measured"], axis=0, prepend=tr["measured"][:1]) / sc.period
        parts_us["per-cylinder DT-TDC loop"] = controller_us(
            velocity, tr["controller/setpoint"], parts.controller.loop, repeat)
        parts_us["joystick layer"] = controller_us(tr["measured"], tr["input"],
                                                   _JoystickOnly(parts.controller), repeat)
    elif "two_link" in name and "dt_tdc" in name:
        parts_us["DT-TDC manipulator form"] = ctrl
    return row, parts_us


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "disable")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, " + ", ".join(f"{k} {v}" for k, v in versions().items()))
    header = (f"{'scenario':<40} {'rtf_cli':>8} {'overhead':>9} {'loop_us':>8} "
              f"{'bare_us':>8} {'ctrl_us':>8} {'record_us':>9} {'rrd_kib':>8}")
    print(header)
    print("-" * len(header))
    extra: dict[str, float] = {}
    for name in SCENARIOS:
        row, parts_us = measure(name, args.repeat)
        print(row, flush=True)
        extra |= parts_us
    print()
    for label, us in extra.items():
        print(f"{label:<40} {us:8.1f} us/sample")
    print()
    grid: dict[str, list[float]] = {"plant.payload_mass": [0, 100, 200, 300, 400, 600, 800, 1000],
                                    "period": [0.02, 0.05]}
    base = scenario.load(SCENARIOS_DIR / "two_link/fig5_dt_tdc_300kg.yaml", ["duration=60"])
    serial = best(lambda: sweep(base, grid, "bench", jobs=1), 2)
    parallel = best(lambda: sweep(base, grid, "bench", jobs=2), 2)  # the 1st starts the server
    print(f"sweep of 16 two-link runs (60 s each): {serial:.2f} s on 1 worker, {parallel:.2f} s "
          f"on 2: speed-up {serial / parallel:.2f}")


if __name__ == "__main__":
    main()
