"""Constant-speed time parameterisation of 2-D polylines and exact pairwise separation.

A robot following a :class:`PiecewiseLinearTrajectory` waits at its first waypoint until
``start_time``, then moves along the polyline at a constant speed, then parks at its last
waypoint forever. Positions are therefore piecewise linear in time, which makes the minimum
distance between two robots over all time computable in closed form.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


class PiecewiseLinearTrajectory:
    """A polyline traversed at constant speed after a start-time offset.

    Args:
        waypoints: (P, 2) polyline vertices in metres, P >= 1; consecutive duplicates are dropped.
        speed: traversal speed in m/s (> 0).
        start_time: time in seconds at which the robot leaves ``waypoints[0]``.
    """

    def __init__(self, waypoints: np.ndarray, speed: float, start_time: float = 0.0) -> None:
        points = np.asarray(waypoints, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 1:
            raise ValueError(f"waypoints must have shape (P, 2) with P >= 1, got {points.shape}")
        if not np.all(np.isfinite(points)):
            raise ValueError("waypoints must be finite")
        if not speed > 0.0:
            raise ValueError(f"speed must be positive, got {speed}")
        if not np.isfinite(start_time):
            raise ValueError(f"start_time must be finite, got {start_time}")
        moved = np.any(np.diff(points, axis=0) != 0.0, axis=1)
        self.waypoints: np.ndarray = points[np.concatenate(([True], moved))]
        self.speed: float = float(speed)
        self.start_time: float = float(start_time)
        segment_lengths = np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)
        self.length: float = float(segment_lengths.sum())
        self._local_times = np.concatenate(([0.0], np.cumsum(segment_lengths) / self.speed))

    @property
    def duration(self) -> float:
        """Time in seconds spent moving (excludes the start offset)."""
        return float(self._local_times[-1])

    @property
    def end_time(self) -> float:
        """Absolute time in seconds at which the robot reaches its last waypoint."""
        return self.start_time + self.duration

    @property
    def breakpoint_times(self) -> np.ndarray:
        """(P,) absolute times in seconds at which the robot is at each waypoint."""
        return self.start_time + self._local_times

    def delayed(self, start_time: float) -> PiecewiseLinearTrajectory:
        """The same path and speed with another start-time offset (s)."""
        return PiecewiseLinearTrajectory(self.waypoints, self.speed, start_time)

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """Position at time(s) ``t`` (s): (2,) for a scalar, (T, 2) for a (T,) array."""
        times = np.asarray(t, dtype=np.float64)
        local = np.atleast_1d(times) - self.start_time
        xy = np.stack(
            [np.interp(local, self._local_times, self.waypoints[:, axis]) for axis in (0, 1)],
            axis=-1,
        )
        return xy[0] if times.ndim == 0 else xy


@dataclass(frozen=True)
class Separation:
    """Closest approach of two trajectories: ``distance`` (m) reached at ``time`` (s)."""

    distance: float
    time: float


def min_separation(a: PiecewiseLinearTrajectory, b: PiecewiseLinearTrajectory) -> Separation:
    """Exact minimum centre distance between two trajectories over all time.

    Both positions are linear between consecutive breakpoints of either trajectory, so on each
    such piece the relative position is linear and its closest approach has a closed form.
    Before the first and after the last breakpoint both robots are stationary.
    """
    times = np.union1d(a.breakpoint_times, b.breakpoint_times)
    relative = a.position(times) - b.position(times)
    if times.size == 1:
        return Separation(float(np.linalg.norm(relative[0])), float(times[0]))
    origin, change = relative[:-1], np.diff(relative, axis=0)
    change_sq = np.einsum("ij,ij->i", change, change)
    along = -np.einsum("ij,ij->i", origin, change)
    fraction = np.clip(np.divide(along, change_sq, out=np.zeros_like(along), where=change_sq > 0.0), 0.0, 1.0)
    distances = np.linalg.norm(origin + fraction[:, None] * change, axis=1)
    piece = int(np.argmin(distances))
    closest_time = times[piece] + fraction[piece] * (times[piece + 1] - times[piece])
    return Separation(float(distances[piece]), float(closest_time))


def positions_at(trajectories: Sequence[PiecewiseLinearTrajectory], t: float | np.ndarray) -> np.ndarray:
    """Positions of all robots at time(s) ``t`` (s): (N, 2) for a scalar, (T, N, 2) for (T,)."""
    return np.stack([trajectory.position(t) for trajectory in trajectories], axis=-2)
