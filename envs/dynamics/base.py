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

import numpy as np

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

    def rotate(self, heading: np.ndarray, angular_velocity: np.ndarray, torque_action: np.ndarray,
               torque_noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torque -> angular acceleration, integrated twice (paper): returns (heading, angular_velocity).

        ``omega' = clip(omega + (tau + z) / I * dt)``, ``theta' = wrap(theta + omega' dt)``.
        """
        c = self.config
        torque = torque_action * c.max_torque + torque_noise * c.force_noise_std
        omega = np.clip(angular_velocity + torque / c.inertia * c.dt, -c.max_angular_speed, c.max_angular_speed)
        return wrap_angle(heading + omega * c.dt), omega

    def force_to_velocity(self, force_action: np.ndarray, force_noise: np.ndarray) -> np.ndarray:
        """The paper's literal law ``v = (F + z) / kappa * dt`` (any trailing shape), in m/s."""
        c = self.config
        return (force_action * c.max_force + force_noise * c.force_noise_std) / c.mass * c.dt


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def clip_norm(vectors: np.ndarray, max_norm: float) -> np.ndarray:
    """Scale vectors ``(..., 2)`` whose norm exceeds ``max_norm`` back onto it."""
    norm = np.sqrt(np.einsum("...i,...i->...", vectors, vectors))
    scale = np.minimum(1.0, max_norm / np.maximum(norm, 1e-300))
    return vectors * scale[..., None]
