"""Child processes brought down: signals escalating, each with its grace period, then reaped.

One way for every place that stops processes it started: a step sends a signal to those still
running and gives them its grace period to exit; whatever still runs after the last step is
waited for (that step's signal is normally SIGKILL), so no zombie is left behind.
"""

from __future__ import annotations

import contextlib
import ctypes
import signal
import subprocess
import time
from typing import Iterable, Sequence

__all__ = ["stop_processes", "die_with_parent"]

Step = tuple[signal.Signals | None, float]
"""A signal (None: none, the processes are only given time) and the seconds they have to exit."""


def stop_processes(procs: Iterable[subprocess.Popen], steps: Sequence[Step]) -> None:
    """Bring ``procs`` down step by step (:data:`Step`), stopping early once none runs, then
    reap every one of them."""
    procs = list(procs)
    for sig, grace_s in steps:
        live = [p for p in procs if p.poll() is None]
        if not live:
            break
        if sig is not None:
            for p in live:
                p.send_signal(sig)
        _wait_for_exits(live, grace_s)
    for p in procs:
        p.wait()


def _wait_for_exits(procs: list[subprocess.Popen], grace_s: float) -> None:
    """Until all of ``procs`` have exited, or ``grace_s`` seconds have passed."""
    end = time.monotonic() + grace_s
    for p in procs:
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(max(0.0, end - time.monotonic()))


def die_with_parent(signum: int) -> None:
    """In a child, before exec: receive ``signum`` when the parent dies (Linux
    ``PR_SET_PDEATHSIG``; elsewhere, nothing)."""
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signum)
