"""The sweep's live progress table and its ``summary.csv``, both read from the trial folders.

One row per trial: status (this sweep's view: queued, running, done, skipped, interrupted, failed, busy,
not started), environment steps reached (of the trial's ``timesteps`` budget when it has one), the last and
best validation success rates, the training wall time (over resumes) and the host.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Mapping, Sequence

from rich.table import Table

from toolkit.sweeps.spec import Sweep, Trial
from toolkit.sweeps.trial import Outcome, TrialState, read_state

SUMMARY_COLUMNS: tuple[str, ...] = ("trial", "method", "robots", "obstacles", "dynamics", "seed", "threads",
                                    "timesteps", "time_limit_min", "status", "steps", "wall_time_s",
                                    "last_val_success", "best_val_success", "best_val_step", "test_best_success",
                                    "test_best_collisions", "test_latest_success", "test_latest_collisions", "host",
                                    "folder")


def status_of(trial: Trial, state: TrialState, outcomes: Mapping[str, Outcome], queued: set[str],
              started_after: float) -> str:
    """This sweep's status of ``trial``: its outcome once reported, else what its folder says."""
    if trial.name in outcomes:
        return outcomes[trial.name].status
    if state.status == "finished":
        return "skipped" if trial.name not in queued else "done"
    if trial.name in queued:  # a "running" left behind by an earlier, killed sweep is not this one's
        return "running" if state.status == "running" and state.started_at >= started_after else "queued"
    return {"running": "running", "interrupted": "interrupted", "failed": "failed"}.get(state.status, "pending")


def states(sweep: Sweep, root: Path) -> dict[str, TrialState]:
    return {t.name: read_state(root / t.name) for t in sweep.trials}


def progress_table(sweep: Sweep, root: Path, statuses: Mapping[str, str], current: Mapping[str, TrialState],
                   title: str = "") -> Table:
    """The live table (``rich``): one row per trial."""
    table = Table(title=title or f"sweep {sweep.name}: {root}", title_justify="left", expand=False)
    for column, justify in (("trial", "left"), ("status", "left"), ("steps", "right"), ("val success", "right"),
                            ("best val", "right"), ("elapsed", "right"), ("host", "left")):
        table.add_column(column, justify=justify, no_wrap=True)
    styles = {"running": "bold cyan", "done": "green", "skipped": "dim green", "failed": "bold red",
              "interrupted": "yellow", "busy": "magenta"}
    for trial in sweep.trials:
        state, status = current[trial.name], statuses[trial.name]
        budget = f" / {_millions(trial.settings.timesteps)}" if trial.settings.timesteps else ""
        table.add_row(trial.name, f"[{styles.get(status, '')}]{status}[/]" if status in styles else status,
                      (_millions(state.steps) if state.steps else "-") + budget, _rate(state.last_val_success),
                      _rate(state.best_val_success), _duration(state.wall_time_s), state.host or "-")
    counts: dict[str, int] = {}
    for status in statuses.values():
        counts[status] = counts.get(status, 0) + 1
    table.caption = ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
    table.caption_justify = "left"
    return table


def write_summary(path: Path, sweep: Sweep, root: Path, statuses: Mapping[str, str],
                  current: Mapping[str, TrialState] | None = None) -> Path:
    """``summary.csv``: one row per trial (``SUMMARY_COLUMNS``)."""
    current = current or states(sweep, root)
    rows = []
    for trial in sweep.trials:
        state = current[trial.name]
        s = trial.settings
        row = {**{k: v for k, v in state.row().items() if k in SUMMARY_COLUMNS}, "method": trial.method,
               "robots": trial.robots, "obstacles": trial.obstacles, "dynamics": trial.dynamics, "seed": trial.seed,
               "threads": s.threads, "timesteps": "" if s.timesteps is None else s.timesteps,
               "time_limit_min": "" if s.time_limit is None else s.time_limit, "status": statuses[trial.name],
               "folder": trial.name}
        rows.append({k: _cell(row.get(k)) for k in SUMMARY_COLUMNS})
    path.parent.mkdir(parents=True, exist_ok=True)
    temp = path.with_name(f".{path.name}.tmp")
    with temp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=SUMMARY_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    temp.replace(path)
    return path


def _cell(value: object) -> object:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return round(value, 4)
    return value


def _millions(steps: int | None) -> str:
    if not steps:
        return "0"
    return f"{steps / 1e6:.2f}M" if steps >= 100_000 else f"{steps:,}"


def _rate(value: float) -> str:
    return "-" if value is None or math.isnan(value) else f"{100 * value:.1f}%"


def _duration(seconds: float) -> str:
    if seconds is None or math.isnan(seconds):
        return "-"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}"


def describe(trials: Sequence[Trial]) -> list[str]:
    """One line per trial: its name and the ``toolkit.train`` flags that differ from the method's YAML."""
    return [f"{t.name}: {' '.join(t.option_args())}" for t in trials]
