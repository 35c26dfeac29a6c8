"""One running activity: its GenoM state machine, stepped by its exec task.

Each period, :meth:`ActivityInstance.step` runs the codel of the current state; the codel's
answer decides what follows: ``"s"`` runs state ``s`` in the same period, ``"pause::s"`` stops
here and resumes at ``s`` next period, ``"ether"`` ends successfully. An interrupted activity
goes to its ``stop`` state if it has one (and ends when that reaches ``ether``), else ends at
once; either way it ends with ``genomz::interrupted {by}``. A codel that raises
:class:`~genomz.model.Throw` ends the activity with that exception; any other error ends it
with ``genomz::codel_error`` and the component carries on.
"""

from __future__ import annotations

import threading
from typing import Any, Callable, Mapping

from genomz.model import ETHER, PAUSE, START, STOP, Activity, Throw
from genomz.runtime.codels import CodelCaller
from genomz.types import Struct, ValidationError

__all__ = ["ActivityInstance", "exception_reply", "done_reply", "MAX_TRANSITIONS_PER_CYCLE"]

MAX_TRANSITIONS_PER_CYCLE = 1000
"""A codel chain that runs this many states in one period without pausing is a bug."""


def exception_reply(name: str, **detail: Any) -> dict:
    return {"status": "error", "exception": {"name": name, "detail": detail}}


def done_reply(output: Mapping[str, Any]) -> dict:
    return {"status": "done", "output": dict(output)}


class ActivityInstance:
    """An activity request being carried out."""

    def __init__(self, rq_id: int, service: Activity, input: Mapping[str, Any],
                 callers: Mapping[str, CodelCaller], qualify: Callable[[Throw], dict],
                 now_s: float, outputs: Struct):
        self.id = rq_id
        self.service = service
        self.input = dict(input)
        self._outputs = outputs
        """The service's output struct: its defaults start the output, its check ends it."""
        self.output: dict[str, Any] = outputs.fresh_default()
        self.local: dict[str, Any] = {n: f.initial() for n, f in service.locals.items()}
        self.state = START
        self.status = "sent"
        self.reply: dict | None = None
        self.sent_s = now_s
        self.started_s: float | None = None
        self.interrupted_by: str | None = None
        self.waiting_for: set["ActivityInstance"] = set()
        self.finished = threading.Event()
        self._callers = callers
        self._qualify = qualify
        self._stopping = False

    @property
    def name(self) -> str:
        return self.service.name

    def interrupt(self, by: str) -> None:
        """Ask the activity to stop at its next step (no effect once it ended)."""
        if self.interrupted_by is None:
            self.interrupted_by = by

    def ready(self) -> bool:
        """True once every activity this one interrupted has ended."""
        return all(a.finished.is_set() for a in self.waiting_for)

    def step(self, now_s: float) -> bool:
        """Run one period; True when the activity ended."""
        if self.status == "sent":
            if self.interrupted_by is not None:  # never ran: nothing to clean up
                return self._end(self._interrupted())
            self.status, self.started_s = "running", now_s
        if self.interrupted_by is not None and not self._stopping:
            self._stopping = True
            if self.service.codel_for(STOP) is None:
                return self._end(self._interrupted())
            self.state = STOP
        for _ in range(MAX_TRANSITIONS_PER_CYCLE):
            outcome, paused = self._run_state()
            if outcome is not None:
                return self._end(outcome)
            if paused:
                return False
        return self._end(exception_reply("genomz::codel_error", codel=self.state,
                                         what=f"{MAX_TRANSITIONS_PER_CYCLE} transitions without a pause"))

    def _run_state(self) -> tuple[dict | None, bool]:
        """Run the current state's codel: (the final reply if the activity ended, paused?)."""
        caller = self._callers[self.state]
        try:
            result = caller.call(self.input, self.output, self.local)
        except Throw as t:
            return self._qualify(t), False
        except Exception as e:  # a codel bug ends its activity, never the task
            return exception_reply("genomz::codel_error", codel=caller.codel.name,
                                   what=f"{type(e).__name__}: {e}"), False
        if result not in caller.codel.yields:
            return exception_reply("genomz::codel_error", codel=caller.codel.name,
                                   what=f"yielded {result!r}, not one of {', '.join(caller.codel.yields)}"), False
        if result == ETHER:
            return (self._interrupted() if self._stopping else self._finish_output()), False
        if result.startswith(PAUSE):
            self.state = result[len(PAUSE):]
            return None, True
        self.state = result
        return None, False

    def _finish_output(self) -> dict:
        try:
            return done_reply(self._outputs.validate(self.output, "output"))
        except ValidationError as e:
            return exception_reply("genomz::codel_error", codel=self.state, what=str(e))

    def _interrupted(self) -> dict:
        return exception_reply("genomz::interrupted", by=self.interrupted_by or "")

    def _end(self, reply: dict) -> bool:
        self.reply = reply
        self.status = "done" if reply["status"] == "done" else "error"
        self.state = ETHER
        self.finished.set()
        return True

    def end_unstarted(self, reply: dict) -> None:
        """End an activity that never ran (interrupted or aborted while waiting to start)."""
        self._end(reply)

    def status_reply(self, now_s: float) -> dict:
        if self.reply is not None:
            return dict(self.reply, id=self.id)
        elapsed = now_s - (self.started_s if self.started_s is not None else self.sent_s)
        return {"status": self.status, "id": self.id, "state": self.state, "elapsed_s": elapsed}
