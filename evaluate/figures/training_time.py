"""``python -m evaluate.figures.training_time --runs 'runs/*' --out DIR``: training time to convergence
against the number of robots.

Convergence rule, per run (``evaluate/figures/runs.py``): with ``best`` the run's best validation success
rate, the convergence time is the training wall time (minutes) of the first validation whose success rate
is at least ``fraction * best`` (``--fraction``, default 0.9, i.e. 90% of the run's own best). A run whose
best is below ``min_success`` (``--min-success``, default 0.5) never converged: it is drawn as a hollow
marker at its total training time (the wall time of its last validation) and listed as not converged, so
a run that peaked at 2% does not count as converged at 1.8%. ``--target 0.9`` uses an absolute rule instead:
the first validation with a success rate of at least 0.9. Times of a warm-started run include its
parents' (``parent.chain_wall_time_s`` in its ``config.yaml``): what the curriculum cost in all.

``training_time.png``: one panel per ``(dynamics, obstacles)``; per method, one point per run (seed) and
the mean over its converged runs at each robot count (line). ``training_time.csv``: one row per run
(``run, method, robots, obstacles, dynamics, seed, best_success_rate, threshold, converged,
convergence_minutes, total_minutes``).
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.lines import Line2D

from evaluate.figures.common import method_color, plt, save_figure
from evaluate.figures.runs import (COMMITTED_RUNS, EXPERIMENT_RECORDS, MissingInputs, TrainingRun, load_runs,
                                   seeds_of_recipe, training_records)

CSV_COLUMNS: tuple[str, ...] = ("run", "method", "robots", "obstacles", "dynamics", "seed", "best_success_rate",
                                "threshold", "converged", "convergence_minutes", "total_minutes")


def document_argv(results_dir: Path) -> list[str]:
    """``evaluate.results --figures``: the recorded full-budget runs of N = 3, 4, 5 (K = 3, holonomic), each with
    the other seeds of its recipe in ``results/experiments`` (``runs.seeds_of_recipe``), time to a 90%
    validation success rate (the project's target; warm-started runs with their parents' time). The extra
    training-curve seeds (short fixed-length runs from ``runs/curves/``, ``results/README.md``) are not budget
    runs and are left out."""
    records = sorted(path for path in training_records(results_dir).glob("*_K3_holonomic_s*")
                     if (path / "evaluations.csv").is_file() and not _curve_seed(path))
    if not records:
        raise MissingInputs(f"needs K = 3 holonomic run records in {training_records(results_dir)}")
    experiments = [Path(results_dir) / EXPERIMENT_RECORDS]
    runs = dict.fromkeys(path for record in records for path in seeds_of_recipe(record, experiments))
    return ["--runs", *map(str, runs), "--target", "0.9"]


def _curve_seed(record: Path) -> bool:
    """Whether a run record is one of the extra training-curve seeds (its command wrote to ``runs/curves/``)."""
    command = record / "command.txt"
    return command.is_file() and "runs/curves/" in command.read_text()


_TOLERANCE = 1e-9  # success rates are ratios of episode counts: 0.9 * 0.9 must count as reaching 0.81


@dataclass(frozen=True)
class Convergence:
    """A run's convergence under the rule of the module docstring (times in minutes)."""

    run: TrainingRun
    best_success_rate: float
    threshold: float  # success rate to reach, fraction * best
    converged: bool
    convergence_minutes: float | None  # None when not converged
    total_minutes: float  # wall time of the last validation

    def row(self) -> dict[str, object]:
        r = self.run
        return {"run": str(r.path), "method": r.method, "robots": r.robots, "obstacles": r.obstacles,
                "dynamics": r.dynamics, "seed": r.seed, "best_success_rate": self.best_success_rate,
                "threshold": self.threshold, "converged": self.converged,
                "convergence_minutes": "" if self.convergence_minutes is None else self.convergence_minutes,
                "total_minutes": self.total_minutes}


def convergence(run: TrainingRun, fraction: float = 0.9, min_success: float = 0.5,
                target: float | None = None) -> Convergence:
    """When ``run`` first reached ``fraction`` of its best validation success rate (if that best is at
    least ``min_success``), or, with ``target``, when it first reached that absolute success rate."""
    if target is not None:
        if not 0.0 < target <= 1.0:
            raise ValueError(f"target: must be in (0, 1], got {target}")
        fraction, min_success = 1.0, target
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction: must be in (0, 1], got {fraction}")
    if not 0.0 <= min_success <= 1.0:
        raise ValueError(f"min_success: must be in [0, 1], got {min_success}")
    if run.steps.size == 0:
        raise ValueError(f"{run.path}: no validation rows")
    best = float(run.success_rate.max())
    threshold = fraction * best if target is None else target
    total = float(run.wall_time_s[-1]) / 60.0
    if best <= 0.0 or best < min_success:
        return Convergence(run, best, threshold, False, None, total)
    first = int(np.argmax(run.success_rate >= threshold - _TOLERANCE))
    return Convergence(run, best, threshold, True, float(run.wall_time_s[first]) / 60.0, total)


def plot(path: Path, results: Sequence[Convergence]) -> Path:
    """One panel per ``(dynamics, obstacles)``: minutes against robots, per method (see the module docstring)."""
    panels = sorted({(c.run.dynamics, c.run.obstacles) for c in results})
    methods = sorted({c.run.method for c in results})
    figure, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.8), squeeze=False)
    dodge = 0.06  # robots-axis offset between methods, so their points do not overlap
    for ax, (dynamics, obstacles) in zip(axes[0], panels):
        mine = [c for c in results if (c.run.dynamics, c.run.obstacles) == (dynamics, obstacles)]
        handles = []
        for index, method in enumerate(methods):
            runs = [c for c in mine if c.run.method == method]
            if not runs:
                continue
            colour = method_color(method)
            offset = (index - (len(methods) - 1) / 2) * dodge
            done = [c for c in runs if c.converged]
            never = [c for c in runs if not c.converged]
            ax.scatter([c.run.robots + offset for c in done], [c.convergence_minutes for c in done], color=colour,
                       s=22, alpha=0.7, zorder=3)
            ax.scatter([c.run.robots + offset for c in never], [c.total_minutes for c in never], facecolors="none",
                       edgecolors=colour, s=40, lw=1.4, zorder=3)
            robots = sorted({c.run.robots for c in done})
            means = [float(np.mean([c.convergence_minutes for c in done if c.run.robots == n])) for n in robots]
            ax.plot(np.array(robots, dtype=float) + offset, means, color=colour, lw=1.8, marker="D", ms=5, zorder=4)
            handles.append(Line2D([], [], color=colour, marker="D", ms=5,
                                  label=f"{method} ({len(runs)} run{'s' if len(runs) != 1 else ''}; mean of converged)"))
        if any(not c.converged for c in mine):
            handles.append(Line2D([], [], ls="none", marker="o", mfc="none", mec="k", ms=7,
                                  label="did not converge (total time)"))
        robot_counts = sorted({c.run.robots for c in mine})
        ax.set_xticks(robot_counts)
        ax.set_xlim(robot_counts[0] - 0.5, robot_counts[-1] + 0.5)
        highest = max(c.convergence_minutes if c.converged else c.total_minutes for c in mine)
        ax.set_ylim(0, 1.9 * highest or 1.0)  # head room for the legend
        ax.set(title=f"{dynamics}, {obstacles} obstacle{'s' if obstacles != 1 else ''}", xlabel="robots",
               ylabel="training time to convergence (min)")
        ax.grid(alpha=0.3)
        ax.legend(handles=handles, fontsize=7, loc="upper left")
    return save_figure(figure, path)


def write_table(path: Path, results: Sequence[Convergence]) -> Path:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(c.row() for c in results)
    return path


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m evaluate.figures.training_time`` (every option's help names its default)."""
    parser = argparse.ArgumentParser(
        prog="python -m evaluate.figures.training_time",
        description="Draw the training time to convergence of training runs against the number of robots.")
    parser.add_argument("--runs", nargs="+", default=[COMMITTED_RUNS], help=(
        "Run folders, folders of runs or glob patterns (quote them). "
        f"Default: {COMMITTED_RUNS}, the committed run records."))
    parser.add_argument("--fraction", type=float, default=0.9, help=(
        "A run has converged at its first validation with at least this fraction of its best validation success "
        "rate. Default: 0.9."))
    parser.add_argument("--min-success", type=float, default=0.5, help=(
        "A run whose best validation success rate is below this never converged. Default: 0.5."))
    parser.add_argument("--target", type=float, default=None, help=(
        "Instead of the relative rule, a run has converged when its validation success rate first reaches this "
        "absolute value, e.g. 0.9. Default: none, the relative rule."))
    parser.add_argument("--out", type=Path, default=Path("docs/figures"), help=(
        "Output folder of the figure and its table. Default: docs/figures."))
    return parser


def main(argv: Sequence[str] | None = None) -> list[Path]:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.target is not None and not 0.0 < args.target <= 1.0:
        parser.error(f"--target must be in (0, 1], got {args.target}")
    if not 0.0 < args.fraction <= 1.0:
        parser.error(f"--fraction must be in (0, 1], got {args.fraction}")
    if not 0.0 <= args.min_success <= 1.0:
        parser.error(f"--min-success must be in [0, 1], got {args.min_success}")
    try:
        runs = load_runs(args.runs)
    except ValueError as error:
        parser.error(str(error))
    results = sorted((convergence(r, args.fraction, args.min_success, args.target) for r in runs),
                     key=lambda c: (c.run.dynamics, c.run.obstacles, c.run.method, c.run.robots, c.run.seed, str(c.run.path)))
    args.out.mkdir(parents=True, exist_ok=True)
    paths = [plot(args.out / "training_time.png", results), write_table(args.out / "training_time.csv", results)]
    for path in paths:
        print(path)
    return paths


if __name__ == "__main__":
    main()
