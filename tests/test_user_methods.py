"""User methods: ``module:Class`` specs, entry points of installed packages, and the guide's planner."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

from evaluate.compare import main
from toolkit.user_methods import ENTRY_POINT_GROUP, MethodError, available_methods, resolve_method

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "ADDING_A_METHOD.md"


def guide_planner() -> str:
    """The first Python block of docs/ADDING_A_METHOD.md (the 20-line planner)."""
    return re.search(r"```python\n(.*?)```", GUIDE.read_text(), re.S)[1]


def _forget(prefix: str) -> None:
    for name in [m for m in sys.modules if m == prefix or m.startswith(prefix + ".")]:
        del sys.modules[name]


@pytest.fixture
def user_package(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """``mypkg/planner.py`` (the guide's planner plus two things that are not policies) in the working directory."""
    package = tmp_path / "mypkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "planner.py").write_text(guide_planner() + "\n\ndef helper():\n    return 1\n\n\nclass NotAPolicy:\n"
                                        "    pass\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    _forget("mypkg")


def test_guide_planner_runs_beside_the_papers_methods(user_package: Path) -> None:
    assert len([line for line in guide_planner().splitlines() if line.strip()]) <= 22  # "a 20-line planner"
    out = user_package / "report.json"
    main(["--methods", "mypkg.planner:StraightToGoal,rvo", "--episodes", "6", "--workers", "2", "--json", str(out),
          "--no-progress"])
    report = json.loads(out.read_text())
    assert list(report["methods"]) == ["mypkg.planner:StraightToGoal", "rvo"]
    mine = report["methods"]["mypkg.planner:StraightToGoal"]
    assert mine["safety"] == "min" and mine["collisions"] == 0  # the world's safety layer keeps it safe
    assert mine["successes"] >= 1 and mine["episodes"] == 6


@pytest.mark.parametrize("spec, message", [
    ("nopkg.planner:Planner", "cannot import module 'nopkg.planner'"),
    ("mypkg.planner:Missing", "has no attribute 'Missing'"),
    ("mypkg.planner:helper", "function is not a subclass of envs.policy.Policy"),
    ("mypkg.planner:NotAPolicy", "class mypkg.planner.NotAPolicy is not a subclass of envs.policy.Policy"),
    ("mypkg.planner:", "expected module:Class"),
])
def test_bad_specs_are_clear_errors(user_package: Path, capsys: pytest.CaptureFixture, spec: str, message: str) -> None:
    with pytest.raises(MethodError, match=re.escape(message)):
        resolve_method(spec)
    with pytest.raises(SystemExit):
        main(["--methods", f"{spec},rvo", "--episodes", "2", "--no-progress"])
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_entry_point_of_an_installed_package(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A fake distribution on sys.path (``*.dist-info/entry_points.txt``) registers ``fake-planner``."""
    (tmp_path / "fakeplanner.py").write_text(guide_planner().replace('name = "straight-to-goal"', 'name = "fake"'))
    info = tmp_path / "fakeplanner-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fakeplanner\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\nfake-planner = fakeplanner:StraightToGoal\n"
                                           "broken-planner = fakeplanner:Nothing\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        assert "fake-planner" in available_methods()
        assert resolve_method("fake-planner").__module__ == "fakeplanner"
        with pytest.raises(MethodError, match="entry point 'fakeplanner:Nothing'"):
            resolve_method("broken-planner")
        out = tmp_path / "report.json"
        main(["--methods", "fake-planner,rvo", "--episodes", "4", "--workers", "1", "--json", str(out), "--no-progress"])
        assert set(json.loads(out.read_text())["methods"]) == {"fake-planner", "rvo"}
    finally:
        _forget("fakeplanner")


def test_unknown_name_lists_the_ways_to_name_a_method(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        main(["--methods", "teleport"])
    err = capsys.readouterr().err
    assert "unknown method 'teleport'" in err and "module:Class" in err and "rvo" in err
