"""MADDPG internals: Bellman updates, gradient isolation between robots, replay semantics, smoothness of the
sigmoid-projected transition, the evaluation loop, the learned-policy registry, the training signals of
``toolkit/rewards.py`` and the size-agnostic set networks of ``toolkit/networks.py``."""

from __future__ import annotations

import copy
import dataclasses
import itertools

import numpy as np
import pytest
import torch

from envs.config import WorldConfig
from envs.scenario import Scenario
from envs.world import World
from toolkit.evaluation import evaluate
from toolkit.learned import CallablePolicy
from evaluate.bench_maddpg import measure_update_speed
from toolkit import rewards
from toolkit.maddpg import MADDPG, Batch, MADDPGConfig, MADDPGTrainer, ReplayBuffer, member_networks
from toolkit.policy import make_policy
from toolkit.networks import SetCritic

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
@pytest.mark.slow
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


def reference_update(agent: MADDPG, nets: dict[str, torch.nn.Module], optimizers: dict[str, torch.optim.Optimizer],
                     batch: Batch) -> None:
    """The MADDPG round over separate tensors (``backward``, ``clip_grad_norm_`` per member network, fused Adam
    per tensor, ``_foreach_lerp_`` targets) on copies ``nets`` of ``agent``'s networks."""
    c = agent.config
    shadow = MADDPG(agent.robots, agent.obs_dim, agent.action_dim, c)
    for name, net in nets.items():
        setattr(shadow, name, net)
    targets = shadow.bellman_targets(batch)
    for part, loss_of in (("critics", lambda: shadow.critic_loss(batch, targets)),
                          ("actors", lambda: shadow.actor_losses(batch).sum())):
        optimizers[part].zero_grad(set_to_none=True)
        others = list(nets["critics"].parameters()) if part == "actors" else []
        for q in others:
            q.requires_grad_(False)
        loss_of().backward()
        for q in others:
            q.requires_grad_(True)
        for member in member_networks(nets[part]):
            torch.nn.utils.clip_grad_norm_(member.parameters(), c.grad_clip)
        optimizers[part].step()
    for target, source in (("target_actors", "actors"), ("target_critics", "critics")):
        with torch.no_grad():
            torch._foreach_lerp_(list(nets[target].parameters()), list(nets[source].parameters()), c.tau)


@pytest.mark.parametrize("changes", [{"share": True, "critic": "team"}, {"share": False}, {"share": True}])
def test_flat_parameter_update_is_the_per_tensor_update(changes: dict) -> None:
    """One flat tensor per network (toolkit/flat_parameters.py) does what clip_grad_norm_ per member network, Adam
    per tensor and the per-tensor soft update do: the parameters agree after 40 rounds, with clipping active."""
    changes = dict(changes)
    agent = small_agent(changes.pop("share"), grad_clip=0.05, **changes)
    nets = {name: copy.deepcopy(getattr(agent, name)) for name in ("actors", "critics", "target_actors", "target_critics")}
    for net in nets.values():
        for p in net.parameters():  # plain per-tensor storage, not views of one flat tensor
            p.data = p.data.clone()
    optimizers = {"actors": torch.optim.Adam(nets["actors"].parameters(), lr=agent.config.actor_lr, fused=True),
                  "critics": torch.optim.Adam(nets["critics"].parameters(), lr=agent.config.critic_lr, fused=True)}
    for i in range(40):
        batch = random_batch(64, seed=i)
        metrics = agent.update(batch)
        reference_update(agent, nets, optimizers, batch)
    assert metrics["grad/critic_norm"] > agent.config.grad_clip  # the clipping was active
    for name, net in nets.items():
        for (key, ours), theirs in zip(getattr(agent, name).state_dict().items(), net.state_dict().values()):
            torch.testing.assert_close(ours, theirs, rtol=1e-5, atol=1e-6, msg=f"{name}.{key}")


def test_adam_state_of_separate_tensors_resumes_on_the_flat_weights() -> None:
    """A training state saved before the weights were flat (one Adam entry per tensor) loads and goes on as the
    per-tensor optimizer would."""
    from toolkit.flat_parameters import flat_adam_state

    agent = small_agent(True, critic="team")
    for i in range(3):
        agent.update(random_batch(32, seed=i))
    state = agent.critic_optimizer.state_dict()
    params = agent.flat["critics"].params
    separate = {"state": {}, "param_groups": [{**state["param_groups"][0], "params": list(range(len(params)))}]}
    offset = 0
    for i, p in enumerate(params):
        n = p.numel()
        separate["state"][i] = {"step": state["state"][0]["step"].clone(),
                                **{k: state["state"][0][k][offset:offset + n].view_as(p).clone() for k in ("exp_avg", "exp_avg_sq")}}
        offset += n
    merged = flat_adam_state(separate)
    for key in ("exp_avg", "exp_avg_sq"):
        assert torch.equal(merged["state"][0][key], state["state"][0][key])
    assert merged["param_groups"][0]["params"] == [0] and float(merged["state"][0]["step"]) == 3.0
    before = agent.flat["critics"].data.clone()
    agent.critic_optimizer.load_state_dict(merged)
    agent.update(random_batch(32, seed=9))  # the loaded state steps the flat weights, and the networks see it
    assert float(agent.critic_optimizer.state_dict()["state"][0]["step"]) == 4.0
    assert not torch.equal(agent.flat["critics"].data, before)
    assert torch.equal(torch.cat([p.detach().reshape(-1) for p in agent.critics.parameters()]), agent.flat["critics"].data)


def test_replay_buffer_wraps_around() -> None:
    buffer = ReplayBuffer(10, 2, 4, 3)
    for step in range(4):
        value = np.full((3, 2, 4), float(step))
        buffer.add(value, np.zeros((3, 2, 3)), np.full(3, float(step)), value, np.zeros(3))
    assert buffer.size == 10 and buffer.position == 2
    assert buffer.rewards.tolist() == [3, 3, 0, 1, 1, 1, 2, 2, 2, 3]  # the oldest two of step 0 overwritten
    sample = buffer.sample(5, torch.Generator().manual_seed(0))
    assert sample.obs.shape == (5, 2, 4) and sample.actions.shape == (5, 2, 3)
    saved = buffer.state_dict()  # full: what save_replay writes is the size nbytes announces
    assert buffer.nbytes == sum(t.element_size() * t.nelement() for name, t in saved.items() if name != "position")
    assert buffer.nbytes == 10 * (2 * 2 * 4 + 2 * 3 + 3) * 4  # obs, next_obs, actions, reward, done, discount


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
    # the path is the repository-relative one, so a comparison file records the same reason on every clone
    with pytest.raises(FileNotFoundError, match=r"(?s)at checkpoints/marl-rvo/N7_K1_holonomic for.*python -m toolkit.train marl-rvo"):
        make_policy("marl-rvo").reset(world, np.zeros(1, dtype=np.int64))


def test_update_speed_probe_runs() -> None:
    speed = measure_update_speed(robots=3, seconds=0.2, config=MADDPGConfig(batch_size=64, hidden=16, network="set"))
    assert speed["updates_per_s"] > 0 and speed["network"] == "set"


# --- training signals ------------------------------------------------------------------------------
def _collect_once(**changes) -> MADDPGTrainer:
    trainer = MADDPGTrainer(MADDPGConfig(num_envs=4, hidden=16, learning_starts=0, buffer_size=100, **changes),
                            WorldConfig(safety="sigmoid"))
    trainer.total_timesteps = 100
    return trainer


@pytest.mark.parametrize("signal", ["nearest", "assignment"])
def test_potential_shaping_adds_gamma_phi_next_minus_phi_and_is_off_by_default(signal: str) -> None:
    plain, shaped = _collect_once(), _collect_once(shaping_weight=2.0, reward_signal=signal)
    before = rewards.potential(shaped.world, signal)
    assert before.shape == (4,) and (before < 0).all()
    for trainer in (plain, shaped):
        trainer.collect()
    after = rewards.potential(shaped.world, signal)
    raw = plain.buffer.rewards[:4].double().numpy()  # same seed: same scenarios and actions
    assert np.allclose(shaped.buffer.rewards[:4].double().numpy(), raw + 2.0 * (0.95 * after - before), atol=1e-5)


def test_per_robot_dense_term_reaches_each_robots_critic() -> None:
    plain, per_robot = _collect_once(), _collect_once(dense_weight=2.0, dense_per_robot=True, reward_signal="assignment")
    for trainer in (plain, per_robot):
        trainer.collect()
    share = rewards.assignment_terms(per_robot.world)  # (B, N): each robot's term of the best assignment
    assert share.shape == (4, 3)
    cost = per_robot.world.goal_distances() + per_robot.world.heading_distances()
    best = min(sum(cost[0, i, p[i]] for i in range(3)) for p in itertools.permutations(range(3)))
    assert np.isclose(-share[0].sum(), best)  # really the optimal permutation
    expected = plain.buffer.rewards[:4].double().numpy()[:, None] + 2.0 * share
    assert per_robot.buffer.rewards.shape == (100, 3)
    assert np.allclose(per_robot.buffer.rewards[:4].double().numpy(), expected, atol=1e-5)


def test_assignment_free_signal_is_one_team_reward_and_refuses_per_robot_rewards() -> None:
    trainer = _collect_once(dense_weight=1.0, shaping_weight=1.0, shaping_precision=1.0)
    trainer.collect()
    assert trainer.buffer.rewards.shape == (100,)  # one value per transition, the same for every robot
    assert trainer.config.assignment_free and not MADDPGConfig(reward_signal="assignment", dense_weight=1.0).assignment_free
    with pytest.raises(ValueError, match="dense_per_robot"):
        MADDPGConfig(dense_weight=1.0, dense_per_robot=True)  # nearest is the default signal
    with pytest.raises(ValueError, match="network"):
        MADDPGConfig(network="set", reward_signal="assignment", dense_weight=1.0, dense_per_robot=True)


def _relabeled_world(robot_order: np.ndarray, goal_order: np.ndarray, obstacle_order: np.ndarray,
                     robots: int = 4, obstacles: int = 3, envs: int = 6) -> tuple[World, World]:
    """The same scenes with robots, goals and obstacles relabeled (no actuator noise: it is drawn per robot slot)."""
    config = WorldConfig(robots=robots, obstacles=obstacles, safety="sigmoid", force_noise_std=0.0)
    world = World(config, num_envs=envs, seed=11)
    world.reset()
    s = world.scenario()
    other = World(config, num_envs=envs, seed=11)
    other.reset(scenarios=Scenario(s.starts[:, robot_order], s.start_headings[:, robot_order], s.goals[:, goal_order],
                                   s.obstacle_centres[:, obstacle_order], s.obstacle_radii[:, obstacle_order]))
    return world, other


def test_no_marl_rvo_reward_term_changes_when_goals_and_robots_are_relabeled() -> None:
    """The team reward (world terms + the trainer's assignment-free shaping, dense term and well) of the shipped
    marl-rvo recipe is the same number after relabeling goals and robots, and for every robot."""
    from toolkit.train import load_config

    config = MADDPGConfig.from_dict(load_config("marl-rvo")["algo"])
    assert config.assignment_free and not config.per_robot_rewards
    signal = config.training_signal
    world, other = _relabeled_world(np.array([2, 0, 3, 1]), np.array([3, 1, 0, 2]), np.array([1, 2, 0]))
    actions = np.random.default_rng(0).uniform(-1, 1, (6, 4, world.action_dim))
    befores = [signal.before(w) for w in (world, other)]
    results = [world.step(actions), other.step(actions[:, [2, 0, 3, 1]])]
    values = [signal.rewards(w, r.rewards, r.terminated, b) for w, r, b in zip((world, other), results, befores)]
    assert values[0].shape == (6,)
    assert np.allclose(values[0], values[1], atol=1e-9)
    assert np.allclose(rewards.nearest_terms(world, 1.0).sum(1), rewards.nearest_terms(other, 1.0).sum(1))


def test_the_retired_chamfer_signal_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="'chamfer' was removed"):  # sessions 6 and 27: no help at N = 3 or N = 5
        MADDPGConfig(reward_signal="chamfer", dense_weight=1.0)
    assert "chamfer" not in rewards.TERMS


def test_the_heading_gate_keeps_the_metric_at_the_goal_and_drops_the_heading_far_from_it() -> None:
    """``heading_range`` r: cost d + exp(-d / r) D_c. A robot on its goal keeps the full heading error (coverage is
    unchanged), a robot 0.5 m away keeps exp(-5) of it; the gated signal stays relabeling-invariant."""
    world, other = _relabeled_world(np.array([2, 0, 3, 1]), np.array([3, 1, 0, 2]), np.array([1, 2, 0]))
    d, heading = world.goal_distances(), world.heading_distances()
    gated = rewards.pair_costs(world, heading_range=0.1)
    assert np.allclose(gated, d + np.exp(-d / 0.1) * heading) and np.allclose(rewards.pair_costs(world), d + heading)
    far = d > 0.5
    assert far.any() and np.all(gated[far] - d[far] <= np.exp(-5.0) * 2 + 1e-12)  # D_c <= 2
    s = world.scenario()
    on_goal = World(world.config, num_envs=6, seed=11)  # robot 0 on goal 0's position, facing away from its heading
    starts, headings = s.starts.copy(), s.start_headings.copy()
    starts[:, 0], headings[:, 0] = s.goals[:, 0, :2], s.goals[:, 0, 2] + np.pi / 2
    on_goal.reset(scenarios=Scenario(starts, headings, s.goals, s.obstacle_centres, s.obstacle_radii))
    assert np.allclose(rewards.pair_costs(on_goal, 0.1)[:, 0, 0], 1.0, atol=1e-6)  # the full D_c = 1 - cos(pi/2)
    signal = MADDPGConfig(heading_range=0.1, shaping_weight=1.0, dense_weight=1.0).training_signal
    assert np.allclose(signal.before(world), signal.before(other))
    assert np.allclose(rewards.nearest_terms(world, 1.0, 0.1).sum(1), rewards.nearest_terms(other, 1.0, 0.1).sum(1))
    with pytest.raises(ValueError, match="heading_range"):
        MADDPGConfig(heading_range=-0.1)


def test_retired_options_load_at_their_only_value_and_are_refused_otherwise() -> None:
    old = {"goal_order": "global", "effort_weight": 0.0, "target_noise": 0.0, "policy_delay": 1, "reward_scale": 1.0,
           "shaping_per_robot": False, "goal_fine_scale": 0.0, "target_noise_clip": 0.5, "shaping_potential": "assignment",
           "dense_weight": 1.0, "dense_per_robot": True, "hidden": 64, "turn_command": False,
           "alignment_weight": 0.0, "turn_rate_range": 1.0}
    config = MADDPGConfig.from_dict(old)
    assert config.reward_signal == "assignment" and config.network == "mlp"
    with pytest.raises(ValueError, match="goal_order"):
        MADDPGConfig.from_dict({**old, "goal_order": "nearest"})
    with pytest.raises(ValueError, match="goal_teammate"):
        MADDPGConfig.from_dict({**old, "goal_teammate": True})
    assert MADDPGConfig.from_dict({**old, "action_gain": 1.25}).action_gain == 1.25  # restored in session 37
    assert MADDPGConfig.from_dict({**old, "turn_command": True}).turn_command  # restored in session 25
    with pytest.raises(ValueError, match="alignment_weight"):
        MADDPGConfig.from_dict({**old, "alignment_weight": 0.5})
    with pytest.raises(ValueError, match="turn_rate_range"):  # retired in session 26
        MADDPGConfig.from_dict({**old, "turn_command": True, "turn_rate_range": 0.5})


# --- size-agnostic networks --------------------------------------------------------------------------
def _set_agent(hidden: int = 16) -> MADDPG:
    torch.manual_seed(0)
    return MADDPG(4, 7 + 4 * 4 + 5 * 3 + 4 * 3, 3, MADDPGConfig(network="set", hidden=hidden, heads=4))


def test_set_networks_are_equivariant_and_invariant_under_relabeling() -> None:
    """Permuting robots permutes the actor's actions and leaves the team Q unchanged; permuting goals or
    obstacles changes neither (the scenes are placed so that no two sensed entities tie in distance)."""
    robot_order, goal_order, obstacle_order = np.array([2, 0, 3, 1]), np.array([3, 1, 0, 2]), np.array([1, 2, 0])
    world, other = _relabeled_world(robot_order, goal_order, obstacle_order)
    agent = _set_agent()
    obs, obs_other = (torch.as_tensor(w.observations()) for w in (world, other))
    actions, _ = agent.actors(obs)
    actions_other, _ = agent.actors(obs_other)
    assert torch.allclose(actions[:, robot_order], actions_other, atol=1e-5)
    assert actions.std(dim=1).mean() > 1e-3  # not a constant: robots act differently
    _assert_team_value_is_relabeling_invariant(agent, obs, obs_other, robot_order)


def _assert_team_value_is_relabeling_invariant(agent: MADDPG, obs: torch.Tensor, obs_other: torch.Tensor,
                                               robot_order: np.ndarray) -> None:
    """The team ``Q`` of the relabeled scene (robots permuted with their actions) equals the original's and
    depends on the actions."""
    joint = torch.rand(obs.shape[0], obs.shape[1], 3) * 2 - 1
    q = agent.critics(obs, joint)
    assert q.shape == (obs.shape[0],)
    assert torch.allclose(q, agent.critics(obs_other, joint[:, robot_order]), atol=1e-5)
    assert not torch.allclose(q, agent.critics(obs, joint.flip(-1)), atol=1e-5)  # Q does depend on the actions


def test_the_set_critic_beside_mlp_actors_is_invariant_to_relabeling_and_runs_at_any_team_size() -> None:
    """``critic: set`` with the MLP actors: the team value is the size-agnostic ``SetCritic`` (unchanged when
    robots, with their actions, goals or obstacles are relabeled), and its weights run at N = 3 and N = 5."""
    robot_order, goal_order, obstacle_order = np.array([2, 0, 3, 1]), np.array([3, 1, 0, 2]), np.array([1, 2, 0])
    world, other = _relabeled_world(robot_order, goal_order, obstacle_order)
    torch.manual_seed(0)
    agent = MADDPG(4, world.obs_dim, 3, MADDPGConfig(hidden=16, share_parameters=True, critic="set"))
    assert isinstance(agent.critics, SetCritic) and agent.team_critic
    obs, obs_other = (torch.as_tensor(w.observations()) for w in (world, other))
    _assert_team_value_is_relabeling_invariant(agent, obs, obs_other, robot_order)
    five = World(WorldConfig(robots=5, obstacles=2), num_envs=3, seed=1)
    larger = MADDPG(5, five.obs_dim, 3, MADDPGConfig(hidden=16, share_parameters=True, critic="set"))
    larger.critics.load_state_dict(agent.critics.state_dict())  # the same parameter shapes at another N and K
    assert larger.critics(torch.as_tensor(five.reset()), torch.zeros(3, 5, 3)).shape == (3,)
    with pytest.raises(ValueError, match="critic: 'set'"):
        MADDPGConfig(critic="set", reward_signal="assignment", dense_weight=1.0, dense_per_robot=True)


def test_one_set_network_runs_at_any_team_size_and_warm_starts_a_larger_team() -> None:
    small = MADDPGTrainer(MADDPGConfig(network="set", hidden=16, num_envs=2, buffer_size=64), WorldConfig(robots=3, obstacles=3))
    large = MADDPGTrainer(MADDPGConfig(network="set", hidden=16, num_envs=2, buffer_size=64, seed=5),
                          WorldConfig(robots=5, obstacles=2))
    large.load(small.model_state(), None)  # a warm start: another N and K, the same parameter shapes
    obs5 = large.world.observations()
    assert torch.equal(torch.as_tensor(small.agent.act(obs5)), torch.as_tensor(large.agent.act(obs5)))
    assert large.act(obs5).shape == (2, 5, 3) and small.act(small.world.observations()).shape == (2, 3, 3)
    for name, tensor in small.model_state().items():
        assert torch.equal(large.model_state()[name], tensor)


@pytest.mark.parametrize("network", ["set", "mlp", "mlp+set"])
def test_team_critic_actor_step_uses_every_robots_action_gradient(network: str) -> None:
    """One team critic (the set pair, the MLPs with ``critic: team``, or the MLP actors with the set critic)
    reads every robot's action, and the actor step moves every robot's action along that critic's gradient."""
    if network == "set":
        agent = _set_agent()
    else:
        torch.manual_seed(0)
        critic = "set" if network == "mlp+set" else "team"
        agent = MADDPG(4, 7 + 4 * 4 + 5 * 3 + 4 * 3, 3, MADDPGConfig(hidden=16, share_parameters=True, critic=critic))
    world = World(WorldConfig(robots=4, obstacles=3), num_envs=8, seed=2)
    obs = torch.as_tensor(world.reset())
    actions = torch.zeros(8, 4, 3, requires_grad=True)
    agent.critics(obs, actions).sum().backward()  # the one team value reads every robot's action
    assert all(torch.count_nonzero(actions.grad[:, n]) > 0 for n in range(4))
    batch = Batch(obs=obs, actions=torch.zeros(8, 4, 3), rewards=-torch.ones(8), next_obs=obs, dones=torch.zeros(8))
    before = agent.critic_loss(batch).item()
    for _ in range(40):
        metrics = agent.update(batch)
    assert agent.bellman_targets(batch).shape == (8, 1)
    assert np.isfinite(metrics["loss/actor"]) and agent.critic_loss(batch).item() < before
    policy_actions = agent.actors(agent.inputs(obs))[0].detach().requires_grad_(True)
    agent.critics(agent.inputs(obs), policy_actions).sum().backward()
    step = 1e-2 * policy_actions.grad / policy_actions.grad.norm()
    with torch.no_grad():  # the actor loss is -Q: a small step along dQ/da raises the team value
        assert (agent.critics(agent.inputs(obs), policy_actions + step) > agent.critics(agent.inputs(obs), policy_actions)).float().mean() > 0.9


def test_team_critic_refuses_per_robot_rewards_and_unknown_critics() -> None:
    with pytest.raises(ValueError, match="critic: 'team'"):
        MADDPGConfig(critic="team", reward_signal="assignment", dense_weight=1.0, dense_per_robot=True)
    with pytest.raises(ValueError, match="critic: unknown 'joint'"):
        MADDPGConfig(critic="joint")


# --- recipes through the training CLI ------------------------------------------------------------------
SET_NETWORK = ["--set", "network=set"]  # the size-agnostic networks (the YAML default is the MLP)
TINY_CLI = ["--num-envs", "8", "--eval-every", "160", "--eval-episodes", "2", "--no-progress", "--timesteps", "320",
            "--set", "test_episodes=2", "--set", "select_episodes=2", "--set", "world.episode_length=20", "--set", "checkpoint_every=160",
            "--set", "hidden=16", "--set", "batch_size=32", "--set", "learning_starts=64", "--set", "buffer_size=1000"]


@pytest.mark.parametrize("method", ["marl-rvo", "marl", "marl-rvo-assigned", "marl-assigned"])
def test_each_maddpg_recipe_trains_through_the_cli(method: str, tmp_path) -> None:
    import yaml

    from toolkit import train

    assert train.main([method, "--out", str(tmp_path / method), *TINY_CLI]) == 0
    config = yaml.safe_load((tmp_path / method / "config.yaml").read_text())
    algo = MADDPGConfig.from_dict(config["algo"])
    assert algo.assignment_free == (not method.endswith("assigned"))
    assert algo.network == "mlp"
    assert (method in ("marl", "marl-assigned")) == (config["train_safety"] == "none")


@pytest.mark.slow
def test_warm_start_loads_a_smaller_teams_checkpoint_and_records_the_chain(tmp_path) -> None:
    import json

    from toolkit import train
    from toolkit.checkpoint import load_checkpoint

    assert train.main(["marl-rvo", "--robots", "3", "--out", str(tmp_path / "n3"), *TINY_CLI, *SET_NETWORK]) == 0
    parent = load_checkpoint(tmp_path / "n3" / "latest")
    assert train.main(["marl-rvo", "--robots", "4", "--obstacles", "2", "--init-from", str(tmp_path / "n3" / "latest"),
                       "--out", str(tmp_path / "n4"), *TINY_CLI, *SET_NETWORK, "--set", "batch_size=100000"]) == 0
    # (a batch larger than the buffer: no update ran, so the networks must still be exactly the parent's)
    child = load_checkpoint(tmp_path / "n4" / "latest")
    assert child.meta["parent"]["key"] == "N3_K3_holonomic" and child.meta["parent"]["steps"] == parent.meta["steps"]
    assert all(torch.equal(child.model[name], tensor) for name, tensor in parent.model.items())
    results = json.loads((tmp_path / "n4" / "results.json").read_text())
    assert results["chain_wall_time_s"] >= results["wall_time_s"] + parent.meta["wall_time_s"] - 0.2
    from toolkit.ship import ship

    record = (ship(tmp_path / "n4", tmp_path / "shipped") / "TRAINING.md").read_text()
    assert "Warm start (curriculum) from" in record and "N3_K3_holonomic" in record and "whole chain" in record
    with pytest.raises(SystemExit, match="init-from"):  # an MLP checkpoint cannot start a set-network run
        train.main(["marl-rvo-assigned", "--robots", "4", "--init-from", str(tmp_path / "n3" / "latest"),
                    "--out", str(tmp_path / "bad"), *TINY_CLI])


def test_cppo_trains_on_the_same_world_and_team_reward_as_marl_rvo() -> None:
    from toolkit.cppo import CPPOConfig, SignalVecEnv
    from toolkit.train import load_config, world_configs

    marl, cppo = load_config("marl-rvo"), load_config("cppo")
    assert world_configs(marl)[0] == world_configs(cppo)[0]  # the same training world (reward weights, sigmoid c)
    maddpg_signal = MADDPGConfig.from_dict(marl["algo"]).training_signal
    assert CPPOConfig.from_dict(cppo["algo"]).training_signal == maddpg_signal
    # SignalVecEnv's rewards are the signal's rewards of the step's final states (before the auto-reset)
    world_config = world_configs(cppo)[0]
    env = SignalVecEnv(maddpg_signal, num_envs=4, config=world_config)
    env.seed(3)
    env.reset()
    twin = World(world_config, num_envs=4)
    twin.reset(scenarios=env.world.scenario(), noise_keys=env.world.noise_keys)
    actions = np.random.default_rng(1).uniform(-1, 1, (4, 3 * env.world.action_dim))
    before = maddpg_signal.before(twin)
    result = twin.step(actions.reshape(4, 3, -1))
    _, rewards, _, _ = env.step(actions)
    assert np.allclose(rewards, maddpg_signal.rewards(twin, result.rewards, result.terminated, before), atol=1e-5)
    assert not np.allclose(rewards, result.rewards, atol=1e-3)  # the signal is really there


@pytest.mark.slow
def test_an_explicit_set_network_checkpoint_runs_at_other_team_sizes(tmp_path) -> None:
    from toolkit import train
    from toolkit.checkpoint import CheckpointError

    assert train.main(["marl-rvo", "--robots", "3", "--out", str(tmp_path / "n3"), *TINY_CLI, *SET_NETWORK]) == 0
    for robots, obstacles in ((3, 3), (5, 2), (2, 4)):
        result = evaluate(make_policy("marl-rvo", checkpoint=tmp_path / "n3" / "latest"),
                          WorldConfig(robots=robots, obstacles=obstacles), episodes=2)
        assert result.steps.shape == (2,)
    with pytest.raises(CheckpointError, match="dynamics"):  # another robot model is another action semantics
        evaluate(make_policy("marl-rvo", checkpoint=tmp_path / "n3" / "latest"), WorldConfig(dynamics="unicycle"), episodes=1)


# --- the body frame ------------------------------------------------------------------------------------
def test_body_frame_rotates_every_offset_and_velocity_into_the_robots_heading() -> None:
    """Goal offsets come out as R(-theta) (g - p) of the world's own state; teammate and obstacle offsets and
    velocities keep their lengths; the own pose, omega and the goal heading errors are unchanged."""
    from envs.observation import GOAL_FEATURES, OBSTACLE_FEATURES, OWN_FEATURES, ROBOT_FEATURES
    from toolkit.networks import to_body_frame

    n, k = 3, 2
    world = World(WorldConfig(robots=n, obstacles=k, dynamics="unicycle", sensing_radius=10.0), num_envs=6, seed=4)
    world.reset(seed=4)
    for _ in range(5):  # moving robots: nonzero own and relative velocities
        world.step(np.random.default_rng(0).uniform(-1, 1, (6, n, 2)))
    obs = torch.as_tensor(world.observations(), dtype=torch.float64)
    body = to_body_frame(obs).numpy()
    theta = world.headings[..., None]
    offsets = world.goals[:, None, :, :2] - world.positions[:, :, None, :]  # (B, N, M, 2)
    ahead = np.cos(theta) * offsets[..., 0] + np.sin(theta) * offsets[..., 1]
    left = np.cos(theta) * offsets[..., 1] - np.sin(theta) * offsets[..., 0]
    goals = body[..., OWN_FEATURES:OWN_FEATURES + GOAL_FEATURES * n].reshape(6, n, n, GOAL_FEATURES)
    np.testing.assert_allclose(goals[..., 0], ahead, atol=1e-5)
    np.testing.assert_allclose(goals[..., 1], left, atol=1e-5)
    raw = obs.numpy()
    raw_goals = raw[..., OWN_FEATURES:OWN_FEATURES + GOAL_FEATURES * n].reshape(6, n, n, GOAL_FEATURES)
    np.testing.assert_array_equal(goals[..., 2:], raw_goals[..., 2:])
    np.testing.assert_array_equal(body[..., [0, 1, 2, 3, 6]], raw[..., [0, 1, 2, 3, 6]])
    robot_start = OWN_FEATURES + GOAL_FEATURES * n
    obstacle_start = robot_start + ROBOT_FEATURES * (n - 1)
    xs = [4] + [robot_start + ROBOT_FEATURES * m + d for m in range(n - 1) for d in (0, 2)]
    xs += [obstacle_start + OBSTACLE_FEATURES * j for j in range(k)]
    for x in xs:  # own velocity, teammates' offsets and relative velocities, obstacle offsets
        np.testing.assert_allclose(np.hypot(body[..., x], body[..., x + 1]), np.hypot(raw[..., x], raw[..., x + 1]),
                                   atol=1e-6)
        assert np.abs(body[..., x] - raw[..., x]).max() > 1e-3  # really rotated, not copied


def test_a_body_frame_checkpoint_acts_in_the_body_frame_and_differs_from_the_world_frame(tmp_path) -> None:
    """``frame: body`` is part of the network: the checkpoint policy acts exactly as a body-frame actor built
    from the checkpoint's weights, and the same weights read in the world frame act differently."""
    from toolkit import train
    from toolkit.checkpoint import load_checkpoint
    from toolkit.maddpg import build_actor

    out = tmp_path / "body"
    assert train.main(["marl-rvo", "--dynamics", "unicycle", "--out", str(out), *TINY_CLI,
                       "--set", "frame=body", "--set", "critic=team"]) == 0
    checkpoint = load_checkpoint(out / "latest")
    config = MADDPGConfig.from_dict(checkpoint.meta["algo"])
    assert config.frame == "body"
    world = World(WorldConfig(robots=3, obstacles=3, dynamics="unicycle"), num_envs=4, seed=1)
    world.reset(seed=1)
    policy = make_policy("marl-rvo", checkpoint=out / "latest")
    policy.reset(world, np.arange(4))
    state = {name[len("actors."):]: t for name, t in checkpoint.model.items() if name.startswith("actors.")}
    obs = torch.as_tensor(world.observations())
    actors = {}
    for frame in ("body", "world"):
        actors[frame] = build_actor(3, world.obs_dim, world.action_dim, dataclasses.replace(config, frame=frame))
        actors[frame].load_state_dict(state)
    with torch.no_grad():
        body_actions, world_actions = (actors[f](obs)[0].numpy() for f in ("body", "world"))
    np.testing.assert_allclose(policy.act(world), body_actions, atol=1e-6)
    assert np.abs(body_actions - world_actions).max() > 1e-4
    with pytest.raises(ValueError, match="frame: unknown 'robot'"):
        MADDPGConfig(frame="robot")


def test_the_action_gain_scales_and_clamps_the_actions_and_reaches_the_loaded_policy(tmp_path) -> None:
    """``action_gain`` g: actions ``clamp(g tanh(pre), -1, 1)`` with ``pre`` and the state-dict keys unchanged, in the
    trained actor and in the policy loaded from its checkpoint."""
    from toolkit import train
    from toolkit.checkpoint import load_checkpoint
    from toolkit.maddpg import build_actor

    torch.manual_seed(0)
    gained = build_actor(N, OBS, ACT, MADDPGConfig(hidden=32, share_parameters=True, action_gain=1.25))
    plain = build_actor(N, OBS, ACT, MADDPGConfig(hidden=32, share_parameters=True))
    plain.load_state_dict(gained.state_dict())  # strict: the same keys
    obs = 30 * torch.randn(64, N, OBS, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        (actions, pre), (tanh, plain_pre) = gained(obs), plain(obs)
    torch.testing.assert_close(pre, plain_pre)
    torch.testing.assert_close(actions, (1.25 * tanh).clamp(-1.0, 1.0))
    assert (actions.abs() == 1.0).any() and ((tanh.abs() > 0.8) & (tanh.abs() < 0.99)).any()  # the clamp is hit
    assert ((actions.abs() < 1.0) & (actions.abs() > tanh.abs() + 1e-3)).any()  # and below it, commands grow

    out = tmp_path / "gain"
    assert train.main(["marl-rvo", "--out", str(out), *TINY_CLI, "--set", "action_gain=1.25"]) == 0
    checkpoint = load_checkpoint(out / "latest")
    config = MADDPGConfig.from_dict(checkpoint.meta["algo"])
    assert config.action_gain == 1.25
    world = World(WorldConfig(robots=3, obstacles=3), num_envs=4, seed=1)
    world.reset(seed=1)
    policy = make_policy("marl-rvo", checkpoint=out / "latest")
    policy.reset(world, np.arange(4))
    ungained = build_actor(3, world.obs_dim, world.action_dim, dataclasses.replace(config, action_gain=1.0))
    ungained.load_state_dict({name[len("actors."):]: t for name, t in checkpoint.model.items()
                              if name.startswith("actors.")})
    with torch.no_grad():
        expected = (1.25 * ungained(torch.as_tensor(world.observations()))[0]).clamp(-1.0, 1.0).numpy()
    np.testing.assert_allclose(policy.act(world), expected, atol=1e-6)
    for bad in (0.9, float("nan")):
        with pytest.raises(ValueError, match="action_gain"):
            MADDPGConfig(action_gain=bad)


# --- n-step targets ------------------------------------------------------------------------------------
def test_n_step_window_emits_every_step_once_with_its_discounted_rewards() -> None:
    """Against a brute force over each environment's own sequence: every step becomes exactly one transition,
    with the rewards of its next ``k = min(n, steps left in its episode)`` steps, ``gamma^k``, the
    ``next_obs`` of its last step and ``done`` only when that last step terminated the episode."""
    from toolkit.maddpg import NStepWindow

    n, gamma, b, steps = 3, 0.9, 4, 40
    rng = np.random.default_rng(0)
    window = NStepWindow(n, gamma, b)
    obs = rng.standard_normal((steps, b, 2, 5)).astype(np.float32)  # (t, B, N, D); the step id is in [..., 0, 0]
    obs[:, :, 0, 0] = np.arange(steps)[:, None] + 1000 * np.arange(b)
    actions, rewards = rng.uniform(-1, 1, (steps, b, 2, 3)), rng.standard_normal((steps, b))
    next_obs = obs + 0.5
    terminated = rng.random((steps, b)) < 0.08
    truncated = ~terminated & (rng.random((steps, b)) < 0.08)
    emitted = []
    for t in range(steps):
        out = window.push(obs[t], actions[t], rewards[t], next_obs[t], terminated[t], terminated[t] | truncated[t])
        emitted += [tuple(column[i] for column in out) for i in range(len(out[0]))]
    ended = terminated | truncated
    expected = {}
    for e in range(b):
        for s in range(steps):
            last = next((u for u in range(s, min(s + n, steps)) if ended[u, e]), None)
            k = n if last is None else last - s + 1
            if s + k > steps:
                continue  # still pending at the end of the sequence
            u = s + k - 1
            expected[obs[s, e, 0, 0]] = (sum(gamma ** j * rewards[s + j, e] for j in range(k)), next_obs[u, e],
                                         terminated[u, e] and last is not None, gamma ** k, actions[s, e])
    assert len(emitted) == len(expected) > steps  # each step once (and many of them)
    assert len({float(o[0, 0]) for o, *_ in emitted}) == len(emitted)
    for o, a, r, nxt, done, discount in emitted:
        want = expected[o[0, 0]]
        assert np.isclose(r, want[0]) and np.array_equal(nxt, want[1]) and bool(done) == want[2]
        assert np.isclose(discount, want[3]) and np.array_equal(a, want[4])
    assert {round(float(d), 6) for *_, d in emitted} == {round(gamma ** k, 6) for k in (1, 2, 3)}


def test_n_step_targets_use_the_stored_discount_and_one_step_is_unchanged() -> None:
    agent, batch = small_agent(share=True), random_batch(32)
    one_step = agent.bellman_targets(batch)
    agent.config = dataclasses.replace(agent.config, n_step=3)
    with_discounts = dataclasses.replace(batch, discounts=torch.full((32,), 0.95 ** 3))
    three = agent.bellman_targets(with_discounts)
    q_next = (one_step - batch.rewards[:, None]) / 0.95  # gamma (1 - done) Q' of the one-step target, over gamma
    assert torch.allclose(three, batch.rewards[:, None] + 0.95 ** 3 * q_next, atol=1e-5)
    with pytest.raises(ValueError, match="n_step"):
        MADDPGConfig(n_step=0)


def test_n_step_trainer_fills_the_buffer_with_every_transition() -> None:
    trainer = MADDPGTrainer(MADDPGConfig(hidden=16, num_envs=4, buffer_size=4000, n_step=3, learning_starts=10_000),
                            WorldConfig(robots=2, obstacles=1, episode_length=10))
    for _ in range(25):
        trainer.train_step()
    # episodes of at most 10 steps: after 25 steps every env has emitted all but its last <= 2 pending steps
    assert 25 * 4 - 4 * 2 <= trainer.buffer.size <= 25 * 4
    discounts = trainer.buffer.discounts[:trainer.buffer.size]
    assert torch.isclose(discounts, torch.tensor(0.95 ** 3)).float().mean() > 0.5


def test_learning_rate_decay_is_constant_then_linear_to_lr_final_and_reaches_the_optimizers() -> None:
    config = MADDPGConfig(hidden=16, num_envs=4, batch_size=16, learning_starts=16, lr_final=0.1, lr_decay_start=0.5,
                          actor_lr=1e-3, critic_lr=2e-3)
    trainer = MADDPGTrainer(config, WorldConfig(robots=2, obstacles=1, episode_length=10))
    trainer.total_timesteps = 400
    factors = {}
    for steps in (0, 200, 300, 400, 800):
        trainer.steps = steps
        factors[steps] = trainer.lr_factor()
    assert factors[0] == factors[200] == 1.0
    assert factors[300] == pytest.approx(0.55) and factors[400] == factors[800] == pytest.approx(0.1)
    trainer.steps, trainer.total_timesteps = 0, 300
    trainer.learn(240)  # a 300-transition schedule; the last update round ran at 240: factor 1 - 0.9 * 90 / 150
    expected = 1.0 - 0.9 * (240 - 150) / 150
    assert trainer.agent.actor_optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 * expected)
    assert trainer.agent.critic_optimizer.param_groups[0]["lr"] == pytest.approx(2e-3 * expected)
    constant = MADDPGTrainer(dataclasses.replace(config, lr_final=1.0), WorldConfig(robots=2, obstacles=1, episode_length=10))
    constant.learn(100)
    assert constant.agent.actor_optimizer.param_groups[0]["lr"] == 1e-3  # the paper's constant rate
    for bad in ({"lr_final": 0.0}, {"lr_final": 1.5}, {"lr_decay_start": 1.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            MADDPGConfig(**bad)
