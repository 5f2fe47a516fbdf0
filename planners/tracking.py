"""The one tracking law of the classical planners: desired velocity and heading -> world actions.

Every classical planner (RVO/ORCA, GAP, CAPT) decides a desired velocity ``(B, N, 2)`` m/s and a
desired heading ``(B, N)`` rad and turns them into normalised actions with :func:`track`. The law is
the inverse of the world's own robot model, ``world.dynamics.inverse`` (``envs/dynamics``): each model
owns it (holonomic: the force that realises the velocity in one step; unicycle: turn toward the
motion, then the forward speed along the predicted heading; double integrator: the acceleration that
reaches the velocity in one step), so nothing here depends on which model the world runs.

:class:`TrajectoryTracker` follows time-parameterised piecewise-linear trajectories (GAP, CAPT)
with these laws; see its docstring for the clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from envs.dynamics import ARRIVE_DISTANCE, Turn, clip_speed

if TYPE_CHECKING:
    from envs.world import World
    from planners.trajectory import PiecewiseLinearTrajectory

__all__ = ["ARRIVE_DISTANCE", "TrackerConfig", "TrajectoryTracker", "clip_speed", "track"]


def track(world: "World", desired_velocity: np.ndarray, desired_heading: np.ndarray,
          forward_speed: np.ndarray | None = None) -> np.ndarray:
    """World actions ``(B, N, action_dim)`` for desired velocities ``(B, N, 2)`` and headings ``(B, N)``.

    The law is ``world.dynamics.inverse``; ``forward_speed`` ``(B, N)`` m/s is only used by models
    restricted to a line of motion (the speed along it).
    """
    return world.dynamics.inverse(world.headings, world.angular_velocities, world.velocities, desired_velocity,
                                  desired_heading, forward_speed=forward_speed)


# --------------------------------------------------------------------------------------------------
# Time-parameterised trajectories.


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of :class:`TrajectoryTracker`."""

    align_tolerance: float = 0.05
    """rad: a line-constrained robot (unicycle) only moves along a segment when its predicted heading is within
    this of the motion."""
    time_epsilon: float = 1e-9
    """s: breakpoints closer than this to the clock count as reached."""


class TrajectoryTracker:
    """Follows per-robot :class:`~planners.trajectory.PiecewiseLinearTrajectory` in ``B`` worlds.

    Each world has a *plan clock* ``tau`` (s). Every step it advances by ``dt``, but never past the
    next kink (a time at which the planned velocity of any robot of that world changes: a corner,
    a start, an arrival; collinear waypoints are not kinks): all robots of a world then move
    linearly in ``tau`` during the step, exactly as the plan does, so the world's straight-line
    step reproduces the planned relative motion of every pair (no corner cutting) and the plan's
    separation and obstacle clearance carry over, up to one step of actuator noise. A partial
    advance costs at most one extra step per kink. The desired velocity is deadbeat position
    feedback ``(p_plan(tau') - p) / dt`` (feed-forward of the plan plus correction of the last
    step's noise), clipped to ``max_speed``; plan speeds should leave room for the correction.

    Models restricted to their heading line (``Dynamics.omnidirectional`` False: unicycles) rotate,
    then move: while any robot of a world that moves during the next interval is
    not aligned with its motion (``align_tolerance``), that world's clock pauses, every robot holds
    its planned position and turns toward its next motion (waiting robots pre-rotate, finished
    robots align to their goal heading). Pausing all robots of a world together preserves the plan
    in ``tau``, so the separation guarantee is unchanged; only time to goal grows.

    Worlds without a plan (``None``) hold their robots where they were at construction.
    """

    def __init__(self, world: "World", plans: Sequence[Sequence["PiecewiseLinearTrajectory"] | None],
                 final_headings: np.ndarray, config: TrackerConfig = TrackerConfig()) -> None:
        worlds, robots = world.num_envs, world.config.robots
        if len(plans) != worlds:
            raise ValueError(f"plans: expected {worlds}, got {len(plans)}")
        self.config = config
        self.world_config = world.config
        self.final_headings = np.asarray(final_headings, dtype=np.float64).reshape(worlds, robots)
        self.has_plan = np.array([plan is not None for plan in plans])
        points = max([len(t.waypoints) for plan in plans if plan is not None for t in plan] + [1])
        self.times = np.zeros((worlds, robots, points))
        self.points = np.repeat(world.positions[:, :, None, :], points, axis=2).copy()
        for b, plan in enumerate(plans):
            if plan is None:
                continue
            if len(plan) != robots:
                raise ValueError(f"plan {b}: expected {robots} trajectories, got {len(plan)}")
            for n, trajectory in enumerate(plan):
                count = len(trajectory.waypoints)
                self.times[b, n, :count] = trajectory.breakpoint_times
                self.times[b, n, count:] = trajectory.breakpoint_times[-1]
                self.points[b, n, :count] = trajectory.waypoints
                self.points[b, n, count:] = trajectory.waypoints[-1]
        self.end_time = self.times[..., -1].max(axis=1)  # (B,)
        # Kinks: breakpoints where a robot's planned velocity changes (collinear waypoints passed at
        # constant speed are not kinks: the motion stays linear across them).
        span = np.diff(self.times, axis=2)
        segment_velocity = np.diff(self.points, axis=2) / np.where(span > 0, span, np.inf)[..., None]
        still = np.zeros((worlds, robots, 1, 2))
        velocity = np.concatenate([still, segment_velocity, still], axis=2)  # before waypoint k: index k
        change = np.sqrt(((velocity[:, :, 1:] - velocity[:, :, :-1]) ** 2).sum(axis=-1))
        kinks = np.where(change > 1e-9, self.times, np.inf)
        self.breakpoints = np.sort(kinks.reshape(worlds, -1), axis=1)
        self.clock = np.zeros(worlds)

    def positions_at(self, clock: np.ndarray) -> np.ndarray:
        """Planned positions ``(B, N, 2)`` at plan times ``clock`` ``(B,)``."""
        t = clock[:, None, None]
        after = (self.times <= t).sum(axis=2)  # first index with time > t
        upper = np.minimum(after, self.times.shape[2] - 1)[..., None]
        lower = np.maximum(after - 1, 0)[..., None]
        t0 = np.take_along_axis(self.times, lower, axis=2)[..., 0]
        t1 = np.take_along_axis(self.times, upper, axis=2)[..., 0]
        p0 = np.take_along_axis(self.points, lower[..., None], axis=2)[..., 0, :]
        p1 = np.take_along_axis(self.points, upper[..., None], axis=2)[..., 0, :]
        span = t1 - t0
        fraction = np.clip(np.where(span > 0, (clock[:, None] - t0) / np.where(span > 0, span, 1.0), 1.0), 0.0, 1.0)
        return p0 + fraction[..., None] * (p1 - p0)

    def _next_clock(self) -> np.ndarray:
        dt, eps = self.world_config.dt, self.config.time_epsilon
        ahead = np.where(self.breakpoints > self.clock[:, None] + eps, self.breakpoints, np.inf).min(axis=1)
        return np.minimum(self.clock + dt, ahead)

    def _motion_direction(self, now: np.ndarray, later: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit direction ``(B, N, 2)`` of each robot's planned motion between plan times, and whether it moves."""
        step = self.positions_at(later) - self.positions_at(now)
        length = np.sqrt(step[..., 0] ** 2 + step[..., 1] ** 2)
        return step / np.maximum(length, 1e-300)[..., None], length > 1e-9

    def _upcoming_heading(self, fallback: np.ndarray) -> np.ndarray:
        """Heading ``(B, N)`` of each robot's next planned motion after the clock (goal heading when done)."""
        t = self.clock[:, None, None] + self.config.time_epsilon
        passed = (self.times <= t).sum(axis=2)  # breakpoints reached; all of them: the robot has arrived
        index = np.minimum(passed, self.times.shape[2] - 1)[..., None]
        lower = np.maximum(index - 1, 0)
        step = (np.take_along_axis(self.points, index[..., None], axis=2)
                - np.take_along_axis(self.points, lower[..., None], axis=2))[..., 0, :]
        moving = (np.sqrt(step[..., 0] ** 2 + step[..., 1] ** 2) > 1e-9) & (passed < self.times.shape[2])
        return np.where(moving, np.arctan2(step[..., 1], step[..., 0]), fallback)

    def act(self, world: "World") -> np.ndarray:
        """Actions ``(B, N, action_dim)`` for this step; advances the plan clocks."""
        c = self.world_config
        dynamics = world.dynamics
        later = np.where(self.has_plan, self._next_clock(), self.clock)
        if dynamics.omnidirectional:
            target = self.positions_at(later)
            velocity = clip_speed((target - world.positions) / c.dt, c.max_speed)
            self.clock = later
            return dynamics.inverse(world.headings, world.angular_velocities, world.velocities, velocity,
                                    self.final_headings)
        direction, moving = self._motion_direction(self.clock, later)
        # Moving robots steer along their planned motion, biased (by at most half the alignment
        # tolerance) toward the planned position to remove lateral error; the others turn toward
        # their next motion (waiting robots) or their goal heading (finished robots).
        correction = self.positions_at(later) - world.positions
        along = np.einsum("bni,bni->bn", correction, direction)
        lateral = direction[..., 0] * correction[..., 1] - direction[..., 1] * correction[..., 0]
        bias = np.clip(np.arctan2(lateral, np.maximum(along, c.max_speed * c.dt)),
                       -0.5 * self.config.align_tolerance, 0.5 * self.config.align_tolerance)
        steer = np.where(moving, np.arctan2(direction[..., 1], direction[..., 0]) + bias,
                         self._upcoming_heading(self.final_headings))
        steer = np.where(self.has_plan[:, None], steer, world.headings)
        torque = dynamics.heading_torque(world.headings, world.angular_velocities, steer)
        new_heading = dynamics.predict_heading(world.headings, world.angular_velocities, torque)
        heading_vector = np.stack([np.cos(new_heading), np.sin(new_heading)], axis=-1)
        misaligned = moving & (np.einsum("bni,bni->bn", heading_vector, direction)
                               < math.cos(self.config.align_tolerance))
        paused = misaligned.any(axis=1)
        later = np.where(paused, self.clock, later)
        target = self.positions_at(later)
        velocity = clip_speed((target - world.positions) / c.dt, c.max_speed)
        speed = np.einsum("bni,bni->bn", velocity, heading_vector)
        self.clock = later
        return dynamics.inverse(world.headings, world.angular_velocities, world.velocities, velocity,
                                self.final_headings, turn=Turn(torque, heading_vector), forward_speed=speed)
