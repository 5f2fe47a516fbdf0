"""``python -m toolkit.ship RUN_DIR [--force]``: copy a finished training run's checkpoint into ``checkpoints/``.

The shipped folder ``checkpoints/<method>/N<N>_K<K>_<dynamics>/`` (where ``evaluate.compare`` looks) gets
``model.pt`` and ``meta.json`` of the run's ``best/`` checkpoint (chosen on validation episodes, never on the
test episodes), the run's ``config.yaml``, ``results.json`` (its held-out test of ``best`` and ``latest``)
and a ``TRAINING.md`` written from those files: command, seed, wall time, transitions, selection and test.
`versions.json` (machine and package versions) too. The optimizer state (``training.pt``) stays in the run folder.

Shipping over an existing checkpoint compares the two runs on the stream that chose their checkpoints, not on
the held-out test: where both ``results.json`` carry a final re-selection (``"selection"``,
``toolkit/selection.py``) on the same episodes (``select_seed + i``, ``select_episodes``), the chosen
checkpoints' success there wins, then the shorter mean time to goal there; with ``--min-success F`` a run at
or above F success wins over one below it, and between two such runs the shorter stream time wins (success
breaks ties): the rule our tuning writes down ("at least 99.0%, and faster"). Older records without one fall
back to the held-out tests (``test_best``, the same ``test_episodes`` episodes of ``test_seed + i`` for both): a
higher success rate, then fewer collisions, then a shorter mean time to goal. A worse run is refused unless
``--force``; whatever is replaced is named on the terminal.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
from pathlib import Path
from typing import Any, Callable

import yaml

from toolkit.checkpoint import AVERAGED_KEY, CheckpointError, load_checkpoint
from toolkit.learned import default_checkpoint
from toolkit.methods import label as method_label

SHIPPED_FILES = ("model.pt", "meta.json")


def _require(path: Path) -> Path:
    if not path.is_file():
        raise SystemExit(f"{path}: missing; is it part of a finished `python -m toolkit.train` run folder?")
    return path


def _read(path: Path) -> str:
    return _require(path).read_text()


def _seconds(ttg: float | None) -> float:
    """A recorded mean time to goal (s); None or NaN (nothing succeeded) as infinity."""
    return math.inf if ttg is None or math.isnan(float(ttg)) else float(ttg)


def _seconds_text(ttg: float | None) -> str:
    seconds = _seconds(ttg)
    return "n/a" if math.isinf(seconds) else f"{seconds:.2f} s"


def _test_line(label: str, test: dict[str, Any]) -> str:
    ttg_text = _seconds_text(test.get("mean_time_to_goal"))
    return (f"- {label}: success {100 * test['success_rate']:.1f}% ({round(test['success_rate'] * test['episodes'])}/"
            f"{test['episodes']}), {test['collisions']} collisions in {test['collision_episodes']} episodes, "
            f"mean time to goal {ttg_text}, mean return {test['mean_return']:.1f}")


def training_record(config: dict[str, Any], command: str, results: dict[str, Any], meta: dict[str, Any]) -> str:
    """The ``TRAINING.md`` text of a shipped checkpoint (markdown)."""
    world = config["world"]
    lines = [f"# {method_label(config['method'])}, N={world['robots']} robots, K={world['obstacles']} "
             f"obstacles, {world['dynamics']}: how this checkpoint was trained", "",
             f"- Command: `{command.strip()}`",
             f"- Seed {config['algo'].get('seed', 'n/a')}. Training wall time {results['wall_time_s']:.0f} s "
             f"({results['wall_time_s'] / 60:.1f} min) for {results['steps']:,} environment transitions "
             f"(of {config['timesteps']:,} scheduled), on the machine recorded in `versions.json`.",
             f"- Training safety `{config['train_safety']}`, evaluation safety `{config['eval_safety']}`. Full "
             "configuration: `config.yaml` next to this file.",
             *_parent_lines(config, results),
             _validation_line(config, results, meta),
             *_selection_lines(results),
             f"- Held-out test ({config['test_episodes']} episodes, seed {config['test_seed']}+i, the episodes of "
             "`python -m evaluate.compare`):"]
    for label, key in (("this checkpoint (best)", "test_best"), ("the run's last checkpoint", "test_latest")):
        if key in results:
            lines.append("  " + _test_line(label, results[key]))
    return "\n".join(lines) + "\n"


def _validation_line(config: dict[str, Any], results: dict[str, Any], meta: dict[str, Any]) -> str:
    """The checkpoint's periodic validation (an averaged checkpoint has none of its own)."""
    evaluation = meta.get("evaluation") or {}
    if meta.get(AVERAGED_KEY):
        return (f"- Not validated itself (a weight average; validation: {config['eval_episodes']} episodes, seed "
                f"{config['eval_seed']}+i, of each checkpoint it averages, in `evaluations.csv`).")
    return (f"- {'Validated' if results.get('selection') else 'Selected on validation'} "
            f"({config['eval_episodes']} episodes, seed {config['eval_seed']}+i) at "
            f"{results.get('best_steps', evaluation.get('step', 0)):,} transitions, validation success "
            f"{100 * evaluation.get('success_rate', float('nan')):.1f}%.")


def _selection_lines(results: dict[str, Any]) -> list[str]:
    """The final re-selection (``toolkit/selection.py``), where the run had one."""
    selection = results.get("selection")
    if not selection:
        return []
    chosen = _chosen_candidate(selection)
    count = len(selection["candidates"])
    averaged = chosen.get("averaged_steps")
    what = (f"`{chosen['checkpoint']}`, the weight average of the checkpoints at "
            f"{', '.join(f'{steps:,}' for steps in averaged)} transitions," if averaged else
            f"`{chosen['checkpoint']}` at {chosen['steps']:,} transitions,")
    averaged_pool = any(c.get("averaged_steps") for c in selection["candidates"])
    pool = f"`best/`, `latest/`, the candidates the run kept (`select_top` {selection['top']})"
    if selection.get("average"):
        pool += (f" and their average from {selection['average']:.0%} of the run on (`select_average`)" if averaged_pool
                 else f"; no average (`select_average`): fewer than two checkpoints from {selection['average']:.0%} "
                      "of the run on")
    return [f"- Re-selected among {count} distinct checkpoint{'s' * (count != 1)} ({pool}) on "
            f"{selection['episodes']} episodes of seed {selection['seed']}+i (`toolkit/selection.py`, not the "
            f"held-out test): {what} success {100 * chosen['selection_success']:.1f}% there."]


def _parent_lines(config: dict[str, Any], results: dict[str, Any]) -> list[str]:
    """The warm-start record (``--init-from``): the parent and the whole chain's wall time."""
    parent = config.get("parent")
    if not parent:
        return []
    chain = float(results["chain_wall_time_s"])  # toolkit.train writes it next to the parent
    return [f"- Warm start (curriculum) from `{parent.get('checkpoint')}` ({parent.get('method')}, "
            f"{parent.get('key')}, {parent.get('steps') or 0:,} transitions, its chain "
            f"{float(parent.get('chain_wall_time_s') or 0.0) / 60:.1f} min of training). Wall time of the whole "
            f"chain: {chain:.0f} s ({chain / 60:.1f} min)."]


class ShipError(ValueError):
    """A run that cannot be shipped, or would replace a better shipped checkpoint."""


def held_out_test(results: dict[str, Any], where: Path) -> dict[str, Any]:
    """The held-out test of a ``results.json`` (of ``best``, else of ``latest``)."""
    test = results.get("test_best") or results.get("test_latest")
    if not isinstance(test, dict) or not {"success_rate", "collisions", "episodes"} <= set(test):
        raise ShipError(f"{where}: no held-out test result (test_best / test_latest)")
    return test


def test_score(test: dict[str, Any]) -> tuple[float, float, float]:
    """Order of held-out test results: higher success rate, then fewer collisions, then shorter time to goal."""
    return float(test["success_rate"]), -float(test["collisions"]), -_seconds(test.get("mean_time_to_goal"))


def stream_result(results: dict[str, Any]) -> dict[str, Any] | None:
    """The chosen checkpoint's result on the run's re-selection stream (None: the run had no re-selection):
    ``seed``, ``episodes``, ``success_rate``, ``mean_time_to_goal`` (s, None where nothing succeeded)."""
    selection = results.get("selection")
    if not selection:
        return None
    chosen = _chosen_candidate(selection)
    return {"seed": selection["seed"], "episodes": selection["episodes"],
            "success_rate": chosen["selection_success"], "mean_time_to_goal": chosen.get("selection_time_to_goal")}


def _chosen_candidate(selection: dict[str, Any]) -> dict[str, Any]:
    """The row of the re-selection's ``candidates`` that it chose."""
    chosen = next((row for row in selection.get("candidates", []) if row.get("checkpoint") == selection.get("chosen")),
                  None)
    if chosen is None:
        raise ShipError(f"results.json: the re-selection's chosen checkpoint {selection.get('chosen')!r} is not "
                        "among its candidates")
    return chosen


def stream_score(stream: dict[str, Any], min_success: float | None = None) -> tuple[float, ...]:
    """Order of re-selection results: higher success rate, then shorter time to goal (a missing one last).

    With ``min_success`` (a rate in [0, 1]): reaching it first, then the shorter time, then the success rate.
    """
    success, time = float(stream["success_rate"]), -_seconds(stream.get("mean_time_to_goal"))
    if min_success is None:
        return success, time
    return float(success >= min_success), time, success


def describe_stream(stream: dict[str, Any]) -> str:
    return (f"success {100 * stream['success_rate']:.1f}% on the re-selection stream ({stream['episodes']} episodes "
            f"of seed {stream['seed']} + i), time to goal {_seconds_text(stream.get('mean_time_to_goal'))}")


def describe_test(test: dict[str, Any]) -> str:
    ttg_text = _seconds_text(test.get("mean_time_to_goal"))
    return (f"test success {100 * test['success_rate']:.1f}% of {test['episodes']}, {test['collisions']} collisions, "
            f"time to goal {ttg_text}")


def _replacement(run: Path, config: dict[str, Any], results: dict[str, Any], test: dict[str, Any], dest: Path,
                 force: bool, min_success: float | None) -> str | None:
    """What shipping ``run`` (its ``results.json`` and held-out ``test`` from it) to ``dest`` replaces (None:
    nothing); ``ShipError`` if it is worse (``stream_score`` with ``min_success``) and not ``force``."""
    if not (dest / "meta.json").is_file():
        return None
    old_path = dest / "results.json"
    if not old_path.is_file():
        if not force:
            raise ShipError(f"{dest} holds a checkpoint without results.json, so the two cannot be compared; "
                            "use --force to replace it anyway")
        return f"{dest} (no recorded test)"
    old_results = json.loads(old_path.read_text())
    old_test = held_out_test(old_results, old_path)
    old_config = yaml.safe_load((dest / "config.yaml").read_text()) if (dest / "config.yaml").is_file() else {}
    episodes = [(c.get("test_seed"), t.get("episodes")) for c, t in ((old_config, old_test), (config, test))]
    try:
        command = json.loads((dest / "meta.json").read_text()).get("command") or "not recorded"
    except (OSError, ValueError):
        command = "not recorded"
    replaced = f"{dest} ({describe_test(old_test)}; trained by `{command}`)"
    if force:
        return replaced
    old_stream, new_stream = stream_result(old_results), stream_result(results)
    if old_stream and new_stream and (old_stream["seed"], old_stream["episodes"]) == (new_stream["seed"],
                                                                                      new_stream["episodes"]):
        if stream_score(new_stream, min_success) < stream_score(old_stream, min_success):
            rule = "" if min_success is None else f" (at least {100 * min_success:.1f}% success, then faster)"
            raise ShipError(f"{run} is worse{rule} than the checkpoint shipped in {dest}: shipped "
                            f"{describe_stream(old_stream)}; this run {describe_stream(new_stream)}; use --force "
                            "to replace it anyway")
        return replaced
    if episodes[0] != episodes[1]:
        raise ShipError(f"{dest}: the shipped checkpoint was tested on {episodes[0][1]} episodes of seed "
                        f"{episodes[0][0]} + i, {run} on {episodes[1][1]} of seed {episodes[1][0]} + i: not comparable; "
                        "use --force to replace it anyway")
    if test_score(test) < test_score(old_test):
        raise ShipError(f"{run} is worse than the checkpoint shipped in {dest}: shipped {describe_test(old_test)}; "
                        f"this run {describe_test(test)}; use --force to replace it anyway")
    return replaced


def ship(run: Path, dest: Path | None = None, force: bool = False, say: Callable[[str], None] = print,
         min_success: float | None = None) -> Path:
    """Copy ``run``'s best checkpoint and records to ``dest`` (default: where ``evaluate.compare`` looks).

    Refuses (``ShipError``) to replace a better checkpoint (module docstring: the re-selection stream where both
    runs have one, ranked by ``stream_score`` with ``min_success``, else the held-out test) unless ``force``;
    ``say`` is told what was replaced.
    """
    if min_success is not None and not 0.0 <= min_success <= 1.0:
        raise ShipError(f"min_success must be a success rate in [0, 1], got {min_success}")
    config = yaml.safe_load(_read(run / "config.yaml"))
    results = json.loads(_read(run / "results.json"))
    meta = json.loads(_read(run / "best" / "meta.json"))
    _require(run / "best" / "model.pt")
    try:
        load_checkpoint(run / "best", method=config["method"])  # the hashes hold before anything is copied
    except CheckpointError as error:
        raise ShipError(str(error)) from None
    test = held_out_test(results, run / "results.json")
    world = config["world"]
    dest = dest or default_checkpoint(config["method"], world["robots"], world["obstacles"], world["dynamics"])
    replaced = _replacement(run, config, results, test, dest, force, min_success)
    dest.mkdir(parents=True, exist_ok=True)
    for name in SHIPPED_FILES:
        shutil.copyfile(run / "best" / name, dest / name)
    for name in ("config.yaml", "results.json", "versions.json"):
        shutil.copyfile(run / name, dest / name)
    (dest / "TRAINING.md").write_text(training_record(config, _read(run / "command.txt"), results, meta))
    if replaced is not None:
        say(f"replaced {replaced} with {run} ({describe_test(test)})")
    return dest


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m toolkit.ship",
        description="Copy the best checkpoint of a finished training run, with its configuration, held-out test "
                    "results and a written training record, into checkpoints/, where evaluate.compare looks.")
    parser.add_argument("run", type=Path, help=(
        "A finished run folder of python -m toolkit.train. Default: none, it must be given."))
    parser.add_argument("--dest", type=Path, help=(
        "Target folder. Default: checkpoints/<method>/N<N>_K<K>_<dynamics>."))
    parser.add_argument("--force", action="store_true", help=(
        "Replace a shipped checkpoint even when this run is worse (on the re-selection stream where both runs "
        "have one, else on the held-out test). Default: a worse run is refused."))
    parser.add_argument("--min-success", type=float, metavar="RATE", help=(
        "Rank on the re-selection stream by reaching this success rate (in [0, 1]) first, then by the shorter "
        "mean time to goal, then by success. Default: none, success first, then time."))
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        dest = ship(args.run, args.dest, args.force, min_success=args.min_success)
    except ShipError as error:
        raise SystemExit(f"toolkit.ship: {error}") from None
    print(f"shipped {args.run} -> {dest}")


if __name__ == "__main__":
    main()
