"""``python -m evaluate.figures.training_curves --runs 'runs/*' --out DIR``: validation curves of training
runs, mean +/- std over seeds (the paper's MARL+RVO vs C-PPO training figure).

Runs (``evaluate/figures/runs.py``) are grouped by ``(robots, obstacles, dynamics)`` and method. For each
``(dynamics, robots)`` two PNGs, one panel per obstacle count and one line per method:

- ``training_success_<dynamics>_N<robots>.png``: validation success rate against environment steps;
- ``training_return_<dynamics>_N<robots>.png``: validation mean team return against environment steps.

Lines are the mean over the method's runs on the union of their validation steps (each run linearly
interpolated inside its own step range, not extrapolated), bands +/- the population std. A figure never
claims more seeds than reach a point: the line is solid and banded only where every run of the method
reaches, dashed without a band where fewer do, and the legend says how many seeds reach how far
("marl-rvo (seeds: 3 to 1M, 1 to 8.6M)"; "(3 seeds)" when all cover the whole curve).
``training_curves.csv`` holds the plotted values (columns ``robots, obstacles, dynamics, method, metric,
step, mean, std, runs``; ``runs``: the seeds averaged at that step).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
from pathlib import Path
from typing import Sequence

import numpy as np

from evaluate.figures.common import method_color, plt, save_figure
from evaluate.figures.runs import COMMITTED_RUNS, Structure, TrainingRun, group_runs, load_runs, mean_std, training_records

METRICS: dict[str, tuple[str, str]] = {"success_rate": ("success", "validation success rate"),
                                       "mean_return": ("return", "validation mean return")}
CSV_COLUMNS: tuple[str, ...] = ("robots", "obstacles", "dynamics", "method", "metric", "step", "mean", "std", "runs")
CURVE_STEPS = 10_000_000  # docs/RESULTS.md: past the paper sweep's MADDPG budget (8M; C-PPO 3M), so its trials show whole


def document_argv(results_dir: Path) -> list[str]:
    """``evaluate.results --figures``: every committed run record, cut at the budget the seeds share."""
    return ["--runs", str(training_records(results_dir) / "*"), "--max-steps", str(CURVE_STEPS)]


def curve_table(groups: dict[Structure, dict[str, list[TrainingRun]]]) -> list[dict[str, object]]:
    """The plotted values: one row per ``(structure, method, metric, step)`` with mean, std and run count."""
    rows: list[dict[str, object]] = []
    for (robots, obstacles, dynamics), methods in groups.items():
        for method, runs in methods.items():
            for metric in METRICS:
                steps, mean, std, count = mean_std([(r.steps, getattr(r, metric)) for r in runs])
                rows += [{"robots": robots, "obstacles": obstacles, "dynamics": dynamics, "method": method,
                          "metric": metric, "step": int(s), "mean": float(m), "std": float(d), "runs": int(n)}
                         for s, m, d, n in zip(steps, mean, std, count)]
    return rows


def plot_metric(path: Path, rows: list[dict[str, object]], groups: dict[Structure, dict[str, list[TrainingRun]]],
                robots: int, dynamics: str, metric: str) -> Path:
    """One panel per obstacle count of ``(robots, dynamics)``: mean +/- std of ``metric`` per method."""
    obstacle_counts = sorted(k for n, k, d in groups if (n, d) == (robots, dynamics))
    figure, axes = plt.subplots(1, len(obstacle_counts), figsize=(max(5.5, 4.4 * len(obstacle_counts)), 3.8), squeeze=False,
                                sharey=metric == "success_rate")
    for ax, obstacles in zip(axes[0], obstacle_counts):
        for method, runs in groups[(robots, obstacles, dynamics)].items():
            mine = [r for r in rows if (r["robots"], r["obstacles"], r["dynamics"], r["method"], r["metric"])
                    == (robots, obstacles, dynamics, method, metric)]
            transitions = np.array([r["step"] for r in mine], dtype=float)
            steps = transitions / 1e6
            mean = np.array([r["mean"] for r in mine], dtype=float)
            std = np.array([r["std"] for r in mine], dtype=float)
            low, high = mean - std, mean + std
            if metric == "success_rate":
                low, high = np.clip(low, 0.0, 1.0), np.clip(high, 0.0, 1.0)
            count = np.array([r["runs"] for r in mine], dtype=int)
            full = count == len(runs)  # every seed reaches these steps: the only ones with a band
            colour = method_color(method)
            label = seed_label(method, len(runs), transitions, count)
            marker = "." if steps.size < 3 else None
            if not full.all():  # fewer seeds: dashed, no band (the solid line below covers the full part)
                ax.plot(steps, mean, color=colour, lw=1.1, ls=(0, (3, 2)), label=None if full.any() else label,
                        marker=marker)
            if full.any():
                ax.plot(steps, np.where(full, mean, np.nan), color=colour, lw=1.8, label=label, marker=marker)
                ax.fill_between(steps, low, high, where=full, color=colour, alpha=0.2, lw=0)
        ax.set(title=f"{obstacles} obstacle{'s' if obstacles != 1 else ''}", xlabel="environment steps (millions)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[0][0].set_ylabel(METRICS[metric][1])
    if metric == "success_rate":
        axes[0][0].set_ylim(-0.02, 1.02)
    figure.suptitle(f"{robots} robots, {dynamics}: mean +/- std over seeds (dashed, no band: not every seed "
                    "reaches)", fontsize=10)
    return save_figure(figure, path)


def seed_segments(steps: np.ndarray, count: np.ndarray) -> list[tuple[int, float, float]]:
    """Stretches of a curve averaged over the same number of seeds: ``(seeds, first step, last step)``.

    ``steps (S,)`` sorted, ``count (S,)`` the seeds averaged at each step (``mean_std``).
    """
    segments: list[tuple[int, float, float]] = []
    for step, n in zip(np.asarray(steps, dtype=float), np.asarray(count, dtype=int)):
        if segments and segments[-1][0] == n:
            segments[-1] = (int(n), segments[-1][1], float(step))
        else:
            segments.append((int(n), float(step), float(step)))
    return segments


def seed_label(method: str, seeds: int, steps: np.ndarray, count: np.ndarray) -> str:
    """The legend entry of a method's curve: ``"marl-rvo (3 seeds)"`` when every seed covers every step, else
    how many seeds reach how far, ``"marl-rvo (seeds: 3 to 1M, 1 to 8.6M)"`` (steps in transitions)."""
    segments = seed_segments(steps, count)
    if all(n == seeds for n, _, _ in segments):
        return f"{method} ({seeds} seed{'s' if seeds != 1 else ''})"
    return f"{method} (seeds: " + ", ".join(f"{n} to {last / 1e6:.3g}M" for n, _, last in segments) + ")"


def truncated(run: TrainingRun, max_steps: int) -> TrainingRun:
    """``run`` with its validations after ``max_steps`` environment steps dropped."""
    keep = run.steps <= max_steps
    return dataclasses.replace(run, steps=run.steps[keep], wall_time_s=run.wall_time_s[keep],
                               success_rate=run.success_rate[keep], mean_return=run.mean_return[keep])


def write_table(path: Path, rows: list[dict[str, object]]) -> Path:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    return path


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m evaluate.figures.training_curves`` (every option's help names its default)."""
    parser = argparse.ArgumentParser(
        prog="python -m evaluate.figures.training_curves",
        description="Draw the validation curves of training runs, the mean and std over seeds (the paper's "
                    "MARL+RVO against C-PPO training figure).")
    parser.add_argument("--runs", nargs="+", default=[COMMITTED_RUNS], help=(
        "Run folders, folders of runs or glob patterns (quote them). "
        f"Default: {COMMITTED_RUNS}, the committed run records."))
    parser.add_argument("--max-steps", type=int, default=None, help=(
        "Cut every run at this many environment steps, a common range when seeds ran for different budgets. "
        "Default: no cut."))
    parser.add_argument("--out", type=Path, default=Path("docs/figures"), help=(
        "Output folder of the figures and their table. Default: docs/figures."))
    return parser


def main(argv: Sequence[str] | None = None) -> list[Path]:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.max_steps is not None and args.max_steps < 1:
        parser.error("--max-steps must be >= 1")
    try:
        runs = load_runs(args.runs)
        if args.max_steps is not None:
            runs = [truncated(run, args.max_steps) for run in runs]
        groups = group_runs([run for run in runs if run.steps.size])
    except ValueError as error:
        parser.error(str(error))
    args.out.mkdir(parents=True, exist_ok=True)
    rows = curve_table(groups)
    paths = []
    for robots, dynamics in sorted({(n, d) for n, _, d in groups}):
        for metric, (short, _) in METRICS.items():
            paths.append(plot_metric(args.out / f"training_{short}_{dynamics}_N{robots}.png", rows, groups,
                                     robots, dynamics, metric))
    paths.append(write_table(args.out / "training_curves.csv", rows))
    for path in paths:
        print(path)
    return paths


if __name__ == "__main__":
    main()
