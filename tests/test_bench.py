"""evaluate.bench: the JSON keeps its shape (no timing is asserted)."""

from __future__ import annotations

import json

import pytest

from envs.config import SAFETY_MODES
from evaluate.bench import main


def test_bench_json_shape(tmp_path) -> None:
    path = tmp_path / "bench.json"
    main(["--seconds", "0.02", "--only", "single_env,safety_us_per_robot_step", "--json", str(path)])
    results = json.loads(path.read_text())
    assert set(results) == {"single_env", "safety_us_per_robot_step", "machine"}
    assert results["machine"]["cpu"] and results["machine"]["cores"]
    assert set(results["single_env"]) == {"N3_K3", "N5_K4"}
    assert set(results["single_env"]["N3_K3"]) == set(SAFETY_MODES)
    assert all(v > 0 for v in results["single_env"]["N5_K4"].values())
    assert set(results["safety_us_per_robot_step"]["N3_K3"]) == {"sigmoid", "min"}


def test_unknown_section_is_refused(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["--only", "warp_drive"])
    assert "unknown section" in capsys.readouterr().err


@pytest.mark.slow
def test_maddpg_sections_measure_both_team_sizes(tmp_path) -> None:
    path = tmp_path / "bench.json"
    main(["--seconds", "0.05", "--only", "maddpg_updates_per_s_B1024,maddpg_training_env_steps_per_s", "--json", str(path)])
    results = json.loads(path.read_text())
    assert set(results["maddpg_updates_per_s_B1024"]) == {"N3", "N5"}
    assert set(results["maddpg_updates_per_s_B1024"]["N5"]) == {"paper", "shipped", "assigned"}
    assert set(results["maddpg_training_env_steps_per_s"]) == {"N3_K3", "N5_K3"}
    assert all(v > 0 for v in results["maddpg_training_env_steps_per_s"].values())
