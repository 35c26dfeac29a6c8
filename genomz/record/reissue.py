"""What ``genomz replay --requests`` does with the recorded requests: re-issue them without ever
commanding a live component.

The replay refuses to start into a namespace where a component it re-issues requests to is
alive (:func:`request_targets` names them; the replay checks their liveliness tokens). It does
not pose as those components itself (no token, no ``@interface``, no refusals): it would answer
its own requests, and its token would hide theirs (zenoh tells one token per key). While it
runs, every request to a component that came alive since (started after the check) is held,
and so are all later ones to it: before each send, the replay looks at a liveliness watch and
asks for the component's ``@interface`` (a host answers it from before it declares its token).
Requests to a standard service (``kill``, ``abort_activity``, ``connect_port``) are held unless
named (:func:`genomz.record.filters.request_held`).

Each request is a query on its exact key with the recorded input, its first reply awaited at
most REQUEST_TIMEOUT_S (an activity is started, not waited for); what became of it is a
:class:`RequestReport`, told as it happens and counted.
"""

from __future__ import annotations

import queue
import threading
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Callable, Iterable, Sequence

import zenoh

from genomz.excerpt import excerpt
from genomz.record.filters import channel_matches, request_held
from genomz.record.layout import KeyInfo, KeyKind, classify_key
from genomz.record.served import AliveWatch, served_ns
from genomz.transport import RELIABLE, interface_key, request_key
from genomz.types import decode, encode

__all__ = ["RequestReport", "RequestCounts", "Requester", "request_targets", "is_request", "HELD"]

REQUEST_TIMEOUT_S = 2.0
"""How long a re-issued request waits for its first reply."""
INTERFACE_PROBE_S = 0.5
"""How long the look for a target's ``@interface`` before each send waits for it (no queryable
there: it ends at once)."""
REPORTS_KEPT = 10_000
"""The reports a replay keeps (the last ones; a loop re-issues without end)."""
HELD = "held"
NO_ANSWER = "no answer"


@dataclass(frozen=True)
class RequestReport:
    """One recorded request: sent (``outcome``: ``done``, ``started``, ``error``, ``no answer``)
    or ``held``, and why (the exception for an error)."""

    at_s: float
    """When, in the recording's time since the replay's first message."""
    component: str
    """``ns/comp``, in the namespace replayed into."""
    service: str
    outcome: str
    why: str = ""

    def line(self) -> str:
        """``sent h2/demo.SetSpeed at 0.312 s: done``, ``held h2/demo.kill at 1.204 s: why``."""
        head = f"{self.component}.{self.service} at {self.at_s:.3f} s"
        if self.outcome == HELD:
            return f"held {head}: {self.why}"
        return f"sent {head}: {self.outcome}" + (f" ({self.why})" if self.why else "")

    def to_json(self) -> dict:
        return asdict(self)


@dataclass
class RequestCounts:
    sent: int = 0
    failed: int = 0
    """Sent, and answered with an exception."""
    unanswered: int = 0
    held: dict[str, int] = field(default_factory=dict)
    """Per reason, how many were held."""
    reports: deque[RequestReport] = field(default_factory=lambda: deque(maxlen=REPORTS_KEPT))

    def add(self, report: RequestReport) -> None:
        self.reports.append(report)
        if report.outcome == HELD:
            self.held[report.why] = self.held.get(report.why, 0) + 1
            return
        self.sent += 1
        self.failed += report.outcome == "error"
        self.unanswered += report.outcome == NO_ANSWER

    def summary(self) -> str:
        """``2 requests sent (1 answered, 1 no answer, 0 failed), 1 held: 1 a standard service (...)``."""
        held = sum(self.held.values())
        text = (f"{self.sent} requests sent ({self.sent - self.unanswered} answered, {self.unanswered} no answer, "
                f"{self.failed} failed), {held} held")
        return text + ("".join(f"; {n} {why}" for why, n in sorted(self.held.items())) if held else "")

    def to_json(self) -> dict:
        return {"requests": self.sent, "request_errors": self.failed, "requests_unanswered": self.unanswered,
                "requests_held": sum(self.held.values()), "requests_held_why": dict(self.held),
                "request_reports": [r.to_json() for r in self.reports]}


def is_request(data: bytes) -> bool:
    """Whether a recorded trace message is a request (not a reply)."""
    try:
        _, _, event = decode(data)
    except (ValueError, TypeError):
        return False
    return isinstance(event, dict) and event.get("event") == "request"


def request_targets(topics: Iterable[str], from_ns: str, to_ns: str, globs: Sequence[str],
                    include: Sequence[str]) -> set[tuple[str, str]]:
    """The components (``(ns, comp)`` in ``to_ns``) the replay may send requests to: those of the
    trace channels ``globs`` select whose requests are not held."""
    return {(served_ns(i.ns, from_ns, to_ns), i.component) for i in map(classify_key, topics)
            if i.kind is KeyKind.TRACE and channel_matches(i, from_ns, globs) and request_held(i, include) is None}


class Requester:
    """Re-issues recorded requests in order on its own thread, so a slow reply does not hold up
    the data; holds those to a component the ``watch`` saw come alive."""

    def __init__(self, session: zenoh.Session, watch: AliveWatch, from_ns: str, to_ns: str,
                 include: Sequence[str], counts: RequestCounts, told: Callable[[RequestReport], None]):
        self._session = session
        self._watch = watch
        self._from_ns, self._to_ns = from_ns, to_ns
        self._include = include
        self._counts = counts
        self._told = told
        self._came_alive: set[str] = set()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread: threading.Thread | None = None

    def submit(self, info: KeyInfo, data: bytes, at_s: float) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="replay-requests", daemon=True)
            self._thread.start()
        self._queue.put((info, data, at_s))

    def close(self) -> None:
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()

    def _run(self) -> None:
        for info, data, at_s in iter(self._queue.get, None):
            report = self._issue(info, data, at_s)
            self._counts.add(report)
            self._told(report)

    def _issue(self, info: KeyInfo, data: bytes, at_s: float) -> RequestReport:
        ns = served_ns(info.ns, self._from_ns, self._to_ns)
        target = f"{ns}/{info.component}"
        why = request_held(info, self._include) or self._alive_why(ns, info.component)
        if why is not None:
            return RequestReport(at_s, target, info.name, HELD, why)
        outcome, why = self._send(request_key(ns, info.component, info.name), data)
        return RequestReport(at_s, target, info.name, outcome, why)

    def _alive_why(self, ns: str, component: str) -> str | None:
        """Why not to send to a component alive now, or once alive during the replay."""
        target = f"{ns}/{component}"
        if target not in self._came_alive and (self._watch.is_alive(ns, component)
                                               or self._answers_interface(ns, component)):
            self._came_alive.add(target)
        if target in self._came_alive:
            return f"{target} came alive during the replay: a replay never commands a live component"
        return None

    def _answers_interface(self, ns: str, component: str) -> bool:
        replies = self._session.get(interface_key(ns, component), timeout=INTERFACE_PROBE_S)
        return any(r.ok is not None for r in replies)

    def _send(self, key: str, data: bytes) -> tuple[str, str]:
        """The recorded request as a query on ``key``: its first reply's outcome."""
        _, _, event = decode(data)
        inputs = event.get("input")
        payload = encode({"input": inputs if isinstance(inputs, dict) else {}})
        for reply in self._session.get(key, payload=payload, timeout=REQUEST_TIMEOUT_S,
                                       congestion_control=RELIABLE, express=True):
            ok = reply.ok
            if ok is not None:
                return _outcome(ok.payload.to_bytes())
        return NO_ANSWER, ""


_STATUS_OUTCOMES = {"done": "done", "sent": "started", "running": "started"}


def _outcome(data: bytes) -> tuple[str, str]:
    """``(outcome, why)`` of a first reply: done, started (an activity), or an error and its name."""
    try:
        reply = decode(data)
    except (ValueError, TypeError):
        return "error", "an undecodable reply"
    status = reply.get("status") if isinstance(reply, dict) else None
    if status == "error":
        exception = reply.get("exception")
        return "error", excerpt(exception.get("name") if isinstance(exception, dict) else exception)
    if status in _STATUS_OUTCOMES:
        return _STATUS_OUTCOMES[status], ""
    return "error", f"a reply of status {excerpt(status)}"
