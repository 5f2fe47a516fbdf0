"""Run a grid of training runs: ``python -m toolkit.sweep SWEEP.yaml``, on this machine or a Ray cluster.

    python -m toolkit.sweep SWEEP [--out DIR] [--backend {ray,local}] [--cpus N] [--address auto|HOST:PORT]
        [--only GLOB ...] [--dry-run] [--refresh SECONDS]

``SWEEP`` is a sweep file (``toolkit/sweeps/spec.py`` describes the format) or the name of a shipped one:
``smoke`` (2 tiny trials, seconds each) or ``paper`` (the paper's protocol, three seeds per configuration).
Every trial is one ``python -m toolkit.train`` run in ``DIR/<method>_N<N>_K<K>_<dynamics>_s<seed>``, the
folder a hand-started run would have, so ``python -m evaluate.figures.training_curves --runs 'DIR/*'`` and
``training_time`` read them directly.

Where: by default a local Ray with ``--cpus`` CPUs (default: all but one, so the machine stays usable; on a
2-core machine that is 1, one trial at a time: pass ``--cpus 2`` to use both); ``--address auto`` or
``HOST:PORT`` joins a running Ray cluster (``ray start --head`` / ``ray start --address``: every node needs
this project installed in the same Python environment and ``DIR`` on a shared file system);
``--backend local`` runs the same grid in a local process pool without Ray. A trial reserves ``threads``
CPUs (sweep file), so the trials running at once never share a core.

Resumable: rerunning the same command skips finished trials (their ``results.json`` exists) and resumes
interrupted ones from ``latest/`` (with the replay buffer when the sweep sets ``algo.save_replay``).
Ctrl-C (or SIGTERM, or creating ``DIR/STOP``) stops cleanly: every running trial saves ``latest/`` and
exits, queued trials are not started; a second Ctrl-C stops at once (trials lose what they learned since
their last checkpoint). A live table shows every trial; ``DIR/summary.csv`` is written at the end (and on
every status change). Exit status: 0 when every trial is finished, 130 when stopped, 1 when a trial failed.
"""

from __future__ import annotations

import argparse
import fnmatch
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from rich.console import Console
from rich.live import Live

from toolkit.sweeps.backends import LocalBackend, RayBackend, available_cpus, default_cpus
from toolkit.sweeps.report import describe, progress_table, states, status_of, write_summary
from toolkit.sweeps.spec import Sweep, SweepError, load_sweep
from toolkit.sweeps.trial import STOP_FILE, Outcome

INTERRUPTED = 130


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m toolkit.sweep",
        description="Run a grid of training runs from a sweep file, on this machine or a Ray cluster, resumably.",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 2)[2].replace("``", ""))
    parser.add_argument("sweep", help=(
        "Sweep file (toolkit/sweeps/spec.py describes the format), or the name of a shipped one: smoke or paper. "
        "Default: none, it must be given."))
    parser.add_argument("--out", type=Path, help=(
        "Output folder. Default: the sweep file's out entry (runs/sweeps/<name> if it has none)."))
    parser.add_argument("--backend", choices=("ray", "local"), default="ray", help=(
        "Where the trials run: ray (a local Ray, or the cluster of --address) or local (a process pool without "
        "Ray). Default: ray."))
    parser.add_argument("--cpus", type=int, help=(
        f"CPUs of the local Ray or pool. Default: all but one, at least one ({default_cpus()} on this machine)."))
    parser.add_argument("--address", help=(
        "Join a running Ray cluster: auto or HOST:PORT. Default: start a local Ray."))
    parser.add_argument("--only", nargs="+", metavar="GLOB", help=(
        "Run only the trials whose names match one of these patterns. Default: every trial."))
    parser.add_argument("--dry-run", action="store_true", help=(
        "List the trials and their state, and run nothing. Default: run the trials."))
    parser.add_argument("--refresh", type=float, default=2.0, help="Seconds between table updates. Default: 2.")
    return parser


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.cpus is not None and args.cpus < 1:
        parser.error(f"--cpus must be >= 1, got {args.cpus}")
    if args.cpus is not None and args.cpus > available_cpus():
        parser.error(f"--cpus {args.cpus}: this machine has {available_cpus()} CPUs")
    if args.address is not None and args.backend == "local":
        parser.error("--address joins a Ray cluster; it does not apply to --backend local")
    if args.address is not None and args.cpus is not None:
        parser.error("--cpus caps the local Ray; a cluster's CPUs are set by 'ray start --num-cpus' on each node")
    if args.refresh <= 0:
        parser.error(f"--refresh must be > 0, got {args.refresh}")
    return args


class Stop:
    """SIGINT/SIGTERM handler: the first asks the trials to stop cleanly, the second forces."""

    def __init__(self, root: Path) -> None:
        self.root, self.requested, self.forced = root, False, False

    def __call__(self, signum: int, frame: Any) -> None:
        if self.requested:
            self.forced = True
            raise KeyboardInterrupt
        self.request()

    def request(self) -> None:
        self.requested = True
        (self.root / STOP_FILE).touch()

    def file_appeared(self) -> bool:
        if not self.requested and (self.root / STOP_FILE).exists():
            self.requested = True
        return self.requested


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        sweep = load_sweep(args.sweep)
    except SweepError as error:
        raise SystemExit(str(error)) from None
    trials = [t for t in sweep.trials if not args.only or any(fnmatch.fnmatch(t.name, p) for p in args.only)]
    if not trials:
        raise SystemExit(f"--only {args.only}: matches none of the sweep's {len(sweep.trials)} trials")
    sweep = Sweep(sweep.name, sweep.path, sweep.out, tuple(trials), sweep.keep_replay)
    root = (args.out or sweep.out).resolve()
    console = Console()
    if not console.is_terminal:  # logs and pipes: wide enough for the table's trial names
        console = Console(width=150)
    if args.dry_run:
        current = states(sweep, root)
        finished = {name for name, s in current.items() if s.status == "finished"}
        console.print(progress_table(sweep, root, {n: "done" if n in finished else s.status for n, s in current.items()},
                                     current))
        for line in describe(sweep.trials):
            console.print(line, highlight=False, soft_wrap=True)
        return 0
    root.mkdir(parents=True, exist_ok=True)
    (root / STOP_FILE).unlink(missing_ok=True)  # a stop request of an earlier run
    started = time.time()
    current = states(sweep, root)
    todo = [t for t in sweep.trials if current[t.name].status != "finished"]
    if not todo:
        statuses = {t.name: "skipped" for t in sweep.trials}
        write_summary(root / "summary.csv", sweep, root, statuses, current)
        console.print(progress_table(sweep, root, statuses, current))
        console.print(f"every trial is finished; summary: {root / 'summary.csv'}", highlight=False)
        return 0
    cwd = os.getcwd()
    if args.backend == "local":
        cpus = default_cpus() if args.cpus is None else args.cpus
        backend: LocalBackend | RayBackend = LocalBackend(cpus, root, sweep.keep_replay, cwd)
    else:
        backend = RayBackend(root, sweep.keep_replay, cwd, address=args.address, cpus=args.cpus)
    stop = Stop(root)
    previous = {number: signal.signal(number, stop) for number in (signal.SIGINT, signal.SIGTERM)}
    outcomes: dict[str, Outcome] = {}
    queued = {t.name for t in todo}
    console.print(f"sweep {sweep.name} ({sweep.path}): {len(sweep.trials)} trials, {len(sweep.trials) - len(todo)} "
                  f"finished before; {backend.description}; folder {root}", highlight=False)
    live = Live(console=console, auto_refresh=False, transient=False) if console.is_terminal else None
    shown: dict[str, str] = {}

    def refresh(final: bool = False) -> dict[str, str]:
        snapshot = states(sweep, root)
        statuses = {t.name: status_of(t, snapshot[t.name], outcomes, queued, started) for t in sweep.trials}
        if statuses != shown or final:
            write_summary(root / "summary.csv", sweep, root, statuses, snapshot)
        if live is not None:
            live.update(progress_table(sweep, root, statuses, snapshot), refresh=True)
        else:
            for name, status in statuses.items():
                if shown.get(name) != status:
                    message = outcomes[name].message if name in outcomes and outcomes[name].message else ""
                    console.print(f"[{time.strftime('%H:%M:%S')}] {name}: {status}" + (f" ({message})" if message else ""),
                                  highlight=False, soft_wrap=True)
        shown.clear()
        shown.update(statuses)
        return statuses

    try:
        if live is not None:
            live.start()
        try:
            backend.submit(todo)
        except ValueError as error:
            raise SystemExit(str(error)) from None
        refresh()
        stopping = False
        while backend.pending():
            for outcome in backend.wait(args.refresh):
                outcomes[outcome.trial] = outcome
            if stop.file_appeared() and not stopping:
                stopping = True
                console.print("stopping: each running trial saves latest/ and exits (Ctrl-C again to stop at once)",
                              highlight=False)
                if isinstance(backend, LocalBackend):
                    for outcome in backend.stop_starting():
                        outcomes[outcome.trial] = outcome
            refresh()
    except KeyboardInterrupt:
        console.print("stopped at once: running trials keep only their last checkpoint", highlight=False)
        backend.close(force=True)
        statuses = refresh(final=True)
        return INTERRUPTED
    finally:
        if live is not None:
            live.stop()
        for number, handler in previous.items():
            signal.signal(number, handler)
    backend.close()
    statuses = refresh(final=True)
    (root / STOP_FILE).unlink(missing_ok=True)
    if live is None:
        console.print(progress_table(sweep, root, statuses, states(sweep, root)))
    console.print(f"summary: {root / 'summary.csv'}", highlight=False)
    failed = [n for n, s in statuses.items() if s in ("failed", "busy")]
    for name in failed:
        if name in outcomes and outcomes[name].message:
            console.print(f"{name}: {outcomes[name].status}: {outcomes[name].message}", highlight=False, soft_wrap=True)
    if failed:
        return 1
    return INTERRUPTED if stop.requested else 0


if __name__ == "__main__":
    sys.exit(main())
