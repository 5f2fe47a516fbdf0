"""The GAP baseline as a policy (planners/gap_policy.py) and the trajectory tracker, in the world with safety "none"."""

from __future__ import annotations

import time

import numpy as np
import pytest

from envs.config import WorldConfig
from envs.scenario import Scenario
from envs.world import World
from planners.gap_policy import GapPolicy
from planners.tracking import TrajectoryTracker
from planners.trajectory import PiecewiseLinearTrajectory
from tests.test_rvo import make_world, run_episodes
from toolkit.policy import make_policy


def test_registered_and_safe_on_its_own() -> None:
    policy = make_policy("gap")
    assert isinstance(policy, GapPolicy) and policy.safety == "none"
    with pytest.raises(TypeError):
        GapPolicy(max_speed=1.0)  # comes from the world
    with pytest.raises(ValueError):
        GapPolicy(backend="grid")


def test_holonomic_episodes_are_collision_free_and_succeed() -> None:
    world = make_world(48, seed=11, robots=3, obstacles=3)
    policy = make_policy("gap")
    outcome = run_episodes(world, policy, np.arange(48), audit_envs=10)
    assert policy.failures() == [None] * 48
    assert np.all(policy.planning_time_s > 0) and policy.planning_time_s.max() < 1.0
    assert outcome["collisions"].sum() == 0 and outcome["audited"] == 0
    assert outcome["success"].all()


@pytest.mark.slow
def test_crowded_and_ompl_episodes_are_collision_free() -> None:
    world = make_world(12, seed=12, robots=8, obstacles=4)
    outcome = run_episodes(world, make_policy("gap"), np.arange(12))
    assert outcome["collisions"].sum() == 0 and outcome["success"].mean() >= 0.9
    world = make_world(6, seed=13, robots=3, obstacles=3)
    policy = make_policy("gap", backend="ompl", ompl_time_limit=0.2)
    outcome = run_episodes(world, policy, np.arange(6))
    assert outcome["collisions"].sum() == 0
    assert outcome["success"][[f is None for f in policy.failures()]].all()


def test_unicycle_episodes_rotate_then_move_without_collisions() -> None:
    world = make_world(24, seed=14, robots=3, obstacles=3, dynamics="unicycle")
    outcome = run_episodes(world, make_policy("gap"), np.arange(24), audit_envs=4)
    assert outcome["collisions"].sum() == 0 and outcome["audited"] == 0
    assert outcome["success"].all()


def test_double_integrator_episodes_are_collision_free_and_succeed() -> None:
    world = make_world(24, seed=15, robots=5, obstacles=4, dynamics="double_integrator")
    policy = make_policy("gap")
    outcome = run_episodes(world, policy, np.arange(24), audit_envs=6)
    assert policy.failures() == [None] * 24
    assert outcome["collisions"].sum() == 0 and outcome["audited"] == 0
    assert outcome["success"].all()


def enclosed_goal() -> Scenario:
    ring = 0.5 + 0.25 * np.column_stack([np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4)])
    return Scenario.from_dict({"starts": [[-0.5, -0.5], [-0.5, 0.5]], "goals": [[0.5, 0.5, 0.0], [0.0, -0.6, 0.0]],
                               "obstacles": [[x, y, 0.12] for x, y in ring]})


def test_enclosed_goal_is_reported_fast_and_robots_stay_put() -> None:
    world = World(WorldConfig(robots=2, obstacles=8, safety="none"), num_envs=1, seed=0)
    with pytest.raises(ValueError, match="walled in"):  # the world refuses such a hand-written scenario ...
        world.reset(scenarios=enclosed_goal())
    world.reset()
    scenario = enclosed_goal()  # ... so it is written into the state directly: the planner must cope anyway
    world.positions[:], world.goals[:] = scenario.starts, scenario.goals
    world.obstacle_centres[:], world.obstacle_radii[:] = scenario.obstacle_centres, scenario.obstacle_radii
    world.headings[:] = scenario.start_headings
    world.refresh()
    start = world.positions.copy()
    policy = make_policy("gap")
    begin = time.perf_counter()
    policy.reset(world, np.array([0]))
    assert time.perf_counter() - begin < 1.0
    (failure,) = policy.failures()
    assert failure is not None and "goal 0 is reached by no robot" in failure
    for _ in range(50):
        result = world.step(policy.act(world))
        assert result.collisions.sum() == 0
    assert np.abs(world.positions - start).max() < 0.005  # holding against the actuator noise


def test_same_seeds_same_actions() -> None:
    first = run_episodes(make_world(4, seed=15, robots=4, obstacles=3), make_policy("gap"), np.arange(4))
    second = run_episodes(make_world(4, seed=15, robots=4, obstacles=3), make_policy("gap"), np.arange(4))
    np.testing.assert_array_equal(first["actions"], second["actions"])


def test_tracker_reproduces_the_plan_at_every_step_without_noise() -> None:
    # An L-shaped path with collinear waypoints, started late, next to a straight one: the clock
    # stops at the corner and the start, so the executed step ends lie on the plan.
    config = WorldConfig(robots=2, obstacles=0, safety="none", force_noise_std=0.0)
    world = World(config, num_envs=1, seed=0)
    world.reset(scenarios=Scenario.from_dict({"starts": [[-0.5, 0.0], [0.5, -0.5]],
                                              "goals": [[-0.1, 0.33, 0.0], [0.5, 0.5, 1.0]], "obstacles": []}))
    plan = [PiecewiseLinearTrajectory(np.array([[-0.5, 0.0], [-0.3, 0.0], [-0.1, 0.0], [-0.1, 0.33]]), 0.45, 0.27),
            PiecewiseLinearTrajectory(np.array([[0.5, -0.5], [0.5, 0.5]]), 0.45)]
    tracker = TrajectoryTracker(world, [plan], np.array([[0.0, 1.0]]))
    assert set(np.round(tracker.breakpoints[0][np.isfinite(tracker.breakpoints[0])], 9)) == {
        round(t, 9) for t in (0.0, 0.27, 0.27 + 0.4 / 0.45, 0.27 + 0.73 / 0.45, 1.0 / 0.45)}  # not the collinear one
    for _ in range(60):
        world.step(tracker.act(world))
        np.testing.assert_allclose(world.positions[0], tracker.positions_at(tracker.clock)[0], atol=1e-9)
    np.testing.assert_allclose(world.positions[0], [[-0.1, 0.33], [0.5, 0.5]], atol=1e-9)
