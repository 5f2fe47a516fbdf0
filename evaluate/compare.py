"""``python -m evaluate.compare``: every method on the same seeded episodes, side by side.

Episode ``i`` is fixed by ``(seed, i)`` alone (scenario and actuator noise, see
``toolkit/evaluation.py``), so results are identical whatever ``--workers`` is, and the episodes are
disjoint from every training stream. Learned methods load the shipped checkpoints
(``checkpoints/<method>/N<robots>_K<obstacles>_<dynamics>/``); a method that does not apply to the
configuration (CAPT with obstacles) or has no checkpoint for it is reported as skipped with the reason.

JSON shape (stable)::

    {"config": {...},
     "methods": {NAME: {"episodes", "success_rate", "collisions", "collision_episodes",
                        "time_to_goal": {"mean", "median", "p25", "p75"},
                        "projections_per_episode", "step_ms", "planning_ms", "path_length",
                        "planning_failures", "failure_reasons", "wall_time_s",
                        "per_episode": {"success": [bool, ...], "time_to_goal_s": [float | null, ...],
                                        "collisions": [int, ...]}}},
     "skipped": {NAME: REASON}}

Time to goal is over successful episodes only (success requires no collision, so for MARL this is
the paper's "collision-free runs only"). ``per_episode`` lists every episode in order (episode ``i`` has
scenario seed ``seed + i``): ``success``; ``time_to_goal_s``, the time (s) at which every goal was first
covered, ``null`` where the episode never covered them all (it is given for covered episodes with a
collision too: filter with ``success`` to get the times behind ``time_to_goal``); ``collisions``, the new
contacts before the episode ended.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from envs.config import WorldConfig
from envs.dynamics import DYNAMICS
from toolkit.evaluation import EVAL_SEED, EvaluationResult, evaluate, merge_results
from toolkit.methods import default_compare_methods
from toolkit.policy import available_policies, make_policy, policy_class

DEFAULT_METHODS = default_compare_methods()  # the table of methods (toolkit/methods.py)


def per_episode(result: EvaluationResult, dt: float) -> dict[str, list[Any]]:
    """Per-episode outcomes in episode order (JSON-ready); ``dt`` (s) is the world's step length.

    An episode stops at the step that first covers every goal, so its time to cover is ``steps * dt``.
    """
    times = np.where(result.covered, result.steps * dt, np.nan)
    return {"success": [bool(s) for s in result.success],
            "time_to_goal_s": [None if math.isnan(t) else float(t) for t in times],
            "collisions": [int(c) for c in result.collisions]}


def summarize(result: EvaluationResult, dt: float) -> dict[str, Any]:
    """The stable per-method record of the JSON output (``dt``: the world's step length, s)."""
    times = result.time_to_goal[result.success]

    def stat(fn: Any) -> float | None:
        return float(fn(times)) if times.size else None

    reasons: dict[str, int] = {}
    for reason in result.failures:
        if reason is not None:
            reasons[reason] = reasons.get(reason, 0) + 1
    return {
        "episodes": result.episodes,
        "success_rate": result.success_rate,
        "collisions": int(result.collisions.sum()),
        "collision_episodes": result.collision_episodes,
        "time_to_goal": {"mean": stat(np.mean), "median": stat(np.median),
                         "p25": stat(lambda t: np.percentile(t, 25)), "p75": stat(lambda t: np.percentile(t, 75))},
        "projections_per_episode": float(result.projections.mean()),
        "step_ms": 1e3 * result.step_time_s / max(1, int(result.steps.sum())),
        "planning_ms": 1e3 * float(result.planning_time_s.mean()),
        "path_length": float(result.path_length.mean()),
        "planning_failures": sum(reasons.values()),
        "failure_reasons": reasons,
        "wall_time_s": result.wall_time_s,
        "per_episode": per_episode(result, dt),
    }


def _run_shard(method: str, config_dict: dict[str, Any], first: int, count: int, seed: int) -> EvaluationResult:
    """One worker's share: episodes ``first .. first + count - 1`` of the evaluation ``seed``."""
    config = WorldConfig.from_dict(config_dict)
    policy = make_policy(method)
    return evaluate(policy, config, episodes=count, seed=seed, first_episode=first)


def run_method(method: str, config: WorldConfig, episodes: int, seed: int, workers: int) -> EvaluationResult:
    """All episodes of one method, split over ``workers`` processes (same result for any split)."""
    if workers <= 1:
        return _run_shard(method, config.to_dict(), 0, episodes, seed)
    bounds = np.linspace(0, episodes, workers + 1).astype(int)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(_run_shard, method, config.to_dict(), int(a), int(b - a), seed)
                   for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        return merge_results([f.result() for f in futures])


def compare(methods: list[str], config: WorldConfig, episodes: int, seed: int, workers: int,
            progress: bool = True) -> dict[str, Any]:
    """Evaluate ``methods`` on ``config``; returns the JSON-shaped report."""
    from tqdm import tqdm

    report: dict[str, Any] = {"config": {"world": config.to_dict(), "episodes": episodes, "seed": seed,
                                         "workers": workers, "methods": methods},
                              "methods": {}, "skipped": {}}
    for method in tqdm(methods, desc="compare", unit="method", disable=not progress):
        reason = policy_class(method).not_applicable(config)
        if reason is None:
            try:
                report["methods"][method] = summarize(run_method(method, config, episodes, seed, workers), config.dt)
            except FileNotFoundError as missing:  # no shipped checkpoint for this configuration
                reason = str(missing)
        if reason is not None:
            report["skipped"][method] = reason
    return report


def _fmt(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


ROWS = (("success", lambda m: _fmt(100 * m["success_rate"], 1) + "%"),
        ("collisions", lambda m: str(m["collisions"])),
        ("collision episodes", lambda m: str(m["collision_episodes"])),
        ("time to goal mean (s)", lambda m: _fmt(m["time_to_goal"]["mean"])),
        ("time to goal median (p25-p75) (s)", lambda m: f"{_fmt(m['time_to_goal']['median'])} "
                                                       f"({_fmt(m['time_to_goal']['p25'])}-{_fmt(m['time_to_goal']['p75'])})"),
        ("projections / episode", lambda m: _fmt(m["projections_per_episode"], 1)),
        ("path length (m)", lambda m: _fmt(m["path_length"])),
        ("planning (ms)", lambda m: _fmt(m["planning_ms"])),
        ("step (ms)", lambda m: _fmt(m["step_ms"], 3)),
        ("planning failures", lambda m: str(m["planning_failures"])))


def table_rows(report: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    names = list(report["methods"])
    return ["measure", *names], [[label, *(fn(report["methods"][n]) for n in names)] for label, fn in ROWS]


def print_table(report: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    c = report["config"]
    w = c["world"]
    header, rows = table_rows(report)
    table = Table(title=f"{w['robots']} robots, {w['obstacles']} obstacles, {w['dynamics']}, "
                        f"{c['episodes']} episodes (seed {c['seed']})")
    for column in header:
        table.add_column(column, justify="left" if column == "measure" else "right")
    for row in rows:
        table.add_row(*row)
    console = Console()
    console.print(table)
    for method, reason in report["skipped"].items():
        console.print(f"[yellow]skipped {method}[/]: {reason}")


def write_markdown(report: dict[str, Any], path: Path) -> None:
    header, rows = table_rows(report)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    lines += [f"\nSkipped {m}: {r}" for m, r in report["skipped"].items()]
    path.write_text("\n".join(lines) + "\n")


def write_csv(report: dict[str, Any], path: Path) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["method", "episodes", "success_rate", "collisions", "collision_episodes", "ttg_mean",
                         "ttg_median", "ttg_p25", "ttg_p75", "projections_per_episode", "path_length", "planning_ms",
                         "step_ms", "planning_failures"])
        for name, m in report["methods"].items():
            t = m["time_to_goal"]
            writer.writerow([name, m["episodes"], m["success_rate"], m["collisions"], m["collision_episodes"],
                             t["mean"], t["median"], t["p25"], t["p75"], m["projections_per_episode"],
                             m["path_length"], m["planning_ms"], m["step_ms"], m["planning_failures"]])


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m evaluate.compare", description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default=",".join(DEFAULT_METHODS),
                        help=f"comma-separated methods (default {','.join(DEFAULT_METHODS)})")
    parser.add_argument("--robots", type=int, default=3)
    parser.add_argument("--obstacles", type=int, default=3)
    parser.add_argument("--dynamics", default="holonomic", choices=sorted(DYNAMICS))
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=EVAL_SEED, help=f"evaluation seed (default {EVAL_SEED})")
    parser.add_argument("--workers", type=int, default=2, help="processes (results do not depend on it)")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--csv", type=Path)
    parser.add_argument("--markdown", type=Path)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    args.methods = [m for m in args.methods.split(",") if m]
    unknown = sorted(set(args.methods) - set(available_policies()))
    if unknown:
        parser.error(f"unknown method(s) {unknown}; valid: {available_policies()}")
    for name in ("episodes", "workers", "robots"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1")
    if args.obstacles < 0:
        parser.error("--obstacles must be >= 0")
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    config = WorldConfig(robots=args.robots, obstacles=args.obstacles, dynamics=args.dynamics)
    report = compare(args.methods, config, args.episodes, args.seed, args.workers, progress=not args.no_progress)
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
