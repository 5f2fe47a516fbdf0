"""Figure commands write real images, and the numbers behind them are right."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from envs.config import WorldConfig
from evaluate.figures import time_to_goal, training_curves, training_time, trajectories, velocity_obstacle
from evaluate.figures.runs import load_run, mean_std
from toolkit.evaluation import EVAL_SEED, evaluate, evaluation_scenarios
from toolkit.policy import make_policy
from toolkit.train import CSV_FIELDS


def read_png(path: Path) -> np.ndarray:
    """The decoded image at ``path``, checked to be a real, non-blank picture."""
    image = cv2.imread(str(path))
    assert image is not None, f"{path} is not a readable PNG"
    assert image.std() > 10 and len(np.unique(image.reshape(-1, 3), axis=0)) > 10, f"{path} looks blank"
    return image


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def write_run(root: Path, name: str, method: str, seed: int, val: list[tuple[int, float, float, float]],
              robots: int = 3, obstacles: int = 2, dynamics: str = "holonomic",
              extra: list[dict[str, object]] = ()) -> Path:
    """A run folder as ``toolkit.train`` writes it; ``val``: (step, wall_time_s, success_rate, mean_return) rows."""
    folder = root / name
    folder.mkdir()
    config = {"method": method, "algorithm": "ppo" if method == "cppo" else "maddpg",
              "world": {"robots": robots, "obstacles": obstacles, "dynamics": dynamics}, "algo": {"seed": seed}}
    (folder / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    rows = [{"step": s, "wall_time_s": w, "split": "val", "checkpoint": "current", "episodes": 200, "success_rate": p,
             "mean_time_to_goal": "nan", "collisions": 0, "collision_episodes": 0, "coverage_rate": p,
             "mean_return": r, "eval_time_s": 0.2} for s, w, p, r in val]
    with (folder / "evaluations.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_FIELDS)
        writer.writeheader()
        writer.writerows([*extra, *rows])
    return folder


@pytest.mark.slow
def test_velocity_obstacle_figures(tmp_path) -> None:
    for path in velocity_obstacle.main(["--out", str(tmp_path)]):
        image = cv2.imread(str(path))
        assert image is not None and image.shape[0] > 300 and image.std() > 10


# --- training curves ---------------------------------------------------------------------------------
def test_mean_std_interpolates_on_the_union_of_steps() -> None:
    steps, mean, std, count = mean_std([(np.array([150, 250]), np.array([0.0, 0.2])),
                                        (np.array([100, 300]), np.array([0.0, 0.4])),
                                        (np.array([100, 200]), np.array([np.nan, 0.5]))])  # NaN dropped
    np.testing.assert_array_equal(steps, [100, 150, 200, 250, 300])
    np.testing.assert_array_equal(count, [1, 2, 3, 2, 1])  # no extrapolation outside a curve's own range
    np.testing.assert_allclose(mean, [0.0, 0.05, (0.1 + 0.2 + 0.5) / 3, 0.25, 0.4])
    np.testing.assert_allclose(std[[0, 1, 3, 4]], [0.0, 0.05, 0.05, 0.0])
    with pytest.raises(ValueError, match="no finite"):
        mean_std([(np.array([1]), np.array([np.nan]))])


@pytest.mark.slow
def test_training_curves_group_runs_and_average_seeds(tmp_path) -> None:
    runs = tmp_path / "runs"
    runs.mkdir()
    test_row = {"step": 300, "wall_time_s": 99, "split": "test", "checkpoint": "best", "episodes": 500,
                "success_rate": 1.0, "mean_time_to_goal": 2.0, "collisions": 0, "collision_episodes": 0,
                "coverage_rate": 1.0, "mean_return": 0.0, "eval_time_s": 1}
    superseded = {**test_row, "step": 200, "split": "val", "checkpoint": "current", "success_rate": 0.9}
    write_run(runs, "rvo_a", "marl-rvo", 0, [(100, 10, 0.1, -50), (200, 20, 0.3, -40), (300, 30, 0.5, -30)],
              extra=[test_row, superseded])  # test rows are left out; a repeated step keeps its last row
    write_run(runs, "rvo_b", "marl-rvo", 1, [(100, 10, 0.3, -70), (200, 20, 0.5, -60), (300, 30, 0.9, -10)])
    write_run(runs, "ppo_a", "cppo", 0, [(150, 10, 0.0, -90), (250, 20, 0.2, -80)])
    write_run(runs, "ppo_b", "cppo", 1, [(100, 10, 0.0, -95), (300, 20, 0.4, -75)])
    write_run(runs, "rvo_k3", "marl-rvo", 0, [(100, 10, 0.0, -99), (200, 20, 0.1, -90)], obstacles=3)
    write_run(runs, "uni", "marl-rvo", 0, [(100, 10, 0.0, -99), (200, 20, 0.2, -80)], dynamics="unicycle")
    write_run(runs, "starting", "marl-rvo", 2, [])  # no validation yet: warned about, left out
    (runs / "notes").mkdir()  # not a run folder: the glob skips it

    assert load_run(runs / "rvo_a").success_rate.tolist() == [0.1, 0.3, 0.5]
    with pytest.warns(UserWarning, match="starting"):
        paths = training_curves.main(["--runs", str(runs / "*"), "--out", str(tmp_path / "out")])
    names = {p.name for p in paths}
    assert names == {"training_success_holonomic_N3.png", "training_return_holonomic_N3.png",
                     "training_success_unicycle_N3.png", "training_return_unicycle_N3.png", "training_curves.csv"}
    two_panels = read_png(tmp_path / "out" / "training_success_holonomic_N3.png")
    one_panel = read_png(tmp_path / "out" / "training_return_unicycle_N3.png")
    assert two_panels.shape == (570, 1320, 3) and one_panel.shape == (570, 825, 3)  # 150 dpi, one panel per K

    rows = read_csv(tmp_path / "out" / "training_curves.csv")

    def values(method: str, metric: str, obstacles: int = 2, dynamics: str = "holonomic") -> list[tuple[float, ...]]:
        return [(int(r["step"]), float(r["mean"]), float(r["std"]), int(r["runs"])) for r in rows
                if (r["method"], r["metric"], int(r["obstacles"]), r["dynamics"]) == (method, metric, obstacles, dynamics)]

    np.testing.assert_allclose(values("marl-rvo", "success_rate"), [(100, 0.2, 0.1, 2), (200, 0.4, 0.1, 2), (300, 0.7, 0.2, 2)])
    np.testing.assert_allclose(values("marl-rvo", "mean_return"), [(100, -60, 10, 2), (200, -50, 10, 2), (300, -20, 10, 2)])
    np.testing.assert_allclose(values("cppo", "success_rate"),
                               [(100, 0.0, 0.0, 1), (150, 0.05, 0.05, 2), (250, 0.25, 0.05, 2), (300, 0.4, 0.0, 1)])
    np.testing.assert_allclose(values("marl-rvo", "success_rate", obstacles=3), [(100, 0.0, 0.0, 1), (200, 0.1, 0.0, 1)])
    np.testing.assert_allclose(values("marl-rvo", "success_rate", dynamics="unicycle"), [(100, 0, 0, 1), (200, 0.2, 0, 1)])

    # --max-steps: a common range for seeds trained with different budgets
    with pytest.warns(UserWarning, match="starting"):
        training_curves.main(["--runs", str(runs / "*"), "--max-steps", "200", "--out", str(tmp_path / "cut")])
    rows = read_csv(tmp_path / "cut" / "training_curves.csv")
    np.testing.assert_allclose(values("marl-rvo", "success_rate"), [(100, 0.2, 0.1, 2), (200, 0.4, 0.1, 2)])
    np.testing.assert_allclose(values("cppo", "success_rate"), [(100, 0.0, 0.0, 1), (150, 0.0, 0.0, 1)])


def test_training_figures_refuse_bad_runs(tmp_path, capsys) -> None:
    for command in (training_curves, training_time):
        with pytest.raises(SystemExit):
            command.main(["--runs", str(tmp_path / "nothing*"), "--out", str(tmp_path)])
        assert "matches no run folder" in capsys.readouterr().err
        with pytest.raises(SystemExit):
            command.main(["--runs", str(tmp_path / "missing"), "--out", str(tmp_path)])
        assert "no such folder" in capsys.readouterr().err
    (tmp_path / "plain").mkdir()
    with pytest.raises(SystemExit):
        training_curves.main(["--runs", str(tmp_path / "plain"), "--out", str(tmp_path)])
    assert "not a run folder" in capsys.readouterr().err


# --- training time -----------------------------------------------------------------------------------
@pytest.mark.slow
def test_training_time_to_ninety_percent_of_best(tmp_path) -> None:
    runs = tmp_path / "runs"
    runs.mkdir()
    # best 1.0: the first validation at >= 0.9 is at 180 s
    write_run(runs, "a", "marl-rvo", 0, [(1, 60, 0.0, 0), (2, 120, 0.5, 0), (3, 180, 0.95, 0), (4, 240, 1.0, 0)])
    # best 0.9: 0.81 is exactly 90% of it (reached at 120 s despite 0.9 * 0.9 > 0.81 in floating point)
    write_run(runs, "b", "marl-rvo", 1, [(1, 60, 0.0, 0), (2, 120, 0.81, 0), (3, 300, 0.9, 0)])
    write_run(runs, "c", "marl-rvo", 0, [(1, 60, 0.2, 0), (2, 600, 0.4, 0)], robots=4)
    write_run(runs, "d", "cppo", 0, [(1, 60, 0.0, 0), (2, 600, 0.0, 0)])  # never succeeded: did not converge

    result = training_time.convergence(load_run(runs / "a"))
    assert result.converged and result.best_success_rate == 1.0 and result.convergence_minutes == 3.0
    assert result.total_minutes == 4.0
    paths = training_time.main(["--runs", str(runs), "--out", str(tmp_path / "out")])
    image = read_png(tmp_path / "out" / "training_time.png")
    assert image.shape == (570, 690, 3)  # one panel: holonomic, 2 obstacles
    rows = {Path(r["run"]).name: r for r in read_csv(paths[1])}
    assert {k: (rows[k]["converged"], rows[k]["convergence_minutes"], float(rows[k]["total_minutes"])) for k in rows} == \
           {"a": ("True", "3.0", 4.0), "b": ("True", "2.0", 5.0), "c": ("False", "", 10.0), "d": ("False", "", 10.0)}
    assert float(rows["b"]["threshold"]) == pytest.approx(0.81) and float(rows["c"]["best_success_rate"]) == 0.4
    # c peaked at 0.4 < the 0.5 floor; without the floor it converges at 600 s (0.2 < 0.36 = 0.9 * 0.4)
    floorless = training_time.main(["--runs", str(runs / "c"), "--min-success", "0", "--out", str(tmp_path / "nofloor")])
    assert read_csv(floorless[1])[0]["convergence_minutes"] == "10.0"
    half = training_time.main(["--runs", str(runs / "c"), "--fraction", "0.5", "--min-success", "0",
                               "--out", str(tmp_path / "half")])
    assert read_csv(half[1])[0]["convergence_minutes"] == "1.0"  # 0.2 >= 0.5 * 0.4
    with pytest.raises(SystemExit):
        training_time.main(["--runs", str(runs), "--fraction", "0"])
    # --target: an absolute success rate (a = 0.95 at 180 s; b peaks at 0.9 < 0.95: not converged)
    absolute = {Path(r["run"]).name: r for r in read_csv(training_time.main(
        ["--runs", str(runs), "--target", "0.95", "--out", str(tmp_path / "abs")])[1])}
    assert (absolute["a"]["converged"], absolute["a"]["convergence_minutes"]) == ("True", "3.0")
    assert absolute["b"]["converged"] == "False"


def test_warm_started_runs_count_their_parents_wall_time(tmp_path) -> None:
    import yaml

    write_run(tmp_path, "child", "marl-rvo", 0, [(1, 60, 0.5, 0), (2, 120, 0.95, 0)], robots=4)
    config = yaml.safe_load((tmp_path / "child" / "config.yaml").read_text())
    config["parent"] = {"checkpoint": "runs/n3/best", "chain_wall_time_s": 600.0}
    (tmp_path / "child" / "config.yaml").write_text(yaml.safe_dump(config))
    run = load_run(tmp_path / "child")
    assert list(run.wall_time_s) == [660.0, 720.0]
    assert training_time.convergence(run, target=0.9).convergence_minutes == 12.0


def test_a_record_holding_its_same_task_parent_shows_the_whole_chain(tmp_path) -> None:
    """A run trained on from a checkpoint of its own task, with the parent's record in ``parent/``: the curve
    (and the time to 90%) is the chain's, cut at the parent checkpoint the child started from; a parent of
    another configuration (a curriculum stage) is not joined."""
    import yaml

    def child(name: str, robots: int) -> Path:
        folder = write_run(tmp_path, name, "marl-rvo", 0, [(100, 30, 0.85, -30), (200, 60, 0.97, -14)], robots=robots)
        config = yaml.safe_load((folder / "config.yaml").read_text())
        config["parent"] = {"checkpoint": "checkpoints/marl-rvo/N3_K2_holonomic", "steps": 2000,
                            "chain_wall_time_s": 600.0}
        (folder / "config.yaml").write_text(yaml.safe_dump(config))
        # the parent reached 0.9 at 600 s (its checkpoint, 2000 steps); its later rows were not trained on
        write_run(folder, "parent", "marl-rvo", 0, [(1000, 300, 0.4, -90), (2000, 600, 0.92, -20), (3000, 900, 0.5, -40)])
        return folder

    chain = load_run(child("fine_tune", robots=3))
    assert chain.steps.tolist() == [1000, 2000, 2100, 2200]
    assert chain.wall_time_s.tolist() == [300.0, 600.0, 630.0, 660.0]
    assert chain.success_rate.tolist() == [0.4, 0.92, 0.85, 0.97]
    assert training_time.convergence(chain, target=0.9).convergence_minutes == 10.0  # in the parent, not 11.0
    stage = load_run(child("curriculum", robots=4))  # an N = 3 parent of an N = 4 run: another task
    assert stage.steps.tolist() == [100, 200] and stage.wall_time_s.tolist() == [630.0, 660.0]
    config = yaml.safe_load((tmp_path / "fine_tune" / "config.yaml").read_text())
    del config["parent"]["steps"]
    (tmp_path / "fine_tune" / "config.yaml").write_text(yaml.safe_dump(config))
    with pytest.raises(ValueError, match="without 'steps'"):
        load_run(tmp_path / "fine_tune")


# --- trajectories ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_trajectories_record_the_evaluation_episodes(tmp_path) -> None:
    config = WorldConfig(robots=3, obstacles=2)
    result, episodes = trajectories.record("rvo", config, episodes=2, seed=123, progress=False)
    plain = evaluate(make_policy("rvo"), config, episodes=2, seed=123)
    np.testing.assert_array_equal(result.success, plain.success)  # recording does not change the episodes
    np.testing.assert_array_equal(result.steps, plain.steps)
    scenarios = evaluation_scenarios(config, np.array([123, 124]))  # episode i has scenario seed 123 + i
    for index, snapshots in enumerate(episodes):
        assert len(snapshots) == result.steps[index] + 1
        assert [int(s["steps"]) for s in snapshots] == list(range(result.steps[index] + 1))
        np.testing.assert_allclose(snapshots[0]["positions"], scenarios.starts[index])
        np.testing.assert_allclose(snapshots[0]["goals"], scenarios.goals[index])
        if result.success[index]:  # rvo ends each successful episode with every goal covered
            final = snapshots[-1]["positions"]
            goals = snapshots[-1]["goals"][:, :2]
            assert np.linalg.norm(final[:, None] - goals[None], axis=-1).min(axis=0).max() < 0.1

    out = tmp_path / "traj"
    paths = trajectories.main(["--method", "rvo", "--obstacles", "2", "--episodes", "2", "--seed", "123",
                               "--size", "128", "--out", str(out), "--no-progress"])
    assert [p.name for p in paths] == ["trajectory_rvo_ep0.png", "trajectory_rvo_ep1.png", "trajectories_rvo.png"]
    single, montage = read_png(paths[0]), read_png(paths[2])
    assert single.shape[0] > 100 and montage.shape[1] > 1.8 * single.shape[1]  # two panels side by side
    _, recorded = trajectories.record_episodes("rvo", config, 2, 123, progress=False)
    for episode, snapshots in zip(recorded, episodes):  # the figure draws the recorded episode
        np.testing.assert_array_equal(episode.positions(), np.stack([s["positions"] for s in snapshots]))
        assert episode.braked.shape == (len(snapshots) - 1, 3) and not episode.braked.any()  # rvo: safety none
        assert not episode.contact.any()


def test_trajectories_name_the_training_command_for_a_missing_checkpoint(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit):
        trajectories.main(["--method", "marl", "--robots", "2", "--obstacles", "1", "--episodes", "1",
                           "--out", str(tmp_path), "--no-progress"])
    error = capsys.readouterr().err
    assert "no checkpoint" in error and "python -m toolkit.train marl --robots 2 --obstacles 1" in error
    for bad in (["--method", "teleport"], ["--method", "rvo", "--checkpoint", "x"], ["--episodes", "0"]):
        with pytest.raises(SystemExit):
            trajectories.main([*bad, "--out", str(tmp_path)])
    assert not list(tmp_path.glob("*.png"))


def test_trajectory_figure_marks_brakes_contacts_starts_and_goals(tmp_path, monkeypatch) -> None:
    """Two robots driven head-on (the compare tests' planner): under min the brake stops them, without a safety
    layer they collide. Each panel draws black triangles at the brakes and red crosses at the contacts, each with a
    legend entry, dashed start circles, the goals and axes in metres."""
    from matplotlib.patches import Circle

    from evaluate.compare import read_scenarios
    from evaluate.figures.common import plt
    from tests.test_compare import HEAD_ON, install_head_on

    config = WorldConfig(robots=2, obstacles=0)
    scenarios = read_scenarios(install_head_on(tmp_path, monkeypatch, HEAD_ON), config.obstacle_radius)
    recorded = {safety: trajectories.record_episodes("goalindex:GoalIndex", config, len(scenarios), EVAL_SEED,
                                                     progress=False, safety=safety, scenarios=scenarios)[1]
                for safety in ("min", "none")}
    for safety, marked, unmarked in (("min", "braked", "contact"), ("none", "contact", "braked")):
        for episode in recorded[safety]:
            points = episode.brake_points() if marked == "braked" else episode.contact_points()
            assert len(points) > 0, (safety, marked)  # the scene has them: the figure must show them
            figure, ax = plt.subplots()
            trajectories.draw_episode(ax, episode, config)
            lines = {line.get_label(): line for line in ax.get_lines()}
            marks = lines[marked]
            assert (marks.get_marker(), marks.get_linestyle()) == (("v", "None") if marked == "braked" else
                                                                   ("x", "None"))
            assert marks.get_color() == ("k" if marked == "braked" else "tab:red")
            np.testing.assert_allclose(np.column_stack(marks.get_data()), points)
            assert unmarked not in lines  # no brake without the layer, no contact with it
            legend = [text.get_text() for text in ax.get_legend().get_texts()]
            assert {marked, "goal", "start"} <= set(legend) and unmarked not in legend
            goals = np.asarray(episode.snapshots[-1]["goals"])[:, :2]
            np.testing.assert_allclose(np.column_stack(lines["goal"].get_data()), goals)
            starts = [p for p in ax.patches if isinstance(p, Circle) and p.get_linestyle() == "--"]
            np.testing.assert_allclose([p.center for p in starts], episode.positions()[0])
            assert all(p.radius == config.robot_radius for p in starts)
            assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")
            assert ax.get_xlim()[0] < -config.bound < config.bound < ax.get_xlim()[1]
            plt.close(figure)


# --- time to goal ------------------------------------------------------------------------------------
def report(obstacles: int, methods: dict[str, dict], robots: int = 3) -> dict:
    """A compare report with the given method records."""
    return {"config": {"world": {"robots": robots, "obstacles": obstacles, "dynamics": "holonomic"}, "episodes": 4},
            "methods": methods, "skipped": {}}


def record(success: list[bool], times: list[float | None]) -> dict:
    wins = [t for t, s in zip(times, success) if s]
    return {"episodes": len(success), "success_rate": sum(success) / len(success),
            "time_to_goal": {"mean": float(np.mean(wins)), "median": float(np.median(wins)),
                             "p25": float(np.percentile(wins, 25)), "p75": float(np.percentile(wins, 75))},
            "per_episode": {"success": success, "time_to_goal_s": times, "collisions": [0] * len(success)}}


@pytest.mark.slow
def test_time_to_goal_boxes_are_over_successful_episodes(tmp_path, capsys) -> None:
    marl = record([True, False, True, False], [2.0, 5.0, 4.0, None])  # episode 1 covered the goals but collided
    np.testing.assert_array_equal(time_to_goal.success_times(marl), [2.0, 4.0])
    inputs = []
    for k, methods in ((2, {"marl": marl}), (3, {"marl": record([True] * 4, [1.0, 2.0, 3.0, 4.0])}),
                       (3, {"rvo": record([True, True, False, False], [1.0, 1.5, None, None])})):
        inputs.append(tmp_path / f"r{len(inputs)}.json")
        inputs[-1].write_text(json.dumps(report(k, methods)))
    paths = time_to_goal.main(["--inputs", *map(str, inputs), "--out", str(tmp_path / "out")])
    assert read_png(paths[0]).shape[0] > 300
    rows = [(int(r["obstacles"]), r["method"], int(r["successes"]), float(r["success_rate"]), float(r["median"]))
            for r in read_csv(paths[1])]
    assert rows == [(2, "marl", 2, 0.5, 3.0), (3, "marl", 4, 1.0, 2.5), (3, "rvo", 2, 0.5, 1.25)]

    problems = {"mix": report(2, {"rvo": marl}, robots=4), "twice": report(2, {"marl": marl}),
                "old": report(4, {"rvo": {k: v for k, v in marl.items() if k != "per_episode"}}), "bad": {"a": 1}}
    for name, bad in problems.items():
        (tmp_path / f"{name}.json").write_text(json.dumps(bad))
    for name, message in (("mix", "mix"), ("twice", "already in another input"), ("old", "no per_episode"),
                          ("bad", "not a report"), ("absent", "cannot read")):
        with pytest.raises(SystemExit):
            time_to_goal.main(["--inputs", str(inputs[0]), str(tmp_path / f"{name}.json"), "--out", str(tmp_path)])
        assert message in capsys.readouterr().err


@pytest.mark.slow
def test_time_to_goal_runs_compare_when_given_no_inputs(tmp_path) -> None:
    out = tmp_path / "out"
    paths = time_to_goal.main(["--methods", "rvo,capt", "--obstacles", "0,2", "--robots", "2", "--episodes", "2",
                               "--workers", "1", "--out", str(out), "--no-progress"])
    reports = {k: json.loads((out / f"compare_N2_K{k}_holonomic.json").read_text()) for k in (0, 2)}
    assert set(reports[0]["methods"]) == {"rvo", "capt"} and "capt" in reports[2]["skipped"]  # CAPT: no obstacles only
    read_png(paths[0])
    rows = read_csv(paths[1])
    assert [(int(r["obstacles"]), r["method"]) for r in rows] == [(0, "rvo"), (0, "capt"), (2, "rvo")]
    for row in rows:
        per_episode = reports[int(row["obstacles"])]["methods"][row["method"]]["per_episode"]
        assert int(row["successes"]) == sum(per_episode["success"]) and int(row["episodes"]) == 2
    again = time_to_goal.main(["--inputs", *(str(out / f"compare_N2_K{k}_holonomic.json") for k in (0, 2)),
                               "--out", str(tmp_path / "again")])
    assert read_csv(again[1]) == rows
