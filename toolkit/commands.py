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

Projection before steering (``safety``). A holonomic robot's commanded velocity is projected by the world's
safety layer, which slides it along an obstacle's boundary. A line-constrained robot can only be slowed on
its heading line, so facing an obstacle it stops, and its policy would have to learn the way around. For
those models the command is first projected out of the velocity obstacles the robot builds from its own
observation (``envs.velocity_obstacle.observed_velocity_obstacles``), with the projection of the world it acts
in (the sigmoid in training, the min at inference), and the robot steers toward the projected velocity (the
classical RVO planner steers a unicycle along its ORCA velocity the same way). A command projected to below a
step's ``ARRIVE_DISTANCE`` turns the robot in place by ``w``. The world's own projection still follows.

In the ``"body"`` frame the networks read and command ``(ux, uy)`` in the robot's frame (x along its heading).
"""

from __future__ import annotations

import numpy as np

from envs.dynamics import VELOCITY_COMMAND_DIM, Dynamics, clip_speed
from envs.observation import own_motion
from envs.velocity_obstacle import min_projection, observed_velocity_obstacles, sigmoid_projection

COMMANDS: tuple[str, ...] = ("native", "velocity")


def command_dim(commands: str, action_dim: int) -> int:
    """Width of the actor's output per robot for the interface ``commands`` and a model of ``action_dim``."""
    if commands not in COMMANDS:
        raise ValueError(f"commands: unknown {commands!r}; valid: {list(COMMANDS)}")
    return action_dim if commands == "native" else VELOCITY_COMMAND_DIM


def to_actions(dynamics: Dynamics | None, observations: np.ndarray, outputs: np.ndarray, commands: str,
               frame: str = "world", safety: str = "none") -> np.ndarray:
    """The model's actions ``(B, N, action_dim)`` for the actor outputs ``(B, N, command_dim)`` given at the
    observations ``(B, N, obs_dim)``; ``"native"`` outputs are returned as they are. ``safety`` is the mode of
    the world the actions go to (``"none"``, ``"sigmoid"``, ``"min"``, ``"vo"``): it picks the projection
    before steering of line-constrained models (module docstring)."""
    if commands == "native":
        return outputs
    if commands not in COMMANDS:
        raise ValueError(f"commands: unknown {commands!r}; valid: {list(COMMANDS)}")
    heading, velocity, angular_velocity = own_motion(observations)
    outputs = np.array(outputs, dtype=np.float64)
    if frame == "body":  # body-frame (ux, uy) rotated into the world frame
        c, s = np.cos(heading), np.sin(heading)
        ux, uy = outputs[..., 0], outputs[..., 1]
        outputs = np.stack([c * ux - s * uy, s * ux + c * uy, outputs[..., 2]], axis=-1)
    if safety != "none" and not dynamics.omnidirectional:
        outputs[..., :2] = projected_commands(dynamics, observations, outputs[..., :2], safety)
    return dynamics.velocity_actions(heading, angular_velocity, velocity, outputs)


def projected_commands(dynamics: Dynamics, observations: np.ndarray, commands: np.ndarray, safety: str) -> np.ndarray:
    """World-frame velocity commands ``(B, N, 2)`` projected out of each robot's observed velocity obstacles:
    the sigmoid projection under ``safety`` ``"sigmoid"``, else the min projection (same units as the input)."""
    config = dynamics.config
    gain = config.max_force / config.mass * config.dt  # m/s per unit command
    b, n, _ = commands.shape
    desired = clip_speed(commands * gain, config.max_speed).reshape(-1, 2)
    vo = observed_velocity_obstacles(observations, n, config.obstacles, config.robot_radius, config.collision_margin,
                                     config.bound, config.sensing_radius, config.velocity_obstacle.time_horizon)
    settings = config.velocity_obstacle
    if safety == "sigmoid":
        result = sigmoid_projection(vo, desired, config.max_speed, settings.sigmoid_sharpness, settings.tolerance)
    else:
        result = min_projection(vo, desired, config.max_speed, tolerance=settings.tolerance)
    return result.velocity.reshape(b, n, 2) / gain
