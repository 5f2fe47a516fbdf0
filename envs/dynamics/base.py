"""The small interface every robot model implements, and the heading law they share.

A model turns normalised actions ``(B, N, action_dim)`` in ``[-1, 1]`` into the *commanded* motion of
one step: a velocity ``(B, N, 2)`` that the safety layer may still change, the new heading and angular
velocity, and, for non-holonomic models, the only direction ``(B, N, 2)`` the robot can move along
this step. The world then integrates ``x(t+1) = x(t) + v dt`` with that velocity held constant over
the step, so the motion between steps is a straight segment (what the swept collision checks assume).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import math

import numpy as np
from numba import njit, vectorize

if TYPE_CHECKING:
    from envs.config import WorldConfig


@dataclass(frozen=True)
class Command:
    """One step's commanded motion for ``B`` environments of ``N`` robots."""

    velocity: np.ndarray  # (B, N, 2) m/s, speed norm <= max_speed
    heading: np.ndarray  # (B, N) rad in [-pi, pi), heading at the end of the step
    angular_velocity: np.ndarray  # (B, N) rad/s
    direction: np.ndarray | None  # (B, N, 2) unit vectors, or None when any direction is feasible


class Dynamics:
    """Base class: subclasses set ``name``, ``action_dim``, ``action_labels`` and implement ``command``."""

    name: ClassVar[str]
    action_dim: ClassVar[int]
    action_labels: ClassVar[tuple[str, ...]]

    def __init__(self, config: "WorldConfig") -> None:
        self.config = config

    def command(self, heading: np.ndarray, angular_velocity: np.ndarray, actions: np.ndarray,
                noise: np.ndarray) -> Command:
        """Commanded motion from actions ``(B, N, A)`` in [-1, 1] and standard-normal noise ``(B, N, A)``."""
        raise NotImplementedError

    def parameters(self) -> tuple[float, ...]:
        """Scalars every kernel needs: force and torque gains, noise gains (per unit normal draw), dt,
        limits: ``(force_gain, force_noise, torque_gain, torque_noise, dt, max_speed, max_angular_speed)``."""
        c = self.config
        return (c.max_force / c.mass * c.dt, c.force_noise_std / c.mass * c.dt, c.max_torque / c.inertia * c.dt,
                c.force_noise_std / c.inertia * c.dt, c.dt, c.max_speed, c.max_angular_speed)


@vectorize(["float64(float64)"], cache=True)
def wrap_angle(angle: float) -> float:
    """Angles wrapped to [-pi, pi) (a ufunc: arrays from Python, scalars inside kernels)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True, inline="always")
def rotate(heading: float, angular_velocity: float, torque_action: float, torque_noise: float, torque_gain: float,
           torque_noise_gain: float, dt: float, max_angular_speed: float) -> tuple[float, float]:
    """Torque -> angular acceleration, integrated twice (paper): returns (heading, angular velocity).

    ``omega' = clip(omega + (tau + z) / I * dt)``, ``theta' = wrap(theta + omega' dt)`` in [-pi, pi).
    """
    omega = angular_velocity + torque_action * torque_gain + torque_noise * torque_noise_gain
    omega = min(max_angular_speed, max(-max_angular_speed, omega))
    return wrap_angle(heading + omega * dt), omega
