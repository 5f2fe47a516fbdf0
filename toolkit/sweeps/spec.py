"""Sweep files: a grid of ``toolkit.train`` trials, read from YAML and validated.

A sweep file (``toolkit/sweeps/smoke.yaml``, ``toolkit/sweeps/paper.yaml``)::

    name: smoke
    out: runs/sweeps/smoke        # default output folder (relative to the working directory); --out overrides
    keep_replay: false            # finished trials drop latest/replay.pt (it is only needed to resume)
    defaults:                     # trial settings for every trial ...
      threads: 1
      set: {checkpoint_every: 160}
    methods:                      # ... then per method ...
      cppo: {timesteps: 256, set: {algo.n_steps: 16}}
    grids:                        # ... then per grid; every grid is the product of its five lists
      - methods: [marl-rvo, cppo]
        robots: [3]
        obstacles: [2, 3]
        dynamics: [holonomic]
        seeds: [0, 1, 2]
        time_limit: 10            # a trial setting of this grid only

Trial settings (``TrialSettings``): ``threads`` (CPU threads of one trial: torch/OpenMP threads and the
CPUs a trial reserves), ``timesteps`` (environment transitions), ``time_limit`` (minutes of training,
counted over resumes), ``eval_every``, ``eval_episodes``, ``num_envs`` (the ``toolkit.train`` flags of
the same names; unset: the method's YAML) and ``set`` (``--set`` overrides, a mapping ``key: value``;
merged key by key from defaults to method to grid). A trial is named like a hand-started run,
``<method>_N<N>_K<K>_<dynamics>_s<seed>``; grids may overlap (a trial named twice with the same settings
counts once; with different settings it is an error).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import yaml

from envs.dynamics import DYNAMICS
from toolkit.methods import ConfigKey, trainable_methods

SWEEP_DIR = Path(__file__).resolve().parent
TOP_KEYS: tuple[str, ...] = ("name", "out", "keep_replay", "defaults", "methods", "grids")
AXES: tuple[str, ...] = ("methods", "robots", "obstacles", "dynamics", "seeds")
SETTING_KEYS: tuple[str, ...] = ("threads", "timesteps", "time_limit", "eval_every", "eval_episodes", "num_envs", "set")


class SweepError(ValueError):
    """A sweep file that cannot be run; the message names the file and the offending key."""


@dataclass(frozen=True)
class TrialSettings:
    """How one trial trains (see the module docstring); ``None``: the method's YAML decides."""

    threads: int = 1  # CPU threads (torch, OpenMP) and the CPUs the trial reserves
    timesteps: int | None = None  # environment transitions
    time_limit: float | None = None  # minutes of training, counted over resumes
    eval_every: int | None = None  # validation period, environment transitions
    eval_episodes: int | None = None
    num_envs: int | None = None  # B
    overrides: tuple[tuple[str, Any], ...] = ()  # --set key=value, in order

    def merged(self, data: Mapping[str, Any], where: str) -> "TrialSettings":
        """These settings with ``data`` (a ``defaults``/``methods``/grid mapping) applied on top."""
        changes: dict[str, Any] = {}
        for key in SETTING_KEYS:
            if key not in data or key == "set":
                continue
            value = data[key]
            if value is None:
                changes[key] = None
                continue
            if key == "time_limit":
                if isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0:
                    raise SweepError(f"{where}.time_limit: expected minutes > 0, got {value!r}")
                changes[key] = float(value)
            else:
                minimum = 0 if key == "eval_every" else 1
                if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                    raise SweepError(f"{where}.{key}: expected an integer >= {minimum}, got {value!r}")
                changes[key] = value
        if changes.get("threads", 1) is None:
            raise SweepError(f"{where}.threads: expected an integer >= 1, got None")
        overrides = dict(self.overrides)
        extra = data.get("set") or {}
        if not isinstance(extra, Mapping):
            raise SweepError(f"{where}.set: expected a mapping key: value (e.g. algo.hidden: 64), got {extra!r}")
        for key, value in extra.items():
            if not isinstance(key, str) or not key or "=" in key:
                raise SweepError(f"{where}.set: bad key {key!r}")
            if key in ("torch_threads", "algo.torch_threads"):
                raise SweepError(f"{where}.set.{key}: use the trial setting 'threads' (it also sets OMP_NUM_THREADS "
                                 "and the CPUs the trial reserves)")
            overrides.pop(key, None)
            overrides[key] = value
        return replace(self, **changes, overrides=tuple(overrides.items()))


@dataclass(frozen=True)
class Trial:
    """One ``toolkit.train`` run of the grid."""

    method: str
    robots: int
    obstacles: int
    dynamics: str
    seed: int
    settings: TrialSettings = field(default_factory=TrialSettings)

    @property
    def name(self) -> str:
        """The run folder's name, as ``toolkit.train`` names a hand-started run."""
        return ConfigKey(self.robots, self.obstacles, self.dynamics).run_name(self.method, self.seed)

    def train_args(self, folder: Path, resume: bool = False, time_limit: float | None = None) -> list[str]:
        """The ``toolkit.train`` arguments (after ``python -m toolkit.train``) that train into ``folder``.

        ``time_limit`` (minutes) replaces the settings' limit (a resumed trial gets what is left of it).
        """
        args = [self.method, "--robots", str(self.robots), "--obstacles", str(self.obstacles), "--dynamics",
                self.dynamics, "--seed", str(self.seed), "--out", str(folder), *self.option_args(time_limit),
                "--no-progress"]
        return args + (["--resume"] if resume else [])

    def option_args(self, time_limit: float | None = None) -> list[str]:
        """The budget, evaluation and ``--set`` flags of the settings (threads included)."""
        s = self.settings
        args: list[str] = []
        for flag, value in (("--timesteps", s.timesteps), ("--eval-every", s.eval_every),
                            ("--eval-episodes", s.eval_episodes), ("--num-envs", s.num_envs),
                            ("--time-limit", s.time_limit if time_limit is None else time_limit)):
            if value is not None:
                args += [flag, f"{value:g}" if isinstance(value, float) else str(value)]
        for key, value in s.overrides:
            args += ["--set", f"{key}={json.dumps(value)}"]  # JSON is YAML: toolkit.train parses it back
        return args + ["--set", f"algo.torch_threads={s.threads}"]


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file: its trials seed-major (every configuration's seed 0 first, then seed 1, ...;
    grid order within a seed), so a sweep cut short holds one run of each configuration before repeats."""

    name: str
    path: Path
    out: Path  # default output folder
    trials: tuple[Trial, ...]
    keep_replay: bool = False


def resolve_sweep_path(text: str | Path) -> Path:
    """A sweep file named by path, or by name of a shipped one (``smoke`` -> ``toolkit/sweeps/smoke.yaml``)."""
    path = Path(text)
    if path.is_file():
        return path
    shipped = SWEEP_DIR / f"{text}.yaml"
    if not path.suffix and shipped.is_file():
        return shipped
    choices = sorted(p.stem for p in SWEEP_DIR.glob("*.yaml"))
    raise SweepError(f"sweep {text}: no such file (shipped sweeps: {choices})")


def load_sweep(text: str | Path) -> Sweep:
    """Read and validate a sweep file (``SweepError`` naming the key on bad input)."""
    path = resolve_sweep_path(text)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise SweepError(f"sweep {path}: cannot read ({error})") from None
    if not isinstance(data, dict):
        raise SweepError(f"sweep {path}: expected a mapping at the top level")
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise SweepError(f"sweep {path}: unknown key(s) {unknown}; valid: {list(TOP_KEYS)}")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise SweepError(f"sweep {path}: name must be a non-empty string, got {name!r}")
    keep_replay = data.get("keep_replay", False)
    if not isinstance(keep_replay, bool):
        raise SweepError(f"sweep {path}: keep_replay must be true or false, got {keep_replay!r}")
    out = data.get("out", f"runs/sweeps/{name}")
    if not isinstance(out, str) or not out:
        raise SweepError(f"sweep {path}: out must be a folder path, got {out!r}")

    methods_known = trainable_methods()
    defaults = TrialSettings().merged(_settings(data.get("defaults") or {}, f"{path}: defaults"), f"{path}: defaults")
    per_method = data.get("methods") or {}
    if not isinstance(per_method, Mapping):
        raise SweepError(f"sweep {path}: methods must map a method name to its trial settings")
    for method in per_method:
        if method not in methods_known:
            raise SweepError(f"sweep {path}: methods.{method}: unknown method; valid: {list(methods_known)}")
    grids = data.get("grids")
    if not isinstance(grids, list) or not grids:
        raise SweepError(f"sweep {path}: grids must be a non-empty list of grids")

    trials: dict[str, Trial] = {}
    for index, grid in enumerate(grids):
        where = f"{path}: grids[{index}]"
        if not isinstance(grid, Mapping):
            raise SweepError(f"{where}: expected a mapping with {list(AXES)}")
        unknown = sorted(set(grid) - set(AXES) - set(SETTING_KEYS))
        if unknown:
            raise SweepError(f"{where}: unknown key(s) {unknown}; valid: {list(AXES + SETTING_KEYS)}")
        axes = {axis: _axis(grid, axis, where) for axis in AXES}
        for method in axes["methods"]:
            if method not in methods_known:
                raise SweepError(f"{where}.methods: unknown method {method!r}; valid: {list(methods_known)}")
        for dynamics in axes["dynamics"]:
            if dynamics not in DYNAMICS:
                raise SweepError(f"{where}.dynamics: unknown dynamics {dynamics!r}; valid: {sorted(DYNAMICS)}")
        for axis in ("robots", "obstacles", "seeds"):
            minimum = 1 if axis == "robots" else 0
            for value in axes[axis]:
                if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                    raise SweepError(f"{where}.{axis}: expected integers >= {minimum}, got {value!r}")
        for method, robots, obstacles, dynamics, seed in itertools.product(*(axes[a] for a in AXES)):
            settings = defaults
            if method in per_method:
                settings = settings.merged(_settings(per_method[method], f"{path}: methods.{method}"),
                                           f"{path}: methods.{method}")
            settings = settings.merged(grid, where)
            trial = Trial(method, robots, obstacles, dynamics, seed, settings)
            if trial.name in trials and trials[trial.name] != trial:
                raise SweepError(f"{where}: trial {trial.name} is also in an earlier grid with other settings")
            trials.setdefault(trial.name, trial)
    ordered = sorted(trials.values(), key=lambda trial: trial.seed)  # stable: grid order within a seed
    return Sweep(name=name, path=path, out=Path(out), trials=tuple(ordered), keep_replay=keep_replay)


def _settings(data: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        raise SweepError(f"{where}: expected a mapping of trial settings {list(SETTING_KEYS)}, got {data!r}")
    unknown = sorted(set(data) - set(SETTING_KEYS))
    if unknown:
        raise SweepError(f"{where}: unknown trial setting(s) {unknown}; valid: {list(SETTING_KEYS)}")
    return data


def _axis(grid: Mapping[str, Any], axis: str, where: str) -> list[Any]:
    if axis not in grid:
        raise SweepError(f"{where}: missing {axis!r} (every grid names {list(AXES)})")
    values = grid[axis]
    values = values if isinstance(values, list) else [values]
    if not values:
        raise SweepError(f"{where}.{axis}: empty list")
    return values
