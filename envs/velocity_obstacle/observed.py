"""The velocity obstacles a robot can build from its own observation (``envs/observation.py``).

Every robot observes its position and velocity, the teammates and obstacles within its sensing radius
(offsets, relative velocities, radii) and, from its position, the walls. That is everything the world's
slot rules (``world.disk_and_wall_obstacles``) read for the robot's own row, so the same VOs follow from
the observation alone: decentralized, as a policy must be. They agree with the world's up to the float32
rounding of the observation. Slots: the ``N - 1`` teammate slots nearest first (not in index order), then
the ``K`` obstacle slots nearest first; unsensed slots are invalid.
"""

from __future__ import annotations

import numpy as np

from envs.collision import CONTACT_TOLERANCE
from envs.observation import GOAL_FEATURES, OBSTACLE_FEATURES, OWN_FEATURES, ROBOT_FEATURES, observation_size
from envs.velocity_obstacle.batch import VelocityObstacles

WALL_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])  # the world's wall slot order


def observed_velocity_obstacles(observations: np.ndarray, robots: int, obstacles: int, robot_radius: float,
                                margin: float, bound: float, sensing_radius: float, time_horizon: float,
                                inflation: float = CONTACT_TOLERANCE) -> VelocityObstacles:
    """VOs of every robot ``(B * N rows, b-major)`` from observations ``(B, N, obs_dim)`` of ``robots``
    robots and ``obstacles`` obstacles; the radii, margins and horizon as in ``disk_and_wall_obstacles``
    (m, s). ``ValueError`` if ``obs_dim`` does not match ``robots`` and ``obstacles``."""
    obs = np.asarray(observations, dtype=np.float64)
    expected = observation_size(robots, obstacles)
    if obs.ndim != 3 or obs.shape[1:] != (robots, expected):
        raise ValueError(f"observations: expected shape (B, {robots}, {expected}), got {obs.shape}")
    rows = obs.shape[0] * robots
    obs = obs.reshape(rows, expected)
    own_velocity = obs[:, 4:6]
    start = OWN_FEATURES + GOAL_FEATURES * robots
    teammates = obs[:, start:start + ROBOT_FEATURES * (robots - 1)].reshape(rows, robots - 1, ROBOT_FEATURES)
    start += ROBOT_FEATURES * (robots - 1)
    sensed = obs[:, start:start + OBSTACLE_FEATURES * obstacles].reshape(rows, obstacles, OBSTACLE_FEATURES)
    rel_pos = np.concatenate([teammates[..., :2], sensed[..., :2]], axis=1)
    apex = np.concatenate([own_velocity[:, None, :] + teammates[..., 2:4], np.zeros((rows, obstacles, 2))], axis=1)
    radius = np.concatenate([np.full((rows, robots - 1), 2.0 * robot_radius), robot_radius + sensed[..., 2]],
                            axis=1) + margin + inflation
    valid = np.concatenate([teammates[..., 4] > 0.5, sensed[..., 3] > 0.5], axis=1)
    toward = obs[:, None, :2] @ WALL_NORMALS.T  # (rows, 1, 4): each wall's coordinate of the robot
    toward = toward[:, 0, :]
    wall_gap = np.maximum(bound - robot_radius - margin - inflation - toward, 0.0)
    wall_valid = bound - toward <= sensing_radius
    wall_normal = np.broadcast_to(WALL_NORMALS, (rows, 4, 2))
    return VelocityObstacles(apex, rel_pos, radius, valid, wall_normal, wall_gap, wall_valid, float(time_horizon))
