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
- ``the path first``: while the boom stands, stick and bucket solve (V_x, V_z) alone and
  Ω is let go (`PathFirstCascade`).
- ``the edge fed forward``: the boom's identified edge shifted by c times the other
  valves' openings past their edges (`EdgeFeedForward`).
- ``planned start``: the crossing handed the command `lead` seconds ahead waits inside the
  boom's edge, or searches beyond it, before the command begins (`PlannedCascade`,
  `PrimingCrossing`).
- the boom's share of the bucket's speed on the return, |J(q)[:2, 0] q̇_0| / |V| for
  V = (−40 mm/s, 0, 0) and q̇ = J(q)⁻¹ V at the pose measured at t = 5 s: what a standing
  boom alone costs, against |V| for holding every cylinder.

Run: `.venv/bin/python benchmarks/reversal.py` (about a minute); prints, per experiment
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
from dtdc_twin.assemble import assemble, simulate, with_controller  # noqa: E402
from dtdc_twin.controllers.base import Vector  # noqa: E402
from dtdc_twin.machines.excavator.characteristic import (  # noqa: E402
    SHIPPED,
    ValveCharacteristic,
)
from dtdc_twin.machines.excavator.controllers import CylinderTDC, JoystickCascade  # noqa: E402
from dtdc_twin.machines.excavator.crossing import ASKED, DeadZoneCrossing  # noqa: E402
from dtdc_twin.machines.excavator.kinematics import (  # noqa: E402
    ExcavatorGeometry,
    jacobian,
    joint_angles,
    strokes_to_lengths,
)
from dtdc_twin.machines.excavator.levelling import LEVELLING_UNITS  # noqa: E402
from dtdc_twin.machines.excavator.model import build_model  # noqa: E402
from dtdc_twin.paths import SCENARIOS_DIR  # noqa: E402
from dtdc_twin.simulation import Simulation, run  # noqa: E402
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


def _asked(setpoint: Vector) -> Vector:
    """The direction a set point asks for, ±1, or 0 (|v_sp| ≤ `ASKED`), (n, 3)."""
    return np.where(setpoint > ASKED, 1.0, np.where(setpoint < -ASKED, -1.0, 0.0))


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
        sign = _asked(setpoint)
        moved = self.crossing & (sign == self._sign) & (self._sign * v >= self.motion_threshold)
        self._low = np.where(moved & (self._sign < 0.0), self._u, self._low)
        self._high = np.where(moved & (self._sign > 0.0), self._u, self._high)
        return super().step(v, setpoint, u_law)


class PathFirstCascade(JoystickCascade):
    """The shipped cascade, but while the boom stands (|v| below the crossing's motion
    threshold) with its set point asking, the stick and bucket solve (V_x, V_z) alone, the
    boom at its measured velocity and Ω let go."""

    def step(self, y: Vector, r: Vector) -> Vector:
        s_prev = y if self._s_prev is None else self._s_prev
        self._s_prev = y.copy()
        self._v = v = (y - s_prev) / self._period
        setpoint, status = self.joystick.step(y, r)
        eps = 1e-3  # small enough for the layer to be linear (no scaling)
        M = np.stack([self.joystick.step(y, np.tile(eps * e, (len(y), 1)))[0] / eps
                      for e in np.eye(3)], axis=2)  # L̇ = M (V_x, V_z, Ω)
        A = np.linalg.inv(M)
        loop = self.loop
        assert isinstance(loop, CylinderTDC) and loop.crossing is not None
        stands = ((np.abs(v[:, 0]) < loop.crossing.motion_threshold)
                  & (np.abs(setpoint[:, 0]) > ASKED))
        others = np.linalg.solve(A[:, :2, 1:], (r[:, :2] - A[:, :2, 0] * v[:, :1])[..., None])
        self._setpoint = setpoint.copy()
        self._setpoint[stands, 1:] = others[stands, :, 0]
        self._status = status[:, None].astype(float)
        return self.loop.step(self._v, self._setpoint)


class EdgeFeedForward(CylinderTDC):
    """The shipped loop with its servo model, but while the boom is asked to raise its
    identified Γ is shifted by c times the other valves' predicted openings past their
    identified edges (the flow they take), in the command and in the δ estimate."""

    def __init__(self, loop: CylinderTDC, c: float) -> None:
        super().__init__(loop.characteristic, loop.tdc.reference, loop.tdc.gain,
                         loop.crossing, loop.servo)
        self.c = c

    def step(self, v: Vector, setpoint: Vector) -> Vector:
        assert self.servo is not None
        self._w = self.tdc.step(v, setpoint)
        zones = self.characteristic.dead_zone()
        spool = self.servo.spool
        opening = np.maximum(0.0, np.abs(spool) - np.where(spool > 0, zones[:, 1], -zones[:, 0]))
        shift = np.zeros_like(spool)
        shift[:, 0] = np.where(setpoint[:, 0] > ASKED, self.c * opening[:, 1:].sum(axis=1), 0.0)
        u = self.characteristic.inverse(self._w) + shift
        if self.crossing is not None:
            u = self.crossing.step(v, setpoint, u)[0]
        u = self.servo.lead(u)
        self.tdc.applied(self.characteristic(self.servo.advance(u) - shift))
        return u


class PrimingCrossing(DeadZoneCrossing):
    """The shipped crossing, told `soon`, the set points of the command `lead` seconds
    ahead (by `PlannedCascade`): a cylinder asked nothing now but something soon waits
    `backoff` inside its identified edge that way or, with `search`, ramps from `margin`
    inside it at the crossing's rate until it moves and then backs off by `backoff`."""

    backoff = 0.0
    search = False

    def reset(self, n: int) -> None:
        super().reset(n)
        self.soon = np.zeros((n, 3))
        self._waiting = np.zeros((n, 3), dtype=bool)
        self._primed = np.zeros((n, 3), dtype=bool)
        self._hold = np.zeros((n, 3))

    def step(self, v: Vector, setpoint: Vector, u_law: Vector
             ) -> tuple[Vector, np.ndarray, Vector]:
        later = _asked(self.soon)
        waiting = (_asked(setpoint) == 0.0) & (later != 0.0)
        u, overridden, spool = super().step(v, setpoint, u_law)
        edge = np.where(later > 0.0, self._high, self._low)
        inner = edge - later * self.margin
        entering = waiting & ~self._waiting
        self._hold = np.where(entering, np.where(later * (self._u - inner) > 0.0, self._u,
                                                 inner), self._hold)
        if self.search:
            self._primed &= waiting
            moved = waiting & (later * v >= self.motion_threshold) & ~self._primed
            self._hold = np.where(moved, self._hold - later * self.backoff, self._hold)
            self._primed |= moved
            self._hold = np.where(waiting & ~self._primed,
                                  np.clip(self._hold + later * self.step_size, -1.0, 1.0),
                                  self._hold)
        else:
            self._hold = np.where(waiting, edge - later * self.backoff, self._hold)
        self._waiting = waiting
        self._u = u = np.where(waiting, self._hold, u)
        return u, overridden | waiting, spool


class PlannedCascade(JoystickCascade):
    """The shipped cascade, given the run's joystick commands (n, N, 3) up front: its
    crossing (a `PrimingCrossing`) is told the set points of the command `lead` [s] ahead,
    at the pose measured now."""

    def __init__(self, cascade: JoystickCascade, inputs: Vector, lead: float) -> None:
        super().__init__(cascade.joystick, cascade.loop, cascade.period)
        self.inputs, self.ahead = inputs, round(lead / cascade.period)

    def reset(self, n: int) -> None:
        super().reset(n)
        self._k = 0

    def step(self, y: Vector, r: Vector) -> Vector:
        later = self.inputs[:, min(self._k + self.ahead, self.inputs.shape[1] - 1)]
        loop = self.loop
        assert isinstance(loop, CylinderTDC) and isinstance(loop.crossing, PrimingCrossing)
        loop.crossing.soon = self.joystick.step(y, later)[0]
        self._k += 1
        return super().step(y, r)


def with_crossing(sc: scenario.ScenarioBase, kind: type[DeadZoneCrossing]
                  ) -> tuple[Simulation, DeadZoneCrossing]:
    """The scenario's simulation, its crossing replaced by one of `kind` with the same
    options; returns the simulation and the new crossing."""
    sim = assemble(sc)
    cascade = sim.controller
    assert isinstance(cascade, JoystickCascade) and isinstance(cascade.loop, CylinderTDC)
    c = sc.controller.crossing
    crossing = kind(cascade.loop.characteristic, sc.period, c.rate, c.margin,
                    c.motion_threshold, c.servo_time_constant, c.park)
    cascade.loop.crossing = crossing
    return sim, crossing


def learning(sc: scenario.ScenarioBase) -> Trajectory:
    """The scenario's run with a `LearningCrossing`."""
    return run(with_crossing(sc, LearningCrossing)[0])


def planned(sc: scenario.ScenarioBase, lead: float, backoff: float, search: bool
            ) -> Trajectory:
    """The scenario's run with a `PlannedCascade` `lead` [s] ahead and a `PrimingCrossing`."""
    sim, crossing = with_crossing(sc, PrimingCrossing)
    assert isinstance(crossing, PrimingCrossing)
    crossing.backoff, crossing.search = backoff, search
    cascade = sim.controller
    assert isinstance(cascade, JoystickCascade)
    return run(with_controller(sim, PlannedCascade(cascade, sim.inputs, lead)))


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
    """The label and the `FIGURES` of a run, each with its unit."""
    return f"{label:48s} " + "  ".join(f"{k} {metrics[k]:.2f} {LEVELLING_UNITS[k]}"
                                       for k in FIGURES)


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
    prototypes()


def prototypes() -> None:
    """The path kept first, the edge feed-forward and the planned start, on the servo
    scenarios."""
    for payload in ("0kg", "payload"):
        path = EXCAVATOR / f"levelling_dt_tdc_servo_{payload}.yaml"
        sc = scenario.load(path)
        cascade = assemble(sc).controller
        assert isinstance(cascade, JoystickCascade) and isinstance(cascade.loop, CylinderTDC)
        print(line(f"levelling_dt_tdc_servo_{payload}", dict(simulate(sc).metrics)))
        first = PathFirstCascade(cascade.joystick, cascade.loop, cascade.period)
        print(line("  + the path first while the boom stands",
                   dict(simulate(sc, controller=first).metrics)))
        for c in (0.5, 1.0):
            fed = JoystickCascade(cascade.joystick, EdgeFeedForward(cascade.loop, c),
                                  cascade.period)
            print(line(f"  + the boom's edge fed forward, c = {c}",
                       dict(simulate(sc, controller=fed).metrics)))
        for lead in (0.1, 0.2, 0.3):
            print(line(f"  + searching {lead} s ahead, backing off 0.02",
                       dict(planned(sc, lead, 0.02, search=True).metrics)))
        for backoff in (0.005, 0.01, 0.03):
            print(line(f"  + waiting {backoff} inside the edge 0.2 s ahead",
                       dict(planned(sc, 0.2, backoff, search=False).metrics)))
        for rate in (0.5, 0.75, 1.0, 1.5):
            fast_boom = scenario.load(path, ["controller.error_poles=[[0.3], [0.61], [0.61]]",
                                             f"controller.crossing.rate={rate}"])
            print(line(f"  + waiting, boom error pole 0.3, rate {rate} /s",
                       dict(planned(fast_boom, 0.2, 0.005, search=False).metrics)))


if __name__ == "__main__":
    main()
