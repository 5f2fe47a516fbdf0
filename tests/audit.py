"""An independent swept-collision audit with python-fcl, for tests.

Robots and obstacles are spheres in the z = 0 plane, each inflated by half the collision margin less
the world's contact tolerance (``envs.collision.CONTACT_TOLERANCE``, 1 um: gaps within it of delta are
touching, not colliding, so that floating-point rounding is not counted), so that two shapes touch
exactly when their surface gap reaches delta - tolerance. Each step's straight-line motion
is checked with fcl's continuous collision (exact for spheres with the default request). A cheap
axis-aligned box test of the swept disks, batched over environments, only decides which pairs to hand
to fcl.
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

    def _collide(self, r1: float, a0: np.ndarray, a1: np.ndarray, r2: float, b0: np.ndarray, b1: np.ndarray) -> bool:
        """fcl's continuous collision of two spheres moving straight from ``a0``/``b0`` to ``a1``/``b1``."""
        first = fcl.CollisionObject(fcl.Sphere(float(r1)), _transform(a0))
        second = fcl.CollisionObject(fcl.Sphere(float(r2)), _transform(b0))
        result = fcl.ContinuousCollisionResult()
        fcl.continuousCollide(first, _transform(a1), second, _transform(b1), self.request, result)
        return bool(result.is_collide)

    def step_batch(self, before: np.ndarray, after: np.ndarray, obstacle_centres: np.ndarray,
                   obstacle_radii: np.ndarray) -> np.ndarray:
        """Audit one step of ``B`` environments: robot positions ``(B, N, 2)`` before/after, obstacles
        ``(B, K, 2)`` and ``(B, K)``; returns the new hits per environment ``(B,)``.

        The swept disks' axis-aligned boxes (a necessary condition for contact) pick the pairs, batched;
        fcl decides each picked pair.
        """
        before, after = np.asarray(before, dtype=float), np.asarray(after, dtype=float)
        b, n = before.shape[:2]
        r = self.robot_radius + self.margin / 2
        lo, hi = np.minimum(before, after) - r, np.maximum(before, after) + r  # (B, N, 2)
        boxes = (hi[:, :, None] >= lo[:, None, :]).all(-1) & (hi[:, None, :] >= lo[:, :, None]).all(-1)
        boxes &= np.triu(np.ones((n, n), dtype=bool), 1)  # (B, N, N): each robot pair once
        hits = np.zeros(b, dtype=np.int64)
        for e, i, j in zip(*np.nonzero(boxes)):
            hits[e] += self._collide(r, before[e, i], after[e, i], r, before[e, j], after[e, j])
        centres = np.asarray(obstacle_centres, dtype=float)
        reach = np.asarray(obstacle_radii, dtype=float)[:, None, :, None] + self.margin / 2  # (B, 1, K, 1)
        near = ((hi[:, :, None] >= centres[:, None] - reach) & (centres[:, None] + reach >= lo[:, :, None])).all(-1)
        for e, i, k in zip(*np.nonzero(near)):  # (B, N, K) robot-obstacle pairs whose boxes overlap
            hits[e] += self._collide(r, before[e, i], after[e, i], reach[e, 0, k, 0], centres[e, k], centres[e, k])
        limit = self.bound - self.robot_radius - self.margin
        # the distance to a wall is linear along a segment: its minimum is at an end point
        hits += (np.abs(np.stack([before, after])) > limit).any(axis=(0, 3)).sum(axis=1)
        self.collisions += int(hits.sum())
        return hits
