"""Loading the result files behind ``docs/RESULTS.md``: compare reports, baselines, the bench file and the
shipped checkpoints' records, each checked for the fields the document uses (``ResultsError`` names the file);
whether a configuration's comparison is current (``stale_reason``); the commands that produce each file."""

from __future__ import annotations

import json
import os
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from evaluate.stats import bootstrap_mean_interval, wilson_interval
from toolkit.methods import ConfigKey, default_compare_methods, learned_methods

LEARNED = learned_methods()  # the table of methods (toolkit/methods.py)
EPISODES = 500
WORKERS = 2
REQUIRED = ("episodes", "success_rate", "collisions", "collision_episodes", "time_to_goal",
            "projections_per_episode", "step_ms")
TIME_KEYS = ("mean", "median", "p25", "p75")
MADDPG_BENCH = "bench_maddpg.json"  # python -m evaluate.bench --only maddpg_... (RESULTS/)
UNKNOWN_CPU = "unknown CPU (recorded before result files named their CPU)"
# --run: the eight configurations the paper trains (all methods each): N = 3, 4, 5 with K = 3; N = 3 with
# K = 2, 4; N = 3 unicycle with K = 2, 3, 4.
RUN_CONFIGS = (ConfigKey(3, 3, "holonomic"), ConfigKey(4, 3, "holonomic"), ConfigKey(5, 3, "holonomic"),
               ConfigKey(3, 2, "holonomic"), ConfigKey(3, 4, "holonomic"), ConfigKey(3, 2, "unicycle"),
               ConfigKey(3, 3, "unicycle"), ConfigKey(3, 4, "unicycle"))


class ResultsError(ValueError):
    """A malformed or inconsistent input file (the message names it)."""


@dataclass
class Measurement:
    method: str
    record: dict[str, Any]
    path: Path
    episodes: int
    seed: int

    @property
    def successes(self) -> int:
        per = self.per_episode
        return sum(per["success"]) if per else int(round(self.record["success_rate"] * self.record["episodes"]))

    @property
    def ttg(self) -> float | None:
        return self.record["time_to_goal"]["mean"]

    @property
    def success_interval(self) -> tuple[float, float]:
        """95% Wilson interval of the success rate (from the record, or computed for older files)."""
        ci = self.record.get("success_interval")
        if isinstance(ci, dict) and ci.get("low") is not None:
            return float(ci["low"]), float(ci["high"])
        wilson = wilson_interval(self.successes, int(self.record["episodes"]))
        return wilson.low, wilson.high

    @property
    def ttg_interval(self) -> tuple[float | None, float | None, int]:
        """95% bootstrap interval of the mean time to goal and the successful episodes it rests on (from the
        record, or computed from ``per_episode`` for older files; no interval without either)."""
        ci = self.record.get("time_to_goal_interval")
        if isinstance(ci, dict) and "count" in ci:
            return ci.get("low"), ci.get("high"), int(ci["count"])
        per = self.per_episode
        if per is None:
            return None, None, self.successes
        times = [t for t, won in zip(per["time_to_goal_s"], per["success"]) if won]
        interval = bootstrap_mean_interval(times)
        return (None, None, 0) if interval is None else (interval.low, interval.high, interval.count)

    @property
    def safety(self) -> str | None:
        """The world safety mode the method ran under (``None`` in files older than the record's ``safety``)."""
        return self.record.get("safety")

    @property
    def per_episode(self) -> dict[str, list[Any]] | None:
        per = self.record.get("per_episode")
        if isinstance(per, dict) and all(isinstance(per.get(k), list) and len(per[k]) == self.record["episodes"]
                                         for k in ("success", "time_to_goal_s")):
            return per
        return None


def solved_by_all(measurements: Iterable[Measurement]) -> list[int] | None:
    """Indices of the episodes every one of ``measurements`` solved; None unless all list per-episode outcomes
    of the same episodes (count and seed)."""
    measurements = list(measurements)
    per = [m.per_episode for m in measurements]
    if any(p is None for p in per) or len({(m.episodes, m.seed) for m in measurements}) != 1:
        return None
    return [i for i in range(measurements[0].episodes) if all(p["success"][i] for p in per)]


def mean_time_over(m: Measurement, episodes: list[int]) -> float:
    """``m``'s mean time to goal (s) over ``episodes`` (non-empty, all solved by ``m``)."""
    times = m.per_episode["time_to_goal_s"]
    return sum(times[i] for i in episodes) / len(episodes)


@dataclass
class ConfigResults:
    key: ConfigKey
    methods: dict[str, Measurement] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    files: list[tuple[Path, dict[str, Any]]] = field(default_factory=list)
    compare_file: Path | None = None
    # Methods run under a safety mode other than their own (``evaluate.compare --safety MODE``), by (method, mode).
    variants: dict[tuple[str, str], Measurement] = field(default_factory=dict)
    # Methods run in a world with changed settings (``evaluate.compare --world KEY=VALUE``), by (method, settings).
    deviations: dict[tuple[str, tuple[str, ...]], Measurement] = field(default_factory=dict)


@dataclass
class Results:
    configs: dict[ConfigKey, ConfigResults]
    bench: dict[str, Any] | None
    checkpoints: list[dict[str, Any]]
    results_dir: Path
    checkpoints_dir: Path


def show(path: Path) -> str:
    """``path`` relative to the working directory when inside it (POSIX form)."""
    try:
        relative = Path(os.path.relpath(path)).as_posix()
    except ValueError:  # another drive
        return Path(path).as_posix()
    return Path(path).as_posix() if relative.startswith("..") else relative


def load_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ResultsError(f"{path}: not valid JSON ({error.msg} at line {error.lineno}, column {error.colno})") \
            from None
    except UnicodeDecodeError as error:
        raise ResultsError(f"{path}: not UTF-8 text ({error.reason})") from None


def _need(condition: bool, path: Path, what: str) -> None:
    if not condition:
        raise ResultsError(f"{path}: not a compare report ({what})")


def recorded_machine(data: Any) -> dict[str, Any] | None:
    """The machine a result file was measured on: its ``machine`` (``evaluate.compare`` and ``evaluate.bench``
    JSON) or ``provenance.machine`` (``evaluate.results --run``); None for files written before either."""
    if not isinstance(data, dict):
        return None
    provenance = data.get("provenance")
    for machine in (data.get("machine"), provenance.get("machine") if isinstance(provenance, dict) else None):
        if isinstance(machine, dict) and machine.get("cpu"):
            return machine
    return None


def recorded_cpu(data: Any) -> str:
    """The CPU model (``/proc/cpuinfo`` model name) behind a result file, or ``UNKNOWN_CPU``."""
    machine = recorded_machine(data)
    return str(machine["cpu"]) if machine is not None else UNKNOWN_CPU


def load_report(path: Path) -> tuple[ConfigKey, dict[str, Any]]:
    """A compare report, checked for the fields the document uses; its configuration."""
    data = load_json(path)
    _need(isinstance(data, dict), path, "top level is not an object")
    for name in ("config", "methods"):
        _need(isinstance(data.get(name), dict), path, f"no '{name}' object")
    config = data["config"]
    world = config.get("world")
    _need(isinstance(world, dict), path, "no 'config.world' object")
    for name in ("robots", "obstacles"):
        _need(isinstance(world.get(name), int), path, f"'config.world.{name}' is not an integer")
    _need(isinstance(world.get("dynamics"), str), path, "'config.world.dynamics' is not a string")
    for name in ("episodes", "seed"):
        _need(isinstance(config.get(name), int), path, f"'config.{name}' is not an integer")
    _need(isinstance(data.get("skipped", {}), dict), path, "'skipped' is not an object")
    overrides = config.get("world_overrides", [])
    _need(isinstance(overrides, list) and all(isinstance(o, str) for o in overrides), path,
          "'config.world_overrides' is not a list of strings")
    for method, record in data["methods"].items():
        _need(isinstance(record, dict), path, f"'methods.{method}' is not an object")
        for name in REQUIRED:
            _need(name in record, path, f"'methods.{method}' has no '{name}'")
        _need(isinstance(record["time_to_goal"], dict) and all(k in record["time_to_goal"] for k in TIME_KEYS),
              path, f"'methods.{method}.time_to_goal' lacks one of {list(TIME_KEYS)}")
    key = ConfigKey.of(world)
    named = _named_key(path.stem)
    if named is not None and (named.robots, named.obstacles) != (key.robots, key.obstacles) or \
            named is not None and named.dynamics is not None and named.dynamics != key.dynamics:
        raise ResultsError(f"{path}: its name says {named.text} but it holds {key.name}")
    return key, data


@dataclass(frozen=True)
class _NamedKey:
    robots: int
    obstacles: int
    dynamics: str | None  # None: an older name without the dynamics (``rvo_gap_N3_K3``)
    text: str


def _named_key(stem: str) -> _NamedKey | None:
    """The configuration a file name ends with: ``..N3_K3_holonomic`` (``ConfigKey.parse``) or ``..N3_K3``."""
    match = re.search(r"N\d+_K\d+(_.+)?$", stem)
    if match is None:
        return None
    if match[1] is None:
        robots, obstacles = (int(part[1:]) for part in match[0].split("_"))
        return _NamedKey(robots, obstacles, None, match[0])
    key = ConfigKey.parse(match[0])
    return _NamedKey(key.robots, key.obstacles, key.dynamics, match[0])


def load_results(results_dir: Path, checkpoints_dir: Path) -> Results:
    """Every report under ``compare/`` and ``baselines/``. ``compare/<key>.json`` is a configuration's comparison
    file; other reports (``compare/reference_<key>.json``, ``baselines/*.json``) fill in methods it lacks; a
    report run with ``--world`` settings (``compare/deviation_<setting>_<key>.json``) goes to ``deviations`` only,
    one run with ``--safety MODE`` (``compare/safety_<mode>_<key>.json``) to ``variants`` only."""
    configs: dict[ConfigKey, ConfigResults] = {}
    for folder in ("compare", "baselines"):
        for path in sorted((results_dir / folder).glob("*.json")):
            key, data = load_report(path)
            entry = configs.setdefault(key, ConfigResults(key))
            overrides = tuple(data["config"].get("world_overrides", []))
            if overrides:
                entry.files.append((path, data))
                for method, record in data["methods"].items():
                    entry.deviations.setdefault((method, overrides), Measurement(
                        method, record, path, data["config"]["episodes"], data["config"]["seed"]))
                continue
            safety = data["config"].get("safety")
            if safety is not None:
                entry.files.append((path, data))
                for method, record in data["methods"].items():
                    entry.variants.setdefault((method, str(safety)), Measurement(
                        method, record, path, data["config"]["episodes"], data["config"]["seed"]))
                continue
            if folder == "compare" and path.stem == key.name:
                if entry.compare_file is not None:
                    raise ResultsError(f"{path}: {entry.compare_file} already holds {key.name}")
                entry.compare_file = path
            entry.files.append((path, data))
            for method, record in data["methods"].items():
                if method not in entry.methods:
                    entry.methods[method] = Measurement(method, record, path, data["config"]["episodes"],
                                                        data["config"]["seed"])
                    entry.skipped.pop(method, None)
            for method, reason in data.get("skipped", {}).items():
                if method not in entry.methods and method not in entry.skipped:
                    entry.skipped[method] = " ".join(str(reason).split())
    bench_path = results_dir / "bench.json"
    bench = load_json(bench_path) if bench_path.is_file() else None
    if bench is not None and not isinstance(bench, dict):
        raise ResultsError(f"{bench_path}: not a bench report (top level is not an object)")
    return Results(configs, bench, load_checkpoints(checkpoints_dir), results_dir, checkpoints_dir)


def load_checkpoints(checkpoints_dir: Path) -> list[dict[str, Any]]:
    """One record per ``<method>/<config>/meta.json``: command, seed, steps, wall time, validation and test."""
    records = []
    for meta_path in sorted(checkpoints_dir.glob("*/*/meta.json")):
        meta = load_json(meta_path)
        if not isinstance(meta, dict):
            raise ResultsError(f"{meta_path}: not a checkpoint meta.json (top level is not an object)")
        folder = meta_path.parent
        record: dict[str, Any] = {"method": folder.parent.name, "config": folder.name, "folder": folder,
                                  "command": meta.get("command"), "seed": meta.get("seed"),
                                  "steps": meta.get("steps"), "checkpoint_wall_time_s": meta.get("wall_time_s"),
                                  "validation": meta.get("evaluation") or {}, "meta": meta,
                                  "training_md": folder / "TRAINING.md" if (folder / "TRAINING.md").is_file() else None}
        results_path = folder / "results.json"
        if results_path.is_file():
            run = load_json(results_path)
            if not isinstance(run, dict):
                raise ResultsError(f"{results_path}: not a training results.json (top level is not an object)")
            best = run.get("test_best") or run.get("test_latest") or {}
            record.update(wall_time_s=run.get("wall_time_s"),
                          chain_wall_time_s=run.get("chain_wall_time_s", run.get("wall_time_s")),
                          test_success_rate=best.get("success_rate"),
                          test_episodes=best.get("episodes"))
        records.append(record)
    return records


def checkpoint_hashes(checkpoints_dir: Path, key: ConfigKey) -> dict[str, str]:
    """SHA-256 of ``model.pt`` (from meta.json) of each learned method's shipped checkpoint for ``key``."""
    out = {}
    for method in LEARNED:
        meta_path = checkpoints_dir / method / key.name / "meta.json"
        if meta_path.is_file():
            meta = load_json(meta_path)
            out[method] = str((meta.get("files") or {}).get("model.pt", "present")) if isinstance(meta, dict) \
                else "present"
    return out


def stale_reason(entry: ConfigResults | None, key: ConfigKey, checkpoints_dir: Path, episodes: int) -> str | None:
    """Why the compare report of ``key`` must be (re)produced, or None when it is current."""
    if entry is None or entry.compare_file is None:
        return "missing"
    path, data = next((p, d) for p, d in entry.files if p == entry.compare_file)
    if data["config"]["episodes"] != episodes:
        return f"{data['config']['episodes']} episodes, not {episodes}"
    absent = [m for m in default_compare_methods(checkpoints_dir) if m not in data["methods"]
              and m not in data.get("skipped", {})]
    if absent:
        return f"methods not run: {', '.join(absent)}"
    return checkpoints_stale_reason(checkpoint_hashes(checkpoints_dir, key), data)


def checkpoints_stale_reason(current: dict[str, str], data: dict[str, Any]) -> str | None:
    """Why a result file ``data`` is stale given the checkpoints shipped now (``current``: method -> hash):
    a recorded checkpoint changed, or (files that record none) a skipped method has one now; else None."""
    provenance = data.get("provenance")
    recorded = provenance.get("checkpoints") if isinstance(provenance, dict) else None
    if isinstance(recorded, dict):
        changed = sorted(m for m in set(current) | set(recorded) if current.get(m) != recorded.get(m))
        if changed:
            return f"checkpoint changed since the run: {', '.join(changed)}"
    else:
        shipped = sorted(m for m in current if m in data.get("skipped", {}))
        if shipped:
            return f"skipped {', '.join(shipped)} but a checkpoint is shipped now"
    return None


def compare_command(key: ConfigKey, path: Path, episodes: int = EPISODES, workers: int = WORKERS,
                    methods: Iterable[str] | None = None, seed: int | None = None, safety: str | None = None,
                    world: Iterable[str] = ()) -> str:
    """The ``python -m evaluate.compare`` command that writes ``path`` (``world``: its ``--world`` settings)."""
    parts = ["python -m evaluate.compare"]
    if methods is not None:
        parts.append(f"--methods {','.join(methods)}")
    if safety is not None:
        parts.append(f"--safety {safety}")
    parts += [f"--world {shlex.quote(assignment)}" for assignment in world]
    parts.append(f"--robots {key.robots} --obstacles {key.obstacles} --dynamics {key.dynamics} --episodes {episodes}")
    if seed is not None:
        parts.append(f"--seed {seed}")
    parts.append(f"--workers {workers} --json {shlex.quote(show(path))}")
    return " ".join(parts)


def report_command(path: Path, data: dict[str, Any]) -> str:
    provenance = data.get("provenance")
    if isinstance(provenance, dict) and isinstance(provenance.get("command"), str):
        return provenance["command"]
    c = data["config"]
    w = c["world"]
    methods = c.get("methods") or list(data["methods"])
    return compare_command(ConfigKey.of(w), path, c["episodes"],
                           c.get("workers", WORKERS), methods, c["seed"], c.get("safety"), c.get("world_overrides", []))


def bench_command(results_dir: Path) -> str:
    readme = results_dir / "README.md"
    if readme.is_file():
        for line in readme.read_text().splitlines():
            match = re.match(r"\|\s*`bench\.json`\s*\|(?:[^|`]*\|)?\s*`([^`]+)`", line)  # (a CPU column)
            if match:
                return match[1]
    return f"python -m evaluate.bench --peers --json {show(results_dir / 'bench.json')}"


def ordered_configs(results: Results) -> list[ConfigKey]:
    keys = set(results.configs)
    return [k for k in RUN_CONFIGS if k in keys] + sorted(keys - set(RUN_CONFIGS))

