"""What a learned actor outputs: the robot model's own actions, or velocity commands (``commands`` option).

- ``"native"``: the model's actions (holonomic ``(Fx, Fy, tau)``, unicycle ``(F_forward, tau)``), as the paper's
  actor outputs them.
- ``"velocity"``: a velocity command ``(ux, uy, w)`` in [-1, 1] for every model, turned into the model's
  actions by ``Dynamics.velocity_actions`` from the robot's own observed heading, velocity and angular
  velocity (so the policy stays a function of its observation). A unicycle then steers toward the commanded
  direction with the heading law the classical planners use (``planners/tracking.py``) and turns in place by
  ``w`` once the command is below a step's ``ARRIVE_DISTANCE``; the holonomic robot's actions are the commands.
  One actor therefore has the same output for every model: a holonomic checkpoint can start a unicycle run.
  The robot still receives a force and a torque; the learner explores, stores and critiques the commands.

In the ``"body"`` frame the networks read and command ``(ux, uy)`` in the robot's frame (x along its heading).
"""

from __future__ import annotations

import numpy as np

from envs.dynamics import VELOCITY_COMMAND_DIM, Dynamics
from envs.observation import own_motion

COMMANDS: tuple[str, ...] = ("native", "velocity")


def command_dim(commands: str, action_dim: int) -> int:
    """Width of the actor's output per robot for the interface ``commands`` and a model of ``action_dim``."""
    if commands not in COMMANDS:
        raise ValueError(f"commands: unknown {commands!r}; valid: {list(COMMANDS)}")
    return action_dim if commands == "native" else VELOCITY_COMMAND_DIM


def to_actions(dynamics: Dynamics | None, observations: np.ndarray, outputs: np.ndarray, commands: str,
               frame: str = "world") -> np.ndarray:
    """The model's actions ``(B, N, action_dim)`` for the actor outputs ``(B, N, command_dim)`` given at the
    observations ``(B, N, obs_dim)``; ``"native"`` outputs are returned as they are."""
    if commands == "native":
        return outputs
    if commands not in COMMANDS:
        raise ValueError(f"commands: unknown {commands!r}; valid: {list(COMMANDS)}")
    heading, velocity, angular_velocity = own_motion(observations)
    outputs = np.asarray(outputs, dtype=np.float64)
    if frame == "body":  # body-frame (ux, uy) rotated into the world frame
        c, s = np.cos(heading), np.sin(heading)
        ux, uy = outputs[..., 0], outputs[..., 1]
        outputs = np.stack([c * ux - s * uy, s * ux + c * uy, outputs[..., 2]], axis=-1)
    return dynamics.velocity_actions(heading, angular_velocity, velocity, outputs)
