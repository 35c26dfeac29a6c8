"""Command freshness for watchdogs: a command is fresh while a new sample of it came recently.

"New" is a sequence number not seen before; "recently" is measured on the *reader's* clock
(the time it first saw that sample), so that the watchdog does not depend on the writer's
clock: processes hosted in realtime have clocks with different origins, and a writer that
died an hour ago still leaves its last sample readable. The first sample a reader ever sees is
of unknown age and is never fresh: the next one is (one period of delay at start-up, and a
dead writer's last command is never obeyed).

Readers keep two ids fields per command port, ``<port>_seq`` and ``<port>_seen_s``, and update
them every period with :func:`observe`.

An actuator obeys a command only while it is fresh *and* its writer is alive
(:func:`is_obeyed`): a commander whose process dies is known by its liveliness token in about
10 ms, where freshness takes the whole watchdog period; the watchdog stays for a commander that
is alive but silent.
"""

from __future__ import annotations

NEVER_SEQ = -1
"""``<port>_seq`` before any sample was seen."""
NEVER_S = -1.0e9
"""``<port>_seen_s`` while no fresh sample was seen (finite: ids floats are)."""
EPS_S = 1e-9


def observe(sample, seq: int, seen_s: float, now_s: float) -> tuple[int, float]:
    """The new ``(seq, seen_s)`` after reading ``sample`` (a port Sample or None) at ``now_s``."""
    if sample is None or sample.seq == seq:
        return seq, seen_s
    if seq == NEVER_SEQ:
        return sample.seq, NEVER_S
    return sample.seq, now_s


def is_fresh(seen_s: float, now_s: float, timeout_s: float) -> bool:
    """True while less than ``timeout_s`` passed since a new sample was seen."""
    return now_s - seen_s < timeout_s - EPS_S


def is_obeyed(port, seen_s: float, now_s: float, watchdog_s: float) -> bool:
    """Whether an actuator follows command port ``port`` (a codel's port view) this period:
    its writer alive and a new sample seen less than ``watchdog_s`` ago."""
    return port.writer_alive() and is_fresh(seen_s, now_s, watchdog_s)
