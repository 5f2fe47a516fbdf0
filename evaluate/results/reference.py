"""Reference rows and the safety layer against the paper: the extra comparison files and their sections.

Extra files (``RESULTS/compare/``, each a ``python -m evaluate.compare`` report, produced by
``python -m evaluate.results --run`` when missing or stale, or by the command ``EXTRA_RUNS`` gives):

- ``reference_N{N}_K3_holonomic.json``: the oracle (``planners/oracle.py``) and its fixed-labeling variant
  ``oracle-labeled`` beside RVO and GAP, and at N = 3 the paper-literal variants ``rvo-keep`` and ``gap-greedy``
  (``planners/variants.py``). These rows fill in the
  configuration's methods; the "Reference rows" section compares them on the episodes both methods solved.
- ``reference_<key>.json`` of every other configuration the paper trains (``RUN_CONFIGS``): ``oracle-labeled``
  alone (the configuration's own file has the oracle, RVO and GAP), the fixed-labeling floor that
  ``evaluate/results/time_target.py`` sets beside MARL+RVO's time to goal.
- ``safety_{mode}_N{N}_K3_holonomic.json``: RVO, MARL+RVO and the older assignment-shaped MARL+RVO under
  ``--safety vo`` (the paper's layer alone: the min projection without the braking fallback) and under
  ``--safety min`` (with the fallback; the learned methods' own mode). They give Table I's "MARL+RVO, the
  paper's VO layer only" rows and the measured effect of the brake. Nothing here is hard-coded: a retrained MARL+RVO changes its
  checkpoint hash, which marks these files stale.
- ``deviation_{setting}_N3_K3_holonomic.json``: the same methods under ``--safety min`` in a world with one
  setting of the safety layer changed (``--world KEY=VALUE``, ``DEVIATIONS``): the VO time horizon halved and
  doubled, the collision margin 0 and doubled. With ``safety_min_N3_K3_holonomic.json`` (the default setting)
  they give the measured effect of those deviations from the paper; they go stale like the safety files, and when
  the setting they record is no longer the one ``DEVIATIONS`` asks for (a changed default).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import reduce
from pathlib import Path

from evaluate.results.claims import MIN_SUCCESSES, PAPER_COLLISIONS, PAPER_OBSTACLES
from evaluate.results.formatting import fmt, name, ordered, pct, table
from evaluate.results.loading import (RUN_CONFIGS, ConfigResults, Measurement, Results, checkpoint_hashes,
                                      checkpoints_stale_reason, compare_command, mean_time_over, ordered_configs,
                                      solved_by_all)
from toolkit.methods import METHODS, ConfigKey

REFERENCE_METHODS = tuple(m.name for m in METHODS.values() if m.role == "reference")  # the table's reference rows
VARIANTS = tuple(m for m in REFERENCE_METHODS if METHODS[m].compare == "request")  # variants of a baseline
FLOOR = "oracle-labeled"  # the fixed-labeling floor (evaluate/results/time_target.py)
FLOOR_METHODS = (FLOOR,)  # its reference file where no fuller one exists
VO_ONLY = "vo"  # the paper's layer alone (evaluate.compare --safety vo)
VO_ONLY_LABEL = "MARL+RVO, the paper's VO layer only"
SAFETY_METHODS = tuple(m.name for m in METHODS.values() if m.safety_runs)  # the --safety vo / min runs
DEVIATION_METHODS = SAFETY_METHODS  # every --safety run is of the same methods (RVO, MARL+RVO and its ablation)
DEVIATION_KEY = ConfigKey(3, PAPER_OBSTACLES, "holonomic")
DEVIATION_SAFETY = "min"  # the learned methods' own mode; its default-setting run is safety_min_<key>.json
# the settings DEVIATIONS changes: their symbol, unit and decimals in RESULTS.md
SETTINGS = {"velocity_obstacle.time_horizon": ("τ", "s", 2), "collision_margin": ("δ", "m", 3)}


@dataclass(frozen=True)
class Deviation:
    """One setting of the safety layer evaluated at ``factor`` times its default (``evaluate.compare --world``)."""

    name: str  # the file: deviation_<name>_<key>.json
    key: str  # dotted key into WorldConfig (one of SETTINGS)
    factor: float
    label: str  # the value against the default, in words

    @property
    def default(self) -> float:
        from envs.config import WorldConfig

        return float(reduce(getattr, self.key.split("."), WorldConfig()))

    @property
    def value(self) -> float:
        return self.factor * self.default

    @property
    def assignment(self) -> str:
        """The ``--world`` setting, ``KEY=VALUE``."""
        return f"{self.key}={self.value!r}"

    def text(self) -> str:
        """The setting in RESULTS.md, e.g. ``τ = 0.25 s (halved)``."""
        symbol, unit, digits = SETTINGS[self.key]
        return f"{symbol} = {fmt(self.value, digits)} {unit} ({self.label})"


DEVIATIONS = (Deviation("horizon_half", "velocity_obstacle.time_horizon", 0.5, "halved"),
              Deviation("horizon_double", "velocity_obstacle.time_horizon", 2.0, "doubled"),
              Deviation("margin_zero", "collision_margin", 0.0, "zero"),
              Deviation("margin_double", "collision_margin", 2.0, "doubled"))


@dataclass(frozen=True)
class ExtraRun:
    """One extra comparison file: ``methods`` on ``key`` (under ``safety`` for every method, if given; in a world
    with the ``--world`` settings ``world``)."""

    prefix: str
    key: ConfigKey
    methods: tuple[str, ...]
    safety: str | None = None
    world: tuple[str, ...] = ()

    def path(self, results_dir: Path) -> Path:
        return results_dir / "compare" / f"{self.prefix}_{self.key.name}.json"

    def command(self, results_dir: Path, episodes: int, workers: int) -> str:
        return compare_command(self.key, self.path(results_dir), episodes, workers, self.methods, safety=self.safety,
                               world=self.world)


def extra_runs() -> tuple[ExtraRun, ...]:
    """The extra files (module docstring); the ``vo`` runs only where the world has that safety mode."""
    from envs.config import SAFETY_MODES

    runs = [ExtraRun("reference", ConfigKey(3, PAPER_OBSTACLES, "holonomic"), ("oracle", "rvo", "gap", *VARIANTS))]
    runs += [ExtraRun("reference", ConfigKey(n, PAPER_OBSTACLES, "holonomic"), ("oracle", "oracle-labeled", "rvo", "gap"))
             for n in (4, 5)]
    covered = {r.key for r in runs}
    runs += [ExtraRun("reference", key, FLOOR_METHODS) for key in RUN_CONFIGS if key not in covered]
    for n in (3, 4, 5):
        key = ConfigKey(n, PAPER_OBSTACLES, "holonomic")
        if VO_ONLY in SAFETY_MODES:
            runs.append(ExtraRun(f"safety_{VO_ONLY}", key, SAFETY_METHODS, VO_ONLY))
        runs.append(ExtraRun("safety_min", key, SAFETY_METHODS, "min"))
    runs += [ExtraRun(f"deviation_{d.name}", DEVIATION_KEY, DEVIATION_METHODS, DEVIATION_SAFETY, (d.assignment,))
             for d in DEVIATIONS]
    return tuple(runs)


def extra_stale_reason(run: ExtraRun, results: Results, episodes: int) -> str | None:
    """Why ``run``'s file must be (re)produced, or None when it is current."""
    path = run.path(results.results_dir)
    entry = results.configs.get(run.key)
    data = next((d for p, d in entry.files if p == path), None) if entry else None
    if data is None:
        return "missing"
    if data["config"]["episodes"] != episodes:
        return f"{data['config']['episodes']} episodes, not {episodes}"
    recorded = tuple(data["config"].get("world_overrides", []))
    if recorded != run.world:
        return f"world settings {' '.join(recorded) or 'none'}, not {' '.join(run.world) or 'none'}"
    absent = [m for m in run.methods if m not in data["methods"] and m not in data.get("skipped", {})]
    if absent:
        return f"methods not run: {', '.join(absent)}"
    current = {m: h for m, h in checkpoint_hashes(results.checkpoints_dir, run.key).items() if m in run.methods}
    return checkpoints_stale_reason(current, data)


# ---------------------------------------------------------------------------------------------- helpers


def _both(a: Measurement, b: Measurement) -> tuple[int, float | None, float | None]:
    """Episodes both solved and the two mean times over them (s), when both list the same episodes."""
    both = solved_by_all([a, b])
    if not both:
        return 0, None, None
    return len(both), mean_time_over(a, both), mean_time_over(b, both)


def success_cell(m: Measurement) -> str:
    low, high = m.success_interval
    return f"{pct(m.record['success_rate'])} [{100 * low:.1f}, {100 * high:.1f}]"


def time_cell(m: Measurement) -> str:
    low, high, count = m.ttg_interval
    interval = f" [{fmt(low)}, {fmt(high)}]" if low is not None else ""
    return f"{fmt(m.ttg)}{interval} (n={count})"


def brakes_cells(m: Measurement) -> list[str]:
    """Brakes per episode and the braked share of robot-steps (– in files older than the brake count)."""
    r = m.record
    if r.get("brakes_per_episode") is None:
        return ["–", "–"]
    return [fmt(float(r["brakes_per_episode"]), 2), f"{100 * float(r['braked_share']):.3f}%"]


def difference(a: Measurement, b: Measurement) -> str:
    """``a`` against ``b``: success rates, and the mean times on the episodes both solved."""
    text = (f"{name(a.method)} {pct(a.record['success_rate'])} vs {name(b.method)} "
            f"{pct(b.record['success_rate'])} success ({100 * (a.record['success_rate'] - b.record['success_rate']):+.1f} "
            f"points)")
    count, ta, tb = _both(a, b)
    if count:
        text += (f"; on the {count} episodes both solved {ta:.2f} s vs {tb:.2f} s ({100 * (ta / tb - 1):+.1f}%)"
                 + (f", inconclusive (fewer than {MIN_SUCCESSES})" if count < MIN_SUCCESSES else ""))
    elif a.ttg is not None and b.ttg is not None:
        text += f"; own means {a.ttg:.2f} s vs {b.ttg:.2f} s"
    collisions = (a.record["collisions"], b.record["collisions"])
    if any(collisions):
        text += f"; collisions {collisions[0]} vs {collisions[1]}"
    return text


# ---------------------------------------------------------------------------------------------- sections


def section_reference(results: Results, episodes: int, workers: int = 2) -> list[str]:
    lines = ["## Reference rows", "",
             "The oracle assigns goals by the Hungarian method on path length (straight line when free, else the "
             "shortest lattice path shortened by line of sight) and drives every path at full speed, with no "
             "coordination beyond the world's min safety layer: a floor for time to goal that a learned method can "
             "aim at. `oracle-labeled` drives the same paths with one fixed labeling (robot i takes goal i in every "
             "scene): what a start-independent labeling, the one conflict-free convention open to robots that do "
             "not sense each other's starts, costs with perfect paths. `rvo-keep` is RVO with the paper's rule for "
             "duplicate goals, `gap-greedy` GAP with the greedy assignment at full speed. Differences are on the "
             "episodes both methods solved.", ""]
    keys = [k for k in ordered_configs(results) if any(m in results.configs[k].methods for m in REFERENCE_METHODS)]
    for key in keys:
        entry = results.configs[key]
        lines += [f"### {key.label} (`{key.name}`)", ""]
        shown = [m for m in ordered(entry.methods) if m in REFERENCE_METHODS or m in ("rvo", "gap", "marl-rvo")]
        lines += table(["method", "success [95% CI]", "time to goal mean [95% CI] (s)", "collisions",
                        "brakes / episode", "braked robot-steps", "file"],
                       [[name(m), success_cell(entry.methods[m]), time_cell(entry.methods[m]),
                         str(entry.methods[m].record["collisions"]), *brakes_cells(entry.methods[m]),
                         f"`{entry.methods[m].path.name}`"] for m in shown])
        lines += ["", "Measured differences:", ""]
        pairs = [("rvo-keep", "rvo"), ("gap-greedy", "gap"), ("oracle", "rvo"), ("oracle", "gap"),
                 ("oracle", "marl-rvo"), ("oracle-labeled", "rvo"), ("oracle-labeled", "marl-rvo")]
        items = [difference(entry.methods[a], entry.methods[b]) for a, b in pairs
                 if a in entry.methods and b in entry.methods]
        lines += [f"- {item}." for item in items] or ["- none (a pair is missing)."]
        lines.append("")
    missing = [r for r in extra_runs() if r.prefix == "reference" and extra_stale_reason(r, results, episodes)]
    if missing:
        lines += ["Missing or stale reference files:", ""]
        lines += [f"- `{r.command(results.results_dir, episodes, workers)}` "
                  f"({extra_stale_reason(r, results, episodes)})" for r in missing]
    elif lines[-1] == "":
        lines.pop()
    return lines


def vo_only_rows(results: Results) -> list[list[str]]:
    """Table I rows "MARL+RVO, the paper's VO layer only" (``--safety vo`` runs) for 3, 4, 5 robots."""
    rows = []
    for robots in (3, 4, 5):
        entry = results.configs.get(ConfigKey(robots, PAPER_OBSTACLES, "holonomic"))
        m = entry.variants.get(("marl-rvo", VO_ONLY)) if entry else None
        ours = ["not run"] * 3 if m is None else [str(m.record["collisions"]), str(m.record["collision_episodes"]),
                                                  str(m.record["episodes"])]
        paper = PAPER_COLLISIONS["marl-rvo"].get(robots)  # the paper's MARL+RVO has its VO layer only
        rows.append([VO_ONLY_LABEL, str(robots), "not reported" if paper is None else str(paper), *ours])
    return rows


def _variant(entry: ConfigResults | None, method: str, mode: str) -> Measurement | None:
    """``method`` under safety ``mode``: a ``--safety`` run, or the method's own run when that is its mode."""
    if entry is None:
        return None
    if (method, mode) in entry.variants:
        return entry.variants[(method, mode)]
    own = entry.methods.get(method)
    if own is not None and (own.safety == mode or (own.safety is None and method == "marl-rvo" and mode == "min")):
        return own
    return None


def deviation_lines(results: Results, key: str) -> list[str]:
    """The measured effect of the world setting ``key`` (one of ``SETTINGS``): a table, indented to sit in the
    deviations list, of every ``DEVIATIONS`` value of it next to the default (``--safety min`` runs at
    ``DEVIATION_KEY``), or a note that it is not measured yet."""
    entry = results.configs.get(DEVIATION_KEY)
    default = Deviation("default", key, 1.0, "default")  # its rows: the --safety min runs
    rows, measured = [], False
    for setting in sorted([*(d for d in DEVIATIONS if d.key == key), default], key=lambda d: d.factor):
        for method in DEVIATION_METHODS:
            if setting is default:
                m = _variant(entry, method, DEVIATION_SAFETY)
            else:
                m = entry.deviations.get((method, (setting.assignment,))) if entry else None
                measured |= m is not None
            cells = ["not run"] * 5 if m is None else [
                success_cell(m), f"{m.record['collisions']} in {m.record['collision_episodes']} episodes", time_cell(m),
                brakes_cells(m)[0], f"`{m.path.name}`"]
            rows.append([setting.text(), name(method), *cells])
    if not measured:
        return ["  Not measured yet (the commands that measure it are listed at the end of this section)."]
    header = ["setting", "method", "success [95% CI]", "collisions", "time to goal mean [95% CI] (s)",
              "brakes / episode", "file"]
    return ["", *(f"  {line}" for line in table(header, rows)), ""]


def section_safety(results: Results, episodes: int, workers: int = 2) -> list[str]:
    """The safety layer's deviations from the paper, with the measured effect of each where it can be measured."""
    worlds = [d["config"]["world"] for e in results.configs.values() for _, d in e.files
              if not d["config"].get("world_overrides")]  # the default world, not a --world run's
    vo = (worlds[0].get("velocity_obstacle") or {}) if worlds else {}
    margin = worlds[0].get("collision_margin") if worlds else None
    trained: dict[str, set[str]] = {}  # method -> sharpness values of its checkpoints trained with the sigmoid
    for r in results.checkpoints:
        world = r["meta"].get("world") or {}
        c = (world.get("velocity_obstacle") or {}).get("sigmoid_sharpness")
        if world.get("safety") == "sigmoid" and c is not None:
            trained.setdefault(r["method"], set()).add(fmt(float(c), 0))
    sharpness = [f"{', '.join(sorted(values, key=float))} ({name(m)})" for m, values in
                 ((m, trained[m]) for m in ordered(trained))]
    where = (f"N = {DEVIATION_KEY.robots}, K = {DEVIATION_KEY.obstacles}, {DEVIATION_KEY.dynamics}, "
             f"the methods of the brake's table below under the {DEVIATION_SAFETY} safety, "
             f"`evaluate.compare --safety {DEVIATION_SAFETY} --world KEY=VALUE`; the default rows are the "
             f"`--safety {DEVIATION_SAFETY}` runs")
    lines = ["## The safety layer against the paper", "",
             "The paper's layer projects each robot's velocity out of the velocity obstacles of its neighbours "
             "(sigmoid projection in training, min projection at inference). Ours differs as follows.", "",
             f"- Truncated velocity obstacles with a time horizon of τ = {fmt(vo.get('time_horizon'))} s: only "
             f"collisions within the horizon are excluded. Measured with τ halved and doubled ({where}; the "
             "episodes are the same for every τ):",
             *deviation_lines(results, "velocity_obstacle.time_horizon"),
             f"- The collision margin δ = {fmt(margin, 3)} m is added to every radius of the velocity obstacles. "
             "δ is also the world's collision test (a gap below δ counts as a collision), the brake's threshold, "
             "the spacing of the sampled starts, goals and obstacles and part of RVO's ORCA radius: changing it "
             "changes all of these together, and so the sampled episodes and what counts as a collision. Measured "
             f"with δ = 0 and δ doubled ({where}):",
             *deviation_lines(results, "collision_margin"),
             "- The workspace walls are velocity obstacles too (half-planes). Not measured: no setting of the world "
             "or of `envs/velocity_obstacle/` turns them off.",
             "- A braking fallback, which the paper does not have: after the projection the joint motion is checked "
             "exactly and every robot of a pair that would come closer than δ is stopped. Its effect is measured "
             "below (collisions with the paper's layer alone, `--safety vo`, against ours, `--safety min`); how "
             "often it fires under every method's own safety mode is in the brakes columns of the tables above.",
             "- The training sigmoid's sharpness c is not given in the paper; the shipped checkpoints trained with the "
             f"sigmoid projection used c = {'; '.join(sharpness) or '– (none shipped)'}. Not measured (it would need "
             "retraining).", ""]
    rows = []
    for robots in (3, 4, 5):
        entry = results.configs.get(ConfigKey(robots, PAPER_OBSTACLES, "holonomic"))
        methods = ordered({m for m, _ in entry.variants} | {"marl-rvo"}) if entry else []
        for method in methods:
            paper_only, ours = _variant(entry, method, VO_ONLY), _variant(entry, method, "min")
            if paper_only is None and ours is None:
                continue
            cells = []
            for m in (paper_only, ours):
                cells += ["not run", "–"] if m is None else [f"{m.record['collisions']} in "
                                                            f"{m.record['collision_episodes']} episodes",
                                                            pct(m.record["success_rate"])]
            rows.append([name(method), str(robots), *cells, brakes_cells(ours)[0] if ours else "–",
                         str((ours or paper_only).record["episodes"])])
    if rows:
        lines += table(["method", "robots", "collisions, VO layer only", "success, VO layer only",
                        "collisions, with the brake", "success, with the brake", "brakes / episode, with the brake",
                        "episodes"], rows)
    else:
        lines.append("The brake's effect is not measured yet.")
    missing = [r for r in extra_runs() if r.prefix.startswith(("safety_", "deviation_"))
               and extra_stale_reason(r, results, episodes)]
    if missing:
        lines += ["", "Missing or stale safety files:", ""]
        lines += [f"- `{r.command(results.results_dir, episodes, workers)}` "
                  f"({extra_stale_reason(r, results, episodes)})" for r in missing]
    from envs.config import SAFETY_MODES

    if VO_ONLY not in SAFETY_MODES:
        lines += ["", f"The world has no `{VO_ONLY}` safety mode yet, so the VO-only runs cannot be made."]
    return lines
