"""MADDPG internals: Bellman updates, gradient isolation between robots, replay semantics, smoothness of the
sigmoid-projected transition, the evaluation loop and the learned-policy registry."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from envs.config import WorldConfig
from envs.scenario import Scenario
from envs.world import World
from toolkit.evaluation import evaluate
from toolkit.learned import CallablePolicy
from toolkit.maddpg import MADDPG, Batch, MADDPGConfig, MADDPGTrainer, ReplayBuffer, measure_update_speed
from toolkit.policy import make_policy

torch.set_num_threads(1)
N, OBS, ACT = 3, 41, 3


def random_batch(size: int = 128, seed: int = 0, robots: int = N) -> Batch:
    g = torch.Generator().manual_seed(seed)
    return Batch(obs=torch.randn(size, robots, OBS, generator=g), actions=torch.rand(size, robots, ACT, generator=g) * 2 - 1,
                 rewards=-torch.rand(size, generator=g), next_obs=torch.randn(size, robots, OBS, generator=g),
                 dones=(torch.rand(size, generator=g) < 0.1).float())


def small_agent(share: bool = False, **changes) -> MADDPG:
    torch.manual_seed(0)
    return MADDPG(N, OBS, ACT, MADDPGConfig(hidden=32, share_parameters=share, **changes))


@pytest.mark.parametrize("share", [False, True])
def test_critic_updates_lower_the_bellman_error_on_a_fixed_batch(share: bool) -> None:
    agent = small_agent(share)
    batch = random_batch()
    before = agent.critic_loss(batch).item()
    for _ in range(30):
        agent.update(batch)
    after = agent.critic_loss(batch).item()  # targets recomputed with the (softly) updated target networks
    assert np.isfinite(after) and after < 0.5 * before


def test_bellman_target_bootstraps_on_truncation_but_not_on_termination() -> None:
    agent = small_agent()
    batch = random_batch(8)
    batch.dones[:] = torch.tensor([1, 0, 1, 0, 1, 0, 1, 0], dtype=torch.float32)
    targets = agent.bellman_targets(batch)
    terminal = batch.dones.bool()
    assert torch.allclose(targets[terminal], batch.rewards[terminal, None].expand(-1, N))
    assert not torch.allclose(targets[~terminal], batch.rewards[~terminal, None].expand(-1, N))


def test_actor_loss_of_robot_n_only_reaches_actor_n() -> None:
    agent = small_agent()
    batch = random_batch()
    losses = agent.actor_losses(batch)
    for n in range(N):
        agent.actors.zero_grad(set_to_none=True)
        losses[n].backward(retain_graph=True)
        for m, net in enumerate(agent.actors.nets):
            grads = [p.grad for p in net.parameters()]
            if m == n:
                assert all(g is not None for g in grads) and sum(g.abs().sum() for g in grads) > 0
            else:
                assert all(g is None or torch.count_nonzero(g) == 0 for g in grads)


@pytest.mark.parametrize("share", [False, True])
def test_actor_loss_differentiates_only_through_the_own_action(share: bool) -> None:
    """d loss_n / d a_m = 0 for m != n: the other robots' actions come from the buffer (also when shared)."""
    agent = small_agent(share)
    batch = random_batch(16)
    captured = {}

    original = agent.actors.forward

    def spy(obs):
        actions, pre = original(obs)
        actions.retain_grad()
        captured["actions"] = actions
        return actions, pre

    agent.actors.forward = spy  # type: ignore[method-assign]
    agent.config = dataclasses.replace(agent.config, actor_reg=0.0)
    for n in range(N):
        loss = agent.actor_losses(batch)[n]
        loss.backward()
        grad = captured["actions"].grad
        assert torch.count_nonzero(grad[:, n]) > 0
        assert all(torch.count_nonzero(grad[:, m]) == 0 for m in range(N) if m != n)


def test_actors_are_decentralized() -> None:
    agent = small_agent()
    obs = torch.randn(4, N, OBS)
    actions, _ = agent.actors(obs)
    changed = obs.clone()
    changed[:, 1] += 5.0
    new_actions, _ = agent.actors(changed)
    assert torch.equal(actions[:, 0], new_actions[:, 0]) and torch.equal(actions[:, 2], new_actions[:, 2])
    assert not torch.equal(actions[:, 1], new_actions[:, 1])
    assert actions.abs().max() <= 1.0


def test_update_keeps_critics_trainable_and_moves_targets_softly() -> None:
    agent = small_agent(tau=0.01)
    batch = random_batch()
    target_before = [p.clone() for p in agent.target_critics.parameters()]
    metrics = agent.update(batch)
    assert all(np.isfinite(v) for v in metrics.values())
    assert all(p.requires_grad for p in agent.critics.parameters())
    moved = [(p - q).abs().max().item() for p, q in zip(agent.target_critics.parameters(), target_before)]
    assert max(moved) > 0
    online = [(p - q).abs().max().item() for p, q in zip(agent.critics.parameters(), target_before)]
    assert max(moved) < max(online)


def test_replay_buffer_wraps_around() -> None:
    buffer = ReplayBuffer(10, 2, 4, 3)
    for step in range(4):
        value = np.full((3, 2, 4), float(step))
        buffer.add(value, np.zeros((3, 2, 3)), np.full(3, float(step)), value, np.zeros(3))
    assert buffer.size == 10 and buffer.position == 2
    assert buffer.rewards.tolist() == [3, 3, 0, 1, 1, 1, 2, 2, 2, 3]  # the oldest two of step 0 overwritten
    sample = buffer.sample(5, torch.Generator().manual_seed(0))
    assert sample.obs.shape == (5, 2, 4) and sample.actions.shape == (5, 2, 3)


def test_trainer_stores_raw_actions_and_terminated_only_and_resets_finished_envs() -> None:
    config = MADDPGConfig(num_envs=4, hidden=16, batch_size=8, learning_starts=0, buffer_size=100)
    world = WorldConfig(episode_length=3, safety="sigmoid")
    trainer = MADDPGTrainer(config, world)
    trainer.total_timesteps = 100
    for _ in range(7):
        trainer.collect()
    assert trainer.steps == 28 and trainer.buffer.size == 28
    assert trainer.buffer.dones.sum() == 0  # every episode was truncated: nothing terminal is stored
    assert len(trainer.finished) == 8  # two rounds of 4 truncated episodes, then resets
    assert (trainer.world.steps == 1).all()
    actions = trainer.buffer.actions[:28]
    assert actions.abs().max() <= 1.0 and actions.abs().max() > 0.5  # policy actions, not projected velocities


def test_sigmoid_projection_keeps_the_transition_smooth_in_the_action() -> None:
    """Finite-difference slope of the next position w.r.t. the action, with the projection active.

    Two robots closing head on; robot 0's lateral force sweeps through 0. The min projection jumps from
    one side of the velocity obstacle to the other (unbounded slope); the sigmoid stays within a few
    times the free slope ``max_force * dt^2 / mass``.
    """
    samples = 2001
    lateral = np.linspace(-0.3, 0.3, samples) + 1e-4
    slopes = {}
    for safety in ("sigmoid", "min"):
        config = WorldConfig(robots=2, obstacles=0, safety=safety, force_noise_std=0.0)
        one = Scenario.from_dict({"starts": [[-0.17, 0.0], [0.17, 0.0]], "goals": [[0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]]})
        world = World(config, num_envs=samples)
        world.reset(scenarios=Scenario.concatenate([one] * samples))
        actions = np.zeros((samples, 2, 3))
        actions[:, 0, 0], actions[:, 1, 0] = 1.0, -1.0
        world.step(actions)  # now closing at 1 m/s, each inside the other's sensing range
        actions[:, 0, 1] = lateral
        result = world.step(actions)
        assert result.projected[:, 0].all() and not result.braked.any()
        position = world.positions[:, 0]
        slopes[safety] = np.linalg.norm(np.diff(position, axis=0), axis=-1) / np.diff(lateral)
    free = config.max_force * config.dt ** 2 / config.mass
    assert np.isfinite(slopes["sigmoid"]).all() and slopes["sigmoid"].max() < 5 * free
    assert slopes["min"].max() > 100 * free  # the discontinuity the sigmoid removes


def test_evaluation_counts_success_time_and_collisions() -> None:
    config = WorldConfig(episode_length=40)

    def still(obs: np.ndarray) -> np.ndarray:
        return np.zeros(obs.shape[:2] + (3,))

    result = evaluate(CallablePolicy(still, "none"), config, episodes=6, num_envs=4)
    assert result.episodes == 6 and result.success_rate == 0.0 and np.isnan(result.mean_time_to_goal)
    assert (result.steps == 40).all() and (result.collisions == 0).all()
    again = evaluate(CallablePolicy(still, "none"), config, episodes=6, num_envs=6)
    assert np.array_equal(result.returns, again.returns)  # episode i does not depend on the batch


def test_learned_policies_are_registered_and_name_the_missing_checkpoint() -> None:
    for name, safety in (("marl", "none"), ("marl-rvo", "min"), ("cppo", "min")):
        policy = make_policy(name)
        assert policy.safety == safety
    world = World(WorldConfig(robots=7, obstacles=1), num_envs=1)
    world.reset(seed=0)
    with pytest.raises(FileNotFoundError, match=r"(?s)checkpoints/marl-rvo/N7_K1_holonomic.*python -m toolkit.train marl-rvo"):
        make_policy("marl-rvo").reset(world, np.zeros(1, dtype=np.int64))


def test_update_speed_probe_runs() -> None:
    speed = measure_update_speed(robots=3, batch_size=64, hidden=16, seconds=0.2)
    assert speed["updates_per_s"] > 0


def test_potential_shaping_adds_gamma_phi_next_minus_phi_and_is_off_by_default() -> None:
    from toolkit.maddpg import coverage_potential

    world_config = WorldConfig(safety="sigmoid")
    plain = MADDPGTrainer(MADDPGConfig(num_envs=4, hidden=16, learning_starts=0, buffer_size=100), world_config)
    shaped = MADDPGTrainer(MADDPGConfig(num_envs=4, hidden=16, learning_starts=0, buffer_size=100, shaping_weight=2.0),
                           world_config)
    before = coverage_potential(shaped.world)
    assert before.shape == (4,) and (before < 0).all()
    for trainer in (plain, shaped):
        trainer.total_timesteps = 100
        trainer.collect()
    after = coverage_potential(shaped.world)
    raw = plain.buffer.rewards[:4].double().numpy()  # same seed: same scenarios and actions
    expected = raw + 2.0 * (0.95 * after - before)
    assert np.allclose(shaped.buffer.rewards[:4].double().numpy(), expected, atol=1e-5)


def test_nearest_goal_order_is_a_per_robot_permutation_of_the_goal_slots() -> None:
    from envs.observation import GOAL_FEATURES, OWN_FEATURES
    from toolkit.maddpg import order_goals

    world = World(WorldConfig(robots=4, obstacles=2), num_envs=8, seed=3)
    obs = torch.as_tensor(world.reset())
    ordered = order_goals(obs, 4, "nearest")
    span = slice(OWN_FEATURES, OWN_FEATURES + GOAL_FEATURES * 4)
    goals, sorted_goals = obs[..., span].unflatten(-1, (4, 4)), ordered[..., span].unflatten(-1, (4, 4))
    distances = sorted_goals[..., :2].norm(dim=-1)
    assert (distances[..., 1:] >= distances[..., :-1]).all()  # nearest first, for every robot
    nearest = torch.as_tensor(world.goal_distances()).min(dim=-1).values.float()
    assert torch.allclose(distances[..., 0], nearest, atol=1e-5)
    # same multiset of goal rows, nothing else touched
    key = lambda g: g[..., 0] * 1000 + g[..., 1]  # noqa: E731
    assert torch.equal(key(goals).sort(-1).values, key(sorted_goals).sort(-1).values)
    assert torch.equal(ordered[..., :OWN_FEATURES], obs[..., :OWN_FEATURES])
    assert torch.equal(ordered[..., span.stop:], obs[..., span.stop:])
    assert order_goals(obs, 4, "global") is obs
    with pytest.raises(ValueError, match="goal_order"):
        MADDPGConfig(goal_order="alphabetical")


def test_per_robot_dense_term_and_effort_penalty_reach_each_robots_critic() -> None:
    from toolkit.maddpg import assignment_potential

    world_config = WorldConfig(safety="sigmoid")
    base = dict(num_envs=4, hidden=16, learning_starts=0, buffer_size=100)
    plain = MADDPGTrainer(MADDPGConfig(**base), world_config)
    per_robot = MADDPGTrainer(MADDPGConfig(**base, dense_weight=2.0, dense_per_robot=True, effort_weight=0.5), world_config)
    for trainer in (plain, per_robot):
        trainer.total_timesteps = 100
        trainer.collect()
    share = assignment_potential(per_robot.world, per_robot=True)  # (B, N), sums to the team potential
    assert share.shape == (4, 3)
    assert np.allclose(share.sum(axis=1), assignment_potential(per_robot.world))
    actions = per_robot.buffer.actions[:4].double().numpy()
    expected = (plain.buffer.rewards[:4].double().numpy()[:, None] + 2.0 * share
                - 0.5 * np.square(actions).sum(axis=2))
    assert per_robot.buffer.rewards.shape == (100, 3)
    assert np.allclose(per_robot.buffer.rewards[:4].double().numpy(), expected, atol=1e-5)


def test_fine_goal_features_append_centimetre_offsets_to_actor_and_critic_inputs() -> None:
    from envs.observation import GOAL_FEATURES, OWN_FEATURES
    from toolkit.maddpg import GoalFeatures

    world = World(WorldConfig(robots=3, obstacles=3), num_envs=4, seed=5)
    obs = torch.as_tensor(world.reset())
    features = GoalFeatures(3, fine_scale=0.05)
    seen = features(obs)
    assert features.extra == 6 and seen.shape == (4, 3, obs.shape[-1] + 6)
    assert torch.equal(seen[..., :obs.shape[-1]], obs)
    offsets = obs[..., OWN_FEATURES:OWN_FEATURES + 3 * GOAL_FEATURES].unflatten(-1, (3, GOAL_FEATURES))[..., :2]
    assert torch.allclose(seen[..., obs.shape[-1]:], torch.tanh(offsets / 0.05).flatten(-2))
    agent = MADDPG(3, obs.shape[-1], 3, MADDPGConfig(hidden=16, goal_fine_scale=0.05))
    assert agent.actors.nets[0][0].in_features == obs.shape[-1] + 6
    assert agent.act(obs.numpy()).shape == (4, 3, 3)
    batch = Batch(obs=obs, actions=torch.zeros(4, 3, 3), rewards=torch.zeros(4), next_obs=obs, dones=torch.zeros(4))
    assert np.isfinite(agent.update(batch)["loss/critic"])
