"""Holonomic disk robot: the paper's force -> velocity law with Gaussian noise, plus a torque for heading."""

from __future__ import annotations

import numpy as np

from envs.dynamics.base import Command, Dynamics, clip_norm
from envs.dynamics.registry import register_dynamics


@register_dynamics
class Holonomic(Dynamics):
    """Actions ``(Fx, Fy, tau)`` in [-1, 1] (scaled by max_force, max_torque).

    ``v(t+1) = ((F + z) / kappa) dt`` clipped to ``max_speed``; heading by the shared torque law.
    """

    name = "holonomic"
    action_dim = 3
    action_labels = ("force_x", "force_y", "torque")

    def command(self, heading: np.ndarray, angular_velocity: np.ndarray, actions: np.ndarray,
                noise: np.ndarray) -> Command:
        velocity = clip_norm(self.force_to_velocity(actions[..., :2], noise[..., :2]), self.config.max_speed)
        new_heading, omega = self.rotate(heading, angular_velocity, actions[..., 2], noise[..., 2])
        return Command(velocity=velocity, heading=new_heading, angular_velocity=omega, direction=None)
