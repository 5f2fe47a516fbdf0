"""Truncated velocity obstacles (VOs) for disk robots: membership, escape vectors and projections.

This package is the single home of velocity-obstacle geometry, in the world's layer; the world's
safety layer (``envs/safety.py``), the ORCA planner and the figures import it. Everything is batched
over ``R`` robots ("rows") as float64 numpy arrays; units are metres and seconds.

Modules (each imports only those above it):

- ``batch``: ``VelocityObstacleConfig``, the ``VelocityObstacles`` batch and ``ProjectionResult``;
- ``geometry``: the cone and wall geometry of one slot (frame, depth, escape), the per-row scratch and
  the pairwise intersections of the boundary primitives (the geometry itself is documented there);
- ``projection``: the exact min projection, its segment variant and the sigmoid projection of one row,
  and the row-loop kernels over a ``VelocityObstacles`` batch;
- ``world``: the slot rules of the world (robots, obstacles, walls), ``disk_and_wall_obstacles`` and
  the fused ``project_world``;
- this module: the public API, validating inputs and calling the kernels.

Implementation
--------------
--------------
The geometry is written once, as numba kernels (``@njit(cache=True)``) that loop over rows in
machine code: scalar helpers for one cone or wall slot (frame, depth, escape, slot rules of the
env builder), per-row functions that work on a small scratch copy of the row's *valid* slots
(``_put_cone`` layout: apex, axis, sin/cos of the half-angle, cut-circle distance and radius), and
row-loop kernels. The public functions validate their inputs, allocate the outputs and call a
kernel; one code path serves R = 3 and R = 4,096. ``project_world`` is the env's fused entry point:
it fills each robot's scratch straight from the world state with the builder's slot rules, so the
env never materialises a ``VelocityObstacles`` batch, and it gives the same bits as
``disk_and_wall_obstacles`` followed by ``min_projection`` / ``sigmoid_projection``.
"""

from __future__ import annotations

import math

import numpy as np

from envs.velocity_obstacle.batch import ProjectionResult, VelocityObstacleConfig, VelocityObstacles
from envs.velocity_obstacle.projection import (_MIN, _SIGMOID, _escape_rows, _penetration_rows,
                                               _project_rows)
from envs.velocity_obstacle.world import disk_and_wall_obstacles, project_world

__all__ = ["ProjectionResult", "VelocityObstacleConfig", "VelocityObstacles", "boundary_escape",
           "disk_and_wall_obstacles", "inside", "is_safe", "min_projection", "penetration", "project_world",
           "sigmoid_projection"]

# --------------------------------------------------------------------------------------------------
# Validation helpers.

_NO_HEADING = np.zeros((0, 2))


def _velocities(values: np.ndarray, rows: int, name: str) -> np.ndarray:
    """``values`` as a finite, C-contiguous float64 ``(rows, 2)`` array, else ValueError naming it."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.shape != (rows, 2) or not np.all(np.isfinite(values)):
        raise ValueError(f"{name}: expected finite values of shape {(rows, 2)}, got shape {values.shape}")
    return values


def _check_tolerance(tolerance: float) -> None:
    """ValueError unless ``tolerance`` (m/s) is finite and >= 0."""
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance: must be finite and >= 0, got {tolerance!r}")


def _speed_limits(max_speed: float | np.ndarray, rows: int) -> np.ndarray:
    """Speed limits m/s, validated: ``(1,)`` for a Python scalar (the kernels broadcast it), else ``(R,)``."""
    if isinstance(max_speed, (int, float)):
        if not (math.isfinite(max_speed) and max_speed >= 0):
            raise ValueError("max_speed: must be finite and >= 0")
        return np.array([float(max_speed)])
    limits = np.ascontiguousarray(np.broadcast_to(np.asarray(max_speed, dtype=np.float64), (rows,)))
    if not np.all(np.isfinite(limits) & (limits >= 0)):
        raise ValueError("max_speed: must be finite and >= 0")
    return limits


def _projection(vo: VelocityObstacles, target: np.ndarray, heading: np.ndarray, speed_limit: np.ndarray,
                tolerance: float, mode: int, sharpness: float) -> ProjectionResult:
    """Run the row kernel on validated inputs."""
    rows = vo.num_rows
    result = ProjectionResult(np.empty((rows, 2)), np.empty(rows, dtype=bool), np.empty(rows, dtype=bool))
    _project_rows(*vo._kernel_args(), target, heading, speed_limit, float(tolerance), mode, float(sharpness), *result)
    return result


# --------------------------------------------------------------------------------------------------
# Public API.


def penetration(vo: VelocityObstacles, velocity: np.ndarray) -> np.ndarray:
    """Signed depth ``(R, M + W)`` m/s of ``velocity`` ``(R, 2)`` in each VO, cones then walls.

    Positive inside (distance to the boundary), negative outside (minus the distance to the VO),
    ``-inf`` for masked slots.
    """
    velocity = _velocities(velocity, vo.num_rows, "velocity")
    out = np.empty((vo.num_rows, vo.num_cones + vo.num_walls))
    _penetration_rows(*vo._kernel_args(), velocity, out)
    return out


def inside(vo: VelocityObstacles, velocity: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """``(R, M + W)`` bool: ``velocity`` ``(R, 2)`` is deeper than ``tolerance`` (m/s) in the slot's VO."""
    return penetration(vo, velocity) > tolerance


def is_safe(vo: VelocityObstacles, velocity: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """``(R,)`` bool: ``velocity`` ``(R, 2)`` is inside no VO (boundary and ``tolerance`` m/s count as safe)."""
    return ~inside(vo, velocity, tolerance).any(axis=1)


def boundary_escape(rel_pos: np.ndarray, rel_vel: np.ndarray, radius: np.ndarray, time_horizon: float,
                    overlap_time: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Smallest change of relative velocity onto the truncated VO boundary (RVO2/ORCA semantics).

    ``rel_pos`` ``(..., 2)`` m is ``p = centre_b - centre_n``, ``rel_vel`` ``(..., 2)`` m/s is
    ``v_n - v_b``, ``radius`` ``(...)`` m the combined radius, ``time_horizon`` tau in s.
    Returns ``u`` ``(..., 2)`` m/s and ``normal`` ``(..., 2)``: ``rel_vel + u`` is the boundary point
    nearest to ``rel_vel`` (inside: the exit point; outside: ``u`` points into the VO, the ORCA
    vector) and ``normal`` is the boundary's outward unit normal there, so ``u . normal`` is the
    signed depth (``u = depth * normal``). ORCA's permitted half-plane for robot n with responsibility
    1/2 is ``{ v : (v - (v_n + u / 2)) . normal >= 0 }``.

    Already overlapping (``|p| <= r``): with ``overlap_time = None`` the VO is the half-plane
    ``{ w : w . p > 0 }`` (``normal = -p / |p|``), consistent with ``penetration``; with
    ``overlap_time`` = dt (s) it is RVO2's cut-off disk ``D(p / dt, r / dt)``, whose nearest boundary
    point is used (normal pointing away from the disk centre; ``-p / |p|`` at the centre).
    """
    if not (math.isfinite(time_horizon) and time_horizon > 0):
        raise ValueError(f"time_horizon: must be finite and > 0, got {time_horizon!r}")
    if overlap_time is not None and not (math.isfinite(overlap_time) and overlap_time > 0):
        raise ValueError(f"overlap_time: must be finite and > 0, got {overlap_time!r}")
    rel_pos, rel_vel = np.asarray(rel_pos, dtype=np.float64), np.asarray(rel_vel, dtype=np.float64)
    radius = np.asarray(radius, dtype=np.float64)
    shape = np.broadcast_shapes(rel_pos.shape, rel_vel.shape, radius.shape + (2,))
    u, normal = np.empty(shape), np.empty(shape)
    _escape_rows(_flat(rel_pos, shape).reshape(-1, 2), _flat(rel_vel, shape).reshape(-1, 2),
                 _flat(radius, shape[:-1]).reshape(-1), float(time_horizon), overlap_time is not None,
                 1.0 if overlap_time is None else float(overlap_time), u.reshape(-1, 2), normal.reshape(-1, 2))
    return u, normal


def _flat(values: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``values`` broadcast to ``shape`` as a C-contiguous array (copied only when broadcasting)."""
    if values.shape == shape:
        return np.ascontiguousarray(values)
    return np.array(np.broadcast_to(values, shape), order="C")


def min_projection(vo: VelocityObstacles, velocity: np.ndarray, max_speed: float | np.ndarray,
                   direction: np.ndarray | None = None, tolerance: float = 1e-9) -> ProjectionResult:
    """Exact nearest safe velocity (paper Eq. minproj) within the speed limit, per row.

    ``velocity`` ``(R, 2)`` m/s, ``max_speed`` m/s scalar or ``(R,)``. The feasible set is the speed
    disc ``|v| <= max_speed`` (``+ tolerance``) minus the (open) VOs, where a velocity counts as inside
    a VO only when deeper than ``tolerance`` m/s. Without ``direction``:

    - safe input within the limit: returned unchanged (``projected`` False);
    - safe input beyond the limit whose rescaling to ``max_speed`` is safe: that rescaling
      (``projected`` False);
    - otherwise the feasible velocity nearest to the input, found by enumeration (module docstring);
      ``projected`` True.

    With ``direction`` ``(R, 2)`` (unit headings of non-holonomic robots) the feasible set is the
    segment ``{s d : |s| <= max_speed}``; the reference is the input's clipped projection onto it,
    returned when safe (``projected`` False), else the nearest safe segment point is returned.
    Rows with no feasible velocity get zeros and ``feasible`` False (the caller brakes).
    """
    target = _velocities(velocity, vo.num_rows, "velocity")
    speed_limit = _speed_limits(max_speed, len(target))
    _check_tolerance(tolerance)
    heading = _NO_HEADING
    if direction is not None:
        heading = _velocities(direction, len(target), "direction")
        if not np.all(np.sqrt(heading[:, 0] ** 2 + heading[:, 1] ** 2) > 0):
            raise ValueError("direction: every row needs a non-zero heading")
    return _projection(vo, target, heading, speed_limit, tolerance, _MIN, 0.0)


def sigmoid_projection(vo: VelocityObstacles, velocity: np.ndarray, max_speed: float | np.ndarray,
                       sharpness: float = 6.0, tolerance: float = 1e-9) -> ProjectionResult:
    """The paper's smooth "shifted sigmoid" projection (Eq. sigmoidprojection), used in training.

    For a velocity inside a disk cone (axis u, half-angle alpha, apex a): ``w = v - a``, axial
    ``s = w . u > 0``, lateral ``l = w . u_perp``; the cross-section of the cone through ``v`` runs
    from ``v_k = a + s u - s tan(alpha) u_perp`` (right leg) through ``v_j = a + s u`` to
    ``v_i = a + s u + s tan(alpha) u_perp`` (left leg), and the output is
    ``v_k + (v_i - v_k) sigmoid(c l / (s tan(alpha)))`` with ``c = sharpness``: inputs left of the
    axis go towards the left leg, and as c grows the output tends to the leg point at the same axial
    coordinate. Touching (half-plane) cones and walls use the min projection onto their boundary
    line. Slots are applied in order (cones 0..M-1, then walls) to the rows currently inside that
    slot (depth > ``tolerance``), then the speed is clipped to ``max_speed`` m/s (scalar or ``(R,)``).

    The map is smooth in the input inside a cone, but it is NOT guaranteed safe: the output may lie
    in another VO, in the same one for small c (the sigmoid never reaches the legs), or be moved
    back in by the speed clip; it also jumps by ``s tan(alpha) (1 - tanh(c / 2))`` across a leg.
    The env applies its own braking fallback. ``projected`` marks rows inside any VO at input;
    ``feasible`` reports whether the returned velocity is safe (unsafe outputs are returned as
    computed, not zeroed, so the caller can apply its fallback).
    """
    if not (math.isfinite(sharpness) and sharpness > 0):
        raise ValueError(f"sharpness: must be finite and > 0, got {sharpness!r}")
    target = _velocities(velocity, vo.num_rows, "velocity")
    speed_limit = _speed_limits(max_speed, len(target))
    _check_tolerance(tolerance)
    return _projection(vo, target, _NO_HEADING, speed_limit, tolerance, _SIGMOID, sharpness)
