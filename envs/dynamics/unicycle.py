"""Unicycle (non-holonomic) disk robot: forward force and torque, no sideways motion."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs.dynamics.base import Command, Dynamics, rotate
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
        velocity, direction = np.empty(heading.shape + (2,)), np.empty(heading.shape + (2,))
        new_heading, omega = np.empty_like(heading), np.empty_like(heading)
        _command(heading, angular_velocity, actions, noise, *self.parameters(), velocity, direction, new_heading, omega)
        return Command(velocity=velocity, heading=new_heading, angular_velocity=omega, direction=direction)


@njit(cache=True)
def _command(heading, angular_velocity, actions, noise, force_gain, force_noise, torque_gain, torque_noise, dt,
             max_speed, max_angular_speed, velocity, direction, new_heading, omega):  # pragma: no cover - compiled
    for b in range(heading.shape[0]):
        for n in range(heading.shape[1]):
            theta, omega[b, n] = rotate(heading[b, n], angular_velocity[b, n], actions[b, n, 1], noise[b, n, 1],
                                        torque_gain, torque_noise, dt, max_angular_speed)
            new_heading[b, n] = theta
            speed = min(max_speed, max(-max_speed, actions[b, n, 0] * force_gain + noise[b, n, 0] * force_noise))
            direction[b, n, 0], direction[b, n, 1] = math.cos(theta), math.sin(theta)
            velocity[b, n, 0], velocity[b, n, 1] = speed * direction[b, n, 0], speed * direction[b, n, 1]
