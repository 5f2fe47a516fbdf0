"""Assignment rules checked against brute force over all robot-to-goal injections."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from planners.assignment import (
    ASSIGNMENTS,
    assigned_costs,
    bottleneck,
    euclidean_cost,
    get_assignment,
    greedy_nearest,
    greedy_resolved,
    greedy_unique,
    min_sum,
    min_sum_squared,
    squared_euclidean_cost,
)


def injections(n_robots: int, n_goals: int) -> list[np.ndarray]:
    """All (N,) injective robot -> goal maps."""
    return [np.array(p) for p in itertools.permutations(range(n_goals), n_robots)]


def finite_injections(cost: np.ndarray) -> list[np.ndarray]:
    return [a for a in injections(*cost.shape) if np.all(np.isfinite(assigned_costs(cost, a)))]


def random_cost(rng: np.random.Generator, with_ties: bool, inf_fraction: float) -> np.ndarray:
    """(N, M) cost with 1 <= N <= 6, N <= M <= N + 1; integer-valued (many ties) or continuous."""
    n_robots = int(rng.integers(1, 7))
    n_goals = n_robots + int(rng.integers(0, 2)) if n_robots < 6 else 6
    shape = (n_robots, n_goals)
    cost = rng.integers(0, 4, size=shape).astype(np.float64) if with_ties else rng.uniform(0.0, 2.0, size=shape)
    cost[rng.random(shape) < inf_fraction] = np.inf
    return cost


def assert_injective(assignment: np.ndarray, n_robots: int, n_goals: int) -> None:
    assert assignment.shape == (n_robots,) and assignment.dtype.kind == "i"
    assert len(set(assignment.tolist())) == n_robots and assignment.min() >= 0 and assignment.max() < n_goals


@pytest.mark.parametrize("with_ties", [False, True])
@pytest.mark.slow
def test_min_sum_matches_brute_force(with_ties: bool) -> None:
    rng = np.random.default_rng(1)
    for _ in range(300):
        cost = random_cost(rng, with_ties, inf_fraction=0.15)
        feasible = finite_injections(cost)
        if not feasible:
            with pytest.raises(ValueError, match="no perfect assignment"):
                min_sum(cost)
            continue
        assignment = min_sum(cost)
        assert_injective(assignment, *cost.shape)
        best = min(assigned_costs(cost, a).sum() for a in feasible)
        assert assigned_costs(cost, assignment).sum() == pytest.approx(best, abs=1e-12)


def test_min_sum_squared_matches_brute_force() -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        n_robots = int(rng.integers(1, 7))
        starts = rng.uniform(-1.0, 1.0, size=(n_robots, 2))
        goals = np.column_stack([rng.uniform(-1.0, 1.0, size=(n_robots, 2)), rng.uniform(-np.pi, np.pi, n_robots)])
        squared = squared_euclidean_cost(starts, goals)
        assignment = min_sum_squared(starts, goals)
        assert_injective(assignment, n_robots, n_robots)
        best = min(assigned_costs(squared, a).sum() for a in injections(n_robots, n_robots))
        assert assigned_costs(squared, assignment).sum() == pytest.approx(best, abs=1e-12)


@pytest.mark.parametrize("with_ties", [False, True])
@pytest.mark.slow
def test_bottleneck_is_lexicographic_optimum(with_ties: bool) -> None:
    rng = np.random.default_rng(3)
    for _ in range(400):
        cost = random_cost(rng, with_ties, inf_fraction=0.2)
        feasible = finite_injections(cost)
        if not feasible:
            with pytest.raises(ValueError, match="no perfect assignment"):
                bottleneck(cost)
            continue
        assignment = bottleneck(cost)
        assert_injective(assignment, *cost.shape)
        best = min(tuple(np.sort(assigned_costs(cost, a))[::-1]) for a in feasible)
        assert tuple(np.sort(assigned_costs(cost, assignment))[::-1]) == best


def test_bottleneck_minimises_second_largest_not_sum() -> None:
    # Both injections with row 0 -> 0 have bottleneck 10: (10, 5, 5) sums to 20, (10, 6, 1) to 17.
    cost = np.array([[10.0, 20.0, 20.0], [20.0, 5.0, 6.0], [20.0, 1.0, 5.0]])
    assert bottleneck(cost).tolist() == [0, 1, 2]
    assert min_sum(cost).tolist() == [0, 2, 1]


def test_infeasible_costs_raise_clear_error() -> None:
    unreachable_goal = np.array([[1.0, np.inf], [2.0, np.inf]])
    for rule in (min_sum, bottleneck):
        with pytest.raises(ValueError, match="no perfect assignment with finite costs"):
            rule(unreachable_goal)
        with pytest.raises(ValueError, match="N <= M"):
            rule(np.ones((3, 2)))
        with pytest.raises(ValueError, match="NaN"):
            rule(np.array([[np.nan]]))


def test_greedy_nearest_gives_each_robot_a_nearest_goal() -> None:
    rng = np.random.default_rng(4)
    for trial in range(200):
        starts = rng.uniform(-1.0, 1.0, size=(int(rng.integers(1, 7)), 2))
        goals = rng.uniform(-1.0, 1.0, size=(int(rng.integers(1, 7)), 3))
        distances = euclidean_cost(starts, goals)
        assignment = greedy_nearest(starts, goals, np.random.default_rng(trial))
        assert assignment.shape == (len(starts),)
        np.testing.assert_array_equal(assigned_costs(distances, assignment), distances.min(axis=1))


def test_greedy_nearest_allows_shared_goals() -> None:
    starts = np.array([[0.0, 0.0], [0.2, 0.0]])
    goals = np.array([[0.1, 0.05, 0.0], [1.0, 1.0, 0.0]])
    assert greedy_nearest(starts, goals, np.random.default_rng(0)).tolist() == [0, 0]


def test_greedy_ties_are_seeded_and_random() -> None:
    starts = np.zeros((1, 2))
    goals = np.array([[0.5, 0.0], [-0.5, 0.0], [0.0, 0.5], [0.0, -0.5], [0.9, 0.9]])
    picks = [greedy_nearest(starts, goals, np.random.default_rng(seed))[0] for seed in range(40)]
    assert set(picks) == {0, 1, 2, 3}
    assert picks == [greedy_nearest(starts, goals, np.random.default_rng(seed))[0] for seed in range(40)]
    unique_picks = {tuple(greedy_unique(np.zeros((2, 2)), goals, np.random.default_rng(seed))) for seed in range(40)}
    assert len(unique_picks) > 1 and all(goal < 4 for pick in unique_picks for goal in pick)


def test_greedy_unique_is_injective_and_never_passes_over_a_free_goal() -> None:
    rng = np.random.default_rng(5)
    for trial in range(200):
        n_robots = int(rng.integers(1, 7))
        starts = rng.uniform(-1.0, 1.0, size=(n_robots, 2))
        goals = rng.uniform(-1.0, 1.0, size=(n_robots + int(rng.integers(0, 3)), 2))
        assignment = greedy_unique(starts, goals, np.random.default_rng(trial))
        assert_injective(assignment, n_robots, len(goals))
        np.testing.assert_array_equal(assignment, greedy_unique(starts, goals, np.random.default_rng(trial)))
        distances = euclidean_cost(starts, goals)
        never_taken = np.setdiff1d(np.arange(len(goals)), assignment)
        if never_taken.size:
            assert np.all(assigned_costs(distances, assignment) <= distances[:, never_taken].min(axis=1))


def test_greedy_resolved_keeps_unshared_picks_and_gives_shared_goals_to_the_nearest() -> None:
    starts = np.array([[0.0, 0.0], [0.2, 0.0], [0.9, 0.9]])
    goals = np.array([[0.15, 0.0, 0.0], [-0.5, 0.0, 0.0], [1.0, 1.0, 0.0]])
    assert greedy_nearest(starts, goals, np.random.default_rng(0)).tolist() == [0, 0, 2]
    assert greedy_resolved(starts, goals, np.random.default_rng(0)).tolist() == [1, 0, 2]  # robot 1 is nearer goal 0
    rng = np.random.default_rng(8)
    for trial in range(200):
        n_robots = int(rng.integers(1, 7))
        starts = rng.uniform(-1.0, 1.0, size=(n_robots, 2))
        goals = rng.uniform(-1.0, 1.0, size=(n_robots + int(rng.integers(0, 3)), 3))
        picks = greedy_nearest(starts, goals, np.random.default_rng(trial))
        assignment = greedy_resolved(starts, goals, np.random.default_rng(trial))
        assert_injective(assignment, n_robots, len(goals))
        if len(np.unique(picks)) == n_robots:
            np.testing.assert_array_equal(assignment, picks)
        assert set(picks.tolist()) <= set(assignment.tolist())  # every picked goal stays taken


def test_registry_entries_share_one_signature() -> None:
    rng = np.random.default_rng(6)
    starts, goals = rng.uniform(-1, 1, size=(4, 2)), rng.uniform(-1, 1, size=(4, 3))
    cost = euclidean_cost(starts, goals)
    assert set(ASSIGNMENTS) == {"greedy_nearest", "greedy_unique", "greedy_resolved", "min_sum", "min_sum_squared",
                                "bottleneck"}
    for name in ASSIGNMENTS:
        assignment = get_assignment(name)(starts, goals, cost, rng)
        assert assignment.shape == (4,) and assignment.max() < 4
    with pytest.raises(ValueError, match="valid names: .*bottleneck"):
        get_assignment("hungarian")


def test_bottleneck_value_for_ten_robots_matches_threshold_scan() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        cost = rng.uniform(size=(10, 12))
        smallest_feasible_threshold = next(
            threshold
            for threshold in np.unique(cost)
            if maximum_bipartite_matching(csr_matrix(cost <= threshold), perm_type="column").min() >= 0
        )
        assignment = bottleneck(cost)
        assert_injective(assignment, 10, 12)
        assert assigned_costs(cost, assignment).max() == smallest_feasible_threshold
