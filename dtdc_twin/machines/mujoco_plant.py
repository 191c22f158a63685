"""What the MuJoCo plants share: a compiled model stepped `nstep` physics steps per sample.

A control sample is held with `mj_step(m, d, nstep)`. When the scenario asks for an analog
low-pass on the sensors, or an event (a payload picked up or dropped) falls inside a sample,
the sample is stepped in chunks and the filter integrated between them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from dtdc_twin.plant import Vector


@dataclass(frozen=True)
class Event:
    """Something that happens to the plant at `time` [s] (e.g. a payload change)."""

    time: float
    apply: Callable[[mujoco.MjModel, mujoco.MjData], None]


def steps_per_period(model: mujoco.MjModel, period: float) -> int:
    """nstep = period / timestep, refused unless it is an integer (dm_control's rule)."""
    ratio = period / model.opt.timestep
    nstep = round(ratio)
    if nstep < 1 or abs(ratio - nstep) > 1e-6 * ratio:
        raise ValueError(f"period {period} s is not an integer multiple of the physics "
                         f"timestep {model.opt.timestep} s")
    return nstep


class MujocoPlant:
    """Base of the MuJoCo plants. Subclasses set the ctrl from u in `_apply` and define the
    sensor and truth channels; `measured_sensors` names the MJCF sensors the controller gets
    (position-stage sensors: jointpos of hinges and cylinder slides).

    Args:
      model: the compiled model (owned by the plant: events may change it).
      period: control period [s], an integer multiple of the model's timestep.
      measured_sensors: MJCF names of the measured sensors, in sensor_names order.
      filter_time_constant: τ_f [s] of the analog low-pass before sampling, None for none.
      events: things that happen during the run, applied at the physics step at their time.
      max_chunk: most physics steps between two calls of `_before_chunk` (None: a period).
    """

    def __init__(self, model: mujoco.MjModel, period: float, measured_sensors: Sequence[str],
                 filter_time_constant: float | None, events: Sequence[Event] = (),
                 max_chunk: int | None = None) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.period = period
        self.nstep = steps_per_period(model, period)
        self.filter_time_constant = filter_time_constant
        self.events = sorted(events, key=lambda e: e.time)
        self._sensor_index = np.concatenate([
            np.arange(model.sensor_adr[i], model.sensor_adr[i] + model.sensor_dim[i])
            for i in (model.sensor(name).id for name in measured_sensors)])
        self._initial_model = (model.body_mass.copy(), model.body_inertia.copy())
        # filter chunk: ≤ τ_f/10 so that the held-input discretization is accurate
        self._chunk = self.nstep if filter_time_constant is None else max(
            1, min(self.nstep, math.floor(filter_time_constant / 10 / model.opt.timestep)))
        self._chunk = min(self._chunk, max_chunk or self.nstep)

    # -- subclass interface -------------------------------------------------------------

    def _initial_state(self) -> None:
        """Put `self.data` at the scenario's initial state (qpos, act, …)."""
        raise NotImplementedError

    def _apply(self, u: Vector) -> None:
        """Take the input u, held over the coming period (default: into `data.ctrl`)."""
        self.data.ctrl[:] = u

    def _before_chunk(self, n: int) -> None:
        """Called before each chunk of n physics steps (e.g. to update actuator models)."""

    # -- Plant ---------------------------------------------------------------------------

    def reset(self) -> None:
        self.model.body_mass[:], self.model.body_inertia[:] = self._initial_model
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_setConst(self.model, self.data)
        self._initial_state()
        mujoco.mj_forward(self.model, self.data)
        self.time = 0.0
        self._pending = list(self.events)
        self._apply_due_events(0)
        self._filtered = self._raw_measurement()

    def advance(self, u: Vector, duration: float) -> None:
        m, d = self.model, self.data
        self._apply(u)
        steps = round(duration / m.opt.timestep)
        k0 = round(self.time / m.opt.timestep)
        done = 0
        while done < steps:
            n = min(self._chunk, steps - done)
            if self._pending:
                n = min(n, round(self._pending[0].time / m.opt.timestep) - (k0 + done))
            self._before_chunk(n)
            mujoco.mj_step(m, d, n)
            done += n
            if self.filter_time_constant is not None:
                alpha = 1.0 - math.exp(-n * m.opt.timestep / self.filter_time_constant)
                self._filtered = self._filtered + alpha * (self._raw_measurement()
                                                           - self._filtered)
            self._apply_due_events(k0 + done)
        mujoco.mj_forward(m, d)
        self.time += duration

    def _apply_due_events(self, step: int) -> None:
        """Apply the events whose time falls at or before physics step `step`."""
        while self._pending and round(self._pending[0].time / self.model.opt.timestep) <= step:
            self._pending.pop(0).apply(self.model, self.data)

    def measure(self) -> Vector:
        if self.filter_time_constant is None:
            return self._raw_measurement()
        return self._filtered.copy()

    def _raw_measurement(self) -> Vector:
        """The measured sensors now, consistent with qpos (position stage recomputed)."""
        mujoco.mj_fwdPosition(self.model, self.data)
        mujoco.mj_sensorPos(self.model, self.data)
        return self.data.sensordata[self._sensor_index].copy()

    def body_poses(self) -> Vector:
        """Pose of every body: (nbody, 7), position [m] then quaternion (w, x, y, z)."""
        return np.concatenate([self.data.xpos, self.data.xquat], axis=1)
