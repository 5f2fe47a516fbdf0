"""The data types of the velocity-obstacle layer: its settings, a batch of VOs and a projection's result."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True)
class VelocityObstacleConfig:
    """Parameters of the velocity-obstacle safety layer."""

    time_horizon: float = 0.5  # tau, s
    sigmoid_sharpness: float = 6.0  # c, dimensionless (see sigmoid_projection)
    tolerance: float = 1e-9  # m/s; membership slack, boundary counts as safe

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                    and value > 0):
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
