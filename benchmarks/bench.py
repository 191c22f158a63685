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
µs per sample. Run: `.venv/bin/python benchmarks/bench.py [--repeat 3]`.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from dtdc_twin import recording, scenario
from dtdc_twin.assemble import assemble
from dtdc_twin.cli import versions
from dtdc_twin.controllers.cylinder import JoystickCascade
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.runner import run

SCENARIOS = [
    "first_order/fig2_dt_tdc_T004.yaml",
    "two_link/fig5_dt_tdc_300kg.yaml",
    "two_link/steps_pid_300kg.yaml",
    "excavator/levelling_dt_tdc_0kg.yaml",
    "excavator/digging_dt_tdc.yaml",
]


def best(f, repeat: int) -> float:  # type: ignore[no-untyped-def]
    """Smallest wall time [s] of `repeat` calls of f()."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return min(times)


def cli_rtf(path: Path, duration: float, repeat: int) -> float:
    cli = Path(sys.executable).parent / "dtdc-twin"
    with tempfile.TemporaryDirectory() as tmp:
        wall = best(lambda: subprocess.run(
            [str(cli), "run", str(path), "--out", f"{tmp}/run.rrd"], check=True,
            capture_output=True), repeat)
    return duration / wall


def bare_mj_step(model: mujoco.MjModel, steps: int, repeat: int) -> float:
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    data.ctrl[:] = 0.0
    return best(lambda: mujoco.mj_step(model, data, steps), repeat)


def controller_us(sc: scenario.Scenario, measured: np.ndarray, inputs: np.ndarray,
                  controller: object, repeat: int) -> float:
    def replay() -> None:
        controller.reset()  # type: ignore[attr-defined]
        for y, r in zip(measured, inputs, strict=True):
            controller.step(y, r)  # type: ignore[attr-defined]
    return best(replay, repeat) / len(measured) * 1e6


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
        path = SCENARIOS_DIR / name
        sc = scenario.load(path)
        parts = assemble(sc, str(path))
        tr = run(sc, str(path), parts)
        n = len(tr.t)
        loop = min([tr.wall_time] + [run(sc, str(path), assemble(sc, str(path))).wall_time
                                      for _ in range(args.repeat - 1)])
        model = getattr(parts.plant, "model", None)
        if model is not None:
            steps = round(sc.duration / model.opt.timestep)
            bare = bare_mj_step(model, steps, args.repeat)
            overhead, bare_us = f"{loop / bare:9.2f}", f"{bare / n * 1e6:8.1f}"
        else:
            overhead, bare_us = f"{'-':>9}", f"{'-':>8}"
        ctrl = controller_us(sc, tr["measured"], tr["input"], parts.controller, args.repeat)
        with tempfile.TemporaryDirectory() as tmp:
            content = recording.RecordingContent(sc.name, scenario.dump(sc), versions(),
                                                 views=getattr(parts.plant, "views",
                                                               recording.DEFAULT_VIEWS),
                                                 model=model)
            rrd = Path(tmp) / "run.rrd"
            rec = best(lambda: recording.write(tr, content, rrd), args.repeat)
            size = rrd.stat().st_size / 1024
        rtf = cli_rtf(path, sc.duration, args.repeat)
        print(f"{name:<40} {rtf:8.1f} {overhead} {loop / n * 1e6:8.1f} {bare_us} "
              f"{ctrl:8.1f} {rec / n * 1e6:9.1f} {size:8.0f}")
        if isinstance(parts.controller, JoystickCascade):
            cascade = parts.controller
            velocity = np.diff(tr["measured"], axis=0, prepend=tr["measured"][:1]) / sc.period
            setpoints = tr["controller/setpoint"]
            extra["per-cylinder DT-TDC loop"] = controller_us(
                sc, velocity, setpoints, cascade.loop, args.repeat)

            class Layer:
                def reset(self) -> None: ...

                def step(self, y: np.ndarray, r: np.ndarray) -> None:
                    cascade.joystick.step(y, r)
            extra["joystick layer"] = controller_us(sc, tr["measured"], tr["input"], Layer(),
                                                    args.repeat)
        elif "two_link" in name and "dt_tdc" in name:
            extra["DT-TDC manipulator form"] = ctrl
    print()
    for label, us in extra.items():
        print(f"{label:<40} {us:8.1f} us/sample")


if __name__ == "__main__":
    main()
