"""Exec-task threads on Linux's realtime scheduler (SCHED_FIFO), and the CPUs kept awake, when a
deployment asks for them.

On a loaded machine a normal (CFS) thread woken at its deadline can wait behind other processes
for several milliseconds: start lateness, then overruns. A SCHED_FIFO thread preempts every
normal thread at once, and the kernel gives it no timer slack. Setting it needs root,
CAP_SYS_NICE or an RLIMIT_RTPRIO of at least the priority; refused, the task runs on the normal
scheduler and its state says why. The kernel's RT throttling (``sched_rt_runtime_us``, 95 % by
default) keeps a runaway codel from locking a core for good.

An idle CPU sleeps in an idle state, and waking it takes time: in a virtual machine, whose idle
CPU is halted and handed back to the host, tens of microseconds for every wake-up, paid again
in cold caches. A lockstep deployment wakes every process at every tick, so much of it is
wake-ups. ``CpuLatencyRequest`` is Linux's CPU latency QoS (``/dev/cpu_dma_latency``, as
cyclictest uses it): while held, no CPU enters an idle state slower to leave than the bound,
and 0 keeps them polling. The kernel drops the request when the file is closed, the holder's
death included. Opening it needs root; refused, nothing changes and the request says why.

The host does not know how its tasks are scheduled: whoever hosts it (the process entry point
:mod:`genomz.process`, ``genomz run``) hands it a :class:`TaskScheduling`, which each exec task
applies to its own thread as it starts.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass

__all__ = ["MIN_PRIORITY", "MAX_PRIORITY", "NORMAL", "CPU_LATENCY_DEVICE", "CpuLatencyRequest",
           "NORMAL_SCHEDULING", "TaskScheduling", "check_priority", "pin_thread", "use_fifo"]

MIN_PRIORITY, MAX_PRIORITY = 1, 99
NORMAL = "other"
"""The scheduling of a task left on the normal scheduler (Linux's SCHED_OTHER)."""
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"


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


def pin_thread(cores: list[int] | None) -> str | None:
    """Run the calling thread on ``cores`` only (None: leave it where it is). Returns None, or
    why the kernel refused."""
    if cores is None:
        return None
    try:
        os.sched_setaffinity(0, cores)  # 0: the calling thread (Linux)
    except (OSError, ValueError) as e:
        return f"cores {','.join(map(str, cores))} refused: {getattr(e, 'strerror', None) or e}"
    return None


@dataclass(frozen=True)
class TaskScheduling:
    """How exec-task threads run: the periodic ones on SCHED_FIFO at ``priority`` (None: the
    normal scheduler), every one on the cores ``cpus`` (None: the process's)."""

    priority: int | None = None
    cpus: list[int] | None = None

    def __post_init__(self) -> None:
        check_priority(self.priority)

    def apply(self, periodic: bool) -> tuple[str, list[str]]:
        """Schedule the calling thread, a periodic task's or not. Returns what it runs on (as
        :func:`use_fifo` says it) and what the kernel refused, in words."""
        refused = pin_thread(self.cpus)
        priority = self.priority if periodic else None
        scheduling = use_fifo(priority)
        complaints = [refused] if refused else []
        if priority is not None and scheduling.startswith(NORMAL):  # asked for, refused
            complaints.append(scheduling)
        return scheduling, complaints


NORMAL_SCHEDULING = TaskScheduling()
"""Every task on the normal scheduler, on the process's cores."""


class CpuLatencyRequest:
    """Hold every CPU's wake-up latency at most ``latency_us`` (µs) until ``close()``.

    ``held`` says whether the kernel took the request; ``text`` says it in words, with the
    reason when refused (no such device, not root)."""

    def __init__(self, latency_us: int, device: str = CPU_LATENCY_DEVICE):
        self.latency_us = latency_us
        self.device = device
        self._fd: int | None = None
        try:
            fd = os.open(device, os.O_WRONLY)
        except OSError as e:
            self.text = f"not held ({device}: {e.strerror or e})"
            return
        try:
            os.write(fd, struct.pack("i", latency_us))  # the device takes a native 32-bit int
        except OSError as e:
            os.close(fd)
            self.text = f"not held ({device}: {e.strerror or e})"
            return
        self._fd = fd
        self.text = f"held at {latency_us} µs ({device})"

    @property
    def held(self) -> bool:
        return self._fd is not None

    def close(self) -> None:
        """Give the request back (the CPUs may sleep deeply again)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "CpuLatencyRequest":
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
