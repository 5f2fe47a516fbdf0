"""Turn-rate commands (``algo.turn_command``, toolkit/turn_command.py): the world reaches the commanded turn
rate in one step where the torque limit allows, exploration noise on the command stops random-walking the turn
rate, the learner stores commands while the world gets torques, and the checkpoint's policy maps the same way."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs.config import WorldConfig
from envs.observation import OMEGA
from envs.world import World
from toolkit.maddpg import MADDPGConfig, MADDPGTrainer
from toolkit.turn_command import TurnCommand

torch.set_num_threads(1)


@pytest.mark.parametrize("dynamics", ["unicycle", "holonomic"])
def test_the_world_reaches_the_commanded_turn_rate_in_one_step_where_the_torque_allows(dynamics: str) -> None:
    config = WorldConfig(robots=3, obstacles=0, dynamics=dynamics, safety="none", force_noise_std=0.0)
    world, command = World(config, num_envs=4, seed=1), TurnCommand(config)
    obs = world.reset(seed=1)
    gain = config.max_torque / config.inertia * config.dt  # 0.5 rad/s per step at full torque
    rng = np.random.default_rng(0)
    for _ in range(20):
        actions = rng.uniform(-1, 1, (4, 3, world.action_dim))
        omega = obs[..., OMEGA].astype(np.float64)
        desired = actions[..., -1] * config.max_angular_speed
        obs = world.step(command(obs, actions)).observations
        reached = np.clip(desired, omega - gain, omega + gain)  # one step of at most full torque toward it
        assert np.allclose(world.angular_velocities, reached, atol=1e-5)
        assert np.allclose(obs[..., OMEGA], world.angular_velocities, atol=1e-5)
    # the other action components reach the world unchanged
    actions = rng.uniform(-1, 1, (4, 3, world.action_dim))
    assert np.array_equal(command(obs, actions)[..., :-1], actions[..., :-1])


def test_noise_on_a_turn_rate_command_does_not_random_walk_the_turn_rate() -> None:
    """Zero command + exploration noise 0.3 for 100 steps (10 s): with torques the turn rate integrates the
    noise and the heading wanders by radians (std about 9 rad); with commands the turn rate is the noise
    itself and the heading's std stays near 0.3 pi dt sqrt(100) = 0.94 rad."""
    config = WorldConfig(robots=3, obstacles=0, dynamics="unicycle", safety="none")
    command, rng = TurnCommand(config), np.random.default_rng(2)
    turned = {}
    for mode in ("torque", "command"):
        world = World(config, num_envs=64, seed=3)
        obs, total = world.reset(seed=3), np.zeros((64, 3))
        for _ in range(100):
            actions = np.clip(0.3 * rng.standard_normal((64, 3, 2)), -1, 1)
            obs = world.step(actions if mode == "torque" else command(obs, actions)).observations
            total += world.angular_velocities * config.dt  # unwrapped heading change, rad
        turned[mode] = float(total.std())
    assert turned["command"] < 1.5 and turned["torque"] > 4.0


def test_the_learner_stores_commands_and_its_policy_maps_them_like_the_checkpoints(tmp_path) -> None:
    from toolkit import train
    from toolkit.checkpoint import CheckpointError, load_checkpoint
    from toolkit.policy import make_policy

    cli = ["--dynamics", "unicycle", "--num-envs", "8", "--eval-every", "160", "--eval-episodes", "2", "--no-progress",
           "--timesteps", "320", "--set", "test_episodes=2", "--set", "world.episode_length=20", "--set",
           "checkpoint_every=160", "--set", "hidden=16", "--set", "batch_size=32", "--set", "learning_starts=64",
           "--set", "buffer_size=1000"]
    assert train.main(["marl-rvo", "--out", str(tmp_path / "cmd"), *cli, "--set", "algo.turn_command=true"]) == 0
    checkpoint = load_checkpoint(tmp_path / "cmd" / "latest")
    assert checkpoint.meta["algo"]["turn_command"] is True
    world = World(WorldConfig(robots=3, obstacles=3, dynamics="unicycle"), num_envs=5, seed=4)
    world.reset(seed=4)
    world.step(np.random.default_rng(5).uniform(-1, 1, (5, 3, 2)))  # robots turning, so omega matters
    policy = make_policy("marl-rvo", checkpoint=tmp_path / "cmd" / "latest")
    policy.reset(world, np.arange(5))
    trainer = MADDPGTrainer(MADDPGConfig.from_dict(checkpoint.meta["algo"]), WorldConfig.from_dict(checkpoint.meta["world"]))
    trainer.load(checkpoint.model, None)
    obs = world.observations()
    commands = trainer.agent.act(obs).astype(np.float64)
    expected = TurnCommand(world.config)(obs, commands)
    assert np.allclose(policy.act(world), expected, atol=1e-6) and np.allclose(trainer.act(obs), expected, atol=1e-6)
    assert not np.allclose(expected[..., 1], commands[..., 1], atol=1e-3)  # the mapping really acts
    # the replay buffer holds the actor-space commands: in [-1, 1], and not the torques the world got
    seen: dict[str, np.ndarray] = {}
    explore, step = trainer.explore, trainer.world.step
    trainer.explore = lambda o: seen.setdefault("commands", explore(o))
    trainer.world.step = lambda a: (seen.setdefault("torques", np.array(a)), step(a))[1]
    trainer.warmup_until, before = 0, trainer.obs.copy()
    trainer.collect()
    stored = trainer.buffer.state_dict()["actions"].numpy()[-8:]  # the step just collected (after the refill)
    assert np.allclose(stored, seen["commands"], atol=1e-6)
    assert np.allclose(seen["torques"], TurnCommand(trainer.world_config)(before, seen["commands"]))
    # a torque-actor checkpoint cannot start a turn-command run (its outputs mean something else)
    assert train.main(["marl-rvo", "--out", str(tmp_path / "torque"), *cli]) == 0
    with pytest.raises((CheckpointError, SystemExit), match="turn-rate"):
        train.main(["marl-rvo", "--out", str(tmp_path / "bad"), *cli, "--set", "algo.turn_command=true",
                    "--init-from", str(tmp_path / "torque" / "latest")])


def test_a_model_without_torque_is_refused() -> None:
    with pytest.raises(ValueError, match="dynamics"):
        TurnCommand({"dynamics": "no-such-model"})
