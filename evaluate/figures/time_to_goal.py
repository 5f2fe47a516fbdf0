"""``python -m evaluate.figures.time_to_goal --out DIR``: time to goal of every method over the seeded
evaluation episodes, for several obstacle counts (box plots side by side, the paper's time-to-goal figure).

Input: ``--inputs`` JSON reports of ``python -m evaluate.compare --json`` (with their ``per_episode`` block),
all for the same robots and dynamics; or, with no ``--inputs``, this command runs ``evaluate.compare`` for
each ``--obstacles`` count (``--robots``, ``--dynamics``, ``--episodes``, ``--methods``, ``--seed``) and keeps
its reports as ``compare_N<robots>_K<obstacles>_<dynamics>.json`` in DIR. Methods without a checkpoint for a
configuration, or that do not apply to it (CAPT with obstacles), are skipped, as in compare.

Each box is over the method's successful episodes (success requires every goal covered without a single
collision, so MARL's box is over its collision-free runs only, as in the paper) and is annotated with
the success rate. ``time_to_goal.png`` is the figure; ``time_to_goal.csv`` the plotted statistics
(``robots, obstacles, dynamics, method, episodes, successes, success_rate, mean, median, p25, p75``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from matplotlib.patches import Patch

from envs.config import WorldConfig
from envs.dynamics import DYNAMICS
from evaluate.compare import DEFAULT_METHODS, compare
from evaluate.figures.common import MissingInputs, method_color, plt, save_figure
from toolkit.evaluation import EVAL_SEED
from toolkit.methods import ConfigKey, ordered
from toolkit.policy import available_policies

Table = dict[int, dict[str, dict[str, Any]]]  # obstacles -> method -> compare record
CSV_COLUMNS: tuple[str, ...] = ("robots", "obstacles", "dynamics", "method", "episodes", "successes", "success_rate",
                                "mean", "median", "p25", "p75")


def load_report(path: Path) -> dict[str, Any]:
    """A compare JSON report from ``path`` (``ValueError`` naming the problem if it is not one)."""
    try:
        report = json.loads(Path(path).read_text())
    except OSError as error:
        raise ValueError(f"{path}: cannot read ({error.strerror or error})") from None
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: not JSON ({error})") from None
    config = report.get("config") if isinstance(report, dict) else None
    world = config.get("world") if isinstance(config, dict) else None
    if not isinstance(world, dict) or not {"robots", "obstacles", "dynamics"} <= set(world) \
            or not isinstance(report.get("methods"), dict):
        raise ValueError(f"{path}: not a report of python -m evaluate.compare --json (no methods or config.world)")
    return report


def document_argv(results_dir: Path) -> list[str]:
    """``evaluate.results --figures``: the committed comparisons N = 3, K = 2, 3, 4 (holonomic) whose every method
    has ``per_episode`` outcomes, so that the figure runs no evaluation of its own."""
    inputs = []
    for obstacles in (2, 3, 4):
        path = Path(results_dir) / "compare" / f"{ConfigKey(3, obstacles, 'holonomic').name}.json"
        if path.is_file():
            methods = load_report(path)["methods"]
            if methods and all(isinstance(record.get("per_episode"), dict) for record in methods.values()):
                inputs.append(str(path))
    if not inputs:
        raise MissingInputs("needs results/compare/N3_K{2,3,4}_holonomic.json with per_episode outcomes "
                            "(python -m evaluate.results --run)")
    return ["--inputs", *inputs, "--no-progress"]


def success_times(record: dict[str, Any], source: str = "report") -> np.ndarray:
    """Times to goal (s) of the successful episodes of one method record, ``(S,)`` in episode order."""
    if "per_episode" not in record:
        raise ValueError(f"{source}: no per_episode block; rerun python -m evaluate.compare --json with this version")
    episodes = record["per_episode"]
    return np.array([t for t, won in zip(episodes["time_to_goal_s"], episodes["success"]) if won], dtype=float)


def collect(reports: Sequence[tuple[str, dict[str, Any]]]) -> tuple[Table, int, str]:
    """Records by obstacle count and method from ``(source, report)`` pairs; returns ``(table, robots, dynamics)``.

    Raises ``ValueError`` for reports of different robots or dynamics, for a method given twice for one
    obstacle count, and when no report holds any method.
    """
    table: Table = {}
    structures = {(r["config"]["world"]["robots"], r["config"]["world"]["dynamics"]) for _, r in reports}
    if len(structures) != 1:
        raise ValueError(f"inputs mix (robots, dynamics) = {sorted(structures)}; give reports of one configuration")
    for source, report in reports:
        obstacles = int(report["config"]["world"]["obstacles"])
        for method, record in report["methods"].items():
            success_times(record, source)  # checks the per-episode block is there
            if method in table.get(obstacles, {}):
                raise ValueError(f"{source}: {method} with {obstacles} obstacles is already in another input")
            table.setdefault(obstacles, {})[method] = record
    if not table:
        raise ValueError("inputs: no method was evaluated in any report (all skipped?)")
    (robots, dynamics), = structures
    return dict(sorted(table.items())), int(robots), str(dynamics)


def method_order(table: Table) -> list[str]:
    """Methods present in ``table``: the table of methods' order first, then any other in name order."""
    return ordered({m for records in table.values() for m in records})


def statistics(table: Table, robots: int, dynamics: str) -> list[dict[str, Any]]:
    """The CSV rows: per obstacle count and method, the success rate and compare's time-to-goal statistics (s)."""
    rows = []
    for obstacles, records in table.items():
        for method in method_order(table):
            if method not in records:
                continue
            record = records[method]
            rows.append({"robots": robots, "obstacles": obstacles, "dynamics": dynamics, "method": method,
                         "episodes": record["episodes"], "successes": int(success_times(record).size),
                         "success_rate": record["success_rate"], **record["time_to_goal"]})
    return rows


def plot(path: Path, table: Table, robots: int, dynamics: str) -> Path:
    """Box plots of the successful episodes' times, grouped by obstacle count, one box per method."""
    methods = method_order(table)
    width = 0.8 / len(methods)
    figure, ax = plt.subplots(figsize=(max(6.0, 1.2 + 0.55 * len(methods) * len(table)), 4.2))
    top = max((float(success_times(r).max()) for records in table.values() for r in records.values()
               if success_times(r).size), default=1.0)
    for group, (obstacles, records) in enumerate(table.items()):
        for index, method in enumerate(methods):
            position = group + (index - (len(methods) - 1) / 2) * width
            if method not in records:  # skipped for this obstacle count (no checkpoint, not applicable)
                ax.text(position, 0.02 * top, "n/a", ha="center", va="bottom", fontsize=7, color="grey")
                continue
            times = success_times(records[method])
            if times.size:
                box = ax.boxplot([times], positions=[position], widths=0.85 * width, patch_artist=True,
                                 flierprops={"markersize": 2.5, "alpha": 0.5}, medianprops={"color": "k"})
                box["boxes"][0].set(facecolor=method_color(method), alpha=0.75)
            label_y = float(times.max()) if times.size else 0.0
            ax.text(position, label_y + 0.03 * top, f"{100 * records[method]['success_rate']:.0f}%", ha="center",
                    va="bottom", fontsize=7, rotation=90 if len(methods) > 4 else 0)
    episodes = sorted({r["episodes"] for records in table.values() for r in records.values()})
    ax.set_xticks(range(len(table)), [f"{k} obstacle{'s' if k != 1 else ''}" for k in table])
    ax.set_xlim(-0.6, len(table) - 0.4)
    ax.set_ylim(0, 1.18 * top)
    ax.set(ylabel="time to goal (s), successful episodes",
           title=f"{robots} robots, {dynamics}, {'/'.join(map(str, episodes))} episodes per method")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(handles=[Patch(facecolor=method_color(m), alpha=0.75, label=m) for m in methods], fontsize=8,
              loc="upper left", ncol=min(len(methods), 6), title="above each box: success rate", title_fontsize=7)
    return save_figure(figure, path)


def write_table(path: Path, rows: list[dict[str, Any]]) -> Path:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in rows)
    return path


def run_compare(args: argparse.Namespace) -> list[tuple[str, dict[str, Any]]]:
    """Run ``evaluate.compare`` for each obstacle count; writes each report into ``args.out``."""
    reports = []
    for obstacles in args.obstacles:
        config = WorldConfig(robots=args.robots, obstacles=obstacles, dynamics=args.dynamics)
        report = compare(args.methods, config, args.episodes, args.seed, args.workers, progress=not args.no_progress)
        path = args.out / f"compare_{ConfigKey.of(config).name}.json"
        path.write_text(json.dumps(report, indent=2))
        for method, reason in report["skipped"].items():
            print(f"skipped {method} with {obstacles} obstacles: {reason}", file=sys.stderr)
        reports.append((str(path), report))
    return reports


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m evaluate.figures.time_to_goal`` (every option's help names its default)."""
    parser = argparse.ArgumentParser(
        prog="python -m evaluate.figures.time_to_goal",
        description="Draw the time to goal of every method over the seeded evaluation episodes, one group of box "
                    "plots per obstacle count (the paper's time-to-goal figure), from comparison reports or from "
                    "comparisons run here.")
    parser.add_argument("--inputs", nargs="+", type=Path, default=None, help=(
        "JSON reports of python -m evaluate.compare --json, all for the same robots and dynamics. Default: none, "
        "run the comparisons here with the options below."))
    parser.add_argument("--obstacles", default="2,3,4", help=(
        "Comma-separated obstacle counts, one comparison each. Default: 2,3,4."))
    parser.add_argument("--robots", type=int, default=3, help="Robots per episode. Default: 3.")
    parser.add_argument("--dynamics", default="holonomic", choices=sorted(DYNAMICS), help=(
        "Robot dynamics model. Default: holonomic."))
    parser.add_argument("--episodes", type=int, default=500, help="Episodes per method and obstacle count. "
                        "Default: 500.")
    parser.add_argument("--methods", default=",".join(DEFAULT_METHODS), help=(
        "Comma-separated methods; those without a checkpoint for a configuration, or that do not apply to it, "
        f"are skipped. Default: {','.join(DEFAULT_METHODS)}."))
    parser.add_argument("--seed", type=int, default=EVAL_SEED, help=(
        f"Evaluation seed; episode i uses scenario seed seed + i. Default: {EVAL_SEED}."))
    parser.add_argument("--workers", type=int, default=2, help=(
        "Worker processes; the results do not depend on the number. Default: 2."))
    parser.add_argument("--out", type=Path, default=Path("docs/figures"), help=(
        "Output folder of the figure, its table and the comparison reports run here. Default: docs/figures."))
    parser.add_argument("--no-progress", action="store_true", help="Hide the progress bar. Default: shown.")
    return parser


def parse_args(argv: Sequence[str] | None) -> tuple[argparse.ArgumentParser, argparse.Namespace]:
    """The parser and the checked options (errors name the option)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.obstacles = sorted({int(k) for k in args.obstacles.split(",") if k.strip()})
    except ValueError:
        parser.error(f"--obstacles: expected comma-separated integers, got {args.obstacles!r}")
    if not args.obstacles or min(args.obstacles) < 0:
        parser.error("--obstacles: need at least one count, all >= 0")
    args.methods = [m for m in args.methods.split(",") if m]
    unknown = sorted(set(args.methods) - set(available_policies()))
    if unknown:
        parser.error(f"unknown method(s) {unknown}; valid: {available_policies()}")
    if not args.methods:
        parser.error("--methods: name at least one method")
    for name in ("episodes", "workers", "robots"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1")
    return parser, args


def main(argv: Sequence[str] | None = None) -> list[Path]:
    parser, args = parse_args(argv)
    try:
        if args.inputs:
            reports = [(str(path), load_report(path)) for path in args.inputs]
        else:
            args.out.mkdir(parents=True, exist_ok=True)
            reports = run_compare(args)
        table, robots, dynamics = collect(reports)
    except ValueError as error:
        parser.error(str(error))
    args.out.mkdir(parents=True, exist_ok=True)
    paths = [plot(args.out / "time_to_goal.png", table, robots, dynamics),
             write_table(args.out / "time_to_goal.csv", statistics(table, robots, dynamics))]
    for path in paths:
        print(path)
    return paths


if __name__ == "__main__":
    main()
