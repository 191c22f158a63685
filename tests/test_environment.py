"""The dm_env interface: the scenario's controller stepped through it gives the runner's run."""

from __future__ import annotations

from pathlib import Path

import dm_env
import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import assemble, simulate
from dtdc_twin.controllers.base import Controller
from dtdc_twin.environment import make_environment
from dtdc_twin.paths import SCENARIOS_DIR

FIG2_T04 = SCENARIOS_DIR / "first_order" / "fig2_dt_tdc_T04.yaml"
NAIVE = SCENARIOS_DIR / "first_order" / "fig1_naive_tdc.yaml"
TWO_LINK = SCENARIOS_DIR / "two_link" / "fig5_dt_tdc_300kg.yaml"
LEVELLING = SCENARIOS_DIR / "excavator" / "levelling_dt_tdc_0kg.yaml"


def rollout(env: dm_env.Environment, controller: Controller
            ) -> tuple[list[dm_env.TimeStep], np.ndarray]:
    """One episode with u = controller.step(measured, reference), also on the last sample
    (as the runner logs it): the time steps and the controls (N, p)."""
    steps, controls = [env.reset()], []
    controller.reset(1)
    while True:
        obs = steps[-1].observation
        controls.append(controller.step(obs["measured"][None], obs["reference"][None])[0])
        if steps[-1].last():
            return steps, np.array(controls)
        steps.append(env.step(controls[-1]))


@pytest.mark.parametrize(("path", "overrides"), [
    (FIG2_T04, ["sensors.noise_std=0.01", "sensors.quantization=0.002", "seed=7"]),
    (NAIVE, []),
    (TWO_LINK, []),
    (LEVELLING, ["duration=2"]),
])
def test_the_scenario_controller_reproduces_the_runner(path: Path,
                                                       overrides: list[str]) -> None:
    sc = scenario.load(path, overrides)
    expected = simulate(sc, str(path))
    parts = assemble(sc, str(path))  # the environment's plant, the scenario's controller
    steps, controls = rollout(make_environment(sc, str(path), parts), parts.controller)
    np.testing.assert_array_equal(np.array([s.observation["measured"] for s in steps]),
                                  expected["measured"])
    np.testing.assert_array_equal(np.array([s.observation["reference"] for s in steps]),
                                  expected["input"])
    np.testing.assert_array_equal(np.array([s.observation["time"] for s in steps]),
                                  expected.t)
    np.testing.assert_array_equal(controls, expected["control"])
    np.testing.assert_allclose([s.reward for s in steps[1:]],
                               -np.sum(expected["error"][1:] ** 2, axis=1), rtol=1e-12)
    assert steps[-1].discount == (0.0 if expected.status == "diverged" else 1.0)


def test_divergence_ends_the_episode_as_terminal() -> None:
    sc = scenario.load(NAIVE)
    steps, _ = rollout(make_environment(sc), assemble(sc).controller)
    assert [s.step_type for s in steps[:2]] == [dm_env.StepType.FIRST, dm_env.StepType.MID]
    assert steps[-1].last() and steps[-1].discount == 0.0
    assert float(steps[-1].observation["time"]) == pytest.approx(9.15)
    assert len(steps) < sc.n_samples + 1


def test_the_episode_ends_after_the_duration_and_the_next_one_repeats_it() -> None:
    sc = scenario.load(FIG2_T04, ["sensors.noise_std=0.01", "duration=2.0",
                                  "metrics.transient=1.0"])
    env, controller = make_environment(sc), assemble(sc).controller
    first, _ = rollout(env, controller)
    assert len(first) == sc.n_samples + 1 == 6
    assert all(s.mid() for s in first[1:-1]) and first[-1].discount == 1.0
    assert env.step(np.zeros(1)).first()  # dm_env: the step after the last one resets
    second, _ = rollout(env, controller)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a.observation["measured"], b.observation["measured"])


@pytest.mark.parametrize(("path", "names", "low", "high"), [
    (FIG2_T04, "u", [-np.inf], [np.inf]),
    (TWO_LINK, "tau1\ttau2", None, None),
    (LEVELLING, "u_boom\tu_stick\tu_bucket", [-1.0] * 3, [1.0] * 3),
])
def test_action_spec_is_the_plant_input_range(path: Path, names: str,
                                              low: list[float] | None,
                                              high: list[float] | None) -> None:
    env = make_environment(scenario.load(path))
    spec = env.action_spec()
    if low is None or high is None:  # the arm: its torque motors' ctrlrange
        low, high = assemble(scenario.load(path)).plant.model.actuator_ctrlrange.T
    assert spec.name == names and spec.shape == (len(names.split("\t")),)
    np.testing.assert_array_equal(spec.minimum, low)
    np.testing.assert_array_equal(spec.maximum, high)
    assert np.all(np.isfinite(spec.minimum)) == (path != FIG2_T04)


@pytest.mark.parametrize(("path", "n_sensors", "n_reference"), [
    (FIG2_T04, 1, 1), (TWO_LINK, 2, 2), (LEVELLING, 3, 3)])
def test_observation_spec_matches_the_observations(path: Path, n_sensors: int,
                                                   n_reference: int) -> None:
    env = make_environment(scenario.load(path))
    spec = env.observation_spec()
    assert list(spec) == ["measured", "reference", "time"]
    assert [s.shape for s in spec.values()] == [(n_sensors,), (n_reference,), ()]
    observation = env.reset().observation
    for key, value in observation.items():
        spec[key].validate(value)


def test_the_control_period_is_the_environment_step() -> None:
    sc = scenario.load(LEVELLING)
    env = make_environment(sc)
    env.reset()
    env.step(np.zeros(3))
    assert env.control_timestep() == sc.period == env.physics.time()
    plant = env.physics.stepper.simulation.plant
    assert plant.time == pytest.approx(sc.period)  # MuJoCo's clock, shared
