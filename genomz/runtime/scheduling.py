"""Exec-task threads on Linux's realtime scheduler (SCHED_FIFO), when a deployment asks for it.

On a loaded machine a normal (CFS) thread woken at its deadline can wait behind other processes
for several milliseconds: start lateness, then overruns. A SCHED_FIFO thread preempts every
normal thread at once, and the kernel gives it no timer slack. Setting it needs root,
CAP_SYS_NICE or an RLIMIT_RTPRIO of at least the priority; refused, the task runs on the normal
scheduler and its state says why. The kernel's RT throttling (``sched_rt_runtime_us``, 95 % by
default) keeps a runaway codel from locking a core for good.
"""

from __future__ import annotations

import os

__all__ = ["MIN_PRIORITY", "MAX_PRIORITY", "NORMAL", "check_priority", "use_fifo"]

MIN_PRIORITY, MAX_PRIORITY = 1, 99
NORMAL = "other"
"""The scheduling of a task left on the normal scheduler (Linux's SCHED_OTHER)."""


def check_priority(priority: object) -> int | None:
    """``priority`` if it is None or an int in [1, 99]; else ValueError."""
    if priority is None:
        return None
    if isinstance(priority, bool) or not isinstance(priority, int) or not MIN_PRIORITY <= priority <= MAX_PRIORITY:
        raise ValueError(f"expected a SCHED_FIFO priority in [{MIN_PRIORITY}, {MAX_PRIORITY}], got {priority!r}")
    return priority


def use_fifo(priority: int | None) -> str:
    """Put the calling thread on SCHED_FIFO at ``priority`` (None: leave it). Returns what it
    runs on, for the state port: ``fifo:20``, ``other``, or ``other (fifo:20 refused: why)``."""
    if priority is None:
        return NORMAL
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # 0: the calling thread
    except OSError as e:
        return f"{NORMAL} (fifo:{priority} refused: {e.strerror or e})"
    return f"fifo:{priority}"
