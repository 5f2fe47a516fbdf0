"""``python -m evaluate.results``: ``docs/RESULTS.md`` from the committed result files, in one command.

    python -m evaluate.results [--results DIR] [--figures-dir DIR] [--checkpoints DIR] [--notes FILE]
        [--out FILE] [--run [--force] [--episodes E] [--workers W] [--configs N3_K3_holonomic,...]]
        [--figures] [--date YYYY-MM-DD]

Inputs (all optional; what is absent is reported as missing, with the command that produces it):

- ``RESULTS/compare/N{N}_K{K}_{dynamics}.json``: one ``python -m evaluate.compare`` report per configuration,
  all methods, 500 episodes of the evaluation stream (seed 10000 + i), written by::

      python -m evaluate.compare --robots N --obstacles K --dynamics D --episodes 500 --workers 2 \\
          --json RESULTS/compare/N{N}_K{K}_{D}.json

  or, for every configuration of ``RUN_CONFIGS`` at once, by ``python -m evaluate.results --run`` (which
  calls ``evaluate.compare.compare`` and adds a ``provenance`` block: the equivalent command, the machine and
  the SHA-256 of each learned method's ``model.pt``, so that a re-shipped checkpoint marks the file stale).
- ``RESULTS/baselines/*.json``: older compare reports (RVO and GAP for N = 3..5, K = 2..4, holonomic). A
  method measured in ``compare/`` takes precedence; a baseline file only fills in methods it lacks.
- ``RESULTS/bench.json``: ``python -m evaluate.bench --peers`` (speed ratios against the peers).
- ``CHECKPOINTS/<method>/<config>/meta.json`` (+ ``TRAINING.md`` and the run's ``results.json``, as
  ``python -m toolkit.ship`` writes them):
  the training record of every shipped checkpoint, and the hashes that decide staleness. ``--run`` always
  evaluates the repository's own ``checkpoints/`` (that is where ``evaluate.compare`` loads them from).
- ``FIGURES/*.png``: embedded with links relative to the output file. ``--figures`` first calls ``main(argv)``
  of every module of ``FIGURE_MODULES`` that exists (``figure_argv``: ``--out FIGURES``; ``time_to_goal`` also
  gets ``--inputs`` with the N = 3, K = 2..4 comparison files, so it runs no evaluation of its own); a missing
  module, or ``time_to_goal`` without comparison files, is skipped with a note on the terminal.
- ``RESULTS/training/<run>/{config.yaml,evaluations.csv,results.json}``: the records of the training runs
  behind the checkpoints and the extra seeds (copied from ``runs/``, which is not committed); the training
  curves (cut at ``CURVE_STEPS``) and the training-time figure (the ``*_K3_holonomic_s0`` runs) read them.
- ``evaluate/results_notes.md``: hand-written notes, included verbatim in "Differences from the paper".

Verdicts on the paper's claims are computed from the numbers only (``claims``). Time to goal counts successful
episodes only (success requires no collision: the paper's "collision-free runs only"); two methods are compared
on the episodes both solved where both reports carry ``per_episode`` outcomes of the same episodes, otherwise
on each method's mean over its own successes. "Comparable" means at most ``1 + COMPARABLE`` (1.1) times the
peer's time; "converged" means a success rate of at least ``TARGET_SUCCESS`` (90 %, the project's target).

The output is deterministic: the only date is the "generated on" line (``--date`` fixes it); the machine
section describes the machine that renders. A malformed input raises ``ResultsError`` naming the file.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import os
import platform
import re
import shlex
import sys
from dataclasses import dataclass, field
from datetime import date
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable

from toolkit.methods import ConfigKey, default_compare_methods, label, learned_methods
from toolkit.methods import ordered as ordered_methods

LEARNED = learned_methods()  # the table of methods (toolkit/methods.py)
FIGURE_MODULES = ("velocity_obstacle", "training_curves", "trajectories", "time_to_goal", "training_time")
FIGURE_CAPTIONS = {
    "velocity_obstacle.png": "Union of truncated velocity obstacles, a commanded velocity and its min and sigmoid "
                             "projections (the paper's fig:vo)",
    "projection_min_vs_sigmoid.png": "A commanded velocity swept across one cone: min projection (discontinuous) "
                                     "and sigmoid projection for several sharpness values (the paper's fig:smoothvsmins)",
}
TARGET_SUCCESS = 0.90
COMPARABLE = 0.10
GROWTH = 1.5  # "almost exponential" training time: every extra robot multiplies it by at least this
EPISODES = 500
WORKERS = 2
REQUIRED = ("episodes", "success_rate", "collisions", "collision_episodes", "time_to_goal",
            "projections_per_episode", "step_ms")
TIME_KEYS = ("mean", "median", "p25", "p75")

# Paper numbers (seeds/000_861c9ca7959c6fb9.txt, Sec. IV "Experimental Results").
PAPER_COLLISIONS = {"marl": {3: 84, 4: 192, 5: 354}, "marl-rvo": {3: 0, 4: 0, 5: 0}}  # Table I (table:cap1)
PAPER_OBSTACLES = 3
PAPER_RUNS = 500
CITE_TABLE = "Sec. IV-B, Table I (table:cap1)"
CITE_TIME = "Sec. IV-B and Fig. fig:timeplots"
CITE_SETUP = "Sec. IV-A (Experimental Setup Details)"


# --run: N = 3, 4, 5 with K = 3; N = 3 with K = 2, 4; N = 3, K = 3 unicycle (all methods each).
MADDPG_BENCH = "bench_maddpg.json"  # python -m evaluate.bench --only maddpg_... (RESULTS/)
CURVE_STEPS = 1_000_000  # training_curves: the extra seeds and obstacle counts ran this many transitions (C-PPO 0.5M)
RUN_CONFIGS = (ConfigKey(3, 3, "holonomic"), ConfigKey(4, 3, "holonomic"), ConfigKey(5, 3, "holonomic"),
               ConfigKey(3, 2, "holonomic"), ConfigKey(3, 4, "holonomic"), ConfigKey(3, 3, "unicycle"))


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
    def per_episode(self) -> dict[str, list[Any]] | None:
        per = self.record.get("per_episode")
        if isinstance(per, dict) and all(isinstance(per.get(k), list) and len(per[k]) == self.record["episodes"]
                                         for k in ("success", "time_to_goal_s")):
            return per
        return None


@dataclass
class ConfigResults:
    key: ConfigKey
    methods: dict[str, Measurement] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    files: list[tuple[Path, dict[str, Any]]] = field(default_factory=list)
    compare_file: Path | None = None


@dataclass
class Results:
    configs: dict[ConfigKey, ConfigResults]
    bench: dict[str, Any] | None
    checkpoints: list[dict[str, Any]]
    results_dir: Path
    checkpoints_dir: Path


# ---------------------------------------------------------------------------------------------- loading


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
    configs: dict[ConfigKey, ConfigResults] = {}
    for folder, primary in (("compare", True), ("baselines", False)):
        for path in sorted((results_dir / folder).glob("*.json")):
            key, data = load_report(path)
            entry = configs.setdefault(key, ConfigResults(key))
            if primary:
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
            record.update(wall_time_s=run.get("wall_time_s"), test_success_rate=best.get("success_rate"),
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
    current = checkpoint_hashes(checkpoints_dir, key)
    provenance = data.get("provenance")
    if isinstance(provenance, dict) and isinstance(provenance.get("checkpoints"), dict):
        changed = sorted(m for m in set(current) | set(provenance["checkpoints"])
                         if current.get(m) != provenance["checkpoints"].get(m))
        if changed:
            return f"checkpoint changed since the run: {', '.join(changed)}"
    else:
        new = sorted(m for m in current if m in data.get("skipped", {}))
        if new:
            return f"skipped {', '.join(new)} but a checkpoint is shipped now"
    return None


# ---------------------------------------------------------------------------------------------- commands


def compare_command(key: ConfigKey, path: Path, episodes: int = EPISODES, workers: int = WORKERS,
                    methods: Iterable[str] | None = None, seed: int | None = None) -> str:
    parts = ["python -m evaluate.compare"]
    if methods is not None:
        parts.append(f"--methods {','.join(methods)}")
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
                           c.get("workers", WORKERS), methods, c["seed"])


def bench_command(results_dir: Path) -> str:
    readme = results_dir / "README.md"
    if readme.is_file():
        for line in readme.read_text().splitlines():
            match = re.match(r"\|\s*`bench\.json`\s*\|\s*`([^`]+)`", line)
            if match:
                return match[1]
    return f"python -m evaluate.bench --peers --json {show(results_dir / 'bench.json')}"


# ---------------------------------------------------------------------------------------------- formatting


def fmt(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, bool) or isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.1f}%"


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + \
           ["| " + " | ".join(cell.replace("|", "\\|").replace("\n", " ") for cell in row) + " |" for row in rows]


def ordered(methods: Iterable[str]) -> list[str]:
    return ordered_methods(methods)


def name(method: str) -> str:
    return label(method)


def ordered_configs(results: Results) -> list[ConfigKey]:
    keys = set(results.configs)
    return [k for k in RUN_CONFIGS if k in keys] + sorted(keys - set(RUN_CONFIGS))


# ---------------------------------------------------------------------------------------------- claims


@dataclass
class Claim:
    key: str
    text: str
    citation: str
    verdict: str  # "holds" | "does not hold" | "not measured"
    evidence: list[str]


def _overall(outcomes: list[bool]) -> str:
    if not outcomes:
        return "not measured"
    return "holds" if all(outcomes) else "does not hold"


def _versus(a: Measurement, b: Measurement) -> tuple[float, float, str]:
    """The times (s) of ``a`` and ``b`` that decide a comparison, and ``b``'s description.

    Where both reports list per-episode outcomes of the same episodes, the means over the episodes both solved
    (a method that solves only the easy episodes gets no credit for it); otherwise each method's mean over its
    own successful episodes (the paper's metric).
    """
    described = f"{name(b.method)} {b.ttg:.2f} s ({b.successes}/{b.record['episodes']} successful"
    pa, pb = a.per_episode, b.per_episode
    if pa is None or pb is None or (a.episodes, a.seed) != (b.episodes, b.seed):
        return a.ttg, b.ttg, described + ")"
    both = [i for i, (x, y) in enumerate(zip(pa["success"], pb["success"])) if x and y]
    if not both:
        return a.ttg, b.ttg, described + "; no episode solved by both: own means compared)"
    ta = sum(pa["time_to_goal_s"][i] for i in both) / len(both)
    tb = sum(pb["time_to_goal_s"][i] for i in both) / len(both)
    return ta, tb, described + f"; on the {len(both)} episodes both solved: {ta:.2f} s vs {tb:.2f} s)"


def _ttg(m: Measurement) -> str:
    return f"{name(m.method)} {m.ttg:.2f} s ({m.successes}/{m.record['episodes']} successful)"


def claims(results: Results) -> list[Claim]:
    """The paper's qualitative claims, each with a verdict computed from our numbers."""
    out = []
    keys = ordered_configs(results)

    def timed(entry: ConfigResults, method: str) -> Measurement | None:
        m = entry.methods.get(method)
        return m if m is not None and m.ttg is not None else None

    def faster(method: str, peer_names: Iterable[str] | None, factor: float) -> tuple[list[bool], list[str]]:
        """``method``'s time below ``factor`` × each peer's (``<=`` when ``factor > 1``) in every configuration."""
        outcomes, evidence = [], []
        for key in keys:
            entry = results.configs[key]
            ours = timed(entry, method)
            names = [n for n in ordered(entry.methods) if n != method] if peer_names is None else peer_names
            peers = [m for n in names if (m := timed(entry, n)) is not None]
            if ours is None or not peers:
                continue
            versus = [_versus(ours, p) for p in peers]
            ok = all(ta <= factor * tb if factor > 1 else ta < tb for ta, tb, _ in versus)
            outcomes.append(ok)
            evidence.append(f"{key.name}: {_ttg(ours)} vs " + ", ".join(d for _, _, d in versus)
                            + (f" (comparable: at most {factor:.2f} × the peer's time)" if factor > 1 else "")
                            + f" → {'holds' if ok else 'does not hold'}")
        return outcomes, evidence

    # 1-3. Time to goal.
    o, e = faster("marl", None, 1.0)
    out.append(Claim("marl_fastest", "MARL gives the best (lowest) time to goal, over its collision-free runs",
                     CITE_TIME, _overall(o), e))
    o, e = faster("marl-rvo", ("rvo", "gap"), 1 + COMPARABLE)
    out.append(Claim("marl_rvo_vs_planners", f"MARL+RVO is faster than or comparable to (within "
                     f"{100 * COMPARABLE:.0f}%) GAP and RVO in time to goal", CITE_TIME, _overall(o), e))
    o, e = faster("marl", ("marl-rvo",), 1.0)
    out.append(Claim("marl_faster_than_marl_rvo", "Vanilla MARL is faster than MARL+RVO (the safety layer costs "
                     "time)", "Sec. IV-B", _overall(o), e))

    def collisions(method_set: tuple[str, ...], want_zero: bool) -> tuple[list[bool], list[str]]:
        outcomes, evidence = [], []
        for key in keys:
            entry = results.configs[key]
            for method in method_set:
                m = entry.methods.get(method)
                if m is None:
                    continue
                ok = (m.record["collisions"] == 0) == want_zero
                outcomes.append(ok)
                evidence.append(f"{key.name}: {name(method)} {m.record['collisions']} collisions in "
                                f"{m.record['collision_episodes']} of {m.record['episodes']} episodes → "
                                f"{'holds' if ok else 'does not hold'}")
        return outcomes, evidence

    # 4-6. Collisions.
    o, e = collisions(("marl-rvo",), True)
    out.append(Claim("marl_rvo_safe", "MARL+RVO has no collision (Table I: 0 / 0 / 0)", CITE_TABLE, _overall(o), e))
    o, e = collisions(("rvo", "gap"), True)
    out.append(Claim("planners_safe", "RVO and GAP produce collision-free trajectories", "Sec. IV-B", _overall(o), e))
    o, e = collisions(("marl",), False)
    out.append(Claim("marl_unsafe", "Vanilla MARL is not collision-free (Table I: 84 / 192 / 354 collisions)",
                     CITE_TABLE, _overall(o), e))

    # 7-8. Convergence (success rate against the target).
    def success(method: str, below: bool) -> tuple[list[bool], list[str]]:
        outcomes, evidence = [], []
        for key in keys:
            m = results.configs[key].methods.get(method)
            if m is None:
                continue
            ok = (m.record["success_rate"] < TARGET_SUCCESS) == below
            outcomes.append(ok)
            evidence.append(f"{key.name}: {name(method)} success {pct(m.record['success_rate'])} of "
                            f"{m.record['episodes']} episodes (target {pct(TARGET_SUCCESS)}) → "
                            f"{'holds' if ok else 'does not hold'}")
        return outcomes, evidence

    o, e = success("cppo", True)
    out.append(Claim("cppo_fails", f"C-PPO does not converge to an acceptable coverage policy (success below "
                     f"{pct(TARGET_SUCCESS)})", "Sec. IV-B", _overall(o), e))
    o, e = success("marl-rvo", False)
    out.append(Claim("marl_rvo_converges", f"MARL+RVO converges (success at least {pct(TARGET_SUCCESS)}) as robots "
                     "and obstacles are added and with non-holonomic dynamics", "Sec. IV-B, Figs. "
                     "fig:trainingcurveholonomic and fig:trainingcurvenonholo", _overall(o), e))

    # 9. Training time against the number of robots (converged MARL+RVO checkpoints).
    groups: dict[tuple[int, str], list[tuple[int, float]]] = {}
    for record in results.checkpoints:
        try:
            key = ConfigKey.parse(record["config"])
        except ValueError:
            continue
        if record["method"] != "marl-rvo" or record.get("wall_time_s") is None or \
                (record.get("test_success_rate") or 0.0) < TARGET_SUCCESS:
            continue
        groups.setdefault((key.obstacles, key.dynamics), []).append((key.robots, float(record["wall_time_s"])))
    outcomes, evidence = [], []
    for (obstacles, dynamics), points in sorted(groups.items()):
        points.sort()
        if len(points) < 3:
            continue
        ratios = [b[1] / a[1] for a, b in zip(points, points[1:])]
        ok = all(r >= GROWTH for r in ratios)
        outcomes.append(ok)
        evidence.append(f"K{obstacles}_{dynamics}: " + ", ".join(f"N={n} {t:.0f} s" for n, t in points)
                        + "; ratios " + ", ".join(f"{r:.2f}" for r in ratios) + f" (need ≥ {GROWTH}) → "
                        + ("holds" if ok else "does not hold"))
    if not outcomes:
        evidence.append(f"needs converged MARL+RVO checkpoints (test success ≥ {pct(TARGET_SUCCESS)}) for at least "
                        "3 robot counts with the same obstacles and dynamics")
    out.append(Claim("training_time_growth", f"Training time grows almost exponentially with the number of robots "
                     f"(each extra robot multiplies it by at least {GROWTH})", "Sec. V-A (Caveats), Fig. "
                     "fig:convergencetime", _overall(outcomes), evidence))
    return out


# ---------------------------------------------------------------------------------------------- sections


def machine_info() -> dict[str, str]:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {"cpu": cpu, "cores": str(os.cpu_count()), "python": platform.python_version()}
    for package in ("torch", "numba", "stable-baselines3", "numpy"):
        try:
            info[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            info[package] = "not installed"
    return info


def section_machine(results: Results) -> list[str]:
    info = machine_info()
    lines = ["## Machine", "", "The machine that rendered this file:", ""]
    lines += table(["item", "value"], [["CPU", info["cpu"]], ["logical cores", info["cores"]],
                                       ["Python", info["python"]], ["torch", info["torch"]], ["numba", info["numba"]],
                                       ["stable-baselines3", info["stable-baselines3"]], ["numpy", info["numpy"]]])
    measured = {}
    for entry in results.configs.values():
        for path, data in entry.files:
            provenance = data.get("provenance")
            if isinstance(provenance, dict) and isinstance(provenance.get("machine"), dict):
                measured[show(path)] = provenance["machine"]
    different = {p: m for p, m in sorted(measured.items()) if m != info}
    if different:
        lines += ["", "Comparison files measured on another machine (from their `provenance`):", ""]
        lines += table(["file", "CPU", "cores", "Python", "torch"],
                       [[f"`{p}`", str(m.get("cpu")), str(m.get("cores")), str(m.get("python")), str(m.get("torch"))]
                        for p, m in different.items()])
    return lines


def section_commands(results: Results, render_command: str) -> list[str]:
    lines = ["## Commands", "", f"This file: `{render_command}`. Everything (comparisons, figures, this file): "
             "`python -m evaluate.results --run --figures`.", ""]
    rows = []
    for key in ordered_configs(results):
        for path, data in results.configs[key].files:
            rows.append([f"`{show(path)}`", f"`{report_command(path, data)}`"])
    if results.bench is not None:
        rows.append([f"`{show(results.results_dir / 'bench.json')}`", f"`{bench_command(results.results_dir)}`"])
    if rows:
        lines += table(["file", "command"], rows)
    else:
        lines.append("No result files yet.")
    return lines


def section_missing(results: Results, episodes: int) -> list[str]:
    lines = ["## Missing or stale results", ""]
    rows = []
    for key in RUN_CONFIGS:
        reason = stale_reason(results.configs.get(key), key, results.checkpoints_dir, episodes)
        if reason is not None:
            path = results.results_dir / "compare" / f"{key.name}.json"
            rows.append([key.name, reason, f"`{compare_command(key, path, episodes)}`"])
    if rows:
        lines += table(["configuration", "why", "command"], rows)
        lines += ["", "All of them at once: `python -m evaluate.results --run`."]
    else:
        lines.append("None: every configuration of the fixed list has a current comparison file.")
    skipped = [(key, m, r) for key in ordered_configs(results) for m, r in sorted(results.configs[key].skipped.items())]
    if skipped:
        lines += ["", "Methods skipped inside the comparison files:", ""]
        lines += table(["configuration", "method", "reason"], [[k.name, name(m), r] for k, m, r in skipped])
    return lines


def section_main_tables(results: Results) -> list[str]:
    lines = ["## Results per configuration", "",
             "Time to goal is over successful episodes only (success: every goal covered, no collision). "
             "Collisions: new contacts; collision episodes: episodes with at least one. Step: policy time per step.", ""]
    if not results.configs:
        return lines + ["No comparison files."]
    header = ["method", "episodes", "success", "collisions", "collision episodes", "time to goal mean (s)",
              "median (s)", "IQR p25–p75 (s)", "projections / episode", "step (ms)", "file"]
    for key in ordered_configs(results):
        entry = results.configs[key]
        lines += [f"### {key.label} (`{key.name}`)", ""]
        rows = []
        for method in ordered(entry.methods):
            m = entry.methods[method]
            r, t = m.record, m.record["time_to_goal"]
            rows.append([name(method), str(r["episodes"]), pct(r["success_rate"]), str(r["collisions"]),
                         str(r["collision_episodes"]), fmt(t["mean"]), fmt(t["median"]),
                         f"{fmt(t['p25'])}–{fmt(t['p75'])}", fmt(float(r["projections_per_episode"]), 1),
                         fmt(float(r["step_ms"]), 4), f"`{m.path.name}`"])
        lines += table(header, rows) if rows else ["No method measured."]
        not_run = [m for m in default_compare_methods(results.checkpoints_dir) if m not in entry.methods]
        if not_run:
            lines += ["", "Not measured: " + ", ".join(
                f"{name(m)} ({'skipped' if m in entry.skipped else 'not run'})" for m in not_run) + "."]
        lines.append("")
    return lines[:-1]


def section_paper_table(results: Results) -> list[str]:
    lines = ["## Collisions against the paper", "",
             f"{CITE_TABLE}: number of collisions over {PAPER_RUNS} runs with {PAPER_OBSTACLES} obstacles (holonomic). "
             "The paper does not say whether it counts contacts or episodes with a contact; both are given.", ""]
    rows = []
    for method in ordered(set(PAPER_COLLISIONS) | {"cppo", "rvo", "gap"}):
        for robots in (3, 4, 5):
            paper = PAPER_COLLISIONS.get(method, {}).get(robots)
            entry = results.configs.get(ConfigKey(robots, PAPER_OBSTACLES, "holonomic"))
            m = entry.methods.get(method) if entry else None
            if m is None:
                if paper is None:
                    continue
                ours = ["not run", "not run", "not run"]
            else:
                ours = [str(m.record["collisions"]), str(m.record["collision_episodes"]), str(m.record["episodes"])]
            rows.append([name(method), str(robots), "not reported" if paper is None else str(paper), *ours])
    return lines + table(["method", "robots", "paper collisions", "our collisions", "our collision episodes",
                          "our episodes"], rows)


def section_claims(claim_list: list[Claim]) -> list[str]:
    lines = ["## The paper's claims", "",
             "Verdicts computed from the tables below. Time to goal counts successful episodes only; two methods "
             "are compared on the episodes both solved when both files list per-episode outcomes, otherwise on "
             f"each one's mean. 'Comparable': at most {1 + COMPARABLE:.2f} × the peer's time; 'converged': "
             f"success ≥ {pct(TARGET_SUCCESS)}.", ""]
    lines += table(["claim", "paper", "verdict"], [[c.text, c.citation, f"**{c.verdict}**"] for c in claim_list])
    for c in claim_list:
        lines += ["", f"- {c.text}: **{c.verdict}**"]
        lines += [f"  - {e}" for e in c.evidence] or ["  - no configuration measures it"]
    return lines


SETUP = (  # (label, paper value, world key or algo key)
    ("workspace half-width (m)", 1.0, "world", "bound"),
    ("robot radius (m)", 0.05, "world", "robot_radius"),
    ("obstacle radius (m)", 0.12, "world", "obstacle_radius"),
    ("goal radius (m)", 0.02, "world", "goal_radius"),
    ("sensing radius (m)", 0.2, "world", "sensing_radius"),
    ("episode length (steps)", 300, "world", "episode_length"),
    ("discount γ", 0.95, "algo", "gamma"),
    ("replay buffer (transitions)", 100000, "algo", "buffer_size"),
    ("minibatch", 1024, "algo", "batch_size"),
)


def setup_rows(results: Results) -> list[tuple[str, str, str, bool]]:
    """(label, paper, ours, differs) for the setup numbers of Sec. IV-A."""
    rows = []
    for label, paper, scope, key in SETUP:
        if scope == "world":
            values = {data["config"]["world"].get(key) for e in results.configs.values() for _, data in e.files}
            source = "comparison files"
        else:
            values = {(r["meta"].get("algo") or {}).get(key) for r in results.checkpoints
                      if r["method"] in ("marl", "marl-rvo")}
            source = "shipped MADDPG checkpoints"
        values.discard(None)
        if not values:
            rows.append((label, fmt(paper), f"– (no {source})", False))
            continue
        differs = any(float(v) != float(paper) for v in values)
        rows.append((label, fmt(paper), ", ".join(fmt(v) for v in sorted(values, key=float)), differs))
    runs = sorted({m.record["episodes"] for e in results.configs.values() for m in e.methods.values()})
    rows.append(("evaluation runs per configuration", str(PAPER_RUNS), ", ".join(map(str, runs)) or "–",
                 any(r != PAPER_RUNS for r in runs)))
    torch_builds = sorted({str((r["meta"].get("versions") or {}).get("torch")) for r in results.checkpoints
                           if (r["meta"].get("versions") or {}).get("torch")})
    rows.append(("training hardware", "NVIDIA DGX-1 (8 × Tesla V100)",
                 ("torch " + ", ".join(torch_builds) + (" (CPU)" if all("+cpu" in t for t in torch_builds) else ""))
                 if torch_builds else "–", bool(torch_builds)))
    return rows


def section_setup(results: Results) -> list[str]:
    lines = ["## Setup numbers against the paper", "",
             f"{CITE_SETUP}; evaluation runs: Table I and Fig. fig:timeplots; hardware: Fig. fig:convergencetime.", ""]
    return lines + table(["quantity", "paper", "ours", "same"],
                         [[label, paper, ours, "no" if differs else ("yes" if not ours.startswith("–") else "–")]
                          for label, paper, ours, differs in setup_rows(results)])


def section_training(results: Results, out_dir: Path) -> list[str]:
    lines = ["## Training records", ""]
    if not results.checkpoints:
        return lines + [f"No shipped checkpoint under `{show(results.checkpoints_dir)}`."]
    rows = []
    for r in results.checkpoints:
        validation = r["validation"]
        test = (f"{pct(r['test_success_rate'])} of {r.get('test_episodes')}"
                if r.get("test_success_rate") is not None else "not recorded")
        wall = f"{r['wall_time_s']:.0f}" if r.get("wall_time_s") is not None else "not recorded"
        at_ckpt = f"{r['checkpoint_wall_time_s']:.0f}" if r.get("checkpoint_wall_time_s") is not None else "–"
        val = (f"{pct(validation.get('success_rate'))} of {validation.get('episodes')} at step {validation.get('step')}"
               if validation.get("success_rate") is not None else "–")
        notes = (f"[TRAINING.md]({Path(os.path.relpath(r['training_md'], out_dir)).as_posix()})"
                 if r["training_md"] is not None else "–")
        rows.append([name(r["method"]), r["config"], str(r["seed"]), fmt(r["steps"]), wall, at_ckpt, val, test, notes])
    lines += table(["method", "configuration", "seed", "steps at checkpoint", "training wall time (s)",
                    "wall time at checkpoint (s)", "validation success", "test success", "notes"], rows)
    lines += ["", "Commands:", ""]
    lines += [f"- {name(r['method'])} `{r['config']}`: `{r['command'] or 'not recorded'}`" for r in results.checkpoints]
    return lines


RATIOS = {  # ratio key: (description, ours path, peer path, better)
    "single_min_vs_mpe2": ("single env steps/s, min projection, N3 K3, vs mpe2 simple_spread N3",
                           ("single_env", "N3_K3", "min"), ("peers", "mpe2_simple_spread_N3"), "higher"),
    "batched_none_vs_vmas": ("batched env-steps/s at B=1024, no safety, N3 K3, vs VMAS navigation N3",
                             ("batched_B1024", "N3_K3", "none"), ("peers", "vmas_navigation_N3_B1024"), "higher"),
    "batched_min_vs_vmas": ("batched env-steps/s at B=1024, min projection, N3 K3, vs VMAS navigation N3",
                            ("batched_B1024", "N3_K3", "min"), ("peers", "vmas_navigation_N3_B1024"), "higher"),
}
for _n in (3, 5, 10):
    RATIOS[f"orca_B1024_time_vs_rvo2_N{_n}"] = (f"ORCA µs per robot-step at B=1024 vs RVO2 µs per agent-step, N{_n}",
                                                ("orca_us_per_robot_step", f"N{_n}", "B1024"),
                                                ("rvo2_us_per_agent_step", f"N{_n}"), "lower")


def _get(tree: Any, path: tuple[str, ...]) -> Any:
    for part in path:
        if not isinstance(tree, dict) or part not in tree:
            return None
        tree = tree[part]
    return tree


def _number(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _flatten(tree: Any, prefix: str = "") -> list[tuple[str, Any]]:
    if isinstance(tree, dict):
        return [item for k in sorted(tree) for item in _flatten(tree[k], f"{prefix}.{k}" if prefix else str(k))]
    return [(prefix, tree)]


def section_bench(results: Results) -> list[str]:
    lines = ["## Benchmark", ""]
    bench = results.bench
    if bench is None:
        return lines + [f"No `{show(results.results_dir / 'bench.json')}`; produce it with "
                        f"`{bench_command(results.results_dir)}`."]
    ratios = bench.get("ratios") or {}
    rows = []
    for key in sorted(ratios):
        description, ours, peer, better = RATIOS.get(key, (key, (), (), "?"))
        rows.append([f"`{key}`", description, _number(_get(bench, ours)) if ours else "–",
                     _number(_get(bench, peer)) if peer else "–", f"{_number(ratios[key])}×", better])
    lines += [f"From `{show(results.results_dir / 'bench.json')}` (ratios: ours / peer, measured in the same run).", ""]
    lines += table(["ratio", "what", "ours", "peer", "ratio", "better"], rows) if rows else ["No ratios recorded."]
    lines += ["", "All measurements:", ""]
    lines += table(["measure", "value"], [[f"`{k}`", _number(v)] for k, v in _flatten(
        {k: v for k, v in bench.items() if k != "ratios"})])
    extra = results.results_dir / MADDPG_BENCH
    if extra.is_file():  # MADDPG speed, measured in a run of its own (no peer to compare with)
        data = load_json(extra)
        if not isinstance(data, dict):
            raise ResultsError(f"{extra}: not a bench report (top level is not an object)")
        lines += ["", f"MADDPG update rounds per second (batch 1024; `paper`: hidden 128, one network per robot; "
                  f"`shipped`: hidden 64, shared) and training env-steps/s of the shipped MARL+RVO YAML, from "
                  f"`{show(extra)}` (`python -m evaluate.bench --only maddpg_updates_per_s_B1024,"
                  f"maddpg_training_env_steps_per_s --seconds 3 --json {show(extra)}`):", ""]
        lines += table(["measure", "value"], [[f"`{k}`", _number(v)] for k, v in _flatten(data)])
    return lines


def figure_caption(file_name: str) -> str:
    if file_name in FIGURE_CAPTIONS:
        return FIGURE_CAPTIONS[file_name]
    patterns = (
        (r"training_success_(\w+)_N(\d+)\.png", "Validation success rate against environment steps, {1} robots, "
                                                 "{0} (the paper's training-curve figures)"),
        (r"training_return_(\w+)_N(\d+)\.png", "Validation mean team return against environment steps, {1} robots, "
                                                "{0}"),
        (r"time_to_goal\.png", "Time to goal over successful episodes per method and obstacle count (the paper's "
                               "fig:timeplots)"),
        (r"training_time\.png", "Training time to convergence against the number of robots (the paper's "
                                "fig:convergencetime)"),
        (r"trajectories_(.+)\.png", "Trajectories of {M0} on seeded evaluation episodes (the paper's fig:trajplots)"),
    )
    for pattern, caption in patterns:
        match = re.fullmatch(pattern, file_name)
        if match:
            groups = match.groups()
            return caption.format(*groups, M0=name(groups[0]) if groups else "")
    return Path(file_name).stem.replace("_", " ")


def section_figures(figures_dir: Path, out_dir: Path, results_dir: Path) -> list[str]:
    lines = ["## Figures", ""]
    pngs = sorted(figures_dir.glob("*.png")) if figures_dir.is_dir() else []
    names = {p.name for p in pngs}
    # Single-episode trajectory tiles are shown through their side-by-side strip when it exists.
    pngs = [p for p in pngs if not ((m := re.fullmatch(r"trajectory_(.+)_ep\d+\.png", p.name))
                                    and f"trajectories_{m[1]}.png" in names)]
    if not pngs:
        lines.append(f"No figures in `{show(figures_dir)}`; draw them with `python -m evaluate.results --figures`.")
    for png in pngs:
        caption = figure_caption(png.name)
        lines += [f"**{caption}** (`{png.name}`)", "",
                  f"![{png.stem}]({Path(os.path.relpath(png, out_dir)).as_posix()})", ""]
    commands = figure_commands(figures_dir, results_dir)
    if commands:
        lines += ([""] if not pngs else []) + ["Figure commands:", ""] + [f"- `{c}`" for c in commands]
    elif pngs:
        lines.pop()
    return lines


def section_differences(results: Results, claim_list: list[Claim], notes: Path | None) -> list[str]:
    lines = ["## Differences from the paper", "", "### Measured", ""]
    items = []
    for method in ("marl", "marl-rvo"):
        for robots, paper in sorted(PAPER_COLLISIONS[method].items()):
            entry = results.configs.get(ConfigKey(robots, PAPER_OBSTACLES, "holonomic"))
            m = entry.methods.get(method) if entry else None
            if m is None:
                continue
            same = m.record["collisions"] == paper and m.record["episodes"] == PAPER_RUNS
            items.append(f"{name(method)}, {robots} robots, {PAPER_OBSTACLES} obstacles: the paper reports {paper} "
                         f"collisions over {PAPER_RUNS} runs; ours {m.record['collisions']} collisions "
                         f"({m.record['collision_episodes']} episodes with one) over {m.record['episodes']} episodes"
                         + (" (same)." if same else "."))
    for c in claim_list:
        if c.verdict == "does not hold":
            failing = [e for e in c.evidence if e.endswith("does not hold")]
            items.append(f"Claim '{c.text}' ({c.citation}) does not hold: " + "; ".join(failing) + ".")
    for key in ordered_configs(results):
        for method in LEARNED:
            m = results.configs[key].methods.get(method)
            if m is not None and method != "cppo" and m.record["success_rate"] < TARGET_SUCCESS:
                items.append(f"{name(method)} on {key.name} succeeds in {pct(m.record['success_rate'])} of "
                             f"{m.record['episodes']} episodes, below the {pct(TARGET_SUCCESS)} target (the paper "
                             "reports converged policies).")
    for label, paper, ours, differs in setup_rows(results):
        if differs:
            items.append(f"{label}: paper {paper}, ours {ours}.")
    for r in results.checkpoints:
        meta = r["meta"]
        algo, reward = meta.get("algo") or {}, (meta.get("world") or {}).get("reward") or {}
        extras = []
        if reward.get("sparse"):
            extras.append(f"+{fmt(reward.get('success_bonus'))} on success and -{fmt(reward.get('collision_penalty'))} "
                          "per collision step")
        if algo.get("dense_weight"):
            extras.append(f"a dense assignment term of weight {fmt(algo['dense_weight'])}")
        if algo.get("shaping_weight") and algo.get("shaping_potential") not in (None, "none"):
            extras.append(f"potential-based shaping ('{algo['shaping_potential']}', weight "
                          f"{fmt(algo['shaping_weight'])})")
        if extras:
            items.append(f"{name(r['method'])} `{r['config']}` was trained with a reward beyond the paper's "
                         f"λ_D r_D + λ_r r_r + λ_C r_C: " + ", ".join(extras) + ".")
    lines += [f"- {item}" for item in items] or ["- No measured difference."]
    if notes is not None and notes.is_file():
        lines += ["", "### Notes", "", notes.read_text().rstrip("\n")]
    return lines


def render(results: Results, figures_dir: Path, out: Path, notes: Path | None, generated_on: str,
           render_command: str = "python -m evaluate.results", episodes: int = EPISODES) -> str:
    out_dir = out.parent.resolve()
    claim_list = claims(results)
    parts = [["# Results", "",
              "Khan et al., *Learning Safe Unlabeled Multi-Robot Planning with Motion Constraints* (IROS 2019), "
              "reproduced with this toolkit. Generated by `python -m evaluate.results` from the result files; "
              "do not edit by hand.", "", f"Generated on {generated_on}."],
             section_machine(results), section_commands(results, render_command), section_paper_table(results),
             section_claims(claim_list), section_main_tables(results), section_missing(results, episodes),
             section_setup(results), section_training(results, out_dir), section_bench(results),
             section_figures(figures_dir, out_dir, results.results_dir), section_differences(results, claim_list, notes)]
    return "\n\n".join("\n".join(p) for p in parts) + "\n"


# ---------------------------------------------------------------------------------------------- actions


def run_comparisons(results: Results, configs: list[ConfigKey], episodes: int, workers: int, force: bool,
                    progress: bool) -> list[Path]:
    """Run (through ``evaluate.compare.compare``) every configuration whose file is missing or stale."""
    from envs.config import WorldConfig
    from evaluate import compare as compare_module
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
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(report, indent=2) + "\n")
        os.replace(tmp, path)
        written.append(path)
    return written


def figure_argv(module_name: str, figures_dir: Path, results_dir: Path) -> tuple[list[str] | None, str]:
    """The arguments ``--figures`` gives a figure command, or None and why it is skipped.

    ``time_to_goal`` is given the comparison files (N = 3, K = 2, 3, 4, holonomic) that carry ``per_episode``
    outcomes: without ``--inputs`` it would run 500-episode comparisons of its own.
    """
    out = ["--out", str(figures_dir)]
    if module_name == "time_to_goal":
        inputs = []
        for obstacles in (2, 3, 4):
            path = results_dir / "compare" / f"{ConfigKey(3, obstacles, 'holonomic').name}.json"
            if path.is_file():
                _, data = load_report(path)
                if data["methods"] and all(Measurement(m, r, path, data["config"]["episodes"],
                                                       data["config"]["seed"]).per_episode is not None
                                           for m, r in data["methods"].items()):
                    inputs.append(str(path))
        if not inputs:
            return None, ("needs results/compare/N3_K{2,3,4}_holonomic.json with per_episode outcomes "
                          "(python -m evaluate.results --run)")
        return ["--inputs", *inputs, *out, "--no-progress"], ""
    if module_name == "trajectories":
        return [*out, "--no-progress"], ""
    if module_name in ("training_curves", "training_time"):
        training = results_dir / "training"
        if not any(training.glob("*/evaluations.csv")):
            return None, f"needs run records in {show(training)}/<run>/ (config.yaml, evaluations.csv)"
        if module_name == "training_curves":  # every run; cut at the shortest budget the seeds share
            return ["--runs", str(training / "*"), "--max-steps", str(CURVE_STEPS), *out], ""
        return ["--runs", str(training / "*_K3_holonomic_s0"), *out], ""  # the full-budget runs, N = 3, 4, 5
    return out, ""


def figure_commands(figures_dir: Path, results_dir: Path) -> list[str]:
    commands = []
    for module_name in FIGURE_MODULES:
        if importlib.util.find_spec(f"evaluate.figures.{module_name}") is None:
            continue
        try:
            argv, _ = figure_argv(module_name, figures_dir, results_dir)
        except ResultsError:
            argv = None
        if argv is not None:
            commands.append(f"python -m evaluate.figures.{module_name} "
                            + " ".join(shlex.quote(show(Path(a)) if not a.startswith("--") else a) for a in argv))
    return commands


def draw_figures(figures_dir: Path, results_dir: Path) -> list[str]:
    """Run every figure command that exists; one note per module (missing ones are skipped)."""
    notes = []
    for module_name in FIGURE_MODULES:
        full = f"evaluate.figures.{module_name}"
        if importlib.util.find_spec(full) is None:
            notes.append(f"{full}: skipped (module missing)")
            continue
        argv, why = figure_argv(module_name, figures_dir, results_dir)
        if argv is None:
            notes.append(f"{full}: skipped ({why})")
            continue
        try:
            module = importlib.import_module(full)
        except Exception as error:  # a broken module is reported, the others still run
            notes.append(f"{full}: FAILED to import ({type(error).__name__}: {error})")
            continue
        if not hasattr(module, "main"):
            notes.append(f"{full}: skipped (no main(argv))")
            continue
        try:
            module.main(argv)
            notes.append(f"{full}: drawn")
        except SystemExit as stop:
            notes.append(f"{full}: FAILED (exit {stop.code})")
        except Exception as error:  # one figure failing must not stop the document
            notes.append(f"{full}: FAILED ({type(error).__name__}: {error})")
    return notes


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m evaluate.results", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, default=Path("results"), help="results folder (default results)")
    parser.add_argument("--figures-dir", type=Path, default=Path("docs/figures"),
                        help="figures folder (default docs/figures)")
    parser.add_argument("--checkpoints", type=Path, default=Path("checkpoints"),
                        help="shipped checkpoints (default checkpoints; --run evaluates the repository's own)")
    parser.add_argument("--notes", type=Path, default=Path("evaluate/results_notes.md"),
                        help="hand-written notes included verbatim (default evaluate/results_notes.md)")
    parser.add_argument("--out", type=Path, default=Path("docs/RESULTS.md"), help="output (default docs/RESULTS.md)")
    parser.add_argument("--run", action="store_true", help="first run the missing or stale comparisons")
    parser.add_argument("--force", action="store_true", help="with --run: rerun every configuration")
    parser.add_argument("--configs", default=",".join(k.name for k in RUN_CONFIGS),
                        help="with --run: which configurations of the fixed list (default all)")
    parser.add_argument("--episodes", type=int, default=EPISODES, help=f"episodes per method (default {EPISODES})")
    parser.add_argument("--workers", type=int, default=WORKERS, help=f"processes for --run (default {WORKERS})")
    parser.add_argument("--figures", action="store_true", help="first draw the figures into --figures-dir")
    parser.add_argument("--date", default=None, help="the 'generated on' date (default today)")
    parser.add_argument("--no-progress", action="store_true")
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
