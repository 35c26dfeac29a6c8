"""Activities by id: those under way, then their final replies, and the result queries held.

The control context gives each activity a fresh id ("sent"). Final replies are kept by id for
:data:`RESULT_RETENTION_S`, at most :data:`MAX_RESULTS` of them, so that any client, including
one that was not there when the request was made, can fetch them on ``rq/@result/<id>``; a
query with ``wait=S`` is held until the activity ends or ``S`` passed.
"""

from __future__ import annotations

import re
import threading
import time
from typing import Callable

import zenoh

from genomz.runtime.activity import ActivityInstance, exception_reply
from genomz.excerpt import excerpt
from genomz.types import encode

__all__ = ["ResultStore", "send_reply"]

RESULT_RETENTION_S = 600.0
"""How long a finished activity's reply stays retrievable by id."""
MAX_RESULTS = 10_000
"""At most this many finished activities' replies are kept, the oldest finished evicted first:
a bound on memory (about 5 MB for the demo's one-float outputs) that ten minutes of normal use
never reaches."""
MAX_RESULT_WAIT_S = 60.0
"""The longest a result query may ask to be held (``wait=S``); clients ask for a few seconds."""
HELD_ANSWER_LEAD_S = 0.5
"""A held query is answered by the host's housekeeping, which comes every 0.5 s (later on a
loaded machine): it is held for its wait less this much (half its wait at most), so that the
answer leaves by the end of the wait rather than up to a period after it."""
MAX_HELD_RESULT_QUERIES = 1000
"""At most this many result queries are held at once; beyond, they are answered at once."""
_ID_TEXT = re.compile(r"-?[0-9]{1,19}")
"""An integer as a result key's last chunk may hold one; ids themselves are positive."""
_ID_END = 2**63


def send_reply(query: zenoh.Query, reply: dict) -> None:
    """Answer ``query`` with ``reply`` and let it go."""
    try:
        query.reply(query.key_expr, encode(reply), express=True)  # reliable by default; unbatched
    finally:
        query.drop()


class ResultStore:
    """The activities of one component by id, from the id given to the reply evicted.

    ``now_s`` is the component's clock, for the status of activities under way.
    """

    def __init__(self, now_s: Callable[[], float]):
        self._now_s = now_s
        self._lock = threading.RLock()
        self._last_id = 0
        """The last activity id given; ids count up from 1."""
        self._instances: dict[int, ActivityInstance] = {}
        """Activities not yet finished (and, for a moment, those just finished)."""
        self._results: dict[int, tuple[float, dict]] = {}
        """Finished activities' final replies by id, with their monotonic finishing time, in
        finishing order."""
        self._waiters: dict[int, list[tuple[zenoh.Query, float]]] = {}

    def start(self, make: Callable[[int], ActivityInstance]) -> ActivityInstance:
        """The activity ``make`` builds for a fresh id, kept under that id (``make`` runs under
        the store's lock: no other activity starts meanwhile)."""
        with self._lock:
            self._last_id = rq_id = self._last_id + 1
            inst = self._instances[rq_id] = make(rq_id)
        return inst

    def get(self, rq_id: int) -> tuple[ActivityInstance | None, bool]:
        """The activity under way with this id, if any, and whether a final reply is kept for it."""
        with self._lock:
            return self._instances.get(rq_id), rq_id in self._results

    def active(self) -> list[ActivityInstance]:
        with self._lock:
            return [a for a in self._instances.values() if not a.finished.is_set()]

    def answer(self, query: zenoh.Query, rq_id_text: str) -> bool:
        """Reply with an activity's status; True when the query is held for later."""
        rq_id = _activity_id(rq_id_text)
        if rq_id is None:
            send_reply(query, exception_reply("genomz::bad_input", field="id",
                                              reason=f"expected an integer of 64 bits, got {excerpt(rq_id_text)!r}"))
            return False
        wait_s = _held_for_s(query.parameters.get("wait"))
        if wait_s is None:
            send_reply(query, exception_reply("genomz::bad_input", field="wait",
                                              reason=f"expected seconds in [0, {MAX_RESULT_WAIT_S:g}]"))
            return False
        with self._lock:
            inst = self._instances.get(rq_id)
            if inst is not None and not inst.finished.is_set() and wait_s > 0 and self._may_hold():
                held_s = max(wait_s - HELD_ANSWER_LEAD_S, wait_s / 2)
                self._waiters.setdefault(rq_id, []).append((query, time.monotonic() + held_s))
                return True
        send_reply(query, self.status(rq_id))
        return False

    def _may_hold(self) -> bool:
        """Whether one more result query may be held (the caller holds the lock)."""
        return sum(map(len, self._waiters.values())) < MAX_HELD_RESULT_QUERIES

    def status(self, rq_id: int) -> dict:
        with self._lock:
            inst = self._instances.get(rq_id)
            kept = self._results.get(rq_id)
        if inst is not None:
            return inst.status_reply(self._now_s())
        return kept[1] if kept is not None else self.unknown(rq_id)

    def unknown(self, rq_id: int) -> dict:
        """``unknown_activity``, saying whether the id was given and its result since evicted, or
        never given: ids count up from 1, and only finished activities' results are evicted."""
        with self._lock:
            last_id = self._last_id
        evicted = 0 < rq_id <= last_id
        reason = (f"evicted (results are kept {RESULT_RETENTION_S:g} s, at most {MAX_RESULTS})" if evicted
                  else f"never given (ids go from 1 to {last_id} so far)")
        return exception_reply("genomz::unknown_activity", id=rq_id, evicted=evicted, reason=reason)

    def finish(self, inst: ActivityInstance) -> tuple[dict, list[zenoh.Query]]:
        """Keep the final reply alone (not the instance) by id, in finishing order. Returns it
        with the queries held for it, for the caller to answer."""
        reply = inst.status_reply(self._now_s())
        with self._lock:
            self._results[inst.id] = (time.monotonic(), reply)
            self._instances.pop(inst.id, None)
            if len(self._results) > MAX_RESULTS:
                self._evict_oldest()
            waiters = self._waiters.pop(inst.id, [])
        return reply, [query for query, _ in waiters]

    def _evict_oldest(self) -> None:
        """Forget the reply that finished first (the caller holds the lock)."""
        del self._results[next(iter(self._results))]

    def release_all(self) -> None:
        """Answer every held query now (the component stops)."""
        with self._lock:
            waiters, self._waiters = self._waiters, {}
        for rq_id, queries in waiters.items():
            reply = self.status(rq_id)
            for query, _ in queries:
                send_reply(query, reply)

    def expire(self) -> None:
        """Answer the held queries whose wait is over, and forget the replies kept longer than
        RESULT_RETENTION_S (the oldest come first)."""
        now = time.monotonic()
        expired = []
        with self._lock:
            for rq_id, queries in list(self._waiters.items()):
                keep = [(q, t) for q, t in queries if t > now]
                expired += [(rq_id, q) for q, t in queries if t <= now]
                if keep:
                    self._waiters[rq_id] = keep
                else:
                    del self._waiters[rq_id]
        for rq_id, q in expired:
            send_reply(q, self.status(rq_id))
        oldest_kept_s = time.monotonic() - RESULT_RETENTION_S
        with self._lock:
            while self._results and next(iter(self._results.values()))[0] < oldest_kept_s:
                self._evict_oldest()


def _activity_id(text: str) -> int | None:
    """The id of a result key (a signed integer of 64 bits at most), or None."""
    if not _ID_TEXT.fullmatch(text):
        return None
    rq_id = int(text)
    return rq_id if -_ID_END <= rq_id < _ID_END else None


def _held_for_s(text: str | None) -> float | None:
    """A result query's ``wait=S`` as seconds in [0, MAX_RESULT_WAIT_S] (0 when absent), or
    None when it is not such a number (NaN and infinities included)."""
    if not text:
        return 0.0
    try:
        wait_s = float(text)
    except ValueError:
        return None
    return wait_s if 0.0 <= wait_s <= MAX_RESULT_WAIT_S else None
