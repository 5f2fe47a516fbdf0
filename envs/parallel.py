"""PettingZoo ``ParallelEnv`` over one environment of a ``World`` (``num_envs = 1``).

Agents ``robot_0 .. robot_{N-1}`` observe their own row of ``World.observations()`` and all receive the
team reward. An episode ends for every agent at once (success or ``episode_length`` steps); ``agents``
is then empty until ``reset``.
"""

from __future__ import annotations

from typing import Any, Mapping

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from envs.config import WorldConfig
from envs.make import RENDER_MODES, SingleWorldFacade, float_box, observation_limit, scenario_from_options
from envs.world import as_array


class ParallelNavEnv(SingleWorldFacade, ParallelEnv):
    """Unlabeled multi-robot navigation, one agent per robot (keywords as in ``make_config``)."""

    metadata = {"name": "unlabeled_nav_v0", "render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(self, robots: int | None = None, obstacles: int | None = None, dynamics: str | None = None,
                 safety: str | None = None, render_mode: str | None = None, config: WorldConfig | None = None,
                 **world_kwargs: Any) -> None:
        c = self._build_world(render_mode, config, robots=robots, obstacles=obstacles, dynamics=dynamics,
                              safety=safety, **world_kwargs)
        self.possible_agents = [f"robot_{i}" for i in range(c.robots)]
        self.agents: list[str] = []
        limit = observation_limit(c)
        self._observation_spaces = {a: float_box(limit, self.world.obs_dim) for a in self.possible_agents}
        self._action_spaces = {a: gymnasium.spaces.Box(-1.0, 1.0, (self.world.action_dim,), np.float32)
                               for a in self.possible_agents}
        self.state_space = float_box(limit, self.world.state_dim)

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """Box ``(obs_dim,)`` float32 (the same object on every call)."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """Box(-1, 1, ``(action_dim,)``) float32 (the same object on every call)."""
        return self._action_spaces[agent]

    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Start an episode; ``seed`` fixes scenario and noise, ``options={"scenario": ...}`` gives the scenario."""
        scenario = scenario_from_options(options, self.world.config)
        observations = self.world.reset(seed=seed, scenarios=scenario)[0]
        self.agents = list(self.possible_agents)
        return dict(zip(self.agents, observations)), {agent: {} for agent in self.agents}

    def step(self, actions: Mapping[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, float], dict[str, bool],
                                                         dict[str, bool], dict[str, dict]]:
        """Advance one ``dt`` with one action ``(action_dim,)`` in [-1, 1] per live agent."""
        if not self.agents:
            raise RuntimeError("step() called with no live agents: the episode is over (or never began); call reset()")
        missing, extra = sorted(set(self.agents) - set(actions)), sorted(set(actions) - set(self.agents))
        if missing or extra:
            raise ValueError(f"actions: need exactly one per live agent; missing {missing}, unknown {extra}")
        shape = self._action_spaces[self.agents[0]].shape
        per_agent = {agent: as_array(actions[agent], f"actions[{agent!r}]", shape) for agent in self.agents}
        for agent, action in per_agent.items():
            if action.shape != shape:
                raise ValueError(f"actions[{agent!r}]: expected shape {shape}, got {action.shape}")
        result = self.world.step(np.stack([per_agent[agent] for agent in self.agents])[None])
        agents = self.agents
        reward = float(result.rewards[0])
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        shared = {"collisions": int(result.collisions[0]), "contacts": int(result.contacts[0]),
                  "success": bool(result.success[0])}
        infos = {agent: {**shared, "projected": bool(result.projected[0, i]), "braked": bool(result.braked[0, i])}
                 for i, agent in enumerate(agents)}
        if terminated or truncated:
            self.agents = []
        return (dict(zip(agents, result.observations[0])), dict.fromkeys(agents, reward),
                dict.fromkeys(agents, terminated), dict.fromkeys(agents, truncated), infos)

    def state(self) -> np.ndarray:
        """Global state ``(state_dim,)`` float32 for centralised critics (``World.global_state``)."""
        return self.world.global_state()[0]

    def close(self) -> None:
        """Nothing to release."""
