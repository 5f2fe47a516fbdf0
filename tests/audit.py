"""An independent swept-collision audit with python-fcl, for tests.

Robots and obstacles are spheres in the z = 0 plane, each inflated by half the collision margin less
the world's contact tolerance (``envs.collision.CONTACT_TOLERANCE``, 1 um: gaps within it of delta are
touching, not colliding, so that floating-point rounding is not counted), so that two shapes touch
exactly when their surface gap reaches delta - tolerance. Each step's straight-line motion
is checked with fcl's continuous collision (exact for spheres with the default request). A cheap
axis-aligned box test of the swept disks only decides which pairs to hand to fcl.
"""

from __future__ import annotations

import fcl
import numpy as np

from envs.collision import CONTACT_TOLERANCE


def _transform(xy: np.ndarray) -> fcl.Transform:
    return fcl.Transform(np.array([xy[0], xy[1], 0.0]))


class SweptAudit:
    """Counts colliding pairs in the swept motion between consecutive world snapshots."""

    def __init__(self, robot_radius: float, margin: float, bound: float, tolerance: float = CONTACT_TOLERANCE) -> None:
        self.robot_radius, self.margin, self.bound = robot_radius, margin - tolerance, bound
        self.request = fcl.ContinuousCollisionRequest()
        self.collisions = 0

    def _hit(self, r1: float, a0, a1, r2: float, b0, b1) -> bool:
        lo1, hi1 = np.minimum(a0, a1) - r1, np.maximum(a0, a1) + r1
        lo2, hi2 = np.minimum(b0, b1) - r2, np.maximum(b0, b1) + r2
        if (hi1 < lo2).any() or (hi2 < lo1).any():
            return False
        first = fcl.CollisionObject(fcl.Sphere(r1), _transform(a0))
        second = fcl.CollisionObject(fcl.Sphere(r2), _transform(b0))
        result = fcl.ContinuousCollisionResult()
        fcl.continuousCollide(first, _transform(a1), second, _transform(b1), self.request, result)
        return bool(result.is_collide)

    def step(self, before: np.ndarray, after: np.ndarray, obstacle_centres: np.ndarray,
             obstacle_radii: np.ndarray) -> int:
        """Audit one environment's step: robot positions ``(N, 2)`` before/after; returns new hits."""
        r = self.robot_radius + self.margin / 2
        hits = 0
        n = before.shape[0]
        for i in range(n):
            for j in range(i + 1, n):
                hits += self._hit(r, before[i], after[i], r, before[j], after[j])
            for centre, radius in zip(obstacle_centres, obstacle_radii):
                hits += self._hit(r, before[i], after[i], radius + self.margin / 2, centre, centre)
        limit = self.bound - self.robot_radius - self.margin
        # the distance to a wall is linear along a segment: its minimum is at an end point
        hits += int((np.abs(np.stack([before, after])) > limit).any(axis=(0, 2)).sum())
        self.collisions += hits
        return hits
