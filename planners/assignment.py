"""Goal assignment for unlabeled robots: cost matrices and assignment rules.

Every rule returns an ``(N,) int`` array holding the goal index of each robot. Cost matrices are
``(N, M)`` with ``N <= M`` (robots x goals); ``inf`` marks an unusable robot-goal pair. Goals may
be given as ``(M, 2)`` positions or ``(M, 3)`` poses (x, y, heading); only x, y are used.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment

GREEDY_TIE_TOLERANCE = 1e-9
"""Distances (m) within this of a robot's nearest-goal distance count as ties."""

AssignmentFn = Callable[[np.ndarray, np.ndarray, np.ndarray, np.random.Generator], np.ndarray]
"""Uniform signature of registry entries: (starts (N, 2), goals (M, 2|3), cost (N, M), rng) -> (N,)."""


def positions_xy(points: np.ndarray) -> np.ndarray:
    """(K, 2) float64 positions from (K, 2) positions or (K, 3) poses."""
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] not in (2, 3):
        raise ValueError(f"expected points of shape (K, 2) or (K, 3), got {array.shape}")
    return array[:, :2]


def euclidean_cost(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(N, M) straight-line distances (m) from each start (N, 2) to each goal (M, 2|3)."""
    difference = positions_xy(starts)[:, None, :] - positions_xy(goals)[None, :, :]
    return np.linalg.norm(difference, axis=-1)


def squared_euclidean_cost(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(N, M) squared straight-line distances (m^2) from each start to each goal."""
    return euclidean_cost(starts, goals) ** 2


def assigned_costs(cost: np.ndarray, assignment: np.ndarray) -> np.ndarray:
    """(N,) cost of each robot's assigned goal."""
    return np.asarray(cost)[np.arange(len(assignment)), assignment]


def _validated_cost(cost: np.ndarray) -> np.ndarray:
    matrix = np.asarray(cost, dtype=np.float64)
    if matrix.ndim != 2 or matrix.shape[0] > matrix.shape[1]:
        raise ValueError(f"cost must have shape (N, M) with N <= M, got {matrix.shape}")
    if np.isnan(matrix).any() or (matrix == -np.inf).any():
        raise ValueError("cost must not contain NaN or -inf")
    return matrix


def _assignment_or_raise(cost: np.ndarray) -> np.ndarray:
    """Minimum-sum assignment of a validated (N, M) cost (inf = forbidden)."""
    try:
        _, columns = linear_sum_assignment(cost)
    except ValueError as error:
        raise ValueError("no perfect assignment with finite costs exists") from error
    return columns.astype(np.int64)


def _pick_nearest(distances: np.ndarray, available: np.ndarray, rng: np.random.Generator) -> int:
    """Index of the nearest available goal, ties (within GREEDY_TIE_TOLERANCE) broken by ``rng``."""
    candidates = np.where(available, distances, np.inf)
    nearest = candidates.min()
    return int(rng.choice(np.flatnonzero(candidates <= nearest + GREEDY_TIE_TOLERANCE)))


def greedy_nearest(starts: np.ndarray, goals: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The paper's RVO baseline: each robot independently takes its Euclidean-nearest goal.

    Ties are broken at random with ``rng``. Several robots may pick the same goal (that is the
    baseline as published); use :func:`greedy_unique` for a duplicate-free variant.
    """
    distances = euclidean_cost(starts, goals)
    everything = np.ones(distances.shape[1], dtype=bool)
    return np.array([_pick_nearest(row, everything, rng) for row in distances], dtype=np.int64)


def greedy_unique(starts: np.ndarray, goals: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Robots in random order each take the Euclidean-nearest goal not yet taken (N <= M)."""
    distances = _validated_cost(euclidean_cost(starts, goals))
    free = np.ones(distances.shape[1], dtype=bool)
    assignment = np.empty(distances.shape[0], dtype=np.int64)
    for robot in rng.permutation(distances.shape[0]):
        assignment[robot] = _pick_nearest(distances[robot], free, rng)
        free[assignment[robot]] = False
    return assignment


def greedy_resolved(starts: np.ndarray, goals: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """:func:`greedy_nearest` with its duplicates resolved (N <= M): where several robots picked the
    same goal, the one nearest to it keeps it and the others take their nearest goal still free.

    Robots are visited in increasing distance to their greedy pick (ties in random order with
    ``rng``); each keeps its pick when free, else takes its nearest free goal. Without duplicates
    the result equals ``greedy_nearest`` for the same ``rng`` state.
    """
    distances = _validated_cost(euclidean_cost(starts, goals))
    picks = greedy_nearest(starts, goals, rng)
    order = np.lexsort((rng.random(len(picks)), distances[np.arange(len(picks)), picks]))
    free = np.ones(distances.shape[1], dtype=bool)
    assignment = picks.copy()
    for robot in order:
        if not free[picks[robot]]:
            assignment[robot] = _pick_nearest(distances[robot], free, rng)
        free[assignment[robot]] = False
    return assignment


def min_sum(cost: np.ndarray) -> np.ndarray:
    """Assignment minimising the total cost (Hungarian method). Raises ValueError if infeasible."""
    return _assignment_or_raise(_validated_cost(cost))


def min_sum_squared(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """CAPT assignment: minimise the sum of squared Euclidean start-goal distances."""
    return min_sum(squared_euclidean_cost(starts, goals))


def _tight_edges(weights: np.ndarray, allowed: np.ndarray, matching: np.ndarray) -> np.ndarray:
    """Edges lying in some minimum-weight perfect matching of a square bipartite graph.

    ``weights`` (n, n) small non-negative integers, ``allowed`` (n, n) edge mask, ``matching``
    (n,) an optimal perfect matching (column per row). Potentials are shortest distances in the
    residual graph (a virtual source feeds every column with weight 0; non-matching edges run
    row -> column with +w, matching edges column -> row with -w); Bellman-Ford converges because
    an optimal matching leaves no negative cycle. By complementary slackness, the perfect
    matchings that use only zero-reduced-cost edges are exactly the optimal ones.
    """
    rows = np.arange(len(matching))
    in_matching = np.zeros_like(allowed)
    in_matching[rows, matching] = True
    forward = np.where(allowed & ~in_matching, weights, np.inf)
    column_distance = np.zeros(len(matching))
    for _ in range(2 * len(matching) + 1):
        row_distance = column_distance[matching] - weights[rows, matching]
        updated = np.minimum(column_distance, (row_distance[:, None] + forward).min(axis=0))
        if np.array_equal(updated, column_distance):
            break
        column_distance = updated
    else:
        raise RuntimeError("residual graph has a negative cycle: the matching is not optimal")
    reduced = weights + row_distance[:, None] - column_distance[None, :]
    return allowed & (reduced == 0.0)


def bottleneck(cost: np.ndarray) -> np.ndarray:
    """Lexicographic bottleneck assignment, computed exactly.

    Minimises the largest assigned cost, then the second largest, and so on (the sorted
    descending cost vector is lexicographically minimal). Levels (distinct finite costs) are
    processed from the largest down; at each level the number of edges at that level is
    minimised with a 0/1-weight assignment over the edges still allowed, and the allowed edges
    are narrowed to those compatible with that minimum (all level edges dropped if the minimum
    is zero, else the tight edges of an optimal dual). Only small integer weights are used, so
    the result is exact. ``inf`` entries are forbidden; rectangular (N < M) costs get zero-cost
    dummy robots. Raises ValueError when no assignment with finite costs exists.
    """
    matrix = _validated_cost(cost)
    n_robots, n_goals = matrix.shape
    padded = np.vstack([matrix, np.zeros((n_goals - n_robots, n_goals))])
    allowed = np.isfinite(padded)
    matching = _assignment_or_raise(np.where(allowed, 0.0, np.inf))
    levels = np.unique(matrix[np.isfinite(matrix)])[::-1]
    real_robot = np.arange(n_goals)[:, None] < n_robots
    for level in levels:
        at_level = allowed & real_robot & (padded == level)
        if not at_level.any():
            continue
        weights = at_level.astype(np.float64)
        matching = _assignment_or_raise(np.where(allowed, weights, np.inf))
        if weights[np.arange(n_goals), matching].sum() == 0.0:
            allowed &= ~at_level
        else:
            allowed = _tight_edges(weights, allowed, matching)
    return matching[:n_robots]


ASSIGNMENTS: dict[str, AssignmentFn] = {
    "greedy_nearest": lambda starts, goals, cost, rng: greedy_nearest(starts, goals, rng),
    "greedy_unique": lambda starts, goals, cost, rng: greedy_unique(starts, goals, rng),
    "greedy_resolved": lambda starts, goals, cost, rng: greedy_resolved(starts, goals, rng),
    "min_sum": lambda starts, goals, cost, rng: min_sum(cost),
    "min_sum_squared": lambda starts, goals, cost, rng: min_sum_squared(starts, goals),
    "bottleneck": lambda starts, goals, cost, rng: bottleneck(cost),
}
"""Assignment rules by name, all with the :data:`AssignmentFn` signature. The greedy and squared
rules use Euclidean distances from the positions and ignore ``cost``; the others use ``cost``."""


def get_assignment(name: str) -> AssignmentFn:
    """The registered assignment rule called ``name``; ValueError lists the valid names."""
    try:
        return ASSIGNMENTS[name]
    except KeyError:
        raise ValueError(f"unknown assignment {name!r}; valid names: {sorted(ASSIGNMENTS)}") from None
