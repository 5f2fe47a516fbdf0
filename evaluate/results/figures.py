"""The figure commands behind ``docs/RESULTS.md``: found in ``evaluate/figures/``, each declaring its own arguments.

A figure module is a module of ``evaluate.figures`` with ``main(argv)``. It may define
``document_argv(results_dir) -> list[str]``: the arguments (besides ``--out``) that draw the document's version
of the figure from the committed result files under ``results_dir``, raising ``MissingInputs`` when they are
absent. Modules without it are drawn with ``--out`` alone.
"""

from __future__ import annotations

import importlib
import pkgutil
import shlex
from pathlib import Path
from types import ModuleType

from evaluate.figures.common import MissingInputs
from evaluate.results.loading import show

PACKAGE = "evaluate.figures"


def figure_modules() -> list[str]:
    """Names (``evaluate.figures.<name>``) of every module in ``evaluate/figures/``, helpers included; sorted."""
    package = importlib.import_module(PACKAGE)
    return sorted(info.name for info in pkgutil.iter_modules(package.__path__) if not info.name.startswith("_"))


def figure_argv(module: ModuleType, figures_dir: Path, results_dir: Path) -> list[str]:
    """The argv ``--figures`` gives ``module`` (``MissingInputs`` when its inputs are absent)."""
    document = getattr(module, "document_argv", None)
    return [*(document(results_dir) if document is not None else []), "--out", str(figures_dir)]


def _figure(name: str) -> ModuleType | None:
    """The figure module ``name`` (None for a helper module without ``main``); import errors propagate."""
    module = importlib.import_module(f"{PACKAGE}.{name}")
    return module if callable(getattr(module, "main", None)) else None


def figure_commands(figures_dir: Path, results_dir: Path) -> list[str]:
    """The shell commands that draw the document's figures (those whose inputs exist)."""
    commands = []
    for name in figure_modules():
        try:
            module = _figure(name)
            if module is None:
                continue
            argv = figure_argv(module, figures_dir, results_dir)
        except Exception:  # a missing input or a broken module: no command to list
            continue
        commands.append(f"python -m {PACKAGE}.{name} "
                        + " ".join(a if a.startswith("--") else shlex.quote(show(Path(a))) for a in argv))
    return commands


def draw_figures(figures_dir: Path, results_dir: Path) -> list[str]:
    """Run every figure command; one note per figure module (drawn, skipped and why, or FAILED)."""
    notes = []
    for name in figure_modules():
        full = f"{PACKAGE}.{name}"
        try:
            module = _figure(name)
        except Exception as error:  # a broken module is reported, the others still run
            notes.append(f"{full}: FAILED to import ({type(error).__name__}: {error})")
            continue
        if module is None:
            continue
        try:
            argv = figure_argv(module, figures_dir, results_dir)
        except MissingInputs as missing:
            notes.append(f"{full}: skipped ({missing})")
            continue
        try:
            module.main(argv)
            notes.append(f"{full}: drawn")
        except SystemExit as stop:
            notes.append(f"{full}: FAILED (exit {stop.code})")
        except Exception as error:  # one figure failing must not stop the document
            notes.append(f"{full}: FAILED ({type(error).__name__}: {error})")
    return notes
