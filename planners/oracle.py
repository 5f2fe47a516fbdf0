"""The oracle reference (method "oracle"): optimal assignment on path length, shortest paths at full speed.

It shows the floor a learned method can aim at in the same world: no learning, no coordination beyond the
world's own safety layer. Per episode (``reset``), for every robot-goal pair:

- the straight segment when it keeps ``R + delta + clearance`` from every obstacle and wall, else
- the shortest 8-connected lattice path around the obstacles (``planners/lattice.py``, 0.1 m), shortened by
  line of sight (each waypoint is joined to the furthest later one it sees);

its length is the pair's cost, and goals are assigned by the Hungarian method on these lengths (minimum total
path length, ``planners.assignment.min_sum``). Per step (``act``) each robot heads at ``max_speed`` for the
furthest waypoint of its path that it sees from where it is (so a robot pushed off its path by the safety
layer rejoins it without backtracking), with deadbeat arrival at the goal, and turns to the goal heading
(the shared tracking law, ``planners/tracking.py``). The robots do not coordinate: the world's min projection
and braking fallback (``safety = "min"``, the layer MARL+RVO runs under) keep them apart.

Episodes without a collision-free assignment (a goal no robot can reach) are reported in ``failures()``;
their robots hold their starts.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from envs.config import WorldConfig
from planners.assignment import min_sum
from planners.lattice import Lattice, LatticeConfig, Workspace
from planners.tracking import track
from envs.policy import Policy, register_policy

if TYPE_CHECKING:
    from envs.world import World


@dataclass(frozen=True)
class OraclePlan:
    """One episode's plan: ``paths[i]`` ``(P_i, 2)`` m from robot i's start to goal ``assignment[i]``."""

    assignment: np.ndarray | None  # (N,) goal index per robot
    paths: tuple[np.ndarray, ...] | None
    cost: np.ndarray  # (N, M) path length (m) of every robot-goal pair, inf where unreachable
    failure: str | None

    @property
    def length(self) -> float:
        """Total path length (m) of the assignment (inf on failure)."""
        return float(sum(_length(p) for p in self.paths)) if self.paths is not None else float("inf")


def _length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def shortcut(workspace: Workspace, path: np.ndarray) -> np.ndarray:
    """``path`` ``(P, 2)`` with each waypoint joined to the furthest later waypoint it sees (never longer)."""
    out, i = [path[0]], 0
    while i < len(path) - 1:
        later = np.arange(len(path) - 1, i, -1)
        clear = workspace.segments_clear(np.repeat(path[i][None], later.size, axis=0), path[later])
        i = int(later[np.argmax(clear)]) if clear.any() else i + 1
        out.append(path[i])
    return np.asarray(out)


def plan_oracle(starts: np.ndarray, goals: np.ndarray, obstacle_centres: np.ndarray, obstacle_radii: np.ndarray,
                world: WorldConfig, clearance: float = 0.005, lattice: LatticeConfig = LatticeConfig(),
                fixed_labeling: bool = False) -> OraclePlan:
    """Shortest paths for every robot-goal pair and the minimum-total-length assignment (see the module docstring).

    ``starts`` ``(N, 2)``, ``goals`` ``(M, 2|3)`` m, ``obstacle_centres`` ``(K, 2)``, ``obstacle_radii`` ``(K,)``;
    ``clearance`` (m) is kept from obstacles and walls on top of ``R + delta``. ``fixed_labeling``: robot ``i``
    takes goal ``i`` whatever the scene (``N == M``), the assignment-free convention a team without teammate
    information can keep.
    """
    starts = np.asarray(starts, dtype=np.float64)
    goal_xy = np.asarray(goals, dtype=np.float64)[:, :2]
    n, m = len(starts), len(goal_xy)
    workspace = Workspace(obstacle_centres, obstacle_radii, world, clearance)
    rows, cols = np.repeat(np.arange(n), m), np.tile(np.arange(m), n)
    direct = workspace.segments_clear(starts[rows], goal_xy[cols]).reshape(n, m)
    cost = np.where(direct, np.linalg.norm(starts[:, None] - goal_xy[None], axis=-1), np.inf)
    paths: dict[tuple[int, int], np.ndarray] = {(i, j): np.stack([starts[i], goal_xy[j]])
                                                for i, j in zip(*np.nonzero(direct))}
    if not direct.all():
        search = Lattice(workspace, lattice).search(starts, goal_xy)
        for i, j in zip(*np.nonzero(~direct & np.isfinite(search.costs))):
            path = shortcut(workspace, search.path(int(i), int(j)))
            paths[int(i), int(j)] = path
            cost[i, j] = _length(path)
    try:
        if fixed_labeling and not np.isfinite(np.diag(cost)).all():
            raise ValueError("a robot cannot reach its own goal")
        assignment = np.arange(n) if fixed_labeling else min_sum(cost)
    except ValueError:
        unreachable = [f"goal {j}" for j in range(m) if not np.isfinite(cost[:, j]).any()]
        stuck = [f"robot {i}" for i in range(n) if not np.isfinite(cost[i]).any()]
        detail = ", ".join(stuck + unreachable) or "the reachable pairs admit no one-to-one assignment"
        return OraclePlan(None, None, cost, f"no collision-free assignment of goals ({detail} reach nothing)"
                          if stuck or unreachable else f"no collision-free assignment of goals ({detail})")
    return OraclePlan(assignment, tuple(paths[i, int(j)] for i, j in enumerate(assignment)), cost, None)


@register_policy
class OraclePolicy(Policy):
    """Hungarian assignment on path length + shortest paths at full speed, under the world's min safety layer.

    Args:
        clearance: extra distance (m) the paths keep from obstacles and walls, on top of ``R + delta``;
            a scene where it blocks every assignment is planned again with none.
        lattice: lattice settings for the paths around obstacles.
        fixed_labeling: robot i takes goal i in every scene instead of the optimal assignment (the
            ``oracle-labeled`` reference, ``planners/variants.py``).
    """

    name = "oracle"
    safety = "min"

    def __init__(self, clearance: float = 0.005, lattice: LatticeConfig = LatticeConfig(),
                 fixed_labeling: bool = False) -> None:
        super().__init__()
        self.fixed_labeling = bool(fixed_labeling)
        if not (np.isfinite(clearance) and clearance >= 0.0):
            raise ValueError(f"clearance: must be finite and >= 0, got {clearance!r}")
        self.clearance = float(clearance)
        self.lattice = lattice
        self.plans: list[OraclePlan] = []
        self._waypoints = np.zeros((0, 0, 1, 2))  # (B, N, P, 2), padded with the last waypoint
        self._count = np.zeros((0, 0), dtype=np.int64)  # (B, N) waypoints per path
        self._index = np.zeros((0, 0), dtype=np.int64)  # (B, N) waypoint each robot heads for
        self._headings = np.zeros((0, 0))  # (B, N) goal heading of each robot
        self._limits = (np.zeros((0, 0, 2)), np.zeros((0, 0)), 0.0)  # centres, inflated radii, wall limit

    def reset(self, world: "World", seeds: np.ndarray) -> None:
        super().reset(world, seeds)
        c = world.config
        b, n = world.num_envs, c.robots
        self.plans = []
        for env in range(b):
            begin = time.perf_counter()
            args = (world.positions[env], world.goals[env], world.obstacle_centres[env], world.obstacle_radii[env], c)
            plan = plan_oracle(*args, clearance=self.clearance, lattice=self.lattice, fixed_labeling=self.fixed_labeling)
            if plan.failure is not None and self.clearance > 0:
                plan = plan_oracle(*args, clearance=0.0, lattice=self.lattice, fixed_labeling=self.fixed_labeling)
            self.plans.append(plan)
            self.planning_time_s[env] = time.perf_counter() - begin
        longest = max([len(p) for plan in self.plans if plan.paths is not None for p in plan.paths] + [1])
        self._waypoints = np.repeat(world.positions[:, :, None, :], longest, axis=2).copy()
        self._count = np.ones((b, n), dtype=np.int64)
        self._headings = world.headings.copy()
        for env, plan in enumerate(self.plans):
            if plan.paths is None:
                continue
            self._headings[env] = world.goals[env, plan.assignment, 2]
            for robot, path in enumerate(plan.paths):
                self._waypoints[env, robot, :len(path)] = path
                self._waypoints[env, robot, len(path):] = path[-1]
                self._count[env, robot] = len(path)
        self._index = np.zeros((b, n), dtype=np.int64)
        workspace_margin = c.robot_radius + c.collision_margin + self.clearance
        self._limits = (world.obstacle_centres.copy(), world.obstacle_radii + workspace_margin,
                        c.bound - workspace_margin)

    def failures(self) -> list[str | None]:
        return [plan.failure for plan in self.plans]

    def _visible(self, positions: np.ndarray) -> np.ndarray:
        """Which waypoints ``(B, N, P)`` each robot sees from ``positions`` ``(B, N, 2)`` (straight segment clear)."""
        centres, inflated, wall = self._limits
        seen = (np.abs(self._waypoints).max(axis=-1) <= wall) & (np.abs(positions).max(axis=-1) <= wall)[..., None]
        if centres.shape[1] == 0:
            return seen
        segment = (self._waypoints - positions[:, :, None, :])[:, :, :, None, :]  # (B, N, P, 1, 2)
        offset = centres[:, None, None, :, :] - positions[:, :, None, None, :]  # (B, N, 1, K, 2)
        squared = np.einsum("bnpki,bnpki->bnpk", segment, segment)
        along = np.clip(np.einsum("bnpki,bnpki->bnpk", segment, offset) / np.maximum(squared, 1e-300), 0.0, 1.0)
        gap = along[..., None] * segment - offset
        distance = np.sqrt(np.einsum("bnpki,bnpki->bnpk", gap, gap))
        return seen & (distance >= inflated[:, None, None, :]).all(axis=-1)

    def act(self, world: "World") -> np.ndarray:
        c = world.config
        p = self._waypoints.shape[2]
        slots = np.arange(p)
        ahead = (slots >= self._index[..., None]) & (slots < self._count[..., None]) & self._visible(world.positions)
        furthest = p - 1 - np.argmax(ahead[..., ::-1], axis=-1)
        self._index = np.where(ahead.any(axis=-1), np.maximum(self._index, furthest), self._index)
        target = np.take_along_axis(self._waypoints, self._index[..., None, None], axis=2)[:, :, 0]
        offset = target - world.positions
        distance = np.sqrt(np.einsum("bni,bni->bn", offset, offset))
        velocity = offset * np.minimum(1.0 / c.dt, c.max_speed / np.maximum(distance, 1e-12))[..., None]
        return track(world, velocity, self._headings)
