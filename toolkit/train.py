"""Train a learned method of the table of methods (``toolkit/methods.py``): MARL, MARL+RVO, C-PPO, ...

    python -m toolkit.train METHOD [--robots N] [--obstacles K] [--dynamics DYNAMICS]
        [--seed S] [--timesteps T] [--out DIR] [--config YAML] [--set key=value ...] [--resume] [--init-from CKPT]
        [--eval-every STEPS] [--eval-episodes E] [--num-envs B] [--time-limit MINUTES] [--stop-at-success RATE]
        [--no-progress]

Configuration: ``toolkit/configs/<method>.yaml`` (or ``--config``), then the flags, then ``--set`` (dotted
keys into the YAML: ``algo.hidden=64``, ``world.reward.heading_weight=0.5``, ``eval_every=50000``; a bare
key is looked up at the top level, then in ``algo``, then in ``world``). Timesteps are environment
transitions (``B`` per batched world step).

The run folder ``DIR`` (default ``runs/<method>_N<N>_K<K>_<dynamics>_s<seed>``) holds ``config.yaml`` (the
resolved configuration), ``command.txt`` (every command that trained into it), ``versions.json``, the
TensorBoard logs (``tb/``), ``evaluations.csv``, the checkpoints ``latest/`` and ``best/`` (atomic writes,
``toolkit/checkpoint.py``) and, at the end, ``results.json``.

Evaluation (``toolkit/evaluation.py``) runs with the method's inference safety (``eval_safety``):
- periodic *validation* every ``eval_every`` transitions on ``eval_episodes`` episodes of the stream
  ``eval_seed + i`` (default 20000 + i); the best validation success rate (ties: shorter time to goal,
  then higher mean return) becomes ``best/``;
- with ``select_top: k > 0``, a final *re-selection* (``toolkit/selection.py``): the ``k`` best-validated
  checkpoints (kept in ``candidates/``), ``latest/`` and, with ``select_average: share``, the weight average
  of those saved from ``share`` of the run on (``average/``) are evaluated on ``select_episodes`` episodes of
  ``select_seed + i`` (default 1,000 of 30000 + i) and the winner becomes ``best/``;
- a final *test* of ``latest/`` and ``best/`` on ``test_episodes`` episodes of ``test_seed + i`` (default
  500 episodes of 10000 + i). Training scenarios come from the run seed's own generator, so neither stream
  is trained on.

Learners: ``toolkit.algorithms.ALGORITHMS`` maps the method's ``algorithm`` (its row of the table of
methods) to its config dataclass, its trainer class (the ``Trainer`` protocol, re-exported here) and its
checkpoint-backed policy. Adding a learner is its module, its YAML and one line of ``ALGORITHMS``.

Ctrl-C (SIGINT) or SIGTERM: the latest checkpoint is saved and the command exits with status 130.
SIGUSR1 (``kill -USR1 PID``): the run ends early as if its time limit had passed: the last validation, the
``latest/`` checkpoint, the held-out test and ``results.json``, then status 0. ``--stop-at-success RATE`` ends
it the same way at the first validation with a success rate of at least ``RATE``.
``--resume`` continues from ``DIR/latest`` with the saved configuration (``--set``, ``--timesteps`` and the
evaluation flags may change it): networks, optimizer states, the step counter and the generators are
restored. The replay buffer is restored only if it was saved (``algo.save_replay: true``); otherwise it
refills with ``learning_starts`` transitions of the restored policy before updates resume. The environments
restart on new scenarios, so a resumed run is reproducible but not bit-identical to an uninterrupted one.
``--finish-only`` (with ``--resume``) trains no further: it re-runs the end of the run (re-selection with
the configuration's ``select_*``, held-out test, ``results.json``), e.g. ``--resume --finish-only --set
select_top=5`` on a run that finished without one; such a run has no ``candidates/``, so it chooses between
``best/`` and ``latest/``.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from envs.config import WorldConfig
from envs.dynamics import DYNAMICS
from envs.scenario import sample_scenarios
from toolkit.algorithms import ALGORITHMS, Trainer  # Trainer: re-exported
from toolkit.checkpoint import (AVERAGED_KEY, CheckpointError, atomic_write_text, average_checkpoints, json_safe,
                                load_checkpoint, read_meta, save_checkpoint, versions)
from toolkit.dataclass_io import DictConfig
from toolkit.evaluation import EvaluationResult, evaluate
from toolkit.methods import CONFIG_DIR, ConfigKey, method as method_row, trainable_methods
from toolkit.selection import (AVERAGE_NAME, CANDIDATE_DIR, CandidatePool, candidate_name, checkpoint_score, choose,
                               late_checkpoints)

RUN_KEYS: tuple[str, ...] = ("method", "algorithm", "train_safety", "eval_safety", "timesteps", "eval_every",
                             "eval_episodes", "eval_seed", "test_episodes", "test_seed", "checkpoint_every",
                             "log_every", "select_top", "select_episodes", "select_seed", "select_average",
                             "world", "algo", "parent")
# The final re-selection (toolkit/selection.py) where a configuration does not set it: off.
SELECTION_DEFAULTS: dict[str, int | float] = {"select_top": 0, "select_episodes": 1000, "select_seed": 30000,
                                              "select_average": 0.0}
CSV_FIELDS: tuple[str, ...] = ("step", "wall_time_s", "split", "checkpoint", "episodes", "success_rate",
                               "mean_time_to_goal", "collisions", "collision_episodes", "coverage_rate",
                               "mean_return", "eval_time_s")
INTERRUPTED = 130
EPISODE_KEYS: tuple[str, ...] = ("return", "length", "success", "collisions")


# --- configuration ---------------------------------------------------------------------------------
def load_config(method: str, path: str | Path | None = None) -> dict[str, Any]:
    """The YAML defaults of ``method`` (or the file ``path``), validated; ``algorithm``, ``train_safety`` and
    ``eval_safety`` default to the method's row of the table of methods."""
    path = Path(path) if path else CONFIG_DIR / f"{method}.yaml"
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise SystemExit(f"config {path}: cannot read ({error})") from None
    if not isinstance(data, dict):
        raise SystemExit(f"config {path}: expected a mapping at the top level")
    data = _numbers(data)
    base = data.pop("base", None)
    if base is not None:  # "base: marl-rvo": start from that file (next to this one, else shipped), then override
        if not isinstance(base, str) or base == path.stem:
            raise SystemExit(f"config {path}: base must name another config file, got {base!r}")
        sibling = path.parent / f"{base}.yaml"
        parent = load_config(base, sibling if sibling.exists() else CONFIG_DIR / f"{base}.yaml")
        parent.pop("method", None)
        data = _merged(parent, data)
    unknown = sorted(set(data) - set(RUN_KEYS))
    if unknown:
        raise SystemExit(f"config {path}: unknown key(s) {unknown}; valid: {list(RUN_KEYS)}")
    if data.get("method", method) != method:
        raise SystemExit(f"config {path}: is for method {data['method']!r}, not {method!r}")
    row = method_row(method)
    if data.setdefault("algorithm", row.algorithm) != row.algorithm:
        raise SystemExit(f"config {path}: algorithm {data['algorithm']!r}, but {method} is trained by "
                         f"{row.algorithm!r} (toolkit/methods.py)")
    data.setdefault("train_safety", row.train_safety)
    data.setdefault("eval_safety", row.eval_safety)
    data.setdefault("world", {})
    data.setdefault("algo", {})
    return data


def _merged(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``override`` applied key by key (nested mappings merged, everything else replaced)."""
    out = dict(base)
    for key, value in override.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _numbers(value: Any) -> Any:
    """YAML 1.1 reads ``1e-3`` as a string: turn numeric-looking strings back into numbers."""
    if isinstance(value, dict):
        return {k: _numbers(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_numbers(v) for v in value]
    if isinstance(value, str):
        for kind in (int, float):
            try:
                return kind(value)
            except ValueError:
                pass
    return value


def apply_override(config: dict[str, Any], assignment: str) -> None:
    """Apply one ``key=value`` (``--set``); the value is parsed as YAML."""
    key, sep, text = assignment.partition("=")
    if not sep or not key:
        raise SystemExit(f"--set {assignment!r}: expected key=value")
    value = _numbers(yaml.safe_load(text)) if text.strip() else None
    path = key.split(".")
    if len(path) == 1 and path[0] not in RUN_KEYS:
        if path[0] in algo_class(config).__dataclass_fields__:
            path = ["algo", path[0]]
        elif path[0] in WorldConfig.__dataclass_fields__:
            path = ["world", path[0]]
        else:
            raise SystemExit(f"--set {key}: unknown key; use one of {list(RUN_KEYS)}, an algo.* or a world.* field")
    if path[0] not in RUN_KEYS:
        raise SystemExit(f"--set {key}: unknown top-level key {path[0]!r}; valid: {list(RUN_KEYS)}")
    node = config
    for part in path[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise SystemExit(f"--set {key}: {part!r} is not a mapping")
    node[path[-1]] = value


def _misplaced(section: str, keys: Any, fields: Any, home: str) -> None:
    """``SystemExit`` naming the keys of ``section`` that belong to the ``home`` section (``fields``)."""
    wrong = sorted(k for k in keys if k in fields)
    if wrong:
        raise SystemExit(f"{section} config: {home} setting(s) given under {section}: {', '.join(wrong)}; use "
                         + ", ".join(f"{home}.{k} (--set {home}.{k}=VALUE)" for k in wrong))


def world_configs(config: dict[str, Any]) -> tuple[WorldConfig, WorldConfig]:
    """(training world, evaluation world): the same world with the two safety modes.

    World errors are reported as such (``world config: ...``): unknown or misplaced keys, bad values, and
    robots and obstacles that do not fit in the workspace (checked by sampling one scenario).
    """
    world = copy.deepcopy(config["world"])
    _misplaced("world", [k for k in world if k not in WorldConfig.__dataclass_fields__],
               algo_class(config).__dataclass_fields__, "algo")
    try:
        base = WorldConfig().replace(**world)
        sample_scenarios(base, np.random.default_rng(0), 1)
        return base.replace(safety=config["train_safety"]), base.replace(safety=config["eval_safety"])
    except (TypeError, ValueError) as error:
        raise SystemExit(f"world config: {error}") from None


def algo_class(config: dict[str, Any]) -> type[DictConfig]:
    """The config dataclass of the run's ``algorithm`` (``ALGORITHMS``)."""
    try:
        return ALGORITHMS[config["algorithm"]].config_class()
    except KeyError:
        raise SystemExit(f"algorithm: unknown {config.get('algorithm')!r}; valid: {sorted(ALGORITHMS)}") from None


def build_trainer(config: dict[str, Any], world: WorldConfig) -> Trainer:
    """The run's trainer (``ALGORITHMS[config["algorithm"]]``) for the training world."""
    config_class = algo_class(config)
    trainer_class = ALGORITHMS[config["algorithm"]].trainer_class()
    _misplaced("algo", [k for k in config["algo"] if k not in config_class.__dataclass_fields__],
               WorldConfig.__dataclass_fields__, "world")
    try:
        return trainer_class(config_class.from_dict(config["algo"]), world)
    except (TypeError, ValueError) as error:
        raise SystemExit(f"algo config: {error}") from None


def build_parser() -> argparse.ArgumentParser:
    world = WorldConfig()
    parser = argparse.ArgumentParser(
        prog="python -m toolkit.train",
        description="Train a learned method of the table of methods (MARL, MARL+RVO, C-PPO and their variants) "
                    "into a run folder, validating it on the way and testing it on held-out episodes at the end.")
    parser.add_argument("method", choices=trainable_methods(), help=(
        "Learned method to train, a row of the table of methods in toolkit/methods.py. Default: none, it must be "
        "given."))
    parser.add_argument("--robots", type=int, help=(
        f"Number of robots N. Default: the YAML's world.robots ({world.robots} if it sets none); with --resume, "
        "the run's own."))
    parser.add_argument("--obstacles", type=int, help=(
        f"Number of obstacles K. Default: the YAML's world.obstacles ({world.obstacles} if it sets none); with "
        "--resume, the run's own."))
    parser.add_argument("--dynamics", choices=sorted(DYNAMICS), help=(
        f"Robot dynamics model. Default: the YAML's world.dynamics ({world.dynamics} if it sets none); with "
        "--resume, the run's own."))
    parser.add_argument("--seed", type=int, help=(
        "Run seed of the networks, the exploration and the training scenarios. Default: the YAML's algo.seed, "
        "else 0; with --resume, the run's own."))
    parser.add_argument("--timesteps", type=int, help=(
        "Total environment transitions to train for (B per batched world step). Default: the YAML's timesteps; "
        "with --resume, the run's own."))
    parser.add_argument("--out", type=Path, help=(
        "Run folder; --resume needs it. Default: runs/<method>_N<N>_K<K>_<dynamics>_s<seed>."))
    parser.add_argument("--config", type=Path, help=(
        "YAML file with the method's settings. Default: toolkit/configs/<method>.yaml."))
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=(
        "Override one entry of the configuration (repeatable): a dotted key into the YAML such as "
        "algo.hidden=64 or world.reward.heading_weight=0.5, the value read as YAML; a bare key is looked up at "
        "the top level, then in algo, then in world. Default: no overrides."))
    parser.add_argument("--resume", action="store_true", help=(
        "Continue the run in --out from its latest checkpoint with its saved configuration. Default: start a "
        "new run."))
    parser.add_argument("--init-from", type=Path, metavar="CHECKPOINT", help=(
        "Warm start: load the networks of this checkpoint (or of a run folder's best, else latest, checkpoint) "
        "before training; it may come from another team size or obstacle count (a curriculum: the 'set' "
        "networks load as they are, the MLPs are widened, toolkit/widen.py) and, with the 'set' networks, "
        "another dynamics model; the run records it as its parent. Default: freshly initialised networks."))
    parser.add_argument("--eval-every", type=int, help=(
        "Validation period in environment transitions; 0 runs only the final test. Default: the YAML's "
        "eval_every; with --resume, the run's own."))
    parser.add_argument("--eval-episodes", type=int, help=(
        "Episodes per validation. Default: the YAML's eval_episodes; with --resume, the run's own."))
    parser.add_argument("--num-envs", type=int, help=(
        "Number B of environments stepped together. Default: the YAML's algo.num_envs; with --resume, the run's "
        "own, which cannot change."))
    parser.add_argument("--time-limit", type=float, help=(
        "Stop training after this many minutes, then save and test. Default: no limit (train for --timesteps)."))
    parser.add_argument("--stop-at-success", type=float, metavar="RATE", help=(
        "End the run early, as at its time limit (latest/, the held-out test, results.json), at the first "
        "validation whose success rate is at least RATE (in [0, 1]); a curriculum stage stops there "
        "(toolkit/curriculum.py). Default: no such stop."))
    parser.add_argument("--finish-only", action="store_true", help=(
        "With --resume: train no further, only re-run the end of the run (the re-selection of select_top, the "
        "held-out test, results.json). Default: train on."))
    parser.add_argument("--no-progress", action="store_true", help="Hide the progress bar. Default: shown.")
    return parser


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.timesteps is not None and args.timesteps < 1:
        parser.error(f"--timesteps must be a positive number of environment transitions, got {args.timesteps}")
    if args.time_limit is not None and not args.time_limit > 0:
        parser.error(f"--time-limit must be a positive number of minutes, got {args.time_limit}")
    if args.stop_at_success is not None and not 0.0 <= args.stop_at_success <= 1.0:
        parser.error(f"--stop-at-success must be a success rate in [0, 1], got {args.stop_at_success}")
    if args.finish_only and not args.resume:
        parser.error("--finish-only re-runs the end of an existing run: it needs --resume --out DIR")
    return args


# Flags that leave a run's validations up to any transition it reaches unchanged (training is deterministic
# in the seed and the transition count) or that only name it: a recipe is a command without them and its seed.
_NOT_RECIPE: tuple[str, ...] = ("seed", "out", "time_limit", "no_progress")


def command_recipe(command: str) -> tuple[tuple[str, str], ...]:
    """What a ``python -m toolkit.train ...`` command line trains, as sorted ``(option, value)`` pairs: every
    option but the seed, the run folder, the time limit and the progress bar (``--set`` assignments as one
    sorted list). Two runs with equal recipes and different seeds are seeds of one recipe. ``ValueError`` for
    a line that is not such a command."""
    words = shlex.split(command)
    if words[:3] != ["python", "-m", "toolkit.train"]:
        raise ValueError(f"not a python -m toolkit.train command: {command!r}")
    try:
        args = build_parser().parse_args(words[3:])
    except SystemExit:
        raise ValueError(f"not a valid toolkit.train command: {command!r}") from None
    options = {k: v for k, v in vars(args).items() if k not in _NOT_RECIPE}
    options["overrides"] = sorted(options["overrides"])
    return tuple(sorted((k, str(v)) for k, v in options.items()))


def resolve_config(args: argparse.Namespace) -> tuple[dict[str, Any], Path]:
    """The run's configuration and folder from the YAML (or the saved run on --resume) and the flags."""
    if args.resume and args.init_from is not None:
        raise SystemExit("--init-from starts a new run from another checkpoint; it cannot be combined with --resume")
    if args.resume:
        if args.out is None:
            raise SystemExit("--resume needs --out DIR (the run folder to continue)")
        saved = args.out / "config.yaml"
        if not saved.is_file():
            raise SystemExit(f"--resume: {saved} does not exist (not a run folder)")
        config = _numbers(yaml.safe_load(saved.read_text()))
        for flag, key in (("robots", "robots"), ("obstacles", "obstacles"), ("dynamics", "dynamics")):
            value = getattr(args, flag)
            if value is not None and value != config["world"].get(key):
                raise SystemExit(f"--resume: --{flag} {value} differs from the run's {key}={config['world'].get(key)!r}")
        if args.seed is not None and args.seed != config["algo"].get("seed"):
            raise SystemExit(f"--resume: --seed {args.seed} differs from the run's seed {config['algo'].get('seed')}")
        if args.num_envs is not None and args.num_envs != config["algo"].get("num_envs"):
            raise SystemExit("--resume: --num-envs cannot change in a resumed run")
    else:
        config = load_config(args.method, args.config)
        for flag in ("robots", "obstacles", "dynamics"):
            if getattr(args, flag) is not None:
                config["world"][flag] = getattr(args, flag)
        config["algo"]["seed"] = args.seed if args.seed is not None else config["algo"].get("seed", 0)
        if args.num_envs is not None:
            config["algo"]["num_envs"] = args.num_envs
    if config.get("method") != args.method:
        raise SystemExit(f"run is for method {config.get('method')!r}, not {args.method!r}")
    for key, value in SELECTION_DEFAULTS.items():  # a YAML without them, or a run saved before they existed
        config.setdefault(key, value)
    for flag, key in (("timesteps", "timesteps"), ("eval_every", "eval_every"), ("eval_episodes", "eval_episodes")):
        if getattr(args, flag) is not None:
            config[key] = getattr(args, flag)
    for assignment in args.overrides:
        apply_override(config, assignment)
    timesteps = config.get("timesteps")
    if not isinstance(timesteps, int) or isinstance(timesteps, bool) or timesteps < 1:
        raise SystemExit(f"timesteps: must be a positive number of environment transitions, got {timesteps!r}")
    for key, least in (("select_top", 0), ("select_episodes", 1), ("select_seed", 0)):
        value = config.get(key)
        if not isinstance(value, int) or isinstance(value, bool) or value < least:
            raise SystemExit(f"{key}: must be an integer >= {least}, got {value!r}")
    share = config.get("select_average")
    if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0.0 <= share < 1.0:
        raise SystemExit(f"select_average: must be a share of the run's transitions in [0, 1) (0: no averaged "
                         f"candidate), got {share!r}")
    if config["select_top"] and _overlap((config["select_seed"], config["select_episodes"]),
                                         (config.get("test_seed", 0), config.get("test_episodes", 0))):
        raise SystemExit(f"select_seed: the selection episodes {config['select_seed']}+i (i < "
                         f"{config['select_episodes']}) overlap the held-out test's {config.get('test_seed')}+i "
                         f"(i < {config.get('test_episodes')}); the test must not take part in the choice")
    defaults = WorldConfig()
    try:
        key = ConfigKey.of({"robots": defaults.robots, "obstacles": defaults.obstacles, "dynamics": defaults.dynamics,
                            **config["world"]})
    except (TypeError, ValueError) as error:
        raise SystemExit(f"world config: {error}") from None
    out = args.out or Path("runs") / key.run_name(args.method, config["algo"]["seed"])
    return config, out


# --- the run ---------------------------------------------------------------------------------------
class Run:
    """One training run: its folder, logs, evaluations and checkpoints."""

    def __init__(self, config: dict[str, Any], out: Path, command: str, progress: bool) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.config, self.out, self.command = config, out, command
        self.method = config["method"]
        self.train_world, self.eval_world = world_configs(config)
        self.trainer = build_trainer(config, self.train_world)
        out.mkdir(parents=True, exist_ok=True)
        self.writer = SummaryWriter(str(out / "tb"))
        self.trainer.set_logger(str(out / "tb"))
        self.progress = progress
        self.start = time.perf_counter()
        self.previous_wall = 0.0
        self.best: tuple[float, ...] | None = None
        self.candidates = CandidatePool(int(config["select_top"]))
        self.last_eval: dict[str, Any] | None = None
        self.finish_requested = False  # set by SIGUSR1: end as if the time limit had passed
        self._last_log_steps, self._last_log_time = 0, time.perf_counter()

    # bookkeeping files
    def write_run_files(self, resumed: bool) -> None:
        atomic_write_text(self.out / "config.yaml", yaml.safe_dump(self.config, sort_keys=False))
        with open(self.out / "command.txt", "a") as handle:
            handle.write(("# resumed\n" if resumed else "") + self.command + "\n")
        info = versions()
        try:
            info["git_commit"] = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                                cwd=Path(__file__).resolve().parents[1], timeout=5).stdout.strip() or None
        except (OSError, subprocess.SubprocessError):
            info["git_commit"] = None
        atomic_write_text(self.out / "versions.json", json.dumps(info, indent=2) + "\n")

    @property
    def wall_time(self) -> float:
        return self.previous_wall + time.perf_counter() - self.start

    # checkpoints
    @property
    def chain_wall_time(self) -> float:
        """Wall time of this run plus that of every warm-start ancestor (s): what the result cost."""
        return self.wall_time + float((self.config.get("parent") or {}).get("chain_wall_time_s", 0.0))

    def warm_start(self, path: Path) -> None:
        """``--init-from``: load a checkpoint's networks (actors, critics, targets) and record it as the parent."""
        checkpoint = load_checkpoint(path)
        meta = checkpoint.meta
        if meta.get("algorithm") != self.config["algorithm"]:
            raise CheckpointError(f"--init-from {path}: a {meta.get('algorithm')!r} checkpoint cannot start a "
                                  f"{self.config['algorithm']!r} run")
        self.trainer.warm_start(checkpoint.model, meta)
        self.config["parent"] = {
            "checkpoint": str(checkpoint.path), "method": meta.get("method"),
            "key": ConfigKey.of(meta.get("world", {})).name,
            "steps": meta.get("steps"), "wall_time_s": meta.get("wall_time_s"),
            "chain_wall_time_s": float(meta.get("chain_wall_time_s", meta.get("wall_time_s", 0.0)) or 0.0),
            "files": meta.get("files")}

    def meta(self, evaluation: dict[str, Any] | None = None) -> dict[str, Any]:
        t = self.trainer
        return {"method": self.method, "algorithm": self.config["algorithm"], "world": self.train_world.to_dict(),
                "train_safety": self.config["train_safety"], "inference_safety": self.config["eval_safety"],
                "algo": t.config.to_dict(), "obs_dim": t.obs_dim, "action_dim": t.action_dim,
                "command": self.command, "seed": t.config.seed, "wall_time_s": round(self.wall_time, 3),
                "chain_wall_time_s": round(self.chain_wall_time, 3), "parent": self.config.get("parent"),
                "steps": t.steps, "updates": t.updates,
                "evaluation": evaluation, "best_score": None if self.best is None else list(self.best)}

    def save(self, name: str, evaluation: dict[str, Any] | None = None, training: bool = True) -> None:
        """Checkpoint ``out/name`` (with the optimizer state unless ``training`` is False; the replay buffer
        goes only into ``latest/``)."""
        t = self.trainer
        save_checkpoint(self.out / name, t.model_state(), self.meta(evaluation),
                        training=t.training_state() if training else None,
                        replay=t.replay_state() if name == "latest" else None)

    def restore(self) -> None:
        """Continue from ``out/latest`` (``--resume``)."""
        checkpoint = load_checkpoint(self.out / "latest", method=self.method, world_config=self.train_world,
                                     training=True, replay=True)
        self.trainer.load(checkpoint.model, checkpoint.training, checkpoint.replay)
        self.previous_wall = float(checkpoint.meta.get("wall_time_s", 0.0))
        self.last_eval = checkpoint.meta.get("evaluation")  # the last validation that finished before the save
        score = checkpoint.meta.get("best_score")
        if score is None and (self.out / "best").is_dir():
            score = read_meta(self.out / "best").get("best_score")
        self.best = None if score is None else tuple(float(x) for x in score)
        for folder in sorted((self.out / CANDIDATE_DIR).glob("step_*")):
            try:
                evaluation = read_meta(folder).get("evaluation")
            except (CheckpointError, OSError, ValueError):
                evaluation = None
            if evaluation is None:  # a candidate cut mid-save: not a candidate
                shutil.rmtree(folder, ignore_errors=True)
                continue
            self.offer_candidate(folder.name, checkpoint_score(evaluation))

    # evaluation
    def evaluate(self, split: str, checkpoint: str = "current", policy: Any = None,
                 step: int | None = None) -> EvaluationResult:
        """Evaluate on the ``split``'s stream ("val", "select" or "test"), logged as a row of
        ``evaluations.csv`` at ``step`` (default: the trainer's) and to TensorBoard."""
        from toolkit.learned import CallablePolicy

        c = self.config
        episodes, seed = {"val": (c["eval_episodes"], c["eval_seed"]), "select": (c["select_episodes"], c["select_seed"]),
                          "test": (c["test_episodes"], c["test_seed"])}[split]
        policy = policy or CallablePolicy(self.trainer.act, c["eval_safety"])
        result = evaluate(policy, self.eval_world, episodes=episodes, seed=seed, safety=c["eval_safety"])
        summary = result.summary()
        step = self.trainer.steps if step is None else step
        row = {**{k: summary[k] for k in CSV_FIELDS if k in summary}, "step": step,
               "wall_time_s": round(self.wall_time, 1), "split": split, "checkpoint": checkpoint,
               "eval_time_s": round(result.wall_time_s, 2)}
        path = self.out / "evaluations.csv"
        new = not path.exists()
        with open(path, "a", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=CSV_FIELDS)
            if new:
                writer.writeheader()
            writer.writerow(row)
        prefix = "eval" if split == "val" else f"{split}_{checkpoint}"
        for key in ("success_rate", "mean_time_to_goal", "collisions", "coverage_rate", "mean_return"):
            value = summary[key]
            if not (isinstance(value, float) and math.isnan(value)):
                self.writer.add_scalar(f"{prefix}/{key}", value, step)
        self.writer.flush()
        self.say(f"[{split} {checkpoint}] step {step}: success {summary['success_rate']:.3f} "
                 f"time-to-goal {summary['mean_time_to_goal']:.2f} s collisions {summary['collisions']} "
                 f"coverage {summary['coverage_rate']:.3f} return {summary['mean_return']:.1f} "
                 f"({result.wall_time_s:.1f}s, wall {self.wall_time / 60:.1f} min)")
        return result

    def validate(self) -> None:
        result = self.evaluate("val")
        summary = {"step": self.trainer.steps, **result.summary()}
        self.last_eval = summary
        score = checkpoint_score(summary)
        if self.best is None or score > self.best:
            self.best = score
            self.save("best", summary)
        self.offer_candidate(candidate_name(self.trainer.steps), score, summary)

    def offer_candidate(self, name: str, score: tuple[float, ...], summary: dict[str, Any] | None = None) -> None:
        """Offer ``candidates/name`` to the pool: with ``summary`` (a validation of the current networks) it is
        saved if it joins; the folders it pushes out are deleted, and so is ``name``'s own if the pool
        (``select_top`` > 0) does not take it (a resumed run with a smaller ``select_top``)."""
        joined, evicted = self.candidates.offer(name, score)
        if joined and summary is not None:
            self.save(f"{CANDIDATE_DIR}/{name}", summary, training=False)
        if self.candidates.capacity and not joined:
            evicted.append(name)
        for old in evicted:
            shutil.rmtree(self.out / CANDIDATE_DIR / old, ignore_errors=True)

    def reselect(self) -> dict[str, Any] | None:
        """The final re-selection (``toolkit/selection.py``): the candidates, ``best/``, ``latest/`` and (with
        ``select_average``) the weight average of the late ones in ``average/`` on the selection stream; the
        winner is copied into ``best/``. Returns its record (None when ``select_top`` is 0 or nothing was
        validated)."""
        from toolkit.policy import make_policy

        c = self.config
        if not c["select_top"] or not (self.out / "best").is_dir():
            return None
        folders = {"best": self.out / "best", "latest": self.out / "latest"}
        folders.update((name, self.out / CANDIDATE_DIR / name) for name in sorted(self.candidates.members))
        metas = {name: read_meta(folder) for name, folder in folders.items()}
        # an average is made of plain checkpoints only (best/ may be an earlier re-selection's average)
        plain = {name: int(meta["steps"]) for name, meta in metas.items() if AVERAGED_KEY not in meta}
        late = late_checkpoints(plain, float(c["select_average"])) if c["select_average"] else []
        shutil.rmtree(self.out / AVERAGE_NAME, ignore_errors=True)  # an earlier re-selection's average
        if len(late) >= 2:
            folders[AVERAGE_NAME] = average_checkpoints([folders[name] for name in late], self.out / AVERAGE_NAME)
            metas[AVERAGE_NAME] = read_meta(folders[AVERAGE_NAME])
        # what was already evaluated: best/ is usually one of the candidates; an average is known by its sources
        seen: set[int | tuple[int, ...]] = set()
        rows: list[dict[str, Any]] = []
        scores = {}
        for name, folder in folders.items():
            meta = metas[name]
            steps = int(meta["steps"])
            sources = [int(source["steps"]) for source in meta.get(AVERAGED_KEY) or []]
            key = tuple(sources) if sources else steps
            if key in seen:
                continue
            seen.add(key)
            summary = self.evaluate("select", name, policy=make_policy(self.method, checkpoint=folder),
                                    step=steps).summary()
            scores[name] = checkpoint_score(summary)
            validation = meta.get("evaluation") or {}
            row = {"checkpoint": name, "steps": steps, "validation_success": validation.get("success_rate"),
                   "selection_success": summary["success_rate"],
                   "selection_time_to_goal": summary["mean_time_to_goal"]}
            if sources:
                row["averaged_steps"] = sources
            rows.append(row)
        chosen = choose(scores)
        if chosen != "best":
            _replace_checkpoint(folders[chosen], self.out / "best")
        self.say(f"[select] {chosen} ({read_meta(self.out / 'best')['steps']} transitions) becomes best/")
        return {"episodes": c["select_episodes"], "seed": c["select_seed"], "top": c["select_top"],
                "average": c["select_average"], "chosen": chosen, "candidates": rows}

    def say(self, message: str) -> None:
        from tqdm import tqdm

        tqdm.write(message, file=sys.stdout)
        sys.stdout.flush()

    def log_training(self) -> None:
        t = self.trainer
        now = time.perf_counter()
        rate = (t.steps - self._last_log_steps) / max(now - self._last_log_time, 1e-9)
        self._last_log_steps, self._last_log_time = t.steps, now
        self.writer.add_scalar("time/env_steps_per_s", rate, t.steps)
        for key, value in t.scalars().items():
            self.writer.add_scalar(key, value, t.steps)
        if t.finished:
            for key in EPISODE_KEYS:
                self.writer.add_scalar(f"train/episode_{key}", float(np.mean([e[key] for e in t.finished])), t.steps)
            t.finished.clear()

    # the loop
    def request_finish(self, signum: int = 0, frame: Any = None) -> None:
        """End the training loop at the next batched step, then finish normally (the SIGUSR1 handler)."""
        self.finish_requested = True

    def train(self, time_limit_s: float | None, stop_at_success: float | None = None) -> bool:
        """Train to ``timesteps``; returns False if stopped by the time limit, by ``request_finish`` or by the
        first validation with a success rate of at least ``stop_at_success``."""
        from tqdm import tqdm

        c = self.config
        total = int(c["timesteps"])
        t = self.trainer
        # due after the last finished validation: one that Ctrl-C cut before its row is due at once on resume
        validated = int((self.last_eval or {}).get("step", 0))
        due = {"eval": _next_multiple(validated, c["eval_every"]), "save": _next_multiple(t.steps, c["checkpoint_every"]),
               "log": _next_multiple(t.steps, c["log_every"])}
        bar = tqdm(total=total, initial=min(t.steps, total), unit="step", unit_scale=True, disable=not self.progress,
                   mininterval=1.0 if sys.stderr.isatty() else 30.0, dynamic_ncols=True)
        state = {"shown": min(t.steps, total), "limited": False}
        deadline = None if time_limit_s is None else time.perf_counter() + time_limit_s

        class TimeLimit(Exception):
            pass

        def validate_if_due(steps: int) -> None:
            if steps >= due["eval"]:
                self.validate()
                bar.set_postfix(val_success=f"{self.last_eval['success_rate']:.2f}")
                due["eval"] = _next_multiple(steps, c["eval_every"])
                if stop_at_success is not None and self.last_eval["success_rate"] >= stop_at_success:
                    raise TimeLimit(f"validation success {self.last_eval['success_rate']:.3f} >= "
                                    f"--stop-at-success {stop_at_success}")

        def hook(trainer: Any) -> None:
            steps = trainer.steps
            bar.update(min(steps, total) - state["shown"])  # a last batched step may pass the total: keep it
            state["shown"] = min(steps, total)
            if steps >= due["log"]:
                self.log_training()
                due["log"] = _next_multiple(steps, c["log_every"])
            validate_if_due(steps)
            if steps >= due["save"]:
                self.save("latest", self.last_eval)
                due["save"] = _next_multiple(steps, c["checkpoint_every"])
            if deadline is not None and time.perf_counter() > deadline:
                raise TimeLimit("time limit reached")
            if self.finish_requested:
                raise TimeLimit("finish requested (SIGUSR1)")

        try:
            validate_if_due(t.steps)  # a validation cut by Ctrl-C, at the step it was due
            t.learn(total, hook)
        except TimeLimit as stop:
            state["limited"] = True
            self.say(f"{stop} at step {t.steps} ({self.wall_time / 60:.1f} min)")
        finally:
            bar.close()
        return not state["limited"]

    def finish(self) -> dict[str, Any]:
        """Final checkpoint, re-selection (``select_top``), test of latest and best, ``results.json``; the
        wall time it reports includes the re-selection."""
        from toolkit.policy import make_policy

        c = self.config
        if c["eval_every"] and (self.last_eval is None or self.last_eval.get("step") != self.trainer.steps):
            self.validate()
        self.save("latest", self.last_eval)
        selection = self.reselect()  # part of what the run costs: inside its wall time, unlike the test
        results: dict[str, Any] = {"steps": self.trainer.steps, "wall_time_s": round(self.wall_time, 1),
                                   "chain_wall_time_s": round(self.chain_wall_time, 1)}
        if c.get("parent"):
            results["parent"] = c["parent"]
        if selection is not None:
            results["selection"] = selection
        results["test_latest"] = self.evaluate("test", "latest").summary()
        if (self.out / "best").is_dir():
            best = make_policy(self.method, checkpoint=self.out / "best")
            results["best_steps"] = read_meta(self.out / "best")["steps"]
            results["test_best"] = self.evaluate("test", "best", policy=best, step=results["best_steps"]).summary()
        atomic_write_text(self.out / "results.json", json.dumps(json_safe(results), indent=2, allow_nan=False) + "\n")
        return results

    def close(self) -> None:
        self.writer.close()


def _overlap(a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether the seed ranges ``start + i`` (``i < count``) of ``a = (start, count)`` and ``b`` share a seed."""
    return a[0] < b[0] + b[1] and b[0] < a[0] + a[1]


def _replace_checkpoint(source: Path, target: Path) -> None:
    """Make ``target`` a copy of the checkpoint ``source`` (its model, optimizer state and meta, not a replay
    buffer), swapped in by renames so a crash leaves either the old or the new checkpoint."""
    staging = target.with_name(target.name + ".new")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    for name in ("model.pt", "training.pt", "meta.json"):  # meta.json last, as save_checkpoint writes it
        if (source / name).is_file():
            shutil.copy2(source / name, staging / name)
    old = target.with_name(target.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if target.exists():
        target.rename(old)
    staging.rename(target)
    shutil.rmtree(old, ignore_errors=True)


def _next_multiple(steps: int, every: int) -> int:
    """The next step count at which a periodic action is due; ``every <= 0`` never triggers."""
    if not every or every <= 0:
        return sys.maxsize
    return (steps // every + 1) * every


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    config, out = resolve_config(args)
    if not args.resume and (out / "latest" / "meta.json").exists():
        raise SystemExit(f"{out} already holds a run (latest/ exists); use --resume to continue it or another --out")
    command = "python -m toolkit.train " + shlex.join(argv)
    run = Run(config, out, command, progress=not args.no_progress)
    handlers = {signal.SIGTERM: _raise_interrupt, signal.SIGUSR1: run.request_finish} if _main_thread() else {}
    previous = {signum: signal.signal(signum, handler) for signum, handler in handlers.items()}
    try:
        if args.resume:
            try:
                run.restore()
            except (CheckpointError, FileNotFoundError) as error:
                raise SystemExit(f"--resume: {error}") from None
            run.say(f"resumed {out} at step {run.trainer.steps}")
        elif args.init_from is not None:
            try:
                run.warm_start(args.init_from)
            except (CheckpointError, FileNotFoundError) as error:
                raise SystemExit(f"--init-from: {error}") from None
            run.say(f"warm start from {run.config['parent']['checkpoint']} ({run.config['parent']['key']})")
        run.write_run_files(resumed=args.resume)
        buffer = getattr(run.trainer, "buffer", None)
        if getattr(run.trainer.config, "save_replay", False) and buffer is not None:
            run.say(f"save_replay: the replay buffer (up to {buffer.nbytes / 2 ** 30:.1f} GiB) is written into latest/ "
                    f"with every checkpoint (checkpoint_every {config['checkpoint_every']:,} transitions); a larger "
                    "checkpoint_every makes the writes rarer")
        try:
            if not args.finish_only:
                run.train(None if args.time_limit is None else args.time_limit * 60.0, args.stop_at_success)
        except KeyboardInterrupt:
            try:
                run.save("latest", run.last_eval)
            except KeyboardInterrupt:  # a second Ctrl-C came during the save: held until it was written
                pass
            run.say(f"interrupted at step {run.trainer.steps}; saved {out / 'latest'}; continue with:\n  "
                    f"python -m toolkit.train {args.method} --out {shlex.quote(str(out))} --resume")
            return INTERRUPTED
        try:
            results = run.finish()
        except KeyboardInterrupt:
            run.say(f"interrupted during the final test; {out / 'latest'} is saved")
            return INTERRUPTED
        run.say(json.dumps(json_safe(results), indent=2))
        return 0
    finally:
        run.close()
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    sys.exit(main())
