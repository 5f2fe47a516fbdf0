"""Observations and task terms of the batched world, in one compiled pass over the state.

Per robot (``obs_dim = 7 + 4 N + 5 (N - 1) + 4 K``, float32):
- own pose and velocities (7): ``x, y, cos theta, sin theta, vx, vy, omega``;
- every goal in global order (4 each): ``dx, dy, cos(theta_g - theta), sin(theta_g - theta)``;
- the other robots whose surface is within the sensing radius, nearest first (``N - 1`` slots of 5):
  ``dx, dy, dvx, dvy, 1``;
- the sensed obstacles, nearest first (``K`` slots of 4): ``dx, dy, radius, 1``.
Unsensed slots are all zeros. Offsets are world-frame, other minus self, in m and m/s.

Task terms (same pass): robot-to-goal distances ``(B, N, N)``, the cosine of the heading error
``(B, N, N)``, coverage phi ``(B, N, N)``, success ``(B,)`` and the reward terms ``r_D`` and ``r_r``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

OWN_FEATURES = 7
OMEGA = 6  # column of the robot's own angular velocity (rad/s) among its own features
GOAL_FEATURES = 4
ROBOT_FEATURES = 5
OBSTACLE_FEATURES = 4


def observation_size(robots: int, obstacles: int) -> int:
    """``obs_dim`` for ``robots`` robots (and as many goals) and ``obstacles`` obstacles."""
    return OWN_FEATURES + GOAL_FEATURES * robots + ROBOT_FEATURES * (robots - 1) + OBSTACLE_FEATURES * obstacles


class TaskTerms(NamedTuple):
    """Robot/goal quantities of the current state."""

    distances: np.ndarray  # (B, N, N) m, robot i to goal j
    heading_cosines: np.ndarray  # (B, N, N) cos(theta_i - theta_goal_j)
    coverage: np.ndarray  # (B, N, N) bool, the paper's phi
    success: np.ndarray  # (B,) bool, phi^T phi = I
    distance_term: np.ndarray  # (B,) r_D = -max_j min_i distance
    heading_term: np.ndarray  # (B,) r_r = -max_j (1 - cos) of goal j's nearest robot


def observe(positions: np.ndarray, headings: np.ndarray, velocities: np.ndarray, angular_velocities: np.ndarray,
            goals: np.ndarray, obstacle_centres: np.ndarray, obstacle_radii: np.ndarray, robot_radius: float,
            sensing_radius: float, coverage_threshold: float) -> tuple[np.ndarray, TaskTerms]:
    """Observations ``(B, N, obs_dim)`` float32 and the task terms of the state (shapes in the module doc)."""
    b, n, _ = positions.shape
    k = obstacle_centres.shape[1]
    observations = np.empty((b, n, observation_size(n, k)), dtype=np.float32)
    terms = TaskTerms(np.empty((b, n, n)), np.empty((b, n, n)), np.empty((b, n, n), dtype=np.bool_),
                      np.empty(b, dtype=np.bool_), np.empty(b), np.empty(b))
    _observe(positions, headings, velocities, angular_velocities, goals, obstacle_centres, obstacle_radii,
             float(robot_radius), float(sensing_radius), float(coverage_threshold), observations, *terms)
    return observations, terms


@njit(cache=True)
def _nearest_first(distances: np.ndarray, limit: float, order: np.ndarray) -> int:
    """Indices of ``distances <= limit`` sorted ascending (stable) into ``order``; returns their count."""
    count = 0
    for m in range(distances.shape[0]):
        if distances[m] <= limit:
            slot = count
            while slot > 0 and distances[order[slot - 1]] > distances[m]:
                order[slot] = order[slot - 1]
                slot -= 1
            order[slot] = m
            count += 1
    return count


@njit(cache=True, fastmath=True)
def _observe(positions, headings, velocities, angular_velocities, goals, obstacle_centres, obstacle_radii,
             robot_radius, sensing_radius, coverage_threshold, out, distances, heading_cosines, coverage, success,
             distance_term, heading_term):  # pragma: no cover - compiled
    b_count, n, _ = positions.shape
    k = obstacle_centres.shape[1]
    surface = np.empty(max(n, k))
    order = np.empty(max(n, k), dtype=np.int64)
    cos_goal, sin_goal = np.empty(n), np.empty(n)
    robot_start = OWN_FEATURES + GOAL_FEATURES * n
    obstacle_start = robot_start + ROBOT_FEATURES * (n - 1)
    for b in range(b_count):
        for j in range(n):
            cos_goal[j], sin_goal[j] = math.cos(goals[b, j, 2]), math.sin(goals[b, j, 2])
        for i in range(n):
            x, y = positions[b, i, 0], positions[b, i, 1]
            vx, vy = velocities[b, i, 0], velocities[b, i, 1]
            cos_i, sin_i = math.cos(headings[b, i]), math.sin(headings[b, i])
            row = out[b, i]
            row[:] = 0.0
            row[0], row[1], row[2], row[3] = x, y, cos_i, sin_i
            row[4], row[5], row[6] = vx, vy, angular_velocities[b, i]
            for j in range(n):
                dx, dy = goals[b, j, 0] - x, goals[b, j, 1] - y
                cos_g, sin_g = cos_goal[j], sin_goal[j]
                cos_rel = cos_g * cos_i + sin_g * sin_i
                column = OWN_FEATURES + GOAL_FEATURES * j
                row[column], row[column + 1] = dx, dy
                row[column + 2], row[column + 3] = cos_rel, sin_g * cos_i - cos_g * sin_i
                distance = math.sqrt(dx * dx + dy * dy)
                distances[b, i, j] = distance
                heading_cosines[b, i, j] = cos_rel
                coverage[b, i, j] = distance + 1.0 - cos_rel <= coverage_threshold
            # other robots, indexed 0..n-2 skipping i
            for m in range(n - 1):
                j = m if m < i else m + 1
                dx, dy = positions[b, j, 0] - x, positions[b, j, 1] - y
                surface[m] = math.sqrt(dx * dx + dy * dy) - robot_radius
            count = _nearest_first(surface[:n - 1], sensing_radius, order)
            for slot in range(count):
                m = order[slot]
                j = m if m < i else m + 1
                column = robot_start + ROBOT_FEATURES * slot
                row[column] = positions[b, j, 0] - x
                row[column + 1] = positions[b, j, 1] - y
                row[column + 2] = velocities[b, j, 0] - vx
                row[column + 3] = velocities[b, j, 1] - vy
                row[column + 4] = 1.0
            for o in range(k):
                dx, dy = obstacle_centres[b, o, 0] - x, obstacle_centres[b, o, 1] - y
                surface[o] = math.sqrt(dx * dx + dy * dy) - obstacle_radii[b, o]
            count = _nearest_first(surface[:k], sensing_radius, order)
            for slot in range(count):
                o = order[slot]
                column = obstacle_start + OBSTACLE_FEATURES * slot
                row[column] = obstacle_centres[b, o, 0] - x
                row[column + 1] = obstacle_centres[b, o, 1] - y
                row[column + 2] = obstacle_radii[b, o]
                row[column + 3] = 1.0
        ok = True
        worst_distance, worst_heading = 0.0, 0.0
        for j in range(n):
            covered, nearest = 0, 0
            for i in range(n):
                covered += coverage[b, i, j]
                if distances[b, i, j] < distances[b, nearest, j]:
                    nearest = i
            ok = ok and covered == 1
            worst_distance = max(worst_distance, distances[b, nearest, j])
            worst_heading = max(worst_heading, 1.0 - heading_cosines[b, nearest, j])
        for i in range(n):
            covering = 0
            for j in range(n):
                covering += coverage[b, i, j]
            ok = ok and covering <= 1
        success[b] = ok
        distance_term[b] = -worst_distance
        heading_term[b] = -worst_heading
