"""Unlabeled multi-robot navigation: one batched ``World`` behind three facades.

- ``parallel_env(...)``: PettingZoo ``ParallelEnv`` (one agent per robot), ``envs/parallel.py``.
- ``CentralizedNavEnv`` / ``gymnasium.make(ID)``: joint observation and action, ``envs/centralized.py``;
  one id per robot model, from its ``gymnasium_id`` (``GYMNASIUM_IDS``: ``"UnlabeledNav-v0"`` holonomic,
  ``"UnlabeledNavUnicycle-v0"``, ``"UnlabeledNavDoubleIntegrator-v0"``).
- ``BatchedVecEnv``: Stable-Baselines3 ``VecEnv`` over ``B`` environments of one ``World``,
  ``envs/vec_env.py`` (imported on first use: it pulls in SB3 and torch).

All take the keywords of ``make_config`` (robots, obstacles, dynamics, safety, config, other
``WorldConfig`` fields) plus ``render_mode`` (``None`` or ``"rgb_array"``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium

from envs.centralized import CentralizedNavEnv
from envs.config import WorldConfig
from envs.dynamics import DYNAMICS
from envs.make import make_config
from envs.parallel import ParallelNavEnv
from envs.scenario import Scenario
from envs.world import World

if TYPE_CHECKING:
    from envs.vec_env import BatchedVecEnv

__all__ = ["BatchedVecEnv", "CentralizedNavEnv", "ParallelNavEnv", "Scenario", "World", "WorldConfig",
           "make_config", "parallel_env"]

GYMNASIUM_IDS: dict[str, str] = {model.gymnasium_id: name for name, model in sorted(DYNAMICS.items())}
"""gymnasium id -> dynamics name, one per registered robot model."""


def parallel_env(robots: int | None = None, obstacles: int | None = None, dynamics: str | None = None,
                 safety: str | None = None, render_mode: str | None = None, **kwargs: Any) -> ParallelNavEnv:
    """PettingZoo ``ParallelEnv`` (defaults: 3 robots, 3 obstacles, holonomic, safety "min")."""
    return ParallelNavEnv(robots, obstacles, dynamics, safety, render_mode, **kwargs)


def __getattr__(name: str) -> Any:
    if name == "BatchedVecEnv":
        from envs.vec_env import BatchedVecEnv

        return BatchedVecEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _register() -> None:
    """Register the gymnasium ids once (re-importing this module must not re-register them)."""
    for env_id, dynamics in GYMNASIUM_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="envs.centralized:CentralizedNavEnv", kwargs={"dynamics": dynamics})


_register()
