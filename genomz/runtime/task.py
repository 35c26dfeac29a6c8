"""Exec tasks: one thread each, running its activities on the clock the runtime hands it.

Periodic tasks wake at absolute deadlines ``k * period_s + phase_s`` of their clock. Overrun policy: a cycle that
ends past its next deadline counts one overrun, and every deadline already missed is skipped
(counted in ``skipped``): the task resumes on the period grid, never with a burst of catch-up
cycles. A task without a period runs a cycle whenever a request arrives, and again right away
while an activity is running (``pause::`` then means "wait for the next event").

A periodic task's permanent ``cycle`` codel, if declared, runs at every period before the
activities; an exception in it is logged (the first, then one in :data:`CYCLE_ERROR_LOG_EVERY`)
and the task goes on with its next period.

A task whose ``start`` codel fails is *failed*: it keeps its periods (a lockstep clock waits for
every periodic task, so a task that left its loop would freeze the deployment), runs no codel,
and ends every activity sent to it at once with ``genomz::codel_error {codel, what}``, so that
no caller waits for an answer that cannot come.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Callable

from genomz.model import Task
from genomz.runtime.activity import ActivityInstance, exception_reply
from genomz.runtime.clock import Clock
from genomz.runtime.codels import CodelCaller
from genomz.runtime.scheduling import NORMAL, NORMAL_SCHEDULING, TaskScheduling

__all__ = ["ExecTask", "LatenessHistogram"]

CYCLE_ERROR_LOG_EVERY = 1000


class LatenessHistogram:
    """Start lateness of cycles (seconds), in 10 µs bins up to 20 ms: O(1) per cycle."""

    BIN_S = 1e-5
    BINS = 2000

    def __init__(self) -> None:
        self.counts = [0] * (self.BINS + 1)
        self.n = 0
        self.max_s = 0.0

    def add(self, lateness_s: float) -> None:
        lateness_s = max(lateness_s, 0.0)
        self.counts[min(int(lateness_s / self.BIN_S), self.BINS)] += 1
        self.n += 1
        self.max_s = max(self.max_s, lateness_s)

    def quantile(self, q: float) -> float:
        """Upper edge of the bin holding quantile ``q`` (0 when empty)."""
        if not self.n:
            return 0.0
        target, acc = q * self.n, 0
        for i, c in enumerate(self.counts):
            acc += c
            if acc >= target:
                return min((i + 1) * self.BIN_S, self.max_s)
        return self.max_s


def first_deadline(now_s: float, period_s: float, phase_s: float) -> float:
    """The first point of the grid ``k * period_s + phase_s`` at or after ``now_s``."""
    k = math.ceil((now_s - phase_s) / period_s - 1e-9)
    return k * period_s + phase_s


def missed_periods(next_deadline_s: float, period_s: float, now_s: float) -> int:
    """How many periods a cycle that ended at ``now_s`` overran ``next_deadline_s`` by (0: none);
    the task skips them rather than run late."""
    return math.ceil((now_s - next_deadline_s) / period_s) if now_s > next_deadline_s else 0


class ExecTask:
    def __init__(self, decl: Task, clock: Clock, start: CodelCaller | None,
                 stop: CodelCaller | None, on_finished: Callable[[ActivityInstance], None],
                 on_error: Callable[[str], None], cycle: CodelCaller | None = None,
                 scheduling: TaskScheduling = NORMAL_SCHEDULING):
        """``scheduling``: how the task's thread is scheduled, applied by the thread itself."""
        self.decl = decl
        self.name = decl.name
        self.clock = clock
        self._start_codel = start
        self._stop_codel = stop
        self._cycle_codel = cycle
        self.cycle_errors = 0
        self._on_finished = on_finished
        self._on_error = on_error
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._pending: list[ActivityInstance] = []
        self.running: list[ActivityInstance] = []
        self._stopping = threading.Event()
        self.failed: dict | None = None
        """The error reply every activity gets once the start codel failed; None: it did not."""
        self._scheduling = scheduling
        self.scheduling = NORMAL
        """The scheduler the task's thread runs on (see :mod:`genomz.runtime.scheduling`)."""
        self._scheduled = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"task-{decl.name}", daemon=True)
        self.cycles = 0
        self.last_s = self.max_s = self.total_s = 0.0
        self.overruns = 0
        self.skipped = 0
        self.lateness = LatenessHistogram()

    # -- control-context side --------------------------------------------------------------
    def submit(self, instance: ActivityInstance) -> None:
        with self._lock:
            self._pending.append(instance)
        self._wake.set()

    def instances(self) -> list[ActivityInstance]:
        with self._lock:
            return self._pending + self.running

    def start(self) -> None:
        """Start the thread; return once it runs on its scheduler (so the first state is true)."""
        self._thread.start()
        self._scheduled.wait(1.0)

    def request_stop(self) -> None:
        """Make the task leave its loop (it then ends its activities and runs its stop codel)."""
        self._stopping.set()
        self._wake.set()

    def stop(self, timeout_s: float = 5.0) -> None:
        self.request_stop()
        self._thread.join(timeout_s)

    # -- the task thread -------------------------------------------------------------------
    def _run(self) -> None:
        self.scheduling, complaints = self._scheduling.apply(periodic=self.decl.period_s is not None)
        self._scheduled.set()
        for complaint in complaints:
            self._on_error(f"task {self.name}: {complaint}")
        if self._start_codel:
            error = self._call_permanent(self._start_codel)
            if error is not None:
                self.failed = exception_reply("genomz::codel_error", codel=self._start_codel.codel.name,
                                              what=f"the task's start codel failed ({error}): the task runs nothing")
        if self.decl.period_s is None:
            self._run_on_events()
        else:
            self._run_periodic(self.decl.period_s)
        self._end_all("kill")
        if self._stop_codel and self.failed is None:
            self._call_permanent(self._stop_codel)

    def _run_periodic(self, period_s: float) -> None:
        deadline = first_deadline(self.clock.now_s(), period_s, self.decl.phase_s)
        while not self._stopping.is_set():
            if not self.clock.wait_until(self.name, deadline):
                return
            started = self.clock.now_s()
            self.lateness.add(started - deadline)
            self.run_cycle(started)
            self.clock.cycle_done(self.name, deadline)
            deadline += period_s
            missed = missed_periods(deadline, period_s, self.clock.now_s())
            if missed:
                self.overruns += 1
                self.skipped += missed
                deadline += missed * period_s

    def _run_on_events(self) -> None:
        while not self._stopping.is_set():
            if not self.running:
                self._wake.wait()
            self._wake.clear()
            if self._stopping.is_set():
                return
            self.run_cycle(self.clock.now_s())

    def run_cycle(self, now_s: float) -> None:
        """One cycle at ``now_s``: the cycle codel, then the activities. The task's own thread
        calls it at each period (or event); a loop standing in for the thread and the clock,
        such as ``benchmarks/monolith.py``, may call it instead."""
        if self.failed is not None:
            self._refuse_pending(self.failed)
            return
        t0 = time.perf_counter()  # codel durations are diagnostics: wall time, whatever the clock
        if self._cycle_codel is not None:
            self._call_cycle(self._cycle_codel)
        self._admit_ready()
        for inst in list(self.running):
            if inst.step(now_s):
                self.running.remove(inst)
                self._on_finished(inst)
        self._admit_ready()  # one that waited for the activities just ended runs from next cycle
        dt = time.perf_counter() - t0
        self.cycles += 1
        self.last_s, self.max_s, self.total_s = dt, max(self.max_s, dt), self.total_s + dt

    def _admit_ready(self) -> None:
        if not self._pending:  # the common cycle: nothing submitted (a submit racing this is admitted next cycle)
            return
        with self._lock:
            ready = [a for a in self._pending if a.ready() or a.interrupted_by]
            self._pending = [a for a in self._pending if a not in ready]
        for a in ready:
            if a.interrupted_by:
                a.end_unstarted(exception_reply("genomz::interrupted", by=a.interrupted_by))
                self._on_finished(a)
            else:
                self.running.append(a)

    def _refuse_pending(self, reply: dict) -> None:
        """End every activity not yet started with ``reply``."""
        with self._lock:
            pending, self._pending = self._pending, []
        for a in pending:
            a.end_unstarted(reply)
            self._on_finished(a)

    def _end_all(self, by: str) -> None:
        """At shutdown: interrupt what runs, give stop codels a few cycles, end the rest."""
        self._refuse_pending(exception_reply("genomz::interrupted", by=by))
        for a in self.running:
            a.interrupt(by)
        for _ in range(100):
            if not self.running:
                return
            self.run_cycle(self.clock.now_s())
        for a in self.running:
            a.end_unstarted(exception_reply("genomz::interrupted", by=by))
            self._on_finished(a)
        self.running.clear()

    def _call_cycle(self, caller: CodelCaller) -> None:
        try:
            caller.call()
        except Exception as e:  # the task's loop goes on; the error is reported, not lost
            self.cycle_errors += 1
            if self.cycle_errors % CYCLE_ERROR_LOG_EVERY == 1:
                self._on_error(f"{caller.label}: {type(e).__name__}: {e} (error {self.cycle_errors})")

    def _call_permanent(self, caller: CodelCaller) -> str | None:
        """Run a start or stop codel: None, or what it raised (reported, not silently lost)."""
        try:
            caller.call()
            return None
        except Exception as e:
            error = f"{type(e).__name__}: {e}"
            self._on_error(f"{caller.label}: {error}")
            return error

    def stats(self) -> dict:
        with self._lock:
            running = [a.name for a in self.running]
        return {
            "name": self.name, "period_s": self.decl.period_s, "cycles": self.cycles,
            "last_s": self.last_s, "max_s": self.max_s,
            "mean_s": self.total_s / self.cycles if self.cycles else 0.0,
            "overruns": self.overruns, "skipped": self.skipped,
            "lateness_p50_s": self.lateness.quantile(0.5), "lateness_p99_s": self.lateness.quantile(0.99),
            "lateness_max_s": self.lateness.max_s, "running": running, "scheduling": self.scheduling,
        }
