"""Tests of envs/velocity_obstacle/: hand-computed cases, brute-force properties, the builder.

The brute-force references below are written from the definition
``VO = { v : exists t in (0, tau] with |p - (v - a) t| < r }`` (closest approach over the horizon),
independently of the module's cone-frame formulas.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from envs.velocity_obstacle import (
    ProjectionResult,
    VelocityObstacleConfig,
    VelocityObstacles,
    boundary_escape,
    disk_and_wall_obstacles,
    inside,
    is_safe,
    min_projection,
    penetration,
    project_world,
    sigmoid_projection,
)

TOL = 1e-9


# --------------------------------------------------------------------------------------------------
# Helpers


def single_cone(rel_pos, apex, radius, time_horizon) -> VelocityObstacles:
    """One robot, one disk cone, no walls."""
    return VelocityObstacles(apex=np.array([[apex]], float), rel_pos=np.array([[rel_pos]], float),
                             radius=np.array([[radius]], float), valid=np.ones((1, 1), bool),
                             wall_normal=np.zeros((1, 0, 2)), wall_gap=np.zeros((1, 0)),
                             wall_valid=np.zeros((1, 0), bool), time_horizon=time_horizon)


def repeat_rows(vo: VelocityObstacles, rows: int) -> VelocityObstacles:
    """The single row of ``vo`` repeated ``rows`` times."""
    return vo.select(np.zeros(rows, dtype=int))


def single_wall(normal, gap, time_horizon) -> VelocityObstacles:
    """One robot, one wall, no cones."""
    return VelocityObstacles(apex=np.zeros((1, 0, 2)), rel_pos=np.zeros((1, 0, 2)), radius=np.zeros((1, 0)),
                             valid=np.zeros((1, 0), bool), wall_normal=np.array([[normal]], float),
                             wall_gap=np.array([[gap]], float), wall_valid=np.ones((1, 1), bool),
                             time_horizon=time_horizon)


def random_obstacles(rng: np.random.Generator, rows: int, cones: int = 4, walls: int = 2,
                     time_horizon: float = 0.5) -> VelocityObstacles:
    """Random VOs around a 0.5 m/s speed disc: moving and static cones (some overlapping), walls, masks."""
    apex = rng.normal(0.0, 0.3, (rows, cones, 2)) * (rng.random((rows, cones, 1)) < 0.7)
    rel_pos = rng.uniform(-0.6, 0.6, (rows, cones, 2))
    radius = rng.uniform(0.05, 0.3, (rows, cones))
    angle = rng.uniform(0, 2 * np.pi, (rows, walls))
    normal = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    return VelocityObstacles(apex, rel_pos, radius, rng.random((rows, cones)) < 0.7, normal,
                             rng.uniform(0.0, 0.3, (rows, walls)), rng.random((rows, walls)) < 0.5, time_horizon)


def brute_inside_cone(rel_pos, apex, radius, time_horizon, velocity, shrink: float = 0.0) -> np.ndarray:
    """Strict membership from the definition; arrays broadcast over leading axes.

    ``shrink`` (m) reduces the radius (and, for overlapping pairs, requires approaching faster than
    ``shrink`` m/s) so that points on the boundary test as outside despite rounding.
    """
    w = velocity - apex
    pw = np.sum(rel_pos * w, axis=-1)
    ww = np.sum(w * w, axis=-1)
    pp = np.sum(rel_pos * rel_pos, axis=-1)
    t = np.clip(pw / np.where(ww > 0, ww, 1.0), 0.0, time_horizon)  # closest approach within [0, tau]
    closest_sq = np.sum((rel_pos - w * t[..., None]) ** 2, axis=-1)
    reach = radius - shrink
    return np.where(pp <= radius**2, pw > shrink * np.sqrt(pp), (t > 0) & (closest_sq < reach * np.abs(reach)))


def brute_inside(vo: VelocityObstacles, row: int, velocity: np.ndarray, shrink: float = 0.0) -> np.ndarray:
    """``(K,)`` strict membership of velocities ``(K, 2)`` in any valid VO of ``row``.

    ``shrink`` (m) reduces every radius and wall gap slack so that boundary points test as outside.
    """
    hit = np.zeros(len(velocity), bool)
    for m in np.nonzero(vo.valid[row])[0]:
        hit |= brute_inside_cone(vo.rel_pos[row, m], vo.apex[row, m], vo.radius[row, m], vo.time_horizon, velocity,
                                 shrink)
    for k in np.nonzero(vo.wall_valid[row])[0]:
        hit |= velocity @ vo.wall_normal[row, k] > (vo.wall_gap[row, k] + shrink) / vo.time_horizon
    return hit


def disc_grid(max_speed: float, size: int = 400) -> np.ndarray:
    axis = np.linspace(-max_speed, max_speed, size)
    grid = np.stack(np.meshgrid(axis, axis), axis=-1).reshape(-1, 2)
    return grid[np.sum(grid**2, axis=1) <= max_speed**2]


# --------------------------------------------------------------------------------------------------
# Config and containers


def test_config_defaults_and_validation():
    config = VelocityObstacleConfig()
    assert (config.time_horizon, config.sigmoid_sharpness, config.tolerance) == (0.5, 6.0, 1e-9)
    for name in ("time_horizon", "sigmoid_sharpness", "tolerance"):
        for bad in (0.0, -1.0, math.inf, math.nan):
            with pytest.raises(ValueError, match=name):
                VelocityObstacleConfig(**{name: bad})


def test_velocity_obstacles_validation_and_select():
    vo = random_obstacles(np.random.default_rng(0), 5)
    with pytest.raises(ValueError, match="expected shape"):
        VelocityObstacles(vo.apex, vo.rel_pos, vo.radius[:, :2], vo.valid, vo.wall_normal, vo.wall_gap,
                          vo.wall_valid, 0.5)
    with pytest.raises(ValueError, match="time_horizon"):
        VelocityObstacles(vo.apex, vo.rel_pos, vo.radius, vo.valid, vo.wall_normal, vo.wall_gap, vo.wall_valid, 0.0)
    sub = vo.select(np.array([True, False, True, False, False]))
    assert sub.num_rows == 2 and np.array_equal(sub.rel_pos, vo.rel_pos[[0, 2]])
    assert np.array_equal(vo.select(np.array([4, 1])).wall_gap, vo.wall_gap[[4, 1]])
    with pytest.raises(ValueError, match="velocity"):
        penetration(vo, np.zeros((4, 2)))


# --------------------------------------------------------------------------------------------------
# Hand-computed cases


def test_head_on_neighbour_approaching():
    # neighbour 1 m ahead, closing at 0.5 m/s; contact after 0.8 m of gap, at t = 1.6 s
    vo = single_cone((1.0, 0.0), (-0.5, 0.0), 0.2, time_horizon=2.0)
    depth = penetration(vo, np.zeros((1, 2)))[0, 0]
    assert depth == pytest.approx(0.1)  # w = p / tau is the cut-circle centre: r / tau deep
    assert not is_safe(vo, np.zeros((1, 2)))[0]
    assert is_safe(vo, np.array([[-0.6, 0.0]]))[0]  # backing off faster than it comes
    # within a shorter horizon the same encounter is not a collision
    assert is_safe(single_cone((1.0, 0.0), (-0.5, 0.0), 0.2, time_horizon=1.5), np.zeros((1, 2)))[0]
    # a faster head-on velocity: nearest boundary is a leg at distance |w| sin(alpha) = 0.6 * 0.2
    velocity = np.array([[0.1, 0.0]])
    assert penetration(vo, velocity)[0, 0] == pytest.approx(0.12)
    result = min_projection(vo, velocity, 1.0)
    assert result.projected[0] and result.feasible[0]
    assert np.linalg.norm(result.velocity[0] - velocity[0]) == pytest.approx(0.12)
    cos_alpha = math.sqrt(1 - 0.2**2)
    assert abs(result.velocity[0, 1]) == pytest.approx(0.6 * cos_alpha * 0.2)


def test_crossing_paths():
    # we go +x at 1 m/s, the neighbour starts at (1, -1) going +y at 1 m/s: both at (1, 0) at t = 1
    vo = single_cone((1.0, -1.0), (0.0, 1.0), 0.2, time_horizon=2.0)
    assert penetration(vo, np.array([[1.0, 0.0]]))[0, 0] == pytest.approx(0.2)  # w along p: |w| sin(alpha) = r
    # veering to (1, 0.3): closest approach sqrt(2 - 1.7^2 / 1.49) = 0.2458 m > 0.2 m
    assert is_safe(vo, np.array([[1.0, 0.3]]))[0]
    assert penetration(vo, np.array([[1.0, 0.3]]))[0, 0] < 0


def test_tangent_velocity_on_leg_is_safe():
    vo = single_cone((1.0, 0.0), (0.0, 0.0), 0.6, time_horizon=10.0)  # sin(alpha) = 0.6, cos(alpha) = 0.8
    on_leg = np.array([[0.8, 0.6]])
    assert abs(penetration(vo, on_leg)[0, 0]) < 1e-12
    assert is_safe(vo, on_leg)[0] and not inside(vo, on_leg, TOL)[0, 0]
    result = min_projection(vo, on_leg, 2.0)
    assert not result.projected[0] and np.array_equal(result.velocity, on_leg)
    turned_in = np.array([[math.cos(0.6435 - 1e-3), math.sin(0.6435 - 1e-3)]])
    assert not is_safe(vo, turned_in)[0]


def test_neighbour_behind_moving_away():
    vo = single_cone((-1.0, 0.0), (-0.5, 0.0), 0.2, time_horizon=2.0)
    for velocity in ((0.3, 0.0), (-0.4, 0.0), (0.0, 1.0)):
        assert is_safe(vo, np.array([velocity]))[0]
    # chasing it at 0.7 m/s closes at 0.2 m/s: contact at t = 4 s, beyond tau = 2 s but within 5 s
    assert is_safe(vo, np.array([[-0.7, 0.0]]))[0]
    assert not is_safe(single_cone((-1.0, 0.0), (-0.5, 0.0), 0.2, 5.0), np.array([[-0.7, 0.0]]))[0]


def test_already_touching_half_plane():
    # centres 0.1 m apart, combined radius 0.2 m: approaching is unsafe, tangential or apart is safe
    many = repeat_rows(single_cone((0.1, 0.0), (0.0, 0.0), 0.2, time_horizon=0.5), 4)
    velocity = np.array([[0.1, 0.0], [0.0, 0.3], [-0.1, 0.0], [0.05, -0.4]])
    assert np.allclose(penetration(many, velocity)[:, 0], [0.1, 0.0, -0.1, 0.05])
    assert np.array_equal(is_safe(many, velocity), [False, True, True, False])
    result = min_projection(many, velocity, 1.0)
    assert np.allclose(result.velocity, [[0.0, 0.0], [0.0, 0.3], [-0.1, 0.0], [0.0, -0.4]])
    assert np.array_equal(result.projected, [True, False, False, True])


def test_wall_half_plane():
    vo = single_wall((1.0, 0.0), 0.1, time_horizon=0.5)  # at most 0.2 m/s towards the wall
    assert penetration(vo, np.array([[0.3, 0.1]]))[0, 0] == pytest.approx(0.1)
    assert is_safe(vo, np.array([[0.2, 0.5]]))[0] and is_safe(vo, np.array([[-3.0, 0.0]]))[0]
    result = min_projection(vo, np.array([[0.3, 0.1]]), 1.0)
    assert np.allclose(result.velocity, [[0.2, 0.1]]) and result.projected[0]
    # the speed circle and the wall line meet at (0.2, +-sqrt(0.21)): nearest feasible to (0.5, 0.9)
    result = min_projection(vo, np.array([[0.5, 0.9]]), 0.5)
    assert np.allclose(result.velocity, [[0.2, math.sqrt(0.25 - 0.04)]])


def test_static_obstacle_and_truncation():
    # obstacle surface 0.3 m away: at 0.5 m/s contact at 0.6 s > tau = 0.5 s, at 0.7 m/s at 0.43 s
    vo = single_cone((0.5, 0.0), (0.0, 0.0), 0.2, time_horizon=0.5)
    assert penetration(vo, np.array([[0.5, 0.0]]))[0, 0] == pytest.approx(-0.1)
    assert penetration(vo, np.array([[0.7, 0.0]]))[0, 0] == pytest.approx(0.1)
    result = min_projection(vo, np.array([[0.7, 0.0]]), 1.0)
    assert np.allclose(result.velocity, [[0.6, 0.0]])  # arrive exactly at tau: the cut arc
    # slow approach to a far obstacle: inside the infinite cone, outside the truncated VO
    far = single_cone((2.0, 0.0), (0.0, 0.0), 0.3, time_horizon=0.5)
    assert is_safe(far, np.array([[1.0, 0.0]]))[0] and not is_safe(far, np.array([[3.5, 0.0]]))[0]


def test_speed_limit_and_infeasible_rows():
    vo = single_cone((1.0, 0.0), (0.0, 0.0), 0.2, time_horizon=2.0)
    result = min_projection(vo, np.array([[0.0, 3.0]]), 1.0)  # safe direction, too fast
    assert np.allclose(result.velocity, [[0.0, 1.0]]) and not result.projected[0] and result.feasible[0]
    # a neighbour overlapping us and walls closing every other way: the only safe velocity is 0,
    # with a zero speed limit and an approaching apex nothing is feasible
    trapped = single_cone((0.5, 0.0), (-1.0, 0.0), 0.2, time_horizon=2.0)
    result = min_projection(trapped, np.array([[0.0, 0.0]]), 0.0)
    assert not result.feasible[0] and result.projected[0] and np.array_equal(result.velocity, [[0.0, 0.0]])
    assert min_projection(trapped, np.array([[0.3, 0.0]]), np.array([0.0])).feasible[0] == False  # noqa: E712


def test_coincident_centres_do_not_fail():
    vo = single_cone((0.0, 0.0), (0.0, 0.0), 0.2, time_horizon=0.5)  # axis taken as +x
    assert np.isfinite(penetration(vo, np.array([[0.3, 0.1]]))).all()
    result = min_projection(vo, np.array([[0.3, 0.1]]), 1.0)
    assert result.feasible[0] and is_safe(vo, result.velocity)[0]


# --------------------------------------------------------------------------------------------------
# Membership against the definition


def test_penetration_sign_matches_definition():
    rng = np.random.default_rng(1)
    vo = random_obstacles(rng, 2000)
    velocity = rng.normal(0, 0.5, (2000, 2))
    depth = penetration(vo, velocity)
    clear = np.abs(depth) > 1e-7
    for m in range(vo.num_cones):
        truth = brute_inside_cone(vo.rel_pos[:, m], vo.apex[:, m], vo.radius[:, m], 0.5, velocity)
        use = clear[:, m] & vo.valid[:, m]
        assert np.array_equal(depth[use, m] > 0, truth[use])
    assert np.all(np.isneginf(depth[:, :vo.num_cones][~vo.valid]))
    assert np.all(np.isneginf(depth[:, vo.num_cones:][~vo.wall_valid]))


# --------------------------------------------------------------------------------------------------
# min_projection properties


def test_min_projection_is_feasible_and_keeps_safe_inputs():
    rng = np.random.default_rng(2)
    rows, max_speed = 4000, 0.5
    vo = random_obstacles(rng, rows)
    velocity = rng.normal(0, 0.4, (rows, 2))
    result = min_projection(vo, velocity, max_speed)
    assert isinstance(result, ProjectionResult)
    assert result.projected.any() and (~result.projected).any() and (~result.feasible).any()
    ok = result.feasible
    assert np.all(np.linalg.norm(result.velocity[ok], axis=1) <= max_speed + TOL)
    assert np.all(is_safe(vo.select(ok), result.velocity[ok], TOL))
    assert not np.any(result.velocity[~ok])
    speed = np.linalg.norm(velocity, axis=1)
    clipped = velocity * np.minimum(1, max_speed / speed)[:, None]
    safe_clipped = is_safe(vo, clipped, TOL)
    assert np.array_equal(result.projected, ~safe_clipped)
    unchanged = safe_clipped & (speed <= max_speed)
    assert np.array_equal(result.velocity[unchanged], velocity[unchanged])
    assert np.allclose(result.velocity[safe_clipped], clipped[safe_clipped])


@pytest.mark.slow
@pytest.mark.parametrize("cones, walls, seed", [(4, 2, 3), (6, 4, 13)])
def test_min_projection_is_no_farther_than_brute_force(cones: int, walls: int, seed: int):
    rng = np.random.default_rng(seed)
    rows, max_speed = 150, 0.5
    vo = random_obstacles(rng, rows, cones, walls)
    velocity = rng.normal(0, 0.4, (rows, 2))
    result = min_projection(vo, velocity, max_speed)
    grid = disc_grid(max_speed)
    checked = 0
    for row in np.nonzero(result.projected)[0]:
        ours = np.linalg.norm(result.velocity[row] - velocity[row]) if result.feasible[row] else np.inf
        # dense grid on the disc plus samples concentrated around the input
        radius = min(ours, 2 * max_speed + np.linalg.norm(velocity[row]))
        angle, spread = rng.uniform(0, 2 * np.pi, 20000), radius * np.sqrt(rng.random(20000))
        local = velocity[row] + spread[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        samples = np.concatenate([grid, local[np.sum(local**2, axis=1) <= max_speed**2]])
        safe = samples[~brute_inside(vo, row, samples)]
        best = np.min(np.linalg.norm(safe - velocity[row], axis=1), initial=np.inf)
        if not result.feasible[row]:
            assert np.isinf(best), (row, best)  # no safe sample either
            continue
        assert ours <= best + 1e-9, (row, ours, best)
        assert best - ours < 0.01  # the samples are dense enough to be a meaningful reference
        assert not brute_inside(vo, row, result.velocity[row:row + 1], shrink=1e-7)[0]
        checked += 1
    assert checked >= 40


@pytest.mark.slow
def test_min_projection_segment_variant():
    rng = np.random.default_rng(4)
    rows, max_speed = 3000, 0.5
    vo = random_obstacles(rng, rows)
    heading = rng.uniform(0, 2 * np.pi, rows)
    direction = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    velocity = rng.normal(0, 0.4, (rows, 2))
    result = min_projection(vo, velocity, max_speed, direction=direction)
    ok = result.feasible
    along = np.einsum("ri,ri->r", result.velocity, direction)
    assert np.allclose(result.velocity, along[:, None] * direction)  # on the heading line
    assert np.all(np.abs(along) <= max_speed + TOL)
    assert np.all(is_safe(vo.select(ok), result.velocity[ok], TOL))
    reference = np.clip(np.einsum("ri,ri->r", velocity, direction), -max_speed, max_speed)[:, None] * direction
    assert np.array_equal(result.projected, ~is_safe(vo, reference, TOL))
    assert np.allclose(result.velocity[~result.projected], reference[~result.projected])
    s = np.linspace(-max_speed, max_speed, 20001)
    for row in np.nonzero(result.projected)[0][:400]:
        ours = np.linalg.norm(result.velocity[row] - velocity[row]) if ok[row] else np.inf
        samples = s[:, None] * direction[row]
        safe = samples[~brute_inside(vo, row, samples)]
        best = np.min(np.linalg.norm(safe - velocity[row], axis=1), initial=np.inf)
        assert ours <= best + 1e-9, (row, ours, best)


# --------------------------------------------------------------------------------------------------
# sigmoid_projection


def one_cone_rows(rng: np.random.Generator, rows: int) -> tuple[VelocityObstacles, np.ndarray]:
    """Rows with one static-free disk cone (|p| > r) and a velocity strictly inside it."""
    distance = rng.uniform(0.4, 1.0, rows)
    angle = rng.uniform(0, 2 * np.pi, rows)
    rel_pos = distance[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    radius = rng.uniform(0.1, 0.3, rows)
    apex = rng.normal(0, 0.2, (rows, 2))
    vo = VelocityObstacles(apex[:, None], rel_pos[:, None], radius[:, None], np.ones((rows, 1), bool),
                           np.zeros((rows, 0, 2)), np.zeros((rows, 0)), np.zeros((rows, 0), bool), 0.5)
    # velocity = apex + s u + l u_perp with the lateral offset a fraction of the cross-section half-width
    axis = rel_pos / distance[:, None]
    perp = np.stack([-axis[:, 1], axis[:, 0]], axis=1)
    tan_alpha = radius / np.sqrt(distance**2 - radius**2)
    axial = distance / 0.5 * rng.uniform(1.2, 3.0, rows)
    fraction = rng.uniform(0.2, 0.9, rows) * rng.choice([-1.0, 1.0], rows)
    velocity = apex + axial[:, None] * axis + (fraction * axial * tan_alpha)[:, None] * perp
    assert np.all(penetration(vo, velocity) > 0)
    return vo, velocity


def test_sigmoid_is_finite_continuous_and_flags_rows():
    rng = np.random.default_rng(5)
    vo, velocity = one_cone_rows(rng, 2000)
    result = sigmoid_projection(vo, velocity, 100.0, 6.0)
    assert np.all(np.isfinite(result.velocity)) and result.projected.all()
    step = 1e-7 * rng.normal(size=velocity.shape)
    moved = sigmoid_projection(vo, velocity + step, 100.0, 6.0).velocity
    assert np.max(np.linalg.norm(moved - result.velocity, axis=1) / np.linalg.norm(step, axis=1)) < 100.0
    mixed = random_obstacles(rng, 3000)
    inputs = rng.normal(0, 0.4, (3000, 2))
    out = sigmoid_projection(mixed, inputs, 0.5, 6.0)
    assert np.all(np.isfinite(out.velocity)) and np.all(np.linalg.norm(out.velocity, axis=1) <= 0.5 + TOL)
    assert np.array_equal(out.projected, ~is_safe(mixed, inputs, TOL))
    assert np.array_equal(out.feasible, is_safe(mixed, out.velocity, TOL))
    free = ~out.projected & (np.linalg.norm(inputs, axis=1) <= 0.5)
    assert np.array_equal(out.velocity[free], inputs[free])


def test_sigmoid_sharp_limit_is_the_nearer_leg():
    rng = np.random.default_rng(6)
    vo, velocity = one_cone_rows(rng, 1000)
    out = sigmoid_projection(vo, velocity, 100.0, 1e4).velocity
    axis = vo.rel_pos[:, 0] / np.linalg.norm(vo.rel_pos[:, 0], axis=1, keepdims=True)
    perp = np.stack([-axis[:, 1], axis[:, 0]], axis=1)
    w = velocity - vo.apex[:, 0]
    lateral = np.einsum("ri,ri->r", w, perp)
    assert np.all(penetration(vo, out) < 1e-6)  # on the cone boundary, i.e. out of the VO
    assert np.all(np.sign(np.einsum("ri,ri->r", out - vo.apex[:, 0], perp)) == np.sign(lateral))  # nearer side
    # the leg point at the same axial coordinate is within depth * tan(alpha) of the leg's foot
    distance = np.linalg.norm(vo.rel_pos[:, 0], axis=1)
    tan_alpha = vo.radius[:, 0] / np.sqrt(distance**2 - vo.radius[:, 0] ** 2)
    depth = penetration(vo, velocity)[:, 0]
    leg_foot = velocity + boundary_escape(vo.rel_pos[:, 0], w, vo.radius[:, 0], 0.5)[0]
    far_from_arc = np.linalg.norm(leg_foot - out, axis=1) <= depth * tan_alpha + 1e-6
    assert far_from_arc.mean() > 0.9  # rows whose nearest boundary is the arc differ more
    legs = min_projection(vo, velocity, 100.0).velocity
    assert np.all(np.linalg.norm(out - velocity, axis=1) >= np.linalg.norm(legs - velocity, axis=1) - 1e-9)


def test_sigmoid_half_plane_and_wall_use_min_projection():
    touching = single_cone((0.1, 0.0), (0.0, 0.0), 0.2, 0.5)
    assert np.allclose(sigmoid_projection(touching, np.array([[0.3, 0.2]]), 1.0).velocity, [[0.0, 0.2]])
    wall = single_wall((0.0, 1.0), 0.05, 0.5)
    assert np.allclose(sigmoid_projection(wall, np.array([[0.3, 0.4]]), 1.0).velocity, [[0.3, 0.1]])


# --------------------------------------------------------------------------------------------------
# boundary_escape


def brute_boundary_distance(rel_pos, radius, time_horizon, rel_vel) -> float:
    """Distance from ``rel_vel`` to the VO boundary from the union-of-disks definition (``|p| > r``)."""
    if brute_inside_cone(rel_pos, np.zeros(2), radius, time_horizon, rel_vel):
        # convex set: distance to the boundary = shortest exit along any direction (bisection)
        angle = np.linspace(0, 2 * np.pi, 7200, endpoint=False)
        direction = np.stack([np.cos(angle), np.sin(angle)], axis=1)
        low, high = np.zeros(len(angle)), np.full(len(angle), 100.0)
        for _ in range(60):
            middle = 0.5 * (low + high)
            hit = brute_inside_cone(rel_pos, np.zeros(2), radius, time_horizon, rel_vel + middle[:, None] * direction)
            low, high = np.where(hit, middle, low), np.where(hit, high, middle)
        return float(low.min())
    t = np.concatenate([np.geomspace(1e-4, time_horizon, 200000), [time_horizon]])
    return float(np.min(np.linalg.norm(rel_vel - rel_pos / t[:, None], axis=1) - radius / t))


def test_boundary_escape_lands_on_boundary_with_outward_normal():
    rng = np.random.default_rng(7)
    rows = 3000
    rel_pos = rng.uniform(-1, 1, (rows, 2))
    radius = rng.uniform(0.05, 0.5, rows)
    rel_vel = rng.normal(0, 1.5, (rows, 2))
    u, normal = boundary_escape(rel_pos, rel_vel, radius, 0.5)
    vo = VelocityObstacles(np.zeros((rows, 1, 2)), rel_pos[:, None], radius[:, None], np.ones((rows, 1), bool),
                           np.zeros((rows, 0, 2)), np.zeros((rows, 0)), np.zeros((rows, 0), bool), 0.5)
    depth = penetration(vo, rel_vel)[:, 0]
    assert np.allclose(penetration(vo, rel_vel + u)[:, 0], 0.0, atol=1e-9)
    assert np.allclose(np.linalg.norm(normal, axis=1), 1.0)
    assert np.allclose(np.einsum("ri,ri->r", u, normal), depth)
    assert np.allclose(np.linalg.norm(u, axis=1), np.abs(depth))
    eps = 1e-6
    assert np.all(penetration(vo, rel_vel + u + eps * normal)[:, 0] < 0)  # outward leaves the VO
    disk = np.linalg.norm(rel_pos, axis=1) > radius
    assert np.all(penetration(vo, rel_vel + u - eps * normal)[disk, 0] > 0)
    for row in np.nonzero(disk)[0][:12]:
        expected = brute_boundary_distance(rel_pos[row], radius[row], 0.5, rel_vel[row])
        assert np.linalg.norm(u[row]) == pytest.approx(expected, abs=2e-5)
    axis = rel_pos[~disk] / np.linalg.norm(rel_pos[~disk], axis=1, keepdims=True)
    assert np.allclose(u[~disk], -np.einsum("ri,ri->r", rel_vel[~disk], axis)[:, None] * axis)


def test_boundary_escape_orca_vector_and_overlap_time():
    # outside: u points from the relative velocity to the nearest VO point (the ORCA vector)
    u, normal = boundary_escape(np.array([1.0, 0.0]), np.array([0.0, 0.0]), 0.2, 2.0)
    assert np.allclose(u, [0.4, 0.0]) and np.allclose(normal, [-1.0, 0.0])
    # overlapping: half-plane by default, RVO2's time-step disk with overlap_time
    u, normal = boundary_escape(np.array([0.1, 0.0]), np.array([0.1, 0.2]), 0.2, 0.5)
    assert np.allclose(u, [-0.1, 0.0]) and np.allclose(normal, [-1.0, 0.0])
    u, normal = boundary_escape(np.array([0.1, 0.0]), np.array([0.1, 0.2]), 0.2, 0.5, overlap_time=0.1)
    offset = np.array([0.1, 0.2]) - np.array([1.0, 0.0])  # from the disk centre p / dt, radius r / dt = 2
    assert np.allclose(normal, offset / np.linalg.norm(offset))
    assert np.allclose(u, (2.0 - np.linalg.norm(offset)) * normal)
    with pytest.raises(ValueError, match="overlap_time"):
        boundary_escape(np.array([0.1, 0.0]), np.zeros(2), 0.2, 0.5, overlap_time=0.0)


# --------------------------------------------------------------------------------------------------
# disk_and_wall_obstacles


def test_builder_shapes_order_and_masks():
    rng = np.random.default_rng(8)
    worlds, robots, obstacles = 3, 4, 2
    positions = rng.uniform(-0.9, 0.9, (worlds, robots, 2))
    velocities = rng.normal(0, 0.3, (worlds, robots, 2))
    centres = rng.uniform(-0.9, 0.9, (worlds, obstacles, 2))
    radii = rng.uniform(0.05, 0.2, (worlds, obstacles))
    rr, margin, bound, sensing, inflation = 0.05, 0.01, 1.0, 0.5, 1e-6
    vo = disk_and_wall_obstacles(positions, velocities, centres, radii, rr, margin, bound, sensing, 0.5, inflation)
    rows, cones = worlds * robots, robots - 1 + obstacles
    assert vo.apex.shape == vo.rel_pos.shape == (rows, cones, 2)
    assert vo.radius.shape == vo.valid.shape == (rows, cones)
    assert vo.wall_normal.shape == (rows, 4, 2) and vo.wall_gap.shape == vo.wall_valid.shape == (rows, 4)
    assert vo.time_horizon == 0.5
    for b in range(worlds):
        for n in range(robots):
            row = b * robots + n
            others = [j for j in range(robots) if j != n]
            for slot, j in enumerate(others):
                assert np.allclose(vo.rel_pos[row, slot], positions[b, j] - positions[b, n])
                assert np.allclose(vo.apex[row, slot], velocities[b, j])
                assert vo.radius[row, slot] == pytest.approx(2 * rr + margin + inflation)
                gap = np.linalg.norm(positions[b, j] - positions[b, n]) - rr
                assert vo.valid[row, slot] == (gap <= sensing)
            for k in range(obstacles):
                slot = robots - 1 + k
                assert np.allclose(vo.rel_pos[row, slot], centres[b, k] - positions[b, n])
                assert np.allclose(vo.apex[row, slot], 0.0)
                assert vo.radius[row, slot] == pytest.approx(rr + radii[b, k] + margin + inflation)
                gap = np.linalg.norm(centres[b, k] - positions[b, n]) - radii[b, k]
                assert vo.valid[row, slot] == (gap <= sensing)
            for wall, normal in enumerate([(1, 0), (-1, 0), (0, 1), (0, -1)]):
                toward = positions[b, n] @ np.array(normal, float)
                assert np.allclose(vo.wall_normal[row, wall], normal)
                assert vo.wall_gap[row, wall] == pytest.approx(max(0.0, bound - rr - margin - inflation - toward))
                assert vo.wall_valid[row, wall] == (bound - toward <= sensing)
    assert vo.valid.any() and (~vo.valid).any() and vo.wall_valid.any() and (~vo.wall_valid).any()


def test_builder_single_robot_no_obstacles_and_safety_of_stationary_robots():
    positions = np.array([[[0.0, 0.0]]])
    vo = disk_and_wall_obstacles(positions, np.zeros((1, 1, 2)), np.zeros((1, 0, 2)), np.zeros((1, 0)),
                                 0.05, 0.01, 1.0, 0.2, 0.5)
    assert vo.rel_pos.shape == (1, 0, 2) and not vo.wall_valid.any()
    assert min_projection(vo, np.array([[0.3, 0.0]]), 0.5).velocity.tolist() == [[0.3, 0.0]]
    # robots pressed against walls: moving into them is unsafe, along them is fine
    corner = np.array([[[1.0 - 0.06, 1.0 - 0.06]]])
    vo = disk_and_wall_obstacles(corner, np.zeros((1, 1, 2)), np.zeros((1, 0, 2)), np.zeros((1, 0)),
                                 0.05, 0.01, 1.0, 0.2, 0.5)
    assert np.allclose(vo.wall_gap[0, [0, 2]], 0.0)
    result = min_projection(vo, np.array([[0.3, 0.4]]), 0.5)
    assert np.allclose(result.velocity, 0.0, atol=1e-9) and result.feasible[0]
    result = min_projection(vo, np.array([[-0.3, 0.4]]), 0.5)
    assert np.allclose(result.velocity, [[-0.3, 0.0]])


# --------------------------------------------------------------------------------------------------
# project_world (the env's fused builder + projection)


def random_worlds(rng: np.random.Generator, worlds: int, robots: int, obstacles: int):
    """Crowded worlds (robots may touch or overlap) with headings and commands around a 0.5 m/s limit."""
    positions = rng.uniform(-0.97, 0.97, (worlds, robots, 2))
    positions[::3, 1:] = positions[::3, :1] + rng.normal(0, 0.08, (len(positions[::3]), robots - 1, 2))
    velocities = rng.normal(0, 0.3, (worlds, robots, 2)) * (rng.random((worlds, robots, 1)) < 0.8)
    centres = rng.uniform(-0.9, 0.9, (worlds, obstacles, 2))
    radii = rng.uniform(0.0, 0.2, (worlds, obstacles))
    commanded = rng.normal(0, 0.4, (worlds, robots, 2))
    heading = rng.uniform(0, 2 * np.pi, (worlds, robots))
    direction = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    return positions, velocities, centres, radii, commanded, direction


def onto_lines(velocity: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Velocities ``(R, 2)`` moved onto the lines of unit directions ``(R, 2)``: ``(v . d) d``."""
    return np.einsum("ri,ri->r", velocity, direction)[:, None] * direction


def test_sigmoid_projection_of_a_heading_line_is_safe_wherever_some_speed_on_the_line_is():
    """Line-constrained robots in training: the sigmoid output on the heading line, or the segment's min
    projection where that is unsafe, so the braking fallback is left exactly the rows the min projection
    cannot save (before session 13 it stopped 40% of a unicycle team's robot-steps, against 0.4% under min)."""
    rng = np.random.default_rng(7)
    positions, velocities, centres, radii, commanded, direction = random_worlds(rng, 400, 4, 3)
    config = VelocityObstacleConfig(time_horizon=0.6, sigmoid_sharpness=1000.0, tolerance=1e-9)
    runs = {mode: project_world(positions, velocities, commanded, direction, centres, radii, 0.05, 0.01, 1.0, 0.5,
                                config, 0.5, mode) for mode in ("sigmoid", "min")}
    assert np.array_equal(runs["sigmoid"].feasible, runs["min"].feasible)
    # the case is exercised: the plain sigmoid output, moved onto the line, is unsafe in rows min can save
    vo = disk_and_wall_obstacles(positions, velocities, centres, radii, 0.05, 0.01, 1.0, 0.5, 0.6)
    plain = sigmoid_projection(vo, commanded.reshape(-1, 2), 0.5, 1000.0).velocity
    flat_direction = direction.reshape(-1, 2)
    rescued = ~is_safe(vo, onto_lines(plain, flat_direction)) & runs["min"].feasible.reshape(-1)
    assert rescued.sum() >= 20
    fused = runs["sigmoid"].velocity.reshape(-1, 2)  # still on the heading line
    np.testing.assert_allclose(fused, onto_lines(fused, flat_direction), atol=1e-12)


@pytest.mark.parametrize("robots, obstacles", [(1, 0), (3, 3), (5, 4), (6, 0)])
def test_project_world_matches_builder_then_projection_bit_for_bit(robots: int, obstacles: int):
    rng = np.random.default_rng(20 + robots + 10 * obstacles)
    worlds = 300
    positions, velocities, centres, radii, commanded, direction = random_worlds(rng, worlds, robots, obstacles)
    rr, margin, bound, sensing, max_speed = 0.05, 0.01, 1.0, 0.5, 0.5
    config = VelocityObstacleConfig(time_horizon=0.6, sigmoid_sharpness=4.0, tolerance=1e-9)
    vo = disk_and_wall_obstacles(positions, velocities, centres, radii, rr, margin, bound, sensing, 0.6)
    flat, flat_direction = commanded.reshape(-1, 2), direction.reshape(-1, 2)
    per_robot_speed = rng.uniform(0.0, 0.6, (worlds, robots))
    shape = (worlds, robots)
    for speed in (max_speed, per_robot_speed):
        flat_speed = np.broadcast_to(speed, shape).reshape(-1)
        cases = {
            ("min", False): min_projection(vo, flat, flat_speed, tolerance=config.tolerance),
            ("min", True): min_projection(vo, flat, flat_speed, direction=flat_direction, tolerance=config.tolerance),
            ("sigmoid", False): sigmoid_projection(vo, flat, flat_speed, 4.0, tolerance=config.tolerance),
        }
        # with a heading: the sigmoid output on the heading line where safe, else the segment's min projection
        along = onto_lines(cases["sigmoid", False].velocity, flat_direction)
        on_line = is_safe(vo, along)
        segment = cases["min", True]
        cases["sigmoid", True] = ProjectionResult(np.where(on_line[:, None], along, segment.velocity),
                                                  cases["sigmoid", False].projected | (~on_line & segment.projected),
                                                  on_line | segment.feasible)
        for (mode, use_direction), expected in cases.items():
            fused = project_world(positions, velocities, commanded, direction if use_direction else None, centres,
                                  radii, rr, margin, bound, sensing, config, speed, mode)
            assert fused.velocity.shape == (worlds, robots, 2) and fused.projected.shape == shape
            assert np.array_equal(fused.velocity.reshape(-1, 2), expected.velocity), (mode, use_direction)
            assert np.array_equal(fused.projected.reshape(-1), expected.projected), (mode, use_direction)
            assert np.array_equal(fused.feasible.reshape(-1), expected.feasible), (mode, use_direction)
            if robots > 1:
                assert expected.projected.any()


def test_project_world_rejects_bad_inputs():
    rng = np.random.default_rng(30)
    positions, velocities, centres, radii, commanded, direction = random_worlds(rng, 2, 3, 2)
    config = VelocityObstacleConfig()

    def call(**change):
        args = dict(positions=positions, velocities=velocities, commanded=commanded, direction=direction,
                    obstacle_centres=centres, obstacle_radii=radii, robot_radius=0.05, margin=0.01, bound=1.0,
                    sensing_radius=0.2, config=config, max_speed=0.5, mode="min")
        args.update(change)
        return project_world(**args)

    assert call().velocity.shape == (2, 3, 2)
    for change, message in ((dict(mode="exact"), "mode"), (dict(commanded=commanded[:, :2]), "commanded"),
                            (dict(direction=direction[:1]), "direction"),
                            (dict(velocities=velocities[0]), "velocities"),
                            (dict(obstacle_centres=centres[:, :1]), "obstacle_centres"),
                            (dict(bound=0.0), "bound"), (dict(margin=-1.0), "margin"),
                            (dict(commanded=np.full_like(commanded, np.nan)), "commanded"),
                            (dict(direction=np.zeros_like(direction)), "heading"),
                            (dict(obstacle_radii=-radii), "obstacle"), (dict(max_speed=-1.0), "max_speed"),
                            (dict(max_speed=np.array([0.5, np.inf, 0.5])), "max_speed")):
        with pytest.raises(ValueError, match=message):
            call(**change)
    with pytest.raises(ValueError, match="heading"):  # the sigmoid falls back to the segment's min projection
        call(direction=np.zeros_like(direction), mode="sigmoid")
