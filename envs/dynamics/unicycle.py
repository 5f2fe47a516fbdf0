"""Unicycle (non-holonomic) disk robot: forward force and torque, no sideways motion."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs.dynamics.base import ARRIVE_DISTANCE, Command, Dynamics, Turn, rotate
from envs.dynamics.registry import register_dynamics


@register_dynamics
class Unicycle(Dynamics):
    """Actions ``(F_forward, tau)`` in [-1, 1].

    The heading is integrated twice from the torque first; the robot then moves along its new heading
    ``h`` with signed speed ``s = clip((F + z) / kappa dt, -max_speed, max_speed)`` (reverse allowed),
    so the feasible velocities of the step are the segment ``{s h : |s| <= max_speed}``.

    Inverse: the world turns first, then moves along the *new* heading. The law turns toward the
    desired velocity's direction (toward ``desired_heading`` when the desired motion in one step is
    below ``ARRIVE_DISTANCE``, i.e. at the goal), predicts the new heading from that torque, and
    commands the forward speed ``s = v . h'`` (the desired velocity projected onto the predicted
    heading; negative = reverse), or a speed the caller chose on that line (``forward_speed``, e.g.
    ORCA restricted to the segment ``{s h'}``).
    """

    name = "unicycle"
    gymnasium_id = "UnlabeledNavUnicycle-v0"
    action_dim = 2
    action_labels = ("force_forward", "torque")
    omnidirectional = False

    def command(self, heading: np.ndarray, angular_velocity: np.ndarray, actions: np.ndarray,
                noise: np.ndarray, velocity: np.ndarray) -> Command:
        commanded, direction = np.empty(heading.shape + (2,)), np.empty(heading.shape + (2,))
        new_heading, omega = np.empty_like(heading), np.empty_like(heading)
        _command(heading, angular_velocity, actions, noise, *self.parameters(), commanded, direction, new_heading,
                 omega)
        return Command(velocity=commanded, heading=new_heading, angular_velocity=omega, direction=direction)

    def turn(self, heading: np.ndarray, angular_velocity: np.ndarray, desired_velocity: np.ndarray,
             desired_heading: np.ndarray, arrived: np.ndarray | None = None) -> Turn:
        """Torque toward the direction of ``desired_velocity`` unless ``|desired_velocity| dt <
        ARRIVE_DISTANCE`` (or, when given, where ``arrived`` ``(B, N)`` is True), then toward
        ``desired_heading``; the direction is the predicted new unit heading ``(B, N, 2)``."""
        config = self.config
        desired_velocity = np.asarray(desired_velocity, dtype=np.float64)
        speed = np.sqrt(desired_velocity[..., 0] ** 2 + desired_velocity[..., 1] ** 2)
        moving = speed * config.dt >= ARRIVE_DISTANCE if arrived is None else ~np.asarray(arrived, dtype=bool)
        target = np.where(moving, np.arctan2(desired_velocity[..., 1], desired_velocity[..., 0]), desired_heading)
        torque = self.heading_torque(heading, angular_velocity, target)
        new_heading = self.predict_heading(heading, angular_velocity, torque)
        return Turn(torque, np.stack([np.cos(new_heading), np.sin(new_heading)], axis=-1))

    def inverse(self, heading: np.ndarray, angular_velocity: np.ndarray, velocity: np.ndarray,
                desired_velocity: np.ndarray, desired_heading: np.ndarray, turn: Turn | None = None,
                forward_speed: np.ndarray | None = None) -> np.ndarray:
        config = self.config
        if turn is None:
            turn = self.turn(heading, angular_velocity, desired_velocity, desired_heading)
        if forward_speed is None:
            forward_speed = np.einsum("...i,...i->...", np.asarray(desired_velocity, dtype=np.float64), turn.direction)
        forward_speed = np.clip(forward_speed, -config.max_speed, config.max_speed)
        force = np.clip(forward_speed * (config.mass / config.dt / config.max_force), -1.0, 1.0)
        return np.stack([force, turn.torque], axis=-1)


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
