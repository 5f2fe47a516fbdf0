"""Helpers shared by the figure commands: the Agg backend, method colours, saving PNGs."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from toolkit.methods import color  # noqa: E402


def method_color(method: str) -> str:
    """The method's colour from the table of methods (``toolkit/methods.py``), the same in every figure;
    a name outside the table gets a stable spare colour."""
    return color(method)


def save_figure(figure: plt.Figure, path: Path) -> Path:
    """Lay out, write ``figure`` to ``path`` (PNG, 150 dpi) and close it; returns ``path``."""
    figure.tight_layout()
    figure.savefig(path, dpi=150)
    plt.close(figure)
    return path


class MissingInputs(Exception):
    """The result files a figure is drawn from are absent (the message says which, and what makes them)."""
