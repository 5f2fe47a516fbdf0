"""``python -m toolkit.ship RUN_DIR``: copy a finished training run's checkpoint into ``checkpoints/``.

The shipped folder ``checkpoints/<method>/N<N>_K<K>_<dynamics>/`` (where ``evaluate.compare`` looks) gets
``model.pt`` and ``meta.json`` of the run's ``best/`` checkpoint (chosen on validation episodes, never on the
test episodes), the run's ``config.yaml``, ``results.json`` (its held-out test of ``best`` and ``latest``)
and a ``TRAINING.md`` written from those files: command, seed, wall time, transitions, selection and test.
`versions.json` (machine and package versions) too. The optimizer state (``training.pt``) stays in the run folder.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path
from typing import Any

import yaml

from toolkit.learned import default_checkpoint
from toolkit.methods import label as method_label

SHIPPED_FILES = ("model.pt", "meta.json")


def _require(path: Path) -> Path:
    if not path.is_file():
        raise SystemExit(f"{path}: missing; is it part of a finished `python -m toolkit.train` run folder?")
    return path


def _read(path: Path) -> str:
    return _require(path).read_text()


def _test_line(label: str, test: dict[str, Any]) -> str:
    ttg = test.get("mean_time_to_goal")
    ttg_text = "n/a" if ttg is None or ttg != ttg else f"{ttg:.2f} s"
    return (f"- {label}: success {100 * test['success_rate']:.1f}% ({round(test['success_rate'] * test['episodes'])}/"
            f"{test['episodes']}), {test['collisions']} collisions in {test['collision_episodes']} episodes, "
            f"mean time to goal {ttg_text}, mean return {test['mean_return']:.1f}")


def training_record(config: dict[str, Any], command: str, results: dict[str, Any], meta: dict[str, Any]) -> str:
    """The ``TRAINING.md`` text of a shipped checkpoint (markdown)."""
    world = config["world"]
    evaluation = meta.get("evaluation", {})
    lines = [f"# {method_label(config['method'])}, N={world['robots']} robots, K={world['obstacles']} "
             f"obstacles, {world['dynamics']}: how this checkpoint was trained", "",
             f"- Command: `{command.strip()}`",
             f"- Seed {config['algo'].get('seed', 'n/a')}. Training wall time {results['wall_time_s']:.0f} s "
             f"({results['wall_time_s'] / 60:.1f} min) for {results['steps']:,} environment transitions "
             f"(of {config['timesteps']:,} scheduled), on the machine recorded in `versions.json`.",
             f"- Training safety `{config['train_safety']}`, evaluation safety `{config['eval_safety']}`. Full "
             "configuration: `config.yaml` next to this file.",
             f"- Selected on validation ({config['eval_episodes']} episodes, seed {config['eval_seed']}+i) at "
             f"{results.get('best_steps', evaluation.get('step', 0)):,} transitions, validation success "
             f"{100 * evaluation.get('success_rate', float('nan')):.1f}%.",
             f"- Held-out test ({config['test_episodes']} episodes, seed {config['test_seed']}+i, the episodes of "
             "`python -m evaluate.compare`):"]
    for label, key in (("this checkpoint (best)", "test_best"), ("the run's last checkpoint", "test_latest")):
        if key in results:
            lines.append("  " + _test_line(label, results[key]))
    return "\n".join(lines) + "\n"


def ship(run: Path, dest: Path | None = None) -> Path:
    """Copy ``run``'s best checkpoint and records to ``dest`` (default: where ``evaluate.compare`` looks)."""
    config = yaml.safe_load(_read(run / "config.yaml"))
    results = json.loads(_read(run / "results.json"))
    meta = json.loads(_read(run / "best" / "meta.json"))
    _require(run / "best" / "model.pt")
    world = config["world"]
    dest = dest or default_checkpoint(config["method"], world["robots"], world["obstacles"], world["dynamics"])
    dest.mkdir(parents=True, exist_ok=True)
    for name in SHIPPED_FILES:
        shutil.copyfile(run / "best" / name, dest / name)
    for name in ("config.yaml", "results.json", "versions.json"):
        shutil.copyfile(run / name, dest / name)
    (dest / "TRAINING.md").write_text(training_record(config, _read(run / "command.txt"), results, meta))
    return dest


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m toolkit.ship", description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a finished run folder of python -m toolkit.train")
    parser.add_argument("--dest", type=Path, help="target folder (default checkpoints/<method>/N<N>_K<K>_<dynamics>)")
    args = parser.parse_args(argv)
    print(f"shipped {args.run} -> {ship(args.run, args.dest)}")


if __name__ == "__main__":
    main()
