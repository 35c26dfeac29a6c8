"""The lockstep's master: publishes the ticks once every participant due reported the last one.

The protocol it runs is described in :mod:`genomz.runtime.lockstep`; the messages it sends and
takes are :mod:`genomz.runtime.lockstep.wire`'s.
"""
from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Callable, Mapping, Protocol

import zenoh

from genomz.runtime.lockstep.auth import TICK_SCOPE, is_tag_of, tag
from genomz.runtime.lockstep.link import MasterLink
from genomz.runtime.lockstep.wire import CENSUS_TICK, done_key, parsed_report, tick_datagrams, tick_message
from genomz.runtime.sink import Sink
from genomz.transport import RELIABLE, alive_key, clock_key
from genomz.types import decode

__all__ = ["ClockMaster", "TickObserver", "MAX_SKIP_S", "STUCK_AFTER_S"]

STUCK_AFTER_S = 30.0
"""Wall time a tick may go without a report before the master gives up."""
MAX_SKIP_S = 0.1
"""Simulated time a participant may go without a tick, whatever it says it needs: a report saying
its next task is due later (forged, say) starves it of ticks no longer than this."""
DUE_SLACK_S = 1e-6
"""A task's deadline is a sum of periods: the tick it is due at is found with this slack, early
rather than late (a tick too early is reported at once; one too late would make the task late)."""


class TickObserver(Protocol):
    """What a :class:`ClockMaster` tells whoever watches its ticks (a benchmark stamping them): each
    call is made once, from the master's threads, and must return at once."""

    def on_tick_start(self, tick: int) -> None:
        """The master begins ``tick`` (every participant reported the one before)."""

    def on_tick_sending(self, tick: int) -> None:
        """``tick`` is packed and about to go out for the first time."""

    def on_report(self, tick: int, comp: str) -> None:
        """``comp``'s report of ``tick`` arrived (its first copy; from the receiving thread, under the
        master's lock: before the master can begin the next tick)."""


class ClockMaster:
    """Publishes ticks at ``rate_hz`` of simulated time once all participants reported.

    ``participants`` are component names; ticking starts when all are alive. ``pace``
    bounds the speed: None runs as fast as the CPUs allow, 1.0 at real time. ``link``: an
    address (:func:`genomz.runtime.lockstep.link.new_link_address`) where participants of this
    machine given it exchange ticks and reports over Unix datagrams; the others use Zenoh.
    ``tap``: where the ticks are recorded (a :class:`~genomz.runtime.sink.Sink`). ``stuck_after_s``: how long
    a tick may wait without a single report before the master gives up (:attr:`stuck`).
    ``observer``: told when each tick begins, goes out, and each report arrives (:class:`TickObserver`;
    :attr:`observer` may also be set while it ticks). ``key``: the run's key
    (:mod:`genomz.runtime.lockstep.auth`): ticks go out tagged with it, and reports without its tag
    are dropped and counted (:attr:`refused`); None takes every report (participants all trusted).
    """

    RESEND_AFTER_S = 0.5

    def __init__(self, session: zenoh.Session, ns: str, participants: list[str], rate_hz: float,
                 pace: float | None = None, log: Callable[[str], None] | None = None,
                 link: str | None = None, tap: Sink | None = None, stuck_after_s: float = STUCK_AFTER_S,
                 observer: TickObserver | None = None, key: bytes | None = None):
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        if not stuck_after_s > 0:
            raise ValueError(f"stuck_after_s must be > 0, got {stuck_after_s}")
        self._session = session
        self._ns = ns
        self.participants = sorted(participants)
        self._members = frozenset(participants)
        """Everyone who may take part: a participant lost and back is one of them."""
        self.stuck_after_s = stuck_after_s
        self.stuck: str | None = None
        """Why the master gave up (``tick N stuck 30 s waiting for NAME``), or None."""
        self.period_s = 1.0 / rate_hz
        self._pace = pace
        self._key = key
        self._refused_reports = 0
        self._log = log or (lambda msg: None)
        self._cond = threading.Condition()
        self._reports: dict[int, dict[str, tuple[dict, dict, float | None]]] = {}
        """tick -> component -> its report: seqs, samples, when its next task is due."""
        self._seqs: dict[str, int] = {}
        self._latest: dict[str, tuple[int, bytes]] = {}
        """``COMP/PORT`` -> the tick whose report brought its last sample, and that sample: a
        participant on the link gets, with a tick, the samples reported since the last tick it took."""
        self._due: dict[str, int] = {}
        """The tick each participant is next due at (the first at which a task of it runs), from
        its last report; absent: at every tick."""
        self._last_taken: dict[str, int] = {}
        """The last tick sent to each participant."""
        self._awaited: frozenset[str] = frozenset()
        """The participants whose reports the tick under way waits for: those due at it."""
        self.tick = 0
        self._stop = threading.Event()
        self._running = threading.Event()
        self._budget: int | None = None
        self.history: deque[float] = deque(maxlen=1000)
        """Wall-clock durations of the last ticks, seconds."""
        self._clock_key = clock_key(ns)
        self._pub = session.declare_publisher(self._clock_key, congestion_control=RELIABLE, express=True)
        self._sub = session.declare_subscriber(done_key(ns), self._on_done)
        self._slowest_first: list[str] = []
        """The participants in the reverse order of their reports of the last tick."""
        self._outstanding: tuple[int, dict, dict[int | None, list[bytes]], dict[str, list[bytes]]] | None = None
        """The tick published and not yet reported by all awaited, its body, its link datagrams by
        the last tick their receivers took, and those each participant was sent (for late hellos
        and resends)."""
        self._link = MasterLink(link, self._on_link_message, key) if link else None
        self._tap = tap
        self.observer = observer
        self.lost: list[str] = []
        """Participants dropped because their liveliness token went away while ticking (and
        not back)."""
        self.rejoined: list[str] = []
        """Participants taken back when their token came back, once per return."""
        self._ticking = False
        self._alive_sub = session.liveliness().declare_subscriber(alive_key(ns, "*"), self._on_alive)
        self._thread = threading.Thread(target=self._run, name="clock-master", daemon=True)

    def start(self, ticks: int | None = None) -> "ClockMaster":
        """Start ticking (``ticks``: stop after that many; None: until :meth:`stop`)."""
        self._budget = ticks
        self._running.set()
        self._thread.start()
        return self

    def pause(self) -> None:
        self._running.clear()

    def resume(self, ticks: int | None = None) -> None:
        """Go on (for ``ticks`` more ticks only, when given)."""
        with self._cond:
            self._budget = None if ticks is None else self.tick + ticks
        self._running.set()

    def wait_tick(self, tick: int, timeout_s: float | None = None) -> bool:
        """Block until tick ``tick`` was reported by everyone."""
        with self._cond:
            return self._cond.wait_for(lambda: self.tick > tick or self._stop.is_set(), timeout_s)

    def stop(self) -> None:
        self._stop.set()
        self._running.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(5)
        if self._link:
            self._link.close()
        self._alive_sub.undeclare()
        self._sub.undeclare()
        self._pub.undeclare()

    @property
    def t_s(self) -> float:
        return self.tick * self.period_s

    @property
    def refused(self) -> int:
        """Reports and hellos dropped as forged: through Zenoh without the run's tag, on the link
        unsealed or from another socket than their participant's (:class:`MasterLink`)."""
        return self._refused_reports + (self._link.refused if self._link else 0)

    def _wait_participants(self) -> bool:
        """Wait for every participant's liveliness token; False once stopped, or when none more
        came for :attr:`stuck_after_s` (the master gives up, naming who it waited for)."""
        alive: set[str] = set()
        progress_at = time.monotonic()
        while not self._stop.is_set():
            for name in self.participants:
                if name not in alive:
                    if any(r.ok is not None for r in self._session.liveliness().get(alive_key(self._ns, name), timeout=0.5)):
                        alive.add(name)
                        progress_at = time.monotonic()
            if alive >= set(self.participants):
                return True
            if time.monotonic() - progress_at >= self.stuck_after_s:
                with self._cond:
                    self._give_up("the start", sorted(set(self.participants) - alive))
                self._log(f"lockstep: {self.stuck}; stopping")
                return False
            time.sleep(0.05)
        return False

    def _run(self) -> None:
        if not self._wait_participants():
            return
        if not self._publish_and_collect(CENSUS_TICK):
            return
        with self._cond:
            self._ticking = True
        t0 = time.monotonic()
        while not self._stop.is_set():
            self._running.wait()
            if self._stop.is_set() or (self._budget is not None and self.tick >= self._budget):
                if self._budget is not None and self.tick >= self._budget:
                    self._running.clear()
                continue
            started = time.monotonic()
            if not self._publish_and_collect(self.tick):
                return
            self.history.append(time.monotonic() - started)
            with self._cond:
                self.tick += 1
                self._cond.notify_all()
            if self._pace:
                ahead = t0 + self.t_s / self._pace - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)

    def _publish_and_collect(self, tick: int) -> bool:
        """Publish ``tick`` and wait for every participant's report (``CENSUS_TICK`` included);
        False once stopped, or when the tick got no report for :attr:`stuck_after_s`."""
        observer = self.observer  # the same one for the whole tick, if set meanwhile
        if observer:
            observer.on_tick_start(tick)
        body, data = tick_message(tick, max(tick, 0) * self.period_s, dict(self._seqs))
        with self._cond:
            self._awaited = self._due_at(tick)
            self._outstanding = (tick, body, {}, {})
            order = self._sending_order()
        if observer:
            observer.on_tick_sending(tick)
        self._send_tick(data, order)
        waited = 0.0
        progress = (0, self.participants)  # a list replaced, never changed, when someone leaves or comes back
        progress_at = time.monotonic()
        with self._cond:
            while not self._stop.is_set():
                got = self._reports.get(tick, {})
                if self._all_reported(got):
                    for comp, (seqs, samples, next_s) in self._reports.pop(tick, {}).items():  # none: nobody was due
                        self._seqs.update({f"{comp}/{p}": s for p, s in seqs.items()})
                        self._latest.update({f"{comp}/{p}": (tick, d) for p, d in samples.items()})
                        self._due[comp] = self._due_after(tick, next_s)
                    for late in [t for t in self._reports if t < tick]:  # of participants not awaited, too late
                        del self._reports[late]
                    self._slowest_first = list(reversed(got))  # reports keep their arrival order
                    self._outstanding = None
                    return True
                if len(got) != progress[0] or self.participants is not progress[1]:
                    progress, progress_at = (len(got), self.participants), time.monotonic()
                if time.monotonic() - progress_at >= self.stuck_after_s:
                    self._give_up(f"tick {tick}", self._missing(got))
                    break
                if self._cond.wait(self.RESEND_AFTER_S):
                    continue
                waited += self.RESEND_AFTER_S
                missing = self._missing(self._reports.get(tick, {}))
                if waited >= 5.0 and waited % 5.0 < self.RESEND_AFTER_S:
                    self._log(f"tick {tick}: still waiting for {', '.join(missing)}")
                self._send_tick(data, missing)
        if self.stuck is not None:
            self._log(f"lockstep: {self.stuck}; stopping")
        return False

    def _missing(self, reports: Mapping[str, object]) -> list[str]:
        """The participants awaited that ``reports`` lacks (under ``_cond``)."""
        return sorted(self._awaited - set(reports))

    def _due_at(self, tick: int) -> frozenset[str]:
        """The participants due at ``tick`` (under ``_cond``)."""
        return frozenset(p for p in self.participants if self._due.get(p, tick) <= tick)

    def _due_after(self, tick: int, next_s: float | None) -> int:
        """The tick a participant that reported ``tick`` is next due at, when its next task is
        due at ``next_s`` (None: at once): never later than :data:`MAX_SKIP_S` on."""
        if next_s is None:
            return tick + 1
        due = math.ceil((next_s - DUE_SLACK_S) / self.period_s)
        return min(max(due, tick + 1), tick + max(1, int(MAX_SKIP_S / self.period_s)))

    def _sending_order(self) -> list[str]:
        """The participants awaited, the one that reported last at its last tick first (under ``_cond``)."""
        first = [c for c in self._slowest_first if c in self._awaited]
        return first + sorted(self._awaited.difference(first))

    def _link_datagrams(self, comp: str) -> list[bytes]:
        """The outstanding tick for ``comp`` on the link, with the samples reported since the last
        tick it took (every sample known, for one that never took one); sent, that tick is the last
        it took (under ``_cond``)."""
        tick, body, by_since, sent = self._outstanding
        if comp not in sent:
            since = self._last_taken.get(comp)
            if since not in by_since:
                samples = {key: data for key, (at, data) in self._latest.items() if since is None or at >= since}
                by_since[since] = tick_datagrams(body["t_s"], tick, body, samples)
            sent[comp] = by_since[since]
            self._last_taken[comp] = tick
        return sent[comp]

    def _give_up(self, what: str, missing: list[str]) -> None:
        """Stop ticking for good, saying why (under ``_cond``): wait_tick returns at once."""
        self.stuck = f"{what} stuck {self.stuck_after_s:g} s waiting for {', '.join(missing)}"
        self._stop.set()
        self._cond.notify_all()

    def _send_tick(self, data: bytes, to: list[str]) -> None:
        """To the participants ``to`` on the link first (they wait on it), in that order, with the
        samples reported since they last took one, then on Zenoh for the others and for everyone
        watching the clock. On the link, the one that reported last at the previous tick gets it
        first: a participant woken on the master's core may run its whole tick before the master
        sends the next datagram, and the slowest must not wait for that."""
        if self._link:
            with self._cond:
                datagrams_of = [(c, self._link_datagrams(c)) for c in to]
            self._link.send_each(datagrams_of)
        self._pub.put(data, attachment=None if self._key is None else tag(self._key, TICK_SCOPE, data))
        if self._tap:
            self._tap.sample(self._clock_key, data)

    def _all_reported(self, reports: Mapping[str, object]) -> bool:
        """Whether ``reports`` (component -> report) holds every awaited participant's (under ``_cond``)."""
        return len(reports) >= len(self._awaited) and reports.keys() >= self._awaited

    def _on_alive(self, sample: zenoh.Sample) -> None:
        """A participant's token went away while ticking: tick on without it. It came back (the
        launcher restarted it): wait for it again from the tick under way, which it takes as its
        first (it is sent again to it, or it asks for it with its hello)."""
        name = str(sample.key_expr).rsplit("/", 1)[1]
        back = sample.kind != zenoh.SampleKind.DELETE
        with self._cond:
            if not self._ticking or name not in self._members or (name in self.participants) == back:
                return
            if back:
                self.lost.remove(name)
                self.rejoined.append(name)
                self.participants = sorted([*self.participants, name])
                self._due.pop(name, None)  # due at once: it takes the tick under way as its first
                self._last_taken.pop(name, None)
                self._awaited = self._awaited | {name}
            else:
                self.participants = [p for p in self.participants if p != name]
                self.lost.append(name)
                self._awaited = self._awaited - {name}
            self._cond.notify_all()
            tick = self.tick
        if back:
            self._log(f"lockstep: {name} is back (liveliness at tick {tick}); it rejoins the ticks")
        else:
            self._log(f"lockstep: {name} is gone (liveliness lost at tick {tick}); ticking on without it")

    def _on_done(self, sample: zenoh.Sample) -> None:
        comp = str(sample.key_expr).rsplit("/", 1)[1]
        data = sample.payload.to_bytes()
        if self._key is not None and not self._is_authentic(comp, data, sample.attachment):
            return
        try:
            body = decode(data)
        except (ValueError, TypeError):
            return
        self._take_report(comp, body)

    def _is_authentic(self, comp: str, data: bytes, attachment: zenoh.ZBytes | None) -> bool:
        """Whether a report through Zenoh carries the run's tag for ``comp``; one that does not is
        counted, and the first one said."""
        if is_tag_of(self._key, comp, data, None if attachment is None else attachment.to_bytes()):
            return True
        with self._cond:
            self._refused_reports += 1
            first = self._refused_reports == 1
        if first:
            self._log(f"lockstep: a report for {comp[:40]!r} without the run's tag was dropped "
                      "(the others are only counted)")
        return False

    def _on_link_message(self, comp: str, body: dict) -> None:
        """A hello (a participant joined the link, or heard nothing for a while: send it the
        tick it may have missed) or a report."""
        if not body.get("hello"):
            self._take_report(comp, body)
            return
        with self._cond:
            outstanding = self._outstanding
            if outstanding is None or comp not in self._awaited or comp in self._reports.get(outstanding[0], {}):
                return
            datagrams = self._link_datagrams(comp)
        self._link.send(comp, datagrams)

    def _take_report(self, comp: str, body: dict) -> None:
        report = parsed_report(body)
        if report is None or comp not in self._members:
            return
        tick = report.tick
        with self._cond:
            if not (tick >= self.tick or (tick == CENSUS_TICK and not self._ticking)):
                return
            reports = self._reports.setdefault(tick, {})
            if self.observer and comp not in reports:
                self.observer.on_report(tick, comp)
            reports[comp] = (report.seqs, report.samples, report.next_s)
            if self._all_reported(reports):  # the last one: wake the master once
                self._cond.notify_all()
