"""``python -m toolkit.sweeps.launch PARENT_PID -- COMMAND...``: run COMMAND, tied to the process PARENT_PID.

The trial runner (a Ray task or a thread of the local backend) starts every ``toolkit.train`` through this
small supervisor, a single-threaded process that:

- forwards the first SIGINT or SIGTERM it gets to COMMAND, and only the first: ``toolkit.train`` saves
  ``latest/`` on either, and a second signal would interrupt that save;
- gets SIGTERM when the runner dies (Linux ``prctl(PR_SET_PDEATHSIG)``; the kernel may send it once per
  thread of the runner as it exits, hence forwarding once), so a trial whose runner is killed (a killed
  sweep, a lost Ray worker) saves its state and stops instead of training on unwatched; COMMAND itself
  gets SIGTERM if this supervisor dies;
- starts COMMAND with SIGINT/SIGTERM at their defaults and unblocked (a Ray worker blocks SIGINT, and a
  blocked or ignored signal stays so across ``exec``);
- exits with COMMAND's status (128 + N if a signal N ended it), or 75 without starting it if the runner is
  already gone.

Inherited file descriptors (the trial's lock) stay open in COMMAND.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from typing import Any

PR_SET_PDEATHSIG = 1
PARENT_GONE = 75  # EX_TEMPFAIL
STOPS = frozenset({signal.SIGINT, signal.SIGTERM})


def _die_with_parent() -> None:
    """Ask the kernel for SIGTERM when the parent dies (Linux only; elsewhere a no-op)."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)


def main(argv: list[str]) -> int:
    if len(argv) < 3 or argv[1] != "--" or not argv[0].isdigit():
        print("usage: python -m toolkit.sweeps.launch PARENT_PID -- COMMAND...", file=sys.stderr)
        return 2
    parent, command = int(argv[0]), argv[2:]
    state: dict[str, Any] = {"child": None, "received": None, "sent": False}

    def forward() -> None:
        if state["child"] is not None and state["received"] is not None and not state["sent"]:
            state["sent"] = True
            try:
                state["child"].send_signal(state["received"])
            except ProcessLookupError:
                pass

    def on_stop(signum: int, frame: Any) -> None:
        state["received"] = state["received"] or signum
        forward()

    for number in STOPS:
        signal.signal(number, on_stop)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOPS)  # before the fork: the child inherits the mask
    _die_with_parent()
    if os.getppid() != parent:  # the runner died before the request was in place
        return PARENT_GONE
    # this process has one thread, so preexec_fn is safe; caught signals are reset to default by exec
    child = subprocess.Popen(command, close_fds=False, preexec_fn=_die_with_parent)
    signal.pthread_sigmask(signal.SIG_BLOCK, STOPS)
    state["child"] = child
    forward()  # a signal that came while the child was starting
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOPS)
    code = child.wait()
    return 128 - code if code < 0 else code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
