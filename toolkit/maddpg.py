"""MADDPG (Lowe et al., 2017) on the batched ``World``, written to be read top to bottom (CleanRL style).

The paper's MARL and MARL+RVO are this one trainer:

- **MARL**: world safety ``"none"`` in training and at inference.
- **MARL+RVO** (paper Algorithm 1): world safety ``"sigmoid"`` during training (the smooth shifted-sigmoid
  velocity-obstacle projection, so the transition stays continuous in the action and the deterministic
  policy gradient exists) and ``"min"`` at inference. The projection penalty ``r_C`` is already part of the
  world's team reward.

Pieces, in order: hyperparameters (``MADDPGConfig``, one dataclass; the paper's values are the defaults),
seeding (``seed_everything``, the one place), networks (one deterministic tanh ``Actor`` per robot that
sees only its own observation; one centralized ``Critic`` per robot, ``Q_n(o_1..o_N, a_1..a_N)``, or one
shared actor/critic with a robot-index one-hot when ``share_parameters``), the vectorized
``ReplayBuffer``, the update (``MADDPG.update``) and the data-collection loop (``MADDPGTrainer``).

Design choices (documented here once):

- The replay buffer stores the **raw policy action** (the actor's output plus exploration noise, clipped
  to [-1, 1]), not the velocity the safety layer produced. The safety projection happens inside the
  world, so it is part of the environment transition ``p(o' | o, a)``; the critic learns ``Q(o, a)`` of
  the action the actor actually outputs, and ``grad_a Q`` is the gradient the actor needs. This is why the
  sigmoid projection matters: it keeps that transition smooth in ``a``.
- ``done`` is ``terminated`` only (all goals covered). Truncation at ``episode_length`` bootstraps.
- Timesteps count environment transitions (one batched world step of ``B`` envs = ``B`` timesteps), like
  SB3. ``learning_starts`` and the exploration schedule count the same.
- Exploration: uniform random actions until ``learning_starts`` transitions are stored, then Gaussian
  noise with a standard deviation decaying linearly from ``noise_start`` to ``noise_end`` over the first
  ``exploration_fraction`` of the run.
- Learning rate: the openai/maddpg reference uses Adam 1e-2 with 64 units on simple_spread. In our 1M-step
  tuning runs on this world 1e-2 learned about as fast as ``1e-3``; we keep ``1e-3`` for actor and critic,
  the usual DDPG value and the safer one for long runs (notes in ``toolkit/configs/marl-rvo.yaml``).
- Optional potential-based shaping (``shaping_weight``, off by default, on in the shipped YAMLs): see
  ``coverage_potential`` (``shaping_potential="nearest"``) and ``assignment_potential`` (``"assignment"``,
  with the optional ``shaping_precision`` well and ``shaping_per_robot`` per-critic split).
- Optional TD3 pieces (Fujimoto et al., 2018), off by default: target policy smoothing (``target_noise``,
  ``target_noise_clip``) and delayed actor updates (``policy_delay``). In our one N=3 test they stopped
  learning altogether (notes in ``toolkit/configs/marl-rvo.yaml``).
- As in openai/maddpg, the actor loss adds ``actor_reg * mean(pre_tanh^2)`` so the tanh does not saturate.
- Update ratio: every ``train_every`` batched world steps, ``updates_per_step`` gradient rounds; one round
  samples one minibatch, updates all critics, then all actors (each against its updated critic), then
  soft-updates every target network.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Mapping

import numpy as np
import torch
import torch.nn as nn

from envs.config import WorldConfig
from envs.observation import GOAL_FEATURES, OWN_FEATURES
from envs.world import World
from toolkit.dataclass_io import DictConfig


# --- hyperparameters -----------------------------------------------------------------------------
@dataclass
class MADDPGConfig(DictConfig):
    """All MADDPG hyperparameters. *paper*: Khan et al. 2019; *ref*: openai/maddpg defaults."""

    label: ClassVar[str] = "MADDPG"

    gamma: float = 0.95  # *paper*
    buffer_size: int = 100_000  # transitions, *paper*
    batch_size: int = 1024  # *paper*
    hidden: int = 128  # units in each of the 2 hidden layers (*paper*: 2-layer MLP, size varies; *ref* 64)
    actor_lr: float = 1e-3  # Adam (*paper*); *ref* 1e-2, see module docstring
    critic_lr: float = 1e-3
    tau: float = 0.01  # soft target update, *ref*
    grad_clip: float = 0.5  # max gradient norm per network, *ref*
    actor_reg: float = 1e-3  # weight of mean(pre_tanh^2) in the actor loss, *ref*
    reward_scale: float = 1.0  # rewards are multiplied by this in the Bellman target
    shaping_weight: float = 0.0  # potential-based shaping (see coverage_potential); 0 = the paper's reward only
    target_noise: float = 0.0  # TD3 target policy smoothing: std of the Gaussian noise on target actions (0 = off)
    target_noise_clip: float = 0.5  # the target noise is clipped to +-this before adding
    policy_delay: int = 1  # actor (and target) updates every policy_delay critic updates (TD3 uses 2)
    shaping_potential: str = "nearest"  # "nearest" (coverage_potential) or "assignment" (assignment_potential)
    shaping_per_robot: bool = False  # assignment potential only: critic n gets robot n's own share of the shaping
    dense_weight: float = 0.0  # NOT potential-based: + dense_weight * assignment_potential(s', shaping_precision) per step
    shaping_precision: float = 0.0  # assignment potential only: weight of the extra near-goal well (see there)
    effort_weight: float = 0.0  # NOT potential-based: - effort_weight * |a_n|^2 per robot and step (control effort)
    goal_order: str = "global"  # goal slots as the actors/critics see them: "global" or "nearest" (order_goals)
    goal_fine_scale: float = 0.0  # m; > 0 adds tanh(offset / scale) goal features (GoalFeatures); 0 = off
    dense_per_robot: bool = False  # critic n's dense term is robot n's own share of the best assignment (B, N)
    noise_start: float = 0.3  # Gaussian exploration std on actions in [-1, 1]
    noise_end: float = 0.05
    exploration_fraction: float = 0.5  # of total timesteps over which the std decays linearly
    learning_starts: int = 25_600  # transitions collected with uniform random actions first, *ref*
    train_every: int = 1  # batched world steps between update rounds
    updates_per_step: int = 1  # gradient rounds each time
    num_envs: int = 64  # B, environments stepped together by one World
    share_parameters: bool = False  # one actor and one critic for all robots (+ robot one-hot)
    save_replay: bool = False  # write the replay buffer into checkpoints (large) for exact resumes
    torch_threads: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("buffer_size", "batch_size", "hidden", "train_every", "updates_per_step", "num_envs", "torch_threads", "policy_delay"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name}: must be an int >= 1, got {value!r}")
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma: must lie in [0, 1), got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau: must lie in (0, 1], got {self.tau}")
        for name in ("actor_lr", "critic_lr", "grad_clip", "reward_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
        for name in ("noise_start", "noise_end", "actor_reg", "learning_starts", "shaping_weight", "dense_weight", "shaping_precision", "effort_weight", "goal_fine_scale", "target_noise",
                     "target_noise_clip"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)}")
        if self.goal_order not in GOAL_ORDERS:
            raise ValueError(f"goal_order: unknown {self.goal_order!r}; valid: {list(GOAL_ORDERS)}")
        if self.shaping_potential not in POTENTIALS:
            raise ValueError(f"shaping_potential: unknown {self.shaping_potential!r}; valid: {sorted(POTENTIALS)}")
        if (self.shaping_precision and not self.dense_weight or self.shaping_per_robot) and self.shaping_potential != "assignment":
            raise ValueError("shaping_precision: and shaping_per_robot need shaping_potential 'assignment'")
        if not 0.0 <= self.exploration_fraction <= 1.0:
            raise ValueError(f"exploration_fraction: must lie in [0, 1], got {self.exploration_fraction}")

    @property
    def per_robot_rewards(self) -> bool:
        """Whether critic ``n`` gets its own reward (``(B, N)`` in the buffer) instead of the team's ``(B,)``."""
        return (self.shaping_per_robot and self.shaping_weight > 0) or (self.dense_per_robot and self.dense_weight > 0)



# --- seeding (the one place) -----------------------------------------------------------------------
def seed_everything(seed: int, threads: int = 1) -> tuple[np.random.Generator, torch.Generator]:
    """Seed torch's global generator (network initialisation) and return the run's two generators:
    numpy for exploration noise and random warm-up actions, torch for replay sampling."""
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    sampler = torch.Generator().manual_seed(seed + 1)
    return np.random.default_rng([seed, 2]), sampler


# --- networks ------------------------------------------------------------------------------------
def mlp(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    """The paper's 2-hidden-layer MLP with ReLUs."""
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                         nn.Linear(hidden, out_dim))


GOAL_ORDERS = ("global", "nearest")


def order_goals(obs: torch.Tensor, robots: int, goal_order: str) -> torch.Tensor:
    """Observations ``(..., obs_dim)`` with each robot's goal slots in ``goal_order``.

    ``"global"``: the world's order (the same for every robot, as observed). ``"nearest"``: sorted by the
    robot's distance to the goal, nearest first, so "my nearest free goal" is slot 0 for every robot and
    every episode (a permutation of the observation, no information added or removed).
    """
    if goal_order == "global":
        return obs
    start = OWN_FEATURES
    goals = obs[..., start:start + GOAL_FEATURES * robots].unflatten(-1, (robots, GOAL_FEATURES))  # (..., N, 4)
    order = goals[..., :2].pow(2).sum(-1).argsort(dim=-1, stable=True)  # (..., N)
    goals = torch.take_along_dim(goals, order[..., None], dim=-2)
    return torch.cat([obs[..., :start], goals.flatten(-2), obs[..., start + GOAL_FEATURES * robots:]], dim=-1)


@dataclass(frozen=True)
class GoalFeatures:
    """How actors and critics see an observation: ``(..., obs_dim) -> (..., obs_dim + extra)``.

    ``order``: the goal slots' order (``order_goals``). ``fine_scale > 0`` (m) appends
    ``tanh(dx / fine_scale), tanh(dy / fine_scale)`` of every goal (``extra = 2 N``): the same offsets at
    centimetre resolution, where coverage is decided, next to the metre-scale ones.
    """

    robots: int
    order: str = "global"
    fine_scale: float = 0.0

    @classmethod
    def from_config(cls, robots: int, config: "MADDPGConfig") -> "GoalFeatures":
        return cls(robots, config.goal_order, config.goal_fine_scale)

    @property
    def extra(self) -> int:
        return 2 * self.robots if self.fine_scale > 0 else 0

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        obs = order_goals(obs, self.robots, self.order)
        if self.fine_scale <= 0:
            return obs
        offsets = obs[..., OWN_FEATURES:OWN_FEATURES + GOAL_FEATURES * self.robots].unflatten(-1, (self.robots, GOAL_FEATURES))
        return torch.cat([obs, torch.tanh(offsets[..., :2] / self.fine_scale).flatten(-2)], dim=-1)


class Actors(nn.Module):
    """The team's decentralized deterministic policies: ``mu_n(o_n) = tanh(MLP_n(o_n))``.

    ``N`` separate MLPs, or one shared MLP whose input also carries robot ``n``'s one-hot index.
    ``forward(obs (b, N, obs_dim)) -> (actions (b, N, A) in [-1, 1], pre_tanh (b, N, A))``; robot n's
    action depends on ``obs[:, n]`` only.
    """

    def __init__(self, robots: int, obs_dim: int, action_dim: int, hidden: int, share_parameters: bool,
                 features: GoalFeatures | None = None) -> None:
        super().__init__()
        self.robots, self.obs_dim, self.action_dim, self.shared = robots, obs_dim, action_dim, share_parameters
        self.features = features or GoalFeatures(robots)
        extra = robots if share_parameters else 0
        in_dim = obs_dim + self.features.extra + extra
        self.nets = nn.ModuleList(mlp(in_dim, hidden, action_dim) for _ in range(1 if share_parameters else robots))

    @classmethod
    def from_config(cls, robots: int, obs_dim: int, action_dim: int, config: "MADDPGConfig") -> "Actors":
        return cls(robots, obs_dim, action_dim, config.hidden, config.share_parameters,
                   GoalFeatures.from_config(robots, config))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        obs = self.features(obs)
        if self.shared:
            b = obs.shape[0]
            index = torch.eye(self.robots, dtype=obs.dtype).expand(b, -1, -1)
            pre = self.nets[0](torch.cat([obs, index], dim=-1))
        else:
            pre = torch.stack([net(obs[:, n]) for n, net in enumerate(self.nets)], dim=1)
        return torch.tanh(pre), pre


class Critics(nn.Module):
    """Centralized critics ``Q_n(o_1..o_N, a_1..a_N)``, one per robot (or one shared + one-hot of n).

    ``forward(joint_obs (b, N*obs_dim), joint_actions (N, b, N*A) or (b, N*A)) -> q (b, N)``. A 3-D
    ``joint_actions`` gives critic ``n`` its own joint action ``joint_actions[n]`` (the actor update).
    """

    def __init__(self, robots: int, obs_dim: int, action_dim: int, hidden: int, share_parameters: bool,
                 features: GoalFeatures | None = None) -> None:
        super().__init__()
        self.robots, self.shared = robots, share_parameters
        self.features = features or GoalFeatures(robots)
        self._transform = self.features != GoalFeatures(robots)  # False: the observation as it is
        in_dim = robots * (obs_dim + self.features.extra + action_dim) + (robots if share_parameters else 0)
        self.nets = nn.ModuleList(mlp(in_dim, hidden, 1) for _ in range(1 if share_parameters else robots))

    @classmethod
    def from_config(cls, robots: int, obs_dim: int, action_dim: int, config: "MADDPGConfig") -> "Critics":
        return cls(robots, obs_dim, action_dim, config.hidden, config.share_parameters,
                   GoalFeatures.from_config(robots, config))

    def forward(self, joint_obs: torch.Tensor, joint_actions: torch.Tensor) -> torch.Tensor:
        n_robots, b = self.robots, joint_obs.shape[0]
        if self._transform:
            joint_obs = self.features(joint_obs.reshape(b, n_robots, -1)).reshape(b, -1)
        if joint_actions.dim() == 2:
            joint_actions = joint_actions.expand(n_robots, -1, -1)
        if self.shared:
            index = torch.eye(n_robots, dtype=joint_obs.dtype)[:, None, :].expand(-1, b, -1)
            inputs = torch.cat([joint_obs.expand(n_robots, -1, -1), joint_actions, index], dim=-1)
            return self.nets[0](inputs.reshape(n_robots * b, -1)).reshape(n_robots, b).T
        return torch.cat([net(torch.cat([joint_obs, joint_actions[n]], dim=-1)) for n, net in enumerate(self.nets)], dim=1)


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """``target <- (1 - tau) target + tau source``."""
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters()):
            t.lerp_(s, tau)


def clip_per_network(nets: nn.ModuleList, max_norm: float) -> torch.Tensor:
    """Clip each member network's gradient norm separately (each robot's network is its own model)."""
    return torch.stack([torch.nn.utils.clip_grad_norm_(net.parameters(), max_norm) for net in nets])


# --- replay buffer -------------------------------------------------------------------------------
@dataclass
class Batch:
    obs: torch.Tensor  # (b, N, obs_dim)
    actions: torch.Tensor  # (b, N, A) raw policy actions (see module docstring)
    rewards: torch.Tensor  # (b,) team reward
    next_obs: torch.Tensor  # (b, N, obs_dim)
    dones: torch.Tensor  # (b,) 1.0 where terminated (not truncated)


class ReplayBuffer:
    """Ring buffer of team transitions, filled ``B`` at a time, sampled uniformly (torch tensors)."""

    def __init__(self, capacity: int, robots: int, obs_dim: int, action_dim: int, per_robot_rewards: bool = False) -> None:
        self.capacity, self.size, self.position = capacity, 0, 0
        self.obs = torch.zeros(capacity, robots, obs_dim)
        self.actions = torch.zeros(capacity, robots, action_dim)
        self.rewards = torch.zeros((capacity, robots) if per_robot_rewards else (capacity,))  # (b,) team or (b, N)
        self.next_obs = torch.zeros(capacity, robots, obs_dim)
        self.dones = torch.zeros(capacity)

    def add(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
            dones: np.ndarray) -> None:
        """Store ``B`` transitions (arrays with the batch axis first)."""
        count = obs.shape[0]
        index = (self.position + torch.arange(count)) % self.capacity
        self.obs[index] = torch.as_tensor(obs, dtype=torch.float32)
        self.actions[index] = torch.as_tensor(actions, dtype=torch.float32)
        self.rewards[index] = torch.as_tensor(rewards, dtype=torch.float32)
        self.next_obs[index] = torch.as_tensor(next_obs, dtype=torch.float32)
        self.dones[index] = torch.as_tensor(dones, dtype=torch.float32)
        self.position = int((self.position + count) % self.capacity)
        self.size = min(self.size + count, self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator) -> Batch:
        index = torch.randint(0, self.size, (batch_size,), generator=generator)
        return Batch(self.obs[index], self.actions[index], self.rewards[index], self.next_obs[index], self.dones[index])

    def state_dict(self) -> dict[str, torch.Tensor]:
        n = self.size
        return {"obs": self.obs[:n], "actions": self.actions[:n], "rewards": self.rewards[:n],
                "next_obs": self.next_obs[:n], "dones": self.dones[:n],
                "position": torch.tensor(self.position)}

    def load_state_dict(self, state: Mapping[str, torch.Tensor]) -> None:
        n = min(state["obs"].shape[0], self.capacity)
        for name in ("obs", "actions", "rewards", "next_obs", "dones"):
            getattr(self, name)[:n] = state[name][:n]
        self.size, self.position = n, int(state["position"]) % self.capacity


# --- the learner ---------------------------------------------------------------------------------
class MADDPG(nn.Module):
    """Actors, critics, their targets and optimizers, and the MADDPG update."""

    def __init__(self, robots: int, obs_dim: int, action_dim: int, config: MADDPGConfig) -> None:
        super().__init__()
        self.config, self.robots, self.obs_dim, self.action_dim = config, robots, obs_dim, action_dim
        self.actors = Actors.from_config(robots, obs_dim, action_dim, config)
        self.critics = Critics.from_config(robots, obs_dim, action_dim, config)
        self.target_actors = Actors.from_config(robots, obs_dim, action_dim, config)
        self.target_critics = Critics.from_config(robots, obs_dim, action_dim, config)
        self.target_actors.load_state_dict(self.actors.state_dict())
        self.target_critics.load_state_dict(self.critics.state_dict())
        for p in list(self.target_actors.parameters()) + list(self.target_critics.parameters()):
            p.requires_grad_(False)
        # Adam is elementwise, so one optimizer over all robots' networks equals one per robot.
        self.actor_optimizer = torch.optim.Adam(self.actors.parameters(), lr=config.actor_lr)
        self.critic_optimizer = torch.optim.Adam(self.critics.parameters(), lr=config.critic_lr)
        self.updates = 0

    def bellman_targets(self, batch: Batch) -> torch.Tensor:
        """``y_n = s r + gamma (1 - done) Q'_n(o', mu'(o'))``, ``(b, N)``."""
        c = self.config
        with torch.no_grad():
            next_actions, _ = self.target_actors(batch.next_obs)
            if c.target_noise > 0:  # TD3 target policy smoothing (Fujimoto et al., 2018)
                noise = (torch.randn_like(next_actions) * c.target_noise).clamp(-c.target_noise_clip, c.target_noise_clip)
                next_actions = (next_actions + noise).clamp(-1.0, 1.0)
            b = batch.obs.shape[0]
            q_next = self.target_critics(batch.next_obs.reshape(b, -1), next_actions.reshape(b, -1))
            rewards = batch.rewards if batch.rewards.dim() == 2 else batch.rewards[:, None]
            return c.reward_scale * rewards + c.gamma * (1.0 - batch.dones[:, None]) * q_next

    def critic_loss(self, batch: Batch, targets: torch.Tensor | None = None) -> torch.Tensor:
        """Sum over robots of each critic's mean squared Bellman error."""
        targets = self.bellman_targets(batch) if targets is None else targets
        b = batch.obs.shape[0]
        q = self.critics(batch.obs.reshape(b, -1), batch.actions.reshape(b, -1))
        return (q - targets).pow(2).mean(dim=0).sum()

    def actor_losses(self, batch: Batch) -> torch.Tensor:
        """Per-robot actor losses ``(N,)``: ``-Q_n(o, a_1..mu_n(o_n)..a_N) + reg * mean(pre_tanh_n^2)``.

        Critic ``n`` sees robot ``n``'s action from its current actor and every other robot's action
        from the buffer (constants), so ``loss_n`` differentiates only through robot ``n``'s action
        (Lowe et al.): its gradient w.r.t. another robot's actor is exactly zero.
        """
        b, n_robots = batch.obs.shape[0], self.robots
        policy_actions, pre_tanh = self.actors(batch.obs)  # (b, N, A)
        own = torch.eye(n_robots, dtype=torch.bool)[:, None, :, None]  # (N, 1, N, 1): slot n of joint n
        joint = torch.where(own, policy_actions[None], batch.actions[None].detach())  # (N, b, N, A)
        q = self.critics(batch.obs.reshape(b, -1), joint.reshape(n_robots, b, -1))  # (b, N)
        regulariser = pre_tanh.pow(2).mean(dim=(0, 2))
        return -q.mean(dim=0) + self.config.actor_reg * regulariser

    def update(self, batch: Batch) -> dict[str, float]:
        """One MADDPG round on a minibatch: critics, then actors, then soft target updates."""
        c = self.config
        targets = self.bellman_targets(batch)
        critic_loss = self.critic_loss(batch, targets)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        critic_norm = clip_per_network(self.critics.nets, c.grad_clip)
        self.critic_optimizer.step()

        self.updates += 1
        metrics = {"loss/critic": critic_loss.item() / self.robots, "q/target_mean": targets.mean().item(),
                   "grad/critic_norm": critic_norm.mean().item()}
        if (self.updates - 1) % c.policy_delay:  # TD3 delayed policy updates: critic only this round
            return metrics
        self.critics.requires_grad_(False)  # the actor step must not spend time on critic gradients
        actor_losses = self.actor_losses(batch)
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_losses.sum().backward()  # robot n's actor receives only loss_n's gradient
        actor_norm = clip_per_network(self.actors.nets, c.grad_clip)
        self.actor_optimizer.step()
        self.critics.requires_grad_(True)

        soft_update(self.target_actors, self.actors, c.tau)
        soft_update(self.target_critics, self.critics, c.tau)
        return {**metrics, "loss/actor": actor_losses.mean().item(), "grad/actor_norm": actor_norm.mean().item()}

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic team action ``(B, N, A)`` for observations ``(B, N, obs_dim)``."""
        actions, _ = self.actors(torch.as_tensor(obs, dtype=torch.float32))
        return actions.numpy()

    def training_state(self) -> dict[str, Any]:
        return {"actor_optimizer": self.actor_optimizer.state_dict(),
                "critic_optimizer": self.critic_optimizer.state_dict(), "updates": self.updates}

    def load_training_state(self, state: Mapping[str, Any]) -> None:
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.updates = int(state["updates"])


# --- the training loop ---------------------------------------------------------------------------
def coverage_potential(world: World) -> np.ndarray:
    """``Phi(s) = -sum_j (|p_i* - g_j| + D_c(i*, j))`` ``(B,)``, ``i*`` the robot nearest to goal ``j``.

    The sum over goals of the coverage metric of the paper's ``phi`` (Euclidean + cosine distance). Used for
    potential-based shaping ``F = gamma Phi(s') - Phi(s)`` (Ng et al., 1999), which leaves the optimal
    policies of the paper's reward unchanged. Why it helps: the paper's ``r_D = -max_j min_i d_ij`` only
    rewards the robot at the worst-covered goal, so once the robots hover at equal distances no single
    robot's move changes the reward (a plateau we hit in tuning); the summed potential credits each
    robot's own progress towards the goal it is nearest to.
    """
    distance = world.goal_distances()  # (B, robots, goals)
    nearest = distance.argmin(axis=1)  # (B, goals)
    heading = np.take_along_axis(world.heading_distances(), nearest[:, None, :], axis=1)[:, 0]
    return -(distance.min(axis=1) + heading).sum(axis=1)


def assignment_terms(world: World, precision: float = 0.0) -> np.ndarray:
    """Each robot's term of ``assignment_potential`` ``(B, N)``: minus its coverage metric (plus well) to the
    goal the best assignment gives it; the terms sum to the team potential."""
    import itertools

    cost = world.goal_distances() + world.heading_distances()  # (B, robots, goals)
    n = cost.shape[1]
    perms = _PERMUTATIONS.get(n)
    if perms is None:
        perms = _PERMUTATIONS[n] = np.array(list(itertools.permutations(range(n))), dtype=np.intp)  # (P, n)
    pair = cost[:, np.arange(n)[None, :], perms]  # (B, P, n)
    if precision:
        pair = pair + precision * -np.expm1(-pair / world.config.coverage_threshold)
    best = pair.sum(axis=2).argmin(axis=1)
    return -pair[np.arange(pair.shape[0]), best]


def assignment_potential(world: World, precision: float = 0.0, per_robot: bool = False) -> np.ndarray:
    """``Phi(s) = -min_sigma sum_i (|p_i - g_sigma(i)| + D_c(i, sigma(i)))`` ``(B,)`` over permutations sigma.

    The coverage metric summed along the best robot-to-goal assignment (exact, by enumerating the ``N!``
    permutations; 6 for N = 3). Unlike ``coverage_potential`` it does not let two robots share one goal's
    credit: a robot parked on a goal another robot already holds gains nothing, and each robot's progress
    towards its assigned goal moves the potential by exactly that progress (credit per robot).

    ``precision > 0`` adds a well ``precision * (1 - exp(-cost / epsilon))`` per assigned pair (``epsilon``
    the world's coverage threshold): the last few centimetres, where coverage is decided, are worth
    ``precision`` more, so the critic sees a gradient there larger than its error (still potential-based).
    ``per_robot`` returns each robot's own term ``(B, N)`` (``assignment_terms``).
    """
    terms = assignment_terms(world, precision)
    return terms if per_robot else terms.sum(axis=1)


_PERMUTATIONS: dict[int, np.ndarray] = {}
POTENTIALS = {"nearest": coverage_potential, "assignment": assignment_potential}


class MADDPGTrainer:
    """Collects experience from one batched ``World`` and trains ``MADDPG`` on it.

    ``world_config.safety`` is the *training* safety mode (``"sigmoid"`` for MARL+RVO, ``"none"`` for
    MARL). ``learn(total_timesteps, hook)`` runs until ``steps >= total_timesteps``, calling
    ``hook(self)`` after every batched world step (evaluation, logging, checkpoints live there).
    """

    def __init__(self, config: MADDPGConfig, world_config: WorldConfig) -> None:
        self.config, self.world_config = config, world_config
        self.rng, self.sampler = seed_everything(config.seed, config.torch_threads)
        self.world = World(world_config, num_envs=config.num_envs, seed=config.seed)
        self.agent = MADDPG(world_config.robots, self.world.obs_dim, self.world.action_dim, config)
        self.buffer = ReplayBuffer(config.buffer_size, world_config.robots, self.world.obs_dim, self.world.action_dim,
                                   per_robot_rewards=config.per_robot_rewards)
        self.steps = 0  # environment transitions collected
        self.total_timesteps = 0
        self.obs = self.world.reset()
        b = config.num_envs
        self._episode_return, self._episode_length = np.zeros(b), np.zeros(b, dtype=np.int64)
        self._episode_collisions = np.zeros(b, dtype=np.int64)
        self.finished: list[dict[str, float]] = []  # episodes that ended since the hook last cleared it
        self.last_metrics: dict[str, float] = {}
        self.warmup_until = config.learning_starts

    # exploration schedule
    def noise_std(self) -> float:
        c = self.config
        span = c.exploration_fraction * max(self.total_timesteps, 1)
        fraction = 1.0 if span <= 0 else min(1.0, self.steps / span)
        return c.noise_start + (c.noise_end - c.noise_start) * fraction

    def explore(self, obs: np.ndarray) -> np.ndarray:
        """Behaviour actions ``(B, N, A)``: uniform during warm-up, then policy + Gaussian noise, in [-1, 1]."""
        if self.steps < self.warmup_until:
            return self.rng.uniform(-1.0, 1.0, obs.shape[:2] + (self.world.action_dim,))
        actions = self.agent.act(obs)
        return np.clip(actions + self.noise_std() * self.rng.standard_normal(actions.shape), -1.0, 1.0)

    def _step_and_store(self, actions: np.ndarray) -> Any:
        """Step the world with the raw actions and store the transitions (reward terms of the config).

        Rewards are ``(B,)`` (team) or, with ``config.per_robot_rewards``, ``(B, N)``: the team reward for
        every critic plus the per-robot terms; team terms are broadcast to every robot.
        """
        c = self.config
        assignment = c.shaping_potential == "assignment"
        terms = functools.partial(assignment_terms, precision=c.shaping_precision)  # (B, N), see there

        def potential() -> np.ndarray:  # shaping potential Phi, (B,) or (B, N) with shaping_per_robot
            if not assignment:
                return POTENTIALS[c.shaping_potential](self.world)
            per_robot = terms(self.world)
            return per_robot if c.shaping_per_robot else per_robot.sum(axis=1)

        before = potential() if c.shaping_weight else None
        result = self.world.step(actions)
        rewards = result.rewards[:, None] if c.per_robot_rewards else result.rewards

        def add(total: np.ndarray, term: np.ndarray) -> np.ndarray:  # a (B,) term reaches every robot's reward
            return total + (term[:, None] if total.ndim == 2 and term.ndim == 1 else term)

        after_terms = terms(self.world) if c.dense_weight or (c.shaping_weight and assignment) else None
        if c.shaping_weight:  # Phi(terminal) = 0 keeps the shaping policy-invariant in episodic tasks
            if assignment:
                after = after_terms if c.shaping_per_robot else after_terms.sum(axis=1)
            else:
                after = potential()
            after = np.where(result.terminated.reshape((-1,) + (1,) * (after.ndim - 1)), 0.0, after)
            rewards = add(rewards, c.shaping_weight * (c.gamma * after - before))
        if c.dense_weight:  # every robot's own coverage, not only the worst goal's (changes the optimum)
            rewards = add(rewards, c.dense_weight * (after_terms if c.dense_per_robot else after_terms.sum(axis=1)))
        if c.effort_weight:  # robot n pays for its own force/torque (team mean for a team reward)
            effort = np.square(actions).sum(axis=2)  # (B, N)
            rewards = rewards - c.effort_weight * (effort if rewards.ndim == 2 else effort.mean(axis=1))
        self.buffer.add(self.obs, actions, rewards, result.observations, result.terminated)
        return result

    def collect(self) -> None:
        """One batched world step: act, store transitions, reset finished environments."""
        actions = self.explore(self.obs)
        result = self._step_and_store(actions)
        self.steps += self.world.num_envs
        self._episode_return += result.rewards
        self._episode_length += 1
        self._episode_collisions += result.collisions
        done = np.flatnonzero(result.terminated | result.truncated)
        self.obs = result.observations
        if done.size:
            for i in done:
                self.finished.append({"return": float(self._episode_return[i]), "length": int(self._episode_length[i]),
                                      "success": float(result.success[i] and self._episode_collisions[i] == 0),
                                      "collisions": int(self._episode_collisions[i])})
            self._episode_return[done], self._episode_length[done], self._episode_collisions[done] = 0.0, 0, 0
            self.obs = self.world.reset(env_ids=done)

    def train_step(self) -> None:
        """Collect one batched step, then run the update rounds that are due."""
        self.collect()
        c = self.config
        if self.steps < self.warmup_until or self.buffer.size < c.batch_size:
            return
        if (self.steps // self.world.num_envs) % c.train_every == 0:
            for _ in range(c.updates_per_step):
                self.last_metrics = self.agent.update(self.buffer.sample(c.batch_size, self.sampler))

    def learn(self, total_timesteps: int, hook: Callable[["MADDPGTrainer"], None] | None = None) -> None:
        self.total_timesteps = max(total_timesteps, self.total_timesteps)
        while self.steps < total_timesteps:
            self.train_step()
            if hook is not None:
                hook(self)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic team action ``(B, N, A)`` (no exploration noise), for evaluation."""
        return self.agent.act(obs).astype(np.float64)

    # checkpoint support
    def model_state(self) -> dict[str, torch.Tensor]:
        return dict(self.agent.state_dict())

    def training_state(self) -> dict[str, Any]:
        return {**self.agent.training_state(), "steps": self.steps,
                "sampler": self.sampler.get_state(),
                "rng": _generator_state_tensor(self.rng)}

    def load(self, model: Mapping[str, torch.Tensor], training: Mapping[str, Any] | None,
             replay: Mapping[str, torch.Tensor] | None = None) -> None:
        """Restore networks (and, for resuming, optimizers, step counter, generators, replay buffer).

        Without a saved replay buffer the buffer refills: ``learning_starts`` new transitions (collected
        with the restored policy plus exploration noise, not uniform actions) before updates resume.
        The environments restart on fresh scenarios drawn from ``(seed, steps)``.
        """
        from toolkit.checkpoint import load_state_dict_checked

        load_state_dict_checked(self.agent, model, "resume")
        if training is None:
            return
        self.agent.load_training_state(training)
        self.steps = int(training["steps"])
        self.sampler.set_state(training["sampler"])
        self.rng = _generator_from_tensor(training["rng"])
        self.obs = self.world.reset(seed=int(self.config.seed * 1_000_003 + self.steps))
        self._episode_return[:], self._episode_length[:], self._episode_collisions[:] = 0.0, 0, 0
        if replay is not None:
            self.buffer.load_state_dict(replay)
            self.warmup_until = 0
        else:
            self.warmup_until = 0
            self._refill(self.config.learning_starts)

    def _refill(self, transitions: int) -> None:
        while self.buffer.size < min(transitions, self.config.buffer_size):
            result = self._step_and_store(self.explore(self.obs))
            done = np.flatnonzero(result.terminated | result.truncated)
            self.obs = result.observations if not done.size else self.world.reset(env_ids=done)

    def replay_state(self) -> dict[str, torch.Tensor] | None:
        return self.buffer.state_dict() if self.config.save_replay else None


def _generator_state_tensor(rng: np.random.Generator) -> dict[str, Any]:
    """A numpy PCG64 generator's state as plain ints (weights_only-loadable)."""
    state = rng.bit_generator.state
    return {"bit_generator": state["bit_generator"], "state": int(state["state"]["state"]),
            "inc": int(state["state"]["inc"]), "has_uint32": int(state["has_uint32"]), "uinteger": int(state["uinteger"])}


def _generator_from_tensor(data: Mapping[str, Any]) -> np.random.Generator:
    rng = np.random.default_rng()
    rng.bit_generator.state = {"bit_generator": data["bit_generator"],
                               "state": {"state": int(data["state"]), "inc": int(data["inc"])},
                               "has_uint32": int(data["has_uint32"]), "uinteger": int(data["uinteger"])}
    return rng


# --- speed measurements (called by the benchmark) -------------------------------------------------
def measure_update_speed(robots: int = 3, obstacles: int = 3, batch_size: int = 1024, hidden: int = 128,
                         seconds: float = 5.0, threads: int = 1, dynamics: str = "holonomic",
                         share_parameters: bool = False) -> dict[str, float]:
    """MADDPG update rounds per second (all robots' critics + actors + targets) on random data."""
    config = MADDPGConfig(batch_size=batch_size, hidden=hidden, torch_threads=threads, buffer_size=max(batch_size, 10_000),
                          share_parameters=share_parameters)
    rng, sampler = seed_everything(0, threads)
    world = World(WorldConfig(robots=robots, obstacles=obstacles, dynamics=dynamics), num_envs=1)
    agent = MADDPG(robots, world.obs_dim, world.action_dim, config)
    buffer = ReplayBuffer(config.buffer_size, robots, world.obs_dim, world.action_dim)
    size = config.buffer_size
    buffer.add(rng.standard_normal((size, robots, world.obs_dim)), rng.uniform(-1, 1, (size, robots, world.action_dim)),
               rng.standard_normal(size), rng.standard_normal((size, robots, world.obs_dim)), np.zeros(size))
    for _ in range(3):
        agent.update(buffer.sample(batch_size, sampler))
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        agent.update(buffer.sample(batch_size, sampler))
        count += 1
    elapsed = time.perf_counter() - start
    return {"updates_per_s": count / elapsed, "ms_per_update": 1e3 * elapsed / count, "robots": robots,
            "batch_size": batch_size, "hidden": hidden, "threads": threads}


def measure_training_speed(robots: int = 3, obstacles: int = 3, safety: str = "sigmoid", seconds: float = 10.0,
                           config: MADDPGConfig | None = None, dynamics: str = "holonomic") -> dict[str, float]:
    """Training throughput with updates running: environment transitions per second (and updates/s),
    measured after the warm-up is over (the buffer is pre-filled with ``batch_size`` random transitions)."""
    config = config or MADDPGConfig()
    config = dataclasses.replace(config, learning_starts=0)
    trainer = MADDPGTrainer(config, WorldConfig(robots=robots, obstacles=obstacles, dynamics=dynamics, safety=safety))
    trainer.total_timesteps = 10**9
    trainer.warmup_until = config.batch_size
    while trainer.steps < config.batch_size:
        trainer.collect()
    steps0, updates0, start = trainer.steps, trainer.agent.updates, time.perf_counter()
    while time.perf_counter() - start < seconds:
        trainer.train_step()
    elapsed = time.perf_counter() - start
    return {"env_steps_per_s": (trainer.steps - steps0) / elapsed,
            "updates_per_s": (trainer.agent.updates - updates0) / elapsed,
            "num_envs": config.num_envs, "robots": robots, "safety": safety}
