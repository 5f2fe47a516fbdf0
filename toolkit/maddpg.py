"""MADDPG (Lowe et al., 2017) on the batched ``World``, written to be read top to bottom (CleanRL style).

The paper's MARL and MARL+RVO are this one trainer:

- **MARL**: world safety ``"none"`` in training and at inference.
- **MARL+RVO** (paper Algorithm 1): world safety ``"sigmoid"`` during training (the smooth shifted-sigmoid
  velocity-obstacle projection, so the transition stays continuous in the action and the deterministic
  policy gradient exists) and ``"min"`` at inference. The projection penalty ``r_C`` is already part of the
  world's team reward.

Pieces, in order: hyperparameters (``MADDPGConfig``, one dataclass; the paper's values are the defaults),
seeding (``seed_everything``, the one place), networks, the vectorized ``ReplayBuffer``, the update
(``MADDPG.update``) and the data-collection loop (``MADDPGTrainer``).

Networks (``network``):

- ``"set"``: the size-agnostic pair of ``toolkit/networks.py``: one shared permutation-equivariant actor
  (no robot index) and one permutation-invariant **team** critic ``Q(o, a)``. The paper's reward is global
  and identical for every robot, so every robot's centralized critic is the same function and one suffices.
  The actor step maximizes ``Q(o, mu_1(o_1), ..., mu_N(o_N))``: the deterministic policy gradient of the
  joint policy, one critic pass for all robots.
- ``"mlp"``: the paper's 2-layer MLPs, one actor and one centralized critic per robot ``Q_n(o_1..o_N,
  a_1..a_N)`` (or one shared pair with a robot one-hot, ``share_parameters``); critic ``n`` sees robot
  ``n``'s action from its actor and the others' from the buffer (Lowe et al.). Needed for per-robot
  rewards (``dense_per_robot``, the ``marl-rvo-assigned`` ablation) and by the older checkpoints. With
  ``critic: team`` the MLP actors train against one team critic ``Q(o, a)`` instead (as the ``"set"``
  pair does): one critic pass instead of ``N``, and the actor step reads every robot's current action.

Frame (``frame``): the networks read the world's observation as it is (``"world"``) or with every offset and
velocity rotated into the robot's own heading (``"body"``, ``toolkit/networks.py`` ``to_body_frame``). The
unicycle's actions are body-frame (forward force, torque), and in the world frame its MLP must learn the
rotation itself (docs/TUNING.md, session 7). The rotation is a parameter-free pre-hook of each network, so a
checkpoint runs in its frame wherever it is loaded.

Training signal: the world's team reward (the paper's ``r_D``, ``r_r``, ``r_C``, plus the sparse success
bonus and collision penalty when enabled) and the terms of ``toolkit/rewards.py`` (``reward_signal``:
``"nearest"`` is assignment-free and the same for every robot, the paper's principle; ``"assignment"`` is
the ablation's best-permutation signal).

Design choices (documented here once):

- The replay buffer stores the **raw policy action** (the actor's output plus exploration noise, clipped
  to [-1, 1]), not the velocity the safety layer produced. The safety projection happens inside the
  world, so it is part of the environment transition ``p(o' | o, a)``; the critic learns ``Q(o, a)`` of
  the action the actor actually outputs, and ``grad_a Q`` is the gradient the actor needs. This is why the
  sigmoid projection matters: it keeps that transition smooth in ``a``.
- ``done`` is ``terminated`` only (all goals covered). Truncation at ``episode_length`` bootstraps.
- ``n_step > 1``: each stored transition carries the discounted sum of the next ``k <= n`` rewards of its
  episode and ``gamma^k`` (``NStepWindow``), and the target bootstraps at that discount. A torque acts on
  the unicycle's position only two steps later (torque -> turn rate -> heading -> motion), which a
  one-step target must propagate through the critic's own estimates.
- Timesteps count environment transitions (one batched world step of ``B`` envs = ``B`` timesteps), like
  SB3. ``learning_starts`` and the exploration schedule count the same.
- Exploration: uniform random actions until ``learning_starts`` transitions are stored, then Gaussian
  noise with a standard deviation decaying linearly from ``noise_start`` to ``noise_end`` over the first
  ``exploration_fraction`` of the run.
- Learning rates: constant (``lr_final = 1``, the paper's), or from ``lr_decay_start`` of the run on falling
  linearly to ``lr_final`` times their value at the last timestep, so late checkpoints differ less from one
  another (the schedule counts transitions, like exploration; set ``--timesteps`` to the run's length).
- As in openai/maddpg, the actor loss adds ``actor_reg * mean(pre_tanh^2)`` so the tanh does not saturate.
- ``action_gain`` g >= 1: the actor's actions are ``clamp(g tanh(pre), -1, 1)`` (1 = the plain tanh), so a full
  command (a holonomic robot's speed cap along an axis) is reached at ``tanh = 1/g`` rather than at saturation,
  which the penalty above taxes. It is part of the actor (``build_actor``), so training, targets and the loaded
  policy all act through it.
- Update ratio: every ``train_every`` batched world steps, ``updates_per_step`` gradient rounds; one round
  samples one minibatch, updates the critic(s), then the actor(s), then soft-updates every target network.
- ``turn_command``: the actor's torque output is read as a turn-rate command that a fixed one-step inner loop
  turns into torque (``toolkit/turn_command.py``); the unicycle recipe uses it since session 25 (docs/TUNING.md).
- Options that were tried and rejected (TD3 target smoothing and policy delay, per-robot goal ordering,
  centimetre goal features, an effort penalty, per-robot shaping, a reward scale, a turn-alignment term) are
  recorded in ``docs/TUNING.md``; old checkpoints that name them at their defaults still load
  (``MADDPGConfig.from_dict``). The action gain, retired in session 9, is back since session 37.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Mapping

import numpy as np
import torch
import torch.nn as nn

from envs.config import WorldConfig
from envs.world import World
from toolkit import flat_parameters
from toolkit.dataclass_io import DictConfig
from toolkit.flat_parameters import FlatParameters
from toolkit.networks import FRAMES, Entities, SetActor, SetCritic, mlp, read_in_frame, to_body_frame
from toolkit.rewards import ASSIGNMENT_FREE, RETIRED_SIGNALS, SIGNALS, TrainingSignal
from toolkit.turn_command import TurnCommand

NETWORKS: tuple[str, ...] = ("set", "mlp")
CRITICS: tuple[str, ...] = ("per-robot", "team", "set")
# Options removed after their experiments (docs/TUNING.md) and the value every run used: an old meta.json
# naming one of them at this value loads; any other value is an error (the run cannot be reproduced).
RETIRED_OPTIONS: dict[str, Any] = {"target_noise": 0.0, "target_noise_clip": 0.5, "policy_delay": 1,
                                   "goal_order": "global", "goal_teammate": False, "goal_fine_scale": 0.0,
                                   "effort_weight": 0.0, "shaping_per_robot": False, "reward_scale": 1.0,
                                   "alignment_weight": 0.0, "turn_rate_range": 1.0}
RENAMED_OPTIONS: dict[str, str] = {"shaping_potential": "reward_signal"}


# --- hyperparameters -----------------------------------------------------------------------------
@dataclass
class MADDPGConfig(DictConfig):
    """All MADDPG hyperparameters. *paper*: Khan et al. 2019; *ref*: openai/maddpg defaults."""

    label: ClassVar[str] = "MADDPG"

    gamma: float = 0.95  # *paper*
    n_step: int = 1  # steps of reward in each TD target (1 = the one-step target, *paper*)
    buffer_size: int = 100_000  # transitions, *paper*
    batch_size: int = 1024  # *paper*
    network: str = "mlp"  # "mlp" (*paper*: 2-layer MLPs) or "set" (size-agnostic, toolkit/networks.py)
    frame: str = "world"  # networks read offsets/velocities in the "world" frame or the robot's "body" frame
    turn_command: bool = False  # the torque output is a turn-rate command (toolkit/turn_command.py)
    hidden: int = 128  # units per hidden layer (*paper*: 2-layer MLP, size not given; *ref* 64)
    heads: int = 4  # attention heads of the "set" actor
    actor_lr: float = 1e-3  # Adam (*paper*); *ref* 1e-2
    critic_lr: float = 1e-3
    lr_final: float = 1.0  # both learning rates' factor at the last timestep (1 = constant, *paper*)
    lr_decay_start: float = 0.0  # fraction of total timesteps after which the factor falls linearly to lr_final
    tau: float = 0.01  # soft target update, *ref*
    grad_clip: float = 0.5  # max gradient norm per network, *ref*
    actor_reg: float = 1e-3  # weight of mean(pre_tanh^2) in the actor loss, *ref*
    action_gain: float = 1.0  # actions clamp(gain * tanh(pre), -1, 1); 1 = the plain tanh (*paper*, *ref*)
    reward_signal: str = "nearest"  # terms of toolkit/rewards.py: "nearest" (assignment-free), "assignment"
    shaping_weight: float = 0.0  # potential-based shaping on reward_signal's potential; 0 = off
    dense_weight: float = 0.0  # NOT potential-based: + dense_weight * reward_signal's terms of s' per step
    shaping_precision: float = 0.0  # weight of the near-goal well in the signal (toolkit/rewards.py)
    heading_range: float = 0.0  # m; > 0: the signal's heading error weighs exp(-d / heading_range) (rewards.py)
    dense_per_robot: bool = False  # "assignment" only: critic n's dense term is robot n's own share (B, N)
    noise_start: float = 0.3  # Gaussian exploration std on actions in [-1, 1]
    noise_end: float = 0.05
    exploration_fraction: float = 0.5  # of total timesteps over which the std decays linearly
    learning_starts: int = 25_600  # transitions collected with uniform random actions first, *ref*
    train_every: int = 1  # batched world steps between update rounds
    updates_per_step: int = 1  # gradient rounds each time
    num_envs: int = 64  # B, environments stepped together by one World
    share_parameters: bool = False  # "mlp": one actor and one critic for all robots (+ robot one-hot)
    critic: str = "per-robot"  # "mlp": "per-robot" Q_n (*paper*, Lowe et al.), one "team" MLP Q(o, a) or the
    # size-agnostic "set" team critic (SetCritic) beside the MLP actors; network "set": always the set critic
    save_replay: bool = False  # write the replay buffer into every latest/ checkpoint (GBs) for exact resumes
    torch_threads: int = 1
    seed: int = 0

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "MADDPGConfig":
        """Like ``DictConfig.from_dict``; also reads older metadata (retired options at their only value)."""
        data = dict(data)
        for old, new in RENAMED_OPTIONS.items():
            if old in data:
                data.setdefault(new, data.pop(old))
        for name, value in RETIRED_OPTIONS.items():
            if name in data:
                if data[name] != value:
                    raise ValueError(f"{name}: this option was removed (docs/TUNING.md); only {value!r} is "
                                     f"supported, got {data[name]!r}")
                del data[name]
        return super().from_dict(data)

    def __post_init__(self) -> None:
        for name in ("buffer_size", "batch_size", "hidden", "heads", "train_every", "updates_per_step", "num_envs",
                     "torch_threads", "n_step"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name}: must be an int >= 1, got {value!r}")
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma: must lie in [0, 1), got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau: must lie in (0, 1], got {self.tau}")
        for name in ("actor_lr", "critic_lr", "grad_clip"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
        for name in ("noise_start", "noise_end", "actor_reg", "learning_starts", "shaping_weight", "dense_weight",
                     "shaping_precision", "heading_range"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)}")
        if not (math.isfinite(self.action_gain) and self.action_gain >= 1.0):
            raise ValueError(f"action_gain: must be a finite number >= 1 (below 1 a full command is out of reach), "
                             f"got {self.action_gain!r}")
        if self.frame not in FRAMES:
            raise ValueError(f"frame: unknown {self.frame!r}; valid: {list(FRAMES)}")
        if self.network not in NETWORKS:
            raise ValueError(f"network: unknown {self.network!r}; valid: {list(NETWORKS)}")
        if self.reward_signal in RETIRED_SIGNALS:
            raise ValueError(f"reward_signal: {self.reward_signal!r} was removed after its experiments (docs/TUNING.md); "
                             f"valid: {list(SIGNALS)}")
        if self.reward_signal not in SIGNALS:
            raise ValueError(f"reward_signal: unknown {self.reward_signal!r}; valid: {list(SIGNALS)}")
        if self.dense_per_robot and self.reward_signal != "assignment":
            raise ValueError("dense_per_robot: needs reward_signal 'assignment' (the assignment-free signal is one "
                             "team reward, the same for every robot)")
        if self.critic not in CRITICS:
            raise ValueError(f"critic: unknown {self.critic!r}; valid: {list(CRITICS)}")
        if self.team_critic and self.per_robot_rewards:
            which = "network: 'set'" if self.network == "set" else f"critic: {self.critic!r}"
            raise ValueError(f"{which} has one value of the team reward; per-robot rewards (dense_per_robot) need "
                             "network 'mlp' with critic 'per-robot'")
        if self.network == "set" and self.hidden % self.heads:
            raise ValueError(f"hidden: must be a multiple of heads ({self.heads}) for the 'set' network, got {self.hidden}")
        if not 0.0 <= self.exploration_fraction <= 1.0:
            raise ValueError(f"exploration_fraction: must lie in [0, 1], got {self.exploration_fraction}")
        if not 0.0 < self.lr_final <= 1.0:
            raise ValueError(f"lr_final: must lie in (0, 1], got {self.lr_final}")
        if not 0.0 <= self.lr_decay_start < 1.0:
            raise ValueError(f"lr_decay_start: must lie in [0, 1), got {self.lr_decay_start}")

    @property
    def set_critic(self) -> bool:
        """Whether the critic is the size-agnostic ``SetCritic`` (the ``"set"`` network's, or ``critic: set``)."""
        return self.network == "set" or self.critic == "set"

    @property
    def team_critic(self) -> bool:
        """One critic ``Q(o, a)`` of the team reward, whose actor step takes every robot's action from its
        current actor (the ``"set"`` critic, or the ``"mlp"`` one with ``critic: team``)."""
        return self.set_critic or self.critic == "team"

    @property
    def per_robot_rewards(self) -> bool:
        """Whether critic ``n`` gets its own reward (``(B, N)`` in the buffer) instead of the team's ``(B,)``."""
        return self.training_signal.per_robot_rewards

    @property
    def training_signal(self) -> TrainingSignal:
        return TrainingSignal(self.reward_signal, self.shaping_weight, self.dense_weight, self.shaping_precision,
                              self.dense_per_robot, self.gamma, self.heading_range)

    @property
    def assignment_free(self) -> bool:
        """The paper's principle: one team reward, identical for all robots, no assignment in it."""
        return self.reward_signal in ASSIGNMENT_FREE or not (self.shaping_weight or self.dense_weight)


# --- seeding (the one place) -----------------------------------------------------------------------
def seed_everything(seed: int, threads: int = 1) -> tuple[np.random.Generator, torch.Generator]:
    """Seed torch's global generator (network initialisation) and return the run's two generators:
    numpy for exploration noise and random warm-up actions, torch for replay sampling."""
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    sampler = torch.Generator().manual_seed(seed + 1)
    return np.random.default_rng([seed, 2]), sampler


# --- networks ("mlp"; the "set" networks are in toolkit/networks.py) --------------------------------
class Actors(nn.Module):
    """The team's decentralized deterministic policies: ``mu_n(o_n) = tanh(MLP_n(o_n))``.

    ``N`` separate MLPs, or one shared MLP whose input also carries robot ``n``'s one-hot index.
    ``forward(obs (b, N, obs_dim)) -> (actions (b, N, A) in [-1, 1], pre_tanh (b, N, A))``; robot n's
    action depends on ``obs[:, n]`` only.
    """

    def __init__(self, robots: int, obs_dim: int, action_dim: int, hidden: int, share_parameters: bool) -> None:
        super().__init__()
        self.robots, self.obs_dim, self.action_dim, self.shared = robots, obs_dim, action_dim, share_parameters
        in_dim = obs_dim + (robots if share_parameters else 0)
        self.nets = nn.ModuleList(mlp(in_dim, hidden, action_dim) for _ in range(1 if share_parameters else robots))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.shared:
            b = obs.shape[0]
            index = torch.eye(self.robots, dtype=obs.dtype).expand(b, -1, -1)
            pre = self.nets[0](torch.cat([obs, index], dim=-1))
        else:
            pre = torch.stack([net(obs[:, n]) for n, net in enumerate(self.nets)], dim=1)
        return torch.tanh(pre), pre


class Critics(nn.Module):
    """Centralized critics ``Q_n(o_1..o_N, a_1..a_N)``, one per robot (or one shared + one-hot of n).

    ``forward(obs (b, N, obs_dim), joint_actions (N, b, N*A) or (b, N*A)) -> q (b, N)``. A 3-D
    ``joint_actions`` gives critic ``n`` its own joint action ``joint_actions[n]`` (the actor update).
    """

    def __init__(self, robots: int, obs_dim: int, action_dim: int, hidden: int, share_parameters: bool) -> None:
        super().__init__()
        self.robots, self.shared = robots, share_parameters
        in_dim = robots * (obs_dim + action_dim) + (robots if share_parameters else 0)
        self.nets = nn.ModuleList(mlp(in_dim, hidden, 1) for _ in range(1 if share_parameters else robots))

    def forward(self, obs: torch.Tensor, joint_actions: torch.Tensor) -> torch.Tensor:
        n_robots, b = self.robots, obs.shape[0]
        joint_obs = obs.reshape(b, -1)
        if joint_actions.dim() == 2:
            joint_actions = joint_actions.expand(n_robots, -1, -1)
        if self.shared:
            index = torch.eye(n_robots, dtype=joint_obs.dtype)[:, None, :].expand(-1, b, -1)
            inputs = torch.cat([joint_obs.expand(n_robots, -1, -1), joint_actions, index], dim=-1)
            return self.nets[0](inputs.reshape(n_robots * b, -1)).reshape(n_robots, b).T
        return torch.cat([net(torch.cat([joint_obs, joint_actions[n]], dim=-1)) for n, net in enumerate(self.nets)], dim=1)


class TeamCritic(nn.Module):
    """One centralized MLP critic of the team reward: ``forward(obs (b, N, obs_dim), actions (b, N, A)) -> q (b,)``.

    The reward is the same for every robot, so every robot's ``Q_n`` would be this one function; one pass
    replaces ``N`` (and the actor step reads every robot's current action, as with the ``"set"`` critic).
    """

    def __init__(self, robots: int, obs_dim: int, action_dim: int, hidden: int) -> None:
        super().__init__()
        self.net = mlp(robots * (obs_dim + action_dim), hidden, 1)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        b = obs.shape[0]
        return self.net(torch.cat([obs.reshape(b, -1), actions.reshape(b, -1)], dim=-1))[:, 0]


def build_actor(robots: int, obs_dim: int, action_dim: int, config: MADDPGConfig) -> nn.Module:
    """The configured actor: ``forward(obs (b, N, obs_dim)) -> (actions, pre_tanh)``, both ``(b, N, A)``."""
    if config.network == "set":
        actor: nn.Module = SetActor(action_dim, config.hidden, config.heads)
    else:
        actor = Actors(robots, obs_dim, action_dim, config.hidden, config.share_parameters)
    return with_action_gain(read_in_frame(actor, config.frame), config.action_gain)


def with_action_gain(actor: nn.Module, gain: float) -> nn.Module:
    """``actor`` whose actions are ``clamp(gain * tanh(pre), -1, 1)`` (a forward hook: parameters and state-dict
    keys unchanged); ``gain == 1`` leaves it as it is."""
    if gain != 1.0:
        actor.register_forward_hook(
            lambda _module, _args, output: ((gain * output[0]).clamp(-1.0, 1.0), output[1]))
    return actor


def build_critic(robots: int, obs_dim: int, action_dim: int, config: MADDPGConfig) -> nn.Module:
    if config.set_critic:
        critic: nn.Module = SetCritic(action_dim, config.hidden)
    elif config.critic == "team":
        critic = TeamCritic(robots, obs_dim, action_dim, config.hidden)
    else:
        critic = Critics(robots, obs_dim, action_dim, config.hidden, config.share_parameters)
    return read_in_frame(critic, config.frame)


def member_networks(module: nn.Module) -> list[nn.Module]:
    """The separately clipped networks of an actor/critic: each robot's MLP, or the whole set network."""
    return list(module.nets) if isinstance(module, (Actors, Critics)) else [module]


# --- replay buffer -------------------------------------------------------------------------------
@dataclass
class Batch:
    obs: torch.Tensor  # (b, N, obs_dim)
    actions: torch.Tensor  # (b, N, A) raw policy actions (see module docstring)
    rewards: torch.Tensor  # (b,) team reward
    next_obs: torch.Tensor  # (b, N, obs_dim)
    dones: torch.Tensor  # (b,) 1.0 where terminated (not truncated)
    discounts: torch.Tensor | None = None  # (b,) gamma^k of the k rewards summed (n-step); None = gamma


class ReplayBuffer:
    """Ring buffer of team transitions, filled ``B`` at a time, sampled uniformly (torch tensors)."""

    def __init__(self, capacity: int, robots: int, obs_dim: int, action_dim: int, per_robot_rewards: bool = False) -> None:
        self.capacity, self.size, self.position = capacity, 0, 0
        self.obs = torch.zeros(capacity, robots, obs_dim)
        self.actions = torch.zeros(capacity, robots, action_dim)
        self.rewards = torch.zeros((capacity, robots) if per_robot_rewards else (capacity,))  # (b,) team or (b, N)
        self.next_obs = torch.zeros(capacity, robots, obs_dim)
        self.dones = torch.zeros(capacity)
        self.discounts = torch.zeros(capacity)

    def add(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
            dones: np.ndarray, discounts: np.ndarray | float = 0.0) -> None:
        """Store ``B`` transitions (arrays with the batch axis first; ``discounts`` ``(B,)``: the n-step
        ``gamma^k`` of each, unused by one-step targets)."""
        count = obs.shape[0]
        if count > self.capacity:
            raise ValueError(f"ReplayBuffer.add: {count} transitions do not fit a buffer of {self.capacity}")
        columns = {"obs": obs, "actions": actions, "rewards": rewards, "next_obs": next_obs, "dones": dones}
        columns = {name: torch.as_tensor(value, dtype=torch.float32) for name, value in columns.items()}
        columns["discounts"] = torch.as_tensor(discounts, dtype=torch.float32).expand(count)
        head = min(count, self.capacity - self.position)  # rows that fit before the ring wraps
        for name, value in columns.items():  # contiguous slices (one copy each), not an index scatter
            store = getattr(self, name)
            store[self.position:self.position + head] = value[:head]
            if head < count:
                store[:count - head] = value[head:]
        self.position = int((self.position + count) % self.capacity)
        self.size = min(self.size + count, self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator) -> Batch:
        index = torch.randint(0, self.size, (batch_size,), generator=generator)
        return Batch(self.obs[index], self.actions[index], self.rewards[index], self.next_obs[index], self.dones[index],
                     self.discounts[index])

    @property
    def nbytes(self) -> int:
        """Bytes of the full buffer (what ``save_replay`` writes once it is full)."""
        return sum(t.element_size() * t.nelement() for t in (self.obs, self.actions, self.rewards, self.next_obs,
                                                              self.dones, self.discounts))

    def state_dict(self) -> dict[str, torch.Tensor]:
        n = self.size
        return {"obs": self.obs[:n], "actions": self.actions[:n], "rewards": self.rewards[:n],
                "next_obs": self.next_obs[:n], "dones": self.dones[:n], "discounts": self.discounts[:n],
                "position": torch.tensor(self.position)}

    def load_state_dict(self, state: Mapping[str, torch.Tensor]) -> None:
        n = min(state["obs"].shape[0], self.capacity)
        for name in ("obs", "actions", "rewards", "next_obs", "dones"):
            getattr(self, name)[:n] = state[name][:n]
        if "discounts" in state:  # (replays saved before n-step targets have none: one-step transitions)
            self.discounts[:n] = state["discounts"][:n]
        self.size, self.position = n, int(state["position"]) % self.capacity


class NStepWindow:
    """The last ``n`` batched steps of every environment, turned into ``n``-step transitions.

    ``push`` takes one batched step (``B`` environments in lockstep) and returns the transitions that are
    complete, as ``ReplayBuffer.add`` arguments: each environment's step ``t - n + 1`` once its episode
    has ``n`` steps (``n`` rewards summed with ``gamma^j``, bootstrapped from this step's ``next_obs`` at
    ``gamma^n``), and, when an episode ends (terminated or truncated), every step of it still pending
    (``k < n`` rewards, ``gamma^k``; ``done`` is the termination, so a truncated end still bootstraps).
    The window is not checkpointed: a resumed run starts it empty.
    """

    def __init__(self, n: int, gamma: float, num_envs: int) -> None:
        self.n, self.gamma = n, gamma
        self.lengths = np.zeros(num_envs, dtype=np.int64)  # steps of each env's episode in the window (<= n)
        self.slots: dict[str, np.ndarray] = {}  # "obs", "actions", "rewards": (n, B, ...) rings
        self.t = 0

    def push(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
             terminated: np.ndarray, ended: np.ndarray) -> tuple[np.ndarray, ...]:
        """Store step ``t``; return ``(obs, actions, rewards, next_obs, dones, discounts)`` of the completed ones."""
        n, slot = self.n, self.t % self.n
        for name, value in (("obs", obs), ("actions", actions), ("rewards", rewards)):
            if name not in self.slots:
                self.slots[name] = np.zeros((n,) + np.shape(value), dtype=np.asarray(value).dtype)
            self.slots[name][slot] = value
        self.lengths = np.minimum(self.lengths + 1, n)
        groups = [(np.flatnonzero(self.lengths == n), n - 1)]  # lag n - 1: a full window
        groups += [(np.flatnonzero(ended & (self.lengths > lag)), lag) for lag in range(n - 1)]  # ends: the rest
        parts = []  # one per lag, possibly empty (indexing and concatenation keep every shape)
        for ids, lag in groups:
            start = (self.t - lag) % n
            returns = sum(self.gamma ** j * self.slots["rewards"][(self.t - lag + j) % n][ids] for j in range(lag + 1))
            parts.append((self.slots["obs"][start][ids], self.slots["actions"][start][ids], returns, next_obs[ids],
                          terminated[ids], np.full(ids.size, self.gamma ** (lag + 1))))
        self.lengths[ended] = 0
        self.t += 1
        return tuple(np.concatenate(column) for column in zip(*parts))


# --- the learner ---------------------------------------------------------------------------------
class MADDPG(nn.Module):
    """Actors, critics, their targets and optimizers, and the MADDPG update."""

    def __init__(self, robots: int, obs_dim: int, action_dim: int, config: MADDPGConfig) -> None:
        super().__init__()
        self.config, self.robots, self.obs_dim, self.action_dim = config, robots, obs_dim, action_dim
        self.team_critic = config.team_critic
        self.entity_inputs = config.network == "set"
        self.actors = build_actor(robots, obs_dim, action_dim, config)
        self.critics = build_critic(robots, obs_dim, action_dim, config)
        self.target_actors = build_actor(robots, obs_dim, action_dim, config)
        self.target_critics = build_critic(robots, obs_dim, action_dim, config)
        self.target_actors.load_state_dict(self.actors.state_dict())
        self.target_critics.load_state_dict(self.critics.state_dict())
        for p in list(self.target_actors.parameters()) + list(self.target_critics.parameters()):
            p.requires_grad_(False)
        # Adam is elementwise, so one optimizer over all robots' networks equals one per robot. The weights of
        # each network live in one flat tensor, so the Adam step, the clipping and the target update are one
        # kernel each (update rounds/s: docs/TUNING.md, sessions 9 and 12).
        self.flat = {name: FlatParameters(member_networks(getattr(self, name)))
                     for name in ("actors", "critics", "target_actors", "target_critics")}
        self.actor_optimizer = flat_parameters.adam(self.flat["actors"], config.actor_lr)
        self.critic_optimizer = flat_parameters.adam(self.flat["critics"], config.critic_lr)
        self.updates = 0

    def scale_learning_rates(self, factor: float) -> None:
        """Set both optimizers' learning rates to ``factor`` times the configured ones."""
        self.actor_optimizer.param_groups[0]["lr"] = self.config.actor_lr * factor
        self.critic_optimizer.param_groups[0]["lr"] = self.config.critic_lr * factor

    def q_values(self, critics: nn.Module, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``(b, 1)`` team value (``"set"``) or ``(b, N)`` per-robot values of the joint action ``(b, N, A)``."""
        if self.team_critic:
            return critics(obs, actions)[:, None]
        return critics(obs, actions.reshape(actions.shape[0], -1))

    def inputs(self, obs: torch.Tensor) -> Any:
        """What the networks read: the observation itself, or (``"set"``) its entities, split once and shared
        by every network that reads the same observations in an update."""
        if not self.entity_inputs:
            return obs  # the networks' pre-hooks rotate it when frame is "body"
        return Entities(to_body_frame(obs) if self.config.frame == "body" else obs)

    def bellman_targets(self, batch: Batch, next_inputs: Any = None) -> torch.Tensor:
        """``y = r + gamma (1 - done) Q'(o', mu'(o'))``, ``(b, 1)`` (team critic) or ``(b, N)``; with ``n_step > 1``
        ``r`` is the discounted sum of up to ``n`` rewards and ``gamma`` is ``batch.discounts`` (``gamma^k``)."""
        c = self.config
        with torch.no_grad():
            next_inputs = self.inputs(batch.next_obs) if next_inputs is None else next_inputs
            next_actions, _ = self.target_actors(next_inputs)
            q_next = self.q_values(self.target_critics, next_inputs, next_actions)
            rewards = batch.rewards if batch.rewards.dim() == 2 else batch.rewards[:, None]
            if c.n_step == 1:
                return rewards + c.gamma * (1.0 - batch.dones[:, None]) * q_next
            return rewards + batch.discounts[:, None] * (1.0 - batch.dones[:, None]) * q_next

    def critic_loss(self, batch: Batch, targets: torch.Tensor | None = None, inputs: Any = None) -> torch.Tensor:
        """Sum over critics of each one's mean squared Bellman error."""
        targets = self.bellman_targets(batch) if targets is None else targets
        inputs = self.inputs(batch.obs) if inputs is None else inputs
        q = self.q_values(self.critics, inputs, batch.actions)
        return (q - targets).pow(2).mean(dim=0).sum()

    def actor_losses(self, batch: Batch, inputs: Any = None) -> torch.Tensor:
        """Actor losses, ``(1,)`` for the team critic or ``(N,)`` per robot, plus ``reg * mean(pre_tanh^2)``.

        Team critic: ``-Q(o, mu_1(o_1), ..., mu_N(o_N))`` (one pass; the shared actor gets every robot's
        ``grad_{a_n} Q``). Per-robot critics (Lowe et al.): critic ``n`` sees robot ``n``'s action from its
        current actor and every other robot's from the buffer, so ``loss_n``'s gradient w.r.t. another
        robot's actor is exactly zero.
        """
        b, n_robots = batch.obs.shape[0], self.robots
        inputs = self.inputs(batch.obs) if inputs is None else inputs
        policy_actions, pre_tanh = self.actors(inputs)  # (b, N, A)
        if self.team_critic:
            q = self.critics(inputs, policy_actions)
            return (-q.mean() + self.config.actor_reg * pre_tanh.pow(2).mean())[None]
        own = torch.eye(n_robots, dtype=torch.bool)[:, None, :, None]  # (N, 1, N, 1): slot n of joint n
        joint = torch.where(own, policy_actions[None], batch.actions[None].detach())  # (N, b, N, A)
        q = self.critics(batch.obs, joint.reshape(n_robots, b, -1))  # (b, N)
        regulariser = pre_tanh.pow(2).mean(dim=(0, 2))
        return -q.mean(dim=0) + self.config.actor_reg * regulariser

    def update(self, batch: Batch) -> dict[str, float]:
        """One MADDPG round on a minibatch: critics, then actors, then soft target updates."""
        c = self.config
        inputs = self.inputs(batch.obs)
        targets = self.bellman_targets(batch, self.inputs(batch.next_obs))
        critic_loss = self.critic_loss(batch, targets, inputs)
        critic_norm = self._descend(critic_loss, self.flat["critics"], self.critic_optimizer)
        actor_losses = self.actor_losses(batch, inputs)
        actor_norm = self._descend(actor_losses.sum(), self.flat["actors"], self.actor_optimizer)  # robot n's
        # actor receives only loss_n's gradient; the critics' weights get none (autograd.grad of the actors only)
        self.flat["target_actors"].lerp_(self.flat["actors"], c.tau)
        self.flat["target_critics"].lerp_(self.flat["critics"], c.tau)
        self.updates += 1
        return {"loss/critic": critic_loss.item() / targets.shape[1], "q/target_mean": targets.mean().item(),
                "grad/critic_norm": critic_norm.mean().item(), "loss/actor": actor_losses.mean().item(),
                "grad/actor_norm": actor_norm.mean().item()}

    def _descend(self, loss: torch.Tensor, flat: FlatParameters, optimizer: torch.optim.Optimizer) -> torch.Tensor:
        """One clipped Adam step of ``flat``'s networks on ``loss``; returns each member network's gradient norm."""
        gradient, per_parameter = flat.gradient(loss)
        norms = flat.clip_(gradient, per_parameter, self.config.grad_clip)
        flat_parameters.step(optimizer, gradient)
        return norms

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic team action ``(B, N, A)`` for observations ``(B, N, obs_dim)``."""
        actions, _ = self.actors(torch.as_tensor(obs, dtype=torch.float32))
        return actions.numpy()

    def training_state(self) -> dict[str, Any]:
        return {"actor_optimizer": self.actor_optimizer.state_dict(),
                "critic_optimizer": self.critic_optimizer.state_dict(), "updates": self.updates}

    def load_training_state(self, state: Mapping[str, Any]) -> None:
        self.actor_optimizer.load_state_dict(flat_parameters.flat_adam_state(state["actor_optimizer"]))
        self.critic_optimizer.load_state_dict(flat_parameters.flat_adam_state(state["critic_optimizer"]))
        self.updates = int(state["updates"])


# --- the training loop ---------------------------------------------------------------------------
_TORQUE_OUTPUT = {False: "torques", True: "turn-rate commands"}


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
        self.signal = config.training_signal
        self.buffer = ReplayBuffer(config.buffer_size, world_config.robots, self.world.obs_dim, self.world.action_dim,
                                   per_robot_rewards=config.per_robot_rewards)
        self.window = NStepWindow(config.n_step, config.gamma, config.num_envs) if config.n_step > 1 else None
        self.to_world = TurnCommand(world_config) if config.turn_command else None  # actor outputs -> world actions
        self.steps = 0  # environment transitions collected
        self.total_timesteps = 0
        self.obs = self.world.reset()
        b = config.num_envs
        self._episode_return, self._episode_length = np.zeros(b), np.zeros(b, dtype=np.int64)
        self._episode_collisions = np.zeros(b, dtype=np.int64)
        self.finished: list[dict[str, float]] = []  # episodes that ended since the hook last cleared it
        self.last_metrics: dict[str, float] = {}
        self.warmup_until = config.learning_starts

    @property
    def obs_dim(self) -> int:
        return self.world.obs_dim

    @property
    def action_dim(self) -> int:
        return self.world.action_dim

    @property
    def updates(self) -> int:
        """Gradient rounds so far."""
        return int(self.agent.updates)

    def scalars(self) -> dict[str, float]:
        """The last update's losses and norms and the exploration noise, for the training log."""
        return {**self.last_metrics, "train/noise_std": self.noise_std(), "train/lr_factor": self.lr_factor()}

    def set_logger(self, folder: str) -> None:
        """MADDPG logs through ``scalars`` only (the training CLI writes them)."""

    # schedules over environment transitions
    def _linear(self, first: float, last: float, begin: float, end: float) -> float:
        """``first`` until transition ``begin``, linear to ``last`` at ``end``, ``last`` after."""
        fraction = 1.0 if end <= begin else min(1.0, max(0.0, (self.steps - begin) / (end - begin)))
        return first + (last - first) * fraction

    def noise_std(self) -> float:
        c = self.config
        return self._linear(c.noise_start, c.noise_end, 0.0, c.exploration_fraction * max(self.total_timesteps, 1))

    def lr_factor(self) -> float:
        """Factor of both learning rates now: 1 until ``lr_decay_start`` of the run, then linear to ``lr_final``."""
        c = self.config
        return self._linear(1.0, c.lr_final, c.lr_decay_start * self.total_timesteps, float(self.total_timesteps))

    def explore(self, obs: np.ndarray) -> np.ndarray:
        """Behaviour actions ``(B, N, A)``: uniform during warm-up, then policy + Gaussian noise, in [-1, 1]."""
        if self.steps < self.warmup_until:
            return self.rng.uniform(-1.0, 1.0, obs.shape[:2] + (self.world.action_dim,))
        actions = self.agent.act(obs)
        return np.clip(actions + self.noise_std() * self.rng.standard_normal(actions.shape), -1.0, 1.0)

    def world_actions(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """What the world gets for actor-space ``actions`` ``(B, N, A)`` (turn-rate commands become torques)."""
        return actions if self.to_world is None else self.to_world(obs, actions)

    def _step_and_store(self, actions: np.ndarray) -> Any:
        """Step the world with the actor-space actions (``world_actions`` of them) and store the transitions
        with the training signal's reward (``(B,)`` team, or ``(B, N)`` with per-robot rewards; see
        ``toolkit/rewards.py``). The buffer keeps the actor-space actions: the critics read those."""
        before = self.signal.before(self.world)
        result = self.world.step(self.world_actions(self.obs, actions))
        rewards = self.signal.rewards(self.world, result.rewards, result.terminated, before)
        if self.window is None:
            self.buffer.add(self.obs, actions, rewards, result.observations, result.terminated)
        else:
            self.buffer.add(*self.window.push(self.obs, actions, rewards, result.observations, result.terminated,
                                              result.terminated | result.truncated))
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
            self.agent.scale_learning_rates(self.lr_factor())
            for _ in range(c.updates_per_step):
                self.last_metrics = self.agent.update(self.buffer.sample(c.batch_size, self.sampler))

    def learn(self, total_timesteps: int, hook: Callable[["MADDPGTrainer"], None] | None = None) -> None:
        self.total_timesteps = max(total_timesteps, self.total_timesteps)
        while self.steps < total_timesteps:
            self.train_step()
            if hook is not None:
                hook(self)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic team action ``(B, N, A)`` for the world (no exploration noise), for evaluation."""
        return self.world_actions(obs, self.agent.act(obs).astype(np.float64))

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

        Without ``training`` this is a warm start: the networks (actors, critics and their targets) are
        loaded, the buffer is filled with ``learning_starts`` transitions of the loaded policy plus
        exploration noise, and everything else starts fresh; with ``"set"`` networks the checkpoint may come
        from a different team size or obstacle count. Without a saved replay buffer the buffer refills:
        ``learning_starts`` new transitions (collected with the restored policy plus exploration noise, not
        uniform actions) before updates resume. The environments restart on fresh scenarios drawn from
        ``(seed, steps)``.
        """
        from toolkit.checkpoint import load_state_dict_checked

        load_state_dict_checked(self.agent, model, "resume")
        if training is None:  # warm start: fill the buffer with the loaded policy (+ noise), not uniform actions
            self.warmup_until = 0
            self._refill(self.config.learning_starts)
            return
        self.agent.load_training_state(training)
        self.steps = int(training["steps"])
        self.sampler.set_state(training["sampler"])
        self.rng = _generator_from_tensor(training["rng"])
        self.obs = self.world.reset(seed=int(self.config.seed * 1_000_003 + self.steps))
        self._episode_return[:], self._episode_length[:], self._episode_collisions[:] = 0.0, 0, 0
        self.warmup_until = 0
        if replay is not None:
            self.buffer.load_state_dict(replay)
        else:
            self._refill(self.config.learning_starts)

    def warm_start(self, model: Mapping[str, torch.Tensor], parent_meta: Mapping[str, Any]) -> None:
        """Start from a parent checkpoint's networks (``--init-from``). The ``"set"`` networks load for any
        ``N`` and ``K``; the MLPs of another team size or obstacle count are widened first
        (``toolkit/widen.py``). ``CheckpointError`` where the parent's networks cannot start this run."""
        from toolkit.checkpoint import CheckpointError
        from toolkit.widen import widen_mlp_state

        world = parent_meta.get("world") or {}
        parent_turn_command = bool((parent_meta.get("algo") or {}).get("turn_command", False))
        if parent_turn_command != self.config.turn_command:
            raise CheckpointError(f"warm start: the parent's actor outputs {_TORQUE_OUTPUT[parent_turn_command]}, "
                                  f"this run's {_TORQUE_OUTPUT[self.config.turn_command]} (algo.turn_command)")
        parent = (world.get("robots"), world.get("obstacles"))
        child = (self.world_config.robots, self.world_config.obstacles)
        if self.config.network == "mlp" and parent != child:
            try:
                model = widen_mlp_state(model, parent_meta, child, self.config.to_dict(), self.action_dim)
            except ValueError as error:
                raise CheckpointError(f"warm start: {error}") from None
        self.load(model, None)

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


