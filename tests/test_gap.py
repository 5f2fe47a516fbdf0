"""GAP baseline, its lattice and trajectory helpers: hand-made scenes and seeded random scenes."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from planners.gap import (
    GapConfig,
    GapPlan,
    PrecedenceCycleError,
    least_start_offset,
    plan_gap,
    precedence_constraints,
    random_priority_order,
)
from envs.config import WorldConfig
from planners.lattice import Lattice, LatticeConfig, Workspace
from planners.trajectory import PiecewiseLinearTrajectory, min_separation, positions_at

WORLD = WorldConfig()
R, DELTA, OBSTACLE_RADIUS = WORLD.robot_radius, WORLD.collision_margin, 0.12
COLLISION_DISTANCE = 2 * R + DELTA
SCENE_SPACING = COLLISION_DISTANCE + 0.02
NO_OBSTACLES = (np.empty((0, 2)), np.empty(0))


def random_scene(rng: np.random.Generator, n_robots: int, n_obstacles: int) -> tuple[np.ndarray, ...]:
    """Starts (N, 2), goals (N, 3), obstacle centres (K, 2), radii (K,) laid out like the env's scenarios."""
    while True:
        centres = rng.uniform(-0.7, 0.7, size=(n_obstacles, 2))
        points: list[np.ndarray] = []
        for _ in range(3000):
            candidate = rng.uniform(-0.92, 0.92, size=2)
            clear_of_obstacles = np.all(np.linalg.norm(centres - candidate, axis=1) >= R + OBSTACLE_RADIUS + DELTA + 0.02)
            if clear_of_obstacles and all(np.linalg.norm(candidate - p) >= SCENE_SPACING for p in points):
                points.append(candidate)
                if len(points) == 2 * n_robots:
                    starts, goal_xy = np.array(points[:n_robots]), np.array(points[n_robots:])
                    goals = np.column_stack([goal_xy, rng.uniform(-np.pi, np.pi, n_robots)])
                    return starts, goals, centres, np.full(n_obstacles, OBSTACLE_RADIUS)


def dense_min_robot_distance(trajectories: tuple[PiecewiseLinearTrajectory, ...], step: float = 2e-3) -> float:
    """Smallest pairwise centre distance (m) sampled every ``step`` seconds (independent of min_separation)."""
    times = np.arange(0.0, max(t.end_time for t in trajectories) + 0.5, step)
    positions = positions_at(trajectories, times)
    gaps = np.linalg.norm(positions[:, :, None, :] - positions[:, None, :, :], axis=-1)
    gaps[:, np.arange(len(trajectories)), np.arange(len(trajectories))] = np.inf
    return float(gaps.min())


def dense_path_points(path: np.ndarray, spacing: float = 2e-3) -> np.ndarray:
    """(Q, 2) points every ``spacing`` metres along a polyline (P, 2)."""
    pieces = [np.linspace(a, b, max(2, int(np.ceil(np.linalg.norm(b - a) / spacing)) + 1)) for a, b in zip(path[:-1], path[1:])]
    return np.vstack(pieces)


def assert_plan_is_safe(plan: GapPlan, starts: np.ndarray, goals: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> None:
    """Robots reach their assigned goals, stay clear of obstacles/walls and of each other at all times."""
    assert plan.success, plan.failure
    assert sorted(plan.assignment.tolist()) == list(range(len(starts)))
    assert sorted(plan.priority.tolist()) == list(range(len(starts)))
    for robot, trajectory in enumerate(plan.trajectories):
        np.testing.assert_array_equal(trajectory.waypoints[0], starts[robot])
        np.testing.assert_array_equal(trajectory.waypoints[-1], goals[plan.assignment[robot], :2])
        assert trajectory.start_time == plan.start_offsets[robot] >= 0.0
        points = dense_path_points(trajectory.waypoints)
        assert np.all(np.abs(points) <= WORLD.bound - R - DELTA + 1e-12)
        if len(centres):
            obstacle_gaps = np.linalg.norm(points[:, None, :] - centres[None], axis=-1) - radii
            assert obstacle_gaps.min() >= R + DELTA - 1e-9
    exact = min(min_separation(a, b).distance for a, b in itertools.combinations(plan.trajectories, 2))
    assert exact >= GapConfig().safety_distance - 1e-9
    assert dense_min_robot_distance(plan.trajectories) >= max(COLLISION_DISTANCE, exact - 1e-12)


# --- trajectories -------------------------------------------------------------------------


def test_trajectory_waits_moves_at_speed_and_parks() -> None:
    trajectory = PiecewiseLinearTrajectory(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 0.5]]), 0.5, start_time=2.0)
    assert trajectory.waypoints.shape == (3, 2) and trajectory.length == pytest.approx(1.5)
    assert trajectory.duration == pytest.approx(3.0) and trajectory.end_time == pytest.approx(5.0)
    np.testing.assert_allclose(trajectory.position(-1.0), [0.0, 0.0])
    np.testing.assert_allclose(trajectory.position(np.array([2.0, 3.0, 4.0, 4.5, 100.0])),
                               [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.0, 0.25], [1.0, 0.5]])
    assert trajectory.position(np.array([1.0])).shape == (1, 2)
    np.testing.assert_allclose(trajectory.delayed(0.0).position(1.0), [0.5, 0.0])


def test_trajectory_rejects_malformed_input() -> None:
    for waypoints, speed in [(np.zeros((0, 2)), 1.0), (np.zeros((2, 3)), 1.0), (np.zeros((2, 2)), 0.0)]:
        with pytest.raises(ValueError):
            PiecewiseLinearTrajectory(waypoints, speed)


def test_exact_separation_matches_dense_sampling() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        a, b = (
            PiecewiseLinearTrajectory(rng.uniform(-1, 1, size=(int(rng.integers(1, 5)), 2)), rng.uniform(0.2, 1.0), rng.uniform(0, 2))
            for _ in range(2)
        )
        separation = min_separation(a, b)
        times = np.linspace(-1.0, max(a.end_time, b.end_time) + 1.0, 20001)
        sampled = np.linalg.norm(a.position(times) - b.position(times), axis=1)
        assert separation.distance <= sampled.min() + 1e-12
        assert separation.distance >= sampled.min() - 2e-3  # sampling resolution * relative speed
        np.testing.assert_allclose(np.linalg.norm(a.position(separation.time) - b.position(separation.time)), separation.distance)


def test_exact_separation_catches_head_on_pass_between_samples() -> None:
    a = PiecewiseLinearTrajectory(np.array([[-1.0, 0.0], [1.0, 0.0]]), 1.0)
    b = PiecewiseLinearTrajectory(np.array([[1.0, 0.001], [-1.0, 0.001]]), 1.0)
    separation = min_separation(a, b)
    assert separation.distance == pytest.approx(0.001) and separation.time == pytest.approx(1.0)


# --- lattice ------------------------------------------------------------------------------


def test_lattice_nodes_and_edges_are_clear() -> None:
    workspace = Workspace(np.array([[0.0, 0.0], [0.33, -0.41]]), np.array([0.12, 0.2]), WORLD)
    lattice = Lattice(workspace)
    assert len(lattice.node_positions) > 0
    np.testing.assert_allclose(lattice.node_positions / 0.1, np.round(lattice.node_positions / 0.1), atol=1e-9)
    assert np.all(np.abs(lattice.node_positions) <= WORLD.bound - R - DELTA)
    rejected = np.array([[0.1, 0.1], [0.0, 0.9 + 0.1]])  # inside the inflated obstacle, beyond the wall
    assert not workspace.points_clear(rejected).any()
    # A segment between two clear points can still clip an obstacle: the check must see it.
    assert workspace.points_clear(np.array([[-0.2, 0.0], [0.2, 0.0]])).all()
    assert not workspace.segments_clear(np.array([[-0.2, 0.0]]), np.array([[0.2, 0.0]]))[0]
    assert workspace.segments_clear(np.array([[-0.2, 0.2]]), np.array([[0.2, 0.2]]))[0]


def test_lattice_costs_equal_path_lengths_and_paths_are_exact() -> None:
    centres, radii = np.array([[0.0, 0.0], [-0.5, 0.5]]), np.array([0.12, 0.12])
    lattice = Lattice(Workspace(centres, radii, WORLD))
    starts = np.array([[-0.61, 0.03], [0.55, -0.47], [0.02, 0.63]])
    goals = np.array([[0.6, 0.04, 1.0], [-0.47, -0.52, 0.0], [0.01, -0.64, 2.0]])
    search = lattice.search(starts, goals)
    np.testing.assert_array_equal(search.costs, lattice.cost_matrix(starts, goals))
    workspace = Workspace(centres, radii, WORLD)
    for i, j in itertools.product(range(3), range(3)):
        path = search.path(i, j)
        np.testing.assert_array_equal(path[0], starts[i])
        np.testing.assert_array_equal(path[-1], goals[j, :2])
        assert workspace.segments_clear(path[:-1], path[1:]).all()
        assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == pytest.approx(search.costs[i, j])
        assert search.costs[i, j] >= np.linalg.norm(starts[i] - goals[j, :2]) - 1e-12
    np.testing.assert_array_equal(lattice.path(starts[0], goals[0]), search.path(0, 0))


def test_lattice_goes_around_obstacles() -> None:
    lattice = Lattice(Workspace(np.array([[0.0, 0.0]]), np.array([0.3]), WORLD))
    path = lattice.path(np.array([-0.7, 0.0]), np.array([0.7, 0.0]))
    assert np.abs(path[:, 1]).max() >= 0.3 + R + DELTA - 0.1
    assert 1.4 < np.linalg.norm(np.diff(path, axis=0), axis=1).sum() < 1.4 * 1.4


def test_lattice_reports_unreachable_with_reason() -> None:
    ring = 0.5 + 0.25 * np.column_stack([np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4)])
    lattice = Lattice(Workspace(ring, np.full(8, 0.12), WORLD))
    search = lattice.search(np.array([[-0.5, -0.5], [0.0, 0.0]]), np.array([[0.5, 0.5, 0.0], [0.2, -0.5, 0.0]]))
    assert np.isinf(search.costs[:, 0]).all() and np.isfinite(search.costs[:, 1]).all()
    assert "no collision-free lattice path" in search.unreachable_reason(0, 0)
    assert search.unreachable_reason(0, 1) is None
    with pytest.raises(ValueError, match="no collision-free lattice path"):
        search.path(1, 0)
    blocked = lattice.search(np.array([[0.5 + 0.25, 0.5]]), np.array([[0.0, 0.0, 0.0]]))
    assert "in collision" in blocked.unreachable_reason(0, 0)


def test_planners_share_the_world_config() -> None:
    import planners.lattice

    assert not hasattr(planners.lattice, "WorldConfig") or planners.lattice.WorldConfig is WorldConfig
    world = WorldConfig(robot_radius=0.04, collision_margin=0.02, bound=0.8)
    assert GapConfig(world=world).safety_distance == pytest.approx(world.contact_distance + GapConfig().extra_clearance)
    workspace = Workspace(np.array([[0.0, 0.0]]), np.array([0.1]), world, clearance=0.01)
    np.testing.assert_allclose(workspace.inflated_radii, [0.1 + 0.04 + 0.02 + 0.01])
    assert workspace.wall_limit == pytest.approx(0.8 - 0.04 - 0.02 - 0.01)
    with pytest.raises(ValueError, match="clearance"):
        Workspace(np.zeros((0, 2)), np.zeros(0), world, clearance=-0.1)


def test_obstacle_clearance_keeps_paths_further_away() -> None:
    centres, radii = np.array([[0.0, 0.02]]), np.array([0.12])
    starts, goals = np.array([[-0.6, 0.0]]), np.array([[0.6, 0.0, 0.0]])
    for clearance in (0.0, 0.015):
        plan = plan_gap(starts, goals, centres, radii, GapConfig(obstacle_clearance=clearance), np.random.default_rng(0))
        assert plan.success
        points = dense_path_points(plan.trajectories[0].waypoints)
        gap = (np.linalg.norm(points - centres[0], axis=1) - radii[0]).min()
        assert gap >= R + DELTA + clearance - 1e-9


def test_lattice_resolution_is_configurable() -> None:
    workspace = Workspace(*NO_OBSTACLES, WORLD)
    coarse, fine = Lattice(workspace, LatticeConfig(resolution=0.2)), Lattice(workspace, LatticeConfig(resolution=0.05))
    assert len(coarse.node_positions) == 9**2 and len(fine.node_positions) == 37**2


# --- precedence and offsets ---------------------------------------------------------------


def test_random_priority_order_respects_precedence_and_varies() -> None:
    before = np.zeros((5, 5), dtype=bool)
    before[0, 1] = before[1, 2] = before[3, 2] = True
    orders = {tuple(random_priority_order(before, np.random.default_rng(seed))) for seed in range(50)}
    assert len(orders) > 3
    for order in orders:
        rank = {robot: position for position, robot in enumerate(order)}
        assert rank[0] < rank[1] < rank[2] and rank[3] < rank[2]
    before[2, 0] = True
    with pytest.raises(PrecedenceCycleError) as error:
        random_priority_order(before, np.random.default_rng(0))
    assert {0, 1, 2} <= set(error.value.robots) and 4 not in error.value.robots


def test_precedence_constraints_from_paths() -> None:
    # Robot 0 drives past robot 1's start and ends beyond it; robot 1 heads elsewhere.
    starts = np.array([[-0.6, 0.0], [0.0, 0.0]])
    goals = np.array([[0.6, 0.0], [0.0, 0.6]])
    paths = [np.array([starts[0], goals[0]]), np.array([starts[1], goals[1]])]
    before = precedence_constraints(paths, starts, goals, 0.115)
    assert before.tolist() == [[False, False], [True, False]]


@pytest.mark.slow
def test_least_start_offset_is_minimal() -> None:
    # Crossing paths that meet at the origin at the same time: the follower has to wait.
    leader = PiecewiseLinearTrajectory(np.array([[-0.6, 0.0], [0.6, 0.0]]), 0.5)
    follower = PiecewiseLinearTrajectory(np.array([[0.0, -0.6], [0.0, 0.6]]), 0.5)
    offset = least_start_offset(follower, [leader], 0.115, tolerance=1e-4)
    assert 0.0 < offset < leader.end_time
    assert min_separation(follower.delayed(offset), leader).distance >= 0.115
    grid = np.arange(0.0, offset - 2e-4, 1e-4)
    assert all(min_separation(follower.delayed(o), leader).distance < 0.115 for o in grid)
    # Closed form: delayed by tau, the closest approach of these two crossing robots is 0.5 * tau / sqrt(2).
    assert offset == pytest.approx(0.115 * np.sqrt(2.0) / 0.5, abs=2e-4)
    assert least_start_offset(follower, [], 0.115, 1e-3) == 0.0


# --- hand-made scenes ---------------------------------------------------------------------

DOOR_WALL = np.array([[0.0, y] for y in (0.25, 0.45, 0.65, 0.85, -0.25, -0.45, -0.65, -0.85)])


@pytest.mark.parametrize("backend", ["lattice", "ompl"])
def test_doorway_crossing(backend: str) -> None:
    starts = np.array([[-0.6, 0.3], [-0.6, 0.0], [-0.6, -0.3]])
    goals = np.array([[0.6, 0.3, 0.0], [0.6, 0.0, 0.0], [0.6, -0.3, 0.0]])
    radii = np.full(len(DOOR_WALL), OBSTACLE_RADIUS)
    plan = plan_gap(starts, goals, DOOR_WALL, radii, GapConfig(backend=backend), np.random.default_rng(0))
    assert_plan_is_safe(plan, starts, goals, DOOR_WALL, radii)
    for trajectory in plan.trajectories:  # everyone squeezes through the door near y = 0
        crossing = trajectory.waypoints[np.argmin(np.abs(trajectory.waypoints[:, 0]))]
        assert abs(crossing[1]) < 0.08
    assert np.count_nonzero(plan.start_offsets > 0.0) >= 2


def test_head_on_pairs() -> None:
    # Three pairs drive towards each other on horizontal lines and stop 0.2 m apart.
    starts = np.array([[x, y] for y in (-0.5, 0.0, 0.5) for x in (-0.7, 0.7)])
    goals = np.array([[x, y, 0.0] for y in (-0.5, 0.0, 0.5) for x in (-0.1, 0.1)])
    obstacles = np.array([[0.0, 0.25], [0.0, -0.25]]), np.full(2, OBSTACLE_RADIUS)
    for seed in range(5):
        plan = plan_gap(starts, goals, *obstacles, GapConfig(), np.random.default_rng(seed))
        assert_plan_is_safe(plan, starts, goals, *obstacles)
        assert all(np.sign(starts[r, 0]) == np.sign(goals[plan.assignment[r], 0]) for r in range(6))


def test_queue_on_a_line_orders_by_precedence() -> None:
    # Robot 0's path runs through robot 1's start: robot 1 must go first (equal speeds, so
    # robot 0 can follow at once without catching up).
    starts = np.array([[-0.6, 0.0], [0.0, 0.0]])
    goals = np.array([[0.6, 0.0, 0.0], [0.3, 0.0, 0.0]])
    for seed in range(5):
        plan = plan_gap(starts, goals, *NO_OBSTACLES, GapConfig(), np.random.default_rng(seed))
        assert_plan_is_safe(plan, starts, goals, *NO_OBSTACLES)
        assert plan.assignment.tolist() == [1, 0] and plan.priority.tolist() == [1, 0]
        assert plan.start_offsets.tolist() == [0.0, 0.0]


@pytest.mark.parametrize("backend", ["lattice", "ompl"])
def test_goals_next_to_obstacles(backend: str) -> None:
    centres = np.array([[0.3, 0.3], [-0.3, -0.2], [0.4, -0.5]])
    radii = np.full(3, OBSTACLE_RADIUS)
    hug = R + OBSTACLE_RADIUS + DELTA + 1e-3
    goals = np.array([[0.3 + hug, 0.3, 0.0], [-0.3, -0.2 + hug, 0.0], [0.4 - hug * np.sqrt(0.5), -0.5 - hug * np.sqrt(0.5), 0.0]])
    starts = np.array([[-0.7, 0.7], [0.0, -0.8], [-0.75, -0.7]])
    plan = plan_gap(starts, goals, centres, radii, GapConfig(backend=backend), np.random.default_rng(1))
    assert_plan_is_safe(plan, starts, goals, centres, radii)


@pytest.mark.parametrize("backend", ["lattice", "ompl"])
def test_enclosed_goal_fails_fast_with_reason(backend: str) -> None:
    ring = 0.5 + 0.25 * np.column_stack([np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4)])
    starts = np.array([[-0.5, -0.5], [-0.5, 0.5]])
    goals = np.array([[0.5, 0.5, 0.0], [0.0, -0.6, 0.0]])
    began = time.perf_counter()
    plan = plan_gap(starts, goals, ring, np.full(8, OBSTACLE_RADIUS), GapConfig(backend=backend), np.random.default_rng(0))
    assert time.perf_counter() - began < 1.0
    assert not plan.success and plan.trajectories is None
    assert "goal 0 is reached by no robot" in plan.failure


def test_start_without_lattice_access_fails_with_reason() -> None:
    starts = np.array([[0.0, 0.0], [0.6, 0.6]])
    goals = np.array([[0.5, -0.5, 0.0], [-0.5, 0.5, 0.0]])
    plan = plan_gap(starts, goals, np.array([[0.0, 0.1]]), np.array([0.12]), GapConfig(), np.random.default_rng(0))
    assert not plan.success and "robot 0 reaches no goal (its start is in collision" in plan.failure


def test_malformed_input_raises() -> None:
    starts, goals = np.zeros((2, 2)), np.ones((1, 3))
    with pytest.raises(ValueError, match="N <= M"):
        plan_gap(starts, goals, *NO_OBSTACLES)
    for centres, radii in [(np.zeros((2, 2)), np.ones(1)), (np.zeros((1, 3)), np.ones(1))]:
        with pytest.raises(ValueError, match="obstacle_radii"):
            plan_gap(np.zeros((1, 2)), goals, centres, radii)
    with pytest.raises(ValueError, match="backend"):
        GapConfig(backend="grid")
    with pytest.raises(ValueError, match="assignment"):
        GapConfig(assignment="greedy_nearest")


# --- random scenes ------------------------------------------------------------------------


@pytest.mark.slow
def test_random_scenes_lattice_are_collision_free() -> None:
    rng = np.random.default_rng(2024)
    failures = []
    for scene in range(100):
        starts, goals, centres, radii = random_scene(rng, 3 + scene % 4, 2 + scene % 3)
        config = GapConfig(assignment="bottleneck" if scene % 5 else "min_sum")
        plan = plan_gap(starts, goals, centres, radii, config, np.random.default_rng(scene))
        if plan.success:
            assert_plan_is_safe(plan, starts, goals, centres, radii)
        else:
            failures.append(plan.failure)
    assert len(failures) <= 5, failures


@pytest.mark.parametrize("planner, scenes, time_limit", [("rrtconnect", 25, 0.5), ("prmstar", 3, 0.02)])
@pytest.mark.slow
def test_random_scenes_ompl_are_collision_free(planner: str, scenes: int, time_limit: float) -> None:
    rng = np.random.default_rng(7)
    config = GapConfig(backend="ompl", ompl_planner=planner, ompl_time_limit=time_limit)
    failures = []
    for scene in range(scenes):
        starts, goals, centres, radii = random_scene(rng, 3 + scene % 4, 2 + scene % 3)
        plan = plan_gap(starts, goals, centres, radii, config, np.random.default_rng(scene))
        if plan.success:
            assert_plan_is_safe(plan, starts, goals, centres, radii)
        else:
            failures.append(plan.failure)
    assert len(failures) <= max(1, scenes // 10), failures


@pytest.mark.parametrize("backend", ["lattice", "ompl"])
def test_same_seed_same_plan(backend: str) -> None:
    starts, goals, centres, radii = random_scene(np.random.default_rng(11), 5, 3)
    config = GapConfig(backend=backend)
    first, second = (plan_gap(starts, goals, centres, radii, config, np.random.default_rng(5)) for _ in range(2))
    assert first.success and second.success
    np.testing.assert_array_equal(first.assignment, second.assignment)
    np.testing.assert_array_equal(first.priority, second.priority)
    np.testing.assert_array_equal(first.start_offsets, second.start_offsets)
    for a, b in zip(first.trajectories, second.trajectories):
        np.testing.assert_array_equal(a.waypoints, b.waypoints)
    default_seeded = plan_gap(starts, goals, centres, radii, GapConfig(backend=backend, seed=5))
    assert default_seeded.success


def test_priority_order_is_random_across_seeds() -> None:
    starts, goals, centres, radii = random_scene(np.random.default_rng(12), 6, 2)
    priorities = {tuple(plan_gap(starts, goals, centres, radii, GapConfig(), np.random.default_rng(s)).priority) for s in range(10)}
    assert len(priorities) > 1
