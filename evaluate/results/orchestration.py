"""``python -m evaluate.results``: run the missing or stale comparisons (``--run``), draw the figures
(``--figures``), render ``docs/RESULTS.md``."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from datetime import date
from pathlib import Path

from evaluate.results.figures import draw_figures
from evaluate.results.loading import (EPISODES, RUN_CONFIGS, WORKERS, Results, ResultsError, checkpoint_hashes,
                                      compare_command, load_results, show, stale_reason)
from evaluate.results.rendering import render
from toolkit.checkpoint import machine_info
from toolkit.methods import ConfigKey, default_compare_methods

NOTES = Path("docs/results_notes.md")


def run_comparisons(results: Results, configs: list[ConfigKey], episodes: int, workers: int, force: bool,
                    progress: bool) -> list[Path]:
    """Run (through ``evaluate.compare.compare``) every configuration whose file is missing or stale, then the
    extra files of those configurations (reference rows, safety variants and the safety layer's settings changed with
    ``--world``, ``evaluate/results/reference.py``)."""
    from envs.config import WorldConfig
    from evaluate import compare as compare_module
    from evaluate.results.reference import extra_runs, extra_stale_reason
    from toolkit.evaluation import EVAL_SEED

    written = []
    for key in configs:
        path = results.results_dir / "compare" / f"{key.name}.json"
        reason = stale_reason(results.configs.get(key), key, results.checkpoints_dir, episodes)
        if reason is None and not force:
            print(f"{key.name}: current ({show(path)})")
            continue
        print(f"{key.name}: running ({reason or 'forced'})", flush=True)
        methods = list(default_compare_methods())  # compare loads the repository's own checkpoints
        report = compare_module.compare(methods, WorldConfig(robots=key.robots, obstacles=key.obstacles,
                                                             dynamics=key.dynamics),
                                        episodes, EVAL_SEED, workers, progress=progress)
        report["provenance"] = {"command": compare_command(key, path, episodes, workers),
                                "machine": machine_info(),
                                "checkpoints": checkpoint_hashes(results.checkpoints_dir, key)}
        written.append(_write_report(path, report))
    for run in extra_runs():
        if run.key not in configs:
            continue
        path = run.path(results.results_dir)
        reason = extra_stale_reason(run, results, episodes)
        if reason is None and not force:
            print(f"{path.stem}: current ({show(path)})")
            continue
        print(f"{path.stem}: running ({reason or 'forced'})", flush=True)
        world = compare_module.apply_world_overrides(
            WorldConfig(robots=run.key.robots, obstacles=run.key.obstacles, dynamics=run.key.dynamics), run.world)
        report = compare_module.with_world_overrides(compare_module.compare(
            list(run.methods), world, episodes, EVAL_SEED, workers, progress=progress,
            **({} if run.safety is None else {"safety": run.safety})), run.world)
        report["provenance"] = {"command": run.command(results.results_dir, episodes, workers),
                                "machine": machine_info(),
                                "checkpoints": {m: h for m, h in checkpoint_hashes(results.checkpoints_dir,
                                                                                   run.key).items()
                                                if m in run.methods}}
        written.append(_write_report(path, report))
    return written


def _write_report(path: Path, report: dict) -> Path:
    """Write ``report`` to ``path`` atomically (a temporary file, then ``os.replace``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(report, indent=2) + "\n")
    os.replace(tmp, path)
    return path


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m evaluate.results`` (every option's help names its default)."""
    parser = argparse.ArgumentParser(
        prog="python -m evaluate.results",
        description="Render docs/RESULTS.md from the comparison files, after running the missing or stale "
                    "comparisons (with --run) and drawing the figures (with --figures).")
    parser.add_argument("--results", type=Path, default=Path("results"), help=(
        "Results folder that holds the comparison files. Default: results."))
    parser.add_argument("--figures-dir", type=Path, default=Path("docs/figures"), help=(
        "Folder of the figures that the document shows and --figures draws. Default: docs/figures."))
    parser.add_argument("--checkpoints", type=Path, default=Path("checkpoints"), help=(
        "Folder of the shipped checkpoints that the document lists; --run always evaluates the repository's own. "
        "Default: checkpoints."))
    parser.add_argument("--notes", type=Path, default=NOTES, help=(
        f"Hand-written notes included verbatim. Default: {NOTES}."))
    parser.add_argument("--out", type=Path, default=Path("docs/RESULTS.md"), help=(
        "The document to write. Default: docs/RESULTS.md."))
    parser.add_argument("--run", action="store_true", help=(
        "First run the missing or stale comparisons. Default: run nothing, render the files there are."))
    parser.add_argument("--force", action="store_true", help=(
        "With --run, rerun every configuration, current or not. Default: only the missing or stale ones."))
    parser.add_argument("--configs", default=",".join(k.name for k in RUN_CONFIGS), help=(
        "With --run, the comma-separated configurations of the fixed list to run. Default: all of them."))
    parser.add_argument("--episodes", type=int, default=EPISODES, help=(
        f"Episodes per method. Default: {EPISODES}."))
    parser.add_argument("--workers", type=int, default=WORKERS, help=(
        f"Worker processes for --run; the results do not depend on the number. Default: {WORKERS}."))
    parser.add_argument("--figures", action="store_true", help=(
        "First draw the figures into --figures-dir. Default: use the figures already there."))
    parser.add_argument("--date", default=None, help=(
        "The generated-on date of the document, as YYYY-MM-DD. Default: today."))
    parser.add_argument("--no-progress", action="store_true", help="Hide the progress bars. Default: shown.")
    return parser


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse and check the options (errors name the option)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    known = {k.name: k for k in RUN_CONFIGS}
    wanted = [c for c in args.configs.split(",") if c]
    unknown = [c for c in wanted if c not in known]
    if unknown:
        parser.error(f"unknown configuration(s) {unknown}; valid: {list(known)}")
    args.configs = [known[c] for c in wanted]
    if args.episodes < 1 or args.workers < 1:
        parser.error("--episodes and --workers must be >= 1")
    if args.date is not None:
        try:
            date.fromisoformat(args.date)
        except ValueError:
            parser.error(f"--date: expected YYYY-MM-DD, got {args.date!r}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    defaults = parse_args([])
    options = [f"--{flag.replace('_', '-')} {shlex.quote(show(getattr(args, flag)))}"
               for flag in ("results", "figures_dir", "checkpoints", "notes", "out")
               if getattr(args, flag) != getattr(defaults, flag)]
    if args.episodes != EPISODES:
        options.append(f"--episodes {args.episodes}")
    render_command = " ".join(["python -m evaluate.results", *options])
    try:
        results = load_results(args.results, args.checkpoints)
        if args.run:
            if run_comparisons(results, args.configs, args.episodes, args.workers, args.force, not args.no_progress):
                results = load_results(args.results, args.checkpoints)
        failed = False
        if args.figures:
            args.figures_dir.mkdir(parents=True, exist_ok=True)
            for note in draw_figures(args.figures_dir, args.results):
                print(note)
                failed |= "FAILED" in note
        text = render(results, args.figures_dir, args.out, args.notes, args.date or date.today().isoformat(),
                      render_command, args.episodes)
    except ResultsError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    for key in RUN_CONFIGS:
        reason = stale_reason(results.configs.get(key), key, results.checkpoints_dir, args.episodes)
        if reason is not None:
            print(f"{key.name}: {reason}: "
                  f"{compare_command(key, args.results / 'compare' / f'{key.name}.json', args.episodes, args.workers)}")
    print(f"wrote {show(args.out)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
