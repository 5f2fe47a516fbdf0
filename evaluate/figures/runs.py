"""Reading training run folders (written by ``python -m toolkit.train``) for the training figures.

A run folder holds ``config.yaml`` (``method``, ``world: {robots, obstacles, dynamics, ...}``,
``algo: {seed, ...}``) and ``evaluations.csv`` (``toolkit.train.CSV_FIELDS``). The figures use its
periodic validation rows (``split == "val"``, ``checkpoint == "current"``); a step validated twice
(e.g. around a ``--resume``) keeps its last row. World keys missing from ``config.yaml`` take the
``WorldConfig`` defaults, a missing ``algo.seed`` is 0 (as in ``toolkit.train``).

A warm-started run's times include its parents' (``parent.chain_wall_time_s``). When its record also holds
the parent's record in a ``parent/`` subfolder and the parent trained the same method in the same
configuration (a run trained on from a checkpoint of its own task), the curve is the whole chain's: the
parent's validations up to the checkpoint the child started from (``parent.steps``), then the child's,
its steps counted on from there. A parent of another configuration (a curriculum stage) measures another
task, so its curve is not joined.
"""

from __future__ import annotations

import csv
import glob
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from envs.config import WorldConfig
from evaluate.figures.common import MissingInputs
from toolkit.train import command_recipe

Structure = tuple[int, int, str]  # (robots, obstacles, dynamics)
COMMITTED_RUNS = "results/training/*"  # the committed run records: the training figures' default --runs
PARENT_RECORD = "parent"  # a run record's subfolder holding its warm-start parent's record (optional)
REQUIRED_COLUMNS: tuple[str, ...] = ("step", "wall_time_s", "split", "checkpoint", "success_rate", "mean_return")


@dataclass(frozen=True)
class TrainingRun:
    """One run's validation curve; arrays ``(T,)`` sorted by step."""

    path: Path
    method: str
    robots: int
    obstacles: int
    dynamics: str
    seed: int
    steps: np.ndarray  # int, environment transitions at each validation
    wall_time_s: np.ndarray  # float s, training wall time at each validation (warm starts: + the parents' chain)
    success_rate: np.ndarray  # float in [0, 1], validation success rate
    mean_return: np.ndarray  # float, mean undiscounted team return of the validation episodes

    @property
    def structure(self) -> Structure:
        return self.robots, self.obstacles, self.dynamics


def find_runs(patterns: Sequence[str]) -> list[Path]:
    """Run folders (with a ``config.yaml``) named by ``patterns``, in order, deduplicated.

    A pattern is a run folder, a folder of run folders (its run subfolders are taken) or a glob pattern
    (the run folders it matches are taken, anything else it matches is left out). A folder that does not
    exist or holds no run, and a glob matching no run folder, raise ``ValueError``.
    """
    found: dict[Path, None] = {}
    for pattern in patterns:
        if glob.has_magic(pattern):
            matches = [Path(p) for p in sorted(glob.glob(pattern)) if _is_run(Path(p))]
            if not matches:
                raise ValueError(f"runs {pattern!r}: the pattern matches no run folder (one with config.yaml)")
        else:
            folder = Path(pattern)
            if not folder.is_dir():
                raise ValueError(f"runs {pattern!r}: no such folder")
            matches = [folder] if _is_run(folder) else sorted(p for p in folder.iterdir() if _is_run(p))
            if not matches:
                raise ValueError(f"runs {pattern!r}: not a run folder (no config.yaml; written by python -m "
                                 "toolkit.train) and holds none")
        found.update(dict.fromkeys(matches))
    return list(found)


def _is_run(path: Path) -> bool:
    return (path / "config.yaml").is_file()


def load_run(path: Path) -> TrainingRun:
    """The run at ``path``; its arrays are empty when it has no validation row yet."""
    try:
        config = yaml.safe_load((path / "config.yaml").read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ValueError(f"{path / 'config.yaml'}: cannot read ({error})") from None
    if not isinstance(config, dict) or "method" not in config:
        raise ValueError(f"{path / 'config.yaml'}: no 'method' key (not written by python -m toolkit.train?)")
    defaults = WorldConfig()
    world = config.get("world") or {}
    rows: dict[int, dict[str, str]] = {}
    csv_path = path / "evaluations.csv"
    if csv_path.is_file():
        with csv_path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            missing = sorted(set(REQUIRED_COLUMNS) - set(reader.fieldnames or ()))
            if missing:
                raise ValueError(f"{csv_path}: missing column(s) {missing}")
            for row in reader:
                if row["split"] == "val" and row["checkpoint"] == "current":
                    rows[int(row["step"])] = row
    ordered = [rows[s] for s in sorted(rows)]

    def column(name: str) -> np.ndarray:
        return np.array([float(r[name]) for r in ordered], dtype=float)

    parent = config.get("parent") or {}
    run = TrainingRun(path=path, method=str(config["method"]), robots=int(world.get("robots", defaults.robots)),
                      obstacles=int(world.get("obstacles", defaults.obstacles)),
                      dynamics=str(world.get("dynamics", defaults.dynamics)),
                      seed=_config_seed(config),
                      steps=np.array(sorted(rows), dtype=np.int64),
                      wall_time_s=column("wall_time_s") + float(parent.get("chain_wall_time_s", 0.0)),
                      success_rate=column("success_rate"), mean_return=column("mean_return"))
    if parent and _is_run(path / PARENT_RECORD):
        return _after_parent(load_run(path / PARENT_RECORD), run, parent)
    return run


def _after_parent(parent: TrainingRun, child: TrainingRun, recorded: dict[str, Any]) -> TrainingRun:
    """``child``'s curve behind its same-task ``parent``'s, up to the parent checkpoint it started from
    (``recorded``: the child's ``config.yaml`` ``parent`` entry); ``child`` unchanged for another task's parent."""
    if (parent.method, parent.structure) != (child.method, child.structure):
        return child
    if "steps" not in recorded:
        raise ValueError(f"{child.path / 'config.yaml'}: parent entry without 'steps' (the parent checkpoint's "
                         f"transitions), so its curve cannot be joined to {child.path / PARENT_RECORD}")
    start = int(recorded["steps"])
    kept = parent.steps <= start
    return replace(child, steps=np.concatenate([parent.steps[kept], child.steps + start]),
                   wall_time_s=np.concatenate([parent.wall_time_s[kept], child.wall_time_s]),
                   success_rate=np.concatenate([parent.success_rate[kept], child.success_rate]),
                   mean_return=np.concatenate([parent.mean_return[kept], child.mean_return]))


def load_runs(patterns: Sequence[str]) -> list[TrainingRun]:
    """Every run named by ``patterns`` that has at least one validation row (others are warned about).

    Raises ``ValueError`` when none has.
    """
    runs = [load_run(path) for path in find_runs(patterns)]
    empty = [str(r.path) for r in runs if r.steps.size == 0]
    if empty:
        warnings.warn(f"left out (no validation rows in evaluations.csv yet): {', '.join(empty)}", stacklevel=2)
    runs = [r for r in runs if r.steps.size]
    if not runs:
        raise ValueError(f"runs {list(patterns)}: no run folder has a validation row in evaluations.csv")
    return runs


def group_runs(runs: Sequence[TrainingRun]) -> dict[Structure, dict[str, list[TrainingRun]]]:
    """Runs by ``(robots, obstacles, dynamics)`` then method, sorted; warns where a group repeats a seed."""
    groups: dict[Structure, dict[str, list[TrainingRun]]] = {}
    for run in runs:
        groups.setdefault(run.structure, {}).setdefault(run.method, []).append(run)
    for structure, methods in groups.items():
        for method, members in methods.items():
            seeds = [r.seed for r in members]
            if len(set(seeds)) < len(seeds):
                warnings.warn(f"{method} {structure}: several runs share a seed ({[str(r.path) for r in members]}); "
                              "each run is counted as one sample", stacklevel=2)
    return {s: dict(sorted(groups[s].items())) for s in sorted(groups)}


def mean_std(curves: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean and (population) std of curves ``(steps (T_i,), values (T_i,))`` on the union of their steps.

    Each curve is linearly interpolated between its own steps and left out outside its range (no
    extrapolation); NaN values are dropped first. Returns ``(steps (S,), mean (S,), std (S,), count (S,))``,
    ``count`` the curves covering each step.
    """
    cleaned = [(np.asarray(s, dtype=float)[np.isfinite(v)], np.asarray(v, dtype=float)[np.isfinite(v)])
               for s, v in curves]
    cleaned = [(s, v) for s, v in cleaned if s.size]
    if not cleaned:
        raise ValueError("mean_std: no finite values in any curve")
    steps = np.unique(np.concatenate([s for s, _ in cleaned]))
    values = np.full((len(cleaned), steps.size), np.nan)
    for row, (s, v) in enumerate(cleaned):
        inside = (steps >= s[0]) & (steps <= s[-1])
        values[row, inside] = np.interp(steps[inside], s, v)
    count = np.isfinite(values).sum(axis=0)
    return steps, np.nanmean(values, axis=0), np.nanstd(values, axis=0), count


EXPERIMENT_RECORDS = "experiments"  # results/experiments: records of runs not shipped (other seeds, ablations)


def recipe(record: Path) -> tuple[tuple[str, ...], ...] | None:
    """What trained the run in ``record``: ``toolkit.train.command_recipe`` of every line of its ``command.txt``
    (a resumed run has several), or ``None`` without a readable command."""
    try:
        lines = [line for line in (record / "command.txt").read_text().splitlines() if line.strip()]
        return tuple(command_recipe(line) for line in lines) or None
    except (OSError, ValueError):
        return None


def _seed(record: Path) -> int:
    """The run's ``algo.seed`` from its ``config.yaml``."""
    return _config_seed(yaml.safe_load((record / "config.yaml").read_text()) or {})


def _config_seed(config: dict[str, Any]) -> int:
    """``algo.seed`` of a run's configuration (0 when missing, as in ``toolkit.train``)."""
    return int((config.get("algo") or {}).get("seed", 0))


def seeds_of_recipe(record: Path, folders: Sequence[Path]) -> list[Path]:
    """``record`` and every run record in ``folders`` trained by the same recipe (``recipe``) with another seed,
    one record per seed: ``record`` first, then the others by seed (of several records of one seed, e.g. the
    same run for a shorter time limit, the first in path order). Just ``[record]`` when its recipe is unknown."""
    own = recipe(record)
    if own is None:
        return [record]
    chosen = {_seed(record): record}
    for path in sorted(p for folder in folders for p in Path(folder).glob("*") if _is_run(p)):
        if path.resolve() != record.resolve() and recipe(path) == own:
            chosen.setdefault(_seed(path), path)
    return [record, *(chosen[s] for s in sorted(chosen) if chosen[s] is not record)]


def training_records(results_dir: Path) -> Path:
    """``results_dir/training``, the committed run records (``MissingInputs`` when it holds none)."""
    folder = Path(results_dir) / "training"
    if not any(folder.glob("*/evaluations.csv")):
        raise MissingInputs(f"needs run records in {folder}/<run>/ (config.yaml, evaluations.csv)")
    return folder
