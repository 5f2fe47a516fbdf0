"""The RVO baseline (planners/rvo.py) in the world with safety "none": collisions, success, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from envs.config import WorldConfig
from envs.dynamics import make_dynamics
from envs.scenario import Scenario
from envs.world import World
from planners.rvo import RVOPolicy, emergency_brake
from tests.audit import SweptAudit
from toolkit.policy import make_policy


def run_episodes(world: World, policy, seeds: np.ndarray, audit_envs: int = 0) -> dict:
    """Run one episode per environment; counts only what happens before each episode's success."""
    policy.reset(world, seeds)
    c = world.config
    audit = SweptAudit(c.robot_radius, c.collision_margin, c.bound)
    done = np.zeros(world.num_envs, dtype=bool)
    arrival = np.full(world.num_envs, -1)
    collisions = np.zeros(world.num_envs, dtype=np.int64)
    audited = 0
    actions = []
    for step in range(c.episode_length):
        before = world.positions.copy()
        action = policy.act(world)
        actions.append(action)
        result = world.step(action)
        collisions += np.where(done, 0, result.collisions)
        if audit_envs:  # the first audit_envs environments, until each one's success
            hits = audit.step_batch(before[:audit_envs], world.positions[:audit_envs],
                                    world.obstacle_centres[:audit_envs], world.obstacle_radii[:audit_envs])
            audited += int(hits[~done[:audit_envs]].sum())
        arrival[result.success & ~done] = step + 1
        done |= result.success
        if done.all():
            break
    return {"success": done, "arrival": arrival, "collisions": collisions, "actions": np.array(actions),
            "audited": audited}


def make_world(envs: int, seed: int, **config) -> World:
    world = World(WorldConfig(safety="none", **config), num_envs=envs, seed=seed)
    world.reset()
    return world


def test_registered_and_safe_on_its_own() -> None:
    policy = make_policy("rvo")
    assert isinstance(policy, RVOPolicy) and policy.safety == "none"
    with pytest.raises(ValueError):
        RVOPolicy(duplicates="sometimes")
    with pytest.raises(ValueError):
        RVOPolicy(assignment="telepathy")


def test_holonomic_episodes_are_collision_free_and_succeed() -> None:
    world = make_world(96, seed=1, robots=3, obstacles=3)
    outcome = run_episodes(world, make_policy("rvo"), np.arange(96), audit_envs=12)
    assert outcome["collisions"].sum() == 0 and outcome["audited"] == 0
    assert outcome["success"].mean() >= 0.97
    assert outcome["arrival"][outcome["success"]].mean() * world.config.dt < 6.0


def test_crowded_holonomic_episodes_are_collision_free() -> None:
    world = make_world(24, seed=2, robots=10, obstacles=4)
    outcome = run_episodes(world, make_policy("rvo"), np.arange(24))
    assert outcome["collisions"].sum() == 0
    assert outcome["success"].mean() >= 0.9


def test_unicycle_episodes_are_collision_free_and_succeed() -> None:
    world = make_world(48, seed=3, robots=3, obstacles=3, dynamics="unicycle")
    outcome = run_episodes(world, make_policy("rvo"), np.arange(48), audit_envs=6)
    assert outcome["collisions"].sum() == 0 and outcome["audited"] == 0
    assert outcome["success"].mean() >= 0.95


@pytest.mark.slow
def test_double_integrator_episodes_are_collision_free_and_succeed() -> None:
    for robots, obstacles in ((3, 3), (8, 4)):
        world = make_world(32, seed=5, robots=robots, obstacles=obstacles, dynamics="double_integrator")
        outcome = run_episodes(world, make_policy("rvo"), np.arange(32), audit_envs=6)
        assert outcome["collisions"].sum() == 0 and outcome["audited"] == 0
        assert outcome["success"].mean() >= 0.95


def test_same_seeds_same_actions() -> None:
    first = run_episodes(make_world(6, seed=4), make_policy("rvo"), np.arange(6) + 10)
    second = run_episodes(make_world(6, seed=4), make_policy("rvo"), np.arange(6) + 10)
    np.testing.assert_array_equal(first["actions"], second["actions"])
    policy = make_policy("rvo")
    world = make_world(6, seed=4)
    policy.reset(world, np.arange(6) + 10)
    other = make_policy("rvo")
    other.reset(world, np.arange(6) + 11)
    assert not np.array_equal(policy.preferred_velocities(world), other.preferred_velocities(world))
    assert np.abs(policy.preferred_velocities(world) - other.preferred_velocities(world)).max() <= 2.0 * 1e-3 + 1e-12


def two_robots_one_goal() -> Scenario:
    """Both robots start nearer goal 0 than goal 1."""
    return Scenario.from_dict({"starts": [[-0.2, 0.0], [0.2, 0.0]], "goals": [[0.0, 0.3, 0.0], [0.0, -0.9, 1.0]],
                               "obstacles": []})


def test_duplicate_goals_are_resolved_or_kept_as_asked() -> None:
    world = World(WorldConfig(robots=2, obstacles=0, safety="none"), num_envs=1, seed=0)
    world.reset(scenarios=two_robots_one_goal())
    kept = RVOPolicy(duplicates="keep")
    kept.reset(world, np.array([0]))
    assert kept.assignment[0].tolist() == [0, 0]
    outcome = run_episodes(world, RVOPolicy(), np.array([0]))
    assert outcome["success"].all() and outcome["collisions"].sum() == 0
    world.reset(scenarios=two_robots_one_goal())
    outcome = run_episodes(world, RVOPolicy(duplicates="keep"), np.array([0]))
    assert not outcome["success"].any() and outcome["collisions"].sum() == 0  # one robot hovers by the other's goal


def test_symmetric_swap_without_noise_completes() -> None:
    # Four robots swap corners of a square through its centre, no actuator noise: exact symmetry.
    config = WorldConfig(robots=4, obstacles=0, safety="none", force_noise_std=0.0)
    corners = [[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]]
    world = World(config, num_envs=1, seed=0)
    world.reset(scenarios=Scenario.from_dict({"starts": corners,
                                              "goals": [[-x, -y, 0.0] for x, y in corners], "obstacles": []}))
    outcome = run_episodes(world, RVOPolicy(assignment="min_sum"), np.array([0]))
    assert outcome["success"].all() and outcome["collisions"].sum() == 0


def test_emergency_brake_stops_only_approaching_robots() -> None:
    positions = np.array([[[0.0, 0.0], [0.13, 0.0], [0.5, 0.5]]])
    velocities = np.array([[[0.2, 0.0], [0.0, 0.0], [0.3, 0.0]]])
    args = (np.zeros((1, 0, 2)), np.zeros((1, 0)), 0.05, 0.01, 1.0, 0.1, 0.002)
    braked, stopped = emergency_brake(positions, velocities, *args)
    assert stopped.tolist() == [[True, False, False]] and np.all(braked[0, 0] == 0)
    inside = np.array([[[0.0, 0.0], [0.105, 0.0], [0.5, 0.5]]])  # already within the margin: may separate
    _, stopped = emergency_brake(inside, np.array([[[-0.2, 0.0], [0.0, 0.0], [0.0, 0.0]]]), *args)
    assert not stopped.any()


def test_heading_law_settles_within_the_torque_limit() -> None:
    config = WorldConfig()
    model = make_dynamics(config)
    heading, omega = np.array([0.0, 0.0]), np.array([0.0, 2.0])
    target = np.array([2.5, -1.0])
    errors = []
    for _ in range(40):
        torque = model.heading_torque(heading, omega, target)
        assert np.all(np.abs(torque) <= 1.0)
        new_heading = model.predict_heading(heading, omega, torque)
        omega = np.clip(omega + torque * config.max_torque / config.inertia * config.dt, -config.max_angular_speed,
                        config.max_angular_speed)
        heading = new_heading
        errors.append(np.abs((target - heading + np.pi) % (2 * np.pi) - np.pi))
    errors = np.array(errors)
    assert errors[-1].max() < 1e-6 and errors[-10:].max() < 1e-6


def test_unicycle_rvo_survives_a_segment_with_only_hard_constraints() -> None:
    """Regression: ``solve_on_segment`` reduced an empty set of soft lines (a row infeasible with only hard
    obstacle/wall lines) and raised; the first episodes of ``evaluate.compare --methods rvo --dynamics
    unicycle`` hit it."""
    from evaluate.compare import main as compare_main

    report = compare_main(["--methods", "rvo", "--dynamics", "unicycle", "--episodes", "2", "--workers", "1",
                           "--no-progress"])
    assert report["methods"]["rvo"]["collisions"] == 0
