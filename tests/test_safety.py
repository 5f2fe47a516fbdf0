"""The safety promise: with safety on, no collision at any instant, whatever the actions.

Audited independently with python-fcl continuous collision on the swept motion of every step
(``tests/audit.py``), for random and adversarial actions, holonomic and unicycle robots (the double
integrator in ``tests/test_dynamics.py``); touching pairs neither creep inside the contact distance nor
freeze there (packed scenes, every model).
"""

from __future__ import annotations

import numpy as np
import pytest

from envs.config import WorldConfig
from envs.dynamics import DYNAMICS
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
        audit.step_batch(before, world.positions, world.obstacle_centres, world.obstacle_radii)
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


@pytest.mark.slow
def test_vo_mode_is_the_min_projection_without_the_fallback() -> None:
    """``vo``: the paper's layer alone. Same projection as ``min``, never a brake, and not collision-free."""
    from envs.safety import SafetyLayer

    config = WorldConfig(robots=5, obstacles=4, safety="vo")
    world = World(config, num_envs=64, seed=7)
    world.reset()
    rng = np.random.default_rng(2)
    for _ in range(40):
        world.step(adversarial_actions(world, rng))  # a crowded mid-episode state
    command = world.dynamics.command(world.headings, world.angular_velocities, adversarial_actions(world, rng),
                                     np.zeros((64, 5, 3)), world.velocities)
    state = (world.positions, world.velocities, command.velocity, command.direction, world.obstacle_centres,
             world.obstacle_radii)
    vo, safe = SafetyLayer(config).apply(*state), SafetyLayer(config.replace(safety="min")).apply(*state)
    assert not vo.braked.any() and safe.braked.any()
    np.testing.assert_array_equal(vo.projected, safe.projected)
    np.testing.assert_array_equal(vo.velocity[~safe.braked], safe.velocity[~safe.braked])
    audited, counted = run_audited(config, 7, "adversarial", steps=80)
    assert audited > 0 and counted > 0  # the projection alone does not keep the promise; the fallback does


@pytest.mark.slow
def test_world_collision_count_agrees_with_fcl_without_safety() -> None:
    config = WorldConfig(robots=5, obstacles=4, safety="none")
    world = World(config, num_envs=50, seed=1)
    world.reset()
    rng = np.random.default_rng(0)
    audit = SweptAudit(config.robot_radius, config.collision_margin, config.bound)
    for _ in range(40):
        before = world.positions.copy()
        contacts = world.step(adversarial_actions(world, rng)).contacts
        hits = audit.step_batch(before, world.positions, world.obstacle_centres, world.obstacle_radii)
        assert np.array_equal(hits, contacts)


# --- touching pairs: no rounding creep, no deadlock -------------------------------------------------
def touching_pair(dynamics: str, safety: str = "min") -> World:
    """Two robots a hair inside the contact distance (``nextafter(2R + delta, 0)``), as rounding leaves them."""
    config = WorldConfig(robots=2, obstacles=0, dynamics=dynamics, safety=safety)
    world = World(config, num_envs=1, seed=0)
    world.reset()
    world.positions[0] = [[0.0, 0.0], [np.nextafter(config.contact_distance, 0.0), 0.0]]
    world.headings[0] = [np.pi, 0.0]
    world.velocities[:] = 0.0
    world.angular_velocities[:] = 0.0
    world.refresh()
    return world


def drive(world: World, velocity: np.ndarray, heading: np.ndarray | None = None) -> np.ndarray:
    """Actions of the world's own inverse law toward ``velocity`` ``(B, N, 2)`` (heading kept unless given)."""
    heading = world.headings if heading is None else heading
    return world.dynamics.inverse(world.headings, world.angular_velocities, world.velocities, velocity, heading)


@pytest.mark.parametrize("dynamics", sorted(DYNAMICS))
def test_a_touching_pair_may_always_move_apart(dynamics: str) -> None:
    world = touching_pair(dynamics)
    for _ in range(10):
        result = world.step(drive(world, np.array([[[0.0, 0.0], [0.3, 0.0]]])))
        assert not result.braked.any() and result.collisions.sum() == 0
    gap = np.linalg.norm(world.positions[0, 1] - world.positions[0, 0]) - world.config.contact_distance
    assert gap > 0.1  # it left


@pytest.mark.parametrize("dynamics", sorted(DYNAMICS))
def test_a_touching_pair_cannot_press_closer(dynamics: str) -> None:
    world = touching_pair(dynamics)
    start = np.linalg.norm(world.positions[0, 1] - world.positions[0, 0])
    for _ in range(30):
        result = world.step(drive(world, np.array([[[0.3, 0.0], [-0.3, 0.0]]])))
        assert result.collisions.sum() == 0
        assert np.linalg.norm(world.positions[0, 1] - world.positions[0, 0]) >= start - 1e-15


def test_contacts_count_below_the_shared_tolerance_only() -> None:
    """Gaps within ``CONTACT_TOLERANCE`` of the margin are touching; the projection inflates by the same amount."""
    import inspect

    from envs.collision import CONTACT_TOLERANCE, swept_contacts
    from envs.velocity_obstacle import disk_and_wall_obstacles, project_world

    pair = WorldConfig().contact_distance
    still = np.zeros((1, 2, 2))
    none = (np.zeros((1, 0, 2)), np.zeros((1, 0)), 0.05, 0.01, 1.0)
    for depth, counted in ((0.0, False), (1e-12, False), (0.5 * CONTACT_TOLERANCE, False), (2 * CONTACT_TOLERANCE, True)):
        positions = np.array([[[0.0, 0.0], [pair - depth, 0.0]]])
        assert swept_contacts(positions, still, *none).robot_robot[0, 0, 1] == counted
    for function in (project_world, disk_and_wall_obstacles):
        assert inspect.signature(function).parameters["inflation"].default == CONTACT_TOLERANCE
    # a contact lasts until the gap is back at the margin: wobbling within the tolerance is one contact
    deep, shallow, clear = (np.array([[[0.0, 0.0], [pair - depth, 0.0]]]) for depth in (2e-6, 5e-7, 0.0))
    first = swept_contacts(deep, still, *none)
    wobble = swept_contacts(shallow, still, *none, previous=first)
    assert wobble.robot_robot[0, 0, 1] and wobble.count(previous=first)[0] == 0
    again = swept_contacts(deep, still, *none, previous=wobble)
    assert again.count(previous=wobble)[0] == 0
    apart = swept_contacts(clear, still, *none, previous=again)
    assert not apart.robot_robot[0, 0, 1]
    assert swept_contacts(deep, still, *none, previous=apart).count(previous=apart)[0] == 1


def packed_world(dynamics: str, envs: int = 8, seed: int = 0) -> World:
    """16 robots in a hexagonal patch at the contact distance (rounding leaves some pairs a hair inside)."""
    config = WorldConfig(robots=16, obstacles=0, dynamics=dynamics, safety="min")
    world = World(config, num_envs=envs, seed=seed)
    world.reset()
    pair = config.contact_distance
    patch = np.array([[(j + 0.5 * (i % 2)) * pair, i * pair * np.sqrt(3) / 2] for i in range(4) for j in range(4)])
    patch -= patch.mean(axis=0)
    rng = np.random.default_rng(seed)
    for b in range(envs):
        angle = rng.uniform(0, 2 * np.pi)
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        world.positions[b] = patch @ rotation.T + rng.uniform(-0.3, 0.3, 2)
    world.velocities[:] = 0.0
    world.refresh()
    return world


def robot_gaps(world: World) -> np.ndarray:
    """Surface gaps beyond the margin of every robot pair ``(B, N, N)`` (inf on the diagonal)."""
    n = world.config.robots
    distance = np.linalg.norm(world.positions[:, :, None] - world.positions[:, None], axis=-1)
    return distance - world.config.contact_distance + np.where(np.eye(n, dtype=bool), np.inf, 0.0)


@pytest.mark.parametrize("dynamics", sorted(DYNAMICS))
@pytest.mark.slow
def test_packed_scene_ramming_counts_no_collision_and_freezes_no_pair(dynamics: str) -> None:
    world = packed_world(dynamics)
    assert robot_gaps(world).min() < 0  # rounding put some pairs a hair inside the contact distance
    rng = np.random.default_rng(1)
    collisions, deepest = 0, 0.0
    for _ in range(300):  # everyone rams the centre of the patch, with a random twist
        centre = world.positions.mean(axis=1, keepdims=True)
        inward = centre - world.positions
        inward *= world.config.max_speed / np.linalg.norm(inward, axis=-1, keepdims=True)
        collisions += int(world.step(drive(world, inward + rng.normal(0.0, 0.2, inward.shape))).collisions.sum())
        deepest = min(deepest, robot_gaps(world).min())
    assert collisions == 0
    assert deepest > -1e-12  # rounding only: pressing pairs do not creep inside
    for _ in range(20):  # then everyone is told to leave, radially: no pair may stay frozen in contact
        outward = 0.5 * (world.positions - world.positions.mean(axis=1, keepdims=True))
        collisions += int(world.step(drive(world, outward, np.arctan2(outward[..., 1], outward[..., 0]))).collisions.sum())
    assert collisions == 0
    assert robot_gaps(world).min() > 1e-3
