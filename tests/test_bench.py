"""evaluate.bench: the JSON keeps its shape (no timing is asserted)."""

from __future__ import annotations

import json

import pytest

from envs.config import SAFETY_MODES
from evaluate.bench import main


@pytest.mark.slow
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
    main(["--seconds", "0.05", "--only", "maddpg_updates_per_s,maddpg_training_env_steps_per_s", "--json", str(path)])
    results = json.loads(path.read_text())
    assert set(results["maddpg_updates_per_s"]) == {"N3", "N5"}
    assert set(results["maddpg_updates_per_s"]["N5"]) == {"paper", "yaml", "shipped", "set", "set_critic"}
    assert set(results["maddpg_training_env_steps_per_s"]) == {"N3_K3", "N5_K3"}
    assert all(set(v) == {"yaml", "shipped", "set_critic"} and min(v.values()) > 0
               for v in results["maddpg_training_env_steps_per_s"].values())


@pytest.mark.slow
def test_peers_run_on_a_fresh_install(tmp_path) -> None:
    """The --peers sections (mpe2, VMAS, RVO2) run with the installed bench extra, whatever mpe2 names its env."""
    path = tmp_path / "bench.json"
    main(["--peers", "--seconds", "0.2", "--only", "single_env", "--json", str(path)])
    results = json.loads(path.read_text())
    assert set(results["peers"]) == {"mpe2_simple_spread_N3", "vmas_navigation_N3_B1024"}
    assert all(v > 0 for v in results["peers"].values()) and results["ratios"]["single_min_vs_mpe2"] > 0
    assert set(results["rvo2_us_per_agent_step"]) == {"N3", "N5", "N10"}


@pytest.mark.parametrize("names", [("simple_spread_v3",), ("simple_spread_v4",), ("simple_spread_v3", "simple_spread_v4")])
def test_simple_spread_is_found_under_either_name(names: tuple[str, ...], monkeypatch) -> None:
    import sys
    import types

    from evaluate.bench import simple_spread

    package = types.ModuleType("mpe2")
    package.__path__ = []  # a package with nothing on disk: only the modules below exist
    monkeypatch.setitem(sys.modules, "mpe2", package)
    for name in ("simple_spread_v3", "simple_spread_v4"):
        monkeypatch.delitem(sys.modules, f"mpe2.{name}", raising=False)
    for name in names:
        monkeypatch.setitem(sys.modules, f"mpe2.{name}", types.ModuleType(f"mpe2.{name}"))
    assert simple_spread().__name__ == f"mpe2.{max(names)}"  # v4 first when both exist
    for name in names:
        monkeypatch.delitem(sys.modules, f"mpe2.{name}")
    with pytest.raises(ModuleNotFoundError, match="simple_spread_v4"):
        simple_spread()
