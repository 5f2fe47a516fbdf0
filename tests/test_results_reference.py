"""RESULTS.md: intervals, brakes, inconclusive verdicts, reference rows and the safety layer's measured effects."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from evaluate import results as res
from evaluate.results.reference import SAFETY_METHODS, VO_ONLY_LABEL, extra_runs
from tests.test_results import record, report, skipped_rest, write


def braking(rec: dict, brakes: float, share: float, safety: str) -> dict:
    return {**rec, "brakes_per_episode": brakes, "braked_share": share, "safety": safety}


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    compare = tmp_path / "results" / "compare"
    main = {"marl": record(0.02, ttg=2.0, collisions=900, collision_episodes=400),
            "marl-rvo": braking(record(0.9, ttg=3.5), 4.2, 0.011, "min"),
            "rvo": braking(record(1.0, ttg=2.7), 0.0, 0.0, "none"), "gap": record(1.0, ttg=3.0)}
    write(compare / "N3_K3_holonomic.json", report(3, 3, main, skipped_rest(set(main))))
    reference = {"oracle": braking(record(0.98, ttg=2.3), 3.0, 0.02, "min"), "rvo": record(1.0, ttg=2.7),
                 "rvo-keep": record(0.15, ttg=1.7)}
    write(compare / "reference_N3_K3_holonomic.json", report(3, 3, reference))
    vo = report(3, 3, {"rvo": braking(record(1.0, ttg=2.7), 0.0, 0.0, "vo"),
                       "marl-rvo": braking(record(0.8, ttg=3.4, collisions=7, collision_episodes=5), 0.0, 0.0, "vo")})
    vo["config"]["safety"] = "vo"
    write(compare / "safety_vo_N3_K3_holonomic.json", vo)
    (tmp_path / "checkpoints").mkdir()
    return tmp_path


def render(tree: Path) -> str:
    loaded = res.load_results(tree / "results", tree / "checkpoints")
    return res.render(loaded, tree / "docs" / "figures", tree / "docs" / "RESULTS.md", None, "2000-01-01")


def test_safety_variants_stay_out_of_the_main_rows(tree: Path) -> None:
    loaded = res.load_results(tree / "results", tree / "checkpoints")
    entry = next(iter(loaded.configs.values()))
    assert entry.methods["marl-rvo"].record["collisions"] == 0  # the main file's MARL+RVO, not the vo run's
    assert entry.variants[("marl-rvo", "vo")].record["collisions"] == 7
    assert entry.methods["oracle"].path.name == "reference_N3_K3_holonomic.json"  # reference rows fill in
    assert entry.methods["rvo"].path.name == "N3_K3_holonomic.json"  # the main file takes precedence
    assert entry.compare_file.name == "N3_K3_holonomic.json"


def test_table_one_has_the_vo_only_rows_from_the_result_files(tree: Path) -> None:
    text = render(tree)
    assert f"| {VO_ONLY_LABEL} | 3 | 0 | 7 | 5 | 500 |" in text
    assert f"| {VO_ONLY_LABEL} | 4 | 0 | not run | not run | not run |" in text


def test_main_tables_carry_intervals_and_brakes(tree: Path) -> None:
    text = render(tree)
    assert "| MARL+RVO | 500 | 90.0% [87.1, 92.3] | 0 | 0 | 3.50 [3.50, 3.50] (n=450) |" in text
    assert "| 4.20 | 1.100% |" in text  # brakes per episode and braked share of MARL+RVO


def test_time_claims_resting_on_few_successes_are_inconclusive(tree: Path) -> None:
    claims = {c.key: c for c in res.claims(res.load_results(tree / "results", tree / "checkpoints"))}
    # MARL solved 10 episodes: every time comparison of MARL rests on fewer than 30.
    assert claims["marl_fastest"].verdict == "inconclusive"
    assert claims["marl_fastest"].evidence[0].endswith("→ inconclusive")
    assert "fewer than 30 successful episodes" in claims["marl_fastest"].evidence[0]
    assert claims["marl_rvo_vs_planners"].verdict == "does not hold"  # 450 episodes: conclusive
    text = render(tree)
    assert "| **inconclusive** |" in text and "is inconclusive:" in text


def test_reference_rows_and_their_differences(tree: Path) -> None:
    text = render(tree)
    section = text.split("## Reference rows")[1].split("\n## ")[0]
    assert "| Oracle (optimal assignment, shortest paths) | 98.0% [96.4, 98.9] | 2.30 [2.30, 2.30] (n=490) | 0 | " \
           "3.00 | 2.000% | `reference_N3_K3_holonomic.json` |" in section
    assert "RVO, paper's duplicate-goal rule 15.0% vs RVO 100.0% success (-85.0 points); on the 75 episodes both " \
           "solved 1.70 s vs 2.70 s (-37.0%)" in section
    assert "on the 450 episodes both solved 2.30 s vs 3.50 s" in section  # oracle vs MARL+RVO
    # The N4/N5 reference files are missing: their commands are listed.
    assert "`python -m evaluate.compare --methods oracle,oracle-labeled,rvo,gap --robots 4 --obstacles 3" in section


def test_safety_section_measures_the_brake(tree: Path) -> None:
    text = render(tree)
    section = text.split("## The safety layer against the paper")[1].split("\n## ")[0]
    for deviation in ("time horizon", "collision margin", "walls", "braking fallback", "sigmoid's sharpness"):
        assert deviation in section
    assert "| MARL+RVO | 3 | 7 in 5 episodes | 80.0% | 0 in 0 episodes | 90.0% | 4.20 | 500 |" in section
    assert "| RVO | 3 | 0 in 0 episodes | 100.0% | not run | – | – | 500 |" in section  # no --safety min run yet
    commands = [r.command(tree / "results", 500, 2) for r in extra_runs() if r.safety == "min"]
    assert commands and all("--safety min" in c for c in commands)
    assert any(c in section for c in commands)


def test_extra_files_go_stale_when_a_checkpoint_is_shipped(tree: Path) -> None:
    from evaluate.results.reference import extra_stale_reason

    run = next(r for r in extra_runs() if r.safety == "vo" and r.key.robots == 3)
    path = run.path(tree / "results")
    data = json.loads(path.read_text())
    data["methods"]["marl-rvo-assigned"] = data["methods"].pop("marl-rvo")
    data["skipped"] = {"marl-rvo": "no checkpoint"}  # as measured before MARL+RVO was shipped
    write(path, data)
    loaded = res.load_results(tree / "results", tree / "checkpoints")
    assert extra_stale_reason(run, loaded, 500) is None
    write(tree / "checkpoints" / "marl-rvo" / "N3_K3_holonomic" / "meta.json", {"files": {"model.pt": "abc"}})
    loaded = res.load_results(tree / "results", tree / "checkpoints")
    assert extra_stale_reason(run, loaded, 500) == "skipped marl-rvo but a checkpoint is shipped now"
    data["provenance"] = {"checkpoints": {"marl-rvo": "old"}}
    write(path, data)
    loaded = res.load_results(tree / "results", tree / "checkpoints")
    assert extra_stale_reason(run, loaded, 500) == "checkpoint changed since the run: marl-rvo"


def deviation_file(tree: Path, run, marl_rvo: dict, rvo: dict) -> Path:
    """``run``'s file (an ``extra_runs`` deviation run) as ``evaluate.results --run`` writes it."""
    data = report(3, 3, {"marl-rvo": marl_rvo, "rvo": rvo}, {"marl-rvo-assigned": "no checkpoint"})
    data["config"].update(safety=run.safety, world_overrides=list(run.world))
    data["provenance"] = {"command": run.command(tree / "results", 500, 1), "checkpoints": {}}
    return write(run.path(tree / "results"), data)


def deviation_runs() -> dict[str, object]:
    return {r.prefix: r for r in extra_runs() if r.world}


def test_deviation_runs_change_one_setting_of_the_default_world() -> None:
    from envs.config import WorldConfig

    runs = deviation_runs()
    assert set(runs) == {"deviation_horizon_half", "deviation_horizon_double", "deviation_margin_zero",
                         "deviation_margin_double"}
    default = WorldConfig()
    half = default.velocity_obstacle.time_horizon / 2
    assert runs["deviation_horizon_half"].world == (f"velocity_obstacle.time_horizon={half!r}",)
    assert runs["deviation_margin_double"].world == (f"collision_margin={2 * default.collision_margin!r}",)
    assert runs["deviation_margin_zero"].world == ("collision_margin=0.0",)
    for run in runs.values():
        assert run.safety == "min" and set(run.methods) == set(SAFETY_METHODS) and run.key.name == "N3_K3_holonomic"
        command = run.command(Path("results"), 500, 1)
        assert f"--safety min --world {run.world[0]} " in command
        assert command.endswith(f"{run.prefix}_N3_K3_holonomic.json")


def test_safety_section_measures_the_horizon_and_the_margin(tree: Path) -> None:
    runs = deviation_runs()
    text = render(tree)
    section = text.split("## The safety layer against the paper")[1].split("\n## ")[0]
    assert section.count("Not measured yet") == 2  # horizon and margin, before their files exist
    assert all(runs[p].command(tree / "results", 500, 2) in section for p in runs)  # the commands that make them
    minimum = report(3, 3, {"rvo": braking(record(1.0, ttg=2.7), 0.0, 0.0, "min"),
                            "marl-rvo": braking(record(0.9, ttg=3.4), 7.75, 0.02, "min")})
    minimum["config"]["safety"] = "min"
    write(tree / "results" / "compare" / "safety_min_N3_K3_holonomic.json", minimum)
    deviation_file(tree, runs["deviation_horizon_half"], braking(record(0.8, ttg=3.6, collisions=3,
                                                                        collision_episodes=2), 13.4, 0.03, "min"),
                   braking(record(1.0, ttg=2.8), 0.0, 0.0, "min"))
    deviation_file(tree, runs["deviation_margin_zero"], braking(record(0.92, ttg=3.3), 7.5, 0.02, "min"),
                   braking(record(1.0, ttg=2.75), 0.0, 0.0, "min"))
    loaded = res.load_results(tree / "results", tree / "checkpoints")
    entry = loaded.configs[runs["deviation_horizon_half"].key]
    assert entry.methods["marl-rvo"].path.name == "N3_K3_holonomic.json"  # deviation runs stay out of the main rows
    assert entry.variants[("marl-rvo", "min")].path.name == "safety_min_N3_K3_holonomic.json"  # and of the variants
    assert entry.deviations[("marl-rvo", ("velocity_obstacle.time_horizon=0.25",))].record["collisions"] == 3
    section = render(tree).split("## The safety layer against the paper")[1].split("\n## ")[0]
    assert "Not measured (no evaluation option changes it)" not in section
    horizon = section.split("- Truncated velocity obstacles")[1].split("\n- ")[0]
    assert "  | τ = 0.25 s (halved) | MARL+RVO | 80.0% [76.3, 83.3] | 3 in 2 episodes | 3.60 [3.60, 3.60] (n=400) | " \
           "13.40 | `deviation_horizon_half_N3_K3_holonomic.json` |" in horizon
    assert "  | τ = 0.50 s (default) | MARL+RVO | 90.0% [87.1, 92.3] | 0 in 0 episodes | 3.40 [3.40, 3.40] (n=450) | " \
           "7.75 | `safety_min_N3_K3_holonomic.json` |" in horizon
    assert "  | τ = 1.00 s (doubled) | RVO | not run | not run |" in horizon
    assert "  | τ = 0.25 s (halved) | MARL+RVO, assignment-shaped reward (not the paper's) | not run |" in horizon
    margin = section.split("- The collision margin")[1].split("\n- ")[0]
    assert "  | δ = 0.000 m (zero) | RVO | 100.0% [99.2, 100.0] | 0 in 0 episodes | 2.75 [2.75, 2.75] (n=500) | 0.00 |" \
        in margin
    assert "  | δ = 0.010 m (default) | RVO |" in margin and "what counts as a collision" in margin
    assert "walls are velocity obstacles too (half-planes). Not measured: no setting" in section
    missing = section.split("Missing or stale safety files:")[1]
    assert runs["deviation_horizon_double"].command(tree / "results", 500, 2) in missing
    assert runs["deviation_horizon_half"].command(tree / "results", 500, 2) not in missing


def test_deviation_files_go_stale(tree: Path) -> None:
    from evaluate.results.reference import extra_stale_reason

    run = deviation_runs()["deviation_margin_double"]
    path = deviation_file(tree, run, braking(record(0.9, ttg=3.5), 9.9, 0.02, "min"), record(1.0, ttg=2.7))
    loaded = res.load_results(tree / "results", tree / "checkpoints")
    assert extra_stale_reason(run, loaded, 500) is None
    data = json.loads(path.read_text())
    write(path, {**data, "config": {**data["config"], "world_overrides": ["collision_margin=0.03"]}})
    loaded = res.load_results(tree / "results", tree / "checkpoints")  # the default margin changed since
    assert extra_stale_reason(run, loaded, 500) == "world settings collision_margin=0.03, not collision_margin=0.02"
    write(path, {**data, "provenance": {"checkpoints": {"marl-rvo": "old"}}})
    write(tree / "checkpoints" / "marl-rvo" / "N3_K3_holonomic" / "meta.json", {"files": {"model.pt": "new"}})
    loaded = res.load_results(tree / "results", tree / "checkpoints")
    assert extra_stale_reason(run, loaded, 500) == "checkpoint changed since the run: marl-rvo"
