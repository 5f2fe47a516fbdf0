"""Unicycle (non-holonomic) disk robot: forward force and torque, no sideways motion."""

from __future__ import annotations

import numpy as np

from envs.dynamics.base import Command, Dynamics
from envs.dynamics.registry import register_dynamics


@register_dynamics
class Unicycle(Dynamics):
    """Actions ``(F_forward, tau)`` in [-1, 1].

    The heading is integrated twice from the torque first; the robot then moves along its new heading
    ``h`` with signed speed ``s = clip((F + z) / kappa dt, -max_speed, max_speed)`` (reverse allowed),
    so the feasible velocities of the step are the segment ``{s h : |s| <= max_speed}``.
    """

    name = "unicycle"
    action_dim = 2
    action_labels = ("force_forward", "torque")

    def command(self, heading: np.ndarray, angular_velocity: np.ndarray, actions: np.ndarray,
                noise: np.ndarray) -> Command:
        c = self.config
        new_heading, omega = self.rotate(heading, angular_velocity, actions[..., 1], noise[..., 1])
        speed = np.clip(self.force_to_velocity(actions[..., 0], noise[..., 0]), -c.max_speed, c.max_speed)
        direction = np.stack([np.cos(new_heading), np.sin(new_heading)], axis=-1)
        return Command(velocity=speed[..., None] * direction, heading=new_heading, angular_velocity=omega,
                       direction=direction)
