"""Holonomic disk robot: the paper's force -> velocity law with Gaussian noise, plus a torque for heading."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs.dynamics.base import Command, Dynamics, Turn, rotate
from envs.dynamics.registry import register_dynamics


@register_dynamics
class Holonomic(Dynamics):
    """Actions ``(Fx, Fy, tau)`` in [-1, 1] (scaled by max_force, max_torque).

    ``v(t+1) = ((F + z) / kappa) dt`` clipped to ``max_speed``; heading by the shared torque law.
    Inverse: ``F = v kappa / dt``, i.e. the action ``v kappa / (dt max_force)``: the desired velocity is
    realised in one step up to the actuator noise.
    """

    name = "holonomic"
    gymnasium_id = "UnlabeledNav-v0"
    action_dim = 3
    action_labels = ("force_x", "force_y", "torque")

    def command(self, heading: np.ndarray, angular_velocity: np.ndarray, actions: np.ndarray,
                noise: np.ndarray, velocity: np.ndarray) -> Command:
        commanded = np.empty(heading.shape + (2,))
        new_heading, omega = np.empty_like(heading), np.empty_like(heading)
        _command(heading, angular_velocity, actions, noise, *self.parameters(), commanded, new_heading, omega)
        return Command(velocity=commanded, heading=new_heading, angular_velocity=omega, direction=None)

    def inverse(self, heading: np.ndarray, angular_velocity: np.ndarray, velocity: np.ndarray,
                desired_velocity: np.ndarray, desired_heading: np.ndarray, turn: Turn | None = None,
                forward_speed: np.ndarray | None = None) -> np.ndarray:
        config = self.config
        force = np.clip(np.asarray(desired_velocity) * (config.mass / config.dt / config.max_force), -1.0, 1.0)
        if turn is None:
            turn = self.turn(heading, angular_velocity, desired_velocity, desired_heading)
        return np.concatenate([force, turn.torque[..., None]], axis=-1)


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
