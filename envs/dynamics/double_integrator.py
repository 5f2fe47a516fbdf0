"""Double-integrator disk robot: actions are accelerations, the velocity integrates them."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs.dynamics.base import Command, Dynamics, Turn, clip_to_bounds, rotate
from envs.dynamics.registry import register_dynamics


@register_dynamics
class DoubleIntegrator(Dynamics):
    """Actions ``(ax, ay, tau)`` in [-1, 1]: force per unit mass (scaled by max_force) and torque.

    ``v(t+1) = clip(v(t) + (F + z) / kappa dt, max_speed)`` (the speed norm is clipped), then
    ``x(t+1) = x(t) + v(t+1) dt``: the motion of a step is still a straight segment at the new velocity,
    as the swept checks assume. Heading by the shared torque law. Per step the velocity can change by
    at most ``a_max dt = max_force / kappa dt`` per component (noise aside), so the velocities reachable
    next step are the box ``v(t) +- a_max dt`` (``Command.bounds``), cut by the speed disc.

    Stopping. The braking fallback of the safety layer (``envs/safety.py``) stops a robot within one
    step, i.e. sets its velocity to 0. That is a realisable command only if ``-v(t)`` lies in the box,
    which holds for every ``|v(t)| <= max_speed`` exactly when ``a_max dt >= max_speed``; configs that
    break it are rejected (``check_config``), so the fallback's guarantee carries over unchanged. The
    defaults give ``a_max dt = 5 N / 1 kg * 0.1 s = 0.5 m/s = max_speed``.

    Inverse: the acceleration that reaches the desired velocity in one step,
    ``a = (v_desired - v) kappa / (dt max_force)`` clipped to [-1, 1] per component (deadbeat when the
    change fits in the box, a saturated step toward it otherwise); torque toward the desired heading.
    """

    name = "double_integrator"
    gymnasium_id = "UnlabeledNavDoubleIntegrator-v0"
    action_dim = 3
    action_labels = ("accel_x", "accel_y", "torque")

    @classmethod
    def check_config(cls, config) -> None:
        gain = config.max_force / config.mass * config.dt
        if gain < config.max_speed:
            raise ValueError(f"max_force: a double integrator must be able to stop from max_speed in one step "
                             f"(max_force / mass * dt = {gain:g} m/s < max_speed = {config.max_speed:g} m/s), "
                             f"which the braking fallback of the safety layer relies on")

    def velocity_gain(self) -> float:
        """Velocity change (m/s) per step of a full action, ``max_force / mass * dt``."""
        return self.config.max_force / self.config.mass * self.config.dt

    def bounds(self, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The box ``(lower, upper)`` ``(B, N, 2)`` m/s of velocities reachable next step from ``velocity``."""
        gain = self.velocity_gain()
        return velocity - gain, velocity + gain

    def command(self, heading: np.ndarray, angular_velocity: np.ndarray, actions: np.ndarray,
                noise: np.ndarray, velocity: np.ndarray) -> Command:
        velocity = np.ascontiguousarray(velocity, dtype=np.float64)
        commanded = np.empty(heading.shape + (2,))
        new_heading, omega = np.empty_like(heading), np.empty_like(heading)
        _command(heading, angular_velocity, velocity, actions, noise, *self.parameters(), commanded, new_heading,
                 omega)
        return Command(velocity=commanded, heading=new_heading, angular_velocity=omega, direction=None,
                       bounds=self.bounds(velocity))

    def inverse(self, heading: np.ndarray, angular_velocity: np.ndarray, velocity: np.ndarray,
                desired_velocity: np.ndarray, desired_heading: np.ndarray, turn: Turn | None = None,
                forward_speed: np.ndarray | None = None) -> np.ndarray:
        change = np.asarray(desired_velocity, dtype=np.float64) - np.asarray(velocity, dtype=np.float64)
        acceleration = np.clip(change / self.velocity_gain(), -1.0, 1.0)
        if turn is None:
            turn = self.turn(heading, angular_velocity, desired_velocity, desired_heading)
        return np.concatenate([acceleration, turn.torque[..., None]], axis=-1)

    def reachable(self, velocity: np.ndarray, current_velocity: np.ndarray) -> np.ndarray:
        """``velocity`` clipped into the box reachable from ``current_velocity``, then to the speed disc."""
        return clip_to_bounds(velocity, self.bounds(current_velocity), self.config.max_speed)


@njit(cache=True)
def _command(heading, angular_velocity, velocity, actions, noise, force_gain, force_noise, torque_gain, torque_noise,
             dt, max_speed, max_angular_speed, commanded, new_heading, omega):  # pragma: no cover - compiled
    for b in range(heading.shape[0]):
        for n in range(heading.shape[1]):
            vx = velocity[b, n, 0] + actions[b, n, 0] * force_gain + noise[b, n, 0] * force_noise
            vy = velocity[b, n, 1] + actions[b, n, 1] * force_gain + noise[b, n, 1] * force_noise
            speed = math.sqrt(vx * vx + vy * vy)
            scale = max_speed / speed if speed > max_speed else 1.0
            commanded[b, n, 0], commanded[b, n, 1] = vx * scale, vy * scale
            new_heading[b, n], omega[b, n] = rotate(heading[b, n], angular_velocity[b, n], actions[b, n, 2],
                                                    noise[b, n, 2], torque_gain, torque_noise, dt, max_angular_speed)
