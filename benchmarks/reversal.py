"""The levelling pass's reversal: the experiments of the README that were measured and not
kept as options, each against the variant it changes.

- ``hold``: coordination in the joystick layer, the others' set points held at 0 while
  the boom crosses its dead zone (`HoldingCascade`, a subclass of the shipped cascade):
  with the others held the boom starts nearer its identified edge, but starts them later
  and, when the stick then opens, the supply pressure it needs falls away.
- ``flat boom``: the identified Γ with the boom's raising branch at a third of its
  velocities, the slope the boom shows starting under load in the return pose: evidence
  that Γ's slope there, not the servo, limits the ramp-up after the start.
- ``learning``: the command at which a cylinder was seen to start (the one of the sample
  before its first measured motion) replaces the identified edge for its next start in that
  direction (`LearningCrossing`, a subclass of the shipped crossing); the first start each
  way, the only one of a single out-and-back pass, uses the identified edge, so it shows on
  two passes only.
- the boom's share of the bucket's speed on the return, |J(q)[:2, 0] q̇_0| / |V| for
  V = (−40 mm/s, 0, 0) and q̇ = J(q)⁻¹ V at the pose measured at t = 5 s: what a standing
  boom alone costs, against |V| for holding every cylinder.

Run: `.venv/bin/python benchmarks/reversal.py` (a dozen seconds); prints, per experiment
and payload, the levelling figures (`levelling.LEVELLING_UNITS`), the boom's share, and two
traces: the held 0 kg run with the crossing around the return's start, and the 0.2 kg
servo variant on two passes with the learning crossing around the second return's
start (boom spool, boom and stick velocities, supply pressure, from the truth).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dtdc_twin import scenario  # noqa: E402
from dtdc_twin.assemble import assemble, simulate  # noqa: E402
from dtdc_twin.controllers.base import Vector  # noqa: E402
from dtdc_twin.machines.excavator.characteristic import (  # noqa: E402
    SHIPPED,
    ValveCharacteristic,
)
from dtdc_twin.machines.excavator.controllers import CylinderTDC, JoystickCascade  # noqa: E402
from dtdc_twin.machines.excavator.crossing import DeadZoneCrossing  # noqa: E402
from dtdc_twin.machines.excavator.kinematics import (  # noqa: E402
    ExcavatorGeometry,
    jacobian,
    joint_angles,
    strokes_to_lengths,
)
from dtdc_twin.machines.excavator.model import build_model  # noqa: E402
from dtdc_twin.paths import SCENARIOS_DIR  # noqa: E402
from dtdc_twin.simulation import run  # noqa: E402
from dtdc_twin.trajectory import Trajectory  # noqa: E402

EXCAVATOR = SCENARIOS_DIR / "excavator"
#: Two out-and-back passes of the levelling command.
TWICE = ["inputs.vx.times=[0, 1, 1.5, 3.5, 4, 5, 5.5, 7.5, 8, 9, 9.5, 11.5, 12, 13, 13.5, "
         "15.5, 16]",
         "inputs.vx.values=[0, 0, 0.04, 0.04, 0, 0, -0.04, -0.04, 0, 0, 0.04, 0.04, 0, 0, "
         "-0.04, -0.04, 0]", "duration=17"]
FIGURES = ("peak_reversal_speed_error_ratio", "peak_plateau_speed_error",
           "rms_plateau_speed_error", "peak_stroke_height_error",
           "peak_stroke_bucket_angle_drift")


class HoldingCascade(JoystickCascade):
    """The shipped cascade, but while the boom crosses its dead zone (the crossing's state
    at the previous sample) the stick's and bucket's set points are 0."""

    def step(self, y: Vector, r: Vector) -> Vector:
        """u(k), (n, 3), as `JoystickCascade.step`, with the others held."""
        loop = self.loop
        assert isinstance(loop, CylinderTDC) and loop.crossing is not None
        boom_crossing = loop.crossing.crossing[:, :1].copy()
        s_prev = y if self._s_prev is None else self._s_prev
        self._s_prev = y.copy()
        self._v = (y - s_prev) / self._period
        setpoint, status = self.joystick.step(y, r)
        self._setpoint = np.where(boom_crossing & (np.arange(3) > 0), 0.0, setpoint)
        self._status = status[:, None].astype(float)
        return self.loop.step(self._v, self._setpoint)


class LearningCrossing(DeadZoneCrossing):
    """The shipped crossing, but a start uses the edge where the last start that way was
    seen: per simulation and cylinder, the command of the sample before the motion."""

    def reset(self, n: int) -> None:
        super().reset(n)
        zones = self.characteristic.dead_zone()
        self._low, self._high = (np.repeat(zones[None, :, j], n, axis=0) for j in (0, 1))

    def step(self, v: Vector, setpoint: Vector, u_law: Vector
             ) -> tuple[Vector, np.ndarray, Vector]:
        sign = np.where(setpoint > 2e-4, 1.0, np.where(setpoint < -2e-4, -1.0, 0.0))
        moved = self.crossing & (sign == self._sign) & (self._sign * v >= self.motion_threshold)
        self._low = np.where(moved & (self._sign < 0.0), self._u, self._low)
        self._high = np.where(moved & (self._sign > 0.0), self._u, self._high)
        return super().step(v, setpoint, u_law)


def learning(sc: scenario.ScenarioBase) -> Trajectory:
    """The scenario's run with its crossing replaced by a `LearningCrossing`."""
    sim = assemble(sc)
    cascade = sim.controller
    assert isinstance(cascade, JoystickCascade) and isinstance(cascade.loop, CylinderTDC)
    c = sc.controller.crossing
    cascade.loop.crossing = LearningCrossing(cascade.loop.characteristic, sc.period, c.rate,
                                             c.margin, c.motion_threshold,
                                             c.servo_time_constant, c.park)
    return run(sim)


def flat_boom(path: Path) -> Path:
    """Γ with the boom's positive velocities divided by 3, written to `path`."""
    shipped = ValveCharacteristic.load(SHIPPED)
    v = shipped.v.copy()
    v[:, 0] = np.where(v[:, 0] > 0.0, v[:, 0] / 3.0, v[:, 0])
    ValveCharacteristic(shipped.u.copy(), v).save(path)
    return path


def boom_share(strokes: Vector) -> float:
    """The boom's part of a (−40 mm/s, 0) bucket velocity at measured strokes (3,) [m],
    as a fraction of its speed."""
    geometry = ExcavatorGeometry.from_model(build_model())
    q = joint_angles(geometry, strokes_to_lengths(geometry, strokes[None, :]))
    J = jacobian(geometry, q)[0]
    qdot = np.linalg.solve(J, np.array([-0.04, 0.0, 0.0]))
    return float(np.hypot(*(J[:2, 0] * qdot[0])) / 0.04)


def trace(label: str, run: Trajectory, start: float, end: float) -> None:
    """Every other sample between start and end [s]: boom spool [-], boom and stick
    velocities and their set points [mm/s], supply pressure [bar]."""
    print(label)
    spool, v = run["truth/spool"], 1e3 * run["truth/cylinder_velocity"]
    sp, supply = 1e3 * run["controller/setpoint"], run["truth/pressure"][:, 0] / 1e5
    for k in np.flatnonzero((run.t >= start) & (run.t <= end))[::2]:
        print(f"  t {run.t[k]:.2f} s  boom spool {spool[k, 0]:+.2f}  boom {v[k, 0]:+5.1f} "
              f"(set {sp[k, 0]:+5.1f})  stick {v[k, 1]:+5.1f} (set {sp[k, 1]:+5.1f}) mm/s  "
              f"supply {supply[k]:.2f} bar")


def line(label: str, metrics: dict[str, float]) -> str:
    return f"{label:48s} " + "  ".join(f"{k} {metrics[k]:.2f}" for k in FIGURES)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        flat = flat_boom(Path(tmp) / "flat_boom.csv")
        for stem in ("levelling_dt_tdc_crossing", "levelling_dt_tdc_servo"):
            for payload in ("0kg", "payload"):
                path = EXCAVATOR / f"{stem}_{payload}.yaml"
                sc = scenario.load(path)
                print(line(f"{stem}_{payload}", dict(simulate(sc).metrics)))
                parts = assemble(sc).controller
                assert isinstance(parts, JoystickCascade)
                held = HoldingCascade(parts.joystick, parts.loop, parts.period)
                print(line("  + the others held while the boom crosses",
                           dict(simulate(sc, controller=held).metrics)))
                flattened = scenario.load(path, [f"controller.characteristic={flat}"])
                print(line("  + the boom's raising Γ at a third",
                           dict(simulate(flattened).metrics)))
        run = simulate(scenario.load(EXCAVATOR / "levelling_dt_tdc_servo_0kg.yaml"))
        k = int(np.searchsorted(run.t, 5.0))
        print(f"the boom's share of the return's bucket speed at t = {run.t[k]:.2f} s: "
              f"{100 * boom_share(run['measured'][k]):.0f} %")
        sc = scenario.load(EXCAVATOR / "levelling_dt_tdc_crossing_0kg.yaml")
        parts = assemble(sc).controller
        assert isinstance(parts, JoystickCascade)
        trace("held, crossing, 0 kg:", simulate(sc, controller=HoldingCascade(
            parts.joystick, parts.loop, parts.period)), 5.0, 5.6)
        for payload in ("0kg", "payload"):
            twice = scenario.load(EXCAVATOR / f"levelling_dt_tdc_servo_{payload}.yaml", TWICE)
            print(line(f"levelling_dt_tdc_servo_{payload}, two passes",
                       dict(simulate(twice).metrics)))
            learnt = learning(twice)
            print(line("  + learning the edges", dict(learnt.metrics)))
        trace("learning, servo model, 0.2 kg, two passes:", learnt, 13.0, 13.3)


if __name__ == "__main__":
    main()
