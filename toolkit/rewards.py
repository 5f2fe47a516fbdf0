"""Training-signal terms added to the world's team reward by the MADDPG trainer.

Two families, and a clear line between them:

- **Assignment-free** (``"nearest"``, the paper's principles): every term is a function of the
  per-goal coverage metric ``c_j = min_i (|p_i - g_j| + D_c(i, j))`` (the cost of goal ``j``'s best
  robot), summed over goals. It is invariant to relabeling robots and goals, identical for every robot
  and computes no robot-to-goal assignment (Sec. IV-A: "the learning algorithm does not have an explicit
  assignment of goals in the states or in the reward function"). Its maximum, 0, is reached only when
  every goal has a robot on it, which with ``N = M`` robots means a perfect matching, so the optimum is
  the paper's task; a robot gains from approaching goal ``j`` only while it is ``j``'s nearest robot,
  which is the credit structure of MPE's ``simple_spread`` (sum over landmarks of the nearest agent's
  distance), the setting the paper's MADDPG descends from. (A ``"chamfer"`` signal, which added each
  robot's cost to its own best goal, was removed after it did not help at N = 3 or N = 5: docs/TUNING.md,
  sessions 6 and 27.)
- **Assignment-based** (``"assignment"``, *not* the paper's): the coverage metric summed along the best
  robot-to-goal permutation, optionally split per robot (critic ``n`` gets robot ``n``'s share). Kept for
  the ``marl-rvo-assigned`` ablation, which shows what an assignment in the training signal buys.

Each family has a *potential* ``Phi(s) (B,)`` (used for potential-based shaping ``F = gamma Phi(s') -
Phi(s)``, Ng et al. 1999, policy-invariant) and *terms* (the same quantity as a dense reward, which does
change the optimum). ``precision > 0`` adds a well ``precision * (1 - exp(-c / epsilon))`` per goal (or
assigned pair), ``epsilon`` the world's coverage threshold: the last centimetres, where coverage is
decided, weigh more.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Callable

import numpy as np

from envs.world import World

SIGNALS: tuple[str, ...] = ("nearest", "assignment")
ASSIGNMENT_FREE: tuple[str, ...] = ("nearest",)
RETIRED_SIGNALS: tuple[str, ...] = ("chamfer",)  # removed after their experiments (docs/TUNING.md)


def _well(cost: np.ndarray, precision: float, epsilon: float) -> np.ndarray:
    return cost + precision * -np.expm1(-cost / epsilon) if precision else cost


def pair_costs(world: World, heading_range: float = 0.0) -> np.ndarray:
    """Coverage metric of every robot-goal pair, ``d_ij + D_c(i, j)``, ``(B, N robots, M goals)``. With
    ``heading_range`` ``r > 0`` (m) the heading error is gated by distance, ``d_ij + exp(-d_ij / r) D_c(i, j)``:
    far from a goal only the distance counts (a robot's heading then does not decide which robot is a goal's
    best), at the goal the full metric does, so the minimum (0) and the covered states are unchanged."""
    distances = world.goal_distances()
    heading = world.heading_distances()
    return distances + (heading * np.exp(-distances / heading_range) if heading_range else heading)


def goal_costs(world: World, heading_range: float = 0.0) -> np.ndarray:
    """Coverage metric of every goal's best robot, ``c_j = min_i (d_ij + D_c(i, j))``, ``(B, M)``."""
    return pair_costs(world, heading_range).min(axis=1)


def nearest_terms(world: World, precision: float = 0.0, heading_range: float = 0.0) -> np.ndarray:
    """Minus each goal's best-robot cost (plus well), ``(B, M)``; assignment-free, relabeling-invariant."""
    return -_well(goal_costs(world, heading_range), precision, world.config.coverage_threshold)


_PERMUTATIONS: dict[int, np.ndarray] = {}


def assignment_terms(world: World, precision: float = 0.0, heading_range: float = 0.0) -> np.ndarray:
    """Each robot's term ``(B, N)`` along the best (min-sum) robot-to-goal permutation, found by enumerating
    the ``N!`` permutations: minus its coverage metric (plus well) to the goal that permutation gives it."""
    cost = pair_costs(world, heading_range)
    n = cost.shape[1]
    perms = _PERMUTATIONS.get(n)
    if perms is None:
        perms = _PERMUTATIONS[n] = np.array(list(itertools.permutations(range(n))), dtype=np.intp)  # (P, n)
    pair = _well(cost[:, np.arange(n)[None, :], perms], precision, world.config.coverage_threshold)  # (B, P, n)
    best = pair.sum(axis=2).argmin(axis=1)
    return -pair[np.arange(pair.shape[0]), best]


TERMS: dict[str, Callable[..., np.ndarray]] = {"nearest": nearest_terms, "assignment": assignment_terms}


def potential(world: World, signal: str, precision: float = 0.0, heading_range: float = 0.0) -> np.ndarray:
    """Team potential ``Phi(s)`` ``(B,)``: the signal's terms summed."""
    return TERMS[signal](world, precision, heading_range).sum(axis=1)


@dataclass(frozen=True)
class TrainingSignal:
    """What the trainer adds to the world's team reward each step (weights 0 = the world's reward only).

    ``shaping_weight``: potential-based shaping on ``signal``'s potential (``Phi(terminal) = 0``).
    ``dense_weight``: ``signal``'s terms of the next state as a dense reward; with ``per_robot`` (only
    ``"assignment"``) critic ``n`` gets robot ``n``'s own term, so rewards are ``(B, N)``.
    """

    signal: str = "nearest"
    shaping_weight: float = 0.0
    dense_weight: float = 0.0
    precision: float = 0.0
    per_robot: bool = False
    gamma: float = 0.95
    heading_range: float = 0.0  # m; > 0 gates the metric's heading error by distance (``pair_costs``)

    def __post_init__(self) -> None:
        if self.signal not in SIGNALS:
            raise ValueError(f"signal: unknown {self.signal!r}; valid: {list(SIGNALS)}")
        if self.per_robot and self.signal != "assignment":
            raise ValueError("per_robot: per-robot rewards need the 'assignment' signal (the assignment-free "
                             "signal is one team reward, the same for every robot)")

    @property
    def per_robot_rewards(self) -> bool:
        return self.per_robot and self.dense_weight > 0

    @property
    def active(self) -> bool:
        return bool(self.shaping_weight or self.dense_weight)

    def before(self, world: World) -> np.ndarray | None:
        """``Phi(s)`` ``(B,)`` before the step (``None`` without shaping)."""
        return potential(world, self.signal, self.precision, self.heading_range) if self.shaping_weight else None

    def rewards(self, world: World, team_reward: np.ndarray, terminated: np.ndarray,
                before: np.ndarray | None) -> np.ndarray:
        """The stored reward after the step: ``(B,)`` team, or ``(B, N)`` with ``per_robot_rewards``."""
        if not self.active:
            return team_reward
        terms = TERMS[self.signal](world, self.precision, self.heading_range)  # (B, M), (B, M + N) or (B, N)
        rewards = team_reward.astype(np.float64)
        if self.shaping_weight:  # Phi(terminal) = 0 keeps the shaping policy-invariant in episodic tasks
            after = np.where(terminated, 0.0, terms.sum(axis=1))
            rewards = rewards + self.shaping_weight * (self.gamma * after - before)
        if self.per_robot_rewards:
            return rewards[:, None] + self.dense_weight * terms
        if self.dense_weight:
            rewards = rewards + self.dense_weight * terms.sum(axis=1)
        return rewards
