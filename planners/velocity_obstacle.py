"""Truncated velocity obstacles (VOs) for disk robots: membership, escape vectors and projections.

This module is the single home of velocity-obstacle geometry; the env safety layer, the ORCA
planner and the figures import it. Everything is batched over ``R`` robots ("rows") as float64
numpy arrays; units are metres and seconds.

Geometry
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
robot reaches its clearance; its VO is ``{ v : v . n > gap / tau }`` with depth ``v . n - gap / tau``.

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

Implementation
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
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from numba import njit

# Relative slack for comparing projection distances: a candidate this close to the lower bound is
# optimal, and primitives this far beyond the best distance so far are still enumerated.
_OPTIMALITY_SLACK = 1e-12
# |sin| of the angle below which two lines count as parallel, and relative slack that lets grazing
# (tangent) line/circle and circle/circle intersections through.
_DEGENERACY_SLACK = 1e-12

# Projection modes of the kernels.
_MIN, _SIGMOID = 0, 1
_MODES = {"min": _MIN, "sigmoid": _SIGMOID}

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


@dataclass(frozen=True)
class VelocityObstacleConfig:
    """Parameters of the velocity-obstacle safety layer."""

    time_horizon: float = 0.5  # tau, s
    sigmoid_sharpness: float = 6.0  # c, dimensionless (see sigmoid_projection)
    tolerance: float = 1e-9  # m/s; membership slack, boundary counts as safe

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{field.name}: must be finite and > 0, got {value!r}")


@dataclass(frozen=True, eq=False)
class VelocityObstacles:
    """Batched truncated VOs for R robots: M disk cones and W wall half-planes."""

    apex: np.ndarray  # (R, M, 2) m/s
    rel_pos: np.ndarray  # (R, M, 2) m
    radius: np.ndarray  # (R, M) m
    valid: np.ndarray  # (R, M) bool (masked slots are ignored everywhere)
    wall_normal: np.ndarray  # (R, W, 2)
    wall_gap: np.ndarray  # (R, W) m
    wall_valid: np.ndarray  # (R, W) bool
    time_horizon: float  # s

    def __post_init__(self) -> None:
        for name in ("apex", "rel_pos", "radius", "wall_normal", "wall_gap"):
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=np.float64))
        for name in ("valid", "wall_valid"):
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=bool))
        for name in ("radius", "wall_gap"):
            if getattr(self, name).ndim != 2:
                raise ValueError(f"{name}: expected shape (R, slots), got {getattr(self, name).shape}")
        rows, cones = self.radius.shape
        walls = self.wall_gap.shape[1]
        expected = {"apex": (rows, cones, 2), "rel_pos": (rows, cones, 2), "radius": (rows, cones),
                    "valid": (rows, cones), "wall_normal": (rows, walls, 2), "wall_gap": (rows, walls),
                    "wall_valid": (rows, walls)}
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"{name}: expected shape {shape}, got {getattr(self, name).shape}")
        if not (math.isfinite(self.time_horizon) and self.time_horizon > 0):
            raise ValueError(f"time_horizon: must be finite and > 0, got {self.time_horizon!r}")
        cone_ok = np.isfinite(self.rel_pos[..., 0] + self.rel_pos[..., 1] + self.apex[..., 0] + self.apex[..., 1]
                              + self.radius) & (self.radius >= 0)
        if not np.all(cone_ok | ~self.valid):
            raise ValueError("rel_pos/apex/radius: valid slots need finite values and radius >= 0")
        wall_ok = (np.abs(self.wall_normal[..., 0] ** 2 + self.wall_normal[..., 1] ** 2 - 1.0) <= 1e-6) & (
            self.wall_gap >= 0) & np.isfinite(self.wall_gap)
        if not np.all(wall_ok | ~self.wall_valid):
            raise ValueError("wall_normal/wall_gap: valid walls need unit normals and finite gaps >= 0")

    @property
    def num_rows(self) -> int:
        """R, the number of robots."""
        return self.radius.shape[0]

    @property
    def num_cones(self) -> int:
        """M, the number of disk-cone slots per row."""
        return self.radius.shape[1]

    @property
    def num_walls(self) -> int:
        """W, the number of wall slots per row."""
        return self.wall_gap.shape[1]

    def select(self, rows: np.ndarray) -> "VelocityObstacles":
        """The VOs of a subset of rows (boolean mask of length R or integer indices)."""
        return VelocityObstacles(self.apex[rows], self.rel_pos[rows], self.radius[rows], self.valid[rows],
                                 self.wall_normal[rows], self.wall_gap[rows], self.wall_valid[rows],
                                 self.time_horizon)

    def _kernel_args(self) -> tuple:
        """The arrays (C-contiguous, checked dtypes) and horizon, in the kernels' argument order."""
        return (self.apex, self.rel_pos, self.radius, self.valid, self.wall_normal, self.wall_gap, self.wall_valid,
                float(self.time_horizon))


class ProjectionResult(NamedTuple):
    """Output of a projection onto the safe set."""

    velocity: np.ndarray  # (R, 2) m/s
    projected: np.ndarray  # (R,) bool  the input was unsafe and got changed
    feasible: np.ndarray  # (R,) bool  a safe velocity within the limits exists
    #                       (False -> velocity is zeros, the caller brakes)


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

    With a heading, the sigmoid output is moved onto the heading line ``(v . d) d`` (``d`` as given)
    and ``feasible`` is evaluated there.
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
        feasible = not _unsafe(cones, overlap, m, walls, w, x, y, tolerance)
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
        if mode == _MIN:
            for b in range(worlds):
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


def disk_and_wall_obstacles(positions: np.ndarray, velocities: np.ndarray, obstacle_centres: np.ndarray,
                            obstacle_radii: np.ndarray, robot_radius: float, margin: float, bound: float,
                            sensing_radius: float, time_horizon: float, inflation: float = 1e-6) -> VelocityObstacles:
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
                  max_speed: float | np.ndarray, mode: str, inflation: float = 1e-6) -> ProjectionResult:
    """Fused VO construction and projection for B worlds of N robots: the env's safety-layer entry point.

    Same as ``disk_and_wall_obstacles(positions, velocities, obstacle_centres, obstacle_radii,
    robot_radius, margin, bound, sensing_radius, config.time_horizon, inflation)`` followed by, on the
    flattened commands ``commanded`` ``(B, N, 2)`` m/s:

    - ``mode="min"``: ``min_projection(vo, commanded, max_speed, direction, config.tolerance)``;
    - ``mode="sigmoid"``: ``sigmoid_projection(vo, commanded, max_speed, config.sigmoid_sharpness,
      config.tolerance)``; with ``direction`` the output is then moved back onto each heading line,
      ``v <- (v . d) d`` (``d`` as given), and ``feasible`` reports the safety of that velocity;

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
