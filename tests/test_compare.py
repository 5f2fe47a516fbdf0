"""evaluate.compare: stable JSON shape, worker-count invariance, clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evaluate.compare import main

KEYS = {"episodes", "success_rate", "collisions", "collision_episodes", "time_to_goal", "projections_per_episode",
        "step_ms", "planning_ms", "path_length", "planning_failures", "failure_reasons", "wall_time_s", "per_episode"}


def test_json_shape_and_worker_invariance(tmp_path) -> None:
    reports = []
    for workers in (1, 2):
        path = tmp_path / f"w{workers}.json"
        main(["--methods", "rvo,gap,capt", "--episodes", "6", "--workers", str(workers), "--json", str(path),
              "--csv", str(tmp_path / "c.csv"), "--markdown", str(tmp_path / "m.md"), "--no-progress"])
        reports.append(json.loads(path.read_text()))
    first, second = reports
    assert set(first) == {"config", "methods", "skipped"}
    assert set(first["methods"]) == {"rvo", "gap"} and "capt" in first["skipped"]
    for name, record in first["methods"].items():
        assert set(record) == KEYS
        assert set(record["time_to_goal"]) == {"mean", "median", "p25", "p75"}
        check_per_episode(record)
        timing = {"step_ms", "planning_ms", "wall_time_s"}
        assert {k: v for k, v in record.items() if k not in timing} == \
               {k: v for k, v in second["methods"][name].items() if k not in timing}
    assert (tmp_path / "m.md").read_text().startswith("| measure | rvo | gap |")


def check_per_episode(record: dict) -> None:
    """``per_episode`` lists every episode and agrees with the summary statistics."""
    episodes = record["per_episode"]
    assert set(episodes) == {"success", "time_to_goal_s", "collisions"}
    assert all(len(values) == record["episodes"] for values in episodes.values())
    success, times, collisions = episodes["success"], episodes["time_to_goal_s"], episodes["collisions"]
    assert all(isinstance(s, bool) for s in success) and all(isinstance(c, int) for c in collisions)
    assert sum(success) / record["episodes"] == pytest.approx(record["success_rate"])
    assert sum(collisions) == record["collisions"] and sum(c > 0 for c in collisions) == record["collision_episodes"]
    for won, time, contacts in zip(success, times, collisions):
        if won:  # success: all goals covered, no collision
            assert time is not None and 0 < time and contacts == 0
    success_times = [t for t, won in zip(times, success) if won]
    if success_times:
        assert np.mean(success_times) == pytest.approx(record["time_to_goal"]["mean"])
        assert np.median(success_times) == pytest.approx(record["time_to_goal"]["median"])
    else:
        assert record["time_to_goal"]["mean"] is None


def test_unknown_method_is_refused(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["--methods", "teleport"])
    assert "unknown method" in capsys.readouterr().err
