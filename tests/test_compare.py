"""evaluate.compare: stable JSON shape, worker-count invariance, intervals, brakes, overrides, clear errors."""

from __future__ import annotations

import argparse
import csv
import importlib
import json
import itertools
import pkgutil
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from envs.config import SAFETY_MODES, WorldConfig
from evaluate import compare as compare_module
from evaluate.compare import build_parser, main
from evaluate.stats import wilson_interval
from toolkit.evaluation import EVAL_SEED, evaluation_scenarios
from toolkit.methods import CHECKPOINT_ROOT, learned_methods

KEYS = {"episodes", "successes", "success_rate", "success_interval", "collisions", "collision_episodes",
        "time_to_goal", "time_to_goal_interval", "projections_per_episode", "projected_share", "brakes_per_episode",
        "braked_share", "safety", "step_ms", "planning_ms", "path_length", "planning_failures", "failure_reasons",
        "wall_time_s", "assignment_episodes", "assignment_optimal_share", "assignment_cost_ratio", "labeling_share",
        "per_episode"}
HEAD_ON = {"scenarios": [{"starts": [[-0.5, 0.0], [0.5, 0.0]], "goals": [[0.5, 0.0, 0.0], [-0.5, 0.0, 3.14159]]},
                         {"starts": [[-0.5, 0.3], [0.5, 0.3]], "goals": [[0.5, 0.3, 0.0], [-0.5, 0.3, 3.14159]]}]}
GOAL_INDEX = '''
import numpy as np
from envs.policy import Policy
from planners.tracking import track


class GoalIndex(Policy):
    """Robot i drives straight at goal i at full speed (head-on in the HEAD_ON scenarios)."""

    name = "goal-index"
    safety = "min"

    def act(self, world):
        c = world.config
        offset = world.goals[..., :2] - world.positions
        distance = np.linalg.norm(offset, axis=-1, keepdims=True)
        return track(world, offset / np.maximum(distance, 1e-9) * np.minimum(c.max_speed, distance / c.dt),
                     world.goals[..., 2])
'''


@pytest.mark.slow
def test_json_shape_and_worker_invariance(tmp_path) -> None:
    reports = []
    for workers in (1, 2):
        path = tmp_path / f"w{workers}.json"
        main(["--methods", "rvo,gap,capt,oracle", "--episodes", "6", "--workers", str(workers), "--json", str(path),
              "--csv", str(tmp_path / "c.csv"), "--markdown", str(tmp_path / "m.md"), "--no-progress"])
        reports.append(json.loads(path.read_text()))
    first, second = reports
    assert set(first) == {"config", "methods", "skipped", "machine"}
    assert first["machine"]["cpu"]  # the CPU model behind the numbers (results/README.md, docs/RESULTS.md)
    assert set(first["methods"]) == {"rvo", "gap", "oracle"} and "capt" in first["skipped"]
    for name, record in first["methods"].items():
        assert set(record) == KEYS
        assert set(record["time_to_goal"]) == {"mean", "median", "p25", "p75"}
        check_per_episode(record)
        check_intervals(record)
        timing = {"step_ms", "planning_ms", "wall_time_s"}
        assert {k: v for k, v in record.items() if k not in timing} == \
               {k: v for k, v in second["methods"][name].items() if k not in timing}
    assert first["methods"]["oracle"]["safety"] == "min" and first["methods"]["rvo"]["safety"] == "none"
    markdown = (tmp_path / "m.md").read_text()
    assert markdown.startswith("Configuration: 3 robots, 3 obstacles, holonomic dynamics, 6 episodes, seed 10000")
    assert "| measure | rvo | gap | oracle |" in markdown and "successful episodes only" in markdown


def check_per_episode(record: dict) -> None:
    """``per_episode`` lists every episode and agrees with the summary statistics."""
    episodes = record["per_episode"]
    assert set(episodes) == {"success", "time_to_goal_s", "collisions", "brakes", "assignment"}
    assert all(len(values) == record["episodes"] for values in episodes.values())
    success, times, collisions = episodes["success"], episodes["time_to_goal_s"], episodes["collisions"]
    assert all(isinstance(s, bool) for s in success) and all(isinstance(c, int) for c in collisions)
    assert sum(success) / record["episodes"] == pytest.approx(record["success_rate"]) and sum(success) == \
        record["successes"]
    assert sum(collisions) == record["collisions"] and sum(c > 0 for c in collisions) == record["collision_episodes"]
    assert sum(episodes["brakes"]) / record["episodes"] == pytest.approx(record["brakes_per_episode"])
    for won, time, contacts, labeling in zip(success, times, collisions, episodes["assignment"]):
        if won:  # success: all goals covered, no collision
            assert time is not None and 0 < time and contacts == 0
        assert (labeling is None) == (time is None)  # a labeling exactly where every goal was covered
        assert labeling is None or sorted(labeling) == list(range(len(labeling)))
    assert record["assignment_episodes"] == sum(t is not None for t in times)
    success_times = [t for t, won in zip(times, success) if won]
    if success_times:
        assert np.mean(success_times) == pytest.approx(record["time_to_goal"]["mean"])
        assert np.median(success_times) == pytest.approx(record["time_to_goal"]["median"])
    else:
        assert record["time_to_goal"]["mean"] is None


def check_intervals(record: dict) -> None:
    """The success interval is the Wilson interval; the time interval brackets the mean of ``count`` successes."""
    wilson = wilson_interval(record["successes"], record["episodes"])
    assert (record["success_interval"]["low"], record["success_interval"]["high"]) == (wilson.low, wilson.high)
    assert record["success_interval"]["low"] <= record["success_rate"] <= record["success_interval"]["high"]
    interval = record["time_to_goal_interval"]
    assert interval["count"] == record["successes"] and interval["confidence"] == 0.95
    if interval["count"]:
        assert interval["low"] <= record["time_to_goal"]["mean"] <= interval["high"]
    else:
        assert interval["low"] is None and interval["high"] is None


def install_head_on(folder: Path, monkeypatch: pytest.MonkeyPatch, scenarios: dict) -> Path:
    """``goalindex.py`` (robot i drives at goal i) importable from ``folder``, made the working directory, and
    ``scenarios`` in ``folder/head_on.json`` (returned)."""
    (folder / "goalindex.py").write_text(GOAL_INDEX)
    (folder / "head_on.json").write_text(json.dumps(scenarios))
    monkeypatch.chdir(folder)
    monkeypatch.syspath_prepend(str(folder))
    return folder / "head_on.json"


@pytest.fixture
def head_on(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The head-on planner and two head-on scenarios."""
    return install_head_on(tmp_path, monkeypatch, HEAD_ON)


def shipped_checkpoint() -> tuple[str, Path]:
    """A shipped N3_K3_holonomic checkpoint of some learned method (its method, its folder)."""
    for method in learned_methods():
        folder = CHECKPOINT_ROOT / method / "N3_K3_holonomic"
        if (folder / "meta.json").is_file():
            return method, folder
    pytest.skip("no shipped N3_K3_holonomic checkpoint of a learned method")


def test_safety_override_brakes_and_scenarios(head_on: Path) -> None:
    """Two robots driven head-on: without a safety layer they collide; under min the layer projects and brakes."""
    runs = {}
    for mode in ("none", "min"):
        out = head_on.parent / f"{mode}.json"
        main(["--methods", "goalindex:GoalIndex", "--scenario", str(head_on), "--safety", mode, "--workers", "1",
              "--json", str(out), "--no-progress"])
        runs[mode] = json.loads(out.read_text())
    none, safe = (runs[m]["methods"]["goalindex:GoalIndex"] for m in ("none", "min"))
    assert runs["min"]["config"]["world"]["robots"] == 2 and runs["min"]["config"]["episodes"] == 2
    assert runs["min"]["config"]["safety"] == "min" and runs["min"]["config"]["scenario"] == str(head_on)
    assert none["safety"] == "none" and none["collisions"] > 0 and none["brakes_per_episode"] == 0
    assert safe["safety"] == "min" and safe["collisions"] == 0 and safe["brakes_per_episode"] > 0
    robot_steps = 2 * sum(t / 0.1 for t in safe["per_episode"]["time_to_goal_s"])  # both episodes succeed
    assert safe["braked_share"] == pytest.approx(sum(safe["per_episode"]["brakes"]) / robot_steps)


def test_a_yaml_scenario_file_runs_the_same_episodes_as_its_json(head_on: Path) -> None:
    import yaml

    as_yaml = head_on.parent / "head_on.yaml"
    as_yaml.write_text(yaml.safe_dump(HEAD_ON))
    records = []
    for path in (head_on, as_yaml):
        out = head_on.parent / f"{path.suffix[1:]}.json"
        main(["--methods", "goalindex:GoalIndex", "--scenario", str(path), "--workers", "1", "--json", str(out),
              "--no-progress"])
        records.append(json.loads(out.read_text())["methods"]["goalindex:GoalIndex"])
    assert records[0]["episodes"] == 2 and records[0]["per_episode"] == records[1]["per_episode"]


@pytest.mark.skipif("vo" not in SAFETY_MODES, reason="the world has no 'vo' safety mode")
def test_vo_mode_has_no_brake(head_on: Path) -> None:
    out = head_on.parent / "vo.json"
    main(["--methods", "goalindex:GoalIndex", "--scenario", str(head_on), "--safety", "vo", "--workers", "1",
          "--json", str(out), "--no-progress"])
    record = json.loads(out.read_text())["methods"]["goalindex:GoalIndex"]
    assert record["safety"] == "vo" and record["brakes_per_episode"] == 0 and record["projections_per_episode"] > 0


def test_scenario_file_errors(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    mixed = {"scenarios": [HEAD_ON["scenarios"][0], {"starts": [[0.0, 0.5]], "goals": [[0.0, -0.5, 0.0]]}]}
    (tmp_path / "mixed.yaml").write_text(json.dumps(mixed))  # JSON is YAML
    (tmp_path / "head_on.json").write_text(json.dumps(HEAD_ON))
    ring = [[0.3 * np.cos(a), 0.3 * np.sin(a)] for a in np.arange(6) * np.pi / 3]  # six obstacles around (0, 0)
    walled = {"starts": [[0.8, 0.8]], "goals": [[0.0, 0.0, 0.0]], "obstacles": [[x, y, 0.16] for x, y in ring]}
    (tmp_path / "walled.json").write_text(json.dumps(walled))
    for argv, message in ((["--scenario", str(tmp_path / "walled.json")], "goals[0] at [0.0, 0.0] is walled in"),
                          (["--scenario", str(tmp_path / "mixed.yaml")], "same numbers of robots and obstacles"),
                          (["--scenario", str(tmp_path / "none.json")], "cannot read it"),
                          (["--scenario", str(tmp_path / "head_on.json"), "--robots", "3"], "--robots 3"),
                          (["--scenario", str(tmp_path / "head_on.json"), "--episodes", "5"], "one episode each")):
        with pytest.raises(SystemExit):
            main(["--methods", "rvo", *argv])
        assert message in capsys.readouterr().err


@pytest.mark.slow
def test_checkpoint_and_run_folder_evaluate_a_users_model(tmp_path: Path) -> None:
    method, shipped = shipped_checkpoint()
    run = tmp_path / "runs" / "mine"
    shutil.copytree(shipped, run / "best")
    reports = {}
    for flag, path in (("--run", run), ("--checkpoint", run / "best"), (None, None)):
        out = tmp_path / f"{flag}.json"
        main(["--episodes", "4", "--workers", "1", "--json", str(out), "--no-progress",
              *([flag, str(path)] if flag else ["--methods", method])])
        reports[flag] = json.loads(out.read_text())
    mine = reports["--run"]
    assert list(mine["methods"]) == [method] and mine["config"]["checkpoint"]["path"] == str(run / "best")
    assert mine["config"]["world"]["robots"] == 3  # from the checkpoint
    for flag in ("--checkpoint", None):  # same weights: the same outcomes as the shipped checkpoint
        assert mine["methods"][method]["per_episode"] == reports[flag]["methods"][method]["per_episode"]


def test_checkpoint_needs_exactly_one_learned_method(capsys: pytest.CaptureFixture) -> None:
    method, shipped = shipped_checkpoint()
    other = next(m for m in learned_methods() if m != method)
    for methods, message in ((f"{method},{other}", "exactly one learned method"), ("rvo", "exactly one learned method"),
                             (other, f"trained for {method!r}, not {other!r}")):
        with pytest.raises(SystemExit):
            main(["--methods", methods, "--checkpoint", str(shipped)])
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--run", str(shipped)])
    assert "not a training run folder" in capsys.readouterr().err


def test_bad_requests_fail_before_any_evaluation(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    def no_evaluation(*args, **kwargs):
        raise AssertionError("the evaluation started")

    monkeypatch.setattr(compare_module, "compare", no_evaluation)
    cases = ((["--methods", ""], "--methods: name at least one method"),
             (["--methods", "rvo", "--obstacles", "40"], "obstacles"),
             (["--methods", "rvo", "--robots", "200"], "robots"),
             (["--methods", "rvo", "--json", str(tmp_path / "missing" / "r.json")], "does not exist"),
             (["--methods", "rvo", "--csv", str(tmp_path)], "is a directory"),
             (["--methods", "rvo,rvo"], "listed twice"),
             (["--methods", "teleport"], "unknown method"))
    for argv, message in cases:
        with pytest.raises(SystemExit):
            main(argv)
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
        assert len([line for line in err.splitlines() if line.startswith("python -m evaluate.compare: error")]) == 1


@pytest.mark.slow
def test_crowded_request_names_its_first_unplaceable_episode(capsys: pytest.CaptureFixture,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """At K=15 episodes 0-6 can be placed and episode 7 (seed 10007) cannot: every requested episode is sampled
    in the parent, so the request fails in one line before any worker (or evaluation) starts."""
    def no_evaluation(*args, **kwargs):
        raise AssertionError("the evaluation started")

    monkeypatch.setattr(compare_module, "run_method", no_evaluation)
    message = "episode 7 (seed 10007) cannot place every robot, goal and obstacle"
    with pytest.raises(SystemExit):
        main(["--methods", "rvo", "--obstacles", "15", "--episodes", "10", "--workers", "2", "--no-progress"])
    err = capsys.readouterr().err
    assert f"--robots 3 --obstacles 15: {message}" in err and "use fewer obstacles or robots" in err
    assert "Traceback" not in err
    assert len([line for line in err.splitlines() if line.startswith("python -m evaluate.compare: error")]) == 1
    with pytest.raises(ValueError, match=re.escape(f"robots=3, obstacles=15: {message}")):
        compare_module.compare(["rvo"], WorldConfig(obstacles=15), 10, EVAL_SEED, 2, progress=False)
    # the episodes before the first unplaceable one are the ones the workers would have sampled
    sampled = compare_module.episode_scenarios(WorldConfig(obstacles=15), 7, EVAL_SEED)
    assert np.array_equal(sampled.starts, evaluation_scenarios(WorldConfig(obstacles=15),
                                                               EVAL_SEED + np.arange(7)).starts)


SLOW_FIRST_STEP = '''
import time
import numpy as np
from envs.policy import Policy


class SlowFirstStep(Policy):
    """Stands still; the first act of each instance sleeps 1 s (a stand-in for compilation) and notes it in LOG."""

    name = "slow-first-step"

    def __init__(self):
        super().__init__()
        self.warm = False

    def act(self, world):
        if not self.warm:
            self.warm = True
            with open(LOG, "a") as log:
                log.write("slept\\n")
            time.sleep(1.0)
        return np.zeros((world.num_envs, world.config.robots, world.action_dim))
'''


@pytest.mark.slow
def test_warm_up_episode_is_not_timed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each worker's first act call sleeps 1 s; had it been timed, 2 episodes of 5 steps would report at least
    100 ms per step. The untimed warm-up episode takes it: the step time stays under 50 ms."""
    log = tmp_path / "slept.txt"
    (tmp_path / "slowstart.py").write_text(f"LOG = {str(log)!r}\n" + SLOW_FIRST_STEP)
    monkeypatch.syspath_prepend(str(tmp_path))
    config = WorldConfig(episode_length=5)
    for workers in (1, 2):
        log.unlink(missing_ok=True)
        report = compare_module.compare(["slowstart:SlowFirstStep"], config, 2, EVAL_SEED, workers, progress=False)
        record = report["methods"]["slowstart:SlowFirstStep"]
        assert record["episodes"] == 2
        assert log.read_text().count("slept") == workers  # the sleep happened, once per worker
        assert record["step_ms"] < 50.0, record["step_ms"]


def test_redirected_table_and_csv_keep_full_numbers(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "c.csv"
    report = main(["--methods", "rvo,gap-greedy,oracle", "--episodes", "4", "--workers", "1", "--csv", str(path),
                   "--no-progress"])
    out = capsys.readouterr().out  # captured: not a terminal
    assert "…" not in out
    for row in compare_module.table_rows(report)[1]:
        for cell in row:
            assert cell in out
    rows = list(csv.DictReader(path.open()))
    assert [r["method"] for r in rows] == ["rvo", "gap-greedy", "oracle"]
    for r in rows:
        assert (r["robots"], r["obstacles"], r["dynamics"], r["episodes"], r["seed"]) == ("3", "3", "holonomic", "4",
                                                                                           "10000")
        for key, value in r.items():
            if "." in value and key != "method":
                assert len(value.split(".")[1]) <= 5, (key, value)


COMMAND_LINES = ("evaluate.compare", "evaluate.results", "evaluate.bench", "evaluate.figures.time_to_goal",
                 "evaluate.figures.training_curves", "evaluate.figures.training_time", "evaluate.figures.trajectories",
                 "evaluate.figures.velocity_obstacle", "evaluate.watch", "toolkit.train", "toolkit.ship",
                 "toolkit.sweep", "toolkit.curriculum")


def command_line(module: str) -> argparse.ArgumentParser:
    """The parser of ``python -m module`` (its ``build_parser``; evaluate.results keeps it in orchestration)."""
    home = "evaluate.results.orchestration" if module == "evaluate.results" else module
    return importlib.import_module(home).build_parser()


def test_every_figure_command_line_is_covered() -> None:
    import evaluate.figures

    with_main = {f"evaluate.figures.{info.name}" for info in pkgutil.iter_modules(evaluate.figures.__path__)
                 if hasattr(importlib.import_module(f"evaluate.figures.{info.name}"), "main")}
    assert with_main == {m for m in COMMAND_LINES if m.startswith("evaluate.figures.")}


@pytest.mark.parametrize("module", COMMAND_LINES)
def test_help_is_plain_sentences_with_defaults(module: str) -> None:
    """Every option's help is whole sentences without markup and names its default; so is the description."""
    parser = command_line(module)
    assert parser.prog == f"python -m {module}"
    text = parser.description
    assert text and text[0].isupper() and text.rstrip().endswith(".") and "`" not in text, text
    for action in parser._actions:
        if action.dest == "help":
            continue
        assert action.help and action.help[0].isupper() and action.help.rstrip().endswith("."), action.dest
        assert "Default" in action.help, action.dest
        assert "`" not in action.help and "**" not in action.help, action.dest
    assert "`" not in parser.format_help()  # and it renders (a stray % would raise here)


# --- --world: settings of the evaluation world ---------------------------------------------------------------
def test_world_settings_reach_the_world_and_the_report(head_on: Path) -> None:
    """Head-on at full speed: a wider margin makes the brake stop them earlier and more often, a shorter VO horizon
    (0.2 s, below the 0.5 s default) makes the layer react later, so it projects more; both are recorded: the
    world the report ran in and the settings as given."""
    runs = {}
    for name, settings in (("default", []), ("margin", ["collision_margin=0.04"]),
                           ("horizon", ["velocity_obstacle.time_horizon=0.2", "velocity_obstacle.tolerance=1e-8"])):
        out = head_on.parent / f"{name}.json"
        main(["--methods", "goalindex:GoalIndex", "--scenario", str(head_on), "--safety", "min", "--workers", "1",
              "--json", str(out), "--no-progress", *(a for s in settings for a in ("--world", s))])
        runs[name] = json.loads(out.read_text())
    default, margin, horizon = (runs[n]["config"] for n in ("default", "margin", "horizon"))
    assert default["world_overrides"] == [] and default["world"] == WorldConfig(robots=2, obstacles=0).to_dict()
    assert margin["world_overrides"] == ["collision_margin=0.04"] and margin["world"]["collision_margin"] == 0.04
    assert horizon["world"]["velocity_obstacle"] == {"time_horizon": 0.2, "sigmoid_sharpness": 6.0, "tolerance": 1e-8}
    assert {k: v for k, v in margin["world"].items() if k != "collision_margin"} == \
           {k: v for k, v in default["world"].items() if k != "collision_margin"}  # nothing else changed
    outcomes = {n: runs[n]["methods"]["goalindex:GoalIndex"] for n in runs}
    assert all(o["collisions"] == 0 and o["successes"] == 2 for o in outcomes.values())
    assert outcomes["margin"]["brakes_per_episode"] > outcomes["default"]["brakes_per_episode"]
    assert outcomes["horizon"]["projections_per_episode"] > outcomes["default"]["projections_per_episode"]
    for name in ("margin", "horizon"):
        assert min(outcomes[name]["per_episode"]["time_to_goal_s"]) > max(
            outcomes["default"]["per_episode"]["time_to_goal_s"]), name


def test_world_settings_keep_checkpoints_loading(tmp_path: Path) -> None:
    method, _ = shipped_checkpoint()
    out = tmp_path / "r.json"
    with pytest.warns(UserWarning, match="collision_margin=0.01->0.02"):  # a world unlike training's: said, not refused
        main(["--methods", method, "--episodes", "2", "--workers", "1", "--world", "collision_margin=0.02",
              "--json", str(out), "--no-progress"])
    report = json.loads(out.read_text())
    assert list(report["methods"]) == [method] and not report["skipped"]
    assert report["config"]["world"]["collision_margin"] == 0.02


def test_world_setting_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    def no_evaluation(*args, **kwargs):
        raise AssertionError("the evaluation started")

    monkeypatch.setattr(compare_module, "compare", no_evaluation)
    cases = (("velocity_obstacle.horizon=1", "--world velocity_obstacle.horizon: unknown key; valid: time_horizon"),
             ("margin=0.02", "--world margin: unknown key; valid: bound"),
             ("robots=4", "--world robots: set it with --robots, not --world"),
             ("safety=none", "--world safety: set it with --safety"),
             ("collision_margin", "--world 'collision_margin': expected key=value"),
             ("collision_margin=-0.01", "--world collision_margin=-0.01: collision_margin: must be finite and >= 0"),
             ("velocity_obstacle.time_horizon=fast", "time_horizon: must be finite and > 0, got 'fast'"),
             ("max_speed=2", "--world max_speed=2: max_speed: two robots closing at max_speed"))
    for setting, message in cases:
        with pytest.raises(SystemExit):
            main(["--methods", "rvo", "--world", setting])
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, (setting, err)
        assert len([line for line in err.splitlines() if line.startswith("python -m evaluate.compare: error")]) == 1
        assert "valid: robots" not in err  # the keys with their own flag are not offered
    config = compare_module.apply_world_overrides(WorldConfig(), ["velocity_obstacle.time_horizon=2",
                                                                  "velocity_obstacle.sigmoid_sharpness=9"])
    assert (config.velocity_obstacle.time_horizon, config.velocity_obstacle.sigmoid_sharpness) == (2.0, 9.0)


def test_assignment_measures_tell_a_fixed_labeling_from_an_assignment() -> None:
    """A team that drives robot i straight to goal i (one fixed labeling) shows labeling share 1.0 and each
    episode's cost ratio is its labeling's distance sum over the minimum sum; the oracle ends in the minimum-sum
    assignment in almost every scene, with many different labelings."""
    from toolkit.evaluation import evaluate
    from toolkit.policy import make_policy

    namespace: dict = {}
    exec(GOAL_INDEX, namespace)  # robot i drives straight at goal i
    config = WorldConfig(robots=3, obstacles=0)
    labeled = evaluate(namespace["GoalIndex"](), config, episodes=30)
    report = compare_module.summarize(labeled, config.dt, 3)
    covered = (labeled.assignment >= 0).all(axis=1)
    assert covered.sum() >= 25 and report["labeling_share"] == 1.0
    assert (labeled.assignment[covered] == np.arange(3)).all()
    scenes = evaluation_scenarios(config, labeled.seeds)
    for i in np.flatnonzero(covered):
        cost = np.linalg.norm(scenes.starts[i][:, None] - scenes.goals[i][None, :, :2], axis=-1)
        best = min(sum(cost[r, p[r]] for r in range(3)) for p in itertools.permutations(range(3)))
        assert labeled.assignment_cost_ratio[i] == pytest.approx(np.trace(cost) / best)
    assert report["assignment_cost_ratio"] > 1.1 and report["assignment_optimal_share"] < 0.5
    oracle = compare_module.summarize(evaluate(make_policy("oracle"), config, episodes=30), config.dt, 3)
    assert oracle["assignment_optimal_share"] >= 0.9 and oracle["labeling_share"] < 0.5
    assert oracle["assignment_episodes"] >= 28
