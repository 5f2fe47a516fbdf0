"""Swept (continuous) collision geometry for disks moving on straight segments during one step.

Between two steps every robot moves on the straight segment ``x(t) -> x(t) + v dt`` (see
``envs/dynamics/base.py``), so the relative motion of any pair is linear in time and its minimum
distance over the step has a closed form. These checks are exact for that motion, not sampled.
Shapes: ``B`` environments, ``N`` robots, ``K`` obstacles.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


def min_distance_along(start: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """Minimum of ``|start + s * displacement|`` over ``s in [0, 1]``; inputs ``(..., 2)``, output ``(...)``."""
    dd = np.einsum("...i,...i->...", displacement, displacement)
    s = np.clip(-np.einsum("...i,...i->...", start, displacement) / np.maximum(dd, 1e-300), 0.0, 1.0)
    closest = start + s[..., None] * displacement
    return np.sqrt(np.einsum("...i,...i->...", closest, closest))


def robot_pair_distance(positions: np.ndarray, displacements: np.ndarray) -> np.ndarray:
    """Minimum centre distance of every robot pair over the step, ``(B, N, N)`` (diagonal = inf)."""
    rel = positions[:, None, :, :] - positions[:, :, None, :]
    rel_disp = displacements[:, None, :, :] - displacements[:, :, None, :]
    distance = min_distance_along(rel, rel_disp)
    n = positions.shape[1]
    distance[:, np.arange(n), np.arange(n)] = np.inf
    return distance


def robot_obstacle_distance(positions: np.ndarray, displacements: np.ndarray,
                            obstacle_centres: np.ndarray) -> np.ndarray:
    """Minimum centre distance between every robot and every static obstacle over the step, ``(B, N, K)``."""
    rel = positions[:, :, None, :] - obstacle_centres[:, None, :, :]
    return min_distance_along(rel, np.broadcast_to(displacements[:, :, None, :], rel.shape))


def wall_clearance(positions: np.ndarray, displacements: np.ndarray, bound: float) -> np.ndarray:
    """Smallest distance from a robot centre to the boundary of ``[-bound, bound]^2`` over the step, ``(B, N)``.

    The distance to each wall is linear along the segment, so its minimum is at an end point.
    """
    end = positions + displacements
    return np.minimum(bound - np.abs(positions).max(axis=-1), bound - np.abs(end).max(axis=-1))


class Contacts(NamedTuple):
    """Which pairs come closer than the collision distance during the step."""

    robot_robot: np.ndarray  # (B, N, N) bool, symmetric, diagonal False
    robot_obstacle: np.ndarray  # (B, N, K) bool
    robot_wall: np.ndarray  # (B, N) bool

    def per_robot(self) -> np.ndarray:
        """(B, N) bool: robot involved in any contact."""
        return self.robot_robot.any(axis=2) | self.robot_obstacle.any(axis=2) | self.robot_wall

    def count(self) -> np.ndarray:
        """(B,) int: number of pairs in contact (each robot pair once, walls once per robot)."""
        return (self.robot_robot.sum(axis=(1, 2)) // 2 + self.robot_obstacle.sum(axis=(1, 2))
                + self.robot_wall.sum(axis=1))


def swept_contacts(positions: np.ndarray, displacements: np.ndarray, obstacle_centres: np.ndarray,
                   obstacle_radii: np.ndarray, robot_radius: float, margin: float, bound: float) -> Contacts:
    """Pairs whose surface gap drops below ``margin`` at any instant of the straight-line step.

    ``positions``, ``displacements`` ``(B, N, 2)`` m; ``obstacle_centres`` ``(B, K, 2)``; ``obstacle_radii``
    ``(B, K)``. Robot pairs collide below ``2R + margin``, robot/obstacle below ``R + r + margin``,
    robot/wall when the centre comes within ``R + margin`` of the boundary.
    """
    robot_robot = robot_pair_distance(positions, displacements) < 2.0 * robot_radius + margin
    robot_obstacle = (robot_obstacle_distance(positions, displacements, obstacle_centres)
                      < robot_radius + margin + obstacle_radii[:, None, :])
    robot_wall = wall_clearance(positions, displacements, bound) < robot_radius + margin
    return Contacts(robot_robot, robot_obstacle, robot_wall)
