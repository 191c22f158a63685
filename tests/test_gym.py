"""The Gymnasium environments: registered by `import dtdc_twin.gym`, passing Gymnasium's own
checker, on the runner's stepping core (the scenario's controller stepped through one
reproduces `dtdc-twin run`), seeded through reset."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dtdc_twin.gym
from dtdc_twin import scenario
from dtdc_twin.assemble import assemble, simulate
from dtdc_twin.errors import DtdcError
from dtdc_twin.paths import SCENARIOS_DIR

IDS = ["dtdc_twin/FirstOrder-v0", "dtdc_twin/TwoLink-v0", "dtdc_twin/Excavator-v0"]
FIG5 = SCENARIOS_DIR / "two_link" / "fig5_dt_tdc_300kg.yaml"


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasiums_checker_passes_without_a_warning(env_id: str) -> None:
    env = gymnasium.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if env_id == IDS[0]:  # ẋ = cos x + u + d: x has no bound, the checker says so
            warnings.filterwarnings("ignore", ".*WARN: A Box observation space "
                                    "(minimum|maximum) value is -?infinity")
        check_env(env.unwrapped)
    env.close()


def test_spaces_are_normalised_and_bounded_where_the_machine_is() -> None:
    first, arm, excavator = (gymnasium.make(i).unwrapped for i in IDS)
    for env in (first, arm, excavator):
        assert isinstance(env.action_space, gymnasium.spaces.Box)
        assert env.action_space.low.tolist() == [-1.0] * env.action_space.shape[0]
        assert env.action_space.high.tolist() == [1.0] * env.action_space.shape[0]
    assert np.isinf(first.observation_space["measured"].low).all()
    lo, hi = (arm.observation_space["measured"].low, arm.observation_space["measured"].high)
    joint_lo, joint_hi = assemble(arm.scenario).plant.model.jnt_range.T
    np.testing.assert_allclose(lo, joint_lo - 0.01 * (joint_hi - joint_lo))
    np.testing.assert_allclose(hi, joint_hi + 0.01 * (joint_hi - joint_lo))
    np.testing.assert_allclose(excavator.observation_space["measured"].high,
                               np.array([0.09, 0.08, 0.07]) * 1.01)
    assert arm.observation_space["time"].high[0] == pytest.approx(12.0)
    np.testing.assert_allclose(arm.control([1.0, -1.0]), [2.5e5, -6e4])
    np.testing.assert_allclose(arm.control(arm.action([1e5, 2e4])), [1e5, 2e4])
    np.testing.assert_allclose(first.control([0.5]), [5.0])  # ±action_scale = 10


def test_the_scenario_is_chosen_by_keyword() -> None:
    env = gymnasium.make("dtdc_twin/TwoLink-v0", scenario=str(FIG5),
                         overrides=["plant.payload_mass=600"]).unwrapped
    assert env.scenario.name == "fig5_dt_tdc_300kg" and env.scenario.plant.payload_mass == 600
    with pytest.raises(DtdcError, match=r"^dtdc_twin/Excavator-v0 runs excavator scenarios; "
                                        r".*fig5_dt_tdc_300kg\.yaml is a two_link_arm one$"):
        gymnasium.make("dtdc_twin/Excavator-v0", scenario=str(FIG5))
    via_module = gymnasium.make("dtdc_twin.gym:dtdc_twin/FirstOrder-v0")
    assert isinstance(via_module.unwrapped, dtdc_twin.gym.TwinEnv)


def test_the_scenario_controller_through_the_environment_reproduces_the_runner() -> None:
    sc = scenario.load(FIG5, ["sensors.noise_std=0.0002", "seed=5"])
    expected = simulate(sc, str(FIG5))
    env = gymnasium.make("dtdc_twin/TwoLink-v0", scenario=sc).unwrapped
    controller = assemble(sc).controller
    controller.reset(1)
    obs, _ = env.reset()
    measured, controls, rewards = [obs["measured"]], [], []
    while True:
        u = controller.step(obs["measured"][None], obs["reference"][None])[0]
        controls.append(u)
        obs, reward, terminated, truncated, info = env.step(env.action(u))
        if terminated or truncated:
            break
        measured.append(obs["measured"])
        rewards.append(reward)
    assert truncated and not terminated and info["status"] == "running"
    assert len(measured) == sc.n_samples
    np.testing.assert_allclose(measured, expected["measured"][:-1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(controls, expected["control"][:-1], rtol=1e-9, atol=1e-6)
    e = expected["error"][1:-1] / sc.metrics.max_abs_error
    np.testing.assert_allclose(rewards, -np.sum(e**2, axis=1), rtol=1e-6, atol=1e-12)


def test_reset_seeds_the_sensor_noise() -> None:
    env = gymnasium.make("dtdc_twin/FirstOrder-v0",
                         overrides=["sensors.noise_std=0.01"]).unwrapped
    first, _ = env.reset()
    expected = simulate(env.scenario)["measured"][0]  # the scenario's own seed
    np.testing.assert_array_equal(first["measured"], expected)
    a, _ = env.reset(seed=3)
    b, _ = env.reset(seed=3)
    c, _ = env.reset(seed=4)
    assert a["measured"][0] == b["measured"][0] != c["measured"][0]
    d, _ = env.reset()  # from the environment's generator, seeded by the last seed
    env.reset(seed=3)
    env.reset()
    assert env.stepper.simulation.sensors.seeds == (
        int(np.random.default_rng(3).integers(2**31)),)
    assert d["measured"][0] != a["measured"][0]


def test_a_non_finite_action_terminates_the_episode() -> None:
    env = gymnasium.make("dtdc_twin/FirstOrder-v0").unwrapped
    env.reset()
    _, reward, terminated, truncated, info = env.step(np.array([np.nan], np.float32))
    assert terminated and not truncated
    assert info["status"] == "the agent returned a non-finite control at sample 0: u = [nan]"
    assert np.isfinite(reward)
