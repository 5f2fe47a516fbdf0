"""Scenarios: starts, goals (with headings) and disk obstacles, sampled from a seed or given explicitly.

Shapes (batched over ``B`` scenarios): starts ``(B, N, 2)``, start headings ``(B, N)``, goals
``(B, N, 3)`` as ``(x, y, heading)``, obstacle centres ``(B, K, 2)``, obstacle radii ``(B, K)``.

Sampled scenarios keep every obstacle at least ``2 (R + delta) + clearance`` away from every other
obstacle and from the walls. The inflated obstacles (radius ``r + R + delta``, the set a robot centre
must avoid) are then disjoint closed disks strictly inside the shrunken workspace, and a square minus
disjoint closed disks in its interior is connected: every goal is reachable from every start. Starts
and goals keep ``2R + delta + clearance`` from each other and ``R + delta + clearance`` from obstacles
and walls, so all robots can wait at their starts or park at their goals at the same time.

Explicit scenarios (``from_dict``, ``load``, or any ``Scenario`` given to ``World.reset``) are checked by
``validate``: shapes, overlaps, and reachability. Reachability reuses the same argument: when the inflated
obstacles are disjoint and clear of the walls, the free space is connected; otherwise it is labelled on
a grid (``REACH_GRID`` m), counting a grid point free only when it keeps ``REACH_GRID`` more than a robot
centre needs from every obstacle, so that the straight step between two neighbouring free points is
free too (a passage narrower than about two grid steps counts as closed), and each start and goal is
joined to the free grid points it sees along a free straight segment. All starts and goals must lie in
one component; a start or goal walled in by obstacles is a ``ValueError`` naming it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from envs.config import WorldConfig

REACH_GRID = 0.005
"""m: grid step of the reachability check of explicit scenarios (module docstring)."""
_CANDIDATES_PER_TRY = 16
_TRIES_PER_ENTITY = 32
_RESTARTS = 20


@dataclass(frozen=True)
class Scenario:
    """A batch of ``B`` scenarios of ``N`` robots and ``K`` obstacles (all float64)."""

    starts: np.ndarray  # (B, N, 2) m
    start_headings: np.ndarray  # (B, N) rad
    goals: np.ndarray  # (B, N, 3) m, m, rad
    obstacle_centres: np.ndarray  # (B, K, 2) m
    obstacle_radii: np.ndarray  # (B, K) m

    def __len__(self) -> int:
        return self.starts.shape[0]

    def __getitem__(self, index: Any) -> "Scenario":
        """Sub-batch (an int keeps the batch axis)."""
        if isinstance(index, (int, np.integer)):
            index = [int(index)]
        return Scenario(*(np.asarray(a)[index] for a in self.arrays()))

    def arrays(self) -> tuple[np.ndarray, ...]:
        return (self.starts, self.start_headings, self.goals, self.obstacle_centres, self.obstacle_radii)

    @staticmethod
    def concatenate(scenarios: list["Scenario"]) -> "Scenario":
        return Scenario(*(np.concatenate(parts, axis=0) for parts in zip(*(s.arrays() for s in scenarios))))

    # --- explicit scenarios -------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], obstacle_radius: float = 0.12) -> "Scenario":
        """One scenario from plain lists: ``starts`` [[x, y], ...], ``goals`` [[x, y, heading], ...],
        ``obstacles`` [[x, y] or [x, y, radius], ...] (optional), ``start_headings`` (optional)."""
        unknown = set(data) - {"starts", "goals", "obstacles", "start_headings"}
        if unknown:
            raise ValueError(f"scenario: unknown key(s) {sorted(unknown)}; valid: starts, goals, obstacles, start_headings")
        for key in ("starts", "goals"):
            if key not in data:
                raise ValueError(f"scenario: missing {key!r}")
        starts = _as_array(data["starts"], "starts", (None, 2))
        goals = _as_array(data["goals"], "goals", (starts.shape[0], 3))
        headings = _as_array(data.get("start_headings", np.zeros(starts.shape[0])), "start_headings", (starts.shape[0],))
        try:
            raw = np.asarray(data.get("obstacles") or np.zeros((0, 2)), dtype=float)
        except (TypeError, ValueError):
            raise ValueError("scenario obstacles: not numeric rows") from None
        if raw.ndim != 2 or raw.shape[1] not in (2, 3):
            raise ValueError(f"scenario: obstacles must be [x, y] or [x, y, radius] rows, got shape {raw.shape}")
        radii = raw[:, 2] if raw.shape[1] == 3 else np.full(raw.shape[0], obstacle_radius)
        _require_finite(raw, "obstacles")
        return cls(starts[None], headings[None], goals[None], raw[None, :, :2].copy(), radii[None].copy())

    @classmethod
    def load(cls, path: str | Path, obstacle_radius: float = 0.12) -> "Scenario":
        """One scenario from a ``.json`` or ``.yaml``/``.yml`` file with the keys of ``from_dict``."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".json", ".yaml", ".yml"):
            raise ValueError(f"scenario file {path}: expected .json, .yaml or .yml")
        import yaml

        text = path.read_text()
        try:
            data = json.loads(text) if suffix == ".json" else yaml.safe_load(text)
        except (ValueError, yaml.YAMLError) as error:
            raise ValueError(f"scenario file {path}: cannot parse: {error}") from None
        if not isinstance(data, Mapping):
            raise ValueError(f"scenario file {path}: expected a mapping at the top level")
        return cls.from_dict(data, obstacle_radius)

    def to_dict(self, index: int = 0) -> dict[str, list]:
        """Scenario ``index`` as plain lists (the ``from_dict`` format)."""
        obstacles = np.concatenate([self.obstacle_centres[index], self.obstacle_radii[index][:, None]], axis=1)
        return {"starts": self.starts[index].tolist(), "start_headings": self.start_headings[index].tolist(),
                "goals": self.goals[index].tolist(), "obstacles": obstacles.tolist()}

    def validate(self, config: WorldConfig) -> None:
        """Raise ``ValueError`` naming the problem if the batch does not fit ``config``."""
        b = len(self)
        n, k = config.robots, config.obstacles
        expected = {"starts": (b, n, 2), "start_headings": (b, n), "goals": (b, n, 3),
                    "obstacle_centres": (b, k, 2), "obstacle_radii": (b, k)}
        for name, shape in expected.items():
            value = getattr(self, name)
            if value.shape != shape:
                what = "robots" if name in ("starts", "start_headings", "goals") else "obstacles"
                raise ValueError(f"scenario {name}: shape {value.shape} does not match {what}={getattr(config, what)} (expected {shape})")
            _require_finite(value, name)
        if (self.obstacle_radii < 0).any():
            raise ValueError("scenario obstacle_radii: must be >= 0")
        r, margin = config.robot_radius, config.collision_margin
        limit = config.bound - r - margin
        for name, points in (("starts", self.starts), ("goals", self.goals[..., :2])):
            outside = np.abs(points).max(axis=-1) > limit
            if outside.any():
                bi, ni = np.argwhere(outside)[0]
                raise ValueError(f"scenario {name}[{ni}] of scenario {bi}: {points[bi, ni].tolist()} is closer than R + delta to the wall")
            gaps = _pairwise(points, points) - config.contact_distance
            gaps[:, np.arange(n), np.arange(n)] = np.inf
            if (gaps < 0).any():
                bi, i, j = np.argwhere(gaps < 0)[0]
                raise ValueError(f"scenario {name}[{i}] and {name}[{j}] of scenario {bi} overlap (closer than 2R + delta)")
            clearance = _pairwise(points, self.obstacle_centres) - (r + margin + self.obstacle_radii[:, None, :])
            if (clearance < 0).any():
                bi, i, j = np.argwhere(clearance < 0)[0]
                raise ValueError(f"scenario {name}[{i}] of scenario {bi} overlaps obstacle {j}")
        for bi in range(b):
            problem = _unreachable(self.starts[bi], self.goals[bi, :, :2], self.obstacle_centres[bi],
                                   self.obstacle_radii[bi] + r + margin, limit)
            if problem:
                raise ValueError(f"scenario {bi}: {problem}")


def sample_scenarios(config: WorldConfig, rng: np.random.Generator, count: int) -> Scenario:
    """``count`` random scenarios (see the module docstring for the guarantees).

    Bounded work: each entity gets a fixed number of candidate draws, a batch is restarted at most
    ``_RESTARTS`` times; a request that cannot be met raises ``ValueError`` naming the parameter.
    """
    _check_capacity(config)
    n, k = config.robots, config.obstacles
    starts = np.empty((count, n, 2))
    goals = np.empty((count, n, 2))
    centres = np.empty((count, k, 2))
    todo = np.arange(count)
    for _ in range(_RESTARTS):
        ok = _place_all(config, rng, starts, goals, centres, todo)
        todo = todo[~ok]
        if todo.size == 0:
            break
    else:
        raise ValueError(f"robots={n}, obstacles={k}: could not place all entities without overlap in "
                         f"{_RESTARTS} restarts; the workspace is too crowded for this request")
    return Scenario(starts=starts, start_headings=rng.uniform(-math.pi, math.pi, (count, n)),
                    goals=np.concatenate([goals, rng.uniform(-math.pi, math.pi, (count, n, 1))], axis=-1),
                    obstacle_centres=centres, obstacle_radii=np.full((count, k), config.obstacle_radius))


def _place_all(config: WorldConfig, rng: np.random.Generator, starts: np.ndarray, goals: np.ndarray,
               centres: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Place obstacles, then goals, then starts for the scenarios ``rows``; returns which succeeded."""
    r, margin, gap = config.robot_radius, config.collision_margin, config.spawn_clearance
    ro = config.obstacle_radius
    inflated = r + margin
    ok = np.ones(rows.size, dtype=bool)
    # (array, half-width of the sampling box, [(other array, number placed fn, min centre distance)])
    for j in range(config.obstacles):
        rules = [(centres, j, 2 * ro + 2 * inflated + gap)]
        ok &= _place(rng, centres, j, rows, config.bound - ro - 2 * inflated - gap, rules)
    for j in range(config.robots):
        rules = [(centres, config.obstacles, ro + inflated + gap), (goals, j, config.contact_distance + gap)]
        ok &= _place(rng, goals, j, rows, config.bound - inflated - gap, rules)
    for j in range(config.robots):
        rules = [(centres, config.obstacles, ro + inflated + gap), (goals, config.robots, config.contact_distance + gap),
                 (starts, j, config.contact_distance + gap)]
        ok &= _place(rng, starts, j, rows, config.bound - inflated - gap, rules)
    return ok


def _place(rng: np.random.Generator, target: np.ndarray, slot: int, rows: np.ndarray, half_width: float,
           rules: list[tuple[np.ndarray, int, float]]) -> np.ndarray:
    """Draw ``target[rows, slot]`` uniformly in the box, away from the first ``count`` entries of each rule."""
    placed = np.zeros(rows.size, dtype=bool)
    if half_width <= 0:
        return placed
    for _ in range(_TRIES_PER_ENTITY):
        pending = np.flatnonzero(~placed)
        if pending.size == 0:
            break
        candidates = rng.uniform(-half_width, half_width, (pending.size, _CANDIDATES_PER_TRY, 2))
        valid = np.ones(candidates.shape[:2], dtype=bool)
        for other, count, distance in rules:
            if count:
                existing = other[rows[pending], :count]  # (P, count, 2)
                diff = candidates[:, :, None, :] - existing[:, None, :, :]
                valid &= (np.einsum("pcei,pcei->pce", diff, diff) >= distance * distance).all(axis=-1)
        found = valid.any(axis=1)
        first = valid.argmax(axis=1)
        chosen = pending[found]
        target[rows[chosen], slot] = candidates[found, first[found]]
        placed[chosen] = True
    return placed


def _check_capacity(config: WorldConfig) -> None:
    """Reject requests whose exclusion disks cannot fit, before any sampling."""
    inflated = config.robot_radius + config.collision_margin
    side = 2 * (config.bound - inflated - config.spawn_clearance)
    if side <= 0:
        raise ValueError("bound: the workspace is too small for one robot")
    robot_area = config.robots * math.pi * ((config.contact_distance + config.spawn_clearance) / 2) ** 2
    obstacle_area = config.obstacles * math.pi * (config.obstacle_radius + inflated + config.spawn_clearance / 2) ** 2
    if 2 * robot_area + obstacle_area > 0.7 * side * side:  # starts and goals each need room
        what = "robots" if 2 * robot_area > obstacle_area else "obstacles"
        raise ValueError(f"{what}: robots={config.robots}, obstacles={config.obstacles} do not fit in the "
                         f"[-{config.bound}, {config.bound}]^2 workspace with the required clearances")


def _unreachable(starts: np.ndarray, goals: np.ndarray, centres: np.ndarray, reach: np.ndarray,
                 limit: float) -> str | None:
    """Why not every goal is reachable from every start of one scenario, or ``None`` when all are.

    ``starts``/``goals`` ``(N, 2)`` m, obstacle ``centres`` ``(K, 2)`` m; ``reach`` ``(K,)`` m is the distance a
    robot centre must keep from each centre (``r + R + delta``) and ``limit`` m bounds its coordinates
    (``bound - R - delta``). See the module docstring for the argument.
    """
    k = len(reach)
    if k == 0:
        return None
    between = _pairwise(centres, centres) - (reach[:, None] + reach[None, :])
    between[np.arange(k), np.arange(k)] = np.inf
    if (between > 0).all() and (np.abs(centres).max(axis=-1) + reach < limit).all():
        return None  # the sampler's argument: disjoint inflated obstacles inside the workspace
    step = REACH_GRID
    axis = np.linspace(-limit, limit, int(math.floor(2 * limit / step)) + 1)
    spacing = axis[1] - axis[0]
    grid = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1)  # (G, G, 2)
    free = np.ones(grid.shape[:2], dtype=bool)
    for centre, distance in zip(centres, reach):
        offset = grid - centre
        free &= np.einsum("ijk,ijk->ij", offset, offset) >= (distance + spacing) ** 2
    from scipy import ndimage

    labels, count = ndimage.label(free)  # 4-connected: neighbouring free points are joined by free steps
    parent = list(range(count + 1))

    def root(label: int) -> int:
        while parent[label] != label:
            parent[label] = parent[parent[label]]
            label = parent[label]
        return label

    points = [("starts", i, p) for i, p in enumerate(starts)] + [("goals", i, p) for i, p in enumerate(goals)]
    components = []
    window = 4  # grid points within 4 steps: a point clear of the obstacles sees free ones (module docstring)
    for name, index, point in points:
        row, column = (int(round((point[0] + limit) / spacing)), int(round((point[1] + limit) / spacing)))
        rows = slice(max(row - window, 0), row + window + 1)
        columns = slice(max(column - window, 0), column + window + 1)
        near = labels[rows, columns].reshape(-1)
        targets = grid[rows, columns].reshape(-1, 2)
        seen = {int(label) for label, target in zip(near, targets)
                if label and _segment_clear(point, target, centres, reach)}
        if not seen:
            return f"{name}[{index}] at {point.tolist()} is walled in by obstacles (no room to leave it)"
        first = root(min(seen))
        for label in seen:
            parent[root(label)] = first
        components.append((name, index, point, first))
    roots = [root(label) for *_, label in components]
    if len(set(roots)) == 1:
        return None
    cells = np.bincount(labels.reshape(-1), minlength=count + 1)
    size = {r: sum(int(cells[label]) for label in range(1, count + 1) if root(label) == r) for r in set(roots)}
    reference = max(set(roots), key=lambda r: size[r])  # the largest region the points reach: the open workspace
    other = components[roots.index(reference)]
    name, index, point, _ = components[next(i for i, r in enumerate(roots) if r != reference)]
    return (f"{name}[{index}] at {point.tolist()} is walled in by obstacles: no path from it to {other[0]}[{other[1]}] "
            f"at {other[2].tolist()} keeps R + delta from every obstacle (passages narrower than about "
            f"{2 * REACH_GRID:g} m count as closed)")


def _segment_clear(a: np.ndarray, b: np.ndarray, centres: np.ndarray, reach: np.ndarray) -> bool:
    """The segment from ``a`` to ``b`` (m) keeps at least ``reach`` from every centre."""
    direction = b - a
    length_sq = float(direction @ direction)
    s = np.clip(((centres - a) @ direction) / max(length_sq, 1e-300), 0.0, 1.0)
    closest = a + s[:, None] * direction
    return bool((np.einsum("ki,ki->k", closest - centres, closest - centres) >= reach * reach).all())


def _pairwise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances between points ``(..., P, 2)`` and ``(..., Q, 2)`` -> ``(..., P, Q)``."""
    diff = a[..., :, None, :] - b[..., None, :, :]
    return np.sqrt(np.einsum("...i,...i->...", diff, diff))


def _as_array(value: Any, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"scenario {name}: not numeric") from None
    if array.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, array.shape)):
        raise ValueError(f"scenario {name}: expected shape {tuple('N' if s is None else s for s in shape)}, got {array.shape}")
    _require_finite(array, name)
    return array


def _require_finite(array: np.ndarray, name: str) -> None:
    if not np.isfinite(array).all():
        raise ValueError(f"scenario {name}: contains NaN or inf")
