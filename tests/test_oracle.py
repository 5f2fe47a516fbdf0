"""planners.oracle (optimal assignment on path length, shortest paths at full speed) and the paper-literal variants."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from envs.config import WorldConfig
from envs.scenario import sample_scenarios
from planners.assignment import greedy_resolved
from planners.gap import GapConfig, plan_gap
from planners.lattice import Lattice, Workspace
from planners.oracle import OraclePolicy, plan_oracle
from planners.variants import GapGreedyPolicy, OracleLabeledPolicy, RVOKeepPolicy
from envs.world import World
from planners.rvo import RVOPolicy
from tests.audit import SweptAudit
from toolkit.evaluation import evaluate

WORLD = WorldConfig()


def test_straight_line_when_free_and_around_an_obstacle_otherwise() -> None:
    starts, goals = np.array([[-0.6, 0.0]]), np.array([[0.6, 0.0, 0.0]])
    centres, radii = np.array([[0.0, 0.0]]), np.array([0.12])
    plan = plan_oracle(starts, goals, centres, radii, WORLD)
    assert plan.failure is None and plan.assignment.tolist() == [0]
    path = plan.paths[0]
    workspace = Workspace(centres, radii, WORLD, 0.005)
    assert np.allclose(path[0], starts[0]) and np.allclose(path[-1], goals[0, :2]) and len(path) >= 3
    assert workspace.segments_clear(path[:-1], path[1:]).all()  # every leg keeps R + delta + clearance
    assert plan.cost[0, 0] < Lattice(workspace).search(starts, goals).costs[0, 0]  # line of sight shortens it
    assert 1.2 < plan.cost[0, 0] < 1.3  # around the obstacle: a little longer than the blocked straight line
    free = plan_oracle(starts, goals, np.zeros((0, 2)), np.zeros(0), WORLD)
    assert len(free.paths[0]) == 2 and free.cost[0, 0] == pytest.approx(1.2)


def test_assignment_minimises_the_total_path_length() -> None:
    config = WorldConfig(robots=5, obstacles=3)
    scenarios = sample_scenarios(config, np.random.default_rng(7), 20)
    for s in range(len(scenarios)):
        plan = plan_oracle(scenarios.starts[s], scenarios.goals[s], scenarios.obstacle_centres[s],
                           scenarios.obstacle_radii[s], config)
        best = min(plan.cost[np.arange(5), list(p)].sum() for p in itertools.permutations(range(5)))
        assert plan.length == pytest.approx(best)


def test_fixed_labeling_keeps_robot_i_on_goal_i_and_is_never_shorter() -> None:
    """``oracle-labeled`` plans robot i -> goal i (the same paths), never shorter in total than the oracle's
    assignment and longer in most scenes; its episodes end with that labeling, collision-free."""
    config = WorldConfig(robots=4, obstacles=3)
    scenarios = sample_scenarios(config, np.random.default_rng(3), 20)
    longer = 0
    for s in range(len(scenarios)):
        args = (scenarios.starts[s], scenarios.goals[s], scenarios.obstacle_centres[s], scenarios.obstacle_radii[s],
                config)
        best, labeled = plan_oracle(*args), plan_oracle(*args, fixed_labeling=True)
        assert labeled.assignment.tolist() == [0, 1, 2, 3]
        assert labeled.length == pytest.approx(labeled.cost[np.arange(4), np.arange(4)].sum())
        assert labeled.length >= best.length - 1e-9
        longer += labeled.length > best.length + 1e-9
    assert longer >= 10
    result = evaluate(OracleLabeledPolicy(), WorldConfig(robots=3, obstacles=3), episodes=20)
    covered = (result.assignment >= 0).all(axis=1)
    assert result.collisions.sum() == 0 and covered.sum() >= 15
    assert (result.assignment[covered] == np.arange(3)).all()


def test_walled_in_goal_is_a_reported_failure() -> None:
    ring = 0.23 * np.stack([np.cos(np.arange(6) * np.pi / 3), np.sin(np.arange(6) * np.pi / 3)], axis=1)
    plan = plan_oracle(np.array([[0.8, 0.8]]), np.array([[0.0, 0.0, 0.0]]), ring, np.full(6, 0.12), WORLD)
    assert plan.assignment is None and "goal 0" in plan.failure and "robot 0" in plan.failure


def test_oracle_is_collision_free_and_faster_than_rvo_on_shared_successes() -> None:
    config = WorldConfig(robots=3, obstacles=3)
    oracle = evaluate(OraclePolicy(), config, episodes=40)
    rvo = evaluate(RVOPolicy(), config, episodes=40)
    assert oracle.info["safety"] == "min" and oracle.collisions.sum() == 0
    assert oracle.success.mean() >= 0.9
    both = oracle.success & rvo.success
    assert oracle.time_to_goal[both].mean() < rvo.time_to_goal[both].mean()


@pytest.mark.parametrize("robots, obstacles", [(3, 3), (5, 4)])
@pytest.mark.slow
def test_double_integrator_episodes_are_collision_free_and_cover_the_goals(robots: int, obstacles: int) -> None:
    config = WorldConfig(robots=robots, obstacles=obstacles, dynamics="double_integrator")
    result = evaluate(OraclePolicy(), config, episodes=24)
    assert result.info["safety"] == "min" and result.collisions.sum() == 0
    assert result.success.mean() >= 0.9
    # The same episodes audited independently (swept motion, python-fcl) until each one's success.
    policy = OraclePolicy()
    world = World(config.replace(safety=policy.safety), num_envs=6, seed=3)
    world.reset()
    policy.reset(world, np.arange(6))
    audit = SweptAudit(config.robot_radius, config.collision_margin, config.bound)
    audited = 0
    done = np.zeros(6, dtype=bool)
    for _ in range(config.episode_length):
        before = world.positions.copy()
        step = world.step(policy.act(world))
        assert step.collisions[~done].sum() == 0
        hits = audit.step_batch(before, world.positions, world.obstacle_centres, world.obstacle_radii)
        audited += int(hits[~done].sum())  # each episode until its success
        done |= step.success
        if done.all():
            break
    assert audited == 0 and done.mean() >= 0.8


@pytest.mark.slow
def test_rvo_keep_is_rvo_with_the_papers_duplicate_rule() -> None:
    config = WorldConfig(robots=3, obstacles=3)
    keep = evaluate(RVOKeepPolicy(), config, episodes=20)
    literal = evaluate(RVOPolicy(duplicates="keep"), config, episodes=20)
    assert np.array_equal(keep.success, literal.success) and np.array_equal(keep.steps, literal.steps)
    assert keep.success.sum() < evaluate(RVOPolicy(), config, episodes=20).success.sum()  # duplicates lose episodes


def test_gap_greedy_plans_with_the_greedy_assignment_at_full_speed() -> None:
    policy = GapGreedyPolicy()
    config = WorldConfig(robots=3, obstacles=3)
    assert policy.speed_fraction == 1.0 and policy.gap_settings["assignment"] == "greedy_resolved"
    scenarios = sample_scenarios(config, np.random.default_rng(3), 10)
    for s in range(len(scenarios)):
        starts, goals = scenarios.starts[s], scenarios.goals[s]
        plan = plan_gap(starts, goals, scenarios.obstacle_centres[s], scenarios.obstacle_radii[s],
                        GapConfig(assignment="greedy_resolved", max_speed=config.max_speed),
                        np.random.default_rng(s))
        assert plan.assignment.tolist() == greedy_resolved(starts, goals, np.random.default_rng(s)).tolist()
        if plan.success:
            assert all(t.speed == config.max_speed for t in plan.trajectories)


def test_gap_greedy_reports_an_unreachable_greedy_goal_instead_of_raising() -> None:
    # Goal 0 is walled in by a ring of obstacles; greedy still hands it to the nearest robot.
    ring = 0.23 * np.stack([np.cos(np.arange(6) * np.pi / 3), np.sin(np.arange(6) * np.pi / 3)], axis=1)
    plan = plan_gap(np.array([[0.8, 0.8]]), np.array([[0.0, 0.0, 0.0]]), ring, np.full(6, 0.12),
                    GapConfig(assignment="greedy_resolved"), np.random.default_rng(0))
    assert not plan.success and "robot 0" in plan.failure
