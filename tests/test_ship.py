"""Shipping a run over a shipped checkpoint: the stream that chose the checkpoints decides, never the held-out test."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from toolkit import train
from toolkit.ship import ShipError, ship, stream_result

torch.set_num_threads(1)
TINY = ["--num-envs", "8", "--eval-every", "160", "--eval-episodes", "4", "--no-progress",
        "--set", "test_episodes=4", "--set", "select_episodes=6", "--set", "select_top=2",
        "--set", "world.episode_length=20", "--set", "checkpoint_every=160",
        "--set", "hidden=16", "--set", "batch_size=32", "--set", "learning_starts=64"]


def _edit(run: Path, stream_success: float | None, test_success: float, stream_time: float | None = None) -> None:
    """Rewrite ``run``'s recorded stream success (and time, s, if given) of its chosen checkpoint (None: drop the
    re-selection record) and its held-out success."""
    path = run / "results.json"
    results = json.loads(path.read_text())
    if stream_success is None:
        results.pop("selection")
    else:
        chosen = results["selection"]["chosen"]
        row = next(r for r in results["selection"]["candidates"] if r["checkpoint"] == chosen)
        row["selection_success"] = stream_success
        if stream_time is not None:
            row["selection_time_to_goal"] = stream_time
    results["test_best"]["success_rate"] = test_success
    path.write_text(json.dumps(results))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ship") / "run"
    assert train.main(["marl-rvo", "--timesteps", "640", "--out", str(out), *TINY, "--seed", "3"]) == 0
    return out


def _copy(run: Path, where: Path, stream_success: float | None, test_success: float,
          stream_time: float | None = None) -> Path:
    shutil.copytree(run, where)
    _edit(where, stream_success, test_success, stream_time)
    return where


@pytest.mark.slow
def test_the_stream_decides_between_two_runs_not_the_held_out_test(tiny_run: Path, tmp_path: Path) -> None:
    assert stream_result(json.loads((tiny_run / "results.json").read_text()))["episodes"] == 6
    dest = tmp_path / "shipped"
    shipped_run = _copy(tiny_run, tmp_path / "a", stream_success=0.80, test_success=0.70)
    ship(shipped_run, dest, say=lambda _: None)
    # better on the held-out test, worse on the stream: refused, and the message names the stream
    worse = _copy(tiny_run, tmp_path / "b", stream_success=0.79, test_success=0.95)
    with pytest.raises(ShipError, match="re-selection stream"):
        ship(worse, dest, say=lambda _: None)
    assert json.loads((dest / "results.json").read_text())["test_best"]["success_rate"] == 0.70
    # worse on the held-out test, better on the stream: it replaces the shipped one
    said: list[str] = []
    better = _copy(tiny_run, tmp_path / "c", stream_success=0.81, test_success=0.60)
    ship(better, dest, say=said.append)
    assert json.loads((dest / "results.json").read_text())["test_best"]["success_rate"] == 0.60
    assert len(said) == 1 and "replaced" in said[0]


@pytest.mark.slow
def test_a_success_floor_ranks_runs_above_it_by_time(tiny_run: Path, tmp_path: Path) -> None:
    dest = tmp_path / "shipped"
    ship(_copy(tiny_run, tmp_path / "a", stream_success=0.998, test_success=0.9, stream_time=3.01), dest,
         say=lambda _: None)
    faster = _copy(tiny_run, tmp_path / "b", stream_success=0.997, test_success=0.9, stream_time=2.94)
    with pytest.raises(ShipError, match="re-selection stream"):  # success first by default
        ship(faster, dest, say=lambda _: None)
    below = _copy(tiny_run, tmp_path / "c", stream_success=0.985, test_success=1.0, stream_time=2.50)
    with pytest.raises(ShipError, match=r"at least 99\.0% success, then faster"):  # under the floor: refused
        ship(below, dest, say=lambda _: None, min_success=0.99)
    ship(faster, dest, say=lambda _: None, min_success=0.99)  # above the floor and faster: ships
    assert json.loads((dest / "results.json").read_text())["selection"] == json.loads(
        (faster / "results.json").read_text())["selection"]
    slower = _copy(tiny_run, tmp_path / "d", stream_success=1.0, test_success=1.0, stream_time=2.95)
    with pytest.raises(ShipError, match="2.95 s"):  # more success, but slower, above the floor: refused
        ship(slower, dest, say=lambda _: None, min_success=0.99)
    for bad in (1.5, -0.1, float("nan")):
        with pytest.raises(ShipError, match="min_success"):
            ship(slower, dest, say=lambda _: None, min_success=bad)


@pytest.mark.slow
def test_records_without_a_re_selection_fall_back_to_the_held_out_test(tiny_run: Path, tmp_path: Path) -> None:
    dest = tmp_path / "shipped"
    ship(_copy(tiny_run, tmp_path / "a", stream_success=None, test_success=0.70), dest, say=lambda _: None)
    with pytest.raises(ShipError, match="test success 50.0%"):
        ship(_copy(tiny_run, tmp_path / "b", stream_success=0.99, test_success=0.50), dest, say=lambda _: None)
    ship(_copy(tiny_run, tmp_path / "c", stream_success=0.10, test_success=0.75), dest, say=lambda _: None)
    assert json.loads((dest / "results.json").read_text())["test_best"]["success_rate"] == 0.75


@pytest.mark.slow
def test_an_averaged_checkpoint_is_shipped_with_its_sources_named(tiny_run: Path, tmp_path: Path) -> None:
    from toolkit.checkpoint import average_checkpoints, read_meta
    from toolkit.selection import CANDIDATE_DIR

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    sources = [run / "latest", *sorted((run / CANDIDATE_DIR).iterdir())]
    steps = [read_meta(folder)["steps"] for folder in sources]
    shutil.rmtree(run / "best")
    average_checkpoints(sources, run / "best")
    results = json.loads((run / "results.json").read_text())
    results["selection"].update(average=0.5, chosen="average")
    results["selection"]["candidates"].append({"checkpoint": "average", "steps": max(steps), "validation_success": None,
                                               "selection_success": 0.9, "selection_time_to_goal": 5.0,
                                               "averaged_steps": steps})
    (run / "results.json").write_text(json.dumps(results))
    record = (ship(run, tmp_path / "shipped", say=lambda _: None) / "TRAINING.md").read_text()
    assert f"`average`, the weight average of the checkpoints at {', '.join(f'{s:,}' for s in steps)} transitions" in record
    assert "and their average from 50% of the run on" in record and "success 90.0% there" in record
    assert "Not validated itself (a weight average" in record


@pytest.mark.slow
def test_a_record_says_when_no_average_was_formed(tiny_run: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    results = json.loads((run / "results.json").read_text())
    results["selection"]["average"] = 0.85  # averaging was on, but no candidate is an average
    assert not any(c.get("averaged_steps") for c in results["selection"]["candidates"])
    (run / "results.json").write_text(json.dumps(results))
    record = (ship(run, tmp_path / "shipped", say=lambda _: None) / "TRAINING.md").read_text()
    assert "their average" not in record
    assert "no average (`select_average`): fewer than two checkpoints from 85% of the run on" in record
