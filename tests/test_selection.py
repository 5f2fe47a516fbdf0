"""The final checkpoint re-selection (toolkit/selection.py): the candidate pool, and a run that uses it."""

from __future__ import annotations

import csv
import hashlib
import json
import math
from pathlib import Path

import pytest
import torch

from toolkit import train
from toolkit.checkpoint import (AVERAGED_KEY, CheckpointError, average_checkpoints, load_checkpoint, read_meta,
                                save_checkpoint)
from toolkit.selection import (AVERAGE_NAME, CANDIDATE_DIR, CandidatePool, candidate_name, checkpoint_score, choose,
                               late_checkpoints)

torch.set_num_threads(1)
TINY = ["--num-envs", "8", "--eval-every", "160", "--eval-episodes", "4", "--no-progress",
        "--set", "test_episodes=4", "--set", "select_episodes=4", "--set", "world.episode_length=20",
        "--set", "checkpoint_every=160",
        "--set", "hidden=16", "--set", "batch_size=32", "--set", "learning_starts=64"]


def test_the_pool_keeps_the_best_scores_and_drops_the_rest() -> None:
    pool = CandidatePool(2)
    assert pool.offer("a", (0.5, -3.0, 0.0)) == (True, [])
    assert pool.offer("b", (0.7, -3.0, 0.0)) == (True, [])
    assert pool.offer("c", (0.5, -3.0, 0.0)) == (False, [])  # ties the worst member: the earlier one stays
    assert pool.offer("d", (0.5, -2.0, 0.0)) == (True, ["a"])  # same success, shorter time to goal
    assert pool.offer("e", (0.9, -5.0, -9.0)) == (True, ["d"])
    assert set(pool.members) == {"b", "e"}
    assert CandidatePool(0).offer("a", (1.0, 0.0, 0.0)) == (False, [])


def test_scores_rank_success_then_time_then_return_and_choose_the_maximum() -> None:
    failing = checkpoint_score({"success_rate": 0.0, "mean_time_to_goal": math.nan, "mean_return": -10.0})
    slow = checkpoint_score({"success_rate": 0.8, "mean_time_to_goal": 6.0, "mean_return": -50.0})
    fast = checkpoint_score({"success_rate": 0.8, "mean_time_to_goal": 5.0, "mean_return": -90.0})
    assert failing < slow < fast
    stored = checkpoint_score({"success_rate": 0.0, "mean_time_to_goal": None, "mean_return": -10.0})
    assert stored == failing  # a checkpoint's meta.json keeps NaN as null
    assert choose({"a": slow, "b": fast, "c": failing}) == "b"
    assert choose({"a": fast, "b": fast}) == "a"
    assert candidate_name(160) < candidate_name(1_000_000)  # names sort by step
    with pytest.raises(ValueError, match="no candidate"):
        choose({})


def test_the_late_checkpoints_are_those_from_the_share_of_the_run_on_one_per_step() -> None:
    steps = {"best": 900, "latest": 1000, "step_a": 850, "step_b": 849, "step_c": 900, "step_d": 100}
    assert late_checkpoints(steps, 0.85) == ["step_a", "best", "latest"]  # 849 < 850; 900 named first as best
    assert late_checkpoints(steps, 0.0) == ["step_d", "step_b", "step_a", "best", "latest"]
    assert late_checkpoints({}, 0.5) == []
    for share in (1.0, -0.1):
        with pytest.raises(ValueError, match="share"):
            late_checkpoints(steps, share)


def _checkpoint(folder: Path, weight: torch.Tensor, steps: int, method: str = "marl-rvo") -> Path:
    model = {"actor.weight": weight, "counter": torch.tensor([3, 4])}
    return save_checkpoint(folder, model, {"method": method, "world": {"robots": 3}, "steps": steps,
                                           "evaluation": {"success_rate": 0.5}, "best_score": [0.5, -1.0, 0.0]})


def test_an_averaged_checkpoint_holds_the_mean_weights_and_names_its_sources(tmp_path: Path) -> None:
    a = _checkpoint(tmp_path / "a", torch.tensor([[1.0, 2.0], [3.0, 4.0]]), 100)
    b = _checkpoint(tmp_path / "b", torch.tensor([[3.0, 2.0], [0.0, -4.0]]), 300)
    c = _checkpoint(tmp_path / "c", torch.tensor([[2.0, 5.0], [0.0, 3.0]]), 200)
    average_checkpoints([a, b, c], tmp_path / "avg")
    loaded = load_checkpoint(tmp_path / "avg", method="marl-rvo")  # the hashes of the new files hold
    assert torch.equal(loaded.model["actor.weight"], torch.tensor([[2.0, 3.0], [1.0, 1.0]]))
    assert torch.equal(loaded.model["counter"], torch.tensor([3, 4]))  # equal integers are kept as they are
    assert loaded.meta["steps"] == 300  # the latest source's transitions
    assert [s["steps"] for s in loaded.meta[AVERAGED_KEY]] == [100, 300, 200]
    assert "evaluation" not in loaded.meta and "best_score" not in loaded.meta  # not validated itself
    with pytest.raises(ValueError, match="at least two"):
        average_checkpoints([a], tmp_path / "one")
    other = _checkpoint(tmp_path / "other", torch.zeros(2, 2), 400, method="marl")
    with pytest.raises(CheckpointError, match="different method"):
        average_checkpoints([a, other], tmp_path / "mixed")
    wide = _checkpoint(tmp_path / "wide", torch.zeros(2, 3), 400)
    with pytest.raises(CheckpointError, match="actor.weight"):
        average_checkpoints([a, wide], tmp_path / "wide_avg")
    counted = save_checkpoint(tmp_path / "counted", {"actor.weight": torch.zeros(2, 2), "counter": torch.tensor([3, 5])},
                              {"method": "marl-rvo", "world": {"robots": 3}, "steps": 500})
    with pytest.raises(CheckpointError, match="non-floating tensor counter"):
        average_checkpoints([a, counted], tmp_path / "counted_avg")


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "evaluations.csv") as handle:
        return list(csv.DictReader(handle))


def _score(row: dict[str, str]) -> tuple[float, float, float]:
    return checkpoint_score({k: float(row[k]) if row[k] else math.nan
                             for k in ("success_rate", "mean_time_to_goal", "mean_return")})


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.slow
def test_a_run_keeps_its_top_validated_candidates_and_ships_the_winner_of_the_fresh_stream(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert train.main(["marl-rvo", "--timesteps", "960", "--out", str(out), *TINY, "--set", "select_top=2",
                       "--set", "select_episodes=6", "--seed", "2"]) == 0
    rows = _rows(out)
    validations = [r for r in rows if r["split"] == "val"]
    assert len(validations) == 6
    top = sorted(validations, key=lambda r: (_score(r), -int(r["step"])), reverse=True)[:2]
    kept = sorted(p.name for p in (out / CANDIDATE_DIR).iterdir())
    assert kept == sorted(candidate_name(int(r["step"])) for r in top)
    selections = [r for r in rows if r["split"] == "select"]
    assert all(int(r["episodes"]) == 6 for r in selections)
    # best/ (always a candidate), the other candidate and latest/; each checkpoint once
    expected = {int(r["step"]) for r in top} | {read_meta(out / "latest")["steps"]}
    assert sorted(int(r["step"]) for r in selections) == sorted(expected)
    results = json.loads((out / "results.json").read_text())
    chosen = results["selection"]["chosen"]
    winner = max(selections, key=_score)
    assert winner["checkpoint"] == chosen
    # best/ holds the winner's networks (a validation-best winner is also the candidate of its step)
    source = out / "latest" if chosen == "latest" else out / CANDIDATE_DIR / candidate_name(int(winner["step"]))
    assert _digest(out / "best" / "model.pt") == _digest(source / "model.pt")
    assert read_meta(out / "best")["steps"] == int(winner["step"]) == results["best_steps"]
    # tested after the choice, logged at the chosen checkpoint's step
    assert rows[-1]["split"] == "test" and rows[-1]["checkpoint"] == "best" and int(rows[-1]["step"]) == int(winner["step"])


@pytest.mark.slow
def test_finish_only_reselects_a_finished_run_without_training_it_further(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert train.main(["marl-rvo", "--timesteps", "480", "--out", str(out), *TINY, "--set", "select_top=0"]) == 0
    steps = read_meta(out / "latest")["steps"]
    assert "selection" not in json.loads((out / "results.json").read_text())
    assert train.main(["marl-rvo", "--out", str(out), "--resume", "--finish-only", "--set", "select_top=3",
                       "--set", "select_episodes=5", "--no-progress"]) == 0
    assert read_meta(out / "latest")["steps"] == steps  # no further training
    results = json.loads((out / "results.json").read_text())
    selections = [r for r in _rows(out) if r["split"] == "select"]
    assert {r["checkpoint"] for r in selections} <= {"best", "latest"} and selections
    assert results["selection"]["chosen"] == max(selections, key=_score)["checkpoint"]
    assert not (out / CANDIDATE_DIR).exists()  # that run kept none: best/ against latest/
    with pytest.raises(SystemExit):
        train.main(["marl-rvo", "--out", str(out), "--finish-only", "--no-progress"])
    assert "needs --resume" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="select_top"):
        train.main(["marl-rvo", "--out", str(out), "--resume", "--finish-only", "--set", "select_top=-1"])
    with pytest.raises(SystemExit, match="overlap the held-out test"):
        train.main(["marl-rvo", "--out", str(out), "--resume", "--finish-only", "--set", "select_top=2",
                    "--set", "select_seed=9999"])  # 9999..10003 (5 episodes) meets the test's 10000..10003


@pytest.mark.slow
def test_the_average_of_the_late_checkpoints_competes_on_the_stream_and_is_rebuilt_on_a_new_finish(
        tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert train.main(["marl-rvo", "--timesteps", "960", "--out", str(out), *TINY, "--set", "select_top=6",
                       "--set", "select_average=0.5", "--seed", "3"]) == 0
    selection = json.loads((out / "results.json").read_text())["selection"]
    late = [160 * k for k in range(3, 7)]  # validated (and kept) at 480, 640, 800 and 960 (latest/) transitions
    rows = {row["checkpoint"]: row for row in selection["candidates"]}
    assert rows[AVERAGE_NAME]["averaged_steps"] == late and selection["average"] == 0.5
    sources = [load_checkpoint(out / "latest" if steps == 960 else out / CANDIDATE_DIR / candidate_name(steps)).model
               for steps in late]
    average = load_checkpoint(out / AVERAGE_NAME).model
    for name, tensor in average.items():
        assert torch.allclose(tensor, sum(source[name].double() for source in sources).float() / 4, atol=1e-6), name
    scored = [r for r in _rows(out) if r["split"] == "select"]
    assert [r["checkpoint"] for r in scored].count(AVERAGE_NAME) == 1
    assert selection["chosen"] == max(scored, key=_score)["checkpoint"]
    # best/ holds the winner's networks, the average's or a plain checkpoint's
    chosen_row = rows[selection["chosen"]]
    winner = (out / AVERAGE_NAME if selection["chosen"] == AVERAGE_NAME else out / "latest"
              if chosen_row["steps"] == 960 else out / CANDIDATE_DIR / candidate_name(chosen_row["steps"]))
    assert _digest(out / "best" / "model.pt") == _digest(winner / "model.pt")
    # a second finish averages the same plain checkpoints again, never an average already in best/ (which,
    # if it won, is scored once, as best/); the same scores choose the same networks
    chosen_model = _digest(out / "best" / "model.pt")
    assert train.main(["marl-rvo", "--out", str(out), "--resume", "--finish-only", "--no-progress"]) == 0
    again = json.loads((out / "results.json").read_text())["selection"]
    averaged = [r["averaged_steps"] for r in again["candidates"] if "averaged_steps" in r]
    assert averaged == [late]
    assert again["chosen"] in (selection["chosen"], "best")
    assert _digest(out / "best" / "model.pt") == chosen_model
