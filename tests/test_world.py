"""The batched world: scenarios, dynamics, coverage, reward, determinism and bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from envs.config import SAFETY_MODES, WorldConfig
from envs.dynamics import DYNAMICS
from envs.scenario import Scenario, sample_scenarios
from envs.world import World


def make_world(num_envs: int = 4, seed: int = 0, **kwargs) -> World:
    world = World(WorldConfig(**kwargs), num_envs=num_envs, seed=seed)
    world.reset()
    return world


def random_actions(world: World, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, (world.num_envs, world.config.robots, world.action_dim))


def one_scenario(starts, goals, obstacles=()) -> Scenario:
    return Scenario.from_dict({"starts": starts, "goals": goals, "obstacles": list(obstacles)})


# --- scenarios -----------------------------------------------------------------------------------
@pytest.mark.parametrize("robots,obstacles", [(3, 2), (5, 4), (10, 4)])
def test_sampled_scenarios_keep_clearances(robots: int, obstacles: int) -> None:
    config = WorldConfig(robots=robots, obstacles=obstacles)
    scenarios = sample_scenarios(config, np.random.default_rng(1), 300)
    scenarios.validate(config)  # raises on any overlap
    inflated = config.robot_radius + config.collision_margin
    # obstacle gaps leave room for a robot: the free space is connected (module docstring)
    c = scenarios.obstacle_centres
    d = np.linalg.norm(c[:, :, None] - c[:, None], axis=-1) + np.eye(obstacles) * 10
    assert (d >= 2 * config.obstacle_radius + 2 * inflated).all()
    assert (np.abs(c).max(axis=-1) <= config.bound - config.obstacle_radius - 2 * inflated).all()
    s, g = scenarios.starts, scenarios.goals[..., :2]
    assert (np.linalg.norm(s[:, :, None] - g[:, None], axis=-1) >= config.contact_distance).all()


@pytest.mark.slow
def test_sampled_goals_are_reachable_on_a_fine_grid() -> None:
    from scipy import ndimage

    config = WorldConfig(robots=5, obstacles=4)
    scenarios = sample_scenarios(config, np.random.default_rng(7), 50)
    axis = np.linspace(-1, 1, 401)
    xx, yy = np.meshgrid(axis, axis, indexing="ij")
    limit = config.bound - config.robot_radius - config.collision_margin
    for i in range(len(scenarios)):
        free = (np.abs(xx) <= limit) & (np.abs(yy) <= limit)
        for centre, radius in zip(scenarios.obstacle_centres[i], scenarios.obstacle_radii[i]):
            free &= np.hypot(xx - centre[0], yy - centre[1]) >= radius + config.robot_radius + config.collision_margin
        labels, _ = ndimage.label(free)
        cells = lambda p: labels[np.abs(axis - p[0]).argmin(), np.abs(axis - p[1]).argmin()]
        components = {cells(p) for p in np.concatenate([scenarios.starts[i], scenarios.goals[i, :, :2]])}
        assert len(components) == 1 and 0 not in components


def test_impossible_requests_raise_naming_the_parameter() -> None:
    with pytest.raises(ValueError, match="robots"):
        sample_scenarios(WorldConfig(robots=200, obstacles=0), np.random.default_rng(0), 1)
    with pytest.raises(ValueError, match="obstacles"):
        sample_scenarios(WorldConfig(robots=2, obstacles=30), np.random.default_rng(0), 1)


def test_explicit_scenario_validation() -> None:
    config = WorldConfig(robots=2, obstacles=1)
    good = one_scenario([[-0.5, 0], [0.5, 0]], [[0, 0.5, 0], [0, -0.5, 1]], [[0.0, 0.0]])
    good.validate(config)
    bad_cases = {
        "overlap": one_scenario([[-0.5, 0], [-0.46, 0]], [[0, 0.5, 0], [0, -0.5, 1]], [[0.0, 0.0]]),
        "wall": one_scenario([[-0.99, 0], [0.5, 0]], [[0, 0.5, 0], [0, -0.5, 1]], [[0.0, 0.0]]),
        "obstacle": one_scenario([[-0.5, 0], [0.5, 0]], [[0.1, 0.0, 0], [0, -0.5, 1]], [[0.0, 0.0]]),
        "robots": one_scenario([[-0.5, 0]], [[0, 0.5, 0]], [[0.0, 0.0]]),
    }
    for expected, scenario in bad_cases.items():
        with pytest.raises(ValueError, match=expected):
            scenario.validate(config)
    with pytest.raises(ValueError, match="NaN"):
        one_scenario([[math.nan, 0], [0.5, 0]], [[0, 0.5, 0], [0, -0.5, 1]])
    with pytest.raises(ValueError, match="goals"):
        one_scenario([[-0.5, 0], [0.5, 0]], [[0, 0.5], [0, -0.5]])
    with pytest.raises(ValueError, match="unknown key"):
        Scenario.from_dict({"starts": [[0, 0]], "goals": [[0, 0, 0]], "robots": 1})


def ring_around(centre, obstacles: int = 8, radius: float = 0.25) -> list[list[float]]:
    angles = np.arange(obstacles) * 2 * np.pi / obstacles
    return [[centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a), 0.12] for a in angles]


def test_explicit_scenarios_must_be_reachable(tmp_path) -> None:
    enclosed = one_scenario([[-0.5, -0.5], [-0.5, 0.5]], [[0.5, 0.5, 0.0], [0.0, -0.6, 0.0]], ring_around([0.5, 0.5]))
    with pytest.raises(ValueError, match=r"goals\[0\] at \[0.5, 0.5\] is walled in by obstacles"):
        enclosed.validate(WorldConfig(robots=2, obstacles=8))
    # a start in a corner cut off by a chain of obstacles from the left wall to the top wall
    corner = one_scenario([[-0.85, 0.85]], [[0.5, -0.5, 0.0]], [[-0.9, 0.55, 0.15], [-0.55, 0.9, 0.15], [-0.65, 0.65, 0.12]])
    with pytest.raises(ValueError, match=r"starts\[0\] at \[-0.85, 0.85\] is walled in"):
        corner.validate(WorldConfig(robots=1, obstacles=3))
    path = tmp_path / "walled.json"
    path.write_text(json.dumps(enclosed.to_dict()))
    world = World(WorldConfig(robots=2, obstacles=8), num_envs=1, seed=0)
    with pytest.raises(ValueError, match="walled in"):
        world.reset(scenarios=Scenario.load(path))
    # open scenes that break the sampler's clearance rule stay valid: an obstacle against the wall, a wall
    # of obstacles with a 3 cm door (for the robot centre), a start and goal together inside a ring
    reach = 0.12 + 0.05 + 0.01
    one_scenario([[-0.5, -0.5]], [[0.5, 0.5, 0.0]], [[0.95, 0.0, 0.12]]).validate(WorldConfig(robots=1, obstacles=1))
    def wall_with_door(door: float) -> list[list[float]]:  # a line of obstacles at x = 0, wall to wall
        first = reach + door / 2  # the door (the centre's room) is around y = 0
        return [[0.0, sign * (first + 0.3 * i), 0.12] for sign in (1, -1) for i in range(3)]

    config = WorldConfig(robots=1, obstacles=6)
    one_scenario([[-0.5, 0.0]], [[0.5, 0.0, 0.0]], wall_with_door(0.03)).validate(config)
    with pytest.raises(ValueError, match="walled in"):  # the same wall, its door closed by 2 mm
        one_scenario([[-0.5, 0.0]], [[0.5, 0.0, 0.0]], wall_with_door(-0.002)).validate(config)
    one_scenario([[0.45, 0.5]], [[0.55, 0.5, 0.0]], ring_around([0.5, 0.5])).validate(WorldConfig(robots=1, obstacles=8))


def test_scenario_file_round_trip(tmp_path) -> None:
    scenario = sample_scenarios(WorldConfig(), np.random.default_rng(3), 1)
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(scenario.to_dict()))
    loaded = Scenario.load(path)
    for a, b in zip(scenario.arrays(), loaded.arrays()):
        np.testing.assert_allclose(a, b)
    yaml_path = tmp_path / "scene.yaml"
    yaml_path.write_text("starts: [[-0.5, 0], [0.5, 0]]\ngoals: [[0, 0.5, 0], [0, -0.5, 1]]\n")
    assert Scenario.load(yaml_path).starts.shape == (1, 2, 2)
    with pytest.raises(ValueError, match="expected .json"):
        Scenario.load(tmp_path / "scene.txt")


# --- dynamics --------------------------------------------------------------------------------
def test_holonomic_follows_the_papers_velocity_law() -> None:
    world = make_world(num_envs=1, safety="none", force_noise_std=0.0, robots=1, obstacles=0)
    start = world.positions.copy()
    action = np.array([[[0.4, -0.2, 0.0]]])
    world.step(action)
    c = world.config
    expected_velocity = action[0, 0, :2] * c.max_force / c.mass * c.dt
    np.testing.assert_allclose(world.velocities[0, 0], expected_velocity)
    np.testing.assert_allclose(world.positions[0, 0], start[0, 0] + expected_velocity * c.dt)


def test_heading_is_integrated_twice_from_torque() -> None:
    world = make_world(num_envs=1, safety="none", force_noise_std=0.0, robots=1, obstacles=0)
    c = world.config
    theta0 = world.headings[0, 0]
    world.step(np.array([[[0.0, 0.0, 1.0]]]))
    omega1 = c.max_torque / c.inertia * c.dt
    world.step(np.array([[[0.0, 0.0, 1.0]]]))
    omega2 = min(2 * omega1, c.max_angular_speed)
    expected = theta0 + omega1 * c.dt + omega2 * c.dt
    assert math.isclose(math.remainder(world.headings[0, 0] - expected, 2 * math.pi), 0.0, abs_tol=1e-12)
    assert math.isclose(world.angular_velocities[0, 0], omega2)


def test_unicycle_never_moves_sideways() -> None:
    world = make_world(num_envs=8, dynamics="unicycle", safety="none", obstacles=0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        before = world.positions.copy()
        world.step(random_actions(world, rng))
        moved = world.positions - before
        heading = np.stack([np.cos(world.headings), np.sin(world.headings)], axis=-1)
        lateral = moved[..., 0] * heading[..., 1] - moved[..., 1] * heading[..., 0]
        inside = (np.abs(world.positions) < world.config.bound - world.config.robot_radius - 1e-9).all(axis=-1)
        np.testing.assert_allclose(lateral[inside], 0.0, atol=1e-12)


def test_speed_limit_and_action_clipping() -> None:
    world = make_world(num_envs=16, safety="none", obstacles=0)
    world.step(np.full((16, 3, 3), 50.0))  # clipped to 1, then the norm to max_speed
    speeds = np.linalg.norm(world.velocities, axis=-1)
    assert (speeds <= world.config.max_speed + 1e-12).all()
    assert np.isclose(speeds.max(), world.config.max_speed)


def test_dynamics_registry_lists_the_models() -> None:
    assert {"holonomic", "unicycle", "double_integrator"} <= set(DYNAMICS)
    with pytest.raises(ValueError, match="valid"):
        WorldConfig(dynamics="hovercraft")
    with pytest.raises(ValueError, match="valid"):
        WorldConfig(safety="maybe")


# --- coverage and reward ---------------------------------------------------------------------
def place(world: World, positions, headings) -> None:
    world.positions[0] = np.asarray(positions, dtype=float)
    world.headings[0] = np.asarray(headings, dtype=float)
    world.refresh()


def test_coverage_needs_position_and_heading() -> None:
    world = World(WorldConfig(robots=2, obstacles=0), num_envs=1, seed=0)
    world.reset(scenarios=one_scenario([[-0.5, 0], [0.5, 0]], [[0.3, 0.3, 0.0], [-0.3, -0.3, 1.0]], []))
    place(world, [[-0.3, -0.3], [0.3, 0.3]], [1.0, 0.0])
    assert world.success()[0]
    assert world.coverage()[0].tolist() == [[False, True], [True, False]]
    place(world, [[-0.3, -0.3], [0.3, 0.3]], [1.0, 0.5])  # heading off by 0.5 rad: 1 - cos 0.5 > 0.05
    assert not world.success()[0]
    place(world, [[-0.3, -0.3], [0.3, 0.36]], [1.0, 0.0])  # 6 cm off
    assert not world.success()[0]


def test_reward_terms_on_a_hand_made_state() -> None:
    world = World(WorldConfig(robots=2, obstacles=0), num_envs=1, seed=0)
    world.reset(scenarios=one_scenario([[-0.5, 0], [0.5, 0]], [[0.0, 0.5, 0.0], [0.0, -0.5, 0.0]], []))
    place(world, [[0.0, 0.4], [0.0, 0.5]], [0.0, math.pi / 2])  # both robots nearest goal 0
    w = world.config.reward
    reward = world.rewards(np.array([[True, False]]), np.zeros(1, dtype=int), np.zeros(1, dtype=bool))
    # goal 0: nearest robot 1 at 0 m (heading error 1 - cos(pi/2) = 1); goal 1: nearest robot 0 at 0.9 m (error 0)
    expected = -w.distance_weight * 0.9 - w.heading_weight * 1.0 - w.projection_weight * 1
    assert math.isclose(reward[0], expected, rel_tol=1e-12)


def test_success_terminates_and_length_truncates() -> None:
    world = World(WorldConfig(robots=1, obstacles=0, episode_length=5, force_noise_std=0.0, safety="none"), num_envs=2, seed=0)
    world.reset(scenarios=Scenario.concatenate([one_scenario([[0.0, 0.0]], [[0.0, 0.0, 0.0]]),
                                                one_scenario([[0.5, 0.5]], [[-0.5, -0.5, 0.0]])]))
    result = world.step(np.zeros((2, 1, 3)))
    assert result.terminated.tolist() == [True, False] and result.success[0]
    for _ in range(4):
        result = world.step(np.zeros((2, 1, 3)))
    assert result.truncated.tolist() == [False, True]


# --- determinism and collisions without safety ---------------------------------------------------
@pytest.mark.parametrize("dynamics", sorted(DYNAMICS))
@pytest.mark.parametrize("safety", SAFETY_MODES)
def test_same_seed_same_trajectory_bit_for_bit(dynamics: str, safety: str) -> None:
    runs = []
    for _ in range(2):
        world = make_world(num_envs=3, seed=11, dynamics=dynamics, safety=safety)
        rng = np.random.default_rng(5)
        trace = [world.step(random_actions(world, rng)).observations for _ in range(40)]
        runs.append(np.stack(trace))
    assert np.array_equal(runs[0], runs[1])
    other = make_world(num_envs=3, seed=12, dynamics=dynamics, safety=safety)
    assert not np.array_equal(other.observations(), runs[0][0])


def test_an_episode_does_not_depend_on_its_batch() -> None:
    config = WorldConfig()
    scenarios = sample_scenarios(config, np.random.default_rng(0), 4)
    keys = np.arange(4, dtype=np.uint64) + 99
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (30, 4, 3, 3))
    big = World(config, num_envs=4)
    big.reset(scenarios=scenarios, noise_keys=keys)
    small = World(config, num_envs=1)
    small.reset(scenarios=scenarios[2], noise_keys=keys[2:3])
    for t in range(30):
        a = big.step(actions[t]).observations[2]
        b = small.step(actions[t, 2:3]).observations[0]
        assert np.array_equal(a, b)


def test_without_safety_random_actions_collide_and_are_counted() -> None:
    world = make_world(num_envs=64, seed=3, robots=5, obstacles=4, safety="none")
    rng = np.random.default_rng(0)
    total = sum(world.step(random_actions(world, rng)).collisions.sum() for _ in range(100))
    assert total > 0


def test_step_counts_projections_and_brakes_per_environment() -> None:
    from tests.test_safety import adversarial_actions

    totals = {}
    for safety in ("min", "vo", "none"):
        world = make_world(num_envs=32, seed=3, robots=5, obstacles=4, safety=safety)
        rng = np.random.default_rng(0)
        brakes = projections = 0
        for _ in range(60):
            result = world.step(adversarial_actions(world, rng))
            assert result.brakes.shape == result.projections.shape == (32,)
            assert result.brakes.dtype.kind == result.projections.dtype.kind == "i"
            np.testing.assert_array_equal(result.brakes, result.braked.sum(axis=1))
            np.testing.assert_array_equal(result.projections, result.projected.sum(axis=1))
            brakes, projections = brakes + result.brakes.sum(), projections + result.projections.sum()
        totals[safety] = brakes, projections
    assert totals["min"][0] > 0 and totals["min"][1] > 0
    assert totals["vo"][0] == 0 and totals["vo"][1] > 0 and totals["none"] == (0, 0)


def test_collision_events_count_new_contacts_only() -> None:
    world = World(WorldConfig(robots=2, obstacles=0, safety="none", force_noise_std=0.0), num_envs=1, seed=0)
    world.reset(scenarios=one_scenario([[-0.2, 0], [0.2, 0]], [[0, 0.5, 0], [0, -0.5, 0]]))
    toward = np.array([[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]])
    counts = [int(world.step(toward).collisions[0]) for _ in range(6)]
    assert sum(counts) == 1  # they meet once and then stay in contact


# --- bad input -------------------------------------------------------------------------------
def test_bad_actions_raise_clear_errors() -> None:
    world = make_world(num_envs=2)
    with pytest.raises(ValueError, match="shape"):
        world.step(np.zeros((2, 3, 2)))
    with pytest.raises(ValueError, match="NaN"):
        world.step(np.full((2, 3, 3), np.nan))
    with pytest.raises(ValueError, match="NaN or inf"):
        world.step(np.full((2, 3, 3), np.inf))
    with pytest.raises(TypeError, match="dtype"):
        world.step(np.full((2, 3, 3), "a"))
    with pytest.raises(RuntimeError, match="reset"):
        World(WorldConfig()).step(np.zeros((1, 3, 3)))


def test_bad_config_values_raise_naming_the_field() -> None:
    for field, value in [("robots", 0), ("dt", -1.0), ("sensing_radius", math.nan), ("obstacles", -1)]:
        with pytest.raises(ValueError, match=field):
            WorldConfig(**{field: value})
    with pytest.raises(TypeError, match="unknown world parameter"):
        WorldConfig().replace(speed=3)


def test_nested_configs_given_as_dicts_are_converted_or_rejected_at_construction() -> None:
    from envs.velocity_obstacle import VelocityObstacleConfig

    config = WorldConfig(velocity_obstacle={"time_horizon": 1.0}, reward={"sparse": True})
    assert config.velocity_obstacle == VelocityObstacleConfig(time_horizon=1.0) and config.reward.sparse
    world = World(config, num_envs=2, seed=0)
    world.reset()
    world.step(np.zeros((2, 3, 3)))  # the dict used to fail only here
    with pytest.raises(ValueError, match=r"velocity_obstacle: unknown key\(s\) \['horizon'\]"):
        WorldConfig(velocity_obstacle={"horizon": 1.0})
    with pytest.raises(ValueError, match="velocity_obstacle: expected a VelocityObstacleConfig"):
        WorldConfig(velocity_obstacle=0.5)
    with pytest.raises(ValueError, match="reward: unknown key"):
        WorldConfig(reward={"bonus": 1.0})


def test_booleans_are_not_counts() -> None:
    for field in ("robots", "obstacles", "episode_length"):
        with pytest.raises(ValueError, match=f"{field}: must be an int"):
            WorldConfig(**{field: True})
    with pytest.raises(ValueError, match="max_speed"):
        WorldConfig(max_speed=True)
    with pytest.raises(ValueError, match="num_envs"):
        World(WorldConfig(), num_envs=True)


def test_wrong_noise_keys_raise_naming_the_parameter() -> None:
    world = World(WorldConfig(), num_envs=3, seed=0)
    with pytest.raises(ValueError, match=r"noise_keys: expected 3 integer keys"):
        world.reset(noise_keys=np.arange(2, dtype=np.uint64))
    with pytest.raises(ValueError, match=r"noise_keys: expected 1 integer keys"):
        world.reset(env_ids=[1], noise_keys=np.arange(3, dtype=np.uint64))
    with pytest.raises(ValueError, match="noise_keys"):
        world.reset(noise_keys=np.array([0.5, 1.5, 2.5]))
    world.reset(noise_keys=np.arange(3, dtype=np.uint64))
    np.testing.assert_array_equal(world.noise_keys, np.arange(3))


def test_ragged_action_lists_raise_naming_the_parameter() -> None:
    from envs import CentralizedNavEnv, parallel_env

    world = make_world(num_envs=1)
    with pytest.raises(ValueError, match=r"actions: ragged .* shape \(1, 3, 3\)"):
        world.step([[[0, 0, 0], [0, 0], [0, 0, 0]]])
    env = CentralizedNavEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions: ragged .* shape \(9,\)"):
        env.step([0, 0, 0, [0, 0], 0, 0, 0, 0, 0])
    parallel = parallel_env()
    parallel.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions\['robot_0'\]: ragged"):
        parallel.step({"robot_0": [0, [0, 1], 0], "robot_1": [0, 0, 0], "robot_2": [0, 0, 0]})


def test_observation_layout_on_a_hand_made_state() -> None:
    world = World(WorldConfig(robots=3, obstacles=2), num_envs=1, seed=0)
    world.reset(scenarios=one_scenario([[-0.5, 0], [-0.3, 0.0], [-0.5, 0.15]], [[0.5, 0.5, 0.0], [0.5, -0.5, 0.0], [0.0, 0.6, 0.0]],
                                       [[-0.5, -0.3], [0.6, 0.0]]))
    world.velocities[0] = [[0.1, 0.0], [0.0, 0.2], [0.0, 0.0]]
    world.refresh()
    obs = world.observations()[0, 0]
    assert world.obs_dim == 7 + 4 * 3 + 5 * 2 + 4 * 2 == obs.size
    np.testing.assert_allclose(obs[:7], [-0.5, 0, 1, 0, 0.1, 0, 0], atol=1e-7)
    np.testing.assert_allclose(obs[7:11], [1.0, 0.5, 1.0, 0.0], atol=1e-7)  # goal 0 relative
    # robots: robot 2 (surface 0.10 m) before robot 1 (0.15 m), both sensed
    np.testing.assert_allclose(obs[19:24], [0.0, 0.15, -0.1, 0.0, 1.0], atol=1e-7)
    np.testing.assert_allclose(obs[24:29], [0.2, 0.0, -0.1, 0.2, 1.0], atol=1e-7)
    # obstacles: the near one (surface 0.18 m) sensed, the far one's slot is zeros
    np.testing.assert_allclose(obs[29:33], [0.0, -0.3, 0.12, 1.0], atol=1e-7)
    np.testing.assert_allclose(obs[33:37], 0.0)
