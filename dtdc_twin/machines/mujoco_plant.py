"""What the MuJoCo machines share: n simulations of one model in a `mujoco.batch.Batch`.

A control sample is held with the batch's `step(nstep=…)` (the same state as nstep calls
of `mj_step`, simulation by simulation, on a thread pool). A period is cut into update
chunks, where the machine updates its actuator models (the excavator's hydraulics) and the
analog sensor low-pass is integrated; an event (a payload picked up or dropped) falling
inside a chunk splits the stepping there, not the updates, so that no simulation's
trajectory depends on the others' events.

A simulation that MuJoCo finds unstable (a NaN, infinite or huge acceleration, position,
velocity or control: MuJoCo then resets it) measures NaN from then on, which ends its run
as diverged (`dtdc_twin.simulation.Stepper`); MuJoCo's warnings are collected here instead
of being printed and written to a MUJOCO_LOG.TXT in the working folder.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import batch as mj_batch
from numpy.typing import NDArray

from dtdc_twin.errors import ParameterError
from dtdc_twin.plant import Vector

#: MuJoCo's warning messages of this process, in order (see the module's docstring).
WARNINGS: list[str] = []
mujoco.set_mju_user_warning(WARNINGS.append)
#: The warnings that mean a simulation is unstable.
_UNSTABLE = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
             mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADCTRL)


@dataclass(frozen=True)
class Event:
    """Something that happens to one simulation at `time` [s]: ``apply(batch, i)`` changes
    simulation i (e.g. its payload mass, then ``batch.set_const(ids=[i])``)."""

    time: float
    apply: Callable[[mj_batch.Batch, int], None]


def steps_per_period(model: mujoco.MjModel, period: float) -> int:
    """nstep = period / timestep, refused unless it is an integer (dm_control's rule)."""
    ratio = period / model.opt.timestep
    nstep = round(ratio)
    if nstep < 1 or abs(ratio - nstep) > 1e-6 * ratio:
        raise ParameterError("period", f"{period} s is not an integer multiple of the "
                             f"physics timestep {model.opt.timestep} s")
    return nstep


def threads(n: int) -> int:
    """Threads of a batch of n simulations: one per CPU, at most one per simulation; the
    ``DTDC_TWIN_THREADS`` environment variable caps it (sweep workers set it to 1)."""
    cap = int(os.environ.get("DTDC_TWIN_THREADS", "0") or 0) or os.cpu_count() or 1
    return max(1, min(n, cap))


class MujocoPlant:
    """Base of the MuJoCo machines. Subclasses set the initial state in `_initial_state`,
    turn u into ctrl in `_apply` / `_before_chunk`, and define the sensor and truth
    channels; `measured_joints` names the joints whose positions the sensors measure (the
    machines' position sensors are MJCF ``jointpos`` sensors: hinge angles, cylinder
    strokes).

    Args:
      model: the compiled model (shared by the simulations; per-simulation fields in the
        batch).
      n: number of simulations.
      period: control period [s], an integer multiple of the model's timestep.
      measured_joints: MJCF names of the measured joints, in sensor_names order.
      filter_time_constant: τ_f [s] of the analog low-pass before sampling, None for none.
      events: per simulation, the things that happen to it during the run.
      substeps: update chunks per period (dividing its physics steps).
    """

    def __init__(self, model: mujoco.MjModel, n: int, period: float,
                 measured_joints: Sequence[str], filter_time_constant: float | None,
                 events: Sequence[Sequence[Event]] = (), substeps: int = 1) -> None:
        self.model = model
        self.n = n
        self.period = period
        self.nstep = steps_per_period(model, period)
        if substeps < 1 or self.nstep % substeps:
            raise ParameterError("substeps", f"{substeps} updates per period must divide the "
                                 f"{self.nstep} physics steps of a period")
        chunk = self.nstep // substeps
        self.filter_time_constant = filter_time_constant
        if filter_time_constant is not None:  # ≤ τ_f/10: the held-input discretization is exact
            chunk = max(1, min(chunk, math.floor(filter_time_constant / 10
                                                 / model.opt.timestep)))
        self._chunks = [min(chunk, self.nstep - start) for start in range(0, self.nstep, chunk)]
        self.batch = mj_batch.Batch(model, nsim=n, nthread=threads(n))
        self.qpos = self.batch.bind("qpos")
        self.qvel = self.batch.bind("qvel")
        self.ctrl = self.batch.bind("ctrl")
        self.xpos = self.batch.bind("xpos")
        self.xquat = self.batch.bind("xquat")
        self._measured = np.array([model.joint(j).qposadr[0] for j in measured_joints])
        joints = [model.joint(j).id for j in measured_joints]
        limited = model.jnt_limited[joints].astype(bool)
        self.y_min = np.where(limited, model.jnt_range[joints, 0], -np.inf)
        self.y_max = np.where(limited, model.jnt_range[joints, 1], np.inf)
        self.events = [sorted(e, key=lambda event: event.time) for e in events] or [[]] * n
        self._body_mass = model.body_mass.copy()

    # -- subclass interface -------------------------------------------------------------

    def _initial_state(self) -> None:
        """Write every simulation's initial state (qpos, act, …) into the batch."""
        raise NotImplementedError

    def _apply(self, u: Vector) -> None:
        """Take the inputs u (n, p), held over the coming period (default: into ctrl)."""
        self.ctrl[:] = u

    def _before_chunk(self, steps: int) -> None:
        """Called before each update chunk of `steps` physics steps, starting at
        `chunk_time` [s]."""

    # -- Plant ---------------------------------------------------------------------------

    def reset(self) -> None:
        b = self.batch
        b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        if b.expanded("body_mass") is not None:
            b.expand("body_mass")[:] = self._body_mass
        self._set_masses()
        b.set_const()
        self._initial_state()
        b.forward()
        self.step_count = 0
        self.chunk_time = 0.0
        self._pending = [list(e) for e in self.events]
        self._any_pending = any(self._pending)
        self._apply_due_events(0)
        self.unstable = np.zeros(self.n, dtype=bool)
        self._warnings_seen = len(WARNINGS)
        self._filtered = self._raw_measurement()

    def _set_masses(self) -> None:
        """Write per-simulation model masses (e.g. payloads) before `set_const`."""

    def advance(self, u: Vector, active: NDArray[np.bool_]) -> None:
        b, dt = self.batch, self.model.opt.timestep
        ids = None if active.all() else np.flatnonzero(active)
        self._apply(u)
        start, end = self.step_count, self.step_count + self.nstep
        for steps in self._chunks:
            self.chunk_time = start * dt
            self._before_chunk(steps)
            stop = start + steps
            for cut in self._event_steps(start, stop):
                stage = mujoco.mjtStage.mjSTAGE_ACC if cut == end else 0
                b.step(ids, nstep=cut - start, stage=stage)
                start = cut
                self._apply_due_events(cut)
            if self.filter_time_constant is not None:
                alpha = 1.0 - math.exp(-steps * dt / self.filter_time_constant)
                self._filtered = self._filtered + alpha * (self._raw_measurement()
                                                           - self._filtered)
        self.step_count = end
        if len(WARNINGS) > self._warnings_seen:  # rare: find the simulations concerned
            self._warnings_seen = len(WARNINGS)
            for i in np.flatnonzero(~self.unstable):
                warning = b.get_data(int(i)).warning
                self.unstable[i] = any(warning[w].number > 0 for w in _UNSTABLE)

    @property
    def time(self) -> float:
        """Simulated time of the running simulations [s]."""
        return self.step_count * self.model.opt.timestep

    def _event_steps(self, start: int, stop: int) -> list[int]:
        """The physics steps in (start, stop] where a pending event falls, and stop."""
        if not self._any_pending:
            return [stop]
        dt = self.model.opt.timestep
        cuts = {round(e.time / dt) for pending in self._pending for e in pending}
        return sorted({c for c in cuts if start < c < stop} | {stop})

    def _apply_due_events(self, step: int) -> None:
        """Apply the events whose time falls at or before physics step `step`; the changed
        simulations' derived quantities are recomputed."""
        if not self._any_pending:
            return
        dt, changed = self.model.opt.timestep, []
        for i, pending in enumerate(self._pending):
            while pending and round(pending[0].time / dt) <= step:
                pending.pop(0).apply(self.batch, i)
                changed.append(i)
        self._any_pending = any(self._pending)
        if changed:
            self.batch.forward(ids=np.array(changed))

    def measure(self) -> Vector:
        y = self._raw_measurement() if self.filter_time_constant is None else \
            self._filtered.copy()
        return np.where(self.unstable[:, None], np.nan, y) if self.unstable.any() else y

    def _raw_measurement(self) -> Vector:
        """The measured joint positions now, (n, ny) (the jointpos sensors' values)."""
        return self.qpos[:, self._measured]

    def body_poses(self) -> Vector | None:
        """Pose of every body: (n, nbody, 7), position [m] then quaternion (w, x, y, z)."""
        return np.concatenate([self.xpos, self.xquat], axis=2)
