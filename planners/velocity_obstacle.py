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
feasible ones and picks the nearest. To stay fast it works in stages on the rows that need it:
cheap candidates first (the exit point of each violated VO), certified optimal when they reach a
lower bound on the distance, and the full enumeration only over primitives that can still hold
the optimum. ``sigmoid_projection`` is the paper's smooth alternative (Eq. sigmoidprojection),
used during training; it is neither exact nor always safe.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

# Relative slack for comparing projection distances: a candidate this close to the lower bound is
# optimal, and primitives this far beyond the best distance so far are still enumerated.
_OPTIMALITY_SLACK = 1e-12
# |sin| of the angle below which two lines count as parallel, and relative slack that lets grazing
# (tangent) line/circle and circle/circle intersections through.
_DEGENERACY_SLACK = 1e-12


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
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        for name in ("valid", "wall_valid"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=bool))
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


class ProjectionResult(NamedTuple):
    """Output of a projection onto the safe set."""

    velocity: np.ndarray  # (R, 2) m/s
    projected: np.ndarray  # (R,) bool  the input was unsafe and got changed
    feasible: np.ndarray  # (R,) bool  a safe velocity within the limits exists
    #                       (False -> velocity is zeros, the caller brakes)


# --------------------------------------------------------------------------------------------------
# Cone frame: per-slot quantities shared by every computation.


class _DiskFrame(NamedTuple):
    """Per-cone constants in the frame of the cone axis (arrays of one common shape ``S``)."""

    axis: np.ndarray  # (*S, 2) unit vector along p (+x where p = 0)
    sin_half: np.ndarray  # (*S,) sin(alpha) = r / |p|
    cos_half: np.ndarray  # (*S,) cos(alpha), 0 when overlapping
    cut_distance: np.ndarray  # (*S,) |p| / tau, m/s: distance from the apex to the cut-circle centre
    cut_radius: np.ndarray  # (*S,) r / tau, m/s
    overlapping: np.ndarray  # (*S,) bool, |p| <= r: half-plane VO


def _length(vectors: np.ndarray) -> np.ndarray:
    """Euclidean length of 2-vectors ``(..., 2)`` -> ``(...)``."""
    return np.sqrt(vectors[..., 0] ** 2 + vectors[..., 1] ** 2)


def _disk_frame(rel_pos: np.ndarray, radius: np.ndarray, time_horizon: float) -> _DiskFrame:
    """Cone constants for relative positions ``(*S, 2)`` m and combined radii ``(*S,)`` m."""
    distance = _length(rel_pos)
    coincident = distance == 0
    safe_distance = np.where(coincident, 1.0, distance)
    axis = rel_pos / safe_distance[..., None]
    if coincident.any():
        axis[coincident] = (1.0, 0.0)
    overlapping = distance <= radius
    sin_half = np.where(overlapping, 1.0, np.maximum(radius / safe_distance, 0.0))
    cos_half = np.sqrt(1.0 - sin_half * sin_half)
    return _DiskFrame(axis, sin_half, cos_half, distance / time_horizon, radius / time_horizon, overlapping)


def _axial_lateral(axis: np.ndarray, w_x: np.ndarray, w_y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axial ``w . u`` and signed lateral ``u x w`` (> 0 left of the axis) components."""
    return w_x * axis[..., 0] + w_y * axis[..., 1], w_y * axis[..., 0] - w_x * axis[..., 1]


def _cone_depth(frame: _DiskFrame, axial: np.ndarray, lateral: np.ndarray) -> np.ndarray:
    """Signed depth (m/s, > 0 inside) of relative velocities given by their frame components."""
    lateral = np.abs(lateral)
    offset = axial - frame.cut_distance
    centre_distance = np.sqrt(offset * offset + lateral * lateral)
    facing_apex = -offset >= frame.sin_half * centre_distance
    depth = np.where(facing_apex, frame.cut_radius - centre_distance,
                     axial * frame.sin_half - lateral * frame.cos_half)
    return np.where(frame.overlapping, axial, depth)


def _cone_escape(frame: _DiskFrame, axial: np.ndarray, lateral: np.ndarray,
                 overlap_cut: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Escape ``u`` and outward normal, both ``(*S, 2)`` in world axes, for frame components.

    ``u`` goes from ``w`` to the nearest boundary point, so ``u . normal`` is the signed depth.
    ``overlap_cut`` = (centre distance, radius) in m/s replaces the half-plane of overlapping slots by
    that disk (RVO2's cut-off circle at the time step).
    """
    side = np.where(lateral > 0, 1.0, -1.0)  # ties go to the right leg, as in RVO2
    offset = axial - frame.cut_distance
    centre_distance = np.sqrt(offset * offset + lateral * lateral)
    on_arc = (-offset >= frame.sin_half * centre_distance) & (centre_distance > 0)
    safe_centre_distance = np.where(centre_distance > 0, centre_distance, 1.0)
    normal_axial = np.where(on_arc, offset / safe_centre_distance, -frame.sin_half)
    normal_lateral = np.where(on_arc, lateral / safe_centre_distance, side * frame.cos_half)
    depth = np.where(on_arc, frame.cut_radius - centre_distance,
                     axial * frame.sin_half - np.abs(lateral) * frame.cos_half)
    if overlap_cut is None:
        overlap_normal_axial, overlap_normal_lateral, overlap_depth = -1.0, 0.0, axial
    else:
        cut_distance, cut_radius = overlap_cut
        overlap_offset = axial - cut_distance
        overlap_centre_distance = np.sqrt(overlap_offset**2 + lateral**2)
        inside_centre = overlap_centre_distance > 0
        safe = np.where(inside_centre, overlap_centre_distance, 1.0)
        overlap_normal_axial = np.where(inside_centre, overlap_offset / safe, -1.0)
        overlap_normal_lateral = np.where(inside_centre, lateral / safe, 0.0)
        overlap_depth = cut_radius - overlap_centre_distance
    normal_axial = np.where(frame.overlapping, overlap_normal_axial, normal_axial)
    normal_lateral = np.where(frame.overlapping, overlap_normal_lateral, normal_lateral)
    depth = np.where(frame.overlapping, overlap_depth, depth)
    axis_x, axis_y = frame.axis[..., 0], frame.axis[..., 1]
    normal = np.stack([normal_axial * axis_x - normal_lateral * axis_y,
                       normal_axial * axis_y + normal_lateral * axis_x], axis=-1)
    return depth[..., None] * normal, normal


# --------------------------------------------------------------------------------------------------
# Geometry of a VelocityObstacles batch.


@dataclass(frozen=True)
class _Geometry:
    """Derived constants of a ``VelocityObstacles`` batch, packed in few arrays so rows gather fast.

    ``cones`` ``(R, M, 8)``: apex (2, m/s), axis (2), sin_half, cos_half, cut_distance, cut_radius
    (m/s); ``cone_flags`` ``(R, M, 2)``: valid, overlapping; ``walls`` ``(R, W, 3)``: unit normal (2),
    offset = gap / tau (m/s); ``wall_valid`` ``(R, W)``.
    """

    cones: np.ndarray
    cone_flags: np.ndarray
    walls: np.ndarray
    wall_valid: np.ndarray

    @staticmethod
    def of(vo: VelocityObstacles, rows: np.ndarray) -> "_Geometry":
        """The geometry of rows ``rows`` (integer indices) of ``vo``."""
        frame = _disk_frame(vo.rel_pos[rows], vo.radius[rows], vo.time_horizon)
        cones = np.concatenate([vo.apex[rows], frame.axis, np.stack(
            [frame.sin_half, frame.cos_half, frame.cut_distance, frame.cut_radius], axis=-1)], axis=-1)
        walls = np.concatenate([vo.wall_normal[rows], (vo.wall_gap[rows] / vo.time_horizon)[..., None]], axis=-1)
        return _Geometry(cones, np.stack([vo.valid[rows], frame.overlapping], axis=-1), walls, vo.wall_valid[rows])

    def take(self, rows: np.ndarray) -> "_Geometry":
        """The geometry of the given rows (indices may repeat)."""
        return _Geometry(self.cones[rows], self.cone_flags[rows], self.walls[rows], self.wall_valid[rows])

    @property
    def apex(self) -> np.ndarray:
        """(R, M, 2) m/s."""
        return self.cones[..., 0:2]

    @property
    def cone_valid(self) -> np.ndarray:
        """(R, M) bool."""
        return self.cone_flags[..., 0]

    @property
    def frame(self) -> _DiskFrame:
        """Cone frames, arrays (R, M)."""
        c = self.cones
        return _DiskFrame(c[..., 2:4], c[..., 4], c[..., 5], c[..., 6], c[..., 7], self.cone_flags[..., 1])

    @property
    def wall_normal(self) -> np.ndarray:
        """(R, W, 2)."""
        return self.walls[..., 0:2]

    @property
    def wall_offset(self) -> np.ndarray:
        """(R, W) m/s."""
        return self.walls[..., 2]

    def depths(self, velocity: np.ndarray) -> np.ndarray:
        """Signed depths ``(R, M + W)`` m/s of one velocity per row ``(R, 2)``; masked slots -inf."""
        frame, apex = self.frame, self.apex
        v_x, v_y = velocity[:, 0, None], velocity[:, 1, None]
        cone = _cone_depth(frame, *_axial_lateral(frame.axis, v_x - apex[..., 0], v_y - apex[..., 1]))
        normal = self.wall_normal
        wall = v_x * normal[..., 0] + v_y * normal[..., 1] - self.wall_offset
        return np.concatenate([np.where(self.cone_valid, cone, -np.inf), np.where(self.wall_valid, wall, -np.inf)],
                              axis=1)

    def single_slot(self, rows: np.ndarray, slots: np.ndarray) -> "_Geometry":
        """Row ``rows[k]`` with only its slot ``slots[k]`` (cones first, then walls) left valid."""
        num_cones = self.cones.shape[1]
        keep = np.arange(num_cones + self.walls.shape[1]) == slots[:, None]
        flags = self.cone_flags[rows]
        flags[..., 0] &= keep[:, :num_cones]
        return _Geometry(self.cones[rows], flags, self.walls[rows], self.wall_valid[rows] & keep[:, num_cones:])

    def cone_frame(self, rows: np.ndarray, slots: np.ndarray) -> tuple[_DiskFrame, np.ndarray]:
        """Frames (arrays ``(K,)``) and apexes ``(K, 2)`` m/s of cone ``slots[k]`` of row ``rows[k]``."""
        flat = rows * self.cones.shape[1] + slots
        cones = self.cones.reshape(-1, self.cones.shape[2])[flat]
        overlapping = self.cone_flags.reshape(-1, 2)[flat, 1]
        return _DiskFrame(cones[:, 2:4], cones[:, 4], cones[:, 5], cones[:, 6], cones[:, 7], overlapping), cones[:, 0:2]

    def unsafe(self, points: np.ndarray, rows: np.ndarray, tolerance: float) -> np.ndarray:
        """``(K,)`` bool: velocity ``points[k]`` is deeper than ``tolerance`` in a valid VO of row ``rows[k]``.

        Evaluated on the (candidate, valid slot) pairs only.
        """
        unsafe = np.zeros(len(rows), dtype=bool)
        candidate, slot = np.nonzero(self.cone_valid[rows])
        frame, apex = self.cone_frame(rows[candidate], slot)
        w = points[candidate] - apex
        unsafe[candidate[_cone_depth(frame, *_axial_lateral(frame.axis, w[:, 0], w[:, 1])) > tolerance]] = True
        candidate, slot = np.nonzero(self.wall_valid[rows])
        walls = self.walls.reshape(-1, 3)[rows[candidate] * self.walls.shape[1] + slot]
        excess = np.einsum("ki,ki->k", points[candidate], walls[:, 0:2]) - walls[:, 2]
        unsafe[candidate[excess > tolerance]] = True
        return unsafe

    def escapes(self, points: np.ndarray, rows: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """Nearest boundary point ``(K, 2)`` to ``points[k]`` of slot ``slots[k]`` (cones, then walls), row ``rows[k]``."""
        num_cones = self.cones.shape[1]
        result = np.empty_like(points)
        is_cone = slots < num_cones
        frame, apex = self.cone_frame(rows[is_cone], slots[is_cone])
        w = points[is_cone] - apex
        escape, _ = _cone_escape(frame, *_axial_lateral(frame.axis, w[:, 0], w[:, 1]))
        result[is_cone] = points[is_cone] + escape
        walls = self.walls[rows[~is_cone], slots[~is_cone] - num_cones]
        excess = np.einsum("ki,ki->k", points[~is_cone], walls[:, 0:2]) - walls[:, 2]
        result[~is_cone] = points[~is_cone] - excess[:, None] * walls[:, 0:2]
        return result

    def boundary_primitives(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Lines ``{v : normal . v = offset}`` and cut circles bounding the VOs of each row.

        Returns line normals ``(R, L, 2)``, offsets ``(R, L)`` m/s, validity ``(R, L)``
        (L = 2M + W: left legs or half-plane lines, right legs, walls) and cut-circle centres
        ``(R, M, 2)``, radii ``(R, M)`` m/s, validity ``(R, M)``.
        """
        f, apex, valid = self.frame, self.apex, self.cone_valid
        lateral_axis = np.stack([-f.axis[..., 1], f.axis[..., 0]], axis=-1)
        disk = valid & ~f.overlapping
        left_leg = -f.sin_half[..., None] * f.axis + f.cos_half[..., None] * lateral_axis
        right_leg = -f.sin_half[..., None] * f.axis - f.cos_half[..., None] * lateral_axis
        first = np.where(f.overlapping[..., None], f.axis, left_leg)
        normals = np.concatenate([first, right_leg, self.wall_normal], axis=1)
        offsets = np.concatenate([np.einsum("rmi,rmi->rm", first, apex),
                                  np.einsum("rmi,rmi->rm", right_leg, apex), self.wall_offset], axis=1)
        line_valid = np.concatenate([valid, disk, self.wall_valid], axis=1)
        centres = apex + f.cut_distance[..., None] * f.axis
        return normals, offsets, line_valid, centres, f.cut_radius, disk


def _slot_depths(vo: VelocityObstacles, velocity: np.ndarray) -> np.ndarray:
    """Signed depths ``(R, M + W)`` m/s of one velocity per row ``(R, 2)``, computed on valid slots only."""
    num_cones, num_walls = vo.num_cones, vo.num_walls
    depth = np.full((vo.num_rows, num_cones + num_walls), -np.inf)
    flat = np.flatnonzero(vo.valid)
    rows = flat // num_cones if num_cones else flat
    frame = _disk_frame(vo.rel_pos.reshape(-1, 2)[flat], vo.radius.reshape(-1)[flat], vo.time_horizon)
    w = velocity[rows] - vo.apex.reshape(-1, 2)[flat]
    depth[rows, flat - rows * num_cones] = _cone_depth(frame, *_axial_lateral(frame.axis, w[:, 0], w[:, 1]))
    flat = np.flatnonzero(vo.wall_valid)
    rows = flat // num_walls if num_walls else flat
    wall = (np.einsum("ki,ki->k", velocity[rows], vo.wall_normal.reshape(-1, 2)[flat])
            - vo.wall_gap.reshape(-1)[flat] / vo.time_horizon)
    depth[rows, num_cones + flat - rows * num_walls] = wall
    return depth


# --------------------------------------------------------------------------------------------------
# Public membership API.


def _velocities(values: np.ndarray, rows: int, name: str) -> np.ndarray:
    """``values`` as a finite float64 ``(rows, 2)`` array, else ValueError naming it."""
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (rows, 2) or not np.all(np.isfinite(values)):
        raise ValueError(f"{name}: expected finite values of shape {(rows, 2)}, got shape {values.shape}")
    return values


def _check_tolerance(tolerance: float) -> None:
    """ValueError unless ``tolerance`` (m/s) is finite and >= 0."""
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance: must be finite and >= 0, got {tolerance!r}")


def _speed_limits(max_speed: float | np.ndarray, rows: int) -> np.ndarray:
    """Per-row speed limits ``(R,)`` m/s, validated."""
    limits = np.broadcast_to(np.asarray(max_speed, dtype=np.float64), (rows,))
    if not np.all(np.isfinite(limits) & (limits >= 0)):
        raise ValueError("max_speed: must be finite and >= 0")
    return limits


def penetration(vo: VelocityObstacles, velocity: np.ndarray) -> np.ndarray:
    """Signed depth ``(R, M + W)`` m/s of ``velocity`` ``(R, 2)`` in each VO, cones then walls.

    Positive inside (distance to the boundary), negative outside (minus the distance to the VO),
    ``-inf`` for masked slots.
    """
    return _slot_depths(vo, _velocities(velocity, vo.num_rows, "velocity"))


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
    rel_pos, rel_vel, radius = np.broadcast_arrays(np.asarray(rel_pos, dtype=np.float64),
                                                   np.asarray(rel_vel, dtype=np.float64),
                                                   np.asarray(radius, dtype=np.float64)[..., None])
    radius = radius[..., 0]
    frame = _disk_frame(rel_pos, radius, time_horizon)
    axial, lateral = _axial_lateral(frame.axis, rel_vel[..., 0], rel_vel[..., 1])
    overlap_cut = None
    if overlap_time is not None:
        overlap_cut = (frame.cut_distance * time_horizon / overlap_time, radius / overlap_time)
    return _cone_escape(frame, axial, lateral, overlap_cut)


# --------------------------------------------------------------------------------------------------
# Exact min projection.


def _nearest_feasible(geometry: _Geometry, target: np.ndarray, speed_limit: np.ndarray, points: np.ndarray,
                      rows: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Among candidate velocities ``points`` ``(K, 2)`` of rows ``rows`` ``(K,)``, the nearest feasible one per row.

    Feasible: within the speed limit (+ tolerance) and in no VO. Returns the rows that have one
    (unique), their best candidate ``(., 2)`` and its distance to ``target[row]`` (m/s).
    """
    within = np.einsum("ki,ki->k", points, points) <= (speed_limit[rows] + tolerance) ** 2
    points, rows = points[within], rows[within]
    safe = ~geometry.unsafe(points, rows, tolerance)
    points, rows = points[safe], rows[safe]
    distance = _length(points - target[rows])
    order = np.lexsort((distance, rows))
    first = np.ones(len(order), dtype=bool)
    first[1:] = rows[order[1:]] != rows[order[:-1]]
    best = order[first]
    return rows[best], points[best], distance[best]


class _Best(NamedTuple):
    """Running best feasible velocity per row (``distance`` inf while none is known)."""

    velocity: np.ndarray  # (R, 2) m/s
    distance: np.ndarray  # (R,) m/s from the target

    def offer(self, rows: np.ndarray, velocity: np.ndarray, distance: np.ndarray) -> None:
        """Keep ``velocity[k]`` for ``rows[k]`` (unique rows) where it is closer than the current best."""
        better = distance < self.distance[rows]
        self.velocity[rows[better]] = velocity[better]
        self.distance[rows[better]] = distance[better]


class _Primitives(NamedTuple):
    """Boundary primitives of R rows: lines ``{v : normal . v = offset}`` and circles, with usability masks."""

    line_normal: np.ndarray  # (R, L, 2)
    line_offset: np.ndarray  # (R, L) m/s
    line_usable: np.ndarray  # (R, L) valid and meeting the speed disc
    circle_centre: np.ndarray  # (R, C, 2) m/s, cut circles then the speed circle
    circle_radius: np.ndarray  # (R, C) m/s
    circle_usable: np.ndarray  # (R, C)

    @staticmethod
    def of(geometry: _Geometry, speed_limit: np.ndarray, tolerance: float) -> "_Primitives":
        normal, offset, line_valid, centre, radius, circle_valid = geometry.boundary_primitives()
        rows = len(speed_limit)
        centre = np.concatenate([centre, np.zeros((rows, 1, 2))], axis=1)
        radius = np.concatenate([radius, speed_limit[:, None]], axis=1)
        circle_valid = np.concatenate([circle_valid, np.ones((rows, 1), dtype=bool)], axis=1)
        reach = speed_limit[:, None] + tolerance
        line_usable = line_valid & (np.abs(offset) <= reach)
        circle_usable = circle_valid & (np.abs(_length(centre) - radius) <= reach)
        return _Primitives(normal, offset, line_usable, centre, radius, circle_usable)


def _line_line(normal_a: np.ndarray, offset_a: np.ndarray, normal_b: np.ndarray,
               offset_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Intersections ``(K, 1, 2)`` of line pairs and whether they exist ``(K, 1)`` (not parallel)."""
    det = normal_a[:, 0] * normal_b[:, 1] - normal_a[:, 1] * normal_b[:, 0]
    ok = np.abs(det) > _DEGENERACY_SLACK
    det = np.where(ok, det, 1.0)
    x = (offset_a * normal_b[:, 1] - offset_b * normal_a[:, 1]) / det
    y = (normal_a[:, 0] * offset_b - normal_b[:, 0] * offset_a) / det
    return np.stack([x, y], axis=1)[:, None], ok[:, None]


def _line_circle(normal: np.ndarray, offset: np.ndarray, centre: np.ndarray,
                 radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both intersections ``(K, 2, 2)`` of lines with circles and whether they exist ``(K, 2)``."""
    excess = np.einsum("ki,ki->k", normal, centre) - offset
    foot = centre - excess[:, None] * normal
    half_chord_sq = radius**2 - excess**2
    ok = half_chord_sq >= -_DEGENERACY_SLACK * np.maximum(radius**2, 1.0)
    tangent = np.stack([-normal[:, 1], normal[:, 0]], axis=1)
    half_chord = np.sqrt(np.maximum(half_chord_sq, 0.0))[:, None] * tangent
    return np.stack([foot + half_chord, foot - half_chord], axis=1), np.stack([ok, ok], axis=1)


def _circle_circle(centre_a: np.ndarray, radius_a: np.ndarray, centre_b: np.ndarray,
                   radius_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both intersections ``(K, 2, 2)`` of circle pairs and whether they exist ``(K, 2)``."""
    between = centre_b - centre_a
    distance = _length(between)
    slack = _DEGENERACY_SLACK * np.maximum(np.maximum(radius_a, radius_b), 1.0)
    ok = (distance > 0) & (distance <= radius_a + radius_b + slack) & (distance >= np.abs(radius_a - radius_b) - slack)
    safe_distance = np.where(distance > 0, distance, 1.0)
    along = (distance**2 + radius_a**2 - radius_b**2) / (2 * safe_distance)
    unit = between / safe_distance[:, None]
    tangent = np.stack([-unit[:, 1], unit[:, 0]], axis=1)
    half_chord = np.sqrt(np.maximum(radius_a**2 - along**2, 0.0))[:, None] * tangent
    base = centre_a + along[:, None] * unit
    return np.stack([base + half_chord, base - half_chord], axis=1), np.stack([ok, ok], axis=1)


def _near_primitives(primitives: _Primitives, target: np.ndarray, reach: np.ndarray,
                     tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Usable lines ``(R, L)`` and circles ``(R, C)`` within ``reach`` ``(R,)`` m/s of the target.

    Primitives farther away cannot hold a candidate nearer than ``reach``.
    """
    slack = (tolerance + _OPTIMALITY_SLACK * (1.0 + reach))[:, None]
    line_excess = np.einsum("rli,ri->rl", primitives.line_normal, target) - primitives.line_offset
    centre_distance = _length(target[:, None, :] - primitives.circle_centre)
    near_lines = primitives.line_usable & (np.abs(line_excess) <= reach[:, None] + slack)
    circle_gap = np.abs(centre_distance - primitives.circle_radius)
    near_circles = primitives.circle_usable & (circle_gap <= reach[:, None] + slack)
    return near_lines, near_circles


def _feet(primitives: _Primitives, target: np.ndarray, lines: np.ndarray,
          circles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest points to the target of the selected lines ``(R, L)`` and circles ``(R, C)``.

    Returns points ``(K, 2)`` and rows ``(K,)``.
    """
    line_rows, line = np.nonzero(lines)
    normal = primitives.line_normal[line_rows, line]
    excess = np.einsum("ki,ki->k", normal, target[line_rows]) - primitives.line_offset[line_rows, line]
    line_feet = target[line_rows] - excess[:, None] * normal
    circle_rows, circle = np.nonzero(circles)
    outward = target[circle_rows] - primitives.circle_centre[circle_rows, circle]
    length = _length(outward)
    # at the centre every circle point is equally near; (1, 0) stands for all of them
    direction = outward / np.where(length > 0, length, 1.0)[:, None]
    direction[length == 0] = (1.0, 0.0)
    circle_feet = (primitives.circle_centre[circle_rows, circle]
                   + primitives.circle_radius[circle_rows, circle, None] * direction)
    return np.concatenate([line_feet, circle_feet]), np.concatenate([line_rows, circle_rows])


@functools.lru_cache(maxsize=64)
def _pair_indices(num_lines: int, num_circles: int) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Index pairs (a, b) for line/line (a < b), line/circle and circle/circle (a < b) intersections."""
    line_index, circle_index = np.meshgrid(np.arange(num_lines), np.arange(num_circles), indexing="ij")
    return np.triu_indices(num_lines, 1), (line_index.ravel(), circle_index.ravel()), np.triu_indices(num_circles, 1)


def _intersections(primitives: _Primitives, lines: np.ndarray, circles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All pairwise intersections among the selected lines ``(R, L)`` and circles ``(R, C)``.

    Returns points ``(K, 2)`` and rows ``(K,)``.
    """
    normal, offset, centre, radius = (primitives.line_normal, primitives.line_offset, primitives.circle_centre,
                                      primitives.circle_radius)
    line_pairs, line_circle_pairs, circle_pairs = _pair_indices(lines.shape[1], circles.shape[1])
    points: list[np.ndarray] = []
    rows: list[np.ndarray] = []
    for selected_a, selected_b, (index_a, index_b), intersect in (
            (lines, lines, line_pairs,
             lambda r, a, b: _line_line(normal[r, a], offset[r, a], normal[r, b], offset[r, b])),
            (lines, circles, line_circle_pairs,
             lambda r, a, b: _line_circle(normal[r, a], offset[r, a], centre[r, b], radius[r, b])),
            (circles, circles, circle_pairs,
             lambda r, a, b: _circle_circle(centre[r, a], radius[r, a], centre[r, b], radius[r, b]))):
        pair_rows, pair = np.nonzero(selected_a[:, index_a] & selected_b[:, index_b])
        found, ok = intersect(pair_rows, index_a[pair], index_b[pair])
        points.append(found[ok])
        rows.append(np.broadcast_to(pair_rows[:, None], ok.shape)[ok])
    return np.concatenate(points), np.concatenate(rows)


def _exact_candidates(geometry: _Geometry, target: np.ndarray, speed_limit: np.ndarray, reach: np.ndarray,
                      tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Feet of the target on, and pairwise intersections of, the primitives within ``reach`` ``(R,)`` m/s.

    These hold the nearest feasible velocity whenever it is within ``reach``. Returns points
    ``(K, 2)`` and rows ``(K,)``.
    """
    primitives = _Primitives.of(geometry, speed_limit, tolerance)
    lines, circles = _near_primitives(primitives, target, reach, tolerance)
    feet, feet_rows = _feet(primitives, target, lines, circles)
    crossings, crossing_rows = _intersections(primitives, lines, circles)
    return np.concatenate([feet, crossings]), np.concatenate([feet_rows, crossing_rows])


def _project_holonomic(geometry: _Geometry, target: np.ndarray, depth: np.ndarray, speed_limit: np.ndarray,
                       tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Nearest feasible velocity in the speed disc to ``target`` ``(R, 2)``: velocity ``(R, 2)``, feasible ``(R,)``.

    ``depth`` ``(R, M + W)`` are the target's signed depths. Each stage offers candidates and may
    raise a lower bound on the optimal distance; a row is done once its best feasible candidate
    reaches the bound:

    1. the exit point of each violated VO and the speed-clipped target (bound:
       ``max(depths, |target| - max_speed)``);
    2. where an exit point leaves the speed disc: the exact nearest point of ``disc - that VO``
       (a relaxation, so its distance is a bound too);
    3. the full enumeration over the primitives within the best distance found so far.
    """
    rows_count = len(target)
    best = _Best(np.zeros((rows_count, 2)), np.full(rows_count, np.inf))
    speed = _length(target)
    lower_bound = np.maximum(np.max(depth, axis=1, initial=0.0), speed - speed_limit)

    violated_rows, violated_slots = np.nonzero(depth > tolerance)
    exits = geometry.escapes(target[violated_rows], violated_rows, violated_slots)
    fast = np.nonzero(speed > speed_limit)[0]
    clipped = target[fast] * (speed_limit[fast] / speed[fast])[:, None]
    best.offer(*_nearest_feasible(geometry, target, speed_limit, np.concatenate([exits, clipped]),
                                  np.concatenate([violated_rows, fast]), tolerance))

    def pending() -> np.ndarray:
        return best.distance > lower_bound * (1.0 + _OPTIMALITY_SLACK) + _OPTIMALITY_SLACK

    leaves_disc = pending()[violated_rows] & (np.einsum("ki,ki->k", exits, exits)
                                              > (speed_limit[violated_rows] + tolerance) ** 2)
    if leaves_disc.any():
        rows, slots = violated_rows[leaves_disc], violated_slots[leaves_disc]
        single = geometry.single_slot(rows, slots)
        single_target, single_limit = target[rows], speed_limit[rows]
        points, point_rows = _exact_candidates(single, single_target, single_limit, np.full(len(rows), np.inf),
                                               tolerance)
        found, nearest, distance = _nearest_feasible(single, single_target, single_limit, points, point_rows, tolerance)
        relaxed_distance = np.full(len(rows), np.inf)
        relaxed_distance[found] = distance
        np.maximum.at(lower_bound, rows, relaxed_distance)
        best.offer(*_nearest_feasible(geometry, target, speed_limit, nearest, rows[found], tolerance))

    rows = np.nonzero(pending())[0]
    if len(rows):
        sub, sub_target, sub_limit = geometry.take(rows), target[rows], speed_limit[rows]
        points, point_rows = _exact_candidates(sub, sub_target, sub_limit, best.distance[rows], tolerance)
        found, nearest, distance = _nearest_feasible(sub, sub_target, sub_limit, points, point_rows, tolerance)
        best.offer(rows[found], nearest, distance)
    return best.velocity, np.isfinite(best.distance)


def _project_on_segment(geometry: _Geometry, target: np.ndarray, direction: np.ndarray, speed_limit: np.ndarray,
                        tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Nearest feasible velocity on ``{s d : |s| <= max_speed}`` to ``target`` ``(R, 2)``: velocity, feasible.

    The safe part of the segment is a union of intervals whose ends are ``+-max_speed`` or crossings
    of the line with a boundary primitive, so the nearest safe point is one of those ends (or 0).
    """
    normals, offsets, line_valid, centres, radii, circle_valid = geometry.boundary_primitives()
    limit = speed_limit[:, None]
    normal_along = np.einsum("rli,ri->rl", normals, direction)
    crosses = line_valid & (np.abs(normal_along) > _DEGENERACY_SLACK)
    line_s = offsets / np.where(crosses, normal_along, 1.0)
    centre_along = np.einsum("rmi,ri->rm", centres, direction)
    discriminant = centre_along**2 - np.einsum("rmi,rmi->rm", centres, centres) + radii**2
    meets = circle_valid & (discriminant >= -_DEGENERACY_SLACK * np.maximum(radii**2, 1.0))
    root = np.sqrt(np.maximum(discriminant, 0.0))
    ends = np.array([-1.0, 0.0, 1.0]) * limit
    s = np.concatenate([ends, line_s, centre_along - root, centre_along + root], axis=1)
    exists = np.concatenate([np.ones(ends.shape, dtype=bool), crosses, meets, meets], axis=1)
    usable = exists & (np.abs(s) <= limit + tolerance)
    rows, k = np.nonzero(usable)
    points = np.clip(s[rows, k], -speed_limit[rows], speed_limit[rows])[:, None] * direction[rows]
    best = _Best(np.zeros_like(target), np.full(len(target), np.inf))
    best.offer(*_nearest_feasible(geometry, target, speed_limit, points, rows, tolerance))
    return best.velocity, np.isfinite(best.distance)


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
    rows_count = len(target)
    speed_limit = _speed_limits(max_speed, rows_count)
    _check_tolerance(tolerance)
    if direction is None:
        speed = _length(target)
        scale = np.minimum(1.0, speed_limit / np.where(speed > 0, speed, 1.0))
        reference = target * scale[:, None]
    else:
        direction = _velocities(direction, rows_count, "direction")
        heading_norm = _length(direction)
        if not np.all(heading_norm > 0):
            raise ValueError("direction: every row needs a non-zero heading")
        direction = direction / heading_norm[:, None]
        along = np.clip(np.einsum("ri,ri->r", target, direction), -speed_limit, speed_limit)
        reference = along[:, None] * direction
    needs = (_slot_depths(vo, reference) > tolerance).any(axis=1)
    result = reference.copy()
    feasible = np.ones(rows_count, dtype=bool)
    rows = np.nonzero(needs)[0]
    if len(rows):
        sub = _Geometry.of(vo, rows)
        if direction is None:
            depth = sub.depths(target[rows])
            result[rows], feasible[rows] = _project_holonomic(sub, target[rows], depth, speed_limit[rows], tolerance)
        else:
            result[rows], feasible[rows] = _project_on_segment(sub, target[rows], direction[rows],
                                                               speed_limit[rows], tolerance)
    return ProjectionResult(result, needs, feasible)


# --------------------------------------------------------------------------------------------------
# Sigmoid projection.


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
    current = _velocities(velocity, vo.num_rows, "velocity").copy()
    speed_limit = _speed_limits(max_speed, len(current))
    _check_tolerance(tolerance)
    projected = (_slot_depths(vo, current) > tolerance).any(axis=1)
    for slot in range(vo.num_cones):
        rows = np.nonzero(vo.valid[:, slot])[0]
        cone = _disk_frame(vo.rel_pos[rows, slot], vo.radius[rows, slot], vo.time_horizon)
        apex = vo.apex[rows, slot]
        w = current[rows] - apex
        axial, lateral = _axial_lateral(cone.axis, w[:, 0], w[:, 1])
        hit = _cone_depth(cone, axial, lateral) > tolerance
        half_width = axial * cone.sin_half / np.where(cone.overlapping, 1.0, cone.cos_half)
        safe_half_width = np.where(half_width > 0, half_width, 1.0)
        # v_k + (v_i - v_k) sigmoid(z) = v_j + half_width (2 sigmoid(z) - 1) u_perp, and 2 sigmoid(z) - 1 = tanh(z / 2)
        new_lateral = half_width * np.tanh(0.5 * sharpness * lateral / safe_half_width)
        new_lateral = np.where(cone.overlapping, lateral, new_lateral)
        new_axial = np.where(cone.overlapping, 0.0, axial)
        lateral_axis = np.stack([-cone.axis[:, 1], cone.axis[:, 0]], axis=1)
        moved = apex + new_axial[:, None] * cone.axis + new_lateral[:, None] * lateral_axis
        current[rows[hit]] = moved[hit]
    for wall in range(vo.num_walls):
        rows = np.nonzero(vo.wall_valid[:, wall])[0]
        normal = vo.wall_normal[rows, wall]
        excess = np.einsum("ri,ri->r", current[rows], normal) - vo.wall_gap[rows, wall] / vo.time_horizon
        hit = excess > tolerance
        current[rows[hit]] -= excess[hit, None] * normal[hit]
    speed = _length(current)
    current *= np.minimum(1.0, speed_limit / np.where(speed > 0, speed, 1.0))[:, None]
    safe = ~(_slot_depths(vo, current) > tolerance).any(axis=1)
    return ProjectionResult(current, projected, safe)


# --------------------------------------------------------------------------------------------------
# Builder for the env's disk robots, disk obstacles and square workspace.

_WALL_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])  # x = +b, x = -b, y = +b, y = -b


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
    positions = np.asarray(positions, dtype=np.float64)
    velocities = np.asarray(velocities, dtype=np.float64)
    obstacle_centres = np.asarray(obstacle_centres, dtype=np.float64)
    obstacle_radii = np.asarray(obstacle_radii, dtype=np.float64)
    worlds, robots, _ = positions.shape
    obstacles = obstacle_radii.shape[1]
    if velocities.shape != positions.shape:
        raise ValueError(f"velocities: expected shape {positions.shape}, got {velocities.shape}")
    if obstacle_centres.shape != (worlds, obstacles, 2):
        raise ValueError(f"obstacle_centres: expected shape {(worlds, obstacles, 2)}, got {obstacle_centres.shape}")
    for name, value in (("robot_radius", robot_radius), ("margin", margin), ("sensing_radius", sensing_radius),
                        ("inflation", inflation)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name}: must be finite and >= 0, got {value!r}")
    for name, value in (("bound", bound), ("time_horizon", time_horizon)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: must be finite and > 0, got {value!r}")

    slot = np.arange(robots - 1)[None, :]
    others = slot + (slot >= np.arange(robots)[:, None])  # (N, N-1): the other robots of each robot
    robot_rel = positions[:, others] - positions[:, :, None]
    obstacle_rel = obstacle_centres[:, None] - positions[:, :, None]
    rel_pos = np.concatenate([robot_rel, obstacle_rel], axis=2)
    apex = np.concatenate([velocities[:, others], np.zeros_like(obstacle_rel)], axis=2)
    other_radius = np.concatenate([np.full((worlds, robots, robots - 1), float(robot_radius)),
                                   np.broadcast_to(obstacle_radii[:, None], (worlds, robots, obstacles))], axis=2)
    radius = robot_radius + other_radius + margin + inflation
    valid = rel_pos[..., 0] ** 2 + rel_pos[..., 1] ** 2 <= (sensing_radius + other_radius) ** 2  # |p| - r_o <= s

    toward_wall = positions @ _WALL_NORMALS.T  # (B, N, 4) signed coordinate toward each wall
    clearance = bound - robot_radius - margin - inflation
    wall_gap = np.maximum(clearance - toward_wall, 0.0)
    wall_valid = bound - toward_wall <= sensing_radius
    rows, cones = worlds * robots, robots - 1 + obstacles
    return VelocityObstacles(apex.reshape(rows, cones, 2), rel_pos.reshape(rows, cones, 2),
                             radius.reshape(rows, cones), valid.reshape(rows, cones),
                             np.broadcast_to(_WALL_NORMALS, (rows, 4, 2)).copy(), wall_gap.reshape(rows, 4),
                             wall_valid.reshape(rows, 4), float(time_horizon))
