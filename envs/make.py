"""What the facades share: keywords -> ``WorldConfig``, reset options -> ``Scenario``, spaces, joint actions.

The facades (``envs/parallel.py``, ``envs/centralized.py``, ``envs/vec_env.py``) hold no physics; they
only translate between their API and one ``World``. Every translation they have in common lives here.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import gymnasium
from gymnasium import spaces

from envs.config import WorldConfig
from envs.scenario import Scenario
from envs.world import World, as_array

RESET_OPTIONS: tuple[str, ...] = ("scenario",)
RENDER_MODES: tuple[str, ...] = ("rgb_array",)


def make_config(robots: int | None = None, obstacles: int | None = None, dynamics: str | None = None,
                safety: str | None = None, config: WorldConfig | None = None, **world_kwargs: Any) -> WorldConfig:
    """The one place where keywords become a validated ``WorldConfig``.

    Starts from ``config`` (default ``WorldConfig()``: 3 robots, 3 obstacles, holonomic, safety "min")
    and applies every keyword that is given (``None`` keeps the base value). ``world_kwargs`` are other
    ``WorldConfig`` fields; ``reward={...}`` and ``velocity_obstacle={...}`` update the nested configs.
    Unknown keywords raise ``TypeError``, unknown dynamics/safety names ``ValueError`` (both list the
    valid ones).
    """
    named = {"robots": robots, "obstacles": obstacles, "dynamics": dynamics, "safety": safety}
    changes = {name: value for name, value in named.items() if value is not None} | world_kwargs
    return (config or WorldConfig()).replace(**changes)


def check_render_mode(render_mode: str | None) -> str | None:
    """``render_mode`` itself if supported (``None`` or one of ``RENDER_MODES``), else ``ValueError``."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode: unknown {render_mode!r}; valid: None, {list(RENDER_MODES)}")
    return render_mode


def scenario_from_options(options: Mapping[str, Any] | None, config: WorldConfig) -> Scenario | None:
    """The explicit scenario of reset ``options``, or ``None`` to sample one.

    ``options["scenario"]`` may be a ``Scenario``, a dict in the ``Scenario.from_dict`` format or the path
    of a ``.json``/``.yaml`` file. It is validated against ``config`` by ``World.reset``. Other keys are
    ignored with a warning (API checkers pass arbitrary options).
    """
    if not options:
        return None
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        warnings.warn(f"reset options: ignoring unknown key(s) {unknown}; valid: {list(RESET_OPTIONS)}", stacklevel=3)
    value = options.get("scenario")
    if value is None or isinstance(value, Scenario):
        return value
    if isinstance(value, Mapping):
        return Scenario.from_dict(value, config.obstacle_radius)
    if isinstance(value, (str, os.PathLike)):
        return Scenario.load(Path(value), config.obstacle_radius)
    raise TypeError(f"options['scenario']: expected a Scenario, a dict or a file path, got {type(value).__name__}")


def observation_limit(config: WorldConfig) -> float:
    """Bound on ``|x|`` of every observation and global-state entry (m, m/s, rad/s or unitless).

    Relative goal positions span at most ``2 bound`` per axis, relative velocities ``2 max_speed``,
    angular speeds ``max_angular_speed``; cosines, sines and sensed flags are within 1.
    """
    return float(max(2.0 * config.bound, 2.0 * config.max_speed, config.max_angular_speed, 1.0))


def float_box(limit: float, size: int) -> spaces.Box:
    """``Box(-limit, limit, (size,), float32)``."""
    return spaces.Box(-limit, limit, (size,), dtype=np.float32)


def world_actions(joint_actions: Any, world: World, batched: bool) -> np.ndarray:
    """Joint actions ``(N * action_dim,)`` (or ``(B, N * action_dim)`` if ``batched``) -> ``(B, N, action_dim)``.

    Checks the shape only; ``World.step`` checks dtype and finiteness and clips to [-1, 1].
    """
    robots = world.config.robots
    width = robots * world.action_dim
    expected = (world.num_envs, width) if batched else (width,)
    array = as_array(joint_actions, "actions", expected)
    if array.shape != expected:
        raise ValueError(f"actions: expected shape {expected} (robots={robots} x {world.config.dynamics} "
                         f"action_dim={world.action_dim}), got {array.shape}")
    return array.reshape(world.num_envs, robots, world.action_dim)


class SingleWorldFacade:
    """What the one-environment facades share: ``snapshot`` and ``render`` of environment 0 of ``world``."""

    world: World
    render_mode: str | None
    metadata: dict[str, Any]

    def _build_world(self, render_mode: str | None, config: WorldConfig, **keywords: Any) -> WorldConfig:
        """Validate ``render_mode``, build the one-environment world from ``make_config`` keywords, set
        ``render_fps`` from its ``dt``; returns the world's config."""
        self.render_mode = check_render_mode(render_mode)
        self.world = World(make_config(config=config, **keywords), num_envs=1)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.world.config.dt}
        return self.world.config

    def snapshot(self) -> dict[str, Any]:
        """Plain numpy copy of the environment's state (``World.snapshot(0)``)."""
        return self.world.snapshot(0)

    def render(self) -> np.ndarray | None:
        """RGB frame ``(512, 512, 3)`` uint8 when ``render_mode="rgb_array"``, else ``None`` with a warning."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; construct with render_mode='rgb_array'")
            return None
        from envs.render import render_world

        return render_world(self.world)
