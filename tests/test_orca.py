"""ORCA (planners/orca.py): RVO2 (pyrvo) as oracle, the linear programs against brute force, hand-made scenes."""

from __future__ import annotations

import numpy as np
import pytest

from envs.config import WorldConfig
from planners.orca import (
    OrcaConfig,
    OrcaLines,
    orca_lines,
    orca_velocities,
    repair_reciprocity,
    solve,
    solve_on_segment,
)

DT = 0.1
WORLD = WorldConfig()
FREE = OrcaConfig(bound=None)  # no walls: comparable with RVO2


def random_scenes(rng: np.random.Generator, worlds: int, robots: int, half_width: float) -> tuple[np.ndarray, ...]:
    """Crowded random states: positions (may overlap), current and preferred velocities, all (B, N, 2)."""
    positions = rng.uniform(-half_width, half_width, (worlds, robots, 2))
    velocities = rng.uniform(-0.35, 0.35, (worlds, robots, 2))
    preferred = rng.uniform(-0.5, 0.5, (worlds, robots, 2))
    return positions, velocities, preferred


def max_violation(lines: OrcaLines, velocity: np.ndarray, columns: slice = slice(None)) -> np.ndarray:
    """Largest violation ``offset - n . v`` per row over the valid lines of ``columns`` (-inf if none)."""
    violation = lines.offset - lines.nx * velocity[:, 0:1] - lines.ny * velocity[:, 1:2]
    return np.where(lines.valid, violation, -np.inf)[:, columns].max(axis=1, initial=-np.inf)


def line_set(normals: np.ndarray, offsets: np.ndarray, hard: int = 0) -> OrcaLines:
    """One row of lines ``n . v >= c`` from normals ``(L, 2)`` (normalised here) and offsets ``(L,)``."""
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    return OrcaLines(normals[None, :, 0].copy(), normals[None, :, 1].copy(), np.asarray(offsets, float)[None],
                     np.ones((1, len(offsets)), dtype=bool), hard)


# --- RVO2 as oracle ----------------------------------------------------------------------------


def rvo2_step(positions: np.ndarray, velocities: np.ndarray, preferred: np.ndarray, config: OrcaConfig):
    """RVO2's new velocities (N, 2), neighbour counts (N,) and ORCA lines (per agent: normals, offsets)."""
    pyrvo = pytest.importorskip("pyrvo")
    simulator = pyrvo.RVOSimulator(DT, config.neighbor_dist, config.max_neighbors, config.time_horizon,
                                   config.time_horizon_obst, config.radius, config.max_speed)
    for position, velocity, wanted in zip(positions, velocities, preferred):
        agent = simulator.add_agent(tuple(position), config.neighbor_dist, config.max_neighbors, config.time_horizon,
                                    config.time_horizon_obst, config.radius, config.max_speed, tuple(velocity))
        simulator.set_agent_pref_velocity(agent, tuple(wanted))
    simulator.do_step()
    new = np.array([simulator.get_agent_velocity(i).to_tuple() for i in range(len(positions))])
    counts = np.array([simulator.get_agent_num_agent_neighbors(i) for i in range(len(positions))])
    lines = []
    for i in range(len(positions)):
        rows = [simulator.get_agent_orca_line(i, k) for k in range(simulator.get_agent_num_orca_lines(i))]
        normals = np.array([(-d[1], d[0]) for d, _ in rows]).reshape(-1, 2)  # permitted side is left of d
        offsets = np.array([(-d[1]) * p[0] + d[0] * p[1] for d, p in rows])
        lines.append((normals, offsets))
    return new, counts, lines


def test_lines_and_velocities_match_rvo2_on_random_scenes() -> None:
    pytest.importorskip("pyrvo")
    rng = np.random.default_rng(0)
    config = OrcaConfig(bound=None, neighbor_dist=0.4, max_neighbors=4)
    positions, velocities, preferred = random_scenes(rng, 60, 7, 0.35)
    lines = orca_lines(positions, velocities, None, None, config, DT)
    ours, infeasible = solve(lines, preferred.reshape(-1, 2), config.max_speed)
    theirs, counts, reference_lines = [], [], []
    for b in range(len(positions)):
        new, count, rows = rvo2_step(positions[b], velocities[b], preferred[b], config)
        theirs.append(new)
        counts.append(count)
        reference_lines.extend(rows)
    theirs = np.concatenate(theirs)
    counts = np.concatenate(counts)
    np.testing.assert_array_equal(lines.valid.sum(axis=1), counts)  # same neighbours (range, max_neighbors)
    for row, (normals, offsets) in enumerate(reference_lines):  # same lines, same order (nearest first)
        np.testing.assert_allclose(np.stack([lines.nx[row, :counts[row]], lines.ny[row, :counts[row]]], axis=1),
                                   normals, atol=2e-4)
        np.testing.assert_allclose(lines.offset[row, :counts[row]], offsets, atol=2e-4)
    assert 0.03 < infeasible.mean() < 0.5  # the scenes exercise both programs
    error = np.linalg.norm(ours - theirs, axis=1)
    assert error[~infeasible].max() < 1e-4  # float32 RVO2
    # Infeasible rows: RVO2's incremental fallback and ours minimise the same largest violation.
    reference = OrcaLines(lines.nx, lines.ny, lines.offset, lines.valid, 0)
    assert np.all(max_violation(reference, ours)[infeasible] <= max_violation(reference, theirs)[infeasible] + 1e-4)
    assert np.mean(error[infeasible] < 1e-2) > 0.9


def test_matches_rvo2_over_a_closed_loop() -> None:
    pyrvo = pytest.importorskip("pyrvo")
    config = OrcaConfig(bound=None)
    rng = np.random.default_rng(5)  # jittered antipodal swap: symmetric ties would be float32 coin flips in RVO2
    angles = np.arange(8) * np.pi / 4 + rng.uniform(-0.1, 0.1, 8)
    positions = rng.uniform(0.5, 0.7, (8, 1)) * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    goals = -positions + rng.uniform(-0.05, 0.05, (8, 2))
    simulator = pyrvo.RVOSimulator(DT, config.neighbor_dist, config.max_neighbors, config.time_horizon,
                                   config.time_horizon_obst, config.radius, config.max_speed)
    for position in positions:
        simulator.add_agent(tuple(position))
    p, v = positions[None].copy(), np.zeros((1, 8, 2))
    compared = 0
    for _ in range(40):
        offset = goals - p[0]
        preferred = offset * np.minimum(1 / DT, 0.5 / np.maximum(np.linalg.norm(offset, axis=1, keepdims=True), 1e-12))
        for i in range(8):
            simulator.set_agent_pref_velocity(i, tuple(preferred[i]))
        simulator.do_step()
        lines = orca_lines(p, v, None, None, config, DT)
        v_flat, infeasible = solve(lines, preferred, config.max_speed)
        theirs = np.array([simulator.get_agent_velocity(i).to_tuple() for i in range(8)])
        assert np.abs(v_flat - theirs)[~infeasible].max(initial=0.0) < 1e-4
        compared += np.count_nonzero(~infeasible)
        v = v_flat[None]
        p = p + v * DT
        for i in range(8):  # keep RVO2 on our state so that float32 differences cannot compound
            simulator.set_agent_position(i, tuple(p[0, i]))
            simulator.set_agent_velocity(i, tuple(v[0, i]))
    assert compared > 250


# --- the linear programs -----------------------------------------------------------------------


def polygon_lp(lines: OrcaLines, radius: float, hard: int, outer: bool) -> float | None:
    """Smallest achievable largest violation of the agent lines (hard lines kept) over a 512-gon
    circumscribing (``outer``) or inscribed in the speed disc; None when the hard lines leave nothing."""
    from scipy.optimize import linprog

    angles = np.arange(512) * 2 * np.pi / 512
    reach = radius if outer else radius * np.cos(np.pi / 512)
    normals = np.stack([lines.nx[0], lines.ny[0]], axis=1)
    rows = [np.column_stack([-normals[hard:], -np.ones(len(normals) - hard)]),  # c - n . v <= t
            np.column_stack([-normals[:hard], np.zeros(hard)]),  # n . v >= c
            np.column_stack([np.cos(angles), np.sin(angles), np.zeros(512)])]
    bounds = np.concatenate([-lines.offset[0, hard:], -lines.offset[0, :hard], np.full(512, reach)])
    result = linprog([0, 0, 1], A_ub=np.vstack(rows), b_ub=bounds, bounds=[(None, None)] * 3, method="highs")
    return float(result.x[2]) if result.status == 0 else None


@pytest.mark.slow
def test_feasible_program_is_the_nearest_feasible_velocity() -> None:
    from scipy.optimize import minimize

    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(40):
        count = int(rng.integers(1, 6))
        lines = line_set(rng.standard_normal((count, 2)), rng.uniform(-0.3, 0.15, count))
        target = rng.uniform(-0.7, 0.7, (1, 2))
        inner = polygon_lp(lines, 0.5, 0, outer=False)
        if inner is None or inner > -1e-6:  # keep clearly feasible problems
            continue
        velocity, infeasible = solve(lines, target, 0.5)
        assert not infeasible[0]
        assert max_violation(lines, velocity)[0] <= 1e-9 and np.linalg.norm(velocity) <= 0.5 + 1e-9
        constraints = [{"type": "ineq", "fun": lambda v, k=k: lines.nx[0, k] * v[0] + lines.ny[0, k] * v[1]
                        - lines.offset[0, k]} for k in range(count)]
        constraints.append({"type": "ineq", "fun": lambda v: 0.25 - v @ v})
        reference = minimize(lambda v: ((v - target[0]) ** 2).sum(), np.zeros(2), constraints=constraints,
                             method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
        if not reference.success:
            continue
        checked += 1
        assert np.linalg.norm(velocity - target) == pytest.approx(np.linalg.norm(reference.x - target), abs=1e-6)
    assert checked > 15


@pytest.mark.slow
def test_fallback_minimises_the_largest_agent_violation_and_keeps_hard_lines() -> None:
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(40):
        hard = int(rng.integers(0, 3))
        agents = int(rng.integers(2, 6))
        offsets = np.concatenate([rng.uniform(-0.3, 0.0, hard), rng.uniform(0.1, 0.4, agents)])
        lines = line_set(rng.standard_normal((hard + agents, 2)), offsets, hard)
        low, high = polygon_lp(lines, 0.5, hard, outer=True), polygon_lp(lines, 0.5, hard, outer=False)
        if low is None or low <= 1e-6:  # keep clearly infeasible problems
            continue
        checked += 1
        velocity, infeasible = solve(lines, rng.uniform(-0.5, 0.5, (1, 2)), 0.5)
        assert infeasible[0]
        assert max_violation(lines, velocity, slice(0, hard))[0] <= 1e-9  # hard lines kept
        assert np.linalg.norm(velocity) <= 0.5 + 1e-9
        assert low - 1e-7 <= max_violation(lines, velocity, slice(hard, None))[0] <= high + 1e-7
    assert checked > 15


def test_segment_program_picks_the_nearest_feasible_speed() -> None:
    rng = np.random.default_rng(3)
    speeds = np.linspace(-0.5, 0.5, 20001)
    for _ in range(40):
        count = int(rng.integers(1, 5))
        lines = line_set(rng.standard_normal((count, 2)), rng.uniform(-0.3, 0.1, count), hard=0)
        heading = rng.standard_normal(2)
        heading /= np.linalg.norm(heading)
        target = rng.uniform(-0.6, 0.6, (1, 2))
        velocity, infeasible = solve_on_segment(lines, target, heading[None], 0.5)
        points = speeds[:, None] * heading
        violation = (lines.offset[0] - points @ np.stack([lines.nx[0], lines.ny[0]])).max(axis=1)
        s = velocity[0] @ heading
        np.testing.assert_allclose(velocity[0], s * heading, atol=1e-12)
        if (violation <= 0).any():
            assert not infeasible[0] and max_violation(lines, velocity)[0] <= 1e-9
            best = np.abs(speeds[violation <= 0] - target[0] @ heading).min()
            assert abs(s - np.clip(target[0] @ heading, -0.5, 0.5)) <= best + 1e-9
        else:
            assert infeasible[0] and max_violation(lines, velocity)[0] <= violation.min() + 1e-9


def test_batched_equals_one_world_at_a_time() -> None:
    rng = np.random.default_rng(4)
    positions, velocities, preferred = random_scenes(rng, 12, 5, 0.3)
    centres = rng.uniform(-0.5, 0.5, (12, 2, 2))
    radii = np.full((12, 2), 0.12)
    config = OrcaConfig.from_world(WORLD)
    together = orca_velocities(positions, velocities, preferred, centres, radii, config, DT)
    for b in range(12):
        alone = orca_velocities(positions[b:b + 1], velocities[b:b + 1], preferred[b:b + 1], centres[b:b + 1],
                                radii[b:b + 1], config, DT)
        np.testing.assert_allclose(alone[0], together[b], atol=1e-12)


def test_repair_hands_the_missing_share_to_the_partner() -> None:
    # Robot 0 sits against the wall x = -1 with robot 1 coming at it: robot 0 cannot take its half.
    config = OrcaConfig.from_world(WORLD)
    limit = 1.0 - config.radius - config.margin / 2
    positions = np.array([[[-limit, 0.0], [-limit + 0.13, 0.0]]])
    velocities = np.array([[[0.0, 0.0], [-0.5, 0.0]]])
    preferred = np.array([[[-0.5, 0.0], [-0.5, 0.0]]])
    lines = orca_lines(positions, velocities, None, None, config, DT)
    plain, infeasible = solve(lines, preferred.reshape(-1, 2), config.max_speed)
    assert infeasible[0] and not infeasible[1]
    repaired, _ = repair_reciprocity(lines, preferred.reshape(-1, 2), config.max_speed, plain, infeasible, 2)
    hard = lines.hard
    slack = lines.nx[:, hard] * repaired[:, 0] + lines.ny[:, hard] * repaired[:, 1] - lines.offset[:, hard]
    assert slack[0] + slack[1] >= -1e-9 > slack[0]  # the pair is covered although robot 0 falls short
    np.testing.assert_allclose(repaired[0], plain[0])


def test_config_from_world_and_validation() -> None:
    config = OrcaConfig.from_world(WORLD, buffer=0.004)
    assert config.radius == pytest.approx(WORLD.robot_radius + WORLD.collision_margin / 2 + 0.004)
    assert 2 * config.radius == pytest.approx(WORLD.contact_distance + 0.008)
    assert config.neighbor_dist == pytest.approx(WORLD.sensing_radius + WORLD.robot_radius)
    assert config.bound == WORLD.bound and config.max_speed == WORLD.max_speed
    for bad in ({"radius": 0.0}, {"max_neighbors": -1}, {"time_horizon": np.inf}, {"margin": -0.1}):
        with pytest.raises(ValueError):
            OrcaConfig(**bad)
    with pytest.raises(ValueError, match="preferred"):
        orca_velocities(np.zeros((1, 2, 2)), np.zeros((1, 2, 2)), np.zeros((1, 3, 2)), None, None, config, DT)


# --- hand-made scenes, integrated without noise ------------------------------------------------


def simulate(positions: np.ndarray, goals: np.ndarray, centres: np.ndarray, radii: np.ndarray, config: OrcaConfig,
             steps: int = 200) -> tuple[np.ndarray, float, float]:
    """Kinematic closed loop (one world): final positions, smallest pair distance and obstacle surface gap."""
    p, v = positions[None].astype(float), np.zeros((1,) + positions.shape)
    rng = np.random.default_rng(0)
    pair_gap, obstacle_gap = np.inf, np.inf
    for _ in range(steps):
        offset = goals[None] - p
        distance = np.linalg.norm(offset, axis=-1, keepdims=True)
        preferred = offset * np.minimum(1 / DT, config.max_speed / np.maximum(distance, 1e-12))
        preferred += 1e-3 * rng.standard_normal(preferred.shape)  # deadlock-breaking perturbation
        v = orca_velocities(p, v, preferred, centres[None], radii[None], config, DT)
        for s in np.linspace(0, 1, 5)[1:]:  # sample inside the step too
            q = p[0] + s * v[0] * DT
            d = np.linalg.norm(q[:, None] - q[None], axis=-1) + np.eye(len(q)) * 9
            pair_gap = min(pair_gap, d.min())
            if len(centres):
                obstacle_gap = min(obstacle_gap, (np.linalg.norm(q[:, None] - centres[None], axis=-1) - radii).min())
        p = p + v * DT
    return p[0], pair_gap, obstacle_gap


def test_head_on_pair_passes_without_contact() -> None:
    config = OrcaConfig.from_world(WORLD)
    starts = np.array([[-0.6, 0.0], [0.6, 0.0]])
    final, pair_gap, _ = simulate(starts, starts[::-1].copy(), np.zeros((0, 2)), np.zeros(0), config, 80)
    assert pair_gap >= 2 * config.radius - 1e-6
    np.testing.assert_allclose(final, starts[::-1], atol=1e-3)


def test_robots_swap_through_a_doorway() -> None:
    config = OrcaConfig.from_world(WORLD)
    wall = np.array([[0.0, y] for y in (0.25, 0.45, 0.65, 0.85, -0.25, -0.45, -0.65, -0.85)])
    radii = np.full(len(wall), 0.12)
    starts = np.array([[-0.5, 0.03], [0.5, -0.03]])
    final, pair_gap, obstacle_gap = simulate(starts, starts[::-1].copy(), wall, radii, config, 200)
    assert pair_gap >= 2 * config.radius - 1e-6
    assert obstacle_gap >= config.radius + config.margin / 2 - 1e-6
    np.testing.assert_allclose(final, starts[::-1], atol=1e-3)


def test_goals_next_to_obstacles_and_walls_are_reached() -> None:
    config = OrcaConfig.from_world(WORLD)
    centres = np.array([[0.3, 0.3], [-0.3, -0.2]])
    radii = np.full(2, 0.12)
    hug = WORLD.robot_radius + 0.12 + WORLD.collision_margin + 0.02  # the scenarios' spacing
    wall_goal = 1.0 - WORLD.robot_radius - WORLD.collision_margin - 0.02
    goals = np.array([[0.3 + hug, 0.3], [-0.3, -0.2 + hug], [wall_goal, -wall_goal]])
    starts = np.array([[-0.7, 0.7], [0.0, -0.8], [-0.7, -0.7]])
    final, pair_gap, obstacle_gap = simulate(starts, goals, centres, radii, config, 200)
    assert obstacle_gap >= config.radius + config.margin / 2 - 1e-6 and pair_gap >= 2 * config.radius - 1e-6
    np.testing.assert_allclose(final, goals, atol=1e-3)


def test_walls_hold_a_robot_that_drives_out() -> None:
    config = OrcaConfig.from_world(WORLD)
    p, v = np.array([[[0.8, 0.0]]]), np.zeros((1, 1, 2))
    for _ in range(60):
        v = orca_velocities(p, v, np.array([[[0.5, 0.1]]]), None, None, config, DT)
        p = p + v * DT
        assert p[0, 0, 0] <= 1.0 - config.radius - config.margin / 2 + 1e-9
    assert p[0, 0, 0] > 1.0 - config.radius - config.margin / 2 - 1e-3  # it gets there
