"""Turn-rate commands: the actor's torque output read as a desired turn rate, turned into torque by a fixed
inner loop (no parameters), so exploration noise on it no longer random-walks the robot's turn rate.

Every robot model integrates its heading twice from the torque (paper, Sec. III): ``omega' = omega + g tau``
with ``g = max_torque / inertia * dt`` (rad/s per unit action). With ``turn_command`` the actor's last output
``u`` in [-1, 1] is a turn-rate command ``omega* = u * max_angular_speed``, and the world gets the torque
action that reaches it in one step where it can, ``tau = clip((omega* - omega) / g, -1, 1)``. The learner
stores and differentiates ``u`` (the critic reads commands); only the world sees torques. The world's own
torque noise still acts on ``omega'``, but the next command corrects it instead of integrating it.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from envs.config import WorldConfig
from envs.dynamics.registry import DYNAMICS
from envs.observation import OMEGA

TORQUE_LABEL = "torque"


class TurnCommand:
    """Maps actor outputs ``(B, N, A)`` with a turn-rate command in the torque slot to world actions."""

    def __init__(self, world: WorldConfig | Mapping[str, Any]) -> None:
        config = world if isinstance(world, WorldConfig) else WorldConfig.from_dict(dict(world))
        try:
            labels = DYNAMICS[config.dynamics].action_labels
        except KeyError:
            raise ValueError(f"dynamics: unknown {config.dynamics!r}; valid: {sorted(DYNAMICS)}") from None
        if TORQUE_LABEL not in labels:
            raise ValueError(f"turn_command: dynamics {config.dynamics!r} has no torque action (actions {labels})")
        self.index = labels.index(TORQUE_LABEL)
        self.gain = config.max_torque / config.inertia * config.dt  # rad/s of turn rate per unit torque action
        self.max_rate = config.max_angular_speed  # rad/s

    def __call__(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """World actions for observations ``(B, N, obs_dim)`` and commands ``(B, N, A)`` in [-1, 1]."""
        world_actions = np.array(actions, dtype=np.float64, copy=True)
        desired = world_actions[..., self.index] * self.max_rate
        world_actions[..., self.index] = np.clip((desired - obs[..., OMEGA]) / self.gain, -1.0, 1.0)
        return world_actions
