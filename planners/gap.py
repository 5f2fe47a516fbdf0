"""GAP: goal assignment and planning (Turpin et al. 2014), the paper's classical baseline.

Pipeline: collision-free single-robot paths for every robot-goal pair (8-connected lattice,
0.1 m in the paper) give a cost matrix; goals are assigned with the lexicographic bottleneck
rule; each robot gets a path to its goal (lattice, or OMPL for the ``"ompl"`` back-end); a random
priority order respecting the precedence constraints is drawn; finally each robot, in priority
order, delays its start by the least time that keeps it ``safety_distance`` clear of every
higher-priority robot at every instant. All robots move at ``max_speed`` along their paths.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou

from envs.config import WorldConfig
from planners.assignment import get_assignment, positions_xy
from planners.lattice import Lattice, LatticeConfig, LatticeSearch, Workspace, point_segment_distances
from planners.trajectory import PiecewiseLinearTrajectory, min_separation

GAP_ASSIGNMENTS = ("bottleneck", "min_sum", "greedy_resolved")
"""Assignment rules GAP accepts (names in :data:`planners.assignment.ASSIGNMENTS`); ``greedy_resolved`` (nearest
goal by straight-line distance, duplicates resolved) is the paper's greedy rule, blind to obstacles."""
BACKENDS = ("lattice", "ompl")
"""Single-robot path planners GAP accepts."""
OMPL_PLANNERS: dict[str, Callable[[ob.SpaceInformation], ob.Planner]] = {
    "rrtconnect": og.RRTConnect,
    "prmstar": og.PRMstar,
}
"""OMPL geometric planners by name."""


@dataclass(frozen=True)
class GapConfig:
    """GAP settings; defaults follow the paper (0.1 m lattice, bottleneck assignment)."""

    world: WorldConfig = field(default_factory=WorldConfig)
    """World constants (``envs.config.WorldConfig``: bound, robot radius R, collision margin delta)."""
    lattice: LatticeConfig = LatticeConfig()
    """Lattice discretisation (resolution 0.1 m); used for the cost matrix by both back-ends."""
    assignment: str = "bottleneck"
    """Goal assignment rule: "bottleneck" (lexicographic, as in GAP), "min_sum" or "greedy_resolved"."""
    backend: str = "lattice"
    """Path planner: "lattice" (shortest lattice path) or "ompl" (sampling-based, simplified)."""
    ompl_planner: str = "rrtconnect"
    """OMPL planner for the "ompl" back-end: "rrtconnect" or "prmstar"."""
    ompl_time_limit: float = 0.5
    """OMPL planning time per robot (s); PRM* always uses all of it."""
    extra_clearance: float = 0.005
    """Clearance (m) added to 2R + delta for robot-robot safety; keep below the 0.02 m spacing
    scenarios leave between starts and goals, or waiting robots become unsafe by construction."""
    obstacle_clearance: float = 0.0
    """Clearance (m) added to R + delta around obstacles and walls for paths, starts and goals; keep
    below the 0.02 m scenarios leave around starts and goals (``spawn_clearance``)."""
    max_speed: float = 0.5
    """Speed (m/s) at which every robot traverses its path."""
    offset_tolerance: float = 1e-3
    """Smallest start-offset increment (s); offsets are minimal up to this tolerance."""
    seed: int = 0
    """Seed of the priority / OMPL random stream when ``plan_gap`` gets no generator."""

    def __post_init__(self) -> None:
        choices = {"assignment": GAP_ASSIGNMENTS, "backend": BACKENDS, "ompl_planner": tuple(OMPL_PLANNERS)}
        for name, valid in choices.items():
            if getattr(self, name) not in valid:
                raise ValueError(f"{name} must be one of {valid}, got {getattr(self, name)!r}")
        positive = ("ompl_time_limit", "max_speed", "offset_tolerance")
        if not all(getattr(self, name) > 0.0 for name in positive) or min(self.extra_clearance, self.obstacle_clearance) < 0.0:
            raise ValueError(f"{positive} must be positive and extra_clearance, obstacle_clearance non-negative")

    @property
    def safety_distance(self) -> float:
        """Required robot-robot centre distance (m): 2R + delta + extra clearance."""
        return self.world.contact_distance + self.extra_clearance


@dataclass(frozen=True, eq=False)
class GapPlan:
    """Outcome of :func:`plan_gap`. On failure the fields computed before it are kept, the rest None."""

    trajectories: tuple[PiecewiseLinearTrajectory, ...] | None
    """Per-robot timed paths (start offsets included), indexed like the starts."""
    assignment: np.ndarray | None
    """(N,) goal index per robot."""
    priority: np.ndarray | None
    """(N,) robot indices from highest to lowest priority."""
    start_offsets: np.ndarray | None
    """(N,) time (s) each robot waits at its start before moving."""
    planning_time_s: float
    """Wall-clock planning time (s)."""
    failure: str | None
    """Why planning failed, or None on success."""

    @property
    def success(self) -> bool:
        """True when every robot has a collision-free timed path."""
        return self.failure is None


class PrecedenceCycleError(ValueError):
    """The precedence constraints contain a cycle; ``robots`` are those that cannot be ordered."""

    def __init__(self, robots: list[int]) -> None:
        super().__init__(f"precedence constraints are cyclic; robots that cannot be ordered: {robots}")
        self.robots = robots


def _polyline_distances(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """(Q,) distance (m) from each point (Q, 2) to the polyline path (P, 2), P >= 1."""
    closed = np.vstack([path, path[-1:]])
    return point_segment_distances(points, closed[:-1], closed[1:]).min(axis=1)


def precedence_constraints(
    paths: Sequence[np.ndarray], starts: np.ndarray, assigned_goals: np.ndarray, safety_distance: float
) -> np.ndarray:
    """(N, N) bool ``before[i, j]``: robot i must be ordered before robot j.

    If i's path passes within ``safety_distance`` of j's goal, i goes first (j parks there); if
    it passes within ``safety_distance`` of k's start, k goes first (k still waits there).
    ``paths``: N arrays (P_i, 2); ``starts``, ``assigned_goals``: (N, 2) with goal i of robot i.
    """
    n_robots = len(paths)
    before = np.zeros((n_robots, n_robots), dtype=bool)
    for robot, path in enumerate(paths):
        before[robot] |= _polyline_distances(assigned_goals, path) < safety_distance
        before[:, robot] |= _polyline_distances(starts, path) < safety_distance
    np.fill_diagonal(before, False)
    return before


def random_priority_order(before: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N,) random topological order of the precedence DAG ``before`` (N, N), highest first.

    At each step a robot is drawn uniformly among those whose predecessors are all placed.
    Raises :class:`PrecedenceCycleError` when the constraints are cyclic.
    """
    pending_predecessors = before.sum(axis=0)
    placed = np.zeros(len(before), dtype=bool)
    order = []
    for _ in range(len(before)):
        ready = np.flatnonzero(~placed & (pending_predecessors == 0))
        if ready.size == 0:
            raise PrecedenceCycleError(np.flatnonzero(~placed).tolist())
        robot = int(rng.choice(ready))
        order.append(robot)
        placed[robot] = True
        pending_predecessors -= before[robot]
    return np.array(order, dtype=np.int64)


def least_start_offset(
    trajectory: PiecewiseLinearTrajectory,
    higher: Sequence[PiecewiseLinearTrajectory],
    safety_distance: float,
    tolerance: float,
) -> float | None:
    """Least start offset (s) keeping ``trajectory`` >= safety_distance from all ``higher`` ones.

    Delaying a robot moving at speed v by dt moves it at most v * dt at any instant, so at an
    offset with minimum clearance d < safety_distance every offset closer than
    (safety_distance - d) / v is also infeasible: the search jumps by that (at least
    ``tolerance``), never skipping a feasible window wider than ``tolerance``. The search stops at
    the latest arrival of the higher-priority robots, which is feasible when the precedence
    constraints hold; None if even that offset fails.
    """
    if not higher:
        return 0.0
    horizon = max(other.end_time for other in higher)
    offset = 0.0
    while True:
        delayed = trajectory.delayed(offset)
        clearance = min(min_separation(delayed, other).distance for other in higher)
        if clearance >= safety_distance:
            return offset
        if offset >= horizon:
            return None
        offset = min(horizon, offset + max((safety_distance - clearance) / trajectory.speed, tolerance))


def _ompl_path(workspace: Workspace, start: np.ndarray, goal: np.ndarray, config: GapConfig, seed: int) -> np.ndarray | str:
    """(P, 2) OMPL path from start (2,) to goal (2,), or the reason it failed.

    States are valid when clear of inflated obstacles and walls; motions are checked exactly
    (segment against inflated disks), so no resolution is involved. Only exact solutions count;
    the path is simplified, then interpolated to about one waypoint per lattice cell.
    """
    previous_level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # re-seeding after the first plan logs a spurious error
    ou.RNG.setSeed(seed)
    ou.setLogLevel(ou.LOG_WARN)
    try:
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(-config.world.bound)
        bounds.setHigh(config.world.bound)
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        setup.setStateValidityChecker(lambda state: bool(workspace.points_clear(np.array([[state[0], state[1]]]))[0]))
        information = setup.getSpaceInformation()
        information.setMotionValidator(_ExactMotionValidator(information, workspace))
        start_state, goal_state = space.allocState(), space.allocState()
        for axis in (0, 1):
            start_state[axis], goal_state[axis] = float(start[axis]), float(goal[axis])
        setup.setStartAndGoalStates(start_state, goal_state)
        setup.setPlanner(OMPL_PLANNERS[config.ompl_planner](information))
        setup.solve(config.ompl_time_limit)
        if not setup.haveExactSolutionPath():
            return f"OMPL {config.ompl_planner} found no exact path within {config.ompl_time_limit:g} s"
        setup.simplifySolution()
        solution = setup.getSolutionPath()
        solution.interpolate(int(np.ceil(solution.length() / config.lattice.resolution)) + 1)
        path = np.array([[solution.getState(i)[0], solution.getState(i)[1]] for i in range(solution.getStateCount())])
    finally:
        ou.setLogLevel(previous_level)
    path[0], path[-1] = start, goal
    if not workspace.segments_clear(path[:-1], path[1:]).all():
        return "OMPL returned a path that violates obstacle or wall clearance"
    return path


class _ExactMotionValidator(ob.MotionValidator):
    """OMPL motion validator: a straight motion is valid when the whole segment is clear."""

    def __init__(self, information: ob.SpaceInformation, workspace: Workspace) -> None:
        super().__init__(information)
        self._workspace = workspace

    def checkMotion(self, first: ob.State, second: ob.State) -> bool:  # noqa: N802 (OMPL API name)
        """True when the segment first -> second is clear."""
        segment_start = np.array([[first[0], first[1]]])
        segment_end = np.array([[second[0], second[1]]])
        return bool(self._workspace.segments_clear(segment_start, segment_end)[0])


def _validated_positions(starts: np.ndarray, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start (N, 2) and goal (M, 2) positions; ValueError unless 1 <= N <= M and all finite."""
    start_xy, goal_xy = positions_xy(starts), positions_xy(goals)
    if start_xy.shape[0] == 0 or start_xy.shape[0] > goal_xy.shape[0]:
        raise ValueError(f"need 1 <= N <= M robots/goals, got N={start_xy.shape[0]}, M={goal_xy.shape[0]}")
    if not (np.all(np.isfinite(start_xy)) and np.all(np.isfinite(goal_xy))):
        raise ValueError("starts and goals must be finite")
    return start_xy, goal_xy


def _unassignable_reason(search: LatticeSearch) -> str:
    """Failure message naming the robots and goals that make the assignment infeasible."""
    reachable = np.isfinite(search.costs)
    details = [
        f"robot {robot} reaches no goal" + (f" (its start {issue})" if issue else "")
        for robot, issue in enumerate(search.start_issues)
        if not reachable[robot].any()
    ] + [
        f"goal {goal} is reached by no robot" + (f" (it {issue})" if issue else "")
        for goal, issue in enumerate(search.goal_issues)
        if not reachable[:, goal].any()
    ]
    explanation = "; ".join(details) if details else "the reachable robot-goal pairs admit no one-to-one assignment"
    return f"no collision-free assignment of goals: {explanation}"


def plan_gap(
    starts: np.ndarray,
    goals: np.ndarray,
    obstacle_centres: np.ndarray,
    obstacle_radii: np.ndarray,
    config: GapConfig = GapConfig(),
    rng: np.random.Generator | None = None,
) -> GapPlan:
    """Plan collision-free timed paths for N robots to M >= N unlabeled goals with GAP.

    Args:
        starts: (N, 2) start positions (m).
        goals: (M, 3) goal poses (x, y, heading) or (M, 2) positions (m); heading is ignored.
        obstacle_centres: (K, 2) disk obstacle centres (m); obstacle_radii: (K,) radii (m).
        config: GAP settings.
        rng: random stream for the priority order and OMPL seeds; default
            ``np.random.default_rng(config.seed)``.

    Both back-ends assign goals with the lattice cost matrix (shortest collision-free lattice
    path lengths); the OMPL back-end then replans only the assigned pairs. Failures (unreachable
    goal, OMPL failure, precedence cycle, no feasible offset) are reported in ``failure`` and
    never raised; ValueError is raised only for malformed input. Runtime is bounded.
    """
    clock = time.perf_counter()
    start_xy, goal_xy = _validated_positions(starts, goals)
    workspace = Workspace(obstacle_centres, obstacle_radii, config.world, config.obstacle_clearance)
    generator = np.random.default_rng(config.seed) if rng is None else rng
    search = Lattice(workspace, config.lattice).search(start_xy, goal_xy)

    def result(
        failure: str | None,
        assignment: np.ndarray | None = None,
        priority: np.ndarray | None = None,
        trajectories: tuple[PiecewiseLinearTrajectory, ...] | None = None,
        offsets: np.ndarray | None = None,
    ) -> GapPlan:
        return GapPlan(trajectories, assignment, priority, offsets, time.perf_counter() - clock, failure)

    try:
        assignment = get_assignment(config.assignment)(start_xy, goal_xy, search.costs, generator)
    except ValueError:
        return result(_unassignable_reason(search))
    if not np.isfinite(search.costs[np.arange(len(assignment)), assignment]).all():  # greedy: blind to obstacles
        robot = int(np.flatnonzero(~np.isfinite(search.costs[np.arange(len(assignment)), assignment]))[0])
        return result(f"robot {robot}: {search.unreachable_reason(robot, int(assignment[robot]))}", assignment)

    paths: list[np.ndarray] = []
    for robot, goal in enumerate(assignment):
        if config.backend == "lattice":
            path: np.ndarray | str = search.path(robot, goal)
        else:
            path = _ompl_path(workspace, start_xy[robot], goal_xy[goal], config, int(generator.integers(1, 2**31)))
        if isinstance(path, str):
            return result(f"robot {robot}: {path}", assignment)
        paths.append(path)

    before = precedence_constraints(paths, start_xy, goal_xy[assignment], config.safety_distance)
    try:
        priority = random_priority_order(before, generator)
    except PrecedenceCycleError as error:
        return result(str(error), assignment)

    planned: dict[int, PiecewiseLinearTrajectory] = {}
    for rank, robot in enumerate(priority):
        higher = [planned[other] for other in priority[:rank]]
        moving = PiecewiseLinearTrajectory(paths[robot], config.max_speed)
        offset = least_start_offset(moving, higher, config.safety_distance, config.offset_tolerance)
        if offset is None:
            return result(f"robot {robot}: no start offset keeps it clear of higher-priority robots", assignment, priority)
        planned[robot] = moving.delayed(offset)
    trajectories = tuple(planned[robot] for robot in range(len(paths)))
    offsets = np.array([trajectory.start_time for trajectory in trajectories])
    return result(None, assignment, priority, trajectories, offsets)
