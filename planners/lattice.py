"""Workspace clearance geometry and the 8-connected lattice used by the GAP baseline.

The workspace is the square [-bound, bound]^2 with disk obstacles. A robot centre is *clear*
when the robot disk keeps the collision margin from every obstacle and wall, i.e. its distance
to obstacle k is >= R + r_k + delta and its distance to the boundary is >= R + delta, plus an
optional extra ``clearance`` (m) that planners executed under actuator noise use as a buffer.
World constants (bound, R, delta) come from :class:`envs.config.WorldConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import dijkstra

from envs.config import WorldConfig
from planners.assignment import positions_xy


@dataclass(frozen=True)
class LatticeConfig:
    """Discretisation of the workspace for the lattice search."""

    resolution: float = 0.1
    """Node spacing (m); the paper's GAP uses 0.1 m. Nodes sit at integer multiples of it."""
    connect_radius_cells: float = 2.0
    """Exact starts/goals connect to every visible valid node within this many cells."""


def point_segment_distances(points: np.ndarray, seg_start: np.ndarray, seg_end: np.ndarray) -> np.ndarray:
    """(Q, S) distances (m) from points (Q, 2) to segments seg_start (S, 2) -> seg_end (S, 2)."""
    direction = seg_end - seg_start
    length_sq = np.einsum("ij,ij->i", direction, direction)
    offset = points[:, None, :] - seg_start[None, :, :]
    projection = np.einsum("qsj,sj->qs", offset, direction)
    fraction = np.clip(
        np.divide(projection, length_sq, out=np.zeros_like(projection), where=length_sq > 0.0), 0.0, 1.0
    )
    return np.linalg.norm(offset - fraction[..., None] * direction[None, :, :], axis=-1)


class Workspace:
    """Walls plus disk obstacles, with clearance queries for a robot centre.

    Args:
        obstacle_centres: (K, 2) obstacle centres (m); K may be 0.
        obstacle_radii: (K,) obstacle radii (m).
        world: world constants (``bound``, ``robot_radius``, ``collision_margin``).
        clearance: extra distance (m) kept from obstacles and walls on top of R + delta (>= 0).
    """

    def __init__(self, obstacle_centres: np.ndarray, obstacle_radii: np.ndarray, world: WorldConfig,
                 clearance: float = 0.0) -> None:
        centres = np.asarray(obstacle_centres, dtype=np.float64)
        centres = centres.reshape(0, 2) if centres.size == 0 else centres
        radii = np.asarray(obstacle_radii, dtype=np.float64).reshape(-1)
        if centres.ndim != 2 or centres.shape[1] != 2 or centres.shape[0] != radii.shape[0]:
            raise ValueError(f"need obstacle_centres (K, 2) and obstacle_radii (K,), got {centres.shape} and {radii.shape}")
        if not (np.all(np.isfinite(centres)) and np.all(np.isfinite(radii)) and np.all(radii >= 0.0)):
            raise ValueError("obstacle centres and radii must be finite, radii non-negative")
        if not (np.isfinite(clearance) and clearance >= 0.0):
            raise ValueError(f"clearance must be finite and >= 0, got {clearance!r}")
        self.clearance = float(clearance)
        self.world = world
        self.obstacle_centres = centres
        self.obstacle_radii = radii
        self.inflated_radii: np.ndarray = radii + world.robot_radius + world.collision_margin + self.clearance
        """(K,) obstacle radii inflated by R + delta + clearance (m)."""
        self.wall_limit: float = world.bound - world.robot_radius - world.collision_margin - self.clearance
        """Largest clear |x| or |y| of a robot centre (m)."""

    def points_clear(self, points: np.ndarray, padding: float = 0.0) -> np.ndarray:
        """(P,) True where a robot centred at points (P, 2) is clear, with extra ``padding`` (m)."""
        inside = np.all(np.abs(points) <= self.wall_limit - padding, axis=1)
        offsets = points[:, None, :] - self.obstacle_centres[None, :, :]
        distance_sq = np.einsum("pkj,pkj->pk", offsets, offsets)
        return inside & np.all(distance_sq >= (self.inflated_radii + padding) ** 2, axis=1)

    def segments_clear(self, seg_start: np.ndarray, seg_end: np.ndarray) -> np.ndarray:
        """(S,) True where the whole straight motion seg_start (S, 2) -> seg_end (S, 2) is clear.

        Exact: walls bound a convex box (endpoints suffice); for each obstacle the distance from
        its centre to the segment is compared with the inflated radius.
        """
        ends_inside = np.all(np.abs(seg_start) <= self.wall_limit, axis=1) & np.all(
            np.abs(seg_end) <= self.wall_limit, axis=1
        )
        distances = point_segment_distances(self.obstacle_centres, seg_start, seg_end)
        return ends_inside & np.all(distances >= self.inflated_radii[:, None], axis=0)


class LatticeSearch:
    """Result of one multi-goal lattice search: costs, reasons and paths for every start/goal pair."""

    def __init__(
        self,
        costs: np.ndarray,
        predecessors: np.ndarray,
        node_positions: np.ndarray,
        start_nodes: np.ndarray,
        goal_nodes: np.ndarray,
        start_issues: list[str | None],
        goal_issues: list[str | None],
    ) -> None:
        self.costs = costs
        """(N, M) shortest collision-free path lengths (m); inf when unreachable."""
        self._predecessors = predecessors
        self._node_positions = node_positions
        self._start_nodes = start_nodes
        self._goal_nodes = goal_nodes
        self.start_issues = start_issues
        """(N,) why each start cannot join the lattice (in collision / no visible node), or None."""
        self.goal_issues = goal_issues
        """(M,) the same for each goal."""

    def unreachable_reason(self, start_index: int, goal_index: int) -> str | None:
        """Why goal ``goal_index`` cannot be reached from start ``start_index``; None if it can."""
        if np.isfinite(self.costs[start_index, goal_index]):
            return None
        issues = [
            f"start {start_index} {self.start_issues[start_index]}" if self.start_issues[start_index] else None,
            f"goal {goal_index} {self.goal_issues[goal_index]}" if self.goal_issues[goal_index] else None,
        ]
        found = [issue for issue in issues if issue is not None]
        if found:
            return "; ".join(found)
        return f"no collision-free lattice path from start {start_index} to goal {goal_index}"

    def path(self, start_index: int, goal_index: int) -> np.ndarray:
        """(P, 2) waypoints from the exact start to the exact goal; ValueError if unreachable."""
        reason = self.unreachable_reason(start_index, goal_index)
        if reason is not None:
            raise ValueError(reason)
        predecessors = self._predecessors[goal_index]
        node = self._start_nodes[start_index]
        nodes = [node]
        while node != self._goal_nodes[goal_index]:
            node = predecessors[node]
            nodes.append(node)
        return self._node_positions[nodes].copy()


class Lattice:
    """8-connected lattice of clear nodes with clear straight edges, weighted by length (m)."""

    _NEIGHBOUR_STEPS = np.array([[1, 0], [0, 1], [1, 1], [1, -1]])
    """Half of the 8-neighbourhood; the other half is the same edges reversed."""

    def __init__(self, workspace: Workspace, config: LatticeConfig = LatticeConfig()) -> None:
        if not config.resolution > 0.0 or not config.connect_radius_cells >= 1.0:
            raise ValueError("resolution must be > 0 and connect_radius_cells >= 1")
        self.workspace = workspace
        self.config = config
        max_index = int(np.floor(workspace.world.bound / config.resolution + 1e-9))
        indices = np.arange(-max_index, max_index + 1)
        side = indices.size
        grid_i, grid_j = np.meshgrid(indices, indices, indexing="ij")
        grid_ij = np.stack([grid_i.ravel(), grid_j.ravel()], axis=1)
        positions = grid_ij * config.resolution
        valid = workspace.points_clear(positions)
        self.node_positions: np.ndarray = positions[valid]
        """(V, 2) positions (m) of the valid lattice nodes."""
        node_of_cell = np.full(side * side, -1)
        node_of_cell[valid] = np.arange(valid.sum())
        sources, targets = [], []
        for step in self._NEIGHBOUR_STEPS:
            neighbour_ij = grid_ij + step
            inside = np.all((neighbour_ij >= -max_index) & (neighbour_ij <= max_index), axis=1)
            cell = np.flatnonzero(valid & inside)
            neighbour_cell = (neighbour_ij[cell, 0] + max_index) * side + neighbour_ij[cell, 1] + max_index
            both = node_of_cell[neighbour_cell] >= 0
            sources.append(node_of_cell[cell[both]])
            targets.append(node_of_cell[neighbour_cell[both]])
        source, target = np.concatenate(sources), np.concatenate(targets)
        clear = workspace.segments_clear(self.node_positions[source], self.node_positions[target])
        self._edge_source, self._edge_target = source[clear], target[clear]
        self._edge_length = np.linalg.norm(
            self.node_positions[self._edge_source] - self.node_positions[self._edge_target], axis=1
        )

    def _connections(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray, str | None]:
        """Valid nodes visible from ``point`` within the connect radius, their distances, and an issue."""
        if not self.workspace.points_clear(point[None])[0]:
            return np.empty(0, np.int64), np.empty(0), "is in collision with an obstacle or wall"
        radius = self.config.connect_radius_cells * self.config.resolution
        distances = np.linalg.norm(self.node_positions - point, axis=1)
        near = np.flatnonzero(distances <= radius)
        visible = near[self.workspace.segments_clear(np.repeat(point[None], near.size, 0), self.node_positions[near])]
        issue = None if visible.size else f"has no collision-free straight connection to a lattice node within {radius:g} m"
        return visible, distances[visible], issue

    def search(self, starts: np.ndarray, goals: np.ndarray) -> LatticeSearch:
        """Shortest lattice paths between all starts (N, 2) and goals (M, 2|3), one Dijkstra call.

        The graph is the lattice plus one extra node per exact start and goal. Arcs run from
        goals into the lattice, through it, and out to starts (plus a direct goal -> start arc
        when that straight segment is clear and within the connect radius), so no path can pass
        through another robot's start or goal node. Searching from the goal nodes over these
        reversed arcs gives every start-to-goal length (edges are symmetric).
        """
        start_xy, goal_xy = positions_xy(starts), positions_xy(goals)
        n_lattice, n_goals = len(self.node_positions), len(goal_xy)
        goal_nodes = n_lattice + np.arange(n_goals)
        start_nodes = n_lattice + n_goals + np.arange(len(start_xy))
        sources = [self._edge_source, self._edge_target]
        targets = [self._edge_target, self._edge_source]
        weights = [self._edge_length, self._edge_length]
        goal_issues, start_issues = [], []
        for goal_node, goal in zip(goal_nodes, goal_xy):
            nodes, lengths, issue = self._connections(goal)
            sources.append(np.full(nodes.size, goal_node))
            targets.append(nodes)
            weights.append(lengths)
            goal_issues.append(issue)
        for start_node, start in zip(start_nodes, start_xy):
            nodes, lengths, issue = self._connections(start)
            sources.append(nodes)
            targets.append(np.full(nodes.size, start_node))
            weights.append(lengths)
            start_issues.append(issue)
        direct_lengths = np.linalg.norm(goal_xy[:, None, :] - start_xy[None, :, :], axis=-1)
        goal_index, start_index = np.nonzero(direct_lengths <= self.config.connect_radius_cells * self.config.resolution)
        direct_clear = self.workspace.segments_clear(goal_xy[goal_index], start_xy[start_index])
        sources.append(goal_nodes[goal_index[direct_clear]])
        targets.append(start_nodes[start_index[direct_clear]])
        weights.append(direct_lengths[goal_index[direct_clear], start_index[direct_clear]])
        n_nodes = n_lattice + n_goals + len(start_xy)
        graph = scipy.sparse.csr_matrix(
            (np.concatenate(weights), (np.concatenate(sources), np.concatenate(targets))), shape=(n_nodes, n_nodes)
        )
        distances, predecessors = dijkstra(graph, directed=True, indices=goal_nodes, return_predecessors=True)
        return LatticeSearch(
            costs=distances[:, start_nodes].T.copy(),
            predecessors=predecessors,
            node_positions=np.vstack([self.node_positions, goal_xy, start_xy]),
            start_nodes=start_nodes,
            goal_nodes=goal_nodes,
            start_issues=start_issues,
            goal_issues=goal_issues,
        )

    def cost_matrix(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """(N, M) shortest collision-free lattice path lengths (m) from starts to goals; inf if unreachable."""
        return self.search(starts, goals).costs

    def path(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """(P, 2) shortest lattice path from the exact start (2,) to the exact goal (2,|3,).

        Raises ValueError with the reason when the goal is unreachable.
        """
        return self.search(np.atleast_2d(start), np.atleast_2d(goal)).path(0, 0)
