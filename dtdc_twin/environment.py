"""The twin as a dm_env environment, for testing other controllers (or a learning agent) on
exactly the runner's plant and scenarios.

`make_environment` wraps a scenario's assembled plant in a dm_control
``control.Environment``. One environment step is one control period T: the action u(k) is
held over [t_k, t_k+1) by the plant's own ``advance`` (RK4 for the first-order plant,
``mj_step`` chunks with the hydraulics in between for the excavator), so the environment
and `dtdc_twin.runner.run` produce the same samples. A controller stepped on the
observations, ``u = controller.step(obs["measured"], obs["reference"])``, reproduces the
runner's ``measured`` and ``control`` series exactly.

dm_control's rendering backend is imported here: set ``MUJOCO_GL=disable`` on a headless
machine (or ``egl`` to render).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Protocol

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_env import specs

from dtdc_twin.assemble import Assembly, assemble, reference_inputs
from dtdc_twin.machines.mujoco_plant import MujocoPlant
from dtdc_twin.plant import Plant, Vector
from dtdc_twin.runner import desired_output, diverged, sample_times
from dtdc_twin.scenario import Scenario
from dtdc_twin.sensors import SampledSensor


def make_environment(scenario: Scenario, source: str = "scenario",
                     assembly: Assembly | None = None) -> control.Environment:
    """The environment of `scenario` (any plant kind); `source` names it in errors.

    `assembly` (default: ``assemble(scenario, source)``) gives the plant and reference; its
    controller is not used by the environment, it is the scenario's own law for the agent
    to run. Observations, actions, reward and episode end: see `TrackingTask`.
    """
    parts = assembly or assemble(scenario, source)
    plant = parts.plant
    physics: control.Physics = (MujocoPlantPhysics(plant) if isinstance(plant, MujocoPlant)
                                else PlantPhysics(plant, scenario.period))
    return control.Environment(physics, TrackingTask(scenario, parts))


class _HeldInputStepping:
    """Physics methods that drive a `Plant`: ``set_control`` holds u, ``step`` advances the
    plant by whole control periods, ``timestep()`` is the period T [s]."""

    plant: Plant
    period: float
    _u: Vector

    def _bind(self, plant: Plant, period: float) -> None:
        self.plant, self.period = plant, period
        self._u = np.zeros(len(plant.input_names))

    def set_control(self, control: Vector) -> None:
        """Hold u, (len(plant.input_names),), over the coming steps."""
        self._u = np.array(control, dtype=float).reshape(len(self.plant.input_names))

    def control(self) -> Vector:
        """The held input u (not the MuJoCo ctrl: for the excavator those are rod speeds)."""
        return self._u.copy()

    def step(self, n_sub_steps: int = 1) -> None:
        """Advance the plant by `n_sub_steps` control periods with u held."""
        for _ in range(n_sub_steps):
            self.plant.advance(self._u, self.period)

    def time(self) -> float:
        """Simulated time [s] (the plant's clock)."""
        return self.plant.time

    def timestep(self) -> float:
        """The control period T [s]: the environment step."""
        return self.period

    def reset(self) -> None:
        """The plant back to the scenario's initial state; u = 0."""
        self.plant.reset()
        self._u = np.zeros(len(self.plant.input_names))

    def after_reset(self) -> None:
        """Nothing: the plant's reset leaves it consistent (``mj_forward`` done)."""


class PlantPhysics(_HeldInputStepping, control.Physics):
    """A `control.Physics` over any `Plant` (the first-order plant has no MuJoCo model).

    Args:
      plant: the truth model, owned by the physics from now on.
      period: control period T [s], one environment step.
    """

    def __init__(self, plant: Plant, period: float) -> None:
        self._bind(plant, period)


class _MujocoModelPlant(Plant, Protocol):
    """A `Plant` simulated by MuJoCo (a `MujocoPlant`): its data and control period [s]."""

    data: mujoco.MjData
    period: float


class MujocoPlantPhysics(_HeldInputStepping, dm_mujoco.Physics):
    """A ``dm_control.mujoco.Physics`` sharing a MuJoCo plant's ``MjModel``/``MjData``.

    Named indexing (``physics.named.data.qpos``) and ``render()`` read the plant's live
    state; stepping and resetting go through the plant (its ``advance``/``reset``, with its
    events, sensor filter and hydraulics), not dm_control's ``mj_step``, so MuJoCo warnings
    are not raised as ``PhysicsError`` (as in the runner) and ``legacy_step`` has no
    effect. Do not write the state (``set_state``, ``reset_context`` edits): the plant's own
    states (servos, filter, pending events) would not follow.

    Args:
      plant: the MuJoCo plant, owned by the physics from now on; T is its period.
    """

    def __init__(self, plant: _MujocoModelPlant) -> None:
        self._bind(plant, plant.period)
        super().__init__(wrapper.MjData(plant.data))


class TrackingTask(control.Task):
    """The scenario's tracking problem, sample k at t_k = k·T.

    Observation (OrderedDict, float64): ``measured``, the plant's sensors
    (``plant.sensor_names``, e.g. the excavator's three strokes [m]) after the same seeded
    `SampledSensor` noise and quantization as the runner, sampled once per step;
    ``reference``, the scenario's reference input r(k) (``plant.tracked_names``: the set
    point, or the excavator's joystick command), given so that a tracking controller has
    its set point (it is scenario data, not a sensor); ``time``, t_k [s], shape ().

    Action: u(k), (len(plant.input_names),), held over one period: joint torques [N·m]
    bounded by the actuators' ctrlrange (two-link arm), valve PWM in [−1, 1] (excavator),
    unbounded (first-order plant). Out-of-range actions are not rejected: the plant
    saturates them as the machine does (MuJoCo's ctrlrange clamp, the PWM clip).

    Reward after a step: −‖e(k)‖², e = tracked − desired from the truth (the runner's
    ``error``: the reference model driven by the same inputs from the initial state), in
    the tracked quantities' units squared, summed over channels. Observations never
    contain truth.

    Episode end: at k = ``scenario.n_samples`` (the runner's last sample) with discount 1
    (a time limit), or when the runner would stop as ``diverged`` (|e| beyond
    ``metrics.max_abs_error``, or a non-finite state) with discount 0; the end is decided
    here rather than by ``control.Environment``'s ``time_limit``, whose float ratio
    duration/T may miss the runner's sample count by one. Divergence is checked after
    each step, not at reset.

    Args:
      scenario: the validated scenario (period, duration, inputs, sensors, seed, metrics).
      assembly: its plant and reference, the plant shared with the environment's physics.
    """

    def __init__(self, scenario: Scenario, assembly: Assembly) -> None:
        self.plant, self.reference = assembly.plant, assembly.reference
        self.n_samples = scenario.n_samples
        self.max_abs_error = scenario.metrics.max_abs_error
        self.sensor = SampledSensor(scenario.sensors.noise_std, scenario.sensors.quantization,
                                    scenario.seed)
        self._t = sample_times(scenario)
        self._r = reference_inputs(scenario, self.plant, self._t)
        self._k = 0

    def initialize_episode(self, physics: control.Physics) -> None:
        """Restart the sensor noise and the desired trajectory from the reset plant."""
        self.sensor.reset()
        self._desired = desired_output(self.reference, self.plant, self._r)
        self._k = 0
        self._sample()

    def before_step(self, action: Vector, physics: control.Physics) -> None:
        physics.set_control(action)

    def after_step(self, physics: control.Physics) -> None:
        self._k += 1
        self._sample()

    def _sample(self) -> None:
        """Sample the sensors and the true error at t_k (in the runner's order)."""
        self._y = self.sensor.sample(self.plant.measure())
        self._error = self.plant.tracked() - self._desired[self._k]

    def action_spec(self, physics: control.Physics) -> specs.BoundedArray:
        """u: (p,), named by the plant's inputs, tab-separated (as dm_control names them)."""
        low, high = self.plant.u_min, self.plant.u_max
        return specs.BoundedArray(low.shape, np.float64, low, high,
                                  name="\t".join(self.plant.input_names))

    def observation_spec(self, physics: control.Physics) -> OrderedDict[str, specs.Array]:
        shapes = {"measured": (len(self.plant.sensor_names),),
                  "reference": (len(self.plant.tracked_names),), "time": ()}
        return OrderedDict((key, specs.Array(shape, np.float64, name=key))
                           for key, shape in shapes.items())

    def get_observation(self, physics: control.Physics) -> OrderedDict[str, Vector]:
        return OrderedDict(measured=self._y.copy(), reference=self._r[self._k].copy(),
                           time=np.array(self._t[self._k]))

    def get_reward(self, physics: control.Physics) -> float:
        return -float(self._error @ self._error)

    def get_termination(self, physics: control.Physics) -> float | None:
        if diverged(self._error, self.max_abs_error):
            return 0.0
        return 1.0 if self._k >= self.n_samples else None
