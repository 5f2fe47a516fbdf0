"""A fresh install: every direct dependency in ``setup.cfg`` has a lower and an upper bound, the installed
version lies between them (the lower bound is what this suite was run with, the upper one the next major
version), and ``pip check`` finds no broken or missing requirement."""

from __future__ import annotations

import configparser
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

SETUP_CFG = Path(__file__).resolve().parents[1] / "setup.cfg"


def requirements() -> list[tuple[str, Requirement]]:
    """``(section, requirement)`` for install_requires and every extra."""
    parser = configparser.ConfigParser()
    parser.read(SETUP_CFG)
    out = [("install_requires", line) for line in parser["options"]["install_requires"].splitlines()]
    out += [(f"extras_require.{extra}", line) for extra, text in parser["options.extras_require"].items()
            for line in text.splitlines()]
    return [(section, Requirement(line.strip())) for section, line in out if line.strip()]


def test_setup_cfg_lists_the_direct_dependencies() -> None:
    names = {r.name.lower() for _, r in requirements()}
    assert {"numpy", "torch", "stable-baselines3", "pytest", "packaging", "mpe2", "vmas", "pyrvo", "ray"} <= names


@pytest.mark.parametrize("section,requirement", requirements(), ids=lambda x: str(x))
def test_every_dependency_has_bounds_around_the_installed_version(section: str, requirement: Requirement) -> None:
    lower = [s for s in requirement.specifier if s.operator == ">="]
    upper = [s for s in requirement.specifier if s.operator == "<"]
    assert len(lower) == 1 and len(upper) == 1, f"{section}: {requirement} needs one >= and one < bound"
    try:
        installed = Version(metadata.version(requirement.name))
    except metadata.PackageNotFoundError:
        pytest.skip(f"{requirement.name} is not installed (extra {section})")
    assert requirement.specifier.contains(installed, prereleases=True), f"{requirement}: installed {installed}"
    assert Version(upper[0].version) == Version(f"{installed.major + 1}"), \
        f"{requirement}: the upper bound should be the next major version after the installed {installed}"
    assert Version(lower[0].version).release[:2] == installed.release[:2], \
        f"{requirement}: the lower bound should be the release the suite runs with ({installed.major}.{installed.minor})"


def test_torch_range_admits_the_cpu_build_and_excludes_3() -> None:
    torch = next(r for _, r in requirements() if r.name == "torch")
    assert torch.specifier.contains("2.13.0") and not torch.specifier.contains("3.0.0")


@pytest.mark.slow
def test_pip_check_is_clean() -> None:
    result = subprocess.run([sys.executable, "-m", "pip", "check"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
