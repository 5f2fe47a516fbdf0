"""evaluate.results: RESULTS.md from synthetic compare reports (paper table, verdicts, missing files, errors)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from evaluate import results as res

WORLD = {"robots": 3, "obstacles": 3, "dynamics": "holonomic", "safety": "min", "bound": 1.0, "robot_radius": 0.05,
         "obstacle_radius": 0.12, "goal_radius": 0.02, "sensing_radius": 0.2, "episode_length": 300, "dt": 0.1}


def record(success_rate: float, ttg: float | None = 2.5, collisions: int = 0, collision_episodes: int = 0,
           episodes: int = 500, per_episode: bool = True) -> dict:
    """One method's compare record (same keys as evaluate.compare.summarize)."""
    wins = round(success_rate * episodes)
    times = {"mean": ttg, "median": ttg, "p25": ttg, "p75": ttg} if wins else dict.fromkeys(res.TIME_KEYS)
    out = {"episodes": episodes, "success_rate": wins / episodes, "collisions": collisions,
           "collision_episodes": collision_episodes, "time_to_goal": times, "projections_per_episode": 1.5,
           "step_ms": 0.0125, "planning_ms": 0.1, "path_length": 2.4, "planning_failures": 0,
           "failure_reasons": {}, "wall_time_s": 0.5}
    if per_episode:
        out["per_episode"] = {"success": [i < wins for i in range(episodes)],
                              "time_to_goal_s": [ttg if i < wins else None for i in range(episodes)],
                              "collisions": [0] * episodes}
    return out


def report(robots: int, obstacles: int, methods: dict, skipped: dict | None = None, dynamics: str = "holonomic",
           episodes: int = 500) -> dict:
    world = {**WORLD, "robots": robots, "obstacles": obstacles, "dynamics": dynamics}
    return {"config": {"world": world, "episodes": episodes, "seed": 10000, "workers": 2,
                       "methods": list(methods) + list(skipped or {})},
            "methods": methods, "skipped": skipped or {}}


def write(path: Path, data: dict | str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(data if isinstance(data, str) else json.dumps(data, indent=2))
    return path


SKIP = {"cppo": "cppo: no checkpoint at ...; train one with:\n  python -m toolkit.train cppo ...",
        "capt": "CAPT is not applicable: the workspace has 3 obstacles"}


def skipped_rest(methods: dict) -> dict:
    """``SKIP`` plus a skip reason for every other default method: a complete comparison file."""
    from toolkit.methods import default_compare_methods

    return {**{m: "not applicable" for m in default_compare_methods() if m not in methods and m not in SKIP}, **SKIP}


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """results/ with N3_K3 and N4_K3 compare files and an RVO/GAP-only baseline for N5_K3."""
    results = tmp_path / "results"
    write(results / "compare" / "N3_K3_holonomic.json", report(3, 3, {
        "marl": record(0.9, ttg=2.0, collisions=37, collision_episodes=30), "marl-rvo": record(0.95, ttg=2.9),
        "rvo": record(1.0, ttg=2.7), "gap": record(1.0, ttg=3.0)}, skipped_rest({"marl", "marl-rvo", "rvo", "gap"})))
    write(results / "compare" / "N4_K3_holonomic.json", report(4, 3, {
        "marl": record(0.7, ttg=3.5, collisions=120, collision_episodes=90), "marl-rvo": record(0.5, ttg=3.1),
        "rvo": record(1.0, ttg=2.7), "gap": record(1.0, ttg=3.0)}, skipped_rest({"marl", "marl-rvo", "rvo", "gap"})))
    write(results / "baselines" / "rvo_gap_N5_K3.json",
          report(5, 3, {"rvo": record(1.0, ttg=2.9, per_episode=False), "gap": record(1.0, ttg=3.2, per_episode=False)}))
    (tmp_path / "checkpoints").mkdir()
    return tmp_path


def render(tree: Path, **kw) -> str:
    loaded = res.load_results(tree / "results", tree / "checkpoints")
    return res.render(loaded, tree / "docs" / "figures", tree / "docs" / "RESULTS.md", kw.get("notes"), "2000-01-01")


def test_paper_table_holds_our_numbers_next_to_the_paper(tree: Path) -> None:
    text = render(tree)
    assert "| MARL | 3 | 84 | 37 | 30 | 500 |" in text
    assert "| MARL | 4 | 192 | 120 | 90 | 500 |" in text
    assert "| MARL | 5 | 354 | not run | not run | not run |" in text
    assert "| MARL+RVO | 3 | 0 | 0 | 0 | 500 |" in text
    assert "| RVO | 5 | not reported | 0 | 0 | 500 |" in text  # filled in from the baseline file
    assert "the paper reports 84 collisions over 500 runs; ours 37 collisions (30 episodes with one)" in text
    # Main table: the record's numbers, and where they come from.
    assert ("| MARL | 500 | 90.0% [87.1, 92.3] | 37 | 30 | 2.00 [2.00, 2.00] (n=450) | 2.00 | 2.00–2.00 | 1.5 | – | – "
            "| 0.0125 | – | – | – | `N3_K3_holonomic.json` |") in text  # intervals computed for files without them
    assert ("| GAP | 500 | 100.0% [99.2, 100.0] | 0 | 0 | 3.20 (n=500) | 3.20 | 3.20–3.20 | 1.5 | – | – | 0.0125 "
            "| – | – | – | `rvo_gap_N5_K3.json` |") in text  # no per-episode times: no bootstrap interval


def test_verdicts_follow_the_numbers(tree: Path) -> None:
    verdicts = {c.key: c for c in res.claims(res.load_results(tree / "results", tree / "checkpoints"))}
    # N3: MARL 2.0 s beats 2.7 / 2.9 / 3.0; N4: MARL 3.5 s is slower than RVO 2.7 s.
    assert verdicts["marl_fastest"].verdict == "does not hold"
    assert [e.endswith("→ holds") for e in verdicts["marl_fastest"].evidence] == [True, False]
    assert "RVO 2.70 s (500/500 successful; on the 450 episodes both solved: 2.00 s vs 2.70 s)" in \
        verdicts["marl_fastest"].evidence[0]
    # MARL+RVO 2.9 s <= 1.1 * 2.7 s (N3) but 3.1 s > 2.97 s (N4).
    assert [e.endswith("→ holds") for e in verdicts["marl_rvo_vs_planners"].evidence] == [True, False]
    assert verdicts["marl_unsafe"].verdict == "holds" and verdicts["planners_safe"].verdict == "holds"
    assert verdicts["marl_rvo_safe"].verdict == "holds"
    assert verdicts["cppo_fails"].verdict == "not measured"  # C-PPO skipped everywhere
    assert verdicts["marl_rvo_converges"].verdict == "does not hold"  # 50% on N4
    assert verdicts["training_time_growth"].verdict == "not measured"

    # Only N3: MARL fastest holds; a C-PPO that converges refutes "C-PPO does not converge".
    (tree / "results" / "compare" / "N4_K3_holonomic.json").unlink()
    path = tree / "results" / "compare" / "N3_K3_holonomic.json"
    data = json.loads(path.read_text())
    data["methods"]["cppo"] = record(0.95, ttg=2.6)
    del data["skipped"]["cppo"]
    write(path, data)
    verdicts = {c.key: c for c in res.claims(res.load_results(tree / "results", tree / "checkpoints"))}
    assert verdicts["marl_fastest"].verdict == "holds"
    assert verdicts["marl_rvo_vs_planners"].verdict == "holds"
    assert verdicts["cppo_fails"].verdict == "does not hold"
    text = render(tree)
    assert ("| MARL gives the best (lowest) time to goal, over its collision-free runs | "
            "Sec. IV-B and Fig. fig:timeplots | **holds** |") in text
    assert "C-PPO success 95.0% of 500 episodes (target 90.0%) → does not hold" in text

    # A MARL with no successful episode leaves the time claims unmeasured.
    data["methods"]["marl"] = record(0.0, collisions=400, collision_episodes=300)
    data["methods"]["marl-rvo"] = record(0.0)
    write(path, data)
    verdicts = {c.key: c for c in res.claims(res.load_results(tree / "results", tree / "checkpoints"))}
    assert verdicts["marl_fastest"].verdict == "not measured"
    assert verdicts["marl_faster_than_marl_rvo"].verdict == "not measured"


def marl_fastest_on_n3(tree: Path, **extra: dict) -> res.Claim:
    """The "MARL fastest" claim on N3_K3 alone: MARL 2.0 s, MARL+RVO 2.9 s, RVO 2.7 s, GAP 3.0 s (500 episodes
    each) and ``extra`` records (keyword ``_`` for ``-``) added or replacing those."""
    (tree / "results" / "compare" / "N4_K3_holonomic.json").unlink(missing_ok=True)
    methods = {"marl": record(0.9, ttg=2.0), "marl-rvo": record(0.95, ttg=2.9), "rvo": record(1.0, ttg=2.7),
               "gap": record(1.0, ttg=3.0), **{key.replace("_", "-"): value for key, value in extra.items()}}
    write(tree / "results" / "compare" / "N3_K3_holonomic.json", report(3, 3, methods, skipped_rest(methods)))
    claims = {c.key: c for c in res.claims(res.load_results(tree / "results", tree / "checkpoints"))}
    return claims["marl_fastest"]


def test_a_thin_comparison_does_not_mask_a_conclusive_refutation(tree: Path) -> None:
    """MARL 2.0 s is slower than RVO 1.8 s on 450 shared episodes: refuted, whatever the C-PPO comparison
    (10 shared episodes) says; a thin comparison alone leaves the claim inconclusive, never "holds"."""
    claim = marl_fastest_on_n3(tree, rvo=record(1.0, ttg=1.8), cppo=record(0.02, ttg=1.0))
    assert claim.verdict == "does not hold"
    assert "(fewer than 30 successful episodes behind the comparison with C-PPO 10)" in claim.evidence[0]
    assert claim.evidence[0].endswith("(refuted by the conclusive comparison with RVO) → does not hold")
    for cppo_time in (1.0, 3.5):  # the thin comparison refutes / supports; every conclusive one supports
        assert marl_fastest_on_n3(tree, cppo=record(0.02, ttg=cppo_time)).verdict == "inconclusive"
    assert marl_fastest_on_n3(tree).verdict == "holds"  # every comparison conclusive and supporting


def test_reference_and_ablation_rows_are_not_peers_of_the_papers_claims(tree: Path) -> None:
    """The oracle (1.5 s) and RVO with the paper's duplicate-goal rule (1.2 s, 500 episodes) are faster than
    MARL (2.0 s), and MARL with the assignment-shaped reward solved 1 episode: none of them is the paper's method,
    so MARL still beats every paper method (RVO 2.7 s, MARL+RVO 2.9 s, GAP 3.0 s) and the claim holds."""
    from toolkit.methods import METHODS

    claim = marl_fastest_on_n3(tree, oracle=record(1.0, ttg=1.5), rvo_keep=record(1.0, ttg=1.2),
                               marl_assigned=record(0.002, ttg=1.0))
    assert claim.verdict == "holds"
    assert "Oracle" not in claim.evidence[0] and METHODS["rvo-keep"].label not in claim.evidence[0]
    assert METHODS["marl-assigned"].label not in claim.evidence[0] and "RVO 2.70 s" in claim.evidence[0]
    assert {m.name for m in METHODS.values() if m.role != "paper"} == {"oracle", "oracle-labeled", "rvo-keep",
                                                                        "gap-greedy", "marl-rvo-assigned",
                                                                        "marl-assigned"}


def test_missing_and_stale_configurations_are_listed_with_their_command(tree: Path) -> None:
    text = render(tree)
    compare_dir = (tree / "results" / "compare").as_posix()
    missing = text.split("## Missing or stale results")[1].split("\n## ")[0]
    assert (f"| N5_K3_holonomic | missing | `python -m evaluate.compare --robots 5 --obstacles 3 --dynamics holonomic "
            f"--episodes 500 --workers 2 --json {compare_dir}/N5_K3_holonomic.json` |") in missing
    assert "| N3_K3_unicycle | missing |" in missing and "| N3_K2_holonomic | missing |" in missing
    assert "N3_K3_holonomic" not in missing.split("Methods skipped")[0]  # complete: measured or skipped
    # A checkpoint shipped after the run makes the file stale.
    write(tree / "checkpoints" / "cppo" / "N3_K3_holonomic" / "meta.json",
          {"method": "cppo", "seed": 1, "command": "python -m toolkit.train cppo", "files": {"model.pt": "ab"}})
    text = render(tree)
    assert "| N3_K3_holonomic | skipped cppo but a checkpoint is shipped now |" in text


def test_malformed_json_raises_an_error_naming_the_file(tree: Path, capsys) -> None:
    bad = write(tree / "results" / "compare" / "N3_K3_unicycle.json", '{"config": {"world": ')
    with pytest.raises(res.ResultsError, match="N3_K3_unicycle.json: not valid JSON"):
        res.load_results(tree / "results", tree / "checkpoints")
    assert res.main(["--results", str(tree / "results"), "--checkpoints", str(tree / "checkpoints"),
                     "--out", str(tree / "out.md")]) == 2
    assert str(bad) in capsys.readouterr().err and not (tree / "out.md").exists()
    broken = report(3, 3, {"rvo": record(1.0)}, dynamics="unicycle")
    del broken["methods"]["rvo"]["success_rate"]
    write(bad, broken)
    with pytest.raises(res.ResultsError, match=r"N3_K3_unicycle.json: .*'methods.rvo' has no 'success_rate'"):
        res.load_results(tree / "results", tree / "checkpoints")
    write(bad, report(4, 3, {"rvo": record(1.0)}, dynamics="unicycle"))
    with pytest.raises(res.ResultsError, match="N3_K3_unicycle.json: its name says N3_K3_unicycle but it holds N4_K3"):
        res.load_results(tree / "results", tree / "checkpoints")


def test_rendering_twice_gives_the_same_file(tree: Path) -> None:
    figures = tree / "docs" / "figures"
    figures.mkdir(parents=True)
    (figures / "time_to_goal.png").write_bytes(b"\x89PNG\r\n")
    notes = write(tree / "notes.md", "Hand-written *notes*, kept verbatim.\n\n| a | b |\n")
    write(tree / "results" / "bench.json", {"single_env": {"N3_K3": {"min": 12000.0}},
                                            "peers": {"mpe2_simple_spread_N3": 3000.0},
                                            "ratios": {"single_min_vs_mpe2": 4.0}})
    meta = {"method": "marl-rvo", "seed": 7, "steps": 1000, "wall_time_s": 12.5, "command": "python -m toolkit.train x",
            "evaluation": {"success_rate": 0.05, "episodes": 200, "step": 1000},
            "algo": {"gamma": 0.95, "buffer_size": 100000, "batch_size": 256},
            "world": {"reward": {"sparse": False}}, "versions": {"torch": "2.13.0+cpu"}}
    folder = tree / "checkpoints" / "marl-rvo" / "N3_K3_holonomic"
    write(folder / "meta.json", meta)
    write(folder / "TRAINING.md", "# how this checkpoint was trained\n")
    write(folder / "results.json", {"steps": 1000, "wall_time_s": 1758.0, "chain_wall_time_s": 3000.0,  # a warm start
                                    "test_best": {"success_rate": 0.016, "episodes": 500}})
    out = tree / "docs" / "RESULTS.md"
    argv = ["--results", str(tree / "results"), "--checkpoints", str(tree / "checkpoints"), "--figures-dir",
            str(figures), "--notes", str(notes), "--out", str(out), "--date", "2000-01-01"]
    assert res.main(argv) == 0
    first = out.read_text()
    assert res.main(argv) == 0
    assert out.read_text() == first
    assert first.count("Generated on 2000-01-01.") == 1
    assert "**Time to goal over successful episodes per method and obstacle count (the paper's fig:timeplots)** " \
           "(`time_to_goal.png`)\n\n![time_to_goal](figures/time_to_goal.png)" in first
    assert first.rstrip("\n").endswith("Hand-written *notes*, kept verbatim.\n\n| a | b |")
    assert "| `single_min_vs_mpe2` | single env steps/s, min projection, N3 K3, vs mpe2 simple_spread N3 | " \
           "1.2e+04 | 3000 | 4× | higher |" in first
    assert ("| MARL+RVO | N3_K3_holonomic | 7 | 1000 | 1758 | 12 | 3000 | 5.0% of 200 at step 1000 | 1.6% of 500 "
            "| [TRAINING.md](../checkpoints/marl-rvo/N3_K3_holonomic/TRAINING.md) |") in first
    assert "| minibatch | 1024 | 256 | no |" in first and "- minibatch: paper 1024, ours 256." in first


def test_run_writes_missing_comparisons_through_the_compare_api(tree: Path, monkeypatch) -> None:
    from evaluate import compare

    calls, extras = [], []

    def fake(methods, config, episodes, seed, workers, progress=True, safety=None):
        calls.append((config.robots, config.obstacles, config.dynamics, episodes, seed, workers))
        extras.append((tuple(methods), safety))
        return report(config.robots, config.obstacles, {m: record(1.0, episodes=episodes) for m in ("rvo", "gap")},
                      {m: "not applicable" for m in methods if m not in ("rvo", "gap")}, config.dynamics, episodes)

    monkeypatch.setattr(compare, "compare", fake)
    argv = ["--results", str(tree / "results"), "--checkpoints", str(tree / "checkpoints"), "--out",
            str(tree / "RESULTS.md"), "--run", "--configs", "N3_K3_holonomic,N3_K3_unicycle", "--episodes", "4",
            "--workers", "1", "--no-progress", "--date", "2000-01-01"]
    assert res.main(argv) == 0
    # N3_K3_holonomic is stale (500 episodes, not 4), the unicycle file is missing; then both configurations'
    # extra files (reference rows, the fixed-labeling floor, safety variants) are missing too.
    from evaluate.results.reference import extra_runs

    wanted = [r for r in extra_runs() if r.key.name in ("N3_K3_holonomic", "N3_K3_unicycle")]
    assert any(r.key.dynamics == "unicycle" for r in wanted)
    assert calls == [(3, 3, "holonomic", 4, 10000, 1), (3, 3, "unicycle", 4, 10000, 1)] + \
        [(r.key.robots, r.key.obstacles, r.key.dynamics, 4, 10000, 1) for r in wanted]
    assert extras[2:] == [(r.methods, r.safety) for r in wanted]
    written = json.loads((tree / "results" / "compare" / "N3_K3_unicycle.json").read_text())
    assert written["provenance"]["command"].startswith("python -m evaluate.compare --robots 3 --obstacles 3 "
                                                       "--dynamics unicycle --episodes 4 --workers 1 --json ")
    assert "3 robots, 3 obstacles, unicycle" in (tree / "RESULTS.md").read_text()
    assert res.main(argv) == 0 and len(calls) == 2 + len(wanted)  # current now: nothing reruns


def test_repository_results_render(tmp_path: Path) -> None:
    root = Path(__file__).resolve().parents[1]
    notes = root / "docs" / "results_notes.md"
    assert "TODO" not in notes.read_text().upper()
    text = res.render(res.load_results(root / "results", root / "checkpoints"), root / "docs" / "figures",
                      tmp_path / "RESULTS.md", notes, "2000-01-01")
    assert "## Collisions against the paper" in text and "| MARL | 3 | 84 |" in text
    assert notes.read_text().rstrip("\n") in text
    # each checkpoint's training signal is named as its meta records it, assignment-free or not
    for line in text.splitlines():
        if "was trained with a reward beyond" in line and "dense" in line:
            assigned = "assignment-shaped" in line
            assert ("assignment-based" in line) == assigned and ("assignment-free" in line) != assigned, line


def test_figures_option_calls_each_figure_module_with_the_arguments_it_declares(tree: Path, monkeypatch) -> None:
    import importlib.machinery
    import sys
    import types

    from evaluate.figures import time_to_goal, training_curves, training_time
    from evaluate.figures.common import MissingInputs
    from evaluate.results import figures as figures_module

    seen = []
    fake = types.ModuleType("evaluate.figures.fake_figure")
    fake.__spec__ = importlib.machinery.ModuleSpec("evaluate.figures.fake_figure", None)
    fake.main = lambda argv: seen.append(argv)
    needy = types.ModuleType("evaluate.figures.needy_figure")
    needy.main = lambda argv: seen.append(argv)
    needy.document_argv = lambda results_dir: (_ for _ in ()).throw(MissingInputs("needs results/nothing.json"))
    helper = types.ModuleType("evaluate.figures.helper")  # no main(): not a figure
    for module in (fake, needy, helper):
        monkeypatch.setitem(sys.modules, module.__name__, module)
    monkeypatch.setattr(figures_module, "figure_modules", lambda: ["fake_figure", "helper", "needy_figure"])
    figures = tree / "figs"
    assert res.draw_figures(figures, tree / "results") == [
        "evaluate.figures.fake_figure: drawn", "evaluate.figures.needy_figure: skipped (needs results/nothing.json)"]
    assert seen == [["--out", str(figures)]]
    # time_to_goal reads the comparison files that carry per-episode outcomes instead of running its own.
    compare_file = tree / "results" / "compare" / "N3_K3_holonomic.json"
    assert time_to_goal.document_argv(tree / "results") == ["--inputs", str(compare_file), "--no-progress"]
    assert res.figure_argv(time_to_goal, figures, tree / "results")[-2:] == ["--out", str(figures)]
    compare_file.unlink()
    with pytest.raises(MissingInputs, match="--run"):
        time_to_goal.document_argv(tree / "results")
    # the training figures read the committed run records, the curves cut at the shared budget
    with pytest.raises(MissingInputs, match="training"):
        training_curves.document_argv(tree / "results")
    record_dir = tree / "results" / "training" / "marl-rvo_N3_K3_holonomic_s0"
    record_dir.mkdir(parents=True)
    (record_dir / "evaluations.csv").write_text("step\n")
    assert training_curves.document_argv(tree / "results") == [
        "--runs", str(tree / "results" / "training" / "*"), "--max-steps", str(training_curves.CURVE_STEPS)]
    curve_seed = tree / "results" / "training" / "marl-rvo_N3_K3_holonomic_s1"  # a short training-curve seed
    curve_seed.mkdir()
    (curve_seed / "evaluations.csv").write_text("step\n")
    (curve_seed / "command.txt").write_text("python -m toolkit.train marl-rvo --out runs/curves/marl-rvo_N3_K3_holonomic_s1")
    assert training_time.document_argv(tree / "results") == [
        "--runs", str(record_dir), "--target", "0.9"]
    # with the other seeds of its recipe in results/experiments (not another recipe's)
    command = "python -m toolkit.train marl-rvo --robots 3 --obstacles 3 --seed {} --set algo.critic=set"
    for folder, seed, line in ((record_dir, 0, command.format(0)), (tree / "results" / "experiments" / "seed2", 2,
                               command.format(2) + " --time-limit 30"),
                               (tree / "results" / "experiments" / "other", 3, command.format(3) + " --num-envs 8")):
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "config.yaml").write_text(f"method: marl-rvo\nworld: {{robots: 3, obstacles: 3}}\nalgo: {{seed: {seed}}}\n")
        (folder / "command.txt").write_text(line + "\n")
    assert training_time.document_argv(tree / "results") == [
        "--runs", str(record_dir), str(tree / "results" / "experiments" / "seed2"), "--target", "0.9"]


def test_every_figure_module_is_found() -> None:
    from evaluate.results import figures as figures_module

    names = figures_module.figure_modules()
    assert {"time_to_goal", "training_curves", "training_time", "trajectories", "velocity_obstacle"} <= set(names)
    commands = figures_module.figure_commands(Path("docs/figures"), Path(__file__).resolve().parents[1] / "results")
    assert any(c.startswith("python -m evaluate.figures.training_curves --runs ") for c in commands)
    assert not any("evaluate.figures.runs" in c or "evaluate.figures.common" in c for c in commands)


def test_times_are_compared_on_the_episodes_both_methods_solved(tree: Path) -> None:
    """A MARL+RVO that solves only the 50 easy episodes is not credited for it; without per-episode outcomes
    (older files) each method's own mean decides."""
    rvo = record(1.0, ttg=None)
    rvo["per_episode"]["time_to_goal_s"] = [1.5] * 50 + [2.8] * 450
    rvo["time_to_goal"] = dict.fromkeys(res.TIME_KEYS, (50 * 1.5 + 450 * 2.8) / 500)  # 2.67 s
    methods = {"marl-rvo": record(0.1, ttg=2.0), "rvo": rvo}
    path = write(tree / "results" / "compare" / "N3_K3_holonomic.json", report(3, 3, methods, SKIP))
    (tree / "results" / "compare" / "N4_K3_holonomic.json").unlink()
    claim = {c.key: c for c in res.claims(res.load_results(tree / "results", tree / "checkpoints"))}
    assert claim["marl_rvo_vs_planners"].verdict == "does not hold"  # 2.00 s > 1.1 x 1.50 s on the same episodes
    assert "on the 50 episodes both solved: 2.00 s vs 1.50 s" in claim["marl_rvo_vs_planners"].evidence[0]
    for record_ in methods.values():
        del record_["per_episode"]
    write(path, report(3, 3, methods, SKIP))
    claim = {c.key: c for c in res.claims(res.load_results(tree / "results", tree / "checkpoints"))}
    assert claim["marl_rvo_vs_planners"].verdict == "holds"  # 2.00 s <= 1.1 x 2.67 s
    assert claim["marl_rvo_vs_planners"].evidence[0].startswith(
        "N3_K3_holonomic: MARL+RVO 2.00 s (50/500 successful) vs RVO 2.67 s (500/500 successful) (comparable")


def test_maddpg_bench_file_is_listed_and_a_malformed_one_named(tmp_path: Path) -> None:
    results_dir = tmp_path / "results"
    results_dir.mkdir()
    (results_dir / "bench.json").write_text(json.dumps({"single_env": {"N3_K3": {"min": 10.0}}}))
    (results_dir / res.MADDPG_BENCH).write_text(json.dumps({"maddpg_updates_per_s": {"N3": {"paper": 33.9}}}))
    loaded = res.load_results(results_dir, tmp_path / "checkpoints")
    text = "\n".join(res.section_bench(loaded))
    assert "`maddpg_updates_per_s.N3.paper` | 33.9" in text
    (results_dir / res.MADDPG_BENCH).write_text("[1, 2]")
    with pytest.raises(res.ResultsError, match=res.MADDPG_BENCH):
        res.section_bench(loaded)


def test_every_result_file_names_the_cpu_that_produced_it(tree: Path) -> None:
    path = tree / "results" / "compare" / "N3_K3_holonomic.json"
    data = json.loads(path.read_text())
    data["machine"] = {"cpu": "AMD EPYC 7B13", "cores": "2"}
    write(path, data)
    write(tree / "results" / "bench.json", {"single_env": {"N3_K3": {"min": 1.0}},
                                            "machine": {"cpu": "Intel(R) Xeon(R) Platinum 8481C", "cores": "2"}})
    commands = render(tree).split("## Commands")[1].split("\n## ")[0]
    assert "| file | CPU | command |" in commands
    assert f"| `{path.as_posix()}` | AMD EPYC 7B13 |" in commands
    assert "Intel(R) Xeon(R) Platinum 8481C" in commands
    baseline = (tree / "results" / "baselines" / "rvo_gap_N5_K3.json").as_posix()
    assert f"| `{baseline}` | {res.loading.UNKNOWN_CPU} |" in commands
    assert "`machine.cpu`" not in commands and "machine" not in render(tree).split("All measurements")[1]


def _training_record(results_dir: Path, robots: int, seed: int, minutes_to_90: float, command: str | None = None,
                     folder: Path | None = None) -> None:
    """A MARL+RVO run record (config.yaml, evaluations.csv, ``command`` as its command.txt) that first validates
    at 90% after ``minutes_to_90``; in ``results/training`` unless ``folder`` is given."""
    folder = folder or results_dir / "training" / f"marl-rvo_N{robots}_K3_holonomic_s{seed}"
    folder.mkdir(parents=True)
    if command is not None:
        (folder / "command.txt").write_text(command + "\n")
    (folder / "config.yaml").write_text(f"method: marl-rvo\nworld: {{robots: {robots}, obstacles: 3}}\n"
                                        f"algo: {{seed: {seed}}}\n")
    rows = ["step,wall_time_s,split,checkpoint,episodes,success_rate,mean_time_to_goal,mean_return"]
    for step, minutes, split, success in ((1000, minutes_to_90 / 2, "val", 0.5), (2000, minutes_to_90, "val", 0.9),
                                          (3000, 60.0, "val", 0.97), (3000, 60.0, "test", 0.2)):  # test rows never count
        rows.append(f"{step},{minutes * 60},{split},current,200,{success},3.0,-20.0")
    (folder / "evaluations.csv").write_text("\n".join(rows) + "\n")


def test_training_time_growth_is_judged_on_the_time_to_90_percent_not_the_budget(tree: Path) -> None:
    """Every shipped run used the whole 60-min budget; only the minutes to a 90% validation rate can show growth."""
    for robots, seed, minutes in ((3, 0, 10.0), (4, 1, 16.0), (5, 2, 30.0)):
        folder = tree / "checkpoints" / "marl-rvo" / f"N{robots}_K3_holonomic"
        write(folder / "meta.json", {"method": "marl-rvo", "seed": seed, "steps": 3000, "wall_time_s": 3600.0})
        write(folder / "results.json", {"steps": 3000, "wall_time_s": 3600.0,
                                        "test_best": {"success_rate": 0.97, "episodes": 500}})
        _training_record(tree / "results", robots, seed, minutes)

    def growth() -> res.Claim:
        return {c.key: c for c in res.claims(res.load_results(tree / "results", tree / "checkpoints"))}[
            "training_time_growth"]

    claim = growth()
    assert claim.verdict == "holds", claim.evidence  # 16 / 10 = 1.6 and 30 / 16 = 1.88, both >= 1.5
    assert "N=3 10.0, N=4 16.0, N=5 30.0; ratios 1.60, 1.88" in claim.evidence[0]
    # a run that reaches 90% sooner at N = 5 refutes it; the wall-time budget (3600 s each) never enters
    record = tree / "results" / "training" / "marl-rvo_N5_K3_holonomic_s2"
    (record / "evaluations.csv").write_text((record / "evaluations.csv").read_text().replace("1800.0", "1200.0"))
    claim = growth()
    assert claim.verdict == "does not hold" and "ratios 1.60, 1.25" in claim.evidence[0]
    # other seeds of the shipped recipe in results/experiments enter the mean; another recipe, and a second
    # record of a seed already counted (the same run for a shorter budget), do not
    recipe = "python -m toolkit.train marl-rvo --robots 4 --obstacles 3 --seed {} --time-limit {} --set algo.critic=set"
    (tree / "results" / "training" / "marl-rvo_N4_K3_holonomic_s1" / "command.txt").write_text(recipe.format(1, 60))
    experiments = tree / "results" / "experiments"
    _training_record(tree / "results", 4, 0, 24.0, recipe.format(0, 56) + " --out runs/x --no-progress",
                     experiments / "n4_seed0")
    _training_record(tree / "results", 4, 1, 40.0, recipe.format(1, 30), experiments / "n4_seed1_shorter")
    _training_record(tree / "results", 4, 2, 40.0, recipe.format(2, 60) + " --set algo.n_step=3",
                     experiments / "n4_seed2_other_recipe")
    claim = growth()
    assert "N=3 10.0, N=4 20.0, N=5 20.0; ratios 2.00, 1.00" in claim.evidence[0], claim.evidence
    assert "N4_K3_holonomic: mean over the 2 of 2 seed(s) of the shipped recipe that reached it: seed 1 16.0 min, " \
           "seed 0 24.0 min" in claim.evidence
    # without N = 5's record the claim has two robot counts: not measured, and the missing record is named
    for path in record.iterdir():
        path.unlink()
    record.rmdir()
    claim = growth()
    assert claim.verdict == "not measured"
    assert "N5_K3_holonomic: left out (no training record marl-rvo_N5_K3_holonomic_s2" in claim.evidence[0]
