"""The dm_env interface: dm_env's own conformance tests pass on every machine, the scenario's
controller stepped through it gives the runner's run, and a non-finite action ends the
episode cleanly."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import dm_env
import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

from dtdc_twin import scenario
from dtdc_twin.assemble import assemble, simulate, spec_of
from dtdc_twin.controllers.base import Controller
from dtdc_twin.environment import make_environment
from dtdc_twin.machines.first_order.plant import U_LIMIT
from dtdc_twin.paths import SCENARIOS_DIR

FIG2_T04 = SCENARIOS_DIR / "first_order" / "fig2_dt_tdc_T04.yaml"
NAIVE = SCENARIOS_DIR / "first_order" / "fig1_naive_tdc.yaml"
TWO_LINK = SCENARIOS_DIR / "two_link" / "fig5_dt_tdc_300kg.yaml"
LEVELLING = SCENARIOS_DIR / "excavator" / "levelling_dt_tdc_0kg.yaml"
#: A short episode of every machine: 10 samples after the first.
SHORT = {
    "first_order": (FIG2_T04, ["duration=4"]),
    "two_link": (TWO_LINK, ["duration=0.5", "metrics.transient=0.2",
                            "metrics.final_window=0.2"]),
    "excavator": (LEVELLING, ["duration=0.2", "metrics.final_window=0.1"]),
}


class _Conformance(test_utils.EnvironmentTestMixin):
    """dm_env's conformance tests on one machine's short episode. The mixin's own action is
    the spec's minimum (its `generate_value`); the longer sequence holds the middle of the
    range for more than two episodes, so that the time limit and the restart after it are
    checked too."""

    machine: str

    def make_object_under_test(self) -> dm_env.Environment:
        path, overrides = SHORT[self.machine]
        return make_environment(scenario.load(path, overrides))

    def make_action_sequence(self) -> Iterator[np.ndarray]:
        spec = self.environment.action_spec()
        for _ in range(25):
            yield (spec.minimum + spec.maximum) / 2

    def test_the_generated_action_is_finite_and_in_the_spec(self) -> None:
        action = self.make_action()
        assert np.all(np.isfinite(action))
        self.environment.action_spec().validate(action)


class TestFirstOrderConformance(_Conformance, absltest.TestCase):
    machine = "first_order"


class TestTwoLinkConformance(_Conformance, absltest.TestCase):
    machine = "two_link"


class TestExcavatorConformance(_Conformance, absltest.TestCase):
    machine = "excavator"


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
    scales = np.array([spec_of(sc).error_scales[c] for c in expected.series["error"].channels])
    np.testing.assert_allclose([s.reward for s in steps[1:]],
                               -np.sum((expected["error"][1:] / scales) ** 2, axis=1),
                               rtol=1e-12)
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
    (FIG2_T04, "u", [-U_LIMIT], [U_LIMIT]),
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
    assert np.all(np.isfinite(spec.minimum)) and np.all(np.isfinite(spec.maximum))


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


def test_the_reward_is_dimensionless_each_channel_over_its_scale() -> None:
    """The excavator's reward weighs V_x, V_z against 5 mm/s and Ω against 0.05 rad/s: an
    error of one scale in any channel costs 1, whatever its unit."""
    sc = scenario.load(LEVELLING, ["duration=0.5"])
    spec = spec_of(sc)
    assert spec.error_scales == {"vx": 0.005, "vz": 0.005, "omega": 0.05}
    assert set(spec.error_scales) == set(spec.units.tracked)
    env = make_environment(sc)
    env.reset()
    stepper = env.task.stepper
    for channel, scale in enumerate((0.005, 0.005, 0.05)):
        stepper.error = np.zeros((1, 3))
        stepper.error[0, channel] = scale
        assert env.task.get_reward(env.physics) == pytest.approx(-1.0, rel=1e-12)


@pytest.mark.parametrize("machine", list(SHORT))
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_action_ends_the_episode_and_the_next_starts_clean(machine: str,
                                                                         bad: float) -> None:
    """The step with a non-finite action is the last, discount 0, with the current sample's
    (finite) observation; the next step starts an episode identical to a fresh one."""
    path, overrides = SHORT[machine]
    sc = scenario.load(path, overrides)
    env = make_environment(sc)
    hold = (env.action_spec().minimum + env.action_spec().maximum) / 2
    before = [env.reset(), env.step(hold), env.step(hold)]
    action = hold.copy()
    action[-1] = bad
    end = env.step(action)
    assert end.last() and end.discount == 0.0
    assert np.isfinite(end.reward)
    for key, value in end.observation.items():
        assert np.all(np.isfinite(value)), key
        np.testing.assert_array_equal(value, before[-1].observation[key])  # not advanced
    again = [env.step(hold)]
    assert again[0].first()
    again += [env.step(hold) for _ in range(4)]
    fresh_env = make_environment(sc)
    fresh = [fresh_env.reset(), *(fresh_env.step(hold) for _ in range(4))]
    for a, b in zip(again, fresh, strict=True):
        assert a.step_type == b.step_type and a.reward == b.reward
        for key in a.observation:
            np.testing.assert_array_equal(a.observation[key], b.observation[key])


def test_the_first_order_input_saturates_at_the_spec_bounds() -> None:
    """An action beyond the spec is applied as its bound, as the plant saturates."""
    sc = scenario.load(FIG2_T04, ["duration=4"])
    steps = []
    for u in (U_LIMIT, 5 * U_LIMIT):
        env = make_environment(sc)
        env.reset()
        steps.append(env.step(np.array([u])))
    np.testing.assert_array_equal(steps[0].observation["measured"],
                                  steps[1].observation["measured"])
    assert steps[0].observation["measured"][0] > 100  # the input did act: x = u·T roughly
