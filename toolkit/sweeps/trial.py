"""Running one sweep trial (a ``toolkit.train`` subprocess) and reading a trial folder's state.

``run_trial`` is what a Ray task or a local worker thread executes, on whichever machine it lands (the
sweep folder must be on a file system every node sees). In the trial folder ``SWEEP_OUT/<trial>``:

- ``results.json`` present: the trial is finished and is skipped;
- ``latest/meta.json`` present: the trial is resumed (``toolkit.train --resume``; with ``save_replay`` the
  replay buffer comes back too), its ``time_limit`` reduced by the training time already spent;
- anything else (a trial stopped before its first checkpoint): the folder is cleared and the trial starts.

Besides ``toolkit.train``'s own records the folder gets ``train.log`` (the trial's output, appended) and
``sweep.json`` (status, host, pid, start and end times, return code). ``SWEEP_OUT/.locks/<trial>.lock`` is
held (``flock``) by the trial process for as long as it runs, so two sweeps never train one trial twice.
Stopping: the runner polls ``SWEEP_OUT/STOP``; when it appears the trial gets SIGINT, saves ``latest/`` and
exits 130 (``toolkit.train``'s Ctrl-C path). If the runner itself dies, the trial gets SIGTERM (same path,
``toolkit/sweeps/launch.py``).
"""

from __future__ import annotations

import csv
import fcntl
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from toolkit.checkpoint import CheckpointError, atomic_write_text, load_checkpoint, read_meta, save_checkpoint
from toolkit.sweeps.spec import Trial

STOP_FILE = "STOP"
LOCK_DIR = ".locks"
STATUS_FILE = "sweep.json"
LOG_FILE = "train.log"
INTERRUPTED = 130  # toolkit.train's exit status after Ctrl-C / SIGTERM
POLL_S = 0.5
STOP_GRACE_S = 600.0  # a trial saving a large replay buffer may take a while; then it is killed
THREAD_VARIABLES: tuple[str, ...] = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS")
# statuses: pending (not started), running, done (this sweep finished it), skipped (finished before),
# interrupted (stopped, latest/ saved), failed (non-zero exit), busy (another process runs it)
FINAL_STATUSES: tuple[str, ...] = ("done", "skipped", "interrupted", "failed", "busy", "not started")


@dataclass(frozen=True)
class Outcome:
    """What ``run_trial`` reports back."""

    trial: str
    status: str  # one of FINAL_STATUSES
    returncode: int | None = None
    message: str = ""
    host: str = ""


def run_trial(trial: Trial, sweep_out: str, keep_replay: bool = False, cwd: str | None = None) -> Outcome:
    """Train ``trial`` into ``sweep_out/<trial.name>`` (start, resume or skip; see the module docstring)."""
    root = Path(sweep_out)
    folder = root / trial.name
    host = socket.gethostname()
    if (folder / "results.json").is_file():
        return Outcome(trial.name, "skipped", host=host)
    if (root / STOP_FILE).exists():
        return Outcome(trial.name, "not started", host=host)
    (root / LOCK_DIR).mkdir(parents=True, exist_ok=True)
    lock = os.open(root / LOCK_DIR / f"{trial.name}.lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return Outcome(trial.name, "busy", message="another process is training this trial", host=host)
        if (folder / "results.json").is_file():  # finished while we waited for the lock
            return Outcome(trial.name, "skipped", host=host)
        return _train(trial, folder, root, lock, keep_replay, cwd, host)
    finally:
        os.close(lock)


def _train(trial: Trial, folder: Path, root: Path, lock: int, keep_replay: bool, cwd: str | None,
           host: str) -> Outcome:
    resume = (folder / "latest" / "meta.json").is_file()
    previous_wall, previous_steps = 0.0, 0
    if resume:
        try:
            meta = read_meta(folder / "latest")
        except CheckpointError as error:
            return Outcome(trial.name, "failed", message=f"cannot resume: {error}", host=host)
        previous_wall, previous_steps = float(meta.get("wall_time_s") or 0.0), int(meta.get("steps") or 0)
    elif folder.exists():
        shutil.rmtree(folder)  # stopped before its first checkpoint: nothing to keep
    folder.mkdir(parents=True, exist_ok=True)
    limit = trial.settings.time_limit
    remaining = None if limit is None else max(limit - previous_wall / 60.0, 1e-3)  # minutes left over resumes
    command = [sys.executable, "-m", "toolkit.train", *trial.train_args(folder, resume=resume, time_limit=remaining)]
    env = dict(os.environ, **{name: str(trial.settings.threads) for name in THREAD_VARIABLES})
    env["PYTHONUNBUFFERED"] = "1"
    status = {"trial": trial.name, "status": "running", "host": host, "started_at": time.time(), "ended_at": None,
              "resumed": resume, "previous_wall_time_s": previous_wall, "previous_steps": previous_steps,
              "returncode": None, "command": command}
    _write_status(folder, status)
    with open(folder / LOG_FILE, "a") as log:
        log.write(f"# {time.strftime('%Y-%m-%d %H:%M:%S')} on {host}: {' '.join(command)}\n")
        log.flush()
        launcher = [sys.executable, "-m", "toolkit.sweeps.launch", str(os.getpid()), "--", *command]
        process = subprocess.Popen(launcher, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                   cwd=cwd if cwd and os.path.isdir(cwd) else None, start_new_session=True,
                                   pass_fds=(lock,))
        status["pid"] = process.pid
        _write_status(folder, status)
        returncode = _wait(process, root / STOP_FILE)
    if returncode == 0 and (folder / "results.json").is_file():
        outcome = Outcome(trial.name, "done", returncode, host=host)
        if not keep_replay:
            prune_replay(folder / "latest")
    elif returncode == INTERRUPTED:
        outcome = Outcome(trial.name, "interrupted", returncode, "latest/ saved", host=host)
    else:
        outcome = Outcome(trial.name, "failed", returncode, _tail(folder / LOG_FILE), host=host)
    status.update(status=outcome.status, ended_at=time.time(), returncode=returncode)
    _write_status(folder, status)
    return outcome


def _wait(process: subprocess.Popen, stop_file: Path) -> int:
    """Wait for the trial; on the stop file (or an interrupt of this runner) let it save and stop."""
    stopping_since = None
    while True:
        try:
            return process.wait(timeout=POLL_S)
        except subprocess.TimeoutExpired:
            pass
        except KeyboardInterrupt:  # e.g. a cancelled Ray task: stop the trial the same way
            stopping_since = stopping_since or _signal(process, signal.SIGINT)
            continue
        if stopping_since is None and stop_file.exists():
            stopping_since = _signal(process, signal.SIGINT)
        elif stopping_since is not None and time.monotonic() - stopping_since > STOP_GRACE_S:
            process.kill()


def _signal(process: subprocess.Popen, number: int) -> float:
    try:
        process.send_signal(number)
    except ProcessLookupError:
        pass
    return time.monotonic()


def prune_replay(checkpoint: Path) -> bool:
    """Rewrite a finished trial's ``latest/`` without its replay buffer (GBs; only a resume needs it).

    The checkpoint stays loadable and resumable (a resume then refills the buffer). Returns whether a
    buffer was removed.
    """
    try:
        checkpoint_data = load_checkpoint(checkpoint, training=True)
    except (CheckpointError, FileNotFoundError):
        return False
    if "replay.pt" not in checkpoint_data.meta.get("files", {}):
        return False
    meta = {k: v for k, v in checkpoint_data.meta.items() if k not in ("format", "versions", "files")}
    save_checkpoint(checkpoint, checkpoint_data.model, meta, training=checkpoint_data.training)
    return True


def _write_status(folder: Path, status: dict[str, Any]) -> None:
    atomic_write_text(folder / STATUS_FILE, json.dumps(status, indent=2) + "\n")


def _tail(path: Path, lines: int = 5) -> str:
    try:
        return " | ".join(path.read_text(errors="replace").strip().splitlines()[-lines:])
    except OSError:
        return ""


# --- reading a trial folder (progress table, summary) -------------------------------------------------
@dataclass(frozen=True)
class TrialState:
    """What a trial folder says about its trial right now (NaN/None where it says nothing yet)."""

    trial: str
    status: str  # finished | running | interrupted | failed | started | new (from the files, and the pid on this host)
    steps: int  # environment transitions reached (last validation or checkpoint)
    wall_time_s: float  # training wall time (over resumes), s
    last_val_success: float
    best_val_success: float
    best_val_step: int | None
    test_best_success: float
    test_best_collisions: float
    test_latest_success: float
    test_latest_collisions: float
    host: str
    started_at: float  # epoch s of the latest start (sweep.json), NaN if never started by a sweep

    def row(self) -> dict[str, Any]:
        return asdict(self)


def read_state(folder: Path, now: float | None = None) -> TrialState:
    """The state of the trial folder ``folder`` (``read_state`` never raises on a half-written folder)."""
    now = time.time() if now is None else now
    status = _json(folder / STATUS_FILE)
    results = _json(folder / "results.json")
    latest = _json(folder / "latest" / "meta.json")
    val = _validation_rows(folder / "evaluations.csv")
    steps = max([int(latest.get("steps") or 0), *(step for step, _, _ in val)], default=0)
    successes = [success for _, success, _ in val]
    best = max(range(len(val)), key=lambda i: (successes[i], -i), default=None) if val else None
    if results:
        state, wall = "finished", float(results.get("wall_time_s") or math.nan)
        steps = int(results.get("steps") or steps)
    elif status.get("status") == "running" and _alive(status):
        state = "running"
        wall = float(status.get("previous_wall_time_s") or 0.0) + now - float(status.get("started_at") or now)
    else:  # a "running" whose process is gone was killed with its sweep: it resumes from latest/ if there is one
        state = status.get("status") if status.get("status") in ("interrupted", "failed") else \
            ("interrupted" if latest else "started" if folder.is_dir() else "new")
        wall = float(latest.get("wall_time_s") or (val[-1][2] if val else math.nan))
    tests = {name: results.get(f"test_{name}") or {} for name in ("best", "latest")}
    return TrialState(
        trial=folder.name, status=state, steps=steps, wall_time_s=wall,
        last_val_success=successes[-1] if successes else math.nan,
        best_val_success=successes[best] if best is not None else math.nan,
        best_val_step=val[best][0] if best is not None else None,
        test_best_success=float(tests["best"].get("success_rate", math.nan)),
        test_best_collisions=float(tests["best"].get("collisions", math.nan)),
        test_latest_success=float(tests["latest"].get("success_rate", math.nan)),
        test_latest_collisions=float(tests["latest"].get("collisions", math.nan)),
        host=str(status.get("host") or ""), started_at=float(status.get("started_at") or math.nan))


def _alive(status: dict[str, Any]) -> bool:
    """Whether the trial process of a ``sweep.json`` still runs (only checkable on its own host)."""
    if status.get("host") != socket.gethostname() or not isinstance(status.get("pid"), int):
        return True
    try:
        os.kill(status["pid"], 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _validation_rows(path: Path) -> list[tuple[int, float, float]]:
    """``(step, success_rate, wall_time_s)`` of the periodic validations, by step (a repeated step: its last row)."""
    rows: dict[int, tuple[int, float, float]] = {}
    try:
        with path.open(newline="") as handle:
            for row in csv.DictReader(handle):
                if row.get("split") == "val" and row.get("checkpoint") == "current":
                    try:
                        step = int(row["step"])
                        rows[step] = (step, float(row["success_rate"]), float(row["wall_time_s"]))
                    except (KeyError, TypeError, ValueError):
                        continue  # a row being written
    except OSError:
        return []
    return [rows[s] for s in sorted(rows)]
