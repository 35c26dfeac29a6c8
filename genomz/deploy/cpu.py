"""Where a deployment's processes run (``[cpus]``) and how much CPU they used while it ran."""

from __future__ import annotations

import os
import time
from pathlib import Path

from genomz.deploy.specs import Cores, Deployment

__all__ = ["CpuPlacement", "CpuAccount", "cpu_time_s"]


class CpuPlacement:
    """Which cores each process, the launcher and the recorder run on (``[cpus]``).

    The placement is the one the deployment gives for the number of cores this launcher may use
    (``sched_getaffinity``), its core numbers being indices among those; with none for that
    number, nothing is pinned. A process the placement does not name may use every core, even
    when the launcher, whose mask children inherit, is pinned. A process whose placement splits
    its threads starts on its ``others`` cores; its execution tasks move to their ``tasks``
    cores as they start (:class:`~genomz.runtime.task.ExecTask`)."""

    def __init__(self, d: Deployment, usable: list[int] | None = None):
        self.usable = sorted(os.sched_getaffinity(0)) if usable is None else usable
        self.counts = sorted(d.cpus)
        self.cores = {name: Cores(tuple(self.usable[i] for i in c.tasks), tuple(self.usable[i] for i in c.others))
                      for name, c in d.cpus.get(len(self.usable), {}).items()}

    def of(self, name: str) -> set[int]:
        """The cores ``name`` (a process, ``launcher`` or ``recorder``) starts on: all its
        threads, or those that are not execution tasks."""
        c = self.cores.get(name)
        return set(c.others) if c else set(self.usable)

    def tasks_of(self, name: str) -> list[int] | None:
        """The cores the execution tasks of process ``name`` move to; None: they stay where
        the process runs."""
        c = self.cores.get(name)
        return list(c.tasks) if c and c.split else None

    def pin_launcher(self) -> None:
        """Pin the calling thread, before it starts any other (they inherit its mask)."""
        if "launcher" in self.cores:
            os.sched_setaffinity(0, self.of("launcher"))

    def text(self) -> str | None:
        """The placement in words, or None when the deployment has none."""
        if not self.counts:
            return None
        if not self.cores:
            counts = ", ".join(map(str, self.counts))
            return f"cpus: nothing pinned ({len(self.usable)} usable cores; placements for {counts})"
        pins = ", ".join(f"{n} {_cores_text(c)}" for n, c in self.cores.items())
        return f"cpus (the placement for {len(self.usable)} cores): {pins}"

    def pinned(self) -> dict[str, list[int] | dict[str, list[int]]]:
        """The placement as ``launch.json`` keeps it: cores per name, or its tasks' and others'."""
        return {n: {"tasks": list(c.tasks), "others": list(c.others)} if c.split else list(c.tasks)
                for n, c in self.cores.items()}


def _cores_text(c: Cores) -> str:
    join = lambda cores: ",".join(map(str, cores))
    return f"{join(c.tasks)} (tasks; others {join(c.others)})" if c.split else join(c.tasks)


def cpu_time_s(pid: int) -> float | None:
    """User + system CPU time a live process has used so far, all its threads, s (Linux
    ``/proc``; None elsewhere, or once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


class CpuAccount:
    """CPU seconds each process used while the deployment ran: marked when the clock starts and
    when the run stops."""

    def __init__(self) -> None:
        self._marks: list[tuple[float, dict[str, tuple[int, float | None]]]] = []
        """(wall time, each process's (pid, CPU time)) when the clock started and when the run stopped."""

    def mark_start(self, pids: dict[str, int]) -> None:
        self._mark(pids)

    def mark_stop(self, pids: dict[str, int]) -> None:
        """The second mark, when there was a first (the clock started)."""
        if len(self._marks) == 1:
            self._mark(pids)

    def _mark(self, pids: dict[str, int]) -> None:
        self._marks.append((time.monotonic(), {n: (pid, cpu_time_s(pid)) for n, pid in pids.items()}))

    def while_running(self) -> dict | None:
        """CPU seconds each process used between the clock's start and the run's stop (None for
        a process restarted in between), and the wall time between the two."""
        if len(self._marks) != 2:
            return None
        (t0, start), (t1, end) = self._marks

        def used(name: str) -> float | None:
            (pid0, cpu0), (pid1, cpu1) = start.get(name, (None, None)), end[name]
            return round(cpu1 - cpu0, 3) if pid0 == pid1 and None not in (cpu0, cpu1) else None

        return {"wall_s": round(t1 - t0, 3), "cpu_s": {n: used(n) for n in end}}
