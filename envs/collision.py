"""Swept (continuous) collision geometry for disks moving on straight segments during one step.

Between two steps every robot moves on the straight segment ``x(t) -> x(t) + v dt`` (see
``envs/dynamics/base.py``), so the relative motion of any pair is linear in time and its minimum
distance over the step has a closed form. These checks are exact for that motion, not sampled.
Shapes: ``B`` environments, ``N`` robots, ``K`` obstacles. The kernels are compiled with numba and
loop over environments and robots in machine code; one code path serves B = 1 and B = 4,096.

Contact tolerance. ``CONTACT_TOLERANCE`` (1 um) is the one numerical tolerance of contact, shared by
the three places that decide it: the safety projection inflates every combined radius by it (a pair
within it of the contact distance is *touching*: its velocity obstacle is the half-plane of separating
and tangential relative velocities), the braking fallback keeps every pair at or above the contact
distance and brakes only motions that reduce a gap there (``env_conflicts``: a touching pair may always
move apart), and the contact check (``env_contacts``) starts a contact only when a gap drops more than
the tolerance below the margin; a contact then lasts until the gap is back at the margin (so a pair
in contact that wobbles within the tolerance is one contact, not several). Floating-point rounding of
the position update (about 1e-16 m a step) therefore never becomes a counted collision, and a pair
that rounding left a hair inside the contact distance is never frozen there.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

CONTACT_TOLERANCE = 1e-6
"""m: gaps within this below the collision margin count as touching, not as a collision (module docstring)."""


class Contacts(NamedTuple):
    """Which pairs come closer than the collision distance during the step."""

    robot_robot: np.ndarray  # (B, N, N) bool, symmetric, diagonal False
    robot_obstacle: np.ndarray  # (B, N, K) bool
    robot_wall: np.ndarray  # (B, N) bool

    def per_robot(self) -> np.ndarray:
        """(B, N) bool: robot involved in any contact."""
        return self.robot_robot.any(axis=2) | self.robot_obstacle.any(axis=2) | self.robot_wall

    def count(self, previous: "Contacts | None" = None) -> np.ndarray:
        """(B,) int: pairs in contact (each robot pair once, walls once per robot); with ``previous``,
        only the pairs that were not in contact in ``previous`` (new contacts, i.e. collision events)."""
        counts = np.zeros(self.robot_wall.shape[0], dtype=np.int64)
        _count_contacts(*self, *(self if previous is None else previous), previous is not None, counts)
        return counts


@njit(cache=True)
def _count_contacts(robot_robot: np.ndarray, robot_obstacle: np.ndarray, robot_wall: np.ndarray,
                    before_robot: np.ndarray, before_obstacle: np.ndarray, before_wall: np.ndarray,
                    new_only: bool, counts: np.ndarray) -> None:
    n, k = robot_obstacle.shape[1], robot_obstacle.shape[2]
    for b in range(robot_wall.shape[0]):
        total = 0
        for i in range(n):
            for j in range(i + 1, n):
                total += robot_robot[b, i, j] and not (new_only and before_robot[b, i, j])
            for o in range(k):
                total += robot_obstacle[b, i, o] and not (new_only and before_obstacle[b, i, o])
            total += robot_wall[b, i] and not (new_only and before_wall[b, i])
        counts[b] = total


@njit(cache=True, inline="always")
def min_distance_along(px: float, py: float, dx: float, dy: float) -> float:
    """Minimum of ``|p + s d|`` over ``s in [0, 1]`` (the closest approach of a linear relative motion)."""
    dd = dx * dx + dy * dy
    s = 0.0
    if dd > 0.0:
        s = min(1.0, max(0.0, -(px * dx + py * dy) / dd))
    cx, cy = px + s * dx, py + s * dy
    return math.sqrt(cx * cx + cy * cy)


@njit(cache=True)
def env_contacts(b: int, positions: np.ndarray, displacements: np.ndarray, obstacle_centres: np.ndarray,
                 obstacle_radii: np.ndarray, robot_radius: float, margin: float, bound: float, tolerance: float,
                 before_robot: np.ndarray, before_obstacle: np.ndarray, before_wall: np.ndarray,
                 robot_robot: np.ndarray, robot_obstacle: np.ndarray, robot_wall: np.ndarray) -> None:
    """Fill environment ``b``'s rows of the three contact arrays (see ``swept_contacts``); ``before_*`` are
    the contacts of the previous step (a pair in contact there stays in contact up to the margin itself)."""
    n, k = positions.shape[1], obstacle_centres.shape[1]
    pair = 2.0 * robot_radius + margin
    wall = robot_radius + margin
    for i in range(n):
        xi, yi = positions[b, i, 0], positions[b, i, 1]
        ux, uy = displacements[b, i, 0], displacements[b, i, 1]
        robot_robot[b, i, i] = False
        for j in range(i + 1, n):
            d = min_distance_along(positions[b, j, 0] - xi, positions[b, j, 1] - yi,
                                   displacements[b, j, 0] - ux, displacements[b, j, 1] - uy)
            slack = 0.0 if before_robot[b, i, j] else tolerance
            robot_robot[b, i, j] = robot_robot[b, j, i] = d < pair - slack
        for o in range(k):
            d = min_distance_along(xi - obstacle_centres[b, o, 0], yi - obstacle_centres[b, o, 1], ux, uy)
            slack = 0.0 if before_obstacle[b, i, o] else tolerance
            robot_obstacle[b, i, o] = d < wall + obstacle_radii[b, o] - slack
        # the distance to a wall is linear along the segment: its minimum is at an end point
        reach = max(abs(xi), abs(yi), abs(xi + ux), abs(yi + uy))
        robot_wall[b, i] = bound - reach < wall - (0.0 if before_wall[b, i] else tolerance)


@njit(cache=True)
def env_conflicts(b: int, positions: np.ndarray, displacements: np.ndarray, obstacle_centres: np.ndarray,
                  obstacle_radii: np.ndarray, robot_radius: float, margin: float, bound: float,
                  robot_robot: np.ndarray, robot_obstacle: np.ndarray, robot_wall: np.ndarray) -> None:
    """Fill environment ``b``'s rows with the *conflicts* of the step, what the braking fallback stops.

    A pair conflicts when its minimum distance during the step is below the contact distance (``2R +
    margin``, ``R + r + margin``, ``R + margin`` from the wall) *and* below its distance at the start of
    the step: a motion that does not reduce the gap (apart, tangential, or none) never conflicts, so a
    pair already touching may always separate, and a pair of robots that do not move cannot conflict.
    """
    n, k = positions.shape[1], obstacle_centres.shape[1]
    pair = 2.0 * robot_radius + margin
    wall = robot_radius + margin
    for i in range(n):
        xi, yi = positions[b, i, 0], positions[b, i, 1]
        ux, uy = displacements[b, i, 0], displacements[b, i, 1]
        robot_robot[b, i, i] = False
        for j in range(i + 1, n):
            px, py = positions[b, j, 0] - xi, positions[b, j, 1] - yi
            d = min_distance_along(px, py, displacements[b, j, 0] - ux, displacements[b, j, 1] - uy)
            robot_robot[b, i, j] = robot_robot[b, j, i] = d < pair and d < math.sqrt(px * px + py * py)
        for o in range(k):
            px, py = xi - obstacle_centres[b, o, 0], yi - obstacle_centres[b, o, 1]
            d = min_distance_along(px, py, ux, uy)
            robot_obstacle[b, i, o] = d < wall + obstacle_radii[b, o] and d < math.sqrt(px * px + py * py)
        start = max(abs(xi), abs(yi))
        reach = max(start, abs(xi + ux), abs(yi + uy))
        robot_wall[b, i] = bound - reach < wall and reach > start


@njit(cache=True)
def _swept_contacts(positions: np.ndarray, displacements: np.ndarray, obstacle_centres: np.ndarray,
                    obstacle_radii: np.ndarray, robot_radius: float, margin: float, bound: float, tolerance: float,
                    before_robot: np.ndarray, before_obstacle: np.ndarray, before_wall: np.ndarray,
                    robot_robot: np.ndarray, robot_obstacle: np.ndarray, robot_wall: np.ndarray) -> None:
    for b in range(positions.shape[0]):
        env_contacts(b, positions, displacements, obstacle_centres, obstacle_radii, robot_radius, margin, bound,
                     tolerance, before_robot, before_obstacle, before_wall, robot_robot, robot_obstacle, robot_wall)


def empty_contacts(batch: int, robots: int, obstacles: int) -> Contacts:
    """All-False contact arrays for ``batch`` environments."""
    return Contacts(np.zeros((batch, robots, robots), dtype=np.bool_), np.zeros((batch, robots, obstacles), dtype=np.bool_),
                    np.zeros((batch, robots), dtype=np.bool_))


def swept_contacts(positions: np.ndarray, displacements: np.ndarray, obstacle_centres: np.ndarray,
                   obstacle_radii: np.ndarray, robot_radius: float, margin: float, bound: float,
                   tolerance: float = CONTACT_TOLERANCE, previous: Contacts | None = None) -> Contacts:
    """Pairs in contact during the straight-line step: their surface gap drops below ``margin - tolerance``
    at some instant, or below ``margin`` for pairs in contact in ``previous`` (the last step's contacts).

    ``positions``, ``displacements`` ``(B, N, 2)`` m; ``obstacle_centres`` ``(B, K, 2)``; ``obstacle_radii``
    ``(B, K)``. Robot pairs collide below ``2R + margin``, robot/obstacle below ``R + r + margin``,
    robot/wall when the centre comes within ``R + margin`` of the boundary, each less ``tolerance`` (m,
    default ``CONTACT_TOLERANCE``: gaps within it count as touching, see the module docstring) for a new
    contact.
    """
    b, n, _ = positions.shape
    contacts = empty_contacts(b, n, obstacle_centres.shape[1])
    before = empty_contacts(b, n, obstacle_centres.shape[1]) if previous is None else previous
    _swept_contacts(np.ascontiguousarray(positions, dtype=np.float64), np.ascontiguousarray(displacements, dtype=np.float64),
                    np.ascontiguousarray(obstacle_centres, dtype=np.float64), np.ascontiguousarray(obstacle_radii, dtype=np.float64),
                    float(robot_radius), float(margin), float(bound), float(tolerance), *before, *contacts)
    return contacts
