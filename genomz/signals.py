"""Signals turned into calls from a thread of their own, never from inside a signal handler.

A Python signal handler runs in the main thread, between two bytecodes, wherever that thread
is: calling ``Event.set()`` from it takes the event's lock, and when the main thread was itself
inside that event's ``wait()`` holding the lock, it waits for itself forever. That hung a
component process told to stop by SIGTERM (the launcher killed: ``PR_SET_PDEATHSIG``), about
once in a full test run. Here the handler does nothing; the interpreter's C-level handler writes
the signal number to a pipe (``signal.set_wakeup_fd``), and a thread reading it makes the call.
"""

from __future__ import annotations

import os
import signal
import threading
from typing import Callable, Iterable

__all__ = ["forward_signals", "ignore"]


def ignore(*_: object) -> None:
    """A Python-level handler that does nothing: the signal still reaches the wake-up fd."""


def forward_signals(signums: Iterable[int], callback: Callable[[int], None]) -> Callable[[], None]:
    """Call ``callback(signum)`` from a daemon thread whenever one of ``signums`` arrives, until
    the returned function is called (from the main thread) to put the previous handlers back.
    Only one such forwarding may be active in a process at a time (one wake-up fd)."""
    signums = set(signums)
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    previous_fd = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    previous = {s: signal.signal(s, ignore) for s in signums}

    def relay() -> None:
        while True:
            try:
                data = os.read(read_fd, 64)
            except OSError:  # closed: forwarding is over
                return
            if not data:
                return
            for signum in data:
                if signum in signums:
                    callback(signum)

    thread = threading.Thread(target=relay, name="signals", daemon=True)
    thread.start()

    def restore() -> None:
        for s, handler in previous.items():
            signal.signal(s, handler)
        signal.set_wakeup_fd(previous_fd)
        os.close(write_fd)  # the relay reads end-of-file and leaves
        thread.join(1.0)
        os.close(read_fd)
    return restore
