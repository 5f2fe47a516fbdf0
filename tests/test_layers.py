"""The layers only look down: ``envs`` < ``planners`` < ``toolkit`` < ``evaluate``.

Every module of the four packages is parsed (``ast``), and every import in it, at the top, inside a
function or under ``TYPE_CHECKING``, absolute or relative, must name a module of its own layer or of a
lower one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS: tuple[str, ...] = ("envs", "planners", "toolkit", "evaluate")


def modules() -> list[Path]:
    return sorted(path for layer in LAYERS for path in (ROOT / layer).rglob("*.py"))


def imported_modules(source: str, package: str) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import statement in ``source``, wherever it stands.

    ``package`` is the dotted package the module lives in (where its relative imports start).
    """
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            name = node.module or ""
            if node.level:
                parts = package.split(".")
                base = parts[:len(parts) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            found.append((node.lineno, name))
    return found


def package_of(path: Path) -> str:
    """Dotted package of the module at ``path`` (for a package's ``__init__``, the package itself)."""
    return ".".join(path.relative_to(ROOT).parts[:-1])


def layer_of(module: str) -> int | None:
    """Index of the layer a module name belongs to (``None`` for third-party and standard modules)."""
    top = module.split(".")[0]
    return LAYERS.index(top) if top in LAYERS else None


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_import_goes_up_a_layer(path: Path) -> None:
    own = LAYERS.index(path.relative_to(ROOT).parts[0])
    upward = [f"line {line}: {name}" for line, name in imported_modules(path.read_text(), package_of(path))
              if (layer_of(name) or 0) > own]
    assert not upward, f"{path.relative_to(ROOT)} ({LAYERS[own]}) imports from a higher layer: {upward}"


def test_the_checker_sees_local_relative_and_type_checking_imports() -> None:
    source = ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from toolkit.policy import Policy\n"
              "def f():\n    import evaluate.compare\n    from . import tracking\n    from ..envs import world\n")
    names = [name for _, name in imported_modules(source, "planners.sub")]
    assert names == ["typing", "toolkit.policy", "evaluate.compare", "planners.sub", "planners.envs"]
    assert [layer_of(name) for name in names] == [None, 2, 3, 1, 1]
    assert package_of(ROOT / "envs" / "velocity_obstacle" / "__init__.py") == "envs.velocity_obstacle"
    assert package_of(ROOT / "envs" / "world.py") == "envs"


def test_every_layer_has_modules() -> None:
    counts = {layer: sum(1 for p in modules() if p.relative_to(ROOT).parts[0] == layer) for layer in LAYERS}
    assert all(count > 0 for count in counts.values()), counts
