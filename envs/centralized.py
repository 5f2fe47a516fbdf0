"""Centralized ``gymnasium.Env``: one controller sees every robot and commands them all.

Observation: the ``N`` per-robot observations of ``World.observations()`` concatenated, ``(N * obs_dim,)``
float32. Action: ``(N * action_dim,)`` in [-1, 1], robot-major (robot 0's components first). Reward: the
team reward. ``terminated`` = success, ``truncated`` = ``episode_length`` steps without success (the env
truncates itself: register it without ``max_episode_steps``).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from envs.config import WorldConfig
from envs.make import RENDER_MODES, SingleWorldFacade, float_box, observation_limit, scenario_from_options, world_actions


class CentralizedNavEnv(SingleWorldFacade, gymnasium.Env):
    """Joint-observation, joint-action view of one environment (keywords as in ``make_config``)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(self, robots: int | None = None, obstacles: int | None = None, dynamics: str | None = None,
                 safety: str | None = None, render_mode: str | None = None, config: WorldConfig | None = None,
                 **world_kwargs: Any) -> None:
        c = self._build_world(render_mode, config, robots=robots, obstacles=obstacles, dynamics=dynamics,
                              safety=safety, **world_kwargs)
        self.observation_space = float_box(observation_limit(c), c.robots * self.world.obs_dim)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (c.robots * self.world.action_dim,), np.float32)
        self._episode_over = True

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``seed`` fixes scenario and noise, ``options={"scenario": ...}`` gives the scenario."""
        super().reset(seed=seed)
        scenario = scenario_from_options(options, self.world.config)
        observations = self.world.reset(seed=seed, scenarios=scenario)
        self._episode_over = False
        return observations.reshape(-1), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance one ``dt``; info has ``collisions``/``contacts`` (int), ``projected``/``braked`` ``(N,)`` bool, ``success``."""
        if self._episode_over:
            raise RuntimeError("step() called after the episode ended (or before reset()); call reset()")
        result = self.world.step(world_actions(action, self.world, batched=False))
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        self._episode_over = terminated or truncated
        info = {"collisions": int(result.collisions[0]), "contacts": int(result.contacts[0]),
                "projected": result.projected[0], "braked": result.braked[0], "success": bool(result.success[0])}
        return result.observations.reshape(-1), float(result.rewards[0]), terminated, truncated, info
