"""CAPT: concurrent assignment and planning of trajectories (Turpin et al. 2014), obstacle-free.

Goals are assigned by minimising the sum of squared distances, and every robot drives a straight
line to its goal with one shared time scaling, so all robots arrive together after
``longest distance / max_speed``. When starts and goals are each pairwise more than
2 * sqrt(2) * R apart, no two robots come closer than 2R.

:class:`CaptPolicy` (method "capt") executes these plans in the world; with obstacles it reports
CAPT as not applicable.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.distance import pdist

from envs.config import WorldConfig
from envs.policy import Policy, register_policy
from planners.assignment import min_sum_squared, positions_xy
from planners.lattice import Workspace
from planners.tracking import TrackerConfig, TrajectoryTracker
from planners.trajectory import PiecewiseLinearTrajectory

if TYPE_CHECKING:
    from envs.world import World


@dataclass(frozen=True)
class CaptConfig:
    """CAPT settings."""

    world: WorldConfig = field(default_factory=WorldConfig)
    """World constants (``envs.config.WorldConfig``); only the robot radius R matters for the separation condition."""
    max_speed: float = 0.5
    """Speed (m/s) of the robot with the longest distance; the others move proportionally slower."""


@dataclass(frozen=True, eq=False)
class CaptPlan:
    """Outcome of :func:`plan_capt`; ``failure`` says why CAPT is not applicable (then the rest is None)."""

    trajectories: tuple[PiecewiseLinearTrajectory, ...] | None
    """Per-robot synchronized straight-line trajectories, indexed like the starts."""
    assignment: np.ndarray | None
    """(N,) goal index per robot."""
    duration: float | None
    """Common arrival time (s)."""
    guaranteed_collision_free: bool
    """True when :func:`separation_ok` holds, i.e. CAPT's 2R guarantee applies."""
    failure: str | None
    """Why CAPT is not applicable, or None."""


def separation_ok(starts: np.ndarray, goals: np.ndarray, robot_radius: float) -> bool:
    """True when starts (N, 2) and goals (M, 2|3) are each pairwise > 2 * sqrt(2) * R apart (m)."""
    threshold = 2.0 * np.sqrt(2.0) * robot_radius
    return all(np.all(pdist(positions_xy(points)) > threshold) for points in (starts, goals))


def synchronized_trajectories(starts: np.ndarray, targets: np.ndarray, max_speed: float) -> tuple[PiecewiseLinearTrajectory, ...]:
    """Straight lines starts (N, 2) -> targets (N, 2) that all end together at the fastest pace (m/s)."""
    distances = np.linalg.norm(targets - starts, axis=1)
    duration = distances.max() / max_speed
    speeds = np.divide(distances, duration, out=np.full_like(distances, max_speed), where=distances > 0.0)
    return tuple(
        PiecewiseLinearTrajectory(np.stack([start, target]), speed) for start, target, speed in zip(starts, targets, speeds)
    )


def plan_capt(
    starts: np.ndarray,
    goals: np.ndarray,
    obstacle_centres: np.ndarray,
    obstacle_radii: np.ndarray,
    config: CaptConfig = CaptConfig(),
) -> CaptPlan:
    """CAPT plan for starts (N, 2) to goals (M, 2|3), N <= M, in an obstacle-free workspace.

    With any obstacle (K > 0 in obstacle_centres (K, 2) / obstacle_radii (K,)) CAPT does not apply
    and a plan with ``failure`` set is returned. Without the separation condition the plan is
    still returned, with ``guaranteed_collision_free`` False.
    """
    start_xy, goal_xy = positions_xy(starts), positions_xy(goals)
    n_obstacles = len(Workspace(obstacle_centres, obstacle_radii, config.world).obstacle_radii)
    if n_obstacles > 0:
        return CaptPlan(None, None, None, False, f"CAPT is not applicable: the workspace has {n_obstacles} obstacles")
    assignment = min_sum_squared(start_xy, goal_xy)
    trajectories = synchronized_trajectories(start_xy, goal_xy[assignment], config.max_speed)
    return CaptPlan(
        trajectories=trajectories,
        assignment=assignment,
        duration=max(trajectory.duration for trajectory in trajectories),
        guaranteed_collision_free=separation_ok(start_xy, goal_xy, config.world.robot_radius),
        failure=None,
    )


# --------------------------------------------------------------------------------------------------
# The CAPT policy (method "capt").


@register_policy
class CaptPolicy(Policy):
    """CAPT as a policy: plan once per episode, track the synchronized straight lines (``safety = "none"``).

    Obstacle-free episodes get :func:`plan_capt` at ``speed_fraction`` of the world's max speed
    (room for the tracker's position feedback) and are followed by
    :class:`planners.tracking.TrajectoryTracker` (unicycles rotate first, then move). Episodes with
    obstacles are not CAPT's problem: ``failures()`` reports "not applicable" and those robots
    hold their starts. CAPT only promises ``2R`` between centres (when starts and goals are each
    more than ``2 sqrt(2) R`` apart), not the world's ``2R + delta``, so contacts within the
    collision margin are possible and are counted by the world.
    """

    name = "capt"

    @classmethod
    def not_applicable(cls, config: WorldConfig) -> str | None:
        """CAPT plans obstacle-free scenes only."""
        if config.obstacles:
            return f"CAPT is not applicable: the workspace has {config.obstacles} obstacles"
        return None
    safety = "none"

    def __init__(self, speed_fraction: float = 0.9, tracker: TrackerConfig = TrackerConfig()) -> None:
        super().__init__()
        if not 0.0 < speed_fraction <= 1.0:
            raise ValueError(f"speed_fraction: must be in (0, 1], got {speed_fraction!r}")
        self.speed_fraction = speed_fraction
        self.tracker_config = tracker
        self.plans: list[CaptPlan] = []
        self._tracker: TrajectoryTracker | None = None

    def reset(self, world: "World", seeds: np.ndarray) -> None:
        super().reset(world, seeds)
        config = CaptConfig(world=world.config, max_speed=self.speed_fraction * world.config.max_speed)
        self.plans = []
        final_headings = world.headings.copy()
        for env in range(world.num_envs):
            begin = time.perf_counter()
            snapshot = world.snapshot(env)
            plan = plan_capt(snapshot["positions"], snapshot["goals"], snapshot["obstacle_centres"],
                             snapshot["obstacle_radii"], config)
            self.planning_time_s[env] = time.perf_counter() - begin
            self.plans.append(plan)
            if plan.failure is None:
                final_headings[env] = snapshot["goals"][plan.assignment, 2]
        self._tracker = TrajectoryTracker(world, [plan.trajectories for plan in self.plans], final_headings,
                                          self.tracker_config)

    def failures(self) -> list[str | None]:
        return [plan.failure for plan in self.plans]

    def act(self, world: "World") -> np.ndarray:
        if self._tracker is None:
            raise RuntimeError("CaptPolicy.act called before reset()")
        return self._tracker.act(world)
