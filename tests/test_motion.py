"""``evaluate.motion``: the per-episode motion statistics on hand-made traces, and on real RVO episodes the
invariants they must keep (the travel ends before the episode, no robot drives less than its straight line)."""

from __future__ import annotations

import numpy as np
import pytest

from envs.config import WorldConfig
from evaluate.motion import APPROACH, MotionTrace, main, method_motion, motion_report, motion_statistics
from toolkit.evaluation import evaluation_scenarios

DT = 0.1


def _trace(distance: list[list[float]], forward: list[list[float]], turn: list[list[float]]) -> MotionTrace:
    """One robot and one goal per episode; the lists are ``[step][episode]``."""
    forward_speed = np.array(forward)[..., None]  # (T, E, 1)
    return MotionTrace(speed=np.abs(forward_speed), forward_speed=forward_speed, angular_velocity=np.array(turn)[..., None],
                       goal_distances=np.array(distance)[..., None, None])


def test_statistics_count_only_each_episodes_own_steps_and_the_steps_away_from_the_goals():
    trace = _trace(distance=[[0.5, 0.5], [0.35, 0.2], [0.25, 0.05], [0.05, 0.05]],
                   forward=[[-0.5, 0.4], [0.1, -0.4], [-0.03, 0.4], [-1.0, 0.4]],
                   turn=[[1.0, 5.0], [2.0, 7.0], [3.0, 9.0], [100.0, 100.0]])
    stats = motion_statistics(trace, steps=np.array([4, 2]), dt=DT)
    # episode 0: within 0.3 m from step 3 on; away (> 0.1 m) on steps 1-3, two of them backwards
    assert stats["approach_time_s"][0] == pytest.approx(3 * DT)
    assert stats["turn_rate_away_radps"][0] == pytest.approx(2.0)
    assert stats["reverse_share_away"][0] == pytest.approx(2 / 3)
    assert stats["speed_mps"][0] == pytest.approx((0.5 + 0.1 + 0.03 + 1.0) / 4)
    # episode 1 ended at step 2: the robot was within 0.3 m at step 2, and steps 3-4 do not count
    assert stats["approach_time_s"][1] == pytest.approx(2 * DT)
    assert stats["turn_rate_away_radps"][1] == pytest.approx(6.0)
    assert stats["reverse_share_away"][1] == pytest.approx(0.5)


def test_an_episode_that_never_approaches_or_never_leaves_the_goals_gives_nan_not_zero():
    trace = _trace(distance=[[0.9, 0.02], [0.8, 0.03]], forward=[[0.3, 0.0], [0.3, 0.0]],
                   turn=[[0.0, 0.0], [0.0, 0.0]])
    stats = motion_statistics(trace, steps=np.array([2, 2]), dt=DT)
    assert np.isnan(stats["approach_time_s"][0]) and stats["approach_time_s"][1] == pytest.approx(DT)
    assert np.isnan(stats["turn_rate_away_radps"][1]) and np.isnan(stats["reverse_share_away"][1])


def test_the_worst_served_goal_decides_the_approach():
    # robot 0 sits on goal 0 throughout; robot 1 reaches 0.3 m of goal 1 only at step 3
    distances = np.array([[[[0.0, 1.0], [1.0, d]]] for d in (0.9, 0.5, APPROACH)])  # (T=3, E=1, N=2, M=2)
    zeros = np.zeros((3, 1, 2))
    trace = MotionTrace(speed=zeros, forward_speed=zeros, angular_velocity=zeros, goal_distances=distances)
    assert motion_statistics(trace, np.array([3]), DT)["approach_time_s"][0] == pytest.approx(3 * DT)


def test_a_robot_that_spins_one_way_and_pulses_is_told_from_one_that_steers():
    """Two robots away from their goals for 6 steps: robot 0 spins left and pulses forward and back, robot 1
    turns left then right and drives forward; crawling (|forward| <= REVERSE) breaks a pair."""
    omega = np.array([[2.5, 1.0], [2.8, 0.2], [2.6, -1.2], [2.9, -0.9], [-0.5, -1.1], [2.7, 0.5]])  # (T, N)
    forward = np.array([[0.3, 0.3], [-0.2, 0.3], [0.25, 0.01], [-0.3, 0.3], [0.01, 0.3], [0.2, 0.3]])
    distances = np.full((6, 1, 2, 2), 0.8)
    trace = MotionTrace(speed=np.abs(forward)[:, None], forward_speed=forward[:, None],
                        angular_velocity=omega[:, None], goal_distances=distances)
    stats = motion_statistics(trace, np.array([6]), DT)
    # net rotation: robot 0 13.0 rad/s x 0.1 s = 1.3 rad, robot 1 |-1.5| x 0.1 = 0.15 rad
    assert stats["net_turns_away"][0] == pytest.approx((1.3 + 0.15) / 2 / (2 * np.pi))
    # pairs both moving: robot 0 steps 1-2, 2-3, 3-4, all flips (4-5 and 5-6 are cut by step 5's crawl);
    # robot 1 steps 1-2, 4-5, 5-6, none flips: 3 of 6
    assert stats["forward_flip_share_away"][0] == pytest.approx(3 / 6)
    # turned the other way the winding is the same; steps near a goal do not count, and a team never away has none
    mirrored = MotionTrace(trace.speed, trace.forward_speed, -trace.angular_velocity, trace.goal_distances)
    assert motion_statistics(mirrored, np.array([6]), DT)["net_turns_away"][0] == pytest.approx(
        (1.3 + 0.15) / 2 / (2 * np.pi))
    near = distances.copy()
    near[:3, :, 0, 0] = 0.05  # robot 0 at its goal for steps 1-3: only 2.9 - 0.5 + 2.7 = 5.1 rad/s count
    stats = motion_statistics(MotionTrace(trace.speed, trace.forward_speed, trace.angular_velocity, near),
                              np.array([6]), DT)
    assert stats["net_turns_away"][0] == pytest.approx((0.51 + 0.15) / 2 / (2 * np.pi))
    home = MotionTrace(trace.speed, trace.forward_speed, trace.angular_velocity, np.full_like(distances, 0.05))
    stats = motion_statistics(home, np.array([6]), DT)
    assert np.isnan(stats["net_turns_away"][0]) and np.isnan(stats["forward_flip_share_away"][0])


def test_steps_of_the_wrong_shape_are_refused():
    trace = _trace(distance=[[0.5]], forward=[[0.1]], turn=[[0.0]])
    with pytest.raises(ValueError, match="steps: expected shape"):
        motion_statistics(trace, steps=np.array([1, 1]), dt=DT)


def test_rvo_episodes_keep_the_invariants_and_the_same_seed_gives_the_same_numbers():
    config = WorldConfig(robots=3, obstacles=2)
    result, stats = method_motion("rvo", config, episodes=6, seed=10_000)
    assert result.success.sum() >= 4
    solved = result.success
    # the travel (every goal within 0.3 m) ends no later than the episode (every goal covered)
    assert np.all(stats["approach_time_s"][solved] <= stats["time_to_goal_s"][solved] + 1e-9)
    # no robot reaches its goal on a path shorter than the straight line (less the coverage radius)
    scenarios = evaluation_scenarios(config, result.seeds)
    for e in np.flatnonzero(solved):
        straight = np.linalg.norm(scenarios.starts[e] - scenarios.goals[e][result.assignment[e], :2], axis=-1)
        assert stats["path_per_robot_m"][e] * config.robots >= (straight - config.coverage_threshold).sum()
    assert np.all(stats["speed_mps"] <= config.max_speed + 1e-9)
    again = method_motion("rvo", config, episodes=6, seed=10_000)[1]
    for name, values in stats.items():
        np.testing.assert_array_equal(values, again[name], err_msg=name)


def test_the_report_pairs_the_methods_on_the_episodes_both_solved():
    config = WorldConfig(robots=3, obstacles=2)
    report = motion_report(["rvo", "gap"], config, episodes=4, progress=False)
    rvo, rvo_stats = method_motion("rvo", config, 4)
    both = rvo.success & method_motion("gap", config, 4)[0].success
    assert report["paired_episodes"] == int(both.sum())
    rvo_alone = rvo_stats["time_to_goal_s"][both].mean()
    assert report["methods"]["rvo"]["paired"]["time_to_goal_s"] == pytest.approx(rvo_alone)


def test_cli_refuses_a_checkpoint_without_exactly_one_learned_method(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["--methods", "rvo,gap", "--checkpoint", str(tmp_path), "--episodes", "2", "--no-progress"])
    assert "--checkpoint: needs exactly one learned method" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--methods", "no-such-method", "--episodes", "2", "--no-progress"])
    assert "no-such-method" in capsys.readouterr().err


def test_cli_names_a_world_that_cannot_be_built(capsys):
    with pytest.raises(SystemExit):
        main(["--methods", "rvo", "--robots", "40", "--obstacles", "12", "--episodes", "2", "--no-progress"])
    assert "do not fit" in capsys.readouterr().err


def test_safety_and_world_options_reach_the_episodes():
    config = WorldConfig(robots=3, obstacles=2)
    guarded, _ = method_motion("rvo", config, episodes=4, safety="min")
    bare, _ = method_motion("rvo", config, episodes=4, safety="none")
    assert guarded.projections.sum() > 0 and bare.projections.sum() == 0  # the layer acted only where it ran
    report = main(["--methods", "rvo", "--obstacles", "2", "--episodes", "2", "--safety", "none",
                   "--world", "force_noise_std=0", "--no-progress"])
    assert report["config"]["world"]["force_noise_std"] == 0.0 and report["config"]["safety"] == "none"
    assert report["config"]["world_overrides"] == ["force_noise_std=0"]


def test_a_given_checkpoint_goes_to_its_method_and_a_missing_one_is_skipped_by_name(tmp_path):
    missing = tmp_path / "no_such_checkpoint"
    report = motion_report(["marl-rvo", "rvo"], WorldConfig(robots=3, obstacles=2), episodes=2,
                           checkpoint={"method": "marl-rvo", "path": str(missing)}, progress=False)
    assert list(report["methods"]) == ["rvo"] and str(missing) in report["skipped"]["marl-rvo"]
