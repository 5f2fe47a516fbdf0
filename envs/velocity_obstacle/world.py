"""The world's slot rules and its fused entry point ``project_world``.

A world holds ``B`` environments of ``N`` disk robots, ``K`` static disk obstacles and the walls of
``[-bound, bound]^2``. Each robot's VOs follow one set of slot rules (``_world_cone``, ``_world_wall``),
used both by ``disk_and_wall_obstacles`` (which materialises a ``VelocityObstacles`` batch, for tests,
figures and planners) and by ``project_world`` (which fills each robot's scratch straight from the world
state inside the kernel and projects its command, giving the same bits). Both inflate every combined
radius (and shrink every wall clearance) by ``inflation``, by default the world's contact tolerance
``envs.collision.CONTACT_TOLERANCE``: a pair within it of the contact distance is touching, and its VO
is the half-plane of separating and tangential velocities.
"""

from __future__ import annotations

import math

import numpy as np

from envs.collision import CONTACT_TOLERANCE
from envs.velocity_obstacle.batch import ProjectionResult, VelocityObstacleConfig, VelocityObstacles
from envs.velocity_obstacle.geometry import _helper, _inlined, _kernel, _put_cone, _put_wall
from envs.velocity_obstacle.projection import _MIN, _MODES, _project_row, _scratch

# --------------------------------------------------------------------------------------------------
# Slot rules of the env's worlds (disk robots, disk obstacles, walls of [-bound, bound]^2).


@_helper
def _world_cone(positions: np.ndarray, velocities: np.ndarray, obstacle_centres: np.ndarray,
                obstacle_radii: np.ndarray, b: int, n: int, slot: int, robot_radius: float, margin: float,
                sensing_radius: float, inflation: float) -> tuple:
    """Cone slot ``slot`` of robot ``n`` in world ``b``: rel_pos (2, m), apex (2, m/s), radius (m), valid.

    Slots: the other robots in index order, then the obstacles (see ``disk_and_wall_obstacles``).
    """
    x, y = positions[b, n, 0], positions[b, n, 1]
    others = positions.shape[1] - 1
    if slot < others:
        j = slot + (1 if slot >= n else 0)
        px, py = positions[b, j, 0] - x, positions[b, j, 1] - y
        apex_x, apex_y, other_radius = velocities[b, j, 0], velocities[b, j, 1], robot_radius
    else:
        k = slot - others
        px, py = obstacle_centres[b, k, 0] - x, obstacle_centres[b, k, 1] - y
        apex_x, apex_y, other_radius = 0.0, 0.0, obstacle_radii[b, k]
    radius = robot_radius + other_radius + margin + inflation
    reach = sensing_radius + other_radius
    return px, py, apex_x, apex_y, radius, px * px + py * py <= reach * reach  # |p| - r_o <= s


@_helper
def _world_wall(x: float, y: float, wall: int, robot_radius: float, margin: float, bound: float,
                sensing_radius: float, inflation: float) -> tuple:
    """Wall slot ``wall`` (normals +x, -x, +y, -y) of a robot at ``(x, y)``: normal (2), gap (m), valid."""
    if wall == 0:
        normal_x, normal_y, toward = 1.0, 0.0, x
    elif wall == 1:
        normal_x, normal_y, toward = -1.0, 0.0, -x
    elif wall == 2:
        normal_x, normal_y, toward = 0.0, 1.0, y
    else:
        normal_x, normal_y, toward = 0.0, -1.0, -y
    clearance = bound - robot_radius - margin - inflation
    return normal_x, normal_y, max(clearance - toward, 0.0), bound - toward <= sensing_radius


@_inlined
def _load_world_row(positions: np.ndarray, velocities: np.ndarray, obstacle_centres: np.ndarray,
                    obstacle_radii: np.ndarray, b: int, n: int, robot_radius: float, margin: float, bound: float,
                    sensing_radius: float, inflation: float, time_horizon: float, cones: np.ndarray,
                    overlap: np.ndarray, walls: np.ndarray) -> tuple:
    """Scratch of robot ``n`` of world ``b`` built from the world state; returns the valid cone and wall counts."""
    m = 0
    for slot in range(cones.shape[0]):
        px, py, apex_x, apex_y, radius, valid = _world_cone(positions, velocities, obstacle_centres, obstacle_radii,
                                                            b, n, slot, robot_radius, margin, sensing_radius,
                                                            inflation)
        if valid:
            _put_cone(cones, overlap, m, apex_x, apex_y, px, py, radius, time_horizon)
            m += 1
    w = 0
    for wall in range(4):
        normal_x, normal_y, gap, valid = _world_wall(positions[b, n, 0], positions[b, n, 1], wall, robot_radius,
                                                     margin, bound, sensing_radius, inflation)
        if valid:
            _put_wall(walls, w, normal_x, normal_y, gap, time_horizon)
            w += 1
    return m, w


# --------------------------------------------------------------------------------------------------
# Row-loop kernels of the world.


@_kernel
def _build_rows(positions, velocities, obstacle_centres, obstacle_radii, robot_radius, margin, bound, sensing_radius,
                inflation, apex, rel_pos, radius, valid, wall_normal, wall_gap, wall_valid):
    """Fill the arrays of ``disk_and_wall_obstacles`` (rows b-major) from the slot rules."""
    robots = positions.shape[1]
    for b in range(positions.shape[0]):
        for n in range(robots):
            row = b * robots + n
            for slot in range(radius.shape[1]):
                (rel_pos[row, slot, 0], rel_pos[row, slot, 1], apex[row, slot, 0], apex[row, slot, 1],
                 radius[row, slot], valid[row, slot]) = _world_cone(positions, velocities, obstacle_centres,
                                                                    obstacle_radii, b, n, slot, robot_radius, margin,
                                                                    sensing_radius, inflation)
            for wall in range(4):
                (wall_normal[row, wall, 0], wall_normal[row, wall, 1], wall_gap[row, wall],
                 wall_valid[row, wall]) = _world_wall(positions[b, n, 0], positions[b, n, 1], wall, robot_radius,
                                                      margin, bound, sensing_radius, inflation)



@_helper
def _all_finite(values: np.ndarray) -> bool:
    """Every entry of ``values`` (C-contiguous) is finite."""
    flat = values.reshape(values.size)
    for i in range(flat.shape[0]):
        if not math.isfinite(flat[i]):
            return False
    return True


@_helper
def _all_at_least(values: np.ndarray, low: float) -> bool:
    """Every entry of ``values`` (C-contiguous) is >= ``low``."""
    flat = values.reshape(values.size)
    for i in range(flat.shape[0]):
        if not flat[i] >= low:
            return False
    return True


# Status codes of _project_world_rows and their messages.
_WORLD_ERRORS = {
    1: "positions/velocities: expected finite values",
    2: "commanded: expected finite values",
    3: "direction: expected finite values",
    4: "direction: every row needs a non-zero heading",
    5: "obstacle_centres/obstacle_radii: expected finite values and radii >= 0",
    6: "max_speed: must be finite and >= 0",
}


@_kernel
def _project_world_rows(positions, velocities, commanded, heading, obstacle_centres, obstacle_radii, robot_radius,
                        margin, bound, sensing_radius, inflation, time_horizon, speed_limit, tolerance, mode, sharpness,
                        out_velocity, out_projected, out_feasible) -> int:
    """Build each robot's VOs from the world state and project its command; returns 0 or a ``_WORLD_ERRORS`` code.

    ``heading`` ``(B, N, 2)`` or ``(0, N, 2)`` for none; ``speed_limit`` ``(B * N,)`` or ``(1,)``.
    """
    worlds, robots = positions.shape[0], positions.shape[1]
    has_heading = heading.shape[0] > 0
    if not (_all_finite(positions) and _all_finite(velocities)):
        return 1
    if not _all_finite(commanded):
        return 2
    if has_heading:
        if not _all_finite(heading):
            return 3
        for b in range(worlds):  # both modes: the sigmoid falls back to the segment's min projection
            for n in range(robots):
                if heading[b, n, 0] * heading[b, n, 0] + heading[b, n, 1] * heading[b, n, 1] == 0:
                    return 4
    if not (_all_finite(obstacle_centres) and _all_finite(obstacle_radii) and _all_at_least(obstacle_radii, 0.0)):
        return 5
    if not (_all_finite(speed_limit) and _all_at_least(speed_limit, 0.0)):
        return 6
    cones, overlap, walls, lines, circles = _scratch(max(robots - 1, 0) + obstacle_radii.shape[1], 4)
    per_row_limit = speed_limit.shape[0] > 1
    for b in range(worlds):
        for n in range(robots):
            m, w = _load_world_row(positions, velocities, obstacle_centres, obstacle_radii, b, n, robot_radius, margin,
                                   bound, sensing_radius, inflation, time_horizon, cones, overlap, walls)
            heading_x, heading_y = (heading[b, n, 0], heading[b, n, 1]) if has_heading else (0.0, 0.0)
            out_velocity[b, n, 0], out_velocity[b, n, 1], out_projected[b, n], out_feasible[b, n] = _project_row(
                cones, overlap, m, walls, w, lines, circles, commanded[b, n, 0], commanded[b, n, 1], has_heading,
                heading_x, heading_y, speed_limit[b * robots + n if per_row_limit else 0], tolerance, mode, sharpness)
    return 0


# --------------------------------------------------------------------------------------------------
# Python entry points.


def _check_world_scalars(robot_radius: float, margin: float, bound: float, sensing_radius: float,
                         time_horizon: float, inflation: float) -> None:
    """ValueError naming the first invalid length (m) or horizon (s) of a world."""
    for name, value in (("robot_radius", robot_radius), ("margin", margin), ("sensing_radius", sensing_radius),
                        ("inflation", inflation)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name}: must be finite and >= 0, got {value!r}")
    for name, value in (("bound", bound), ("time_horizon", time_horizon)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: must be finite and > 0, got {value!r}")


def disk_and_wall_obstacles(positions: np.ndarray, velocities: np.ndarray, obstacle_centres: np.ndarray,
                            obstacle_radii: np.ndarray, robot_radius: float, margin: float, bound: float,
                            sensing_radius: float, time_horizon: float, inflation: float = CONTACT_TOLERANCE) -> VelocityObstacles:
    """VOs of B worlds with N disk robots, K static disk obstacles and the walls of ``[-bound, bound]^2``.

    ``positions``/``velocities`` ``(B, N, 2)`` m, m/s; ``obstacle_centres`` ``(B, K, 2)`` m;
    ``obstacle_radii`` ``(B, K)`` m; lengths in m, ``time_horizon`` in s. Rows are b-major
    (``row = b * N + n``). Cone slots: the other N - 1 robots in index order (apex = their velocity,
    radius ``2 robot_radius + margin + inflation``), then the K obstacles (apex 0, radius
    ``robot_radius + obstacle_radius + margin + inflation``); a slot is valid when the other entity's
    surface is within ``sensing_radius`` of the robot centre. Wall slots, normals +x, -x, +y, -y:
    ``gap = max(0, bound - robot_radius - margin - inflation - position . normal)``, valid when the
    wall is within ``sensing_radius`` of the robot centre.
    """
    positions, velocities, obstacle_centres, obstacle_radii = _world_arrays(positions, velocities, obstacle_centres,
                                                                            obstacle_radii)
    _check_world_scalars(robot_radius, margin, bound, sensing_radius, time_horizon, inflation)
    worlds, robots, _ = positions.shape
    rows, cones = worlds * robots, max(robots - 1, 0) + obstacle_radii.shape[1]
    apex, rel_pos, wall_normal = np.empty((rows, cones, 2)), np.empty((rows, cones, 2)), np.empty((rows, 4, 2))
    radius, valid = np.empty((rows, cones)), np.empty((rows, cones), dtype=bool)
    wall_gap, wall_valid = np.empty((rows, 4)), np.empty((rows, 4), dtype=bool)
    _build_rows(positions, velocities, obstacle_centres, obstacle_radii, float(robot_radius), float(margin),
                float(bound), float(sensing_radius), float(inflation), apex, rel_pos, radius, valid, wall_normal,
                wall_gap, wall_valid)
    return VelocityObstacles(apex, rel_pos, radius, valid, wall_normal, wall_gap, wall_valid, float(time_horizon))


def _world_arrays(positions: np.ndarray, velocities: np.ndarray, obstacle_centres: np.ndarray,
                  obstacle_radii: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The world-state arrays as C-contiguous float64, shapes checked (ValueError naming the array)."""
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    velocities = np.ascontiguousarray(velocities, dtype=np.float64)
    obstacle_centres = np.ascontiguousarray(obstacle_centres, dtype=np.float64)
    obstacle_radii = np.ascontiguousarray(obstacle_radii, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[2] != 2:
        raise ValueError(f"positions: expected shape (B, N, 2), got {positions.shape}")
    if velocities.shape != positions.shape:
        raise ValueError(f"velocities: expected shape {positions.shape}, got {velocities.shape}")
    if obstacle_radii.ndim != 2 or obstacle_radii.shape[0] != positions.shape[0]:
        raise ValueError(f"obstacle_radii: expected shape {(positions.shape[0], 'K')}, got {obstacle_radii.shape}")
    expected = (positions.shape[0], obstacle_radii.shape[1], 2)
    if obstacle_centres.shape != expected:
        raise ValueError(f"obstacle_centres: expected shape {expected}, got {obstacle_centres.shape}")
    return positions, velocities, obstacle_centres, obstacle_radii


def project_world(positions: np.ndarray, velocities: np.ndarray, commanded: np.ndarray, direction: np.ndarray | None,
                  obstacle_centres: np.ndarray, obstacle_radii: np.ndarray, robot_radius: float, margin: float,
                  bound: float, sensing_radius: float, config: VelocityObstacleConfig,
                  max_speed: float | np.ndarray, mode: str, inflation: float = CONTACT_TOLERANCE) -> ProjectionResult:
    """Fused VO construction and projection for B worlds of N robots: the env's safety-layer entry point.

    Same as ``disk_and_wall_obstacles(positions, velocities, obstacle_centres, obstacle_radii,
    robot_radius, margin, bound, sensing_radius, config.time_horizon, inflation)`` followed by, on the
    flattened commands ``commanded`` ``(B, N, 2)`` m/s:

    - ``mode="min"``: ``min_projection(vo, commanded, max_speed, direction, config.tolerance)``;
    - ``mode="sigmoid"``: ``sigmoid_projection(vo, commanded, max_speed, config.sigmoid_sharpness,
      config.tolerance)``; with ``direction`` the output is then moved back onto each heading line,
      ``v <- (v . d) d`` (``d`` as given), and where that velocity is unsafe it is replaced by the
      segment's min projection of the command (``min_projection(..., direction)``; ``projected`` is
      then also set where that one projected), so a line-constrained robot is not left with an unsafe
      sigmoid output for the braking fallback to stop (docs/TUNING.md, session 13);

    but each robot's VOs are built inside the kernel, so nothing per robot is materialised.
    ``direction`` ``(B, N, 2)`` or None; ``max_speed`` m/s scalar or broadcastable to ``(B, N)``.
    Returns a ``ProjectionResult`` with ``velocity`` ``(B, N, 2)``, ``projected``/``feasible`` ``(B, N)``.
    Raises ValueError for bad shapes, scalars or modes and for non-finite arrays (stricter than the
    builder, which masks slots whose positions are NaN).
    """
    if mode not in _MODES:
        raise ValueError(f"mode: expected one of {sorted(_MODES)}, got {mode!r}")
    positions, velocities, obstacle_centres, obstacle_radii = _world_arrays(positions, velocities, obstacle_centres,
                                                                            obstacle_radii)
    _check_world_scalars(robot_radius, margin, bound, sensing_radius, config.time_horizon, inflation)
    commanded = np.ascontiguousarray(commanded, dtype=np.float64)
    if commanded.shape != positions.shape:
        raise ValueError(f"commanded: expected shape {positions.shape}, got {commanded.shape}")
    if direction is None:
        heading = np.zeros((0,) + positions.shape[1:])
    else:
        heading = np.ascontiguousarray(direction, dtype=np.float64)
        if heading.shape != positions.shape:
            raise ValueError(f"direction: expected shape {positions.shape}, got {heading.shape}")
    worlds, robots, _ = positions.shape
    if isinstance(max_speed, (int, float)):
        speed_limit = np.array([float(max_speed)])  # validated in the kernel, as arrays are
    else:
        speed_limit = np.ascontiguousarray(np.broadcast_to(np.asarray(max_speed, dtype=np.float64),
                                                           (worlds, robots))).reshape(-1)
    result = ProjectionResult(np.empty((worlds, robots, 2)), np.empty((worlds, robots), dtype=bool),
                              np.empty((worlds, robots), dtype=bool))
    status = _project_world_rows(positions, velocities, commanded, heading, obstacle_centres, obstacle_radii,
                                 float(robot_radius), float(margin), float(bound), float(sensing_radius),
                                 float(inflation), float(config.time_horizon), speed_limit, float(config.tolerance),
                                 _MODES[mode], float(config.sigmoid_sharpness), *result)
    if status:
        raise ValueError(_WORLD_ERRORS[status])
    return result

