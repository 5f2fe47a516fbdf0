"""CAPT: concurrent assignment and planning of trajectories (Turpin et al. 2014), obstacle-free.

Goals are assigned by minimising the sum of squared distances, and every robot drives a straight
line to its goal with one shared time scaling, so all robots arrive together after
``longest distance / max_speed``. When starts and goals are each pairwise more than
2 * sqrt(2) * R apart, no two robots come closer than 2R.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import pdist

from planners.assignment import min_sum_squared, positions_xy
from planners.lattice import Workspace, WorldConfig
from planners.trajectory import PiecewiseLinearTrajectory


@dataclass(frozen=True)
class CaptConfig:
    """CAPT settings."""

    world: WorldConfig = WorldConfig()
    """World constants; only the robot radius R matters for the separation condition."""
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
