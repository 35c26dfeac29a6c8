"""Clocks: the only source of time for exec tasks and codels (docs/architecture.md, "Time and the clock protocol").

An exec task never sleeps or reads the time by itself: it asks the clock the runtime handed
it. The realtime clock below waits on the wall clock with absolute deadlines, so periods do not
drift; the lockstep clock (driven by the twin) implements the same protocol.

What differs between realtime and lockstep execution is the clock's to say, never the host's
to test: whether a lossy port may drop a sample (:attr:`Clock.may_drop_samples`), whom an in
port tells of a change (:meth:`Clock.port_listener`), and what the clock must know of the
component before its tasks start (:meth:`Clock.attach`). The realtime clock answers trivially.
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Mapping, Protocol

__all__ = ["Clock", "RealtimeClock", "OutSamples"]


OutSamples = Callable[[], dict[str, tuple[int, bytes | None]]]
"""Out-port sequence numbers and last sample bytes by port name, as a lockstep report needs them."""


class Clock(Protocol):
    """What an exec task needs from time, and what its host asks of the clock's execution."""

    may_drop_samples: bool
    """Whether a lossy out port may drop a sample under congestion: in realtime the newest
    sample is what counts; in lockstep a reader waits for every sequence number."""

    def attach(self, periodic_tasks: list[str], ports: Mapping[str, object], out_samples: OutSamples) -> None:
        """Called by the host before its tasks start: the periodic tasks in declaration order,
        the ports, and where the out ports' sequence numbers and last samples are."""
        ...

    def port_listener(self) -> Callable[[], None] | None:
        """What an in port calls when it received its first sample or its writer came or went
        (None: nobody listens, and the port calls nothing)."""
        ...

    def now_s(self) -> float:
        """Current time in seconds on this clock's time line."""
        ...

    def wait_until(self, task: str, t_s: float) -> bool:
        """Block task ``task`` until ``now_s() >= t_s`` (and, in lockstep, until it is its
        turn); False when the clock was stopped meanwhile."""
        ...

    def cycle_done(self, task: str, t_s: float) -> None:
        """A task finished the cycle it started at ``t_s`` (lockstep uses it to advance)."""
        ...

    def stop(self) -> None:
        """Wake every waiter; later waits return False at once."""
        ...


class RealtimeClock:
    """The machine's monotonic clock (CLOCK_MONOTONIC), the same in every process of a machine,
    so that stamps from other processes compare with ours.

    Waiting sleeps until shortly before the deadline and then spins on the monotonic clock for
    the last fraction of a millisecond: Linux's sleep overshoots by 50–100 µs, which would eat
    most of the 0.5 ms lateness budget of a 5 ms task. The spin yields the GIL.
    """

    SPIN_S = 0.0003
    may_drop_samples = True

    def __init__(self) -> None:
        self._stopped = threading.Event()

    def attach(self, periodic_tasks: list[str], ports: Mapping[str, object], out_samples: OutSamples) -> None:
        pass

    def port_listener(self) -> None:
        return None

    def now_s(self) -> float:
        return time.monotonic()

    def wait_until(self, task: str, t_s: float) -> bool:
        while True:
            remaining = t_s - self.now_s()
            if remaining <= 0:
                return not self._stopped.is_set()
            if remaining > self.SPIN_S:
                if self._stopped.wait(remaining - self.SPIN_S):
                    return False
            elif self._stopped.is_set():
                return False
            else:
                time.sleep(0)  # let other threads of this process have the GIL while spinning

    def cycle_done(self, task: str, t_s: float) -> None:
        pass

    def stop(self) -> None:
        self._stopped.set()
