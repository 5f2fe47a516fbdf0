"""Velocity-obstacle geometry of one slot, the per-row scratch and the intersections of primitives.

--------
Robot ``n`` and a disk neighbour ``b``: ``p = centre_b - centre_n`` (m), apex ``a`` = velocity of
``b`` (m/s, zero for static obstacles), combined radius ``r`` (m), horizon ``tau`` (s). Velocity
``v`` of robot ``n`` collides within the horizon when the relative velocity ``w = v - a`` brings the
centres closer than ``r`` at some ``t in (0, tau]``::

    VO = { v : exists t in (0, tau] with |p - (v - a) t| < r } = a + union_{t in (0, tau]} D(p / t, r / t)

For ``|p| > r`` this is the open cone with apex ``a``, axis ``u = p / |p|`` and half-angle
``alpha = asin(r / |p|)``, cut near the apex by the *cut circle* ``D(a + p / tau, r / tau)``: the
boundary is the arc of the cut circle facing the apex plus two *legs*, rays tangent to the cut
circle that start at its tangent points. The set is convex, its boundary is C1, and boundary points
count as safe (the robots brush). In the frame ``(axial, lateral) = (w . u, |w x u|)`` the signed
depth (distance to the boundary, > 0 inside, < 0 outside) has the closed form::

    offset = axial - |p| / tau,  centre_distance = hypot(offset, lateral)
    facing the apex (-offset >= sin(alpha) * centre_distance):  depth = r / tau - centre_distance
    otherwise (nearest boundary point on a leg):                depth = axial sin(alpha) - lateral cos(alpha)

The "facing the apex" wedge is exactly the set of points whose nearest boundary point is on the
arc, so the same split also gives the nearest boundary point (``boundary_escape``).

If ``|p| <= r`` (already touching or overlapping) every ``w`` with ``w . p > 0`` makes the
overlap deeper at once; the VO is the open half-plane ``{ v : (v - a) . p > 0 }`` (moving apart or
tangentially is safe) with depth ``(v - a) . u``. At ``p = 0`` the axis is taken as ``+x``.

A wall is a half-plane with unit outward normal ``n`` and free travel ``gap >= 0`` (m) before the

Every function here is a numba helper on scalars or on one row's scratch; the projections
(``envs/velocity_obstacle/projection.py``) and the world's fused entry point
(``envs/velocity_obstacle/world.py``) are built from them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Relative slack for comparing projection distances: a candidate this close to the lower bound is
# optimal, and primitives this far beyond the best distance so far are still enumerated.
_OPTIMALITY_SLACK = 1e-12
# |sin| of the angle below which two lines count as parallel, and relative slack that lets grazing
# (tangent) line/circle and circle/circle intersections through.
_DEGENERACY_SLACK = 1e-12

# Numba decorators. All use numpy's error model (float division by zero gives inf/nan as in numpy,
# unchecked). ``_kernel``: row-loop entry points called from Python (they may allocate). ``_helper``:
# everything they call; none allocates, so it is compiled without the runtime's reference counting
# (``_nrt=False``, numba's documented register_jitable idiom "disable runtime allocation"):
# otherwise every call of a helper that reads several arrays in a loop pays atomic increfs and
# decrefs, 3-4x the cost of the geometry itself. ``_inlined``: the thin per-row loaders and the mode
# dispatch, called once per row with many array arguments, inlined into the two row loops.
_kernel = njit(cache=True, error_model="numpy")
_helper = njit(cache=True, error_model="numpy", _nrt=False)
_inlined = njit(cache=True, error_model="numpy", _nrt=False, inline="always")


# --------------------------------------------------------------------------------------------------
# Scalar geometry of one slot.


@_helper
def _frame(px: float, py: float, radius: float, time_horizon: float) -> tuple:
    """Cone constants of relative position ``(px, py)`` m and combined radius m.

    Returns axis (2, unit along p, +x where p = 0), sin_half = r / |p|, cos_half (0 when
    overlapping), cut_distance = |p| / tau and cut_radius = r / tau (m/s), overlapping (|p| <= r).
    """
    distance = math.sqrt(px * px + py * py)
    if distance == 0.0:
        axis_x, axis_y, safe_distance = 1.0, 0.0, 1.0
    else:
        axis_x, axis_y, safe_distance = px / distance, py / distance, distance
    overlapping = distance <= radius
    sin_half = 1.0 if overlapping else max(radius / safe_distance, 0.0)
    cos_half = math.sqrt(1.0 - sin_half * sin_half)
    return axis_x, axis_y, sin_half, cos_half, distance / time_horizon, radius / time_horizon, overlapping


@_helper
def _axial_lateral(axis_x: float, axis_y: float, w_x: float, w_y: float) -> tuple:
    """Axial ``w . u`` and signed lateral ``u x w`` (> 0 left of the axis) components."""
    return w_x * axis_x + w_y * axis_y, w_y * axis_x - w_x * axis_y


@_helper
def _depth(sin_half: float, cos_half: float, cut_distance: float, cut_radius: float, overlapping: bool,
           axial: float, lateral: float) -> float:
    """Signed depth (m/s, > 0 inside) of a relative velocity given by its frame components."""
    if overlapping:
        return axial
    lateral = abs(lateral)
    offset = axial - cut_distance
    centre_distance = math.sqrt(offset * offset + lateral * lateral)
    if -offset >= sin_half * centre_distance:  # facing the apex: nearest boundary point on the arc
        return cut_radius - centre_distance
    return axial * sin_half - lateral * cos_half


@_helper
def _escape(axis_x: float, axis_y: float, sin_half: float, cos_half: float, cut_distance: float, cut_radius: float,
            overlapping: bool, axial: float, lateral: float, overlap_cut: bool, overlap_distance: float,
            overlap_radius: float) -> tuple:
    """Escape ``u`` and outward normal (world axes, 2 + 2) of a relative velocity given by its frame components.

    ``u`` goes to the nearest boundary point, so ``u . normal`` is the signed depth. With
    ``overlap_cut`` the half-plane of an overlapping slot is replaced by the disk at distance
    ``overlap_distance`` along the axis with radius ``overlap_radius`` (m/s; RVO2's cut-off circle).
    """
    if overlapping:
        if overlap_cut:
            offset = axial - overlap_distance
            centre_distance = math.sqrt(offset * offset + lateral * lateral)
            if centre_distance > 0:
                normal_axial, normal_lateral = offset / centre_distance, lateral / centre_distance
            else:
                normal_axial, normal_lateral = -1.0, 0.0
            depth = overlap_radius - centre_distance
        else:
            normal_axial, normal_lateral, depth = -1.0, 0.0, axial
    else:
        offset = axial - cut_distance
        centre_distance = math.sqrt(offset * offset + lateral * lateral)
        if centre_distance > 0 and -offset >= sin_half * centre_distance:
            normal_axial, normal_lateral = offset / centre_distance, lateral / centre_distance
            depth = cut_radius - centre_distance
        else:
            side = 1.0 if lateral > 0 else -1.0  # ties go to the right leg, as in RVO2
            normal_axial, normal_lateral = -sin_half, side * cos_half
            depth = axial * sin_half - abs(lateral) * cos_half
    normal_x = normal_axial * axis_x - normal_lateral * axis_y
    normal_y = normal_axial * axis_y + normal_lateral * axis_x
    return depth * normal_x, depth * normal_y, normal_x, normal_y


# --------------------------------------------------------------------------------------------------
# Row scratch: the valid slots of one row. cones (M, 8): apex (2, m/s), axis (2), sin_half, cos_half,
# cut_distance, cut_radius (m/s); overlap (M,) bool; walls (W, 3): unit normal (2), gap / tau (m/s).


@_helper
def _put_cone(cones: np.ndarray, overlap: np.ndarray, m: int, apex_x: float, apex_y: float, px: float, py: float,
              radius: float, time_horizon: float) -> None:
    """Write the cone of relative position ``(px, py)``, radius and apex into scratch entry ``m``."""
    axis_x, axis_y, sin_half, cos_half, cut_distance, cut_radius, overlapping = _frame(px, py, radius, time_horizon)
    cones[m, 0], cones[m, 1], cones[m, 2], cones[m, 3] = apex_x, apex_y, axis_x, axis_y
    cones[m, 4], cones[m, 5], cones[m, 6], cones[m, 7] = sin_half, cos_half, cut_distance, cut_radius
    overlap[m] = overlapping


@_helper
def _put_wall(walls: np.ndarray, w: int, normal_x: float, normal_y: float, gap: float, time_horizon: float) -> None:
    """Write a wall into scratch entry ``w``."""
    walls[w, 0], walls[w, 1], walls[w, 2] = normal_x, normal_y, gap / time_horizon


@_inlined
def _load_row(apex: np.ndarray, rel_pos: np.ndarray, radius: np.ndarray, valid: np.ndarray,
              wall_normal: np.ndarray, wall_gap: np.ndarray, wall_valid: np.ndarray, time_horizon: float, r: int,
              cones: np.ndarray, overlap: np.ndarray, walls: np.ndarray) -> tuple:
    """Scratch of row ``r`` of a ``VelocityObstacles`` batch; returns the numbers of valid cones and walls."""
    m = 0
    for k in range(radius.shape[1]):
        if valid[r, k]:
            _put_cone(cones, overlap, m, apex[r, k, 0], apex[r, k, 1], rel_pos[r, k, 0], rel_pos[r, k, 1],
                      radius[r, k], time_horizon)
            m += 1
    w = 0
    for k in range(wall_gap.shape[1]):
        if wall_valid[r, k]:
            _put_wall(walls, w, wall_normal[r, k, 0], wall_normal[r, k, 1], wall_gap[r, k], time_horizon)
            w += 1
    return m, w



@_helper
def _cone_depth(cones: np.ndarray, overlap: np.ndarray, k: int, x: float, y: float) -> float:
    """Signed depth (m/s) of velocity ``(x, y)`` in scratch cone ``k``."""
    axial, lateral = _axial_lateral(cones[k, 2], cones[k, 3], x - cones[k, 0], y - cones[k, 1])
    return _depth(cones[k, 4], cones[k, 5], cones[k, 6], cones[k, 7], overlap[k], axial, lateral)


@_helper
def _unsafe(cones: np.ndarray, overlap: np.ndarray, m: int, walls: np.ndarray, w: int, x: float, y: float,
            tolerance: float) -> bool:
    """Velocity ``(x, y)`` is deeper than ``tolerance`` in one of the row's VOs."""
    for k in range(m):
        if _cone_depth(cones, overlap, k, x, y) > tolerance:
            return True
    for k in range(w):
        if x * walls[k, 0] + y * walls[k, 1] - walls[k, 2] > tolerance:
            return True
    return False


@_helper
def _offer(cones: np.ndarray, overlap: np.ndarray, m: int, walls: np.ndarray, w: int, x: float, y: float,
           target_x: float, target_y: float, disc_sq: float, tolerance: float, best: float, best_x: float,
           best_y: float) -> tuple:
    """The running best (distance to the target, velocity) after offering candidate ``(x, y)``.

    The candidate replaces the best when it is feasible (``x^2 + y^2 <= disc_sq`` and in no VO of the
    row) and strictly nearer; the membership test runs only for nearer candidates.
    """
    if x * x + y * y > disc_sq:
        return best, best_x, best_y
    dx, dy = x - target_x, y - target_y
    distance = math.sqrt(dx * dx + dy * dy)
    if not distance < best or _unsafe(cones, overlap, m, walls, w, x, y, tolerance):
        return best, best_x, best_y
    return distance, x, y


@_helper
def _boundary_primitives(cones: np.ndarray, overlap: np.ndarray, m: int, walls: np.ndarray, w: int,
                         lines: np.ndarray, circles: np.ndarray) -> tuple:
    """Lines ``{v : normal . v = offset}`` and cut circles bounding the row's VOs; returns their counts.

    ``lines`` ``(2M + W, 3)``: normal (2), offset (m/s) of the left legs or half-plane lines, the right
    legs, then the walls; ``circles`` ``(M + 1, 3)``: centre (2), radius (m/s) of the disk cones.
    """
    count = 0
    for right in (False, True):
        for k in range(m):
            if right and overlap[k]:
                continue
            apex_x, apex_y, axis_x, axis_y, sin_half, cos_half = (cones[k, 0], cones[k, 1], cones[k, 2],
                                                                  cones[k, 3], cones[k, 4], cones[k, 5])
            if overlap[k]:
                normal_x, normal_y = axis_x, axis_y
            else:  # -sin(alpha) u +- cos(alpha) u_perp with u_perp = (-u_y, u_x)
                side = -cos_half if right else cos_half
                normal_x, normal_y = -sin_half * axis_x + side * -axis_y, -sin_half * axis_y + side * axis_x
            lines[count, 0], lines[count, 1] = normal_x, normal_y
            lines[count, 2] = normal_x * apex_x + normal_y * apex_y
            count += 1
    for k in range(w):
        lines[count, 0], lines[count, 1], lines[count, 2] = walls[k, 0], walls[k, 1], walls[k, 2]
        count += 1
    circle_count = 0
    for k in range(m):
        if not overlap[k]:
            circles[circle_count, 0] = cones[k, 0] + cones[k, 6] * cones[k, 2]
            circles[circle_count, 1] = cones[k, 1] + cones[k, 6] * cones[k, 3]
            circles[circle_count, 2] = cones[k, 7]
            circle_count += 1
    return count, circle_count


# --------------------------------------------------------------------------------------------------
# Pairwise intersections of primitives.


@_helper
def _line_line(normal_ax: float, normal_ay: float, offset_a: float, normal_bx: float, normal_by: float,
               offset_b: float) -> tuple:
    """Intersection (2) of two lines and whether it exists (not parallel)."""
    det = normal_ax * normal_by - normal_ay * normal_bx
    if not abs(det) > _DEGENERACY_SLACK:
        return 0.0, 0.0, False
    x = (offset_a * normal_by - offset_b * normal_ay) / det
    return x, (normal_ax * offset_b - normal_bx * offset_a) / det, True


@_helper
def _line_circle(normal_x: float, normal_y: float, offset: float, centre_x: float, centre_y: float,
                 radius: float) -> tuple:
    """Foot of the circle centre on the line, half-chord vector (2 + 2) and whether they meet."""
    excess = normal_x * centre_x + normal_y * centre_y - offset
    foot_x, foot_y = centre_x - excess * normal_x, centre_y - excess * normal_y
    half_chord_sq = radius * radius - excess * excess
    ok = half_chord_sq >= -_DEGENERACY_SLACK * max(radius * radius, 1.0)
    half_chord = math.sqrt(max(half_chord_sq, 0.0))
    return foot_x, foot_y, half_chord * -normal_y, half_chord * normal_x, ok


@_helper
def _circle_circle(centre_ax: float, centre_ay: float, radius_a: float, centre_bx: float, centre_by: float,
                   radius_b: float) -> tuple:
    """Midpoint of the common chord, half-chord vector (2 + 2) and whether the circles meet."""
    between_x, between_y = centre_bx - centre_ax, centre_by - centre_ay
    distance = math.sqrt(between_x * between_x + between_y * between_y)
    slack = _DEGENERACY_SLACK * max(max(radius_a, radius_b), 1.0)
    if not (distance > 0 and distance <= radius_a + radius_b + slack and distance >= abs(radius_a - radius_b) - slack):
        return 0.0, 0.0, 0.0, 0.0, False
    along = (distance * distance + radius_a * radius_a - radius_b * radius_b) / (2 * distance)
    unit_x, unit_y = between_x / distance, between_y / distance
    half_chord = math.sqrt(max(radius_a * radius_a - along * along, 0.0))
    return centre_ax + along * unit_x, centre_ay + along * unit_y, half_chord * -unit_y, half_chord * unit_x, True
