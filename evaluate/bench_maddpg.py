"""MADDPG speed probes for ``python -m evaluate.bench``: update rounds per second on random data, and training
throughput (environment transitions per second with updates running)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from envs.config import WorldConfig
from envs.world import World
from toolkit.maddpg import MADDPG, MADDPGConfig, MADDPGTrainer, ReplayBuffer, seed_everything


def measure_update_speed(robots: int = 3, obstacles: int = 3, seconds: float = 5.0, dynamics: str = "holonomic",
                         config: MADDPGConfig | None = None) -> dict[str, float]:
    """MADDPG update rounds per second (critics + actors + targets) of ``config``'s networks on random data."""
    config = config or MADDPGConfig()
    config = dataclasses.replace(config, buffer_size=max(config.batch_size, 10_000))
    rng, sampler = seed_everything(0, config.torch_threads)
    world = World(WorldConfig(robots=robots, obstacles=obstacles, dynamics=dynamics), num_envs=1)
    agent = MADDPG(robots, world.obs_dim, world.action_dim, config)
    buffer = ReplayBuffer(config.buffer_size, robots, world.obs_dim, world.action_dim)
    size = config.buffer_size
    obs = np.repeat(world.reset(), size, axis=0) + 0.01 * rng.standard_normal((size, robots, world.obs_dim))
    buffer.add(obs, rng.uniform(-1, 1, (size, robots, world.action_dim)), rng.standard_normal(size), obs, np.zeros(size))
    for _ in range(3):
        agent.update(buffer.sample(config.batch_size, sampler))
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        agent.update(buffer.sample(config.batch_size, sampler))
        count += 1
    elapsed = time.perf_counter() - start
    return {"updates_per_s": count / elapsed, "ms_per_update": 1e3 * elapsed / count, "robots": robots,
            "batch_size": config.batch_size, "hidden": config.hidden, "network": config.network,
            "threads": config.torch_threads}


def measure_training_speed(robots: int = 3, obstacles: int = 3, safety: str = "sigmoid", seconds: float = 10.0,
                           config: MADDPGConfig | None = None, dynamics: str = "holonomic") -> dict[str, float]:
    """Training throughput with updates running: environment transitions per second (and updates/s),
    measured after the warm-up is over (the buffer is pre-filled with ``batch_size`` random transitions)."""
    config = config or MADDPGConfig()
    config = dataclasses.replace(config, learning_starts=0)
    trainer = MADDPGTrainer(config, WorldConfig(robots=robots, obstacles=obstacles, dynamics=dynamics, safety=safety))
    trainer.total_timesteps = 10**9
    trainer.warmup_until = config.batch_size
    while trainer.steps < config.batch_size:
        trainer.collect()
    steps0, updates0, start = trainer.steps, trainer.agent.updates, time.perf_counter()
    while time.perf_counter() - start < seconds:
        trainer.train_step()
    elapsed = time.perf_counter() - start
    return {"env_steps_per_s": (trainer.steps - steps0) / elapsed,
            "updates_per_s": (trainer.agent.updates - updates0) / elapsed,
            "num_envs": config.num_envs, "robots": robots, "safety": safety, "network": config.network}
