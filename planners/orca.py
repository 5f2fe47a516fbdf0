"""ORCA (optimal reciprocal collision avoidance, van den Berg et al. 2011) with RVO2's semantics, batched.

Everything is an array over ``B`` environments of ``N`` robots; there is no Python loop over
environments or robots, only over constraint slots. Units: m, s, m/s.

Constraints
-----------
Each robot gets one half-plane ``{v : normal . v >= offset}`` per constraint slot (RVO2 stores the
same line as a point and a direction, permitted side on the left):

- *agents*: the other robots whose centre is closer than ``neighbor_dist`` (strictly), at most
  ``max_neighbors``, nearest first. With ``u, n = boundary_escape(p_j - p_i, v_i - v_j, 2 radius,
  time_horizon, overlap_time=dt)`` (``envs/velocity_obstacle/``, the one home of the VO
  geometry) the half-plane is ``(v - (v_i + u / 2)) . n >= 0``: reciprocal, each robot takes half.
  Overlapping pairs use RVO2's cut-off disk at the time step (they separate within one step).
- *disk obstacles* (static): full responsibility, ``(v - (v_i + u)) . n >= 0`` with the VO of the
  disk inflated to ``radius + margin / 2 + r_k`` and horizon ``time_horizon_obst``; considered when
  the surface is within ``time_horizon_obst * max_speed + radius + margin / 2`` (RVO2's obstacle
  range). Overlaps use the cut-off disk at the time step as well (not RVO2's polygon half-plane
  ``v . (p_k - p_i) <= 0``, which would let actuator noise random-walk a robot into the obstacle).
- *walls* of ``[-bound, bound]^2`` (static, full responsibility, own horizon ``time_horizon_wall``):
  with ``gap = bound - radius - margin / 2 - p . e`` toward the wall with outward normal ``e``:
  ``v . e <= gap / time_horizon_wall``, or ``<= gap / dt`` when ``gap < 0`` (push back out).
  Considered when ``gap < time_horizon_wall * max_speed``.

Disk obstacles and walls are the *hard* constraints (RVO2's obstacle lines), ordered first.

Solver
------
RVO2's 2-D linear program inside the speed disc ``|v| <= max_speed``: ``linear_program_2`` starts
from the preferred velocity (clipped to the disc) and, line by line, re-optimises on the boundary
of every violated line (``linear_program_1``, a 1-D LP on that line against all previous lines and
the disc), which yields the velocity in the feasible region nearest to the preferred one. When
the region is empty, ``linear_program_3`` minimises the largest violation of the *agent* lines
while keeping the hard lines: for each line still violated by more than the current optimum it
solves a direction-optimising LP over the hard lines and the bisectors
``(n_j - n_i) . v >= c_j - c_i`` of the earlier agent lines.

Non-holonomic robots (``direction`` given) are restricted to the segment ``{s d : |s| <= max_speed}``;
the same half-planes then give a 1-D LP on that segment (nearest feasible point to the target's
projection), and when it is empty, the segment point minimising the largest agent violation within
the hard-feasible interval. Any velocity inside a robot's own half-planes keeps ORCA's pairwise
guarantee, so holonomic and non-holonomic robots may be mixed.

Beyond RVO2 (opt-in, ``OrcaConfig.repair_passes``, default 0 = RVO2 exactly): when the fallback
leaves a robot short on a pair (boxed in by obstacles, walls or other robots), the pair's other
robot is re-solved with that shortfall added to its own half (:func:`repair_reciprocity`). In the
world's episodes every collision of plain ORCA came from such infeasible programs; two passes
removed them (see ``planners/rvo.py``).

Radius
------
``radius = R + margin / 2 + buffer`` (``OrcaConfig.from_world``): two robots keep centre distance
``2 radius = 2R + delta + 2 buffer``, i.e. the world's contact distance ``2R + delta`` plus
``2 buffer``; obstacles and walls likewise keep ``R + delta + buffer``. The buffer absorbs the
world's actuator noise (sigma 0.05 N -> about 0.005 m/s per velocity component, 0.5 mm per step):
whatever noise pushes into the buffer, the cut-off constraints push back out on the next step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from envs.velocity_obstacle import boundary_escape

if TYPE_CHECKING:
    from envs.config import WorldConfig

_PARALLEL_EPS = 1e-9  # |sin| between two lines below which they count as parallel (RVO2: RVO_EPSILON)
_WALL_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])  # outward: x = +b, -b, y = +b, -b


@dataclass(frozen=True)
class OrcaConfig:
    """ORCA parameters (RVO2's agent parameters plus our disk obstacles and walls).

    ``radius`` is the robot radius ORCA plans with: ``R + margin / 2 + buffer`` (see the module
    docstring), so a pair keeps ``2R + delta + 2 buffer``. ``margin`` is the world's collision margin
    delta; disk obstacles and walls are inflated by ``margin / 2`` on their side. ``bound = None``
    means no walls.
    """

    neighbor_dist: float = 0.25  # m, centre distance (RVO2 neighborDist)
    max_neighbors: int = 10
    time_horizon: float = 1.0  # s, agents
    time_horizon_obst: float = 0.5  # s, disk obstacles
    time_horizon_wall: float = 0.5  # s, walls
    max_speed: float = 0.5  # m/s
    radius: float = 0.059  # m, R + margin / 2 + buffer
    margin: float = 0.01  # m, collision margin delta
    bound: float | None = 1.0  # m, walls of [-bound, bound]^2 (None: no walls)
    repair_passes: int = 0  # reciprocity repair passes (repair_reciprocity); 0 = RVO2 exactly

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "bound" and value is None:
                continue
            if f.name in ("max_neighbors", "repair_passes"):
                if not (isinstance(value, (int, np.integer)) and value >= 0):
                    raise ValueError(f"{f.name}: must be an int >= 0, got {value!r}")
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"{f.name}: must be finite, got {value!r}")
            if f.name == "margin" and value < 0 or f.name != "margin" and value <= 0:
                raise ValueError(f"{f.name}: must be {'>= 0' if f.name == 'margin' else '> 0'}, got {value!r}")

    @classmethod
    def from_world(cls, world: "WorldConfig", buffer: float = 0.004, **overrides: float) -> "OrcaConfig":
        """ORCA settings for an ``envs.config.WorldConfig``: ``radius = R + delta / 2 + buffer``,
        ``neighbor_dist = sensing_radius + R`` (a neighbour whose surface is sensed), the world's
        max speed, margin and bound; ``overrides`` replace any field."""
        values = dict(neighbor_dist=world.sensing_radius + world.robot_radius, max_speed=world.max_speed,
                      radius=world.robot_radius + world.collision_margin / 2 + buffer,
                      margin=world.collision_margin, bound=world.bound)
        values.update(overrides)
        return cls(**values)


class OrcaLines(NamedTuple):
    """Half-planes ``{v : nx vx + ny vy >= offset}`` of ``R = B * N`` robots (rows b-major), slots ``L``.

    Slots ``[0, hard)`` are disk obstacles then walls (kept hard by the fallback), the rest agents,
    nearest first. Invalid slots are ignored everywhere.
    """

    nx: np.ndarray  # (R, L)
    ny: np.ndarray  # (R, L)
    offset: np.ndarray  # (R, L) m/s
    valid: np.ndarray  # (R, L) bool
    hard: int
    partner: np.ndarray | None = None  # (R, L - hard) int: row of the other robot of each agent slot, -1 if invalid


class OrcaResult(NamedTuple):
    """Velocities and solver diagnostics."""

    velocity: np.ndarray  # (B, N, 2) m/s
    infeasible: np.ndarray  # (B, N) bool: the LP was empty and the fallback (linear_program_3) ran
    neighbors: np.ndarray  # (B, N) int: agent constraints used


# --------------------------------------------------------------------------------------------------
# Constraint construction.


def _pack(rows: np.ndarray, count: int, limit: int | None, *columns: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Scatter entries of rows ``rows`` (ascending, in slot order within a row) into dense ``(count, width)``
    arrays, slot = rank within the row; ranks ``>= limit`` are dropped. Returns the arrays and validity."""
    per_row = np.bincount(rows, minlength=count)
    rank = np.arange(rows.size) - (np.cumsum(per_row) - per_row)[rows]
    if limit is not None and rows.size and rank.max() >= limit:
        keep = rank < limit
        rows, rank, columns = rows[keep], rank[keep], tuple(column[keep] for column in columns)
    width = int(rank.max()) + 1 if rows.size else 0
    valid = np.zeros((count, width), dtype=bool)
    valid[rows, rank] = True
    dense = []
    for column in columns:
        array = np.zeros((count, width))
        array[rows, rank] = column
        dense.append(array)
    return dense, valid


def orca_lines(positions: np.ndarray, velocities: np.ndarray, obstacle_centres: np.ndarray | None,
               obstacle_radii: np.ndarray | None, config: OrcaConfig, dt: float) -> OrcaLines:
    """ORCA half-planes for ``B`` worlds: positions/velocities ``(B, N, 2)``, obstacles ``(B, K, 2)``/``(B, K)``.

    Only the constraints in range are built (geometry is evaluated on those pairs only) and packed
    into as few slots as the busiest robot needs: hard lines (disk obstacles in index order, then
    walls +x, -x, +y, -y), then agents nearest first.
    """
    positions = np.asarray(positions, dtype=np.float64)
    velocities = np.asarray(velocities, dtype=np.float64)
    worlds, robots, _ = positions.shape
    if velocities.shape != positions.shape:
        raise ValueError(f"velocities: expected shape {positions.shape}, got {velocities.shape}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: must be finite and > 0, got {dt!r}")
    if obstacle_centres is None or obstacle_radii is None:
        obstacle_centres, obstacle_radii = np.zeros((worlds, 0, 2)), np.zeros((worlds, 0))
    obstacle_centres = np.asarray(obstacle_centres, dtype=np.float64)
    obstacle_radii = np.asarray(obstacle_radii, dtype=np.float64)
    if obstacle_radii.ndim != 2:
        raise ValueError(f"obstacle_radii: expected shape (B, K), got {obstacle_radii.shape}")
    obstacles = obstacle_radii.shape[1]
    if obstacle_centres.shape != (worlds, obstacles, 2) or obstacle_radii.shape != (worlds, obstacles):
        raise ValueError(f"obstacles: expected centres (B, K, 2) and radii (B, K), got {obstacle_centres.shape} "
                         f"and {obstacle_radii.shape}")
    rows = worlds * robots
    flat_position = positions.reshape(rows, 2)
    flat_velocity = velocities.reshape(rows, 2)
    half_margin = config.margin / 2
    hard_rows, hard_nx, hard_ny, hard_offset = [], [], [], []

    if obstacles:  # disk obstacles in range, full responsibility
        rel = obstacle_centres[:, None, :, :] - positions[:, :, None, :]  # (B, N, K, 2)
        surface = np.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2) - obstacle_radii[:, None, :]
        world, robot, obstacle = np.nonzero(surface < config.time_horizon_obst * config.max_speed + config.radius
                                            + half_margin)
        row = world * robots + robot
        own = flat_velocity[row]
        u, normal = boundary_escape(rel[world, robot, obstacle], own,
                                    config.radius + half_margin + obstacle_radii[world, obstacle],
                                    config.time_horizon_obst, overlap_time=dt)
        hard_rows.append(row * 8 + 0)  # sort key: obstacles (index order) before walls
        hard_nx.append(normal[:, 0])
        hard_ny.append(normal[:, 1])
        hard_offset.append(normal[:, 0] * (own[:, 0] + u[:, 0]) + normal[:, 1] * (own[:, 1] + u[:, 1]))
    if config.bound is not None:  # walls in range: v . e <= gap / tau (or gap / dt when inside)
        gap = config.bound - config.radius - half_margin - flat_position @ _WALL_NORMALS.T  # (R, 4)
        row, wall = np.nonzero(gap < config.time_horizon_wall * config.max_speed)
        gap = gap[row, wall]
        hard_rows.append(row * 8 + 1 + wall)
        hard_nx.append(-_WALL_NORMALS[wall, 0])
        hard_ny.append(-_WALL_NORMALS[wall, 1])
        hard_offset.append(-np.where(gap >= 0, gap / config.time_horizon_wall, gap / dt))
    if hard_rows:
        key = np.concatenate(hard_rows)
        order = np.argsort(key, kind="stable")
        (h_nx, h_ny, h_offset), h_valid = _pack(key[order] // 8, rows, None, np.concatenate(hard_nx)[order],
                                                np.concatenate(hard_ny)[order], np.concatenate(hard_offset)[order])
    else:
        h_nx = h_ny = h_offset = np.zeros((rows, 0))
        h_valid = np.zeros((rows, 0), dtype=bool)

    a_nx = a_ny = a_offset = np.zeros((rows, 0))
    a_valid = np.zeros((rows, 0), dtype=bool)
    partner = np.zeros((rows, 0), dtype=np.int64)
    if robots > 1 and config.max_neighbors > 0:  # agents within neighbor_dist, nearest first, reciprocal
        rel = positions[:, None, :, :] - positions[:, :, None, :]  # rel[b, i, j] = p_j - p_i
        dist_sq = rel[..., 0] ** 2 + rel[..., 1] ** 2
        range_sq = config.neighbor_dist ** 2
        near = dist_sq < range_sq
        near[:, np.arange(robots), np.arange(robots)] = False
        world, robot, other = np.nonzero(near)
        if world.size:
            row = world * robots + robot
            order = np.argsort(row + dist_sq[world, robot, other] / range_sq, kind="stable")  # rows stay ascending
            world, robot, other, row = world[order], robot[order], other[order], row[order]
            own = flat_velocity[row]
            u, normal = boundary_escape(rel[world, robot, other], own - velocities[world, other], 2.0 * config.radius,
                                        config.time_horizon, overlap_time=dt)
            offset = normal[:, 0] * (own[:, 0] + 0.5 * u[:, 0]) + normal[:, 1] * (own[:, 1] + 0.5 * u[:, 1])
            (a_nx, a_ny, a_offset, a_partner), a_valid = _pack(row, rows, config.max_neighbors, normal[:, 0],
                                                               normal[:, 1], offset, world * robots + other)
            partner = np.where(a_valid, a_partner, -1).astype(np.int64)
    return OrcaLines(np.concatenate([h_nx, a_nx], axis=1), np.concatenate([h_ny, a_ny], axis=1),
                     np.concatenate([h_offset, a_offset], axis=1), np.concatenate([h_valid, a_valid], axis=1),
                     h_nx.shape[1], partner)


# --------------------------------------------------------------------------------------------------
# Linear programs (RVO2's linearProgram1/2/3), batched over rows.


def _linear_program_1(nx: np.ndarray, ny: np.ndarray, offset: np.ndarray, valid: np.ndarray, radius: np.ndarray,
                      target: np.ndarray, direction_mode: bool) -> tuple[np.ndarray, np.ndarray]:
    """Optimum on the boundary of the last line against the earlier lines and the disc.

    Arrays ``(r, i + 1)``; the line is ``q + t d`` with ``q = offset n`` and ``d = (ny, -nx)``.
    Returns the point ``(r, 2)`` and whether the 1-D problem is empty ``(r,)``.
    """
    line_x, line_y, line_c = nx[:, -1], ny[:, -1], offset[:, -1]
    qx, qy, dx, dy = line_c * line_x, line_c * line_y, line_y, -line_x
    discriminant = radius * radius - line_c * line_c
    empty = discriminant < 0
    half = np.sqrt(np.maximum(discriminant, 0.0))
    low, high = -half, half
    if nx.shape[1] > 1:
        px, py, pc, pv = nx[:, :-1], ny[:, :-1], offset[:, :-1], valid[:, :-1]
        along = px * dx[:, None] + py * dy[:, None]  # n_j . d
        slack = pc - (px * qx[:, None] + py * qy[:, None])  # c_j - n_j . q: need t * along >= slack
        parallel = np.abs(along) <= _PARALLEL_EPS
        empty |= (pv & parallel & (slack > 0)).any(axis=1)
        t = slack / np.where(parallel, 1.0, along)
        usable = pv & ~parallel
        low = np.maximum(low, np.where(usable & (along > 0), t, -np.inf).max(axis=1))
        high = np.minimum(high, np.where(usable & (along < 0), t, np.inf).min(axis=1))
        empty |= low > high
    if direction_mode:
        t = np.where(target[:, 0] * dx + target[:, 1] * dy > 0, high, low)
    else:
        t = np.clip(target[:, 0] * dx + target[:, 1] * dy, low, high)  # q . d = 0
    return np.stack([qx + t * dx, qy + t * dy], axis=1), empty


def _linear_program_2(nx: np.ndarray, ny: np.ndarray, offset: np.ndarray, valid: np.ndarray, radius: np.ndarray,
                      target: np.ndarray, direction_mode: bool) -> tuple[np.ndarray, np.ndarray]:
    """Incremental 2-D LP: nearest point to ``target`` (or furthest along the unit ``target`` with
    ``direction_mode``) in the disc ``|v| <= radius`` and all valid half-planes.

    Returns the result ``(r, 2)`` and, per row, the index of the line at which the problem became
    empty (``L`` when feasible); on failure the result is the optimum of the lines before it.
    """
    rows, lines = offset.shape
    if direction_mode:
        result = target * radius[:, None]
    else:
        speed = np.sqrt(target[:, 0] ** 2 + target[:, 1] ** 2)
        result = target * np.minimum(1.0, radius / np.where(speed > 0, speed, 1.0))[:, None]
    failed_at = np.full(rows, lines)
    alive = np.ones(rows, dtype=bool)
    for i in range(lines):
        violated = valid[:, i] & alive & (offset[:, i] - nx[:, i] * result[:, 0] - ny[:, i] * result[:, 1] > 0)
        hit = np.flatnonzero(violated)
        if hit.size == 0:
            continue
        point, empty = _linear_program_1(nx[hit, :i + 1], ny[hit, :i + 1], offset[hit, :i + 1], valid[hit, :i + 1],
                                         radius[hit], target[hit], direction_mode)
        result[hit[~empty]] = point[~empty]
        failed_at[hit[empty]] = i
        alive[hit[empty]] = False
    return result, failed_at


def _linear_program_3(lines: OrcaLines, begin: np.ndarray, radius: np.ndarray, result: np.ndarray) -> np.ndarray:
    """Minimise the largest violation of the agent lines, hard lines kept (rows of ``lines``).

    ``begin`` ``(r,)``: first line to consider per row (where linear_program_2 failed, >= hard);
    ``result`` ``(r, 2)`` the partial optimum, updated in place and returned.
    """
    nx, ny, offset, valid, hard = lines.nx, lines.ny, lines.offset, lines.valid, lines.hard
    total = offset.shape[1]
    distance = np.zeros(len(begin))
    for i in range(int(begin.min()), total):
        violation = offset[:, i] - nx[:, i] * result[:, 0] - ny[:, i] * result[:, 1]
        hit = np.flatnonzero(valid[:, i] & (begin <= i) & (violation > distance))
        if hit.size == 0:
            continue
        ix, iy, ic = nx[hit, i:i + 1], ny[hit, i:i + 1], offset[hit, i:i + 1]
        # Bisectors of earlier agent lines j with line i: violation_j <= violation_i.
        jx, jy, jc = nx[hit, hard:i] - ix, ny[hit, hard:i] - iy, offset[hit, hard:i] - ic
        length = np.sqrt(jx * jx + jy * jy)
        # Same direction (n_j = n_i): RVO2 skips the pair; opposite directions give the midline.
        same = (np.abs(nx[hit, hard:i] * iy - ny[hit, hard:i] * ix) <= _PARALLEL_EPS) & (
            nx[hit, hard:i] * ix + ny[hit, hard:i] * iy > 0)
        scale = 1.0 / np.where(same | (length == 0), 1.0, length)
        projected_valid = valid[hit, hard:i] & ~same & (length > 0)
        point, failed_at = _linear_program_2(
            np.concatenate([nx[hit, :hard], jx * scale], axis=1), np.concatenate([ny[hit, :hard], jy * scale], axis=1),
            np.concatenate([offset[hit, :hard], jc * scale], axis=1),
            np.concatenate([valid[hit, :hard], projected_valid], axis=1),
            radius[hit], np.concatenate([ix, iy], axis=1), direction_mode=True)
        ok = failed_at == hard + jx.shape[1]  # RVO2 keeps the previous result if this LP fails (numerically)
        result[hit[ok]] = point[ok]
        distance[hit] = offset[hit, i] - nx[hit, i] * result[hit, 0] - ny[hit, i] * result[hit, 1]
    return result


def solve(lines: OrcaLines, preferred: np.ndarray, max_speed: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """New velocities ``(R, 2)`` nearest to ``preferred`` ``(R, 2)`` within the lines and the speed
    disc, with RVO2's fallback; also returns which rows were infeasible ``(R,)``.

    Rows whose clipped preferred velocity violates no line are answered at once; only the others
    enter the incremental programs.
    """
    preferred = np.asarray(preferred, dtype=np.float64)
    rows = preferred.shape[0]
    radius = np.broadcast_to(np.asarray(max_speed, dtype=np.float64), (rows,))
    speed = np.sqrt(preferred[:, 0] ** 2 + preferred[:, 1] ** 2)
    result = preferred * np.minimum(1.0, radius / np.where(speed > 0, speed, 1.0))[:, None]
    infeasible = np.zeros(rows, dtype=bool)
    total = lines.offset.shape[1]
    if total == 0:
        return result, infeasible
    violated = lines.valid & (lines.offset - lines.nx * result[:, 0:1] - lines.ny * result[:, 1:2] > 0)
    active = np.flatnonzero(violated.any(axis=1))
    if active.size == 0:
        return result, infeasible
    sub = OrcaLines(lines.nx[active], lines.ny[active], lines.offset[active], lines.valid[active], lines.hard)
    sub_result, failed_at = _linear_program_2(sub.nx, sub.ny, sub.offset, sub.valid, radius[active],
                                              preferred[active], False)
    bad = np.flatnonzero(failed_at < total)
    if bad.size:
        worst = OrcaLines(sub.nx[bad], sub.ny[bad], sub.offset[bad], sub.valid[bad], lines.hard)
        sub_result[bad] = _linear_program_3(worst, np.maximum(failed_at[bad], lines.hard), radius[active][bad],
                                            sub_result[bad])
        infeasible[active[bad]] = True
    result[active] = sub_result
    return result, infeasible


def repair_reciprocity(lines: OrcaLines, preferred: np.ndarray, max_speed: float | np.ndarray, velocity: np.ndarray,
                       infeasible: np.ndarray, passes: int, direction: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Hand the responsibility a robot could not take to its partner (not in RVO2; ``passes = 0`` is RVO2).

    ORCA splits each pair's avoidance in halves: robot i's line asks ``slack_i = n . v_i - c_i >= 0``
    and its partner's ``slack_j >= 0``; the pair is safe when ``slack_i + slack_j >= 0``. When the
    fallback leaves ``slack_i < 0`` (robot i is boxed in by obstacles, walls or other robots), each
    pass raises the partner's offset on that pair by ``-slack_i`` and re-solves the partners, so a
    partner with room to spare takes over the missing share. With ``direction`` ``(R, 2)`` the
    partners are re-solved on their segments (:func:`solve_on_segment`). Returns the updated
    velocity and infeasible mask.
    """
    if passes <= 0 or lines.partner is None or lines.partner.size == 0:
        return velocity, infeasible
    hard = lines.hard
    rows, slots = np.nonzero(lines.partner >= 0)
    if rows.size == 0:
        return velocity, infeasible
    total = lines.offset.shape[0]
    partners = lines.partner[rows, slots]
    key = rows * total + partners  # pair entries (i, j); rows ascending
    order = np.argsort(key, kind="stable")
    reverse_key = partners * total + rows
    position = np.minimum(np.searchsorted(key[order], reverse_key), key.size - 1)
    found = key[order][position] == reverse_key
    reverse = order[position]  # entry (j, i) of each entry (i, j), where found
    base = lines.offset[rows, hard + slots]
    normal_x, normal_y = lines.nx[rows, hard + slots], lines.ny[rows, hard + slots]
    velocity, infeasible = velocity.copy(), infeasible.copy()
    extra = np.zeros_like(base)
    for _ in range(passes):
        slack = normal_x * velocity[rows, 0] + normal_y * velocity[rows, 1] - base
        shortfall = np.maximum(-slack, 0.0)
        wanted = np.where(found, shortfall[reverse], 0.0)  # what my partner failed to take on our pair
        raise_rows = np.unique(rows[wanted > extra + 1e-12])
        if raise_rows.size == 0:
            break
        extra = np.maximum(extra, wanted)
        offset = lines.offset.copy()
        offset[rows, hard + slots] = base + extra
        sub = OrcaLines(lines.nx[raise_rows], lines.ny[raise_rows], offset[raise_rows], lines.valid[raise_rows], hard)
        limit = np.broadcast_to(np.asarray(max_speed, dtype=np.float64), (total,))[raise_rows]
        if direction is None:
            new_velocity, new_infeasible = solve(sub, preferred[raise_rows], limit)
        else:
            new_velocity, new_infeasible = solve_on_segment(sub, preferred[raise_rows], direction[raise_rows], limit)
        velocity[raise_rows] = new_velocity
        infeasible[raise_rows] |= new_infeasible
    return velocity, infeasible


def solve_on_segment(lines: OrcaLines, target: np.ndarray, direction: np.ndarray,
                     max_speed: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities ``s d`` on the segment ``|s| <= max_speed`` along unit ``direction`` ``(R, 2)``.

    Feasible rows get the feasible ``s`` nearest to ``target . d``; infeasible ones the ``s`` within
    the hard-feasible interval that minimises the largest agent violation (``s = 0`` when even the
    hard lines leave nothing). Returns velocities ``(R, 2)`` and the infeasible mask ``(R,)``.
    """
    target = np.asarray(target, dtype=np.float64)
    direction = np.asarray(direction, dtype=np.float64)
    rows = target.shape[0]
    limit = np.broadcast_to(np.asarray(max_speed, dtype=np.float64), (rows,))
    along = lines.nx * direction[:, 0:1] + lines.ny * direction[:, 1:2]  # need s * along >= offset
    parallel = np.abs(along) <= _PARALLEL_EPS
    s_bound = lines.offset / np.where(parallel, 1.0, along)
    usable = lines.valid & ~parallel
    blocked = lines.valid & parallel & (lines.offset > 0)

    def interval(columns: slice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u, a, b = usable[:, columns], along[:, columns], s_bound[:, columns]
        low = np.maximum(-limit, np.where(u & (a > 0), b, -np.inf).max(axis=1, initial=-np.inf))
        high = np.minimum(limit, np.where(u & (a < 0), b, np.inf).min(axis=1, initial=np.inf))
        return low, high, (low <= high) & ~blocked[:, columns].any(axis=1)

    low, high, feasible = interval(slice(None))
    s = np.clip(np.einsum("ri,ri->r", target, direction), low, high)
    infeasible = ~feasible
    bad = np.flatnonzero(infeasible)
    if bad.size:
        hard_low, hard_high, hard_ok = (x[bad] for x in interval(slice(0, lines.hard)))
        a = along[bad, lines.hard:]
        c = lines.offset[bad, lines.hard:]
        v = lines.valid[bad, lines.hard:]
        # max_j (c_j - s a_j) is convex piecewise linear: its minimum over [low, high] is an end or a crossing.
        first, second = np.triu_indices(a.shape[1], 1)
        denominator = a[:, first] - a[:, second]
        crossing = (c[:, first] - c[:, second]) / np.where(np.abs(denominator) > _PARALLEL_EPS, denominator, np.nan)
        candidates = np.concatenate([hard_low[:, None], hard_high[:, None], crossing], axis=1)
        candidates = np.where(np.isfinite(candidates), np.clip(candidates, hard_low[:, None], hard_high[:, None]),
                              hard_low[:, None])
        worst = np.where(v[:, None, :], c[:, None, :] - candidates[:, :, None] * a[:, None, :], -np.inf).max(axis=2, initial=-np.inf)
        best = candidates[np.arange(bad.size), np.argmin(worst, axis=1)]
        s[bad] = np.where(hard_ok, best, 0.0)
    return s[:, None] * direction, infeasible


def orca_velocities(positions: np.ndarray, velocities: np.ndarray, preferred: np.ndarray,
                    obstacle_centres: np.ndarray | None, obstacle_radii: np.ndarray | None, config: OrcaConfig,
                    dt: float, direction: np.ndarray | None = None, return_info: bool = False
                    ) -> np.ndarray | OrcaResult:
    """ORCA velocities ``(B, N, 2)`` for ``B`` worlds of ``N`` robots.

    ``positions``, current ``velocities`` and ``preferred`` velocities ``(B, N, 2)``; static disk
    obstacles ``(B, K, 2)``/``(B, K)`` (or None); ``dt`` the time step (s), used for overlapping
    pairs. ``direction`` ``(B, N, 2)`` unit vectors restricts each robot to ``{s d}`` (unicycles).
    With ``return_info`` an :class:`OrcaResult` with solver diagnostics is returned instead.
    """
    positions = np.asarray(positions, dtype=np.float64)
    worlds, robots, _ = positions.shape
    preferred = np.asarray(preferred, dtype=np.float64)
    if preferred.shape != positions.shape:
        raise ValueError(f"preferred: expected shape {positions.shape}, got {preferred.shape}")
    lines = orca_lines(positions, velocities, obstacle_centres, obstacle_radii, config, dt)
    flat = preferred.reshape(-1, 2)
    if direction is None:
        velocity, infeasible = solve(lines, flat, config.max_speed)
        velocity, infeasible = repair_reciprocity(lines, flat, config.max_speed, velocity, infeasible,
                                                  config.repair_passes)
    else:
        flat_direction = np.asarray(direction, dtype=np.float64).reshape(-1, 2)
        velocity, infeasible = solve_on_segment(lines, flat, flat_direction, config.max_speed)
        velocity, infeasible = repair_reciprocity(lines, flat, config.max_speed, velocity, infeasible,
                                                  config.repair_passes, flat_direction)
    velocity = velocity.reshape(worlds, robots, 2)
    if not return_info:
        return velocity
    neighbors = lines.valid[:, lines.hard:].sum(axis=1).reshape(worlds, robots)
    return OrcaResult(velocity, infeasible.reshape(worlds, robots), neighbors)
