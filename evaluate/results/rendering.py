"""``docs/RESULTS.md`` from loaded results: one function per section, ``render`` puts them together.

The output is deterministic: the only date is the "generated on" line; the machine section describes the
machine that renders, and every result file is listed with the CPU that produced it.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from evaluate.results.claims import (CITE_SETUP, CITE_TABLE, COMPARABLE, MIN_SUCCESSES, PAPER_COLLISIONS,
                                     PAPER_OBSTACLES, PAPER_RUNS, TARGET_SUCCESS, Claim, claims)
from evaluate.results.figures import figure_commands
from evaluate.results.formatting import fmt, name, ordered, pct, table
from evaluate.results.loading import (EPISODES, LEARNED, MADDPG_BENCH, RUN_CONFIGS, Results, ResultsError,
                                      bench_command, compare_command, load_json, ordered_configs, recorded_cpu,
                                      recorded_machine, report_command, show, stale_reason)
from evaluate.results.reference import (brakes_cells, section_reference, section_safety, success_cell, time_cell,
                                        vo_only_rows)
from evaluate.results.time_target import section_time_target
from toolkit.checkpoint import machine_info
from toolkit.methods import METHODS, ConfigKey, default_compare_methods
from toolkit.rewards import ASSIGNMENT_FREE

PAPER_RESULTS = tuple(m.name for m in METHODS.values() if m.paper_results)  # the methods the paper reports on
PAPER_MADDPG = tuple(m for m in PAPER_RESULTS if METHODS[m].algorithm == "maddpg")  # its MADDPG methods (setup)
MADDPG_BENCH_COMMAND = ("python -m evaluate.bench --only maddpg_updates_per_s,maddpg_training_env_steps_per_s "
                        "--seconds 3 --json")
FIGURE_CAPTIONS = {
    "velocity_obstacle.png": "Union of truncated velocity obstacles, a commanded velocity and its min and sigmoid "
                             "projections (the paper's fig:vo)",
    "projection_min_vs_sigmoid.png": "A commanded velocity swept across one cone: min projection (discontinuous) "
                                     "and sigmoid projection for several sharpness values (the paper's fig:smoothvsmins)",
}


def section_machine(results: Results) -> list[str]:
    info = machine_info()
    lines = ["## Machine", "", "The machine that rendered this file:", ""]
    lines += table(["item", "value"], [["CPU", info["cpu"]], ["logical cores", info["cores"]],
                                       ["Python", info["python"]], ["torch", info["torch"]], ["numba", info["numba"]],
                                       ["stable-baselines3", info["stable-baselines3"]], ["numpy", info["numpy"]]])
    measured = {}
    for entry in results.configs.values():
        for path, data in entry.files:
            machine = recorded_machine(data)
            if machine is not None:
                measured[show(path)] = machine
    different = {p: m for p, m in sorted(measured.items()) if m != info}
    if different:
        lines += ["", "Comparison files measured on another machine (from the machine they record):", ""]
        lines += table(["file", "CPU", "cores", "Python", "torch"],
                       [[f"`{p}`", str(m.get("cpu")), str(m.get("cores")), str(m.get("python")), str(m.get("torch"))]
                        for p, m in different.items()])
    return lines


def section_commands(results: Results, render_command: str) -> list[str]:
    lines = ["## Commands", "", f"This file: `{render_command}`. Everything (comparisons, figures, this file): "
             "`python -m evaluate.results --run --figures`. CPU: the model name (`/proc/cpuinfo`) each file "
             "records; results differ slightly between CPU models (`tests/test_regression.py`).", ""]
    rows = []
    for key in ordered_configs(results):
        for path, data in results.configs[key].files:
            rows.append([f"`{show(path)}`", recorded_cpu(data), f"`{report_command(path, data)}`"])
    if results.bench is not None:
        rows.append([f"`{show(results.results_dir / 'bench.json')}`", recorded_cpu(results.bench),
                     f"`{bench_command(results.results_dir)}`"])
    extra = results.results_dir / MADDPG_BENCH
    if extra.is_file():
        rows.append([f"`{show(extra)}`", recorded_cpu(load_json(extra)), f"`{MADDPG_BENCH_COMMAND} {show(extra)}`"])
    if rows:
        lines += table(["file", "CPU", "command"], rows)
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


def assignment_cells(record: dict[str, Any]) -> list[str]:
    """Optimal-assignment share, cost ratio and top-labeling share of a compare record ("–" if not recorded)."""
    def percent(key: str) -> str:
        return "–" if record.get(key) is None else f"{100.0 * record[key]:.0f}%"
    ratio = record.get("assignment_cost_ratio")
    return [percent("assignment_optimal_share"), "–" if ratio is None else f"{ratio:.2f}", percent("labeling_share")]


def section_main_tables(results: Results) -> list[str]:
    lines = ["## Results per configuration", "",
             "Time to goal is over successful episodes only (success: every goal covered, no collision): its mean "
             "with a 95% bootstrap interval and the number n of episodes it rests on. Success: 95% Wilson interval. "
             "Collisions: new contacts; collision episodes: episodes with at least one. Brakes: robot-steps the "
             "braking fallback stopped (the paper has no such fallback), per episode and as a share of all "
             "robot-steps. Step: policy time per environment-step (ms). Assignment (over the episodes that covered "
             "every goal): the share that ended in a minimum-sum robot-to-goal assignment, the mean ratio of the "
             "final labeling's start-to-goal distance sum to the minimum, and the share of the most common "
             "robot-to-goal permutation (100%: one fixed labeling in every scene, no assignment learned; "
             "`evaluate.compare.assignment_summary`); – where the file predates these measures.", ""]
    if not results.configs:
        return lines + ["No comparison files."]
    header = ["method", "episodes", "success [95% CI]", "collisions", "collision episodes",
              "time to goal mean [95% CI] (s)", "median (s)", "IQR p25–p75 (s)", "projections / episode",
              "brakes / episode", "braked robot-steps", "step (ms)", "optimal assignment", "cost / optimal",
              "top labeling", "file"]
    for key in ordered_configs(results):
        entry = results.configs[key]
        lines += [f"### {key.label} (`{key.name}`)", ""]
        rows = []
        for method in ordered(entry.methods):
            m = entry.methods[method]
            r, t = m.record, m.record["time_to_goal"]
            rows.append([name(method), str(r["episodes"]), success_cell(m), str(r["collisions"]),
                         str(r["collision_episodes"]), time_cell(m), fmt(t["median"]),
                         f"{fmt(t['p25'])}–{fmt(t['p75'])}", fmt(float(r["projections_per_episode"]), 1),
                         *brakes_cells(m), fmt(float(r["step_ms"]), 4), *assignment_cells(r), f"`{m.path.name}`"])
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
    for method in ordered(set(PAPER_COLLISIONS) | set(PAPER_RESULTS)):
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
    rows += vo_only_rows(results)  # from the --safety vo runs of MARL+RVO (safety_vo_<key>.json)
    return lines + table(["method", "robots", "paper collisions", "our collisions", "our collision episodes",
                          "our episodes"], rows)


def section_claims(claim_list: list[Claim]) -> list[str]:
    lines = ["## The paper's claims", "",
             "Verdicts computed from the tables below. Time to goal counts successful episodes only; two methods "
             "are compared on the episodes both solved when both files list per-episode outcomes, otherwise on "
             f"each one's mean. 'Comparable': at most {1 + COMPARABLE:.2f} × the peer's time; 'converged': "
             f"success ≥ {pct(TARGET_SUCCESS)}. A time comparison resting on fewer than {MIN_SUCCESSES} successful "
             "episodes of a method is **inconclusive**; a claim holds only when every comparison is conclusive "
             "and supports it.", ""]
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
                      if r["method"] in PAPER_MADDPG}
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
        chain = f"{r['chain_wall_time_s']:.0f}" if r.get("chain_wall_time_s") is not None else "–"
        val = (f"{pct(validation.get('success_rate'))} of {validation.get('episodes')} at step {validation.get('step')}"
               if validation.get("success_rate") is not None else "–")
        notes = (f"[TRAINING.md]({Path(os.path.relpath(r['training_md'], out_dir)).as_posix()})"
                 if r["training_md"] is not None else "–")
        rows.append([name(r["method"]), r["config"], str(r["seed"]), fmt(r["steps"]), wall, at_ckpt, chain, val, test,
                     notes])
    lines += ["The run's own wall time, and with every warm-start parent's (a curriculum's whole cost, what the 60-min "
              "budget counts).", ""]
    lines += table(["method", "configuration", "seed", "steps at checkpoint", "training wall time (s)",
                    "wall time at checkpoint (s)", "with warm-start parents (s)", "validation success", "test success",
                    "notes"], rows)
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
        {k: v for k, v in bench.items() if k not in ("ratios", "machine")})])
    extra = results.results_dir / MADDPG_BENCH
    if extra.is_file():  # MADDPG speed, measured in a run of its own (no peer to compare with)
        data = load_json(extra)
        if not isinstance(data, dict):
            raise ResultsError(f"{extra}: not a bench report (top level is not an object)")
        lines += ["", f"MADDPG update rounds per second (`paper`: hidden 128, one network per robot, batch 1024; "
                  f"`yaml`: the marl-rvo YAML, hidden 64, shared, batch 256, per-robot critics; `shipped`: the same "
                  f"with one team MLP critic and 3-step targets, the shipped unicycle checkpoints' network; `set`: that "
                  f"with the set networks, hidden 32; `set_critic`: `shipped` with the set critic beside the MLP "
                  f"actors, the shipped holonomic checkpoints' network at N = 3, 4 and 5) and training env-steps/s of "
                  f"MARL+RVO in the `yaml`, `shipped` and `set_critic` configurations, from "
                  f"`{show(extra)}` (`{MADDPG_BENCH_COMMAND} {show(extra)}`):", ""]
        lines += table(["measure", "value"], [[f"`{k}`", _number(v)] for k, v in _flatten(
            {k: v for k, v in data.items() if k != "machine"})])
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
    for method in ordered(PAPER_COLLISIONS):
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
        elif c.verdict == "inconclusive":
            thin = [e for e in c.evidence if e.endswith("inconclusive")]
            items.append(f"Claim '{c.text}' ({c.citation}) is inconclusive: " + "; ".join(thin) + ".")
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
        signal = algo.get("reward_signal", algo.get("shaping_potential"))  # the key's name before session 5
        kind = f"'{signal}', {'assignment-free' if signal in ASSIGNMENT_FREE else 'assignment-based'}"
        if algo.get("dense_weight"):
            extras.append(f"a dense term of weight {fmt(algo['dense_weight'])} ({kind})")
        if algo.get("shaping_weight") and signal not in (None, "none"):
            extras.append(f"potential-based shaping ({kind}, weight {fmt(algo['shaping_weight'])})")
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
             section_claims(claim_list), section_main_tables(results), section_reference(results, episodes),
             section_time_target(results, episodes),
             section_safety(results, episodes), section_missing(results, episodes),
             section_setup(results), section_training(results, out_dir), section_bench(results),
             section_figures(figures_dir, out_dir, results.results_dir), section_differences(results, claim_list, notes)]
    return "\n\n".join("\n".join(p) for p in parts) + "\n"
