"""evaluate.compare: stable JSON shape, worker-count invariance, clear errors."""

from __future__ import annotations

import json

import pytest

from evaluate.compare import main

KEYS = {"episodes", "success_rate", "collisions", "collision_episodes", "time_to_goal", "projections_per_episode",
        "step_ms", "planning_ms", "path_length", "planning_failures", "failure_reasons", "wall_time_s"}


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
        timing = {"step_ms", "planning_ms", "wall_time_s"}
        assert {k: v for k, v in record.items() if k not in timing} == \
               {k: v for k, v in second["methods"][name].items() if k not in timing}
    assert (tmp_path / "m.md").read_text().startswith("| measure | rvo | gap |")


def test_unknown_method_is_refused(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["--methods", "teleport"])
    assert "unknown method" in capsys.readouterr().err
