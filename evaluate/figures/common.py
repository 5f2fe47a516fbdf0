"""Helpers shared by the figure commands: the Agg backend, method colours, saving PNGs."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

METHOD_COLORS: dict[str, str] = {"marl": "tab:red", "marl-rvo": "tab:blue", "cppo": "tab:orange", "rvo": "tab:green",
                                 "gap": "tab:purple", "capt": "tab:brown"}
_SPARE = ("tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def method_color(method: str) -> str:
    """A fixed matplotlib colour per method, the same in every figure (unknown names: a stable spare)."""
    return METHOD_COLORS.get(method) or _SPARE[sum(map(ord, method)) % len(_SPARE)]


def save_figure(figure: plt.Figure, path: Path) -> Path:
    """Lay out, write ``figure`` to ``path`` (PNG, 150 dpi) and close it; returns ``path``."""
    figure.tight_layout()
    figure.savefig(path, dpi=150)
    plt.close(figure)
    return path
