"""``python -m evaluate.compare``: every method on the same seeded episodes, side by side.

Episode ``i`` is fixed by ``(seed, i)`` alone (scenario and actuator noise, see
``toolkit/evaluation.py``), so results are identical whatever ``--workers`` is, and the episodes are
disjoint from every training stream. Every episode's scenario is sampled once, in the parent, before any
worker starts: a crowded request fails in one line naming its first episode that cannot be placed. Learned
methods load the shipped checkpoints (``checkpoints/<method>/N<robots>_K<obstacles>_<dynamics>/``), or the one
given with ``--checkpoint`` / ``--run``; a method that does not apply to the configuration (CAPT with
obstacles) or has no checkpoint for it is reported as skipped with the reason. Methods are registered names,
entry points of installed packages (group ``unlabeled_nav.methods``) or user classes given as ``module:Class``
(``toolkit/user_methods.py``). ``--scenario FILE`` runs hand-written scenarios (one episode each) instead of
sampled ones; ``--safety MODE`` runs every method under one world safety mode instead of its own;
``--world KEY=VALUE`` (repeatable) changes a setting of the evaluation world (dotted keys into ``WorldConfig``,
``velocity_obstacle.time_horizon=1.0``, ``collision_margin=0.02``; parsed by the training CLI's ``--set``), for
every method: checkpoints still load (robots, obstacles, dynamics and the safety mode keep their own flags).

JSON shape (stable; keys are only ever added)::

    {"config": {"world", "episodes", "seed", "workers", "methods", "safety", "world_overrides", "checkpoint",
                "scenario", "stats"},
     "methods": {NAME: {"episodes", "successes", "success_rate", "success_interval": {"low", "high", "confidence"},
                        "collisions", "collision_episodes",
                        "time_to_goal": {"mean", "median", "p25", "p75"},
                        "time_to_goal_interval": {"low", "high", "count", "confidence"},
                        "projections_per_episode", "projected_share", "brakes_per_episode", "braked_share",
                        "safety", "step_ms", "planning_ms", "path_length", "planning_failures", "failure_reasons",
                        "wall_time_s", "assignment_episodes", "assignment_optimal_share", "assignment_cost_ratio",
                        "labeling_share",
                        "per_episode": {"success": [bool, ...], "time_to_goal_s": [float | null, ...],
                                        "collisions": [int, ...], "brakes": [int, ...],
                                        "assignment": [[int, ...] | null, ...]}}},
     "skipped": {NAME: REASON},
     "machine": {"cpu", "cores", "python", "torch", "numba", "stable-baselines3", "numpy"}}

``config.world`` is the evaluation world, ``--world`` settings applied; ``config.world_overrides`` lists those
settings as given (``[]`` without any; written by the command line and ``evaluate.results --run``, absent from
reports of the ``compare`` function alone).

Time to goal is over successful episodes only (success requires no collision, so for MARL this is
the paper's "collision-free runs only"); ``time_to_goal_interval`` is a seeded percentile bootstrap interval
of its mean (``evaluate/stats.py``) and ``count`` the number of successful episodes it rests on;
``success_interval`` is the Wilson interval of the success rate. ``brakes_per_episode`` counts the robot-steps
the world's braking fallback stopped (``envs/safety.py``; the paper has no such fallback), ``braked_share``
divides them by all robot-steps, as ``projected_share`` does for ``projections_per_episode``. ``safety`` is the
world safety mode the method ran under. ``step_ms`` is the policy's time per environment-step (ms; batches of
up to 250 environments), compile time excluded: each worker first runs one untimed warm-up episode.
``per_episode`` lists every episode in order (episode ``i`` has scenario seed ``seed + i``): ``success``;
``time_to_goal_s``, the time (s) at which every goal was first covered, ``null`` where the episode never covered
them all (it is given for covered episodes with a collision too: filter with ``success`` to get the times
behind ``time_to_goal``); ``collisions``, the new contacts before the episode ended; ``brakes``, braked
robot-steps; ``assignment``, the goal each robot covered when every goal was first covered (``null`` where
never). ``assignment_*`` and ``labeling_share`` summarise those labelings (``assignment_summary``): a team that
learned goal assignment ends near the minimum-sum one in most scenes; a team that learned one fixed labeling
shows ``labeling_share`` 1.0.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from envs.config import SAFETY_MODES, WorldConfig
from envs.dynamics import DYNAMICS
from envs.scenario import Scenario, sample_scenarios
from evaluate.stats import BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, CONFIDENCE, bootstrap_mean_interval, wilson_interval
from toolkit.checkpoint import CheckpointError, machine_info, read_meta, resolve_checkpoint
from toolkit.evaluation import EVAL_SEED, EvaluationResult, evaluate, evaluation_scenarios, merge_results
from toolkit.methods import default_compare_methods
from toolkit.user_methods import MethodError, accepts_checkpoint, available_methods, build_policy, resolve_method

DEFAULT_METHODS = default_compare_methods()  # the table of methods (toolkit/methods.py)
DEFAULT_WORLD = WorldConfig()
SAFETY_HELP = {"none": "no safety layer", "sigmoid": "the training-time sigmoid projection and the braking fallback",
               "min": "the min projection and the braking fallback",
               "vo": "the paper's velocity-obstacle layer alone, the min projection without the braking fallback"}
TABLE_NOTE = ("Time to goal: seconds, successful episodes only (success: every goal covered, no collision), "
              "mean with a 95% bootstrap interval and the number of episodes it rests on. "
              "Success: 95% Wilson interval. Step: policy time per environment-step in milliseconds "
              "(batches of up to 250 environments, compile time excluded). Brakes: robot-steps stopped by the "
              "world's braking fallback.")
WORLD_FLAGS = {"robots": "--robots", "obstacles": "--obstacles", "dynamics": "--dynamics", "safety": "--safety"}
"""World settings that ``--world`` refuses: each has its own flag (and the first three fix a checkpoint's world)."""


def per_episode(result: EvaluationResult, dt: float) -> dict[str, list[Any]]:
    """Per-episode outcomes in episode order (JSON-ready); ``dt`` (s) is the world's step length.

    An episode stops at the step that first covers every goal, so its time to cover is ``steps * dt``.
    """
    times = np.where(result.covered, result.steps * dt, np.nan)
    return {"success": [bool(s) for s in result.success],
            "time_to_goal_s": [None if math.isnan(t) else float(t) for t in times],
            "collisions": [int(c) for c in result.collisions],
            "brakes": [int(b) for b in result.brakes],
            "assignment": [[int(g) for g in row] if row[0] >= 0 else None for row in result.assignment]}


def assignment_summary(result: EvaluationResult) -> dict[str, Any]:
    """How the team labeled robots to goals in the episodes that covered every goal (``assignment_episodes``):
    the share that ended in a minimum-sum assignment, the mean cost ratio to it, and the share of the most
    common robot-to-goal permutation (1.0: one fixed labeling whatever the scene; a random fixed labeling of
    N robots matches the optimum in about 1/N! of scenes). None without such episodes."""
    rows = result.assignment[(result.assignment >= 0).all(axis=1)]
    ratios = result.assignment_cost_ratio[~np.isnan(result.assignment_cost_ratio)]  # (a degenerate scene has none)
    if not rows.size:
        return {"assignment_episodes": 0, "assignment_optimal_share": None, "assignment_cost_ratio": None,
                "labeling_share": None}
    _, counts = np.unique(rows, axis=0, return_counts=True)
    return {"assignment_episodes": int(len(rows)),
            "assignment_optimal_share": float((ratios <= 1.0 + 1e-9).mean()) if ratios.size else None,
            "assignment_cost_ratio": float(ratios.mean()) if ratios.size else None,
            "labeling_share": float(counts.max() / len(rows))}


def summarize(result: EvaluationResult, dt: float, robots: int) -> dict[str, Any]:
    """The stable per-method record of the JSON output (``dt``: the world's step length, s; ``robots`` per
    episode, for the braked and projected shares of robot-steps)."""
    times = result.time_to_goal[result.success]

    def stat(fn: Any) -> float | None:
        return float(fn(times)) if times.size else None

    reasons: dict[str, int] = {}
    for reason in result.failures:
        if reason is not None:
            reasons[reason] = reasons.get(reason, 0) + 1
    successes = int(result.success.sum())
    success_ci = wilson_interval(successes, result.episodes)
    time_ci = bootstrap_mean_interval(times)
    robot_steps = max(1, int(result.steps.sum()) * robots)
    return {
        "episodes": result.episodes,
        "successes": successes,
        "success_rate": result.success_rate,
        "success_interval": {"low": success_ci.low, "high": success_ci.high, "confidence": CONFIDENCE},
        "collisions": int(result.collisions.sum()),
        "collision_episodes": result.collision_episodes,
        "time_to_goal": {"mean": stat(np.mean), "median": stat(np.median),
                         "p25": stat(lambda t: np.percentile(t, 25)), "p75": stat(lambda t: np.percentile(t, 75))},
        "time_to_goal_interval": {"low": None if time_ci is None else time_ci.low,
                                  "high": None if time_ci is None else time_ci.high,
                                  "count": int(times.size), "confidence": CONFIDENCE},
        "projections_per_episode": float(result.projections.mean()),
        "projected_share": float(result.projections.sum()) / robot_steps,
        "brakes_per_episode": float(result.brakes.mean()),
        "braked_share": float(result.brakes.sum()) / robot_steps,
        "safety": result.info.get("safety"),
        "step_ms": 1e3 * result.step_time_s / max(1, int(result.steps.sum())),
        "planning_ms": 1e3 * float(result.planning_time_s.mean()),
        "path_length": float(result.path_length.mean()),
        "planning_failures": sum(reasons.values()),
        "failure_reasons": reasons,
        "wall_time_s": result.wall_time_s,
        **assignment_summary(result),
        "per_episode": per_episode(result, dt),
    }


# ---------------------------------------------------------------------------------------------- world


def _check_world_keys(changes: Mapping[str, Any], node: Any, prefix: str = "") -> None:
    """ValueError naming the first key of ``changes`` (nested mappings) that is not a field of the dataclass
    ``node``, or that has its own flag (``WORLD_FLAGS``)."""
    valid = [f.name for f in dataclasses.fields(node) if f"{prefix}{f.name}" not in WORLD_FLAGS]
    for key, value in changes.items():
        dotted = f"{prefix}{key}"
        if dotted in WORLD_FLAGS:
            raise ValueError(f"--world {dotted}: set it with {WORLD_FLAGS[dotted]}, not --world")
        if key not in valid:
            raise ValueError(f"--world {dotted}: unknown key; valid: {', '.join(valid)}")
        child = getattr(node, key)
        if dataclasses.is_dataclass(child) and isinstance(value, Mapping):
            _check_world_keys(value, child, f"{dotted}.")


def apply_world_overrides(config: WorldConfig, assignments: Sequence[str]) -> WorldConfig:
    """``config`` with each ``KEY=VALUE`` of ``assignments`` applied in order (``--world``: dotted keys into
    ``WorldConfig``, values parsed as YAML by the training CLI's ``--set`` parser, ``toolkit.train.apply_override``).
    A malformed assignment, an unknown key, a key with its own flag or a value the world refuses is a one-line
    ``ValueError`` naming the assignment."""
    from toolkit.train import apply_override

    for assignment in assignments:
        changes: dict[str, Any] = {}
        try:
            apply_override({"world": changes}, f"world.{assignment}")
        except SystemExit as error:  # its messages name --set world.KEY: say --world KEY
            raise ValueError(str(error).replace("--set 'world.", "--world '").replace("--set world.", "--world ")) \
                from None
        _check_world_keys(changes, config)
        try:
            config = config.replace(**changes)
        except (TypeError, ValueError) as error:
            raise ValueError(f"--world {assignment}: {error}") from None
    return config


def with_world_overrides(report: dict[str, Any], assignments: Sequence[str]) -> dict[str, Any]:
    """``report`` (of ``compare`` on a world built by ``apply_world_overrides(..., assignments)``) with the
    assignments recorded as ``config.world_overrides``; the command line and ``evaluate.results --run`` write it."""
    report["config"]["world_overrides"] = list(assignments)
    return report


# ---------------------------------------------------------------------------------------------- running


def _run_shard(method: str, config_dict: dict[str, Any], first: int, count: int, seed: int,
               safety: str | None = None, checkpoint: str | None = None,
               scenarios: Scenario | None = None) -> EvaluationResult:
    """One worker's share: episodes ``first .. first + count - 1`` of the evaluation ``seed``, after one untimed
    warm-up episode (compilation, first calls) so that step times exclude compile time."""
    config = WorldConfig.from_dict(config_dict)
    policy = build_policy(method, **({} if checkpoint is None else {"checkpoint": checkpoint}))
    warm = None if scenarios is None else scenarios[[0]]
    evaluate(policy, config, episodes=1, seed=seed, first_episode=first, safety=safety, scenarios=warm)
    return evaluate(policy, config, episodes=count, seed=seed, first_episode=first, safety=safety, scenarios=scenarios)


def episode_scenarios(config: WorldConfig, episodes: int, seed: int, label: str | None = None) -> Scenario:
    """The sampled scenario of every episode ``0 .. episodes - 1`` of the evaluation ``seed`` (episode ``i`` from
    scenario seed ``seed + i``, as ``toolkit.evaluation`` samples it), checked in this process before any worker
    starts. A crowded request raises ``ValueError`` naming ``label`` (default: the robots and obstacles) and the
    first episode that cannot be placed."""
    label = label or f"robots={config.robots}, obstacles={config.obstacles}"
    sample_scenarios(config, np.random.default_rng(seed), 0)  # draws nothing: a request that cannot fit fails here
    scenarios = []
    for i in range(episodes):
        try:
            scenarios.append(evaluation_scenarios(config, np.array([seed + i])))
        except ValueError:
            raise ValueError(f"{label}: episode {i} (seed {seed + i}) cannot place every robot, goal and obstacle "
                             "without overlap; use fewer obstacles or robots") from None
    return Scenario.concatenate(scenarios)


def run_method(method: str, config: WorldConfig, episodes: int, seed: int, workers: int, safety: str | None = None,
               checkpoint: str | None = None, scenarios: Scenario | None = None) -> EvaluationResult:
    """All episodes of one method, split over ``workers`` processes (same result for any split)."""
    if workers <= 1 or episodes < 2:
        return _run_shard(method, config.to_dict(), 0, episodes, seed, safety, checkpoint, scenarios)
    bounds = np.linspace(0, episodes, min(workers, episodes) + 1).astype(int)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(_run_shard, method, config.to_dict(), int(a), int(b - a), seed, safety, checkpoint,
                               None if scenarios is None else scenarios[np.arange(a, b)])
                   for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        return merge_results([f.result() for f in futures])


def compare(methods: list[str], config: WorldConfig, episodes: int, seed: int, workers: int,
            progress: bool = True, safety: str | None = None, checkpoint: dict[str, str] | None = None,
            scenarios: Scenario | None = None, scenario_file: str | None = None) -> dict[str, Any]:
    """Evaluate ``methods`` on ``config``; returns the JSON-shaped report.

    ``safety`` overrides every method's world safety mode; ``checkpoint`` ``{"method", "path"}`` gives one
    learned method its checkpoint; ``scenarios`` (``episodes`` of them) replace the sampled scenarios. Without
    them every episode's scenario is sampled here, once, before any worker starts (``episode_scenarios``: a
    crowded request is a ``ValueError`` naming its first unplaceable episode), and handed to the workers.
    """
    from tqdm import tqdm

    if scenarios is None:
        scenarios = episode_scenarios(config, episodes, seed)

    report: dict[str, Any] = {"config": {"world": config.to_dict(), "episodes": episodes, "seed": seed,
                                         "workers": workers, "methods": methods, "safety": safety,
                                         "checkpoint": checkpoint, "scenario": scenario_file,
                                         "stats": {"confidence": CONFIDENCE, "bootstrap_resamples": BOOTSTRAP_RESAMPLES,
                                                   "bootstrap_seed": BOOTSTRAP_SEED}},
                              "methods": {}, "skipped": {}, "machine": machine_info()}  # the CPU behind the numbers
    for method in tqdm(methods, desc="compare", unit="method", disable=not progress):
        reason = resolve_method(method).not_applicable(config)
        path = checkpoint["path"] if checkpoint and checkpoint["method"] == method else None
        if reason is None:
            try:
                result = run_method(method, config, episodes, seed, workers, safety, path, scenarios)
                report["methods"][method] = summarize(result, config.dt, config.robots)
            except FileNotFoundError as missing:  # no shipped checkpoint for this configuration
                reason = str(missing)
        if reason is not None:
            report["skipped"][method] = reason
    return report


# ---------------------------------------------------------------------------------------------- output


def _fmt(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def _success(m: dict[str, Any]) -> str:
    text = _fmt(100 * m["success_rate"], 1) + "%"
    ci = m.get("success_interval")
    return text if ci is None else f"{text} [{100 * ci['low']:.1f}, {100 * ci['high']:.1f}]"


def _time(m: dict[str, Any]) -> str:
    ci = m.get("time_to_goal_interval")
    mean = _fmt(m["time_to_goal"]["mean"])
    if ci is None:
        return mean
    interval = f" [{_fmt(ci['low'])}, {_fmt(ci['high'])}]" if ci["low"] is not None else ""
    return f"{mean}{interval} (n={ci['count']})"


def _optional(key: str, scale: float = 1.0, digits: int = 2, suffix: str = "") -> Callable[[dict[str, Any]], str]:
    return lambda m: "-" if m.get(key) is None else _fmt(scale * m[key], digits) + suffix


ROWS: tuple[tuple[str, Callable[[dict[str, Any]], str]], ...] = (
    ("success [95% CI]", _success),
    ("successful episodes", lambda m: f"{m.get('successes', round(m['success_rate'] * m['episodes']))}/{m['episodes']}"),
    ("collisions", lambda m: str(m["collisions"])),
    ("collision episodes", lambda m: str(m["collision_episodes"])),
    ("time to goal mean [95% CI] (s)", _time),
    ("time to goal median (p25-p75) (s)", lambda m: f"{_fmt(m['time_to_goal']['median'])} "
                                                   f"({_fmt(m['time_to_goal']['p25'])}-{_fmt(m['time_to_goal']['p75'])})"),
    ("projections / episode", lambda m: _fmt(m["projections_per_episode"], 1)),
    ("brakes / episode", _optional("brakes_per_episode", digits=2)),
    ("braked robot-steps (%)", _optional("braked_share", 100.0, 3)),
    ("safety mode", lambda m: str(m.get("safety") or "-")),
    ("path length (m)", lambda m: _fmt(m["path_length"])),
    ("planning (ms)", lambda m: _fmt(m["planning_ms"])),
    ("step (ms)", lambda m: _fmt(m["step_ms"], 4)),
    ("planning failures", lambda m: str(m["planning_failures"])),
    ("optimal assignment (% of covered)", _optional("assignment_optimal_share", 100.0, 1)),
    ("assignment cost / optimal", _optional("assignment_cost_ratio", digits=3)),
    ("most common labeling (% of covered)", _optional("labeling_share", 100.0, 1)))


def table_rows(report: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    names = list(report["methods"])
    return ["measure", *names], [[label, *(fn(report["methods"][n]) for n in names)] for label, fn in ROWS]


def describe(report: dict[str, Any]) -> str:
    """One line naming the configuration: robots, obstacles, dynamics, episodes, seed, safety, inputs."""
    c = report["config"]
    w = c["world"]
    safety = c.get("safety")
    parts = [f"{w['robots']} robots", f"{w['obstacles']} obstacles", f"{w['dynamics']} dynamics",
             f"{c['episodes']} episodes", f"seed {c['seed']}",
             f"safety {safety} for every method" if safety else "each method's own safety mode"]
    if c.get("world_overrides"):
        parts.append(f"world {' '.join(c['world_overrides'])}")
    if c.get("scenario"):
        parts.append(f"scenarios from {c['scenario']}")
    if c.get("checkpoint"):
        parts.append(f"{c['checkpoint']['method']} from {c['checkpoint']['path']}")
    return ", ".join(parts)


def print_table(report: dict[str, Any]) -> None:
    """The report as a table on the terminal; redirected output gets the full table, no cell cut."""
    from rich.console import Console
    from rich.table import Table

    header, rows = table_rows(report)
    table = Table(title=describe(report), caption=TABLE_NOTE, caption_justify="left")
    for column in header:
        table.add_column(column, justify="left" if column == "measure" else "right", no_wrap=True)
    for row in rows:
        table.add_row(*row)
    console = Console() if sys.stdout.isatty() else Console(width=100_000, highlight=False)
    console.print(table)
    for method, reason in report["skipped"].items():
        console.print(f"skipped {method}: {reason}", markup=False)


def write_markdown(report: dict[str, Any], path: Path) -> None:
    header, rows = table_rows(report)
    lines = [f"Configuration: {describe(report)}.", "", TABLE_NOTE, "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    lines += [f"\nSkipped {m}: {r}" for m, r in report["skipped"].items()]
    path.write_text("\n".join(lines) + "\n")


def _rounded(value: Any, digits: int) -> Any:
    """``value`` rounded to ``digits`` decimals (floats), empty for None."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return round(value, digits) if isinstance(value, float) else value


def _significant(value: float | None, digits: int = 4) -> Any:
    return "" if value is None else float(f"{value:.{digits}g}")


CSV_COLUMNS = ("method", "robots", "obstacles", "dynamics", "safety", "episodes", "seed", "successes", "success_rate",
               "success_low", "success_high", "collisions", "collision_episodes", "ttg_mean", "ttg_low", "ttg_high",
               "ttg_count", "ttg_median", "ttg_p25", "ttg_p75", "projections_per_episode", "brakes_per_episode",
               "braked_share", "path_length", "planning_ms", "step_ms", "planning_failures")


def write_csv(report: dict[str, Any], path: Path) -> None:
    """One row per method with the configuration in every row; rates to 4 decimals, seconds and metres to 3."""
    c = report["config"]
    w = c["world"]
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_COLUMNS)
        for name, m in report["methods"].items():
            t, ti, si = m["time_to_goal"], m["time_to_goal_interval"], m["success_interval"]
            writer.writerow([name, w["robots"], w["obstacles"], w["dynamics"], m.get("safety"), m["episodes"],
                             c["seed"], m["successes"], _rounded(m["success_rate"], 4), _rounded(si["low"], 4),
                             _rounded(si["high"], 4), m["collisions"], m["collision_episodes"],
                             _rounded(t["mean"], 3), _rounded(ti["low"], 3), _rounded(ti["high"], 3), ti["count"],
                             _rounded(t["median"], 3), _rounded(t["p25"], 3), _rounded(t["p75"], 3),
                             _rounded(m["projections_per_episode"], 2), _rounded(m["brakes_per_episode"], 3),
                             _rounded(m["braked_share"], 5), _rounded(m["path_length"], 3),
                             _significant(m["planning_ms"]), _significant(m["step_ms"]), m["planning_failures"]])


# ---------------------------------------------------------------------------------------------- inputs


def read_scenarios(path: Path, obstacle_radius: float) -> Scenario:
    """Hand-written scenarios from a JSON/YAML file: one scenario (the mapping of ``Scenario.from_dict``), a list
    of them, or ``{"scenarios": [...]}``; all must have the same numbers of robots and obstacles."""
    import yaml

    suffix = path.suffix.lower()
    if suffix not in (".json", ".yaml", ".yml"):
        raise ValueError(f"--scenario {path}: expected a .json, .yaml or .yml file")
    try:
        text = path.read_text()
    except OSError as error:
        raise ValueError(f"--scenario {path}: cannot read it ({error.strerror})") from None
    try:
        data = json.loads(text) if suffix == ".json" else yaml.safe_load(text)
    except (ValueError, yaml.YAMLError) as error:
        raise ValueError(f"--scenario {path}: cannot parse it ({error})") from None
    if isinstance(data, dict) and "scenarios" in data:
        data = data["scenarios"]
    items = [data] if isinstance(data, dict) else data
    if not isinstance(items, list) or not items or not all(isinstance(item, dict) for item in items):
        raise ValueError(f"--scenario {path}: expected a scenario mapping, a non-empty list of them, or "
                         "{\"scenarios\": [...]}")
    scenarios = []
    for index, item in enumerate(items):
        try:
            scenarios.append(Scenario.from_dict(item, obstacle_radius))
        except ValueError as error:
            raise ValueError(f"--scenario {path}, scenario {index}: {error}") from None
    shapes = {(s.starts.shape[1], s.obstacle_centres.shape[1]) for s in scenarios}
    if len(shapes) > 1:
        raise ValueError(f"--scenario {path}: all scenarios must have the same numbers of robots and obstacles, "
                         f"got (robots, obstacles) = {sorted(shapes)}")
    return Scenario.concatenate(scenarios)


def _check_output(parser: argparse.ArgumentParser, flag: str, path: Path | None) -> None:
    if path is None:
        return
    if path.is_dir():
        parser.error(f"{flag} {path}: is a directory, give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        parser.error(f"{flag} {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        parser.error(f"{flag} {path}: not writable")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m evaluate.compare",
        description="Evaluate every method on the same seeded episodes and print the results side by side.")
    defaults = ",".join(DEFAULT_METHODS)
    parser.add_argument("--methods", default=None, help=(
        "Comma-separated methods to evaluate: registered names, names that installed packages register through "
        "the unlabeled_nav.methods entry points, or a user Policy class given as module:Class. "
        f"Default: {defaults}, or the checkpoint's method with --checkpoint or --run."))
    parser.add_argument("--robots", type=int, default=None, help=(
        f"Robots per episode. Default: {DEFAULT_WORLD.robots}, or the checkpoint's or scenario file's number."))
    parser.add_argument("--obstacles", type=int, default=None, help=(
        f"Obstacles per episode. Default: {DEFAULT_WORLD.obstacles}, or the checkpoint's or scenario file's number."))
    parser.add_argument("--dynamics", default=None, choices=sorted(DYNAMICS), help=(
        f"Robot dynamics model. Default: {DEFAULT_WORLD.dynamics}, or the checkpoint's."))
    parser.add_argument("--episodes", type=int, default=None, help=(
        "Episodes per method. Default: 500, or one per scenario with --scenario."))
    parser.add_argument("--seed", type=int, default=EVAL_SEED, help=(
        f"Evaluation seed; episode i uses scenario seed seed + i. Default: {EVAL_SEED}."))
    parser.add_argument("--workers", type=int, default=2, help=(
        "Worker processes; the results do not depend on the number. Default: 2."))
    parser.add_argument("--safety", default=None, choices=list(SAFETY_MODES), help=(
        "World safety mode for every method, overriding each method's own ("
        + ", ".join(f"{mode}: {SAFETY_HELP[mode]}" for mode in SAFETY_MODES if mode in SAFETY_HELP)
        + "). Default: each method's own."))
    parser.add_argument("--world", action="append", default=[], metavar="KEY=VALUE", help=(
        "Change a setting of the evaluation world for every method (repeatable): a dotted key into the world "
        "configuration (envs/config.py), e.g. velocity_obstacle.time_horizon=1.0 or collision_margin=0.02, the "
        "value read as YAML. Robots, obstacles, dynamics and the safety mode have their own options. "
        "Default: the world's defaults."))
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--checkpoint", type=Path, default=None, help=(
        "Checkpoint folder of your own trained model, evaluated for the one learned method in --methods instead "
        "of the shipped checkpoint. Default: the shipped checkpoints."))
    source.add_argument("--run", type=Path, default=None, help=(
        "Training run folder (python -m toolkit.train --out DIR) whose best checkpoint, else its latest, is "
        "evaluated like --checkpoint. Default: the shipped checkpoints."))
    parser.add_argument("--scenario", type=Path, default=None, help=(
        "JSON or YAML file of hand-written scenarios (one, a list, or a scenarios list), each run as one episode "
        "instead of the sampled ones. Default: sampled scenarios."))
    parser.add_argument("--json", type=Path, default=None, help="Write the full report as JSON to this file. "
                        "Default: no file.")
    parser.add_argument("--csv", type=Path, default=None, help="Write one CSV row per method to this file. "
                        "Default: no file.")
    parser.add_argument("--markdown", type=Path, default=None, help="Write the table as markdown to this file. "
                        "Default: no file.")
    parser.add_argument("--no-progress", action="store_true", help="Hide the progress bar. Default: shown.")
    return parser


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse and check every option before anything is evaluated (errors name the option)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    for flag in ("json", "csv", "markdown"):
        _check_output(parser, f"--{flag}", getattr(args, flag))
    for name in ("episodes", "workers", "robots"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1")
    if args.obstacles is not None and args.obstacles < 0:
        parser.error("--obstacles must be >= 0")

    # The checkpoint: its method and world structure are the defaults.
    args.checkpoint_info = None
    structure: dict[str, Any] = {}
    given = args.checkpoint if args.checkpoint is not None else args.run
    if given is not None:
        flag = "--checkpoint" if args.checkpoint is not None else "--run"
        if args.run is not None and not any((args.run / sub / "meta.json").is_file() for sub in ("best", "latest")):
            parser.error(f"--run {args.run}: not a training run folder (no best/ or latest/ checkpoint in it)")
        try:
            directory = resolve_checkpoint(given)
            meta = read_meta(directory)
        except (FileNotFoundError, CheckpointError) as error:
            parser.error(f"{flag}: {error}")
        structure = {k: v for k, v in (meta.get("world") or {}).items() if k in ("robots", "obstacles", "dynamics")}
        args.checkpoint_info = {"method": meta["method"], "path": str(directory), "flag": flag}

    if args.methods is None:
        args.methods = [args.checkpoint_info["method"]] if args.checkpoint_info else list(DEFAULT_METHODS)
    else:
        args.methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        if not args.methods:
            parser.error(f"--methods: name at least one method; valid: {available_methods()}, or module:Class")
    if len(set(args.methods)) != len(args.methods):
        parser.error(f"--methods: a method is listed twice ({args.methods})")
    classes = {}
    for method in args.methods:
        try:
            classes[method] = resolve_method(method)
        except MethodError as error:
            parser.error(str(error))
    if args.checkpoint_info is not None:
        info = args.checkpoint_info
        learned = [m for m in args.methods if accepts_checkpoint(classes[m])]
        if len(learned) != 1:
            parser.error(f"{info['flag']}: applies to exactly one learned method, --methods lists "
                         f"{len(learned)} ({', '.join(learned) or 'none'})")
        if learned[0] in available_methods() and learned[0] != info["method"]:
            parser.error(f"{info['flag']}: the checkpoint was trained for {info['method']!r}, not {learned[0]!r}")
        args.checkpoint_info = {"method": learned[0], "path": info["path"]}

    # The scenarios and the world.
    args.scenarios = None
    if args.scenario is not None:
        try:
            args.scenarios = read_scenarios(args.scenario, DEFAULT_WORLD.obstacle_radius)
        except ValueError as error:
            parser.error(str(error))
        robots, obstacles = args.scenarios.starts.shape[1], args.scenarios.obstacle_centres.shape[1]
        for flag, value, mine in (("--robots", args.robots, robots), ("--obstacles", args.obstacles, obstacles)):
            if value is not None and value != mine:
                parser.error(f"{flag} {value}: the scenarios in {args.scenario} have {mine}")
        if args.episodes is not None and args.episodes != len(args.scenarios):
            parser.error(f"--episodes {args.episodes}: {args.scenario} holds {len(args.scenarios)} scenarios, "
                         "one episode each (leave --episodes out)")
        structure.update(robots=robots, obstacles=obstacles)
    world = {"robots": DEFAULT_WORLD.robots, "obstacles": DEFAULT_WORLD.obstacles, "dynamics": DEFAULT_WORLD.dynamics}
    world.update(structure)
    world.update({k: getattr(args, k) for k in ("robots", "obstacles", "dynamics") if getattr(args, k) is not None})
    args.episodes = len(args.scenarios) if args.scenarios is not None else (args.episodes or 500)
    try:
        args.config = apply_world_overrides(WorldConfig(**world), args.world)
        if args.scenarios is None:  # every episode sampled here: a crowded request fails in one line, not in a worker
            args.scenarios = episode_scenarios(args.config, args.episodes, args.seed,
                                               f"--robots {args.config.robots} --obstacles {args.config.obstacles}")
        else:
            args.scenarios.validate(args.config)
    except ValueError as error:
        parser.error(str(error))
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    report = with_world_overrides(compare(
        args.methods, args.config, args.episodes, args.seed, args.workers, progress=not args.no_progress,
        safety=args.safety, checkpoint=args.checkpoint_info, scenarios=args.scenarios,
        scenario_file=None if args.scenario is None else str(args.scenario)), args.world)
    print_table(report)
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    if args.csv:
        write_csv(report, args.csv)
    if args.markdown:
        write_markdown(report, args.markdown)
    return report


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
