"""Small text helpers of ``docs/RESULTS.md``: numbers, percentages, markdown tables, method names and order."""

from __future__ import annotations

import math
from typing import Any, Iterable

from toolkit.methods import label
from toolkit.methods import ordered as ordered_methods


def fmt(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, bool) or isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.1f}%"


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + \
           ["| " + " | ".join(cell.replace("|", "\\|").replace("\n", " ") for cell in row) + " |" for row in rows]


def ordered(methods: Iterable[str]) -> list[str]:
    return ordered_methods(methods)


def name(method: str) -> str:
    return label(method)
