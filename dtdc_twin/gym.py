"""The twin as Gymnasium environments, on the runner's stepping core.

Importing this module registers one environment per machine::

    import gymnasium
    import dtdc_twin.gym  # registers the ids below
    env = gymnasium.make("dtdc_twin/TwoLink-v0",
                         scenario="scenarios/two_link/fig5_dt_tdc_300kg.yaml")

(``gymnasium.make("dtdc_twin.gym:dtdc_twin/TwoLink-v0")`` imports it by itself). The ids
are ``dtdc_twin/FirstOrder-v0``, ``dtdc_twin/TwoLink-v0`` and ``dtdc_twin/Excavator-v0``;
the keyword ``scenario`` (a file or a loaded scenario of that machine; default `DEFAULTS`)
and ``overrides`` (``key.path=value`` strings) choose the run. One step is one control
period: the action is held over it by the plant's own ``advance`` (`dtdc_twin.simulation.
Stepper`, as `dtdc_twin.environment`'s dm_env interface), so the environment steps the same
samples as `dtdc-twin run`.

Spaces (see `TwinEnv`): the action in [−1, 1]^p maps affinely onto the inputs' range;
observations are the sampled sensors and the reference input, with finite bounds where the
machine has them. Seeding: ``reset(seed=s)`` seeds the sensor noise with s; the first reset
without a seed uses the scenario's ``seed``, later ones draw from the environment's
``np_random``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from dtdc_twin import scenario as scenarios
from dtdc_twin.assemble import assemble
from dtdc_twin.config import ScenarioBase
from dtdc_twin.errors import DtdcError
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.plant import Vector
from dtdc_twin.sensors import SampledSensors
from dtdc_twin.simulation import Stepper

#: Environment name → (its ``plant.kind``, the default scenario, the default half-range
#: of the actions (None: the inputs' range)). The first-order plant saturates only at
#: ±1e4, far beyond what its laws use (|u| ≤ 1.3 in the paper's runs): its actions span ±10.
DEFAULTS: dict[str, tuple[str, Path, float | None]] = {
    "FirstOrder": ("first_order", SCENARIOS_DIR / "first_order" / "fig2_dt_tdc_T004.yaml",
                   10.0),
    "TwoLink": ("two_link_arm", SCENARIOS_DIR / "two_link" / "fig3_dt_tdc_0kg.yaml", None),
    "Excavator": ("excavator", SCENARIOS_DIR / "excavator" / "levelling_dt_tdc_0kg.yaml",
                  None),
}


class TwinEnv(gymnasium.Env[dict[str, Any], np.ndarray]):
    """One run of a scenario, sample k at t_k = k·T.

    Action: a (p,) float64 in [−1, 1], u = centre + half-range·a over the input range
    (the arm's torques [N·m], the excavator's valve PWM), or u = `action_scale`·a if given
    (default for the first-order plant: 10, see `DEFAULTS`); beyond [−1, 1] it is clipped.
    A non-finite action ends the episode (terminated), the plant not advanced with it.

    Observation (dict of float64): ``measured``, the sensors after the scenario's noise and
    quantization (the arm's joint angles [rad], the excavator's strokes [m]), bounded by the
    sensors' range widened by 6σ of noise, a quantization step and 1 % of the range (a
    reading outside is clipped: the sensor's range); ``reference``, r(k), bounded by its
    range over the run; ``time``, t_k [s] in [0, duration]. Never the truth.

    Reward: −Σ_c (e_c / e_max,c)², e = tracked − desired from the truth, e_max,c the
    scenario's ``metrics.max_abs_error`` of channel c (in its unit): dimensionless, in
    [−m, 0] while the run goes on. Terminated when the runner would stop the run
    (``diverged``, ``failed``), truncated at its last sample. ``info``: ``time`` [s], ``status``.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (Gymnasium's interface)

    def __init__(self, machine: str, scenario: str | Path | ScenarioBase | None = None,
                 overrides: tuple[str, ...] | list[str] = (), action_scale: float | None = None,
                 render_mode: str | None = None) -> None:
        name = next(k for k, (m, _, _) in DEFAULTS.items() if m == machine)
        scale = action_scale if action_scale is not None else DEFAULTS[name][2]
        if render_mode is not None:
            raise DtdcError(f"dtdc_twin/{name}-v0 renders nothing (render_mode None), got "
                            f"{render_mode!r}: record runs with `dtdc-twin run`")
        if scenario is None or isinstance(scenario, str | Path):
            source = str(scenario or DEFAULTS[name][1])
            sc = scenarios.load(source, list(overrides))
        else:
            source = "scenario"
            sc = scenarios.with_overrides(scenario, list(overrides), source) \
                if overrides else scenario
        if sc.plant.kind != machine:
            raise DtdcError(f"dtdc_twin/{name}-v0 runs {machine} scenarios; {source} is a "
                            f"{sc.plant.kind} one")
        if scale is not None and not 0 < scale < np.inf:
            raise DtdcError(f"action_scale must be > 0 and finite, got {scale}")
        self.scenario, self.source = sc, source
        self.simulation = assemble(sc, source)
        plant = self.simulation.plant
        if scale is not None or not np.all(np.isfinite([plant.u_min, plant.u_max])):
            self._centre = np.zeros(len(plant.input_names))
            self._half = np.full(len(plant.input_names), scale or 1.0)
        else:
            self._centre = (plant.u_min + plant.u_max) / 2
            self._half = (plant.u_max - plant.u_min) / 2
        p = len(plant.input_names)
        self.action_space = spaces.Box(-1.0, 1.0, (p,), np.float64)
        finite = np.isfinite(plant.y_min) & np.isfinite(plant.y_max)
        span = np.where(finite, plant.y_max, 0.0) - np.where(finite, plant.y_min, 0.0)
        margin = 0.01 * span \
            + 6 * sc.sensors.noise_std + sc.sensors.quantization
        self._y_low, self._y_high = plant.y_min - margin, plant.y_max + margin
        r = self.simulation.inputs[0]
        r_low, r_high = r.min(axis=0), r.max(axis=0)
        flat = r_high - r_low <= 0
        pad = np.where(flat, 1e-6 * np.maximum(1.0, np.abs(r_high)), 0.0)
        self.observation_space = spaces.Dict({
            "measured": spaces.Box(self._y_low, self._y_high, dtype=np.float64),
            "reference": spaces.Box(r_low - pad, r_high + pad, dtype=np.float64),
            "time": spaces.Box(0.0, self.simulation.n_samples * sc.period, (1,), np.float64)})
        self._episodes = 0
        self.stepper = Stepper(self.simulation)

    def control(self, action: Any) -> Vector:
        """The inputs u (p,) of an action a in [−1, 1]^p (clipped to it)."""
        a = np.clip(np.asarray(action, dtype=float).reshape(self._centre.shape), -1.0, 1.0)
        return self._centre + self._half * a

    def action(self, u: Any) -> np.ndarray:
        """The action of inputs u (p,) in the plant's units (the inverse of `control`)."""
        return (np.asarray(u, dtype=float) - self._centre) / self._half

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, Vector], dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            noise_seed = seed
        elif self._episodes == 0:
            noise_seed = self.scenario.seed
        else:
            noise_seed = int(self.np_random.integers(2**31))
        self._episodes += 1
        sensors = self.scenario.sensors
        simulation = dataclasses.replace(self.simulation, sensors=SampledSensors(
            [sensors.noise_std], [sensors.quantization], [noise_seed]))
        self.stepper = Stepper(simulation)
        self.stepper.reset()
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[dict[str, Vector], float, bool, bool, dict[str, Any]]:
        s = self.stepper
        a = np.asarray(action, dtype=float).reshape(self._centre.shape)
        s.record(np.where(np.isfinite(a), self.control(np.nan_to_num(a)), np.nan)[None])
        if not s.done:
            s.advance()
        terminated = not bool(s.active[0])
        truncated = not terminated and s.k >= self.simulation.n_samples
        e = s.error[0] / self.simulation.judge.max_abs_error  # per channel, in its unit
        reward = -float(e @ e) if np.all(np.isfinite(e)) else -float(len(e))
        return self._observation(), reward, terminated, truncated, self._info()

    def _observation(self) -> dict[str, Vector]:
        s = self.stepper
        return {"measured": np.clip(s.logs["measured"][0, s.k], self._y_low, self._y_high),
                "reference": s.reference_input[0].copy(),
                "time": np.array([s.k * self.simulation.period])}

    def _info(self) -> dict[str, Any]:
        s = self.stepper
        return {"time": s.k * self.simulation.period,
                "status": s.reason[0] or ("running" if s.active[0] else s.status[0])}


def register() -> None:
    """Register the environments (done at import; again is harmless)."""
    for name, (machine, _, _) in DEFAULTS.items():
        env_id = f"dtdc_twin/{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="dtdc_twin.gym:TwinEnv",
                               kwargs={"machine": machine})


register()
