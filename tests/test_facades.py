"""The facades over World: PettingZoo ParallelEnv, centralized gymnasium Env, SB3 VecEnv, make_config."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.monitor import Monitor

import envs
from envs import BatchedVecEnv, CentralizedNavEnv, Scenario, WorldConfig, make_config, parallel_env
from envs.dynamics import DYNAMICS as MODELS

DYNAMICS = sorted(MODELS)  # every registered robot model
# Three robots, three obstacles, all valid for the default config (R = 0.05, obstacle radius 0.12).
SCENARIO = {"starts": [[-0.6, -0.6], [0.0, -0.6], [0.6, -0.6]],
            "goals": [[-0.6, 0.6, 0.0], [0.0, 0.6, 1.0], [0.6, 0.6, -1.0]],
            "obstacles": [[-0.3, 0.0, 0.12], [0.3, 0.0, 0.12], [0.0, 0.3, 0.1]]}


def random_joint_actions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, shape).astype(np.float32)


# --- make_config -----------------------------------------------------------------------------------
def test_make_config_applies_keywords_on_top_of_a_base_config() -> None:
    base = WorldConfig(robots=5, obstacles=2)
    config = make_config(safety="none", config=base, episode_length=50, reward={"heading_weight": 0.5})
    assert (config.robots, config.obstacles, config.safety, config.episode_length) == (5, 2, "none", 50)
    assert config.reward.heading_weight == 0.5 and config.reward.distance_weight == base.reward.distance_weight
    assert make_config() == WorldConfig()


def test_make_config_rejects_unknown_names() -> None:
    with pytest.raises(TypeError, match="valid:.*episode_length"):
        make_config(episode_lenght=10)
    with pytest.raises(ValueError, match="dynamics.*valid.*holonomic"):
        make_config(dynamics="tank")
    with pytest.raises(ValueError, match="safety.*valid.*min"):
        make_config(safety="maybe")


# --- PettingZoo ------------------------------------------------------------------------------------
@pytest.mark.filterwarnings("ignore:reset options")  # the API test passes options={"options": 1}
@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_parallel_env_passes_pettingzoo_api_and_seed_tests(dynamics: str) -> None:
    parallel_api_test(parallel_env(dynamics=dynamics, episode_length=25), num_cycles=40)  # episodes end inside
    parallel_seed_test(lambda: parallel_env(dynamics=dynamics, episode_length=25), num_cycles=40)


def test_parallel_env_spaces_state_and_episode_end() -> None:
    env = parallel_env(robots=4, obstacles=2, dynamics="unicycle", episode_length=3)
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2", "robot_3"]
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert env.action_space(agent).shape == (2,) and env.action_space(agent).dtype == np.float32
    assert env.metadata["name"] == "unlabeled_nav_v0" and env.metadata["render_modes"] == ["rgb_array"]
    observations, infos = env.reset(seed=1)
    assert set(observations) == set(infos) == set(env.possible_agents)
    assert all(obs in env.observation_space(agent) for agent, obs in observations.items())
    assert env.state().shape == env.state_space.shape and env.state() in env.state_space
    zero = {agent: np.zeros(2, np.float32) for agent in env.agents}
    for _ in range(3):
        observations, rewards, terminations, truncations, infos = env.step(zero)
    assert len(set(rewards.values())) == 1  # the team reward
    assert all(truncations.values()) and env.agents == []
    assert set(infos["robot_2"]) == {"collisions", "contacts", "projected", "braked", "success"}
    with pytest.raises(RuntimeError, match="reset"):
        env.step(zero)


def test_parallel_env_rejects_bad_actions_clearly() -> None:
    env = parallel_env()
    env.reset(seed=0)
    good = {agent: np.zeros(3, np.float32) for agent in env.agents}
    with pytest.raises(ValueError, match=r"actions\['robot_1'\].*shape \(3,\)"):
        env.step({**good, "robot_1": np.zeros(2)})
    with pytest.raises(ValueError, match="NaN"):
        env.step({**good, "robot_0": np.array([np.nan, 0.0, 0.0])})
    with pytest.raises(ValueError, match=r"unknown \['robot_9'\]"):
        env.step({**good, "robot_9": np.zeros(3)})
    with pytest.raises(ValueError, match=r"missing \['robot_2'\]"):
        env.step({agent: good[agent] for agent in ("robot_0", "robot_1")})


# --- gymnasium / SB3 checkers ----------------------------------------------------------------------
def test_gymnasium_ids_come_from_the_dynamics_registry() -> None:
    assert envs.GYMNASIUM_IDS == {model.gymnasium_id: name for name, model in MODELS.items()}
    assert {"UnlabeledNav-v0": "holonomic", "UnlabeledNavUnicycle-v0": "unicycle"}.items() <= envs.GYMNASIUM_IDS.items()
    assert all(env_id in gymnasium.registry for env_id in envs.GYMNASIUM_IDS)


@pytest.mark.parametrize("env_id,dynamics", sorted(envs.GYMNASIUM_IDS.items()))
def test_registered_ids_pass_gymnasium_and_sb3_checkers(env_id: str, dynamics: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gymnasium.make(env_id, robots=3, obstacles=3, safety="min", render_mode="rgb_array")
        gymnasium_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    assert env.spec.max_episode_steps is None and env.unwrapped.world.config.dynamics == dynamics
    action_dim = MODELS[dynamics].action_dim
    assert env.action_space.shape == (3 * action_dim,) and env.observation_space.dtype == np.float32


def test_gymnasium_make_passes_world_keywords_and_registration_is_idempotent() -> None:
    import importlib

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        importlib.reload(envs)  # registering twice must not warn or fail
    env = gymnasium.make("UnlabeledNavUnicycle-v0", robots=4, obstacles=1, episode_length=2, reward={"sparse": True})
    config = env.unwrapped.world.config
    assert (config.robots, config.obstacles, config.episode_length, config.reward.sparse) == (4, 1, 2, True)
    env.reset(seed=0)
    _, _, terminated, truncated, info = env.step(np.zeros(8, np.float32))
    _, _, terminated, truncated, info = env.step(np.zeros(8, np.float32))
    assert truncated and not terminated
    assert set(info) == {"collisions", "contacts", "projected", "braked", "success"} and info["projected"].shape == (4,)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(8, np.float32))
    with pytest.raises(ValueError, match=r"expected shape \(8,\)"):
        env.reset()
        env.step(np.zeros(6, np.float32))
    with pytest.raises(TypeError, match="valid"):
        gymnasium.make("UnlabeledNav-v0", robot=3)


# --- SB3 VecEnv ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_ppo_learns_on_the_batched_vec_env() -> None:
    from stable_baselines3 import PPO

    vec_env = BatchedVecEnv(num_envs=2, episode_length=20)
    model = PPO("MlpPolicy", vec_env, n_steps=32, batch_size=64, seed=0, device="cpu")
    model.learn(64)
    assert model.num_timesteps == 64
    assert len(model.ep_info_buffer) > 0 and {"r", "l", "t"} <= set(model.ep_info_buffer[0])


def test_vec_env_auto_resets_with_terminal_observation_and_episode_stats() -> None:
    vec_env = BatchedVecEnv(num_envs=3, robots=2, obstacles=1, episode_length=4)
    vec_env.seed(0)
    observations = vec_env.reset()
    assert observations.shape == (3, vec_env.observation_space.shape[0]) and observations.dtype == np.float32
    rng = np.random.default_rng(0)
    returns = np.zeros(3)
    for step in range(4):
        observations, rewards, dones, infos = vec_env.step(random_joint_actions(rng, (3, 6)))
        returns += rewards
        assert rewards.dtype == np.float32 and dones.shape == (3,)
    assert dones.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] and not info["is_success"]
        assert info["terminal_observation"].shape == observations[i].shape
        assert not np.array_equal(info["terminal_observation"], observations[i])  # a fresh episode started
        assert info["episode"]["l"] == 4 and info["episode"]["r"] == pytest.approx(returns[i], rel=1e-5)
    assert (vec_env.world.steps == 0).all()
    np.testing.assert_array_equal(observations, vec_env.world.observations().reshape(3, -1))


def test_vec_env_attribute_methods() -> None:
    vec_env = BatchedVecEnv(num_envs=3)
    vec_env.reset()
    assert vec_env.get_attr("render_mode") == [None] * 3 and vec_env.has_attr("world")
    assert not vec_env.has_attr("no_such_attribute")
    snapshots = vec_env.env_method("snapshot", indices=[0, 2])
    np.testing.assert_array_equal(snapshots[1]["positions"], vec_env.world.positions[2])
    assert vec_env.snapshot()["positions"].shape == (3, 3, 2)
    assert vec_env.env_is_wrapped(Monitor) == [True] * 3 and vec_env.env_is_wrapped(gymnasium.Wrapper, 1) == [False]
    vec_env.set_attr("label", "x")
    assert vec_env.get_attr("label", indices=1) == ["x"]
    with pytest.raises(ValueError, match="share"):
        vec_env.set_attr("label", "y", indices=[0])
    with pytest.raises(ValueError, match=r"expected shape \(3, 9\)"):
        vec_env.step(np.zeros((3, 8)))


def run_vec_env(seed: int, steps: int, **kwargs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vec_env = BatchedVecEnv(num_envs=4, episode_length=15, **kwargs)
    vec_env.seed(seed)
    observations = [vec_env.reset()]
    rewards, dones = [], []
    rng = np.random.default_rng(123)
    for _ in range(steps):
        obs, reward, done, infos = vec_env.step(random_joint_actions(rng, (4, vec_env.action_space.shape[0])))
        observations.append(obs)
        rewards.append(reward)
        dones.append(done)
    return np.stack(observations), np.stack(rewards), np.stack(dones)


def test_vec_env_same_seed_replays_bit_for_bit_across_auto_resets() -> None:
    first, second, other = run_vec_env(7, 40), run_vec_env(7, 40), run_vec_env(8, 40)
    assert first[2].any()  # auto-resets happened
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[0], other[0])


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_min_safety_gives_zero_collisions_under_random_actions(dynamics: str) -> None:
    def collisions(safety: str) -> int:
        vec_env = BatchedVecEnv(num_envs=8, robots=4, dynamics=dynamics, safety=safety, episode_length=100)
        vec_env.seed(0)
        vec_env.reset()
        rng = np.random.default_rng(1)
        total = 0
        for _ in range(250):
            *_, infos = vec_env.step(random_joint_actions(rng, (8, vec_env.action_space.shape[0])))
            total += sum(info["collisions"] for info in infos)
        return total

    assert collisions("min") == 0
    assert collisions("none") > 0  # the same run without the safety layer does collide


# --- determinism across facades --------------------------------------------------------------------
@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_facades_agree_for_the_same_seed_and_differ_for_another(dynamics: str) -> None:
    parallel = parallel_env(dynamics=dynamics)
    centralized = CentralizedNavEnv(dynamics=dynamics)
    vec_env = BatchedVecEnv(num_envs=1, dynamics=dynamics)
    vec_env.seed(11)
    obs_parallel, _ = parallel.reset(seed=11)
    obs_centralized, _ = centralized.reset(seed=11)
    obs_vec = vec_env.reset()
    joint = np.concatenate([obs_parallel[agent] for agent in parallel.possible_agents])
    np.testing.assert_array_equal(joint, obs_centralized)
    np.testing.assert_array_equal(joint, obs_vec[0])
    rng = np.random.default_rng(0)
    for _ in range(20):
        action = random_joint_actions(rng, centralized.action_space.shape)
        split = dict(zip(parallel.possible_agents, action.reshape(3, -1)))
        obs_p, rewards_p, *_ = parallel.step(split)
        obs_c, reward_c, *_ = centralized.step(action)
        obs_v, rewards_v, *_ = vec_env.step(action[None])
        np.testing.assert_array_equal(np.concatenate([obs_p[a] for a in parallel.possible_agents]), obs_c)
        np.testing.assert_array_equal(obs_c, obs_v[0])
        assert rewards_p["robot_0"] == reward_c == pytest.approx(rewards_v[0], rel=1e-6)  # VecEnv rewards are float32
    other, _ = centralized.reset(seed=12)
    assert not np.array_equal(other, obs_centralized)
    again, _ = centralized.reset(seed=11)
    np.testing.assert_array_equal(again, obs_centralized)


# --- explicit scenarios ----------------------------------------------------------------------------
def assert_starts_at(observations: np.ndarray, robots: int, starts: list[list[float]]) -> None:
    per_robot = observations.reshape(robots, -1)
    np.testing.assert_allclose(per_robot[:, :2], np.array(starts), atol=1e-6)


def test_scenario_options_as_dict_file_and_object(tmp_path: Path) -> None:
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(SCENARIO))
    centralized = CentralizedNavEnv()
    for option in (SCENARIO, path, str(path), Scenario.from_dict(SCENARIO)):
        observations, _ = centralized.reset(seed=0, options={"scenario": option})
        assert_starts_at(observations, 3, SCENARIO["starts"])
    np.testing.assert_allclose(centralized.snapshot()["obstacle_radii"], [0.12, 0.12, 0.1])
    parallel = parallel_env()
    observations, _ = parallel.reset(options={"scenario": path})
    assert_starts_at(np.stack(list(observations.values())), 3, SCENARIO["starts"])
    vec_env = BatchedVecEnv(num_envs=3)
    vec_env.set_options([{}, {"scenario": SCENARIO}, {}])
    observations = vec_env.reset()
    assert_starts_at(observations[1], 3, SCENARIO["starts"])
    assert not np.allclose(observations[0].reshape(3, -1)[:, :2], SCENARIO["starts"])
    assert vec_env.reset()[1].tolist() != observations[1].tolist()  # options apply to one reset only


@pytest.mark.parametrize("change,message", [
    ({"starts": [[-0.6, -0.6], [0.0, -0.6]]}, "goals: expected shape"),
    ({"starts": [[-0.6, -0.6], [-0.58, -0.6], [0.6, -0.6]]}, "starts.*overlap"),
    ({"starts": [[-0.6, -0.6], [0.0, -0.6], [0.98, -0.6]]}, "starts.*wall"),
    ({"obstacles": [[-0.3, 0.0]]}, "obstacle_centres.*obstacles=3"),  # rows [x, y] take the default radius
    ({"goals": [[-0.6, 0.6, 0.0], [0.3, 0.0, 1.0], [0.6, 0.6, -1.0]]}, "goals.*overlaps obstacle"),
    ({"speed": 1}, "unknown key"),
])
def test_invalid_scenarios_raise_value_errors_naming_the_problem(change: dict, message: str) -> None:
    env = CentralizedNavEnv()
    with pytest.raises(ValueError, match=message):
        env.reset(options={"scenario": {**SCENARIO, **change}})


def test_bad_reset_options(tmp_path: Path) -> None:
    env = CentralizedNavEnv()
    text_file = tmp_path / "scenario.txt"
    text_file.write_text(json.dumps(SCENARIO))
    with pytest.raises(TypeError, match="scenario"):
        env.reset(options={"scenario": 42})
    with pytest.warns(UserWarning, match="unknown key"):
        env.reset(options={"scenaro": SCENARIO})
    with pytest.raises(ValueError, match="expected .json"):
        env.reset(options={"scenario": text_file})
