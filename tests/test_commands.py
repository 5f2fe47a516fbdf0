"""Velocity commands (``toolkit/commands.py``, ``Dynamics.velocity_actions``): one actor output for every model."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs.config import WorldConfig
from envs.dynamics import DYNAMICS, ARRIVE_DISTANCE, clip_speed, make_dynamics, wrap_angle
from envs.world import World
from tests.test_dynamics import random_state
from toolkit.commands import command_dim, to_actions


@pytest.mark.parametrize("name", sorted(DYNAMICS))
def test_velocity_commands_realise_the_commanded_velocity_on_every_model(name: str) -> None:
    config = WorldConfig(dynamics=name)
    model = make_dynamics(config)
    rng = np.random.default_rng(3)
    heading, omega, velocity = random_state(rng, config, shape=(6, 5))
    commands = rng.uniform(-1.0, 1.0, heading.shape + (3,))
    commands[0, :, :2] *= 0.05  # below a step's ARRIVE_DISTANCE: line-constrained models turn by w there
    actions = model.velocity_actions(heading, omega, velocity, commands)
    assert actions.shape == heading.shape + (model.action_dim,) and np.all(np.abs(actions) <= 1.0)
    command = model.command(heading, omega, actions, np.zeros_like(actions), velocity)
    desired = clip_speed(commands[..., :2] * (config.max_force / config.mass * config.dt), config.max_speed)
    if model.omnidirectional:  # the (reachable) desired velocity, and w as the torque
        np.testing.assert_allclose(command.velocity, model.reachable(desired, velocity), atol=1e-12)
        np.testing.assert_allclose(command.heading, model.predict_heading(heading, omega, commands[..., 2]), atol=1e-12)
        return
    arrived = np.linalg.norm(desired, axis=-1) * config.dt < ARRIVE_DISTANCE
    assert arrived[0].all() and not arrived[1:].any()
    torque = actions[..., -1]
    np.testing.assert_allclose(torque[arrived], commands[..., 2][arrived], atol=1e-12)
    moving = ~arrived  # steered toward the commanded direction: the heading error shrinks or turns at full torque
    error_before = np.abs(wrap_angle(np.arctan2(desired[..., 1], desired[..., 0]) - heading))
    error_after = np.abs(wrap_angle(np.arctan2(desired[..., 1], desired[..., 0]) - command.heading))
    assert np.all((error_after <= error_before + 1e-9)[moving] | (np.abs(torque[moving]) == 1.0))
    along = np.einsum("bni,bni->bn", desired, command.direction)  # moves along its new heading by v . h'
    np.testing.assert_allclose(command.velocity, along[..., None] * command.direction, atol=1e-12)


def test_velocity_commands_drive_a_unicycle_to_a_pose() -> None:
    """A proportional velocity command toward a point, then a torque to the goal heading, parks a unicycle
    (the interface a learned actor drives it through)."""
    world = World(WorldConfig(dynamics="unicycle", robots=1, obstacles=0, safety="none", force_noise_std=0.0), seed=1)
    obs = world.reset()
    target, target_heading = np.array([0.4, -0.3]), 2.0
    world.positions[:] = [[[-0.5, 0.5]]]
    world.headings[:] = -2.5  # facing away from the target
    for _ in range(120):
        obs = world.observations()
        offset = target - world.positions[0, 0]
        command = np.zeros((1, 1, 3))
        command[0, 0, :2] = np.clip(10.0 * offset, -1.0, 1.0)  # 10 cm away: full speed; turns by w within 2 cm
        command[0, 0, 2] = world.dynamics.heading_torque(world.headings[0, 0], world.angular_velocities[0, 0],
                                                         target_heading)
        world.step(to_actions(world.dynamics, obs, command, "velocity"))
    assert np.linalg.norm(world.positions[0, 0] - target) < 0.01
    assert abs(wrap_angle(world.headings[0, 0] - target_heading)) < 0.05


def test_native_commands_are_the_models_actions_and_unknown_interfaces_are_named() -> None:
    model = make_dynamics(WorldConfig(dynamics="unicycle"))
    outputs = np.random.default_rng(0).uniform(-1, 1, (2, 3, 2))
    assert to_actions(model, np.zeros((2, 3, 30)), outputs, "native") is outputs
    assert command_dim("native", 2) == 2 and command_dim("velocity", 2) == 3
    with pytest.raises(ValueError, match="commands: unknown 'torque'"):
        command_dim("torque", 2)


@pytest.mark.slow
def test_a_holonomic_checkpoint_starts_a_unicycle_run_that_acts_alike_in_training_and_from_disk(tmp_path) -> None:
    from tests.test_maddpg import TINY_CLI
    from toolkit import train
    from toolkit.checkpoint import load_checkpoint, load_state_dict_checked
    from toolkit.learned import MADDPGPolicy
    from toolkit.maddpg import MADDPGConfig, MADDPGTrainer
    from toolkit.policy import make_policy

    team = ["--set", "critic=team", "--set", "commands=velocity"]
    assert train.main(["marl-rvo", "--out", str(tmp_path / "hol"), *TINY_CLI, *team]) == 0
    parent = load_checkpoint(tmp_path / "hol" / "latest")
    assert train.main(["marl-rvo", "--dynamics", "unicycle", "--init-from", str(tmp_path / "hol" / "latest"),
                       "--out", str(tmp_path / "uni"), *TINY_CLI, *team, "--set", "batch_size=100000"]) == 0
    child = load_checkpoint(tmp_path / "uni" / "latest")  # no update ran: the parent's networks, unchanged
    assert child.meta["parent"]["key"] == "N3_K3_holonomic" and child.meta["action_dim"] == 2
    assert all(torch.equal(child.model[name], tensor) for name, tensor in parent.model.items())
    # the checkpoint's policy and the trainer's own act (validation) give the world the same actions
    config = MADDPGConfig.from_dict(child.meta["algo"])
    trainer = MADDPGTrainer(config, WorldConfig.from_dict(child.meta["world"]))
    load_state_dict_checked(trainer.agent, child.model, "test")
    policy = make_policy("marl-rvo", checkpoint=tmp_path / "uni" / "latest")
    assert isinstance(policy, MADDPGPolicy)
    world = World(WorldConfig.from_dict(child.meta["world"]), num_envs=4, seed=2)
    world.reset()
    policy.reset(world, np.arange(4))
    actions = policy.act(world)
    assert actions.shape == (4, 3, 2)
    np.testing.assert_allclose(actions, trainer.act(world.observations()), atol=1e-6)
