"""The time-to-goal target against the fixed-labeling floor, in every configuration the paper trains.

The target: MARL+RVO's mean time to goal at most ``1 + COMPARABLE`` times RVO's over the held-out episodes both
solved. The learned teams keep one fixed labeling (each robot heads for the same goal slot in every scene; the
assignment columns of the per-configuration tables), and ``oracle-labeled`` drives the oracle's shortest paths at
full speed with such a labeling. Its time over RVO's is the floor of a team that keeps a fixed labeling and does
not coordinate its paths better than the oracle does: where the floor is above the target, the target needs
goals relabeled within the episode; where it is below, the rest of MARL+RVO's time is in its trajectories, and
``MARL+RVO / oracle-labeled`` (on the episodes all three solved) says how much.

Every ratio is of mean times over the same held-out episodes (the files' ``per_episode`` outcomes, seed and
count equal), never of each method's own mean.
"""

from __future__ import annotations

from evaluate.results.claims import COMPARABLE
from evaluate.results.formatting import fmt, name, table
from evaluate.results.loading import RUN_CONFIGS, Measurement, Results, mean_time_over, show, solved_by_all
from evaluate.results.reference import FLOOR, extra_runs, extra_stale_reason

TARGET = 1.0 + COMPARABLE  # MARL+RVO's time to goal over RVO's (the and the claim's "comparable")
LEARNED, PEER = "marl-rvo", "rvo"


def paired_ratio(measurements: list[Measurement]) -> tuple[float, int] | None:
    """The first method's mean time to goal over the second's, on the episodes every one of ``measurements``
    solved, and their count; None without per-episode outcomes of the same episodes, or with none solved by all."""
    solved = solved_by_all(measurements)
    if not solved:
        return None
    return mean_time_over(measurements[0], solved) / mean_time_over(measurements[1], solved), len(solved)


def _ratio_cell(ratio: tuple[float, int] | None) -> str:
    return "–" if ratio is None else f"{ratio[0]:.3f}x (n={ratio[1]})"


def target_rows(results: Results) -> list[list[str]]:
    """One row per configuration of ``RUN_CONFIGS``: MARL+RVO / RVO and its miss, the floor, the room it leaves
    under the target, and MARL+RVO / the floor."""
    rows = []
    for key in RUN_CONFIGS:
        entry = results.configs.get(key)
        methods = entry.methods if entry else {}
        learned, peer, floor = methods.get(LEARNED), methods.get(PEER), methods.get(FLOOR)
        ours = paired_ratio([learned, peer]) if learned and peer else None
        base = paired_ratio([floor, peer]) if floor and peer else None
        over = paired_ratio([learned, floor, peer]) if learned and floor and peer else None
        miss = "–" if ours is None else ("met" if ours[0] <= TARGET else f"missed by {ours[0] - TARGET:.3f}x")
        room = "–" if base is None else (f"{TARGET - base[0]:.3f}x" if base[0] <= TARGET
                                         else f"none (floor {base[0] - TARGET:.3f}x above)")
        rows.append([key.label, _ratio_cell(ours), miss, _ratio_cell(base) if floor else "not run", room,
                     _ratio_cell(over)])
    return rows


def section_time_target(results: Results, episodes: int, workers: int = 2) -> list[str]:
    lines = ["## The time-to-goal target against the fixed-labeling floor", "",
             f"The target: {name(LEARNED)}'s mean time to goal at most {fmt(TARGET)} × {name(PEER)}'s on the "
             "held-out episodes both solved. The learned teams keep one fixed labeling of the goals (the assignment "
             f"columns above); `{FLOOR}` drives the oracle's shortest paths at full speed with a fixed labeling, so "
             "its time over RVO's is the floor of a team that keeps one and does not coordinate its paths better "
             "than the oracle: a floor above the target means the target needs goals relabeled within the "
             f"episode; below it, the rest of {name(LEARNED)}'s time is in its trajectories (the last column, on "
             "the episodes all three solved). Ratios are of mean times over the same episodes "
             "(`evaluate/results/time_target.py`).", ""]
    lines += table(["configuration", f"{name(LEARNED)} / {name(PEER)}", "target", f"`{FLOOR}` / {name(PEER)}",
                    "room a fixed labeling leaves", f"{name(LEARNED)} / `{FLOOR}`"], target_rows(results))
    missing = [r for r in extra_runs() if r.prefix == "reference" and FLOOR in r.methods
               and extra_stale_reason(r, results, episodes)]
    if missing:
        lines += ["", "Missing or stale floor files:", ""]
        lines += [f"- `{r.command(results.results_dir, episodes, workers)}` ({extra_stale_reason(r, results, episodes)})"
                  for r in missing]
    floors = sorted({show(m.path) for e in results.configs.values() for k, m in e.methods.items() if k == FLOOR})
    if floors:
        lines += ["", "Floor files: " + ", ".join(f"`{f}`" for f in floors) + "."]
    return lines
