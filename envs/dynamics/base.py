"""The small interface every robot model implements, its inverse, and the heading law they share.

A model turns normalised actions ``(B, N, action_dim)`` in ``[-1, 1]`` into the *commanded* motion of
one step: a velocity ``(B, N, 2)`` that the safety layer may still change, the new heading and angular
velocity, for non-holonomic models the only direction ``(B, N, 2)`` the robot can move along this step,
and for models of bounded acceleration the box of velocities it can reach this step. The world then
integrates ``x(t+1) = x(t) + v dt`` with that velocity held constant over the step, so the motion
between steps is a straight segment (what the swept collision checks assume).

Every model also owns the inverse of its command law (``Dynamics.inverse``): the actions whose
noise-free command realises a desired velocity and turns toward a desired heading. The classical
planners drive every model through it (``planners/tracking.py``), so a new model is one module here.

Heading (every model): torque -> angular acceleration, integrated twice,
``omega' = clip(omega + (tau + z) / I * dt)``, ``theta' = wrap(theta + omega' dt)``. Its inverse,
``Dynamics.heading_torque``, is a saturated PD law on this discrete double integrator: the target rate
is ``sign(e) * min(|e| / dt, omega_brake(|e|), max_angular_speed)`` with ``omega_brake`` the largest
rate from which decelerating at ``max_torque / I`` still stops within the error ``e`` (discrete
braking curve), and the torque is the one that reaches that rate in one step, clipped to
``max_torque``. It is deadbeat for small errors; from rest it overshoots by at most about 6 mrad
(discretisation) and a half turn settles in 16 steps (1.6 s) with the default inertia and torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from numba import njit, vectorize

if TYPE_CHECKING:
    from envs.config import WorldConfig

ARRIVE_DISTANCE = 0.01
"""m: a robot whose desired motion in one step (or whose distance to its goal) is shorter than this has
arrived; line-constrained models then turn to the desired heading instead of the direction of motion."""


@dataclass(frozen=True)
class Command:
    """One step's commanded motion for ``B`` environments of ``N`` robots."""

    velocity: np.ndarray  # (B, N, 2) m/s, speed norm <= max_speed
    heading: np.ndarray  # (B, N) rad in [-pi, pi), heading at the end of the step
    angular_velocity: np.ndarray  # (B, N) rad/s
    direction: np.ndarray | None  # (B, N, 2) unit vectors, or None when any direction is feasible
    bounds: tuple[np.ndarray, np.ndarray] | None = None
    """(lower, upper) ``(B, N, 2)`` m/s: the box of velocities the robot can reach this step (models of
    bounded acceleration; always contains 0), or None when every velocity of the speed disc is reachable."""


@dataclass(frozen=True)
class Turn:
    """The heading part of one step of an inverse law, decided before the speed."""

    torque: np.ndarray  # (B, N) torque actions in [-1, 1]
    direction: np.ndarray | None  # (B, N, 2) unit heading after the step, the only line of motion; None: any


class Dynamics:
    """Base class: subclasses set ``name``, ``gymnasium_id``, ``action_dim``, ``action_labels`` and
    implement ``command`` and ``inverse``."""

    name: ClassVar[str]
    gymnasium_id: ClassVar[str]
    action_dim: ClassVar[int]
    action_labels: ClassVar[tuple[str, ...]]
    omnidirectional: ClassVar[bool] = True
    """The robot can move in any direction each step (False: only along its heading line, ``Turn.direction``)."""

    def __init__(self, config: "WorldConfig") -> None:
        self.config = config

    @classmethod
    def check_config(cls, config: "WorldConfig") -> None:
        """Raise ``ValueError`` naming the parameter if the model cannot keep the world's promises under
        ``config`` (called by ``WorldConfig``); the base models accept every valid config."""

    def command(self, heading: np.ndarray, angular_velocity: np.ndarray, actions: np.ndarray,
                noise: np.ndarray, velocity: np.ndarray) -> Command:
        """Commanded motion from actions ``(B, N, A)`` in [-1, 1], standard-normal noise ``(B, N, A)`` and
        the current velocity ``(B, N, 2)`` m/s."""
        raise NotImplementedError

    def inverse(self, heading: np.ndarray, angular_velocity: np.ndarray, velocity: np.ndarray,
                desired_velocity: np.ndarray, desired_heading: np.ndarray, turn: Turn | None = None,
                forward_speed: np.ndarray | None = None) -> np.ndarray:
        """Actions ``(B, N, A)`` whose noise-free command realises ``desired_velocity`` ``(B, N, 2)`` m/s as
        nearly as the model can this step and turns toward ``desired_heading`` ``(B, N)`` rad.

        ``heading``, ``angular_velocity``, ``velocity`` are the current state. ``turn`` reuses a
        :meth:`turn` the caller computed; ``forward_speed`` ``(B, N)`` m/s replaces the speed along a
        line-constrained model's direction (ignored by models without one).
        """
        raise NotImplementedError

    def turn(self, heading: np.ndarray, angular_velocity: np.ndarray, desired_velocity: np.ndarray,
             desired_heading: np.ndarray, arrived: np.ndarray | None = None) -> Turn:
        """The torque of this step and the line of motion it leaves (``None``: any direction).

        Default (models that move in any direction): turn toward ``desired_heading``.
        ``desired_velocity`` and ``arrived`` ``(B, N)`` bool matter to line-constrained models only.
        """
        return Turn(self.heading_torque(heading, angular_velocity, desired_heading), None)

    def reachable(self, velocity: np.ndarray, current_velocity: np.ndarray) -> np.ndarray:
        """A velocity ``(B, N, 2)`` the model can realise next step, near ``velocity`` (m/s).

        Default: ``velocity`` itself (every velocity of the speed disc is reachable in one step).
        """
        return velocity

    def parameters(self) -> tuple[float, ...]:
        """Scalars every kernel needs: force and torque gains, noise gains (per unit normal draw), dt,
        limits: ``(force_gain, force_noise, torque_gain, torque_noise, dt, max_speed, max_angular_speed)``."""
        c = self.config
        return (c.max_force / c.mass * c.dt, c.force_noise_std / c.mass * c.dt, c.max_torque / c.inertia * c.dt,
                c.force_noise_std / c.inertia * c.dt, c.dt, c.max_speed, c.max_angular_speed)

    # --- the shared heading law and its inverse ------------------------------------------------
    def heading_torque(self, heading: np.ndarray, angular_velocity: np.ndarray,
                       target_heading: np.ndarray) -> np.ndarray:
        """Torque actions in [-1, 1] that steer ``heading`` to ``target_heading`` (rad, same shape)."""
        config = self.config
        error = wrap_angle(np.asarray(target_heading, dtype=np.float64) - heading)
        magnitude = np.abs(error)
        acceleration = config.max_torque / config.inertia  # rad/s^2
        dt = config.dt
        # Rate w from which braking by acceleration * dt per step turns by about w^2 / (2 a) + w dt / 2 in total.
        brake = acceleration * (np.sqrt(0.25 * dt * dt + 2.0 * magnitude / acceleration) - 0.5 * dt)
        rate = np.sign(error) * np.minimum(np.minimum(magnitude / dt, brake), config.max_angular_speed)
        torque = (rate - angular_velocity) * config.inertia / dt
        return np.clip(torque / config.max_torque, -1.0, 1.0)

    def predict_heading(self, heading: np.ndarray, angular_velocity: np.ndarray,
                        torque_action: np.ndarray) -> np.ndarray:
        """Heading after one step with ``torque_action`` and no noise (the shared rotation law)."""
        config = self.config
        omega = np.clip(angular_velocity + torque_action * config.max_torque / config.inertia * config.dt,
                        -config.max_angular_speed, config.max_angular_speed)
        return wrap_angle(heading + omega * config.dt)


def clip_speed(velocity: np.ndarray, max_speed: float) -> np.ndarray:
    """Velocities ``(..., 2)`` scaled down to at most ``max_speed``."""
    speed = np.sqrt(velocity[..., 0] ** 2 + velocity[..., 1] ** 2)
    return velocity * np.minimum(1.0, max_speed / np.maximum(speed, 1e-300))[..., None]


def clip_to_bounds(velocity: np.ndarray, bounds: tuple[np.ndarray, np.ndarray], max_speed: float) -> np.ndarray:
    """``velocity`` ``(B, N, 2)`` clipped into the box ``bounds`` per component, then scaled down to
    ``max_speed`` m/s. The result stays in the box whenever the box contains 0 (scaling toward 0)."""
    return clip_speed(np.clip(velocity, bounds[0], bounds[1]), max_speed)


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
