"""Size-agnostic MADDPG networks: a shared, permutation-equivariant actor and a permutation-invariant team
critic over robots, goals and obstacles (the paper's future work, Sec. V-A: "a local critic ... thinking of
the robots as nodes on a graph").

No parameter's shape depends on ``N`` or ``K``: one network loads and runs for any team size and obstacle
count, which is what lets an ``N = 4`` run warm-start from an ``N = 3`` checkpoint. Both networks read the
world's per-robot observation (layout in ``envs/observation.py``) and split it into entities; ``N`` is the
observation's robot axis and ``K`` follows from its width.

- ``SetActor``: robot ``n``'s action from its own observation only (decentralized execution). Goal tokens
  (offset, heading error, distance, and how close the nearest *sensed* teammate is to that goal) are read
  by multi-head attention with the robot's own state as the query; sensed robots and obstacles are pooled
  (masked mean and max). One set of weights for every robot and no robot index, so permuting the robots
  permutes the actions, and permuting goals or obstacle slots changes nothing.
- ``SetCritic``: one team value ``Q(o_1..o_N, a_1..a_N)`` (the paper's reward is global and the same for
  every robot, so every robot's centralized critic is the same function). It is a robot-goal bipartite
  graph: an edge embedding per (robot, goal) pair from the pair's offset and the robot's velocity and
  action; each goal pools its edges over robots with attention (which robot is coming), each robot pools
  over goals; robot nodes also carry their sensed neighbours and obstacles; mean and max pooling give ``Q``.
"""

from __future__ import annotations

import functools

import torch
import torch.nn as nn

from envs.observation import GOAL_FEATURES, OBSTACLE_FEATURES, OWN_FEATURES, ROBOT_FEATURES

NO_TEAMMATE = 2.0  # m, the "nearest sensed teammate's distance to the goal" when no teammate is sensed


FRAMES = ("world", "body")  # the frame in which the networks read offsets and velocities


def _vector_columns(robots: int, width: int) -> tuple[list[int], list[int]]:
    """Columns of the x and y components of every world-frame vector of an observation (the own velocity,
    goal offsets, teammates' offsets and relative velocities, obstacle offsets; layout in
    ``envs/observation.py``). The own position and heading stay world-frame (the walls are)."""
    robot_start = OWN_FEATURES + GOAL_FEATURES * robots
    obstacle_start = robot_start + ROBOT_FEATURES * (robots - 1)
    xs = [4] + [OWN_FEATURES + GOAL_FEATURES * m for m in range(robots)]
    for m in range(robots - 1):
        xs += [robot_start + ROBOT_FEATURES * m, robot_start + ROBOT_FEATURES * m + 2]
    xs += list(range(obstacle_start, width, OBSTACLE_FEATURES))
    return xs, [x + 1 for x in xs]


@functools.lru_cache(maxsize=32)
def _rotation_operands(robots: int, width: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``mask (width,)``: 1 on every vector component; ``perpendicular (width, width)``: maps each vector
    ``(x, y)`` to ``(y, -x)`` and every other column to 0."""
    xs, ys = _vector_columns(robots, width)
    mask = torch.zeros(width)
    mask[xs + ys] = 1.0
    perpendicular = torch.zeros(width, width)
    perpendicular[ys, xs] = 1.0  # column x of the output reads +y
    perpendicular[xs, ys] = -1.0  # column y reads -x
    return mask, perpendicular


def to_body_frame(obs: torch.Tensor) -> torch.Tensor:
    """Per-robot observations ``(..., N, obs_dim)`` with every offset and velocity rotated into the robot's
    own frame (x along its heading): ``(c x + s y, c y - s x)`` for heading ``(c, s)`` = columns 2, 3.

    A unicycle's actions (forward force, torque) are body-frame, so a body-frame goal offset reads as
    "ahead / to the left" directly; in the world frame an MLP must learn that product of inputs itself.
    Zero (unsensed) slots stay zero. A pure function of the observation (no parameters): one small matmul
    and two elementwise products."""
    mask, perpendicular = _rotation_operands(obs.shape[-2], obs.shape[-1])
    mask, perpendicular = mask.to(obs.dtype), perpendicular.to(obs.dtype)
    c, s = obs[..., 2:3], obs[..., 3:4]
    return obs * (1.0 + mask * (c - 1.0)) + (obs @ perpendicular) * (mask * s)


def read_in_frame(net: nn.Module, frame: str) -> nn.Module:
    """``net`` reading its first input (an observation tensor) in ``frame``; ``"body"`` rotates it with
    ``to_body_frame`` in a forward pre-hook, so the network's parameters and state-dict keys are unchanged.
    Already-split ``Entities`` pass through (``MADDPG.inputs`` rotates before splitting)."""
    if frame not in FRAMES:
        raise ValueError(f"frame: unknown {frame!r}; valid: {list(FRAMES)}")
    if frame == "body":
        net.register_forward_pre_hook(
            lambda _module, args: (to_body_frame(args[0]),) + args[1:] if isinstance(args[0], torch.Tensor) else None)
    return net


def mlp(in_dim: int, hidden: int, out_dim: int, layers: int = 2) -> nn.Sequential:
    """``layers`` hidden ReLU layers of ``hidden`` units, then a linear output."""
    modules: list[nn.Module] = []
    width = in_dim
    for _ in range(layers):
        modules += [nn.Linear(width, hidden), nn.ReLU()]
        width = hidden
    modules.append(nn.Linear(width, out_dim))
    return nn.Sequential(*modules)


class Entities:
    """The entities of per-robot observations ``obs (b, N, obs_dim)``.

    ``own (b, N, 7)``; ``goals (b, N, M, 6)``: dx, dy, cos, sin of the heading error, distance, nearest
    sensed teammate's distance to the goal; ``robots (b, N, N-1, 5)``: dx, dy, dvx, dvy, distance and
    ``robot_mask (b, N, N-1)``; ``obstacles (b, N, K, 4)``: dx, dy, radius, surface distance and
    ``obstacle_mask``. Unsensed slots are zero with mask False.
    """

    def __init__(self, obs: torch.Tensor) -> None:
        n, width = obs.shape[-2], obs.shape[-1]
        robot_start = OWN_FEATURES + GOAL_FEATURES * n
        obstacle_start = robot_start + ROBOT_FEATURES * (n - 1)
        k, rest = divmod(width - obstacle_start, OBSTACLE_FEATURES)
        if rest or k < 0:
            raise ValueError(f"obs: width {width} is not a {n}-robot observation (7 + 4N + 5(N-1) + 4K)")
        lead = obs.shape[:-1]
        self.own = obs[..., :OWN_FEATURES]
        goals = obs[..., OWN_FEATURES:robot_start].reshape(*lead, n, GOAL_FEATURES)
        robots = obs[..., robot_start:obstacle_start].reshape(*lead, n - 1, ROBOT_FEATURES)
        obstacles = obs[..., obstacle_start:].reshape(*lead, k, OBSTACLE_FEATURES)
        self.robot_mask = robots[..., 4] > 0.5
        self.obstacle_mask = obstacles[..., 3] > 0.5
        goal_offsets = goals[..., :2]
        goal_distance = goal_offsets.norm(dim=-1, keepdim=True)
        if n > 1:  # distance of each sensed teammate to each goal: |g - o| with both offsets from this robot
            gap = (goal_offsets[..., :, None, :] - robots[..., None, :, :2]).norm(dim=-1)  # (..., M, N-1)
            gap = gap.masked_fill(~self.robot_mask[..., None, :], NO_TEAMMATE)
            teammate = gap.min(dim=-1).values.clamp(max=NO_TEAMMATE)[..., None]
        else:
            teammate = torch.full_like(goal_distance, NO_TEAMMATE)
        self.goals = torch.cat([goals, goal_distance, teammate], dim=-1)
        self.robots = torch.cat([robots[..., :4], robots[..., :2].norm(dim=-1, keepdim=True)], dim=-1)
        surface = obstacles[..., :2].norm(dim=-1, keepdim=True) - obstacles[..., 2:3]
        self.obstacles = torch.cat([obstacles[..., :3], surface], dim=-1)


GOAL_TOKEN, ROBOT_TOKEN, OBSTACLE_TOKEN = 6, 5, 4


def as_entities(obs: "torch.Tensor | Entities") -> Entities:
    """``obs`` split into entities (an ``Entities`` passes through: one split serves several networks)."""
    return obs if isinstance(obs, Entities) else Entities(obs)


def encoder(in_dim: int, hidden: int) -> nn.Sequential:
    """A token embedding: one linear layer and a ReLU (tokens are many, so they get the cheapest encoder)."""
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU())


def masked_sum(tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Sum of the sensed tokens over the token axis ``-2``: ``(..., T, H), (..., T) -> (..., H)`` (Deep Sets
    pooling; the sum keeps the count, and is one multiply and one reduction)."""
    return (tokens * mask[..., None].to(tokens.dtype)).sum(dim=-2)


class NeighbourEncoder(nn.Module):
    """Sensed robots and obstacles of each robot, pooled: ``Entities -> (b, N, 2 H)``."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.robot = encoder(ROBOT_TOKEN, hidden)
        self.obstacle = encoder(OBSTACLE_TOKEN, hidden)

    def forward(self, e: Entities) -> torch.Tensor:
        return torch.cat([masked_sum(self.robot(e.robots), e.robot_mask),
                          masked_sum(self.obstacle(e.obstacles), e.obstacle_mask)], dim=-1)


class SetActor(nn.Module):
    """``mu(o_n) = tanh(f(o_n))`` with one shared ``f``; ``forward(obs (b, N, obs_dim)) -> (actions, pre_tanh)``,
    both ``(b, N, A)``."""

    def __init__(self, action_dim: int, hidden: int = 64, heads: int = 4) -> None:
        super().__init__()
        if hidden % heads:
            raise ValueError(f"hidden: {hidden} is not a multiple of heads {heads}")
        self.action_dim, self.hidden, self.heads = action_dim, hidden, heads
        self.own = encoder(OWN_FEATURES, hidden)
        self.query = nn.Linear(hidden, hidden)
        self.goal = nn.Sequential(encoder(GOAL_TOKEN, hidden), nn.Linear(hidden, 2 * hidden))  # keys | values
        self.neighbours = NeighbourEncoder(hidden)
        self.head = mlp(4 * hidden, hidden, action_dim)

    def forward(self, obs: "torch.Tensor | Entities") -> tuple[torch.Tensor, torch.Tensor]:
        e = as_entities(obs)
        own = self.own(e.own)  # (b, N, H)
        h, d = self.heads, self.hidden // self.heads
        q = self.query(own).unflatten(-1, (h, d))  # (b, N, h, d)
        k, v = self.goal(e.goals).unflatten(-1, (2, h, d)).unbind(dim=-3)  # (b, N, M, h, d) each
        weights = torch.softmax((k * q[..., None, :, :]).sum(-1) / d ** 0.5, dim=-2)  # (b, N, M, h)
        attended = (weights[..., None] * v).sum(dim=-3).flatten(-2)  # (b, N, H)
        pre = self.head(torch.cat([own, attended, self.neighbours(e)], dim=-1))
        return torch.tanh(pre), pre


class SetCritic(nn.Module):
    """Team value ``Q(o, a)``: ``forward(obs (b, N, obs_dim), actions (b, N, A)) -> (b,)``."""

    def __init__(self, action_dim: int, hidden: int = 64) -> None:
        super().__init__()
        self.hidden = hidden
        edge_in = GOAL_TOKEN + 3 + action_dim  # pair features + the robot's vx, vy, omega + its action
        self.edge = mlp(edge_in, hidden, hidden, layers=1)
        self.scores = nn.Linear(hidden, 2)  # attention logits: over robots (per goal), over goals (per robot)
        self.node = encoder(OWN_FEATURES + action_dim, hidden)
        self.neighbours = NeighbourEncoder(hidden)
        self.robot_out = encoder(4 * hidden, hidden)
        self.out = mlp(4 * hidden, hidden, 1)

    def forward(self, obs: "torch.Tensor | Entities", actions: torch.Tensor) -> torch.Tensor:
        e = as_entities(obs)
        m = e.goals.shape[-2]
        motion = torch.cat([e.own[..., 4:7], actions], dim=-1)  # (b, N, 3 + A)
        edges = self.edge(torch.cat([e.goals, motion[..., None, :].expand(-1, -1, m, -1)], dim=-1))  # (b, N, M, H)
        scores = self.scores(edges)  # (b, N, M, 2)
        per_goal = (torch.softmax(scores[..., :1], dim=1) * edges).sum(dim=1)  # (b, M, H): over robots
        per_robot = (torch.softmax(scores[..., 1:], dim=2) * edges).sum(dim=2)  # (b, N, H): over goals
        node = self.node(torch.cat([e.own, actions], dim=-1))
        robots = self.robot_out(torch.cat([node, per_robot, self.neighbours(e)], dim=-1))  # (b, N, H)
        pooled = torch.cat([per_goal.mean(dim=1), per_goal.max(dim=1).values,
                            robots.mean(dim=1), robots.max(dim=1).values], dim=-1)
        return self.out(pooled)[:, 0]
