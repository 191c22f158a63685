"""The twin as a dm_env environment, for testing other controllers (or a learning agent) on
exactly the runner's plant and scenarios.

`make_environment` wraps a scenario's assembled simulation (a batch of one) in a
dm_control ``control.Environment`` whose physics is the runner's own stepping core
(`dtdc_twin.simulation.Stepper`). One environment step is one control period T: the action
u(k) is held over [t_k, t_k+1) by the plant's own ``advance``, so the environment and
`dtdc_twin.simulation.run` produce the same samples. A controller stepped on the
observations reproduces the runner's ``measured`` and ``control`` series exactly.

dm_control's rendering backend is imported here: set ``MUJOCO_GL=disable`` on a headless
machine.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from dm_control.rl import control
from dm_env import specs

from dtdc_twin.assemble import assemble, spec_of
from dtdc_twin.config import ScenarioBase
from dtdc_twin.errors import DtdcError
from dtdc_twin.plant import Vector
from dtdc_twin.simulation import Simulation, Stepper


def make_environment(scenario: ScenarioBase, source: str = "scenario",
                     simulation: Simulation | None = None) -> control.Environment:
    """The environment of `scenario` (any machine); `source` names it in errors.

    `simulation` (default: ``assemble(scenario, source)``, a batch of one) gives the plant,
    sensors and reference; its controller is not used by the environment, it is the
    scenario's own law for the agent to run. Observations, actions, reward and episode end:
    see `TrackingTask`.
    """
    sim = simulation or assemble(scenario, source)
    if sim.n != 1:
        raise DtdcError(f"an environment runs one simulation, got a batch of {sim.n}")
    stepper = Stepper(sim)
    scales = spec_of(scenario).error_scales
    return control.Environment(StepperPhysics(stepper), TrackingTask(
        stepper, np.array([scales[c] for c in sim.plant.tracked_names])))


class StepperPhysics(control.Physics):
    """A `control.Physics` over the stepping core: ``set_control`` holds u, ``step``
    advances one control period, ``timestep()`` is the period T [s]."""

    def __init__(self, stepper: Stepper) -> None:
        self.stepper = stepper
        self._u = np.zeros(len(stepper.simulation.plant.input_names))

    def set_control(self, control: Vector) -> None:
        """Hold u, (p,), over the coming step."""
        self._u = np.array(control, dtype=float).reshape(self._u.shape)

    def control(self) -> Vector:
        """The held input u."""
        return self._u.copy()

    def step(self, n_sub_steps: int = 1) -> None:
        """Advance by `n_sub_steps` control periods with u held."""
        for _ in range(n_sub_steps):
            self.stepper.record(self._u[None])
            if not self.stepper.done:
                self.stepper.advance()

    def time(self) -> float:
        """t_k [s]."""
        return self.stepper.k * self.stepper.simulation.period

    def timestep(self) -> float:
        """The control period T [s]: the environment step."""
        return self.stepper.simulation.period

    def reset(self) -> None:
        """The plant back to the scenario's initial state, the sensors' noise restarted;
        u = 0."""
        self.stepper.reset()
        self._u = np.zeros_like(self._u)

    def after_reset(self) -> None:
        """Nothing: the reset leaves everything consistent."""

    def check_invalid_state(self) -> None:
        """Nothing: divergence ends the episode (see `TrackingTask`)."""


class TrackingTask(control.Task):
    """The scenario's tracking problem, sample k at t_k = k·T.

    Observation (OrderedDict, float64): ``measured``, the plant's sensors (e.g. the
    excavator's three strokes [m]) after the same seeded noise and quantization as the
    runner, sampled once per step; ``reference``, the scenario's reference input r(k) (the
    set point, or the excavator's joystick command: scenario data, not a sensor);
    ``time``, t_k [s], shape ().

    Action: u(k), (p,), held over one period, a `BoundedArray` of the plant's input range:
    joint torques [N·m] bounded by the actuators' ctrlrange (two-link arm), valve PWM in
    [−1, 1] (excavator), u in [−1e4, 1e4] (first-order plant: its ``U_LIMIT``, far beyond
    what the paper's runs use). Out-of-range actions are not rejected: the plant saturates
    them as the machine does. A non-finite action (NaN or ±inf in any channel) ends the
    episode there: that step is the last, with discount 0; the plant is not advanced with
    it, so its observation and reward are those of the current sample (finite), as the
    runner stops a run whose control is not finite (``failed``); the next step (or `reset`)
    starts afresh.

    Reward after a step, dimensionless: −Σ_i (e_i(k)/s_i)², e = tracked − desired from the
    truth (the runner's ``error``), each channel's error divided by its scale s_i, the size
    of an error that matters in that channel's unit (`MachineSpec.error_scales`: 0.01 for
    the first-order x; 0.01 rad per joint of the arm; 5 mm/s for the excavator's V_x and
    V_z, 0.05 rad/s for its Ω). Observations never contain truth.

    Episode end: at k = N (the runner's last sample) with discount 1 (a time limit), or when
    the runner would stop the run (``diverged``, ``failed``) with discount 0.
    """

    def __init__(self, stepper: Stepper, scales: Vector) -> None:
        """`scales`: s_i of the reward, one per tracked channel, in its unit."""
        self.stepper = stepper
        self.scales = np.asarray(scales, dtype=float)
        self._y = np.zeros(len(stepper.simulation.plant.sensor_names))

    def initialize_episode(self, physics: control.Physics) -> None:
        """The physics' reset already sampled y(0)."""

    def before_step(self, action: Vector, physics: control.Physics) -> None:
        physics.set_control(action)

    def after_step(self, physics: control.Physics) -> None:
        """Nothing: the physics' step sampled y(k + 1)."""

    def action_spec(self, physics: control.Physics) -> specs.BoundedArray:
        """u: (p,), named by the plant's inputs, tab-separated (as dm_control names them)."""
        plant = self.stepper.simulation.plant
        low, high = plant.u_min, plant.u_max
        return specs.BoundedArray(low.shape, np.float64, low, high,
                                  name="\t".join(plant.input_names))

    def observation_spec(self, physics: control.Physics) -> OrderedDict[str, specs.Array]:
        plant = self.stepper.simulation.plant
        shapes = {"measured": (len(plant.sensor_names),),
                  "reference": (len(plant.tracked_names),), "time": ()}
        return OrderedDict((key, specs.Array(shape, np.float64, name=key))
                           for key, shape in shapes.items())

    def get_observation(self, physics: control.Physics) -> OrderedDict[str, Vector]:
        s = self.stepper
        return OrderedDict(measured=s.logs["measured"][0, s.k].copy(),
                           reference=s.reference_input[0].copy(),
                           time=np.array(s.k * s.simulation.period))

    def get_reward(self, physics: control.Physics) -> float:
        e = self.stepper.error[0] / self.scales
        return -float(e @ e)

    def get_termination(self, physics: control.Physics) -> float | None:
        s = self.stepper
        if not s.active[0]:
            return 0.0
        return 1.0 if s.k >= s.simulation.n_samples else None
