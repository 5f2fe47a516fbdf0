"""Holonomic disk robot: the paper's force -> velocity law with Gaussian noise, plus a torque for heading."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs.dynamics.base import Command, Dynamics, rotate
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
        velocity = np.empty(heading.shape + (2,))
        new_heading, omega = np.empty_like(heading), np.empty_like(heading)
        _command(heading, angular_velocity, actions, noise, *self.parameters(), velocity, new_heading, omega)
        return Command(velocity=velocity, heading=new_heading, angular_velocity=omega, direction=None)


@njit(cache=True)
def _command(heading, angular_velocity, actions, noise, force_gain, force_noise, torque_gain, torque_noise, dt,
             max_speed, max_angular_speed, velocity, new_heading, omega):  # pragma: no cover - compiled
    for b in range(heading.shape[0]):
        for n in range(heading.shape[1]):
            vx = actions[b, n, 0] * force_gain + noise[b, n, 0] * force_noise
            vy = actions[b, n, 1] * force_gain + noise[b, n, 1] * force_noise
            speed = math.sqrt(vx * vx + vy * vy)
            scale = max_speed / speed if speed > max_speed else 1.0
            velocity[b, n, 0], velocity[b, n, 1] = vx * scale, vy * scale
            new_heading[b, n], omega[b, n] = rotate(heading[b, n], angular_velocity[b, n], actions[b, n, 2],
                                                    noise[b, n, 2], torque_gain, torque_noise, dt, max_angular_speed)
