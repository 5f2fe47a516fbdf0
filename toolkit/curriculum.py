"""A curriculum over team sizes and obstacle counts: training stages one after another under one wall-time
budget, each warm-started from the previous stage's best checkpoint (the paper's future work, Sec. V-A).

    python -m toolkit.curriculum METHOD --stage N:K[:STOP] [--stage N:K[:STOP] ...] --budget MINUTES --out DIR
        [--dynamics DYNAMICS] [--seed S] [--timesteps T] [--set KEY=VALUE ...] [--stage-set I:KEY=VALUE ...]
        [--no-progress]

Stage ``i`` is one ``python -m toolkit.train`` run in ``DIR/stage<i>_N<N>_K<K>`` with ``--time-limit`` the
budget left, ``--stop-at-success STOP`` where the stage names one (the stage ends at its first validation at
or above ``STOP``), the common ``--set`` overrides and its own ``--stage-set i:...`` ones, and, from the
second stage on, ``--init-from`` the previous stage's ``best/`` (a smaller team's MLPs are widened,
``toolkit/widen.py``). The budget counts the whole chain: a stage gets the budget minus its parent's
``chain_wall_time_s``, the wall time the warm-start checkpoint cost from scratch. The chain ends after the
last stage or when less than ``MIN_STAGE_MINUTES`` are left. ``DIR/curriculum.json`` records every stage's
command, whether it stopped at its threshold, its best validation and its chain wall time.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from envs.dynamics import DYNAMICS
from toolkit import train
from toolkit.checkpoint import atomic_write_text, json_safe, read_meta
from toolkit.methods import trainable_methods

MIN_STAGE_MINUTES = 0.5  # a stage with less budget left than this is not started


@dataclass(frozen=True)
class Stage:
    """One stage: team size ``robots``, ``obstacles``, and the validation success rate that ends it early."""

    robots: int
    obstacles: int
    stop_at_success: float | None = None

    @classmethod
    def parse(cls, text: str) -> "Stage":
        """``"N:K"`` or ``"N:K:STOP"``, e.g. ``"3:3:0.9"``."""
        parts = text.split(":")
        try:
            if len(parts) not in (2, 3):
                raise ValueError
            stage = cls(int(parts[0]), int(parts[1]), float(parts[2]) if len(parts) == 3 else None)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--stage {text!r}: expected N:K or N:K:STOP, e.g. 3:3:0.9") from None
        if stage.robots < 1 or stage.obstacles < 0:
            raise argparse.ArgumentTypeError(f"--stage {text!r}: needs N >= 1 robots and K >= 0 obstacles")
        if stage.stop_at_success is not None and not 0.0 <= stage.stop_at_success <= 1.0:
            raise argparse.ArgumentTypeError(f"--stage {text!r}: STOP must be a success rate in [0, 1]")
        return stage

    @property
    def name(self) -> str:
        return f"N{self.robots}_K{self.obstacles}"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m toolkit.curriculum",
        description="Train a learned method through stages of growing team size or obstacle count under one "
                    "wall-time budget, each stage warm-started from the previous stage's best checkpoint.")
    parser.add_argument("method", choices=trainable_methods(), help="Learned method to train, a row of toolkit/methods.py. Default: none, it must be given.")
    parser.add_argument("--stage", dest="stages", action="append", type=Stage.parse, required=True, metavar="N:K[:STOP]",
                        help="A stage (repeatable, in order): N robots, K obstacles and optionally the validation "
                             "success rate at which it ends. Default: none, at least one must be given.")
    parser.add_argument("--budget", type=float, required=True, metavar="MINUTES",
                        help="Wall-time budget of the whole chain in minutes. Default: none, it must be given.")
    parser.add_argument("--out", type=Path, required=True, help="Folder of the chain; stage i trains in "
                        "OUT/stage<i>_N<N>_K<K>. Default: none, it must be given.")
    parser.add_argument("--dynamics", choices=sorted(DYNAMICS), help="Robot dynamics of every stage. Default: the "
                        "YAML's.")
    parser.add_argument("--seed", type=int, default=0, help="Run seed of every stage. Default: 0.")
    parser.add_argument("--timesteps", type=int, help="Transition cap of every stage. Default: the YAML's timesteps.")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="A toolkit.train --set override for every stage (repeatable). Default: none.")
    parser.add_argument("--stage-set", dest="stage_overrides", action="append", default=[], metavar="I:KEY=VALUE",
                        help="A --set override for stage I only (0-based, repeatable), applied after the common "
                             "ones. Default: none.")
    parser.add_argument("--no-progress", action="store_true", help="Hide the progress bars. Default: shown.")
    return parser


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.budget > 0:
        parser.error(f"--budget must be a positive number of minutes, got {args.budget}")
    per_stage: dict[int, list[str]] = {}
    for item in args.stage_overrides:
        index, sep, assignment = item.partition(":")
        if not sep or not index.isdigit() or "=" not in assignment:
            parser.error(f"--stage-set {item!r}: expected I:KEY=VALUE, e.g. 1:algo.shaping_precision=3.0")
        if int(index) >= len(args.stages):
            parser.error(f"--stage-set {item!r}: stage {index} does not exist ({len(args.stages)} stages, from 0)")
        per_stage.setdefault(int(index), []).append(assignment)
    args.per_stage = per_stage
    return args


def stage_argv(args: argparse.Namespace, index: int, minutes: float, parent: Path | None) -> list[str]:
    """The ``toolkit.train`` arguments of stage ``index`` with ``minutes`` of budget left."""
    stage: Stage = args.stages[index]
    argv = [args.method, "--robots", str(stage.robots), "--obstacles", str(stage.obstacles), "--seed", str(args.seed),
            "--time-limit", f"{minutes:.2f}", "--out", str(args.out / f"stage{index}_{stage.name}")]
    if args.dynamics:
        argv += ["--dynamics", args.dynamics]
    if args.timesteps is not None:
        argv += ["--timesteps", str(args.timesteps)]
    if stage.stop_at_success is not None:
        argv += ["--stop-at-success", str(stage.stop_at_success)]
    for assignment in [*args.overrides, *args.per_stage.get(index, [])]:
        argv += ["--set", assignment]
    if parent is not None:
        argv += ["--init-from", str(parent)]
    if args.no_progress:
        argv.append("--no-progress")
    return argv


def main(argv: list[str] | None = None) -> int:
    args = parse_args(list(sys.argv[1:] if argv is None else argv))
    args.out.mkdir(parents=True, exist_ok=True)
    parent: Path | None = None
    used_minutes = 0.0
    record: list[dict[str, Any]] = []
    for index, stage in enumerate(args.stages):
        left = args.budget - used_minutes
        if left < MIN_STAGE_MINUTES:
            print(f"[curriculum] {left:.2f} min left: stage {index} ({stage.name}) and later not started", flush=True)
            break
        command = stage_argv(args, index, left, parent)
        print(f"[curriculum] stage {index}: python -m toolkit.train {shlex.join(command)}", flush=True)
        status = train.main(command)
        folder = args.out / f"stage{index}_{stage.name}"
        if status != 0:
            print(f"[curriculum] stage {index} exited with status {status}; the chain stops", flush=True)
            return status
        best = folder / "best" if (folder / "best").is_dir() else folder / "latest"
        meta = read_meta(best)
        results = json.loads((folder / "results.json").read_text())
        used_minutes = float(meta["chain_wall_time_s"]) / 60.0
        best_success = (meta.get("evaluation") or {}).get("success_rate")
        stopped = (stage.stop_at_success is not None and best_success is not None
                   and best_success >= stage.stop_at_success)
        record.append({"stage": asdict(stage), "folder": str(folder), "command": "python -m toolkit.train "
                       + shlex.join(command), "stopped_at_threshold": stopped, "best_checkpoint": str(best),
                       "best_steps": meta.get("steps"), "best_validation_success": best_success,
                       "chain_wall_time_min": round(used_minutes, 2),
                       "test_best_success": (results.get("test_best") or {}).get("success_rate"),
                       "test_latest_success": results["test_latest"]["success_rate"]})
        atomic_write_text(args.out / "curriculum.json", json.dumps(json_safe(record), indent=2) + "\n")
        print(f"[curriculum] stage {index} ({stage.name}): best validation {best_success} at step {meta.get('steps')}"
              f", chain {used_minutes:.2f} of {args.budget:g} min", flush=True)
        parent = best
    return 0


if __name__ == "__main__":
    sys.exit(main())
