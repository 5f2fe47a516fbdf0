"""The projections of one row onto its safe set, and the row-loop kernels over a ``VelocityObstacles`` batch.


Projections
-----------
``min_projection`` is exact (paper Eq. minproj). The feasible set (speed disc minus the open VOs)
is closed and bounded by pieces of *primitives*: leg lines, cut circles, wall and half-plane lines
and the speed circle. Its point nearest to an unsafe input is therefore the foot of the input on
one primitive or an intersection of two, so the projection enumerates those candidates, keeps the
feasible ones and picks the nearest. To stay fast it works in two stages on the rows that need it:
cheap candidates first (the exit point of each violated VO), certified optimal when they reach a
lower bound on the distance (the deepest violation, and the excess speed), then the full
enumeration over the primitives that can still hold a nearer point. Candidates no nearer than the
best so far are discarded before their (costlier) membership test. ``sigmoid_projection`` is the
paper's smooth alternative (Eq. sigmoidprojection), used during training; it is neither exact nor
always safe.

"""

from __future__ import annotations

import math

import numpy as np

from envs.velocity_obstacle.geometry import (_DEGENERACY_SLACK, _OPTIMALITY_SLACK, _axial_lateral, _boundary_primitives,
                                             _circle_circle, _depth, _escape, _frame, _helper, _inlined, _kernel,
                                             _line_circle, _line_line, _load_row, _offer, _unsafe)

# Projection modes of the kernels.
_MIN, _SIGMOID = 0, 1
_MODES = {"min": _MIN, "sigmoid": _SIGMOID}


# --------------------------------------------------------------------------------------------------
# Projections of one row.


@_helper
def _min_row(cones: np.ndarray, overlap: np.ndarray, m: int, walls: np.ndarray, w: int, lines: np.ndarray,
             circles: np.ndarray, target_x: float, target_y: float, speed_limit: float, tolerance: float) -> tuple:
    """Exact min projection of one row in the speed disc: velocity (2), projected, feasible (see ``min_projection``)."""
    speed = math.sqrt(target_x * target_x + target_y * target_y)
    scale = min(1.0, speed_limit / (speed if speed > 0 else 1.0))
    reference_x, reference_y = target_x * scale, target_y * scale
    if not _unsafe(cones, overlap, m, walls, w, reference_x, reference_y, tolerance):
        return reference_x, reference_y, False, True
    disc_sq = (speed_limit + tolerance) * (speed_limit + tolerance)
    best, best_x, best_y = np.inf, 0.0, 0.0

    # Stage 1: the exit point of each violated VO; any feasible velocity is at least the deepest
    # violation away, and |target| - max_speed.
    lower_bound = max(0.0, speed - speed_limit)
    for k in range(m):
        w_x, w_y = target_x - cones[k, 0], target_y - cones[k, 1]
        axial, lateral = _axial_lateral(cones[k, 2], cones[k, 3], w_x, w_y)
        depth = _depth(cones[k, 4], cones[k, 5], cones[k, 6], cones[k, 7], overlap[k], axial, lateral)
        lower_bound = max(lower_bound, depth)
        if depth > tolerance:
            u_x, u_y, _, _ = _escape(cones[k, 2], cones[k, 3], cones[k, 4], cones[k, 5], cones[k, 6], cones[k, 7],
                                     overlap[k], axial, lateral, False, 0.0, 0.0)
            x, y = target_x + u_x, target_y + u_y
            best, best_x, best_y = _offer(cones, overlap, m, walls, w, x, y, target_x, target_y, disc_sq,
                                          tolerance, best, best_x, best_y)
    for k in range(w):
        excess = target_x * walls[k, 0] + target_y * walls[k, 1] - walls[k, 2]
        lower_bound = max(lower_bound, excess)
        if excess > tolerance:
            x, y = target_x - excess * walls[k, 0], target_y - excess * walls[k, 1]
            best, best_x, best_y = _offer(cones, overlap, m, walls, w, x, y, target_x, target_y, disc_sq,
                                          tolerance, best, best_x, best_y)
    if best <= lower_bound * (1.0 + _OPTIMALITY_SLACK) + _OPTIMALITY_SLACK:
        return best_x, best_y, True, True

    # Stage 2: feet on, and pairwise intersections of, the primitives that meet the speed disc and
    # lie within the best distance so far (all of them while none is known).
    lines_count, circles_count = _boundary_primitives(cones, overlap, m, walls, w, lines, circles)
    circles[circles_count, 0], circles[circles_count, 1], circles[circles_count, 2] = 0.0, 0.0, speed_limit
    circles_count += 1
    usable = speed_limit + tolerance
    near = best + (tolerance + _OPTIMALITY_SLACK * (1.0 + best))  # reach + slack
    kept = 0
    for i in range(lines_count):
        excess = lines[i, 0] * target_x + lines[i, 1] * target_y - lines[i, 2]
        if abs(lines[i, 2]) <= usable and abs(excess) <= near:
            lines[kept, 0], lines[kept, 1], lines[kept, 2] = lines[i, 0], lines[i, 1], lines[i, 2]
            kept += 1
    lines_count, kept = kept, 0
    for i in range(circles_count):
        centre_x, centre_y, radius = circles[i, 0], circles[i, 1], circles[i, 2]
        out_x, out_y = target_x - centre_x, target_y - centre_y
        if (abs(math.sqrt(centre_x * centre_x + centre_y * centre_y) - radius) <= usable
                and abs(math.sqrt(out_x * out_x + out_y * out_y) - radius) <= near):
            circles[kept, 0], circles[kept, 1], circles[kept, 2] = centre_x, centre_y, radius
            kept += 1
    circles_count = kept
    for i in range(lines_count):  # feet on lines
        excess = lines[i, 0] * target_x + lines[i, 1] * target_y - lines[i, 2]
        x, y = target_x - excess * lines[i, 0], target_y - excess * lines[i, 1]
        best, best_x, best_y = _offer(cones, overlap, m, walls, w, x, y, target_x, target_y, disc_sq, tolerance, best,
                                      best_x, best_y)
    for i in range(circles_count):  # feet on circles; at the centre (1, 0) stands for every point
        out_x, out_y = target_x - circles[i, 0], target_y - circles[i, 1]
        length = math.sqrt(out_x * out_x + out_y * out_y)
        if length > 0:
            out_x, out_y = out_x / length, out_y / length
        else:
            out_x, out_y = 1.0, 0.0
        x, y = circles[i, 0] + circles[i, 2] * out_x, circles[i, 1] + circles[i, 2] * out_y
        best, best_x, best_y = _offer(cones, overlap, m, walls, w, x, y, target_x, target_y, disc_sq, tolerance, best,
                                      best_x, best_y)
    for i in range(lines_count):
        for j in range(i + 1, lines_count):
            x, y, ok = _line_line(lines[i, 0], lines[i, 1], lines[i, 2], lines[j, 0], lines[j, 1], lines[j, 2])
            if ok:
                best, best_x, best_y = _offer(cones, overlap, m, walls, w, x, y, target_x, target_y, disc_sq,
                                              tolerance, best, best_x, best_y)
    for i in range(lines_count):
        for j in range(circles_count):
            base_x, base_y, chord_x, chord_y, ok = _line_circle(lines[i, 0], lines[i, 1], lines[i, 2], circles[j, 0],
                                                                circles[j, 1], circles[j, 2])
            if ok:
                for sign in (1.0, -1.0):
                    x, y = base_x + sign * chord_x, base_y + sign * chord_y
                    best, best_x, best_y = _offer(cones, overlap, m, walls, w, x, y, target_x, target_y, disc_sq,
                                                  tolerance, best, best_x, best_y)
    for i in range(circles_count):
        for j in range(i + 1, circles_count):
            base_x, base_y, chord_x, chord_y, ok = _circle_circle(circles[i, 0], circles[i, 1], circles[i, 2],
                                                                  circles[j, 0], circles[j, 1], circles[j, 2])
            if ok:
                for sign in (1.0, -1.0):
                    x, y = base_x + sign * chord_x, base_y + sign * chord_y
                    best, best_x, best_y = _offer(cones, overlap, m, walls, w, x, y, target_x, target_y, disc_sq,
                                                  tolerance, best, best_x, best_y)
    return best_x, best_y, True, best < np.inf


@_helper
def _segment_row(cones: np.ndarray, overlap: np.ndarray, m: int, walls: np.ndarray, w: int, lines: np.ndarray,
                 circles: np.ndarray, target_x: float, target_y: float, heading_x: float, heading_y: float,
                 speed_limit: float, tolerance: float) -> tuple:
    """Min projection of one row onto the segment ``{s d : |s| <= max_speed}``: velocity (2), projected, feasible.

    The safe part of the segment is a union of intervals whose ends are ``+-max_speed`` or crossings
    of the line with a boundary primitive, so the nearest safe point is one of those ends (or 0).
    """
    norm = math.sqrt(heading_x * heading_x + heading_y * heading_y)
    d_x, d_y = heading_x / norm, heading_y / norm
    along = min(max(target_x * d_x + target_y * d_y, -speed_limit), speed_limit)
    reference_x, reference_y = along * d_x, along * d_y
    if not _unsafe(cones, overlap, m, walls, w, reference_x, reference_y, tolerance):
        return reference_x, reference_y, False, True
    disc_sq = (speed_limit + tolerance) * (speed_limit + tolerance)
    reach = speed_limit + tolerance
    best, best_x, best_y = np.inf, 0.0, 0.0
    lines_count, circles_count = _boundary_primitives(cones, overlap, m, walls, w, lines, circles)
    # candidate parameters s: the ends and 0, the line crossings, then both crossings of each cut circle
    for i in range(3 + lines_count + 2 * circles_count):
        if i < 3:
            s, ok = (i - 1.0) * speed_limit, True
        elif i < 3 + lines_count:
            normal_along = lines[i - 3, 0] * d_x + lines[i - 3, 1] * d_y
            ok = abs(normal_along) > _DEGENERACY_SLACK
            s = lines[i - 3, 2] / normal_along if ok else 0.0
        else:
            j = (i - 3 - lines_count) % circles_count
            centre_x, centre_y, radius = circles[j, 0], circles[j, 1], circles[j, 2]
            centre_along = centre_x * d_x + centre_y * d_y
            discriminant = centre_along * centre_along - (centre_x * centre_x + centre_y * centre_y) + radius * radius
            ok = discriminant >= -_DEGENERACY_SLACK * max(radius * radius, 1.0)
            root = math.sqrt(max(discriminant, 0.0))
            s = centre_along - root if i < 3 + lines_count + circles_count else centre_along + root
        if ok and abs(s) <= reach:
            s = min(max(s, -speed_limit), speed_limit)
            best, best_x, best_y = _offer(cones, overlap, m, walls, w, s * d_x, s * d_y, target_x, target_y, disc_sq,
                                          tolerance, best, best_x, best_y)
    return best_x, best_y, True, best < np.inf


@_helper
def _sigmoid_row(cones: np.ndarray, overlap: np.ndarray, m: int, walls: np.ndarray, w: int, target_x: float,
                 target_y: float, speed_limit: float, tolerance: float, sharpness: float) -> tuple:
    """Sigmoid projection of one row: velocity (2), projected, feasible (see ``sigmoid_projection``)."""
    projected = _unsafe(cones, overlap, m, walls, w, target_x, target_y, tolerance)
    x, y = target_x, target_y
    for k in range(m):
        apex_x, apex_y, axis_x, axis_y = cones[k, 0], cones[k, 1], cones[k, 2], cones[k, 3]
        axial, lateral = _axial_lateral(axis_x, axis_y, x - apex_x, y - apex_y)
        if _depth(cones[k, 4], cones[k, 5], cones[k, 6], cones[k, 7], overlap[k], axial, lateral) > tolerance:
            if overlap[k]:  # half-plane: min projection onto its line
                new_axial, new_lateral = 0.0, lateral
            else:
                # v_k + (v_i - v_k) sigmoid(z) = v_j + half_width (2 sigmoid(z) - 1) u_perp,
                # and 2 sigmoid(z) - 1 = tanh(z / 2)
                half_width = axial * cones[k, 4] / cones[k, 5]
                safe_half_width = half_width if half_width > 0 else 1.0
                new_axial = axial
                new_lateral = half_width * math.tanh(0.5 * sharpness * lateral / safe_half_width)
            x = apex_x + new_axial * axis_x + new_lateral * -axis_y
            y = apex_y + new_axial * axis_y + new_lateral * axis_x
    for k in range(w):
        excess = x * walls[k, 0] + y * walls[k, 1] - walls[k, 2]
        if excess > tolerance:
            x, y = x - excess * walls[k, 0], y - excess * walls[k, 1]
    speed = math.sqrt(x * x + y * y)
    scale = min(1.0, speed_limit / (speed if speed > 0 else 1.0))
    x, y = x * scale, y * scale
    return x, y, projected, not _unsafe(cones, overlap, m, walls, w, x, y, tolerance)


@_inlined
def _project_row(cones: np.ndarray, overlap: np.ndarray, m: int, walls: np.ndarray, w: int, lines: np.ndarray,
                 circles: np.ndarray, target_x: float, target_y: float, has_heading: bool, heading_x: float,
                 heading_y: float, speed_limit: float, tolerance: float, mode: int, sharpness: float) -> tuple:
    """Project one row (``mode`` ``_MIN`` or ``_SIGMOID``): velocity (2), projected, feasible.

    With a heading, the sigmoid output is moved onto the heading line ``(v . d) d`` (``d`` as given);
    where that point is unsafe, the result is the min projection onto the segment instead (the nearest
    safe speed on the heading line), so a line-constrained robot is braked only where no speed on its
    line is safe, as under ``_MIN``.
    """
    if mode == _MIN:
        if has_heading:
            return _segment_row(cones, overlap, m, walls, w, lines, circles, target_x, target_y, heading_x,
                                heading_y, speed_limit, tolerance)
        return _min_row(cones, overlap, m, walls, w, lines, circles, target_x, target_y, speed_limit, tolerance)
    x, y, projected, feasible = _sigmoid_row(cones, overlap, m, walls, w, target_x, target_y, speed_limit,
                                             tolerance, sharpness)
    if has_heading:
        along = x * heading_x + y * heading_y
        x, y = along * heading_x, along * heading_y
        if not _unsafe(cones, overlap, m, walls, w, x, y, tolerance):
            return x, y, projected, True
        x, y, on_segment, feasible = _segment_row(cones, overlap, m, walls, w, lines, circles, target_x, target_y,
                                                  heading_x, heading_y, speed_limit, tolerance)
        return x, y, projected or on_segment, feasible
    return x, y, projected, feasible


# --------------------------------------------------------------------------------------------------
# Row-loop kernels.


@_kernel
def _scratch(cones: int, walls: int) -> tuple:
    """Row scratch for up to ``cones`` cones and ``walls`` walls: cones, overlap, walls, lines, circles."""
    return (np.empty((cones, 8)), np.empty(cones, dtype=np.bool_), np.empty((walls, 3)),
            np.empty((2 * cones + walls, 3)), np.empty((cones + 1, 3)))


@_kernel
def _penetration_rows(apex, rel_pos, radius, valid, wall_normal, wall_gap, wall_valid, time_horizon, velocity, out):
    """``out[r, slot]`` = signed depth of ``velocity[r]`` in each slot (cones, then walls), -inf where masked."""
    cones = radius.shape[1]
    for r in range(radius.shape[0]):
        x, y = velocity[r, 0], velocity[r, 1]
        for k in range(cones):
            if not valid[r, k]:
                out[r, k] = -np.inf
                continue
            axis_x, axis_y, sin_half, cos_half, cut_distance, cut_radius, overlapping = _frame(
                rel_pos[r, k, 0], rel_pos[r, k, 1], radius[r, k], time_horizon)
            axial, lateral = _axial_lateral(axis_x, axis_y, x - apex[r, k, 0], y - apex[r, k, 1])
            out[r, k] = _depth(sin_half, cos_half, cut_distance, cut_radius, overlapping, axial, lateral)
        for k in range(wall_gap.shape[1]):
            if wall_valid[r, k]:
                out[r, cones + k] = x * wall_normal[r, k, 0] + y * wall_normal[r, k, 1] - wall_gap[r, k] / time_horizon
            else:
                out[r, cones + k] = -np.inf


@_kernel
def _escape_rows(rel_pos, rel_vel, radius, time_horizon, overlap_cut, overlap_time, u, normal):
    """Boundary escapes of relative velocities ``(K, 2)`` (see ``boundary_escape``)."""
    for i in range(radius.shape[0]):
        axis_x, axis_y, sin_half, cos_half, cut_distance, cut_radius, overlapping = _frame(
            rel_pos[i, 0], rel_pos[i, 1], radius[i], time_horizon)
        axial, lateral = _axial_lateral(axis_x, axis_y, rel_vel[i, 0], rel_vel[i, 1])
        u[i, 0], u[i, 1], normal[i, 0], normal[i, 1] = _escape(
            axis_x, axis_y, sin_half, cos_half, cut_distance, cut_radius, overlapping, axial, lateral, overlap_cut,
            cut_distance * time_horizon / overlap_time, radius[i] / overlap_time)


@_kernel
def _project_rows(apex, rel_pos, radius, valid, wall_normal, wall_gap, wall_valid, time_horizon, velocity, heading,
                  speed_limit, tolerance, mode, sharpness, out_velocity, out_projected, out_feasible):
    """Project every row of a ``VelocityObstacles`` batch; ``heading`` ``(R, 2)`` or ``(0, 2)`` for none,
    ``speed_limit`` ``(R,)`` or ``(1,)`` for all rows."""
    cones, overlap, walls, lines, circles = _scratch(radius.shape[1], wall_gap.shape[1])
    has_heading = heading.shape[0] > 0
    per_row_limit = speed_limit.shape[0] > 1
    for r in range(radius.shape[0]):
        m, w = _load_row(apex, rel_pos, radius, valid, wall_normal, wall_gap, wall_valid, time_horizon, r, cones,
                         overlap, walls)
        heading_x, heading_y = (heading[r, 0], heading[r, 1]) if has_heading else (0.0, 0.0)
        out_velocity[r, 0], out_velocity[r, 1], out_projected[r], out_feasible[r] = _project_row(
            cones, overlap, m, walls, w, lines, circles, velocity[r, 0], velocity[r, 1], has_heading, heading_x,
            heading_y, speed_limit[r if per_row_limit else 0], tolerance, mode, sharpness)
