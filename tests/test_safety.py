"""The safety promise: with safety on, no collision at any instant, whatever the actions.

Audited independently with python-fcl continuous collision on the swept motion of every step
(``tests/audit.py``), for random and adversarial actions, holonomic and unicycle robots.
"""

from __future__ import annotations

import numpy as np
import pytest

from envs.config import WorldConfig
from envs.world import World
from tests.audit import SweptAudit

EPISODES = 200


def adversarial_actions(world: World, rng: np.random.Generator) -> np.ndarray:
    """Every robot drives at full force toward its nearest other robot (or obstacle), with a twist."""
    pos = world.positions
    targets = np.concatenate([pos, world.obstacle_centres], axis=1)  # (B, N + K, 2)
    diff = targets[:, None, :, :] - pos[:, :, None, :]
    dist = np.linalg.norm(diff, axis=-1)
    n = pos.shape[1]
    dist[:, np.arange(n), np.arange(n)] = np.inf
    nearest = np.take_along_axis(diff, dist.argmin(axis=2)[..., None, None], axis=2)[:, :, 0]
    direction = nearest / np.maximum(np.linalg.norm(nearest, axis=-1, keepdims=True), 1e-9)
    direction += 0.3 * rng.standard_normal(direction.shape)
    if world.dynamics.omnidirectional:  # force (holonomic) or acceleration (double integrator) toward it
        return np.concatenate([direction, rng.uniform(-1, 1, pos.shape[:2] + (1,))], axis=-1)
    heading = np.stack([np.cos(world.headings), np.sin(world.headings)], axis=-1)
    cross = heading[..., 0] * direction[..., 1] - heading[..., 1] * direction[..., 0]
    return np.stack([np.ones(pos.shape[:2]), np.sign(cross)], axis=-1)


def persistent_random_actions(world: World, rng: np.random.Generator, state: dict) -> np.ndarray:
    """Uniform random actions held for 15 steps, so robots really travel and meet."""
    if state.get("left", 0) == 0:
        state["actions"] = rng.uniform(-1, 1, (world.num_envs, world.config.robots, world.action_dim))
        state["left"] = 15
    state["left"] -= 1
    return state["actions"]


def run_audited(config: WorldConfig, seed: int, policy: str, steps: int) -> tuple[int, int]:
    """Run ``EPISODES`` environments for ``steps`` steps; returns (fcl-audited collisions, world-counted)."""
    world = World(config, num_envs=EPISODES, seed=seed)
    world.reset()
    audit = SweptAudit(config.robot_radius, config.collision_margin, config.bound)
    rng = np.random.default_rng(seed)
    state: dict = {}
    counted = 0
    for _ in range(steps):
        actions = adversarial_actions(world, rng) if policy == "adversarial" else persistent_random_actions(world, rng, state)
        before = world.positions.copy()
        result = world.step(actions)
        counted += int(result.collisions.sum())
        for b in range(world.num_envs):
            audit.step(before[b], world.positions[b], world.obstacle_centres[b], world.obstacle_radii[b])
    return audit.collisions, counted


@pytest.mark.slow
@pytest.mark.parametrize("dynamics", ["holonomic", "unicycle"])
@pytest.mark.parametrize("robots,obstacles", [(3, 2), (3, 4), (5, 2), (5, 4)])
def test_min_projection_never_collides_under_random_actions(dynamics: str, robots: int, obstacles: int) -> None:
    seed = 100 * robots + obstacles
    safe = WorldConfig(robots=robots, obstacles=obstacles, dynamics=dynamics, safety="min")
    audited, counted = run_audited(safe, seed, "random", steps=safe.episode_length)
    assert audited == 0 and counted == 0
    unsafe_audited, unsafe_counted = run_audited(safe.replace(safety="none"), seed, "random", steps=60)
    assert unsafe_audited > 0 and unsafe_counted > 0  # the same seeds do collide without the layer


@pytest.mark.slow
@pytest.mark.parametrize("dynamics", ["holonomic", "unicycle"])
@pytest.mark.parametrize("safety", ["min", "sigmoid"])
def test_adversarial_actions_never_collide(dynamics: str, safety: str) -> None:
    config = WorldConfig(robots=5, obstacles=4, dynamics=dynamics, safety=safety)
    audited, counted = run_audited(config, 7, "adversarial", steps=80)
    assert audited == 0 and counted == 0


def test_world_collision_count_agrees_with_fcl_without_safety() -> None:
    config = WorldConfig(robots=5, obstacles=4, safety="none")
    world = World(config, num_envs=50, seed=1)
    world.reset()
    rng = np.random.default_rng(0)
    audit = SweptAudit(config.robot_radius, config.collision_margin, config.bound)
    for _ in range(40):
        before = world.positions.copy()
        contacts = world.step(adversarial_actions(world, rng)).contacts
        for b in range(world.num_envs):
            assert audit.step(before[b], world.positions[b], world.obstacle_centres[b], world.obstacle_radii[b]) == contacts[b]
