"""Which checkpoint of a run to keep: validation scores and the final re-selection on a fresh stream.

A 200-episode validation picks the best checkpoint partly on luck: the highest of ~100 noisy validations
over-states its checkpoint (the winner's curse; session 21 measured 1.9-5.9 points between the chosen
checkpoints' validation and their held-out test). With ``select_top: k > 0`` a run keeps its ``k``
best-validated checkpoints as candidates (``candidates/step_<transitions>``) and, at the end, evaluates them
and ``latest/`` on ``select_episodes`` episodes of a third stream, ``select_seed + i`` (default 1,000
episodes of 30000 + i: neither the validation stream 20000 + i, nor the held-out test 10000 + i, nor
training). The winner on that stream becomes ``best/``, the checkpoint the held-out test and
``toolkit.ship`` use; the held-out test never takes part in the choice.

With ``select_average: share > 0`` the re-selection also scores one more candidate, ``average/``: the
element-wise mean of the weights of ``latest/`` and the candidates saved at ``share`` or more of the run's
transitions (``late_checkpoints``; stochastic weight averaging over the late trajectory, Izmailov et al.
2018), judged on the same stream by the same score (docs/TUNING.md, session 25).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

Score = tuple[float, float, float]

CANDIDATE_DIR = "candidates"
AVERAGE_NAME = "average"  # the run folder's averaged candidate (``select_average``)


def checkpoint_score(summary: dict[str, Any]) -> Score:
    """Order of checkpoints: success rate first, then shorter mean time to goal (s), then (while nothing
    succeeds) higher mean return; larger is better. A missing time (NaN, or None as a checkpoint's JSON
    stores NaN) ranks last."""
    ttg = summary["mean_time_to_goal"]
    ttg = math.nan if ttg is None else float(ttg)
    return (float(summary["success_rate"]), -(ttg if not math.isnan(ttg) else 1e9), float(summary["mean_return"]))


def candidate_name(steps: int) -> str:
    """Folder name of the candidate saved at ``steps`` transitions (zero-padded, so names sort by step)."""
    return f"step_{steps:012d}"


@dataclass
class CandidatePool:
    """The ``capacity`` best-scored checkpoints seen so far, by name; ties keep the earlier one."""

    capacity: int
    members: dict[str, Score] = field(default_factory=dict)

    def offer(self, name: str, score: Score) -> tuple[bool, list[str]]:
        """(whether ``name`` joins the pool, the names it pushes out)."""
        if self.capacity <= 0:
            return False, []
        if len(self.members) >= self.capacity and score <= min(self.members.values()):
            return False, []
        self.members[name] = score
        evicted: list[str] = []
        while len(self.members) > self.capacity:
            # the lowest score; among equal ones the latest name (iterated first)
            worst = min(sorted(self.members, reverse=True), key=self.members.__getitem__)
            evicted.append(worst)
            del self.members[worst]
        return name in self.members, evicted


def choose(scores: dict[str, Score]) -> str:
    """The name with the highest selection score; ties go to the first in ``scores``' order."""
    if not scores:
        raise ValueError("no candidate checkpoints to choose from")
    best = max(scores.values())
    return next(name for name, score in scores.items() if score == best)


def late_checkpoints(steps: dict[str, int], share: float) -> list[str]:
    """The checkpoints to average: of ``steps`` (name -> transitions), those saved at ``share`` or more of
    the most transitions, one name per distinct step count (the first given), ordered by transitions."""
    if not 0.0 <= share < 1.0:
        raise ValueError(f"share: must lie in [0, 1), got {share}")
    if not steps:
        return []
    threshold = share * max(steps.values())
    first: dict[int, str] = {}
    for name, count in steps.items():
        if count >= threshold:
            first.setdefault(count, name)
    return [first[count] for count in sorted(first)]
