"""Robot models: each owns its inverse law; the double integrator; no model names in the planners."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from envs.config import WorldConfig
from envs.dynamics import DYNAMICS, make_dynamics
from envs.world import World
from tests.test_safety import adversarial_actions, run_audited

ROOT = Path(__file__).resolve().parents[1]


def random_state(rng: np.random.Generator, config: WorldConfig, shape=(4, 5)) -> tuple[np.ndarray, ...]:
    """Headings, angular velocities and velocities (speed <= max_speed) of ``shape`` robots."""
    heading = rng.uniform(-np.pi, np.pi, shape)
    omega = rng.uniform(-config.max_angular_speed, config.max_angular_speed, shape)
    direction = rng.uniform(-np.pi, np.pi, shape)
    speed = rng.uniform(0, config.max_speed, shape)
    return heading, omega, np.stack([speed * np.cos(direction), speed * np.sin(direction)], axis=-1)


@pytest.mark.parametrize("name", sorted(DYNAMICS))
def test_inverse_law_realises_the_desired_velocity_without_noise(name: str) -> None:
    config = WorldConfig(dynamics=name)
    model = make_dynamics(config)
    rng = np.random.default_rng(0)
    heading, omega, velocity = random_state(rng, config)
    desired = velocity + rng.uniform(-0.2, 0.2, velocity.shape)  # a change every model can make in one step
    desired *= np.minimum(1.0, config.max_speed / np.linalg.norm(desired, axis=-1))[..., None]
    target_heading = rng.uniform(-np.pi, np.pi, heading.shape)
    actions = model.inverse(heading, omega, velocity, desired, target_heading)
    assert actions.shape == heading.shape + (model.action_dim,) and np.all(np.abs(actions) <= 1.0)
    command = model.command(heading, omega, actions, np.zeros_like(actions), velocity)
    turn = model.turn(heading, omega, desired, target_heading)
    if model.omnidirectional:
        np.testing.assert_allclose(command.velocity, desired, atol=1e-12)
        assert command.direction is None and turn.direction is None
    else:  # the desired velocity's component along the predicted heading, which the world moves along
        np.testing.assert_allclose(command.direction, turn.direction, atol=1e-12)
        along = np.einsum("bni,bni->bn", desired, turn.direction)
        np.testing.assert_allclose(command.velocity, along[..., None] * turn.direction, atol=1e-12)
    np.testing.assert_allclose(command.heading, model.predict_heading(heading, omega, turn.torque), atol=1e-12)


@pytest.mark.parametrize("name", sorted(DYNAMICS))
def test_heading_law_settles_for_every_model(name: str) -> None:
    world = World(WorldConfig(dynamics=name, robots=2, obstacles=0, safety="none", force_noise_std=0.0), seed=0)
    world.reset()
    target = np.array([[2.5, -1.0]])
    for _ in range(40):
        world.step(world.dynamics.inverse(world.headings, world.angular_velocities, world.velocities,
                                          np.zeros((1, 2, 2)), target))
    np.testing.assert_allclose(world.headings, target, atol=1e-6)


def test_double_integrator_integrates_accelerations_and_clips_the_speed() -> None:
    world = World(WorldConfig(dynamics="double_integrator", robots=1, obstacles=0, safety="none",
                              force_noise_std=0.0), seed=0)
    world.reset()
    c = world.config
    gain = c.max_force / c.mass * c.dt
    velocity = np.zeros(2)
    for action in ([0.2, -0.1], [0.2, -0.1], [-0.5, 0.4], [0.0, 0.0]):
        start = world.positions[0, 0].copy()
        world.step(np.array([[[*action, 0.0]]]))
        velocity = velocity + gain * np.array(action)
        np.testing.assert_allclose(world.velocities[0, 0], velocity, atol=1e-15)
        np.testing.assert_allclose(world.positions[0, 0], start + velocity * c.dt, atol=1e-15)
    for _ in range(3):  # full acceleration along +x: the speed saturates at max_speed
        world.step(np.array([[[1.0, 0.0, 0.0]]]))
    assert np.isclose(np.linalg.norm(world.velocities[0, 0]), c.max_speed)


def test_double_integrator_rejects_configs_it_cannot_stop_in_one_step() -> None:
    with pytest.raises(ValueError, match="max_force.*stop"):
        WorldConfig(dynamics="double_integrator", max_force=2.0)
    WorldConfig(dynamics="holonomic", max_force=2.0)  # the other models accept it


@pytest.mark.parametrize("safety", ["min", "sigmoid"])
def test_double_integrator_only_realises_reachable_velocities(safety: str) -> None:
    """The safety layer clips projected velocities into the box of one step's accelerations."""
    world = World(WorldConfig(dynamics="double_integrator", robots=5, obstacles=4, safety=safety,
                              force_noise_std=0.0), num_envs=32, seed=3)
    world.reset()
    c = world.config
    gain = c.max_force / c.mass * c.dt
    rng = np.random.default_rng(4)
    projected = 0
    for _ in range(120):
        before = world.velocities.copy()
        result = world.step(adversarial_actions(world, rng))
        projected += int(result.projected.sum())
        assert np.abs(world.velocities - before).max() <= gain * (1 + 1e-12)
        assert np.linalg.norm(world.velocities, axis=-1).max() <= c.max_speed * (1 + 1e-12)
    assert projected > 100  # the layer was busy


@pytest.mark.slow
@pytest.mark.parametrize("robots,obstacles", [(3, 2), (5, 4)])
def test_double_integrator_with_min_safety_never_collides_under_random_actions(robots: int, obstacles: int) -> None:
    config = WorldConfig(robots=robots, obstacles=obstacles, dynamics="double_integrator", safety="min")
    audited, counted = run_audited(config, 11 * robots + obstacles, "random", steps=config.episode_length)
    assert audited == 0 and counted == 0
    unsafe_audited, unsafe_counted = run_audited(config.replace(safety="none"), 11 * robots + obstacles, "random", 60)
    assert unsafe_audited > 0 and unsafe_counted > 0


@pytest.mark.slow
@pytest.mark.parametrize("safety", ["min", "sigmoid"])
def test_double_integrator_adversarial_actions_never_collide(safety: str) -> None:
    config = WorldConfig(robots=5, obstacles=4, dynamics="double_integrator", safety=safety)
    audited, counted = run_audited(config, 7, "adversarial", steps=80)
    assert audited == 0 and counted == 0


def test_planners_hold_no_model_names() -> None:
    """The planners drive every model through ``Dynamics``: no comparison with a model's name."""
    names = set(DYNAMICS)
    found = []
    for path in sorted((ROOT / "planners").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Compare):
                for operand in [node.left, *node.comparators]:
                    if isinstance(operand, ast.Constant) and operand.value in names:
                        found.append(f"{path.name}:{node.lineno}")
    assert not found, f"model names compared in planners: {found}"
