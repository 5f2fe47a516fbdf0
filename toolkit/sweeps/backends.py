"""Where trials run: Ray (a local Ray started here, or a cluster) or a local pool of worker threads.

Both run the same ``run_trial`` and place trials by their ``threads``: a trial reserves that many CPUs
(Ray's ``num_cpus``; the local pool's own count), so the threads of the trials running at once never
exceed the CPUs given, and two trials never fight for one core.

- ``RayBackend``: ``address=None`` starts a local Ray with ``cpus`` CPUs (``ray.init(address="local")``),
  ``address="auto"`` or ``"HOST:PORT"`` joins a running cluster (every node needs this project installed
  in the same Python environment, and the sweep folder on a shared file system). Ray is the ``cluster``
  extra: ``pip install -e '.[cluster]'``.
- ``LocalBackend``: one thread per running trial (each waits on its ``toolkit.train`` subprocess), started
  first-fit in sweep order while CPUs are free.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from pathlib import Path
from typing import Protocol, Sequence

from toolkit.sweeps.spec import Trial
from toolkit.sweeps.trial import Outcome, run_trial

INSTALL_HINT = "Ray is not installed: pip install -e '.[cluster]' (or run the same grid with --backend local)"


def available_cpus() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def default_cpus() -> int:
    """The default CPU cap: all but one CPU (so the machine stays usable), at least one."""
    return max(1, available_cpus() - 1)


class Backend(Protocol):
    """Runs trials; ``wait`` returns the outcomes reported since the last call."""

    description: str

    def submit(self, trials: Sequence[Trial]) -> None: ...

    def wait(self, timeout: float) -> list[Outcome]: ...

    def pending(self) -> int: ...

    def close(self, force: bool = False) -> None: ...


class LocalBackend:
    """A pool of worker threads on this machine, ``cpus`` CPUs shared by the trials' ``threads``."""

    def __init__(self, cpus: int, sweep_out: Path, keep_replay: bool, cwd: str | None) -> None:
        if cpus < 1:
            raise ValueError(f"cpus: must be >= 1, got {cpus}")
        self.cpus, self.sweep_out, self.keep_replay, self.cwd = cpus, sweep_out, keep_replay, cwd
        self.description = f"local process pool, {cpus} CPU{'s' if cpus != 1 else ''}"
        self._queue: list[Trial] = []
        self._running: dict[str, tuple[threading.Thread, int]] = {}
        self._done: list[Outcome] = []
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopped = False

    def submit(self, trials: Sequence[Trial]) -> None:
        for trial in trials:
            if trial.settings.threads > self.cpus:
                raise ValueError(f"trial {trial.name}: threads {trial.settings.threads} > --cpus {self.cpus}")
        self._queue += list(trials)
        self._start_free()

    def stop_starting(self) -> list[Outcome]:
        """Start nothing more; the queued trials are reported as not started."""
        self._stopped = True
        skipped = [Outcome(t.name, "not started") for t in self._queue]
        self._queue.clear()
        return skipped

    def _free(self) -> int:
        return self.cpus - sum(threads for _, threads in self._running.values())

    def _start_free(self) -> None:
        if self._stopped:
            return
        for trial in list(self._queue):
            if trial.settings.threads <= self._free():
                self._queue.remove(trial)
                thread = threading.Thread(target=self._run, args=(trial,), name=f"trial {trial.name}", daemon=True)
                self._running[trial.name] = (thread, trial.settings.threads)
                thread.start()

    def _run(self, trial: Trial) -> None:
        try:
            outcome = run_trial(trial, str(self.sweep_out), self.keep_replay, self.cwd)
        except Exception as error:  # reported as a failed trial, never lost
            outcome = Outcome(trial.name, "failed", message=f"{type(error).__name__}: {error}")
        with self._lock:
            self._done.append(outcome)
        self._wake.set()

    def wait(self, timeout: float) -> list[Outcome]:
        self._wake.wait(timeout)
        self._wake.clear()
        with self._lock:
            done, self._done = self._done, []
        for outcome in done:
            self._running.pop(outcome.trial, None)
        self._start_free()
        return done

    def pending(self) -> int:
        return len(self._queue) + len(self._running)

    def close(self, force: bool = False) -> None:
        pass  # the worker threads end with their trials; a forced exit leaves them to launch.py's SIGTERM


class RayBackend:
    """Trials as Ray tasks, each reserving ``num_cpus = threads``."""

    def __init__(self, sweep_out: Path, keep_replay: bool, cwd: str | None, address: str | None = None,
                 cpus: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise SystemExit(INSTALL_HINT) from None
        self.ray = ray
        self.sweep_out, self.keep_replay, self.cwd = sweep_out, keep_replay, cwd
        if address is None:
            cpus = default_cpus() if cpus is None else cpus
            ray.init(address="local", num_cpus=cpus, include_dashboard=False, log_to_driver=False,
                     logging_level=logging.WARNING, configure_logging=True)
            self.description = f"local Ray, {cpus} CPU{'s' if cpus != 1 else ''}"
        else:
            try:
                ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
            except ConnectionError as error:
                raise SystemExit(f"--address {address}: cannot connect to a Ray cluster ({error})") from None
            self.description = f"Ray cluster at {address}, {int(ray.cluster_resources().get('CPU', 0))} CPUs"
        self._remote = ray.remote(run_trial)
        self._refs: dict[object, str] = {}

    def largest_node_cpus(self) -> int:
        """CPUs of the largest live node (a trial's threads must fit on one node)."""
        nodes = [n for n in self.ray.nodes() if n.get("Alive")]
        return int(max((n.get("Resources", {}).get("CPU", 0) for n in nodes), default=0))

    def submit(self, trials: Sequence[Trial]) -> None:
        largest = self.largest_node_cpus()
        for trial in trials:
            if trial.settings.threads > largest:
                raise ValueError(f"trial {trial.name}: threads {trial.settings.threads} > the largest Ray node's "
                                 f"{largest} CPUs (it would never be scheduled)")
        for trial in trials:
            ref = self._remote.options(num_cpus=trial.settings.threads, name=trial.name).remote(
                trial, str(self.sweep_out), self.keep_replay, self.cwd)
            self._refs[ref] = trial.name

    def wait(self, timeout: float) -> list[Outcome]:
        if not self._refs:
            time.sleep(timeout)
            return []
        ready, _ = self.ray.wait(list(self._refs), num_returns=len(self._refs), timeout=timeout)
        outcomes = []
        for ref in ready:
            name = self._refs.pop(ref)
            try:
                outcomes.append(self.ray.get(ref))
            except Exception as error:  # a worker or node lost after its retries
                outcomes.append(Outcome(name, "failed", message=f"{type(error).__name__}: {error}"))
        return outcomes

    def pending(self) -> int:
        return len(self._refs)

    def close(self, force: bool = False) -> None:
        if force:
            for ref in list(self._refs):
                self.ray.cancel(ref, force=True)
        self.ray.shutdown()
