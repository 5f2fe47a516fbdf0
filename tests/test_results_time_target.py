"""RESULTS.md's time-to-goal target against the fixed-labeling floor: paired ratios, misses, the floor's room."""

from __future__ import annotations

from pathlib import Path

import pytest

from evaluate import results as res
from evaluate.results.time_target import paired_ratio, target_rows
from tests.test_results import record, report, skipped_rest, write
from toolkit.methods import ConfigKey


def with_times(rec: dict, times: list[float | None]) -> dict:
    """``rec`` with per-episode times (None: not solved) and the matching success rate and mean."""
    solved = [t for t in times if t is not None]
    mean = sum(solved) / len(solved)
    return {**rec, "success_rate": len(solved) / len(times),
            "time_to_goal": {"mean": mean, "median": mean, "p25": mean, "p75": mean},
            "per_episode": {"success": [t is not None for t in times], "time_to_goal_s": times,
                            "collisions": [0] * len(times)}}


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    compare = tmp_path / "results" / "compare"
    # RVO: 2 s on the first half of the episodes, 4 s on the second (own mean 3 s); MARL+RVO solves only the
    # first half, at 2.4 s: its own mean is 0.8x RVO's, its paired ratio 1.2x.
    rvo = with_times(record(1.0), [2.0] * 250 + [4.0] * 250)
    marl_rvo = with_times(record(0.5), [2.4] * 250 + [None] * 250)
    main = {"marl-rvo": marl_rvo, "rvo": rvo, "gap": record(1.0, ttg=3.0)}
    write(compare / "N3_K3_holonomic.json", report(3, 3, main, skipped_rest(set(main))))
    # the floor: 1.05x RVO's times on the first 400 episodes, unsolved after
    floor = with_times(record(0.8), [2.1] * 250 + [4.2] * 150 + [None] * 100)
    write(compare / "reference_N3_K3_holonomic.json", report(3, 3, {"oracle-labeled": floor}))
    (tmp_path / "checkpoints").mkdir()
    return tmp_path


def test_ratios_pair_the_episodes_every_method_solved(tree: Path) -> None:
    entry = res.load_results(tree / "results", tree / "checkpoints").configs[ConfigKey(3, 3, "holonomic")]
    ours = paired_ratio([entry.methods["marl-rvo"], entry.methods["rvo"]])
    assert ours == (pytest.approx(1.2), 250)  # own means would give 0.8x
    floor = paired_ratio([entry.methods["oracle-labeled"], entry.methods["rvo"]])
    assert floor == (pytest.approx(1.05), 400)
    over = paired_ratio([entry.methods["marl-rvo"], entry.methods["oracle-labeled"], entry.methods["rvo"]])
    assert over == (pytest.approx(2.4 / 2.1), 250)


def test_ratio_needs_the_same_episodes(tree: Path) -> None:
    entry = res.load_results(tree / "results", tree / "checkpoints").configs[ConfigKey(3, 3, "holonomic")]
    shifted = res.Measurement("rvo", entry.methods["rvo"].record, entry.methods["rvo"].path, 500, 20000)
    assert paired_ratio([entry.methods["marl-rvo"], shifted]) is None


def test_rows_say_the_miss_and_the_room_the_floor_leaves(tree: Path) -> None:
    rows = {row[0]: row for row in target_rows(res.load_results(tree / "results", tree / "checkpoints"))}
    row = rows["3 robots, 3 obstacles, holonomic"]
    assert row[1:] == ["1.200x (n=250)", "missed by 0.100x", "1.050x (n=400)", "0.050x", "1.143x (n=250)"]
    # a configuration without files has its row, empty, and its floor's command is listed
    assert rows["3 robots, 2 obstacles, unicycle"][1:] == ["–", "–", "not run", "–", "–"]
    text = res.render(res.load_results(tree / "results", tree / "checkpoints"), tree / "docs" / "figures",
                      tree / "docs" / "RESULTS.md", None, "2000-01-01")
    section = text.split("## The time-to-goal target against the fixed-labeling floor")[1].split("\n## ")[0]
    assert "--methods oracle-labeled --robots 3 --obstacles 2 --dynamics unicycle" in section
    assert "| 3 robots, 3 obstacles, holonomic | 1.200x (n=250) | missed by 0.100x | 1.050x (n=400) |" in section


def test_a_floor_above_the_target_leaves_no_room(tree: Path) -> None:
    compare = tree / "results" / "compare"
    write(compare / "reference_N3_K3_holonomic.json",
          report(3, 3, {"oracle-labeled": with_times(record(1.0), [2.4] * 250 + [4.8] * 250)}))
    row = target_rows(res.load_results(tree / "results", tree / "checkpoints"))[0]
    assert row[3:5] == ["1.200x (n=500)", "none (floor 0.100x above)"]
