"""Stable-Baselines3 ``VecEnv`` backed directly by one batched ``World`` (no per-environment objects).

Each of the ``B`` environments is the centralized view of ``envs/centralized.py``: observations
``(B, N * obs_dim)`` float32, actions ``(B, N * action_dim)`` in [-1, 1]. Finished environments are reset
in place (``World.reset(env_ids=...)``) inside ``step_wait``, as SB3 expects: their info carries
``terminal_observation``, ``TimeLimit.truncated``, ``is_success`` and Monitor-style ``episode``
``{"r", "l", "t"}``, so SB3's logger and ``evaluate_policy`` work without a ``VecMonitor``
(``env_is_wrapped(Monitor)`` reports True for that reason; do not add a ``VecMonitor`` on top).

Seeding: ``seed(s)`` then ``reset()`` seeds the whole batch from the single seed ``s``
(``World.reset(seed=s)``); auto-resets continue the world's generator, so a run replays bit for bit.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from envs.config import WorldConfig
from envs.make import check_render_mode, float_box, make_config, observation_limit, scenario_from_options, world_actions
from envs.render import render_world
from envs.scenario import Scenario
from envs.world import World


class BatchedVecEnv(VecEnv):
    """``num_envs`` environments stepped together by one ``World`` (other keywords as in ``make_config``)."""

    def __init__(self, num_envs: int = 1, robots: int | None = None, obstacles: int | None = None,
                 dynamics: str | None = None, safety: str | None = None, render_mode: str | None = None,
                 config: WorldConfig | None = None, **world_kwargs: Any) -> None:
        self.render_mode = check_render_mode(render_mode)  # read back by VecEnv.__init__ via get_attr
        self.world = World(make_config(robots, obstacles, dynamics, safety, config, **world_kwargs), num_envs=num_envs)
        c = self.world.config
        super().__init__(self.world.num_envs, float_box(observation_limit(c), c.robots * self.world.obs_dim),
                         gymnasium.spaces.Box(-1.0, 1.0, (c.robots * self.world.action_dim,), np.float32))
        self._seed: int | None = None
        self._actions: np.ndarray | None = None
        self._episode_returns = np.zeros(self.num_envs)
        self._episode_lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._start_time = time.time()

    # --- the VecEnv protocol ---------------------------------------------------------------------
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the whole batch at the next ``reset()`` (a random seed if ``None``); returns it per env."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        self._seed = int(seed)
        return [self._seed] * self.num_envs

    def reset(self) -> VecEnvObs:
        """Start new episodes in every environment; observations ``(B, N * obs_dim)`` float32.

        Uses the seed from ``seed()`` and the per-environment ``{"scenario": ...}`` from ``set_options()``
        once each.
        """
        scenarios = [scenario_from_options(options, self.world.config) for options in self._options]
        self.world.reset(seed=self._seed)
        explicit = [i for i, scenario in enumerate(scenarios) if scenario is not None]
        if explicit:
            self.world.reset(env_ids=np.array(explicit), scenarios=Scenario.concatenate([scenarios[i] for i in explicit]))
        self._seed = None
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._episode_returns[:] = 0.0
        self._episode_lengths[:] = 0
        return self._joint(self.world.observations())

    def step_async(self, actions: np.ndarray) -> None:
        """Store actions ``(B, N * action_dim)`` for ``step_wait``."""
        self._actions = world_actions(actions, self.world, batched=True)

    def step_wait(self) -> VecEnvStepReturn:
        """Step all environments, auto-reset the finished ones; returns obs, rewards ``(B,)`` float32, dones, infos."""
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        result = self.world.step(self._actions)
        self._actions = None
        rewards = self.training_rewards(result)
        self._episode_returns += result.rewards
        self._episode_lengths += 1
        dones = result.terminated | result.truncated
        observations = self._joint(result.observations)
        infos: list[dict[str, Any]] = [
            {"collisions": int(result.collisions[i]), "contacts": int(result.contacts[i]),
             "projected": result.projected[i], "braked": result.braked[i], "success": bool(result.success[i])}
            for i in range(self.num_envs)]
        finished = np.flatnonzero(dones)
        if finished.size:
            elapsed = round(time.time() - self._start_time, 6)
            for i in finished:
                infos[i].update({"terminal_observation": observations[i].copy(),
                                 "TimeLimit.truncated": bool(result.truncated[i]),
                                 "is_success": bool(result.success[i]),
                                 "episode": {"r": float(self._episode_returns[i]),
                                             "l": int(self._episode_lengths[i]), "t": elapsed}})
            observations[finished] = self._joint(self.world.reset(env_ids=finished))[finished]
            self._episode_returns[finished] = 0.0
            self._episode_lengths[finished] = 0
        return observations, rewards.astype(np.float32), dones, infos

    def training_rewards(self, result: Any) -> np.ndarray:
        """The rewards ``(B,)`` that ``step_wait`` returns for ``result`` (a ``StepResult``), computed before the
        finished environments are reset: the world's team reward. Subclasses add training signals here (the
        world still holds the step's final states)."""
        return result.rewards

    def close(self) -> None:
        """Nothing to release."""

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One RGB frame per environment (``None`` each without ``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return [None] * self.num_envs
        return [render_world(self.world, env) for env in range(self.num_envs)]

    # --- attributes and methods: shared by the whole batch -----------------------------------------
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The batch's attribute ``attr_name``, once per index (all environments share it)."""
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set a batch attribute; only for all environments at once (they share one object)."""
        if len(self._indices(indices)) != self.num_envs:
            raise ValueError(f"set_attr({attr_name!r}): the {self.num_envs} environments share their attributes; "
                             "set it for all of them (indices=None)")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """Call a method of the batch: once per index with ``env=index`` if it takes an ``env`` argument
        (e.g. ``snapshot``), otherwise once, its result repeated per index."""
        method = getattr(self, method_name)
        ids = self._indices(indices)
        if "env" in inspect.signature(method).parameters:
            return [method(*method_args, env=i, **method_kwargs) for i in ids]
        return [method(*method_args, **method_kwargs)] * len(ids)

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """True only for ``Monitor``: the batch records Monitor-style ``episode`` stats itself."""
        return [wrapper_class is Monitor] * len(self._indices(indices))

    # --- extras ----------------------------------------------------------------------------------
    def snapshot(self, env: int | None = None) -> dict[str, Any]:
        """Plain numpy copy of the state of environment ``env`` (or all, with the batch axis)."""
        return self.world.snapshot(env)

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        ids = [int(i) for i in self._get_indices(indices)]
        if any(i < 0 or i >= self.num_envs for i in ids):
            raise IndexError(f"indices: must lie in [0, {self.num_envs}), got {ids}")
        return ids

    def _joint(self, observations: np.ndarray) -> np.ndarray:
        """``(B, N, obs_dim)`` -> ``(B, N * obs_dim)``."""
        return observations.reshape(self.num_envs, -1)
