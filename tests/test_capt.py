"""CAPT: synchronized straight lines after a min-sum-squared assignment keep robots 2R apart."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planners.assignment import euclidean_cost, min_sum
from planners.capt import CaptConfig, plan_capt, separation_ok, synchronized_trajectories
from planners.trajectory import min_separation, positions_at

ROBOT_RADIUS = CaptConfig().world.robot_radius
CAPT_SPACING = 2.0 * np.sqrt(2.0) * ROBOT_RADIUS
NO_OBSTACLES = (np.empty((0, 2)), np.empty(0))


def spaced_points(rng: np.random.Generator, count: int, half_width: float) -> np.ndarray:
    """(count, 2) points in [-half_width, half_width]^2, pairwise just over the CAPT spacing."""
    points: list[np.ndarray] = []
    while len(points) < count:
        candidate = rng.uniform(-half_width, half_width, size=2)
        if all(np.linalg.norm(candidate - p) > CAPT_SPACING + 1e-3 for p in points):
            points.append(candidate)
    return np.array(points)


def min_pairwise_separation(trajectories: tuple) -> float:
    return min(min_separation(a, b).distance for a, b in itertools.combinations(trajectories, 2))


@pytest.mark.slow
def test_separated_scenes_keep_two_radii_apart() -> None:
    rng = np.random.default_rng(0)
    for trial in range(200):
        n_robots = 2 + trial % 7
        # Crowded boxes so that the guarantee is actually exercised.
        starts = spaced_points(rng, n_robots, 0.3)
        goals = np.column_stack([spaced_points(rng, n_robots, 0.3) + rng.uniform(-0.2, 0.2, 2), np.zeros(n_robots)])
        plan = plan_capt(starts, goals, *NO_OBSTACLES)
        assert plan.failure is None and plan.guaranteed_collision_free
        assert min_pairwise_separation(plan.trajectories) >= 2.0 * ROBOT_RADIUS - 1e-12
        times = np.linspace(0.0, plan.duration, 400)
        positions = positions_at(plan.trajectories, times)
        gaps = np.linalg.norm(positions[:, :, None, :] - positions[:, None, :, :], axis=-1)
        gaps[:, np.arange(n_robots), np.arange(n_robots)] = np.inf
        assert gaps.min() >= 2.0 * ROBOT_RADIUS - 1e-12


def test_trajectories_are_synchronized_straight_lines() -> None:
    rng = np.random.default_rng(1)
    starts, goals = spaced_points(rng, 5, 0.8), spaced_points(rng, 5, 0.8)
    plan = plan_capt(starts, goals, *NO_OBSTACLES, CaptConfig(max_speed=0.4))
    distances = np.linalg.norm(goals[plan.assignment] - starts, axis=1)
    assert plan.duration == pytest.approx(distances.max() / 0.4)
    for robot, trajectory in enumerate(plan.trajectories):
        assert trajectory.waypoints.shape == (2, 2)
        assert trajectory.duration == pytest.approx(plan.duration)
        assert trajectory.speed <= 0.4 + 1e-12
        np.testing.assert_allclose(trajectory.position(plan.duration / 2), (starts[robot] + goals[plan.assignment[robot]]) / 2)


def test_unsquared_min_sum_assignment_can_collide() -> None:
    # Collinear robots; nudging the far goal off the line makes the long-plus-short (crossing)
    # pairing the strict min-sum optimum, and with one time scaling robot 0 runs through robot 1.
    starts = np.array([[0.0, 0.0], [0.3, 0.0]])
    goals = np.array([[0.6, 0.0], [0.9, 0.05]])
    assert separation_ok(starts, goals, ROBOT_RADIUS)
    crossing = min_sum(euclidean_cost(starts, goals))
    assert crossing.tolist() == [1, 0]
    assert min_pairwise_separation(synchronized_trajectories(starts, goals[crossing], 0.5)) < 2.0 * ROBOT_RADIUS
    capt = plan_capt(starts, goals, *NO_OBSTACLES)
    assert capt.assignment.tolist() == [0, 1]
    assert min_pairwise_separation(capt.trajectories) >= 2.0 * ROBOT_RADIUS


def test_obstacles_make_capt_not_applicable() -> None:
    plan = plan_capt(np.zeros((1, 2)), np.ones((1, 3)), np.zeros((1, 2)), np.array([0.12]))
    assert plan.trajectories is None and "not applicable" in plan.failure and "1 obstacles" in plan.failure


def test_separation_condition_is_strict() -> None:
    tight = np.array([[0.0, 0.0], [CAPT_SPACING, 0.0]])
    loose = np.array([[0.0, 0.0], [CAPT_SPACING + 1e-9, 0.0]])
    assert not separation_ok(tight, loose, ROBOT_RADIUS)
    assert separation_ok(loose, loose, ROBOT_RADIUS)
    plan = plan_capt(tight, loose, *NO_OBSTACLES)
    assert plan.failure is None and not plan.guaranteed_collision_free


# --- the CAPT policy in the world -----------------------------------------------------------------


def test_capt_policy_tracks_synchronized_lines_in_obstacle_free_worlds() -> None:
    from planners.capt import CaptPolicy
    from tests.test_rvo import make_world, run_episodes
    from toolkit.policy import make_policy

    for dynamics in ("holonomic", "unicycle", "double_integrator"):
        world = make_world(24, seed=21, robots=3, obstacles=0, dynamics=dynamics)
        policy = make_policy("capt")
        assert isinstance(policy, CaptPolicy) and policy.safety == "none"
        outcome = run_episodes(world, policy, np.arange(24), audit_envs=4)
        assert policy.failures() == [None] * 24
        assert outcome["success"].all()
        assert outcome["collisions"].sum() == outcome["audited"] == 0  # these scenes; CAPT only promises 2R


def test_capt_policy_reports_obstacles_as_not_applicable_and_holds() -> None:
    from tests.test_rvo import make_world
    from toolkit.policy import make_policy

    world = make_world(3, seed=22, robots=3, obstacles=2)
    policy = make_policy("capt")
    policy.reset(world, np.arange(3))
    assert all("not applicable" in failure for failure in policy.failures())
    start = world.positions.copy()
    for _ in range(20):
        world.step(policy.act(world))
    assert np.abs(world.positions - start).max() < 0.005
