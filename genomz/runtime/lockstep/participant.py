"""A lockstep participant's clock: its exec tasks take the master's ticks in turn.

The protocol is described in :mod:`genomz.runtime.lockstep`; the messages are :mod:`genomz.runtime.lockstep.wire`'s.

Threads: a participant runs no Python callback per message. The task that reports a tick last
waits for the next clock message itself, blocked in the subscriber's ring channel without the
GIL; in ports decode their samples when read. A message then wakes one thread, where a callback
wakes two (zenoh hands each message to a Python thread of its own, which then wakes the task).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable, Mapping

import zenoh

from genomz.runtime.clock import OutSamples
from genomz.runtime.lockstep.auth import TICK_SCOPE, is_tag_of, key_from_env, tag
from genomz.runtime.lockstep.link import ParticipantLink, relayed
from genomz.runtime.lockstep.wire import done_key, parsed_tick, report_message
from genomz.transport import RELIABLE, clock_key

__all__ = ["LockstepClock", "PinnedPorts"]

EPS_S = 1e-9
"""Deadlines are sums of periods: compare with this slack."""
CATCH_UP_POLL_S = 2e-4
"""How often a tick waiting for in-port samples looks again: samples wake nobody (they wait,
decoded lazily, in the ports' ring channels) and have nearly always arrived before the tick."""
TICKS_KEPT = 8
"""Clock messages a participant keeps unread (the oldest go first): it needs only the newest,
and a task busy in a long codel must not make the master's re-sends pile up."""
STOP_WAKE_TIMEOUT_S = 1.0
"""How long stop() waits for the task blocked on the clock messages to wake and leave."""
ASK_AGAIN_S = 0.5
"""How often a reader waiting for a restarted writer's new epoch asks it for its last sample (a
new session may not be known everywhere at once)."""


@dataclass
class _Followed:
    """Which writer epoch an in port's pins follow, and the seq last pinned in it."""

    remote: str
    epoch: int
    target: int | None = None
    asked_at: float | None = None
    """When the writer, restarted, was last asked for its last sample (``time.monotonic``)."""


class PinnedPorts:
    """The in ports of one component as lockstep sees them: targets to reach, then pins."""

    def __init__(self, ports: Mapping[str, object]):
        self.ports = {n: p for n, p in ports.items() if hasattr(p, "pin")}
        self._followed: dict[str, _Followed] = {}

    def targets(self, seqs: Mapping[str, int]) -> dict[str, int]:
        """For each connected in port, the sequence number its writer reached."""
        out = {}
        for name, port in self.ports.items():
            remote = getattr(port, "remote", None)
            if remote is not None and remote in seqs:
                out[name] = seqs[remote]
        return out

    def caught_up(self, targets: Mapping[str, int]) -> bool:
        """Whether each port received what its writer reported, or its writer died (what it
        had published, or had still in flight, will not come: the report can outrun it)."""
        return all(self._caught_up(n, seq) for n, seq in targets.items())

    def _caught_up(self, name: str, target: int) -> bool:
        """A writer's seqs begin at 1: a target of 0 or less waits for nothing (a forged sample of
        seq -1 is no reason to). A sample of the followed epoch once received stays received,
        whatever epochs forged samples began since (``before`` is the highest they ended)."""
        port = self.ports[name]
        if target <= 0 or not port.writer_alive():
            return True
        epochs, latest, before = port.progress()
        followed = self._follow(name, port, epochs)
        restarted = followed.target is not None and target < followed.target  # its seqs began again
        if not restarted:
            return latest >= target or (epochs != followed.epoch and before >= target)
        if epochs != followed.epoch and latest >= target:
            return True
        now = time.monotonic()  # wait for its new epoch, asking it for its last sample
        if followed.asked_at is None or now - followed.asked_at >= ASK_AGAIN_S:
            port.ask_writer()  # its first samples may have been relayed to nobody, or forged ones came after
            followed.asked_at = now
        return False

    def _follow(self, name: str, port: object, epochs: int) -> _Followed:
        followed = self._followed.get(name)
        if followed is None or followed.remote != port.remote:  # a first tick, or connected elsewhere
            followed = self._followed[name] = _Followed(port.remote, epochs)
        return followed

    def take_relayed(self, samples: Mapping[str, bytes]) -> None:
        """Hand each in port the sample of its writer that a tick brought, if any."""
        for port in self.ports.values():
            remote = getattr(port, "remote", None)
            data = samples.get(remote)
            if data is not None:
                port.take_relayed(remote, data)

    def pin(self, targets: Mapping[str, int]) -> None:
        """Pin each port fed by a participant; one fed from outside the lockstep (a person at
        the shell, a replay) reads its latest value, as it comes. A port whose current epoch
        reached its target follows that epoch from now on."""
        for name, port in self.ports.items():
            target = targets.get(name)
            port.pin(target)
            if target is not None:
                self._advance(name, port, target)

    def _advance(self, name: str, port: object, target: int) -> None:
        epochs, latest, _ = port.progress()
        followed = self._follow(name, port, epochs)
        if epochs != followed.epoch:
            if latest >= target:  # the new epoch is the writer's
                followed.epoch, followed.target, followed.asked_at = epochs, target, None
        elif followed.target is None or target >= followed.target:
            followed.target = target


class ZenohTicks:
    """A participant's end of the clock through Zenoh: the twin of
    :class:`~genomz.runtime.lockstep.link.ParticipantLink`, for participants off the master's host.
    With the run's ``key`` (:mod:`genomz.runtime.lockstep.auth`), reports carry their tag as the
    sample's attachment, and ticks are taken only with the master's (the payloads stay as they were)."""

    def __init__(self, session: zenoh.Session, ns: str, comp: str, key: bytes | None = None):
        self._session = session
        self._comp = comp
        self._key = key
        self.authentic = key is not None
        """What :meth:`recv` and :meth:`poll` return is the master's (its tag was checked)."""
        self.refused = 0
        """Clock messages dropped for want of the master's tag."""
        self._clock_key = clock_key(ns)
        self._done_pub = session.declare_publisher(done_key(ns, comp), congestion_control=RELIABLE, express=True)
        self._ticks = session.declare_subscriber(self._clock_key, zenoh.handlers.RingChannel(TICKS_KEPT))

    def report(self, tick: int, seqs: dict[str, int], samples: dict[str, bytes], next_s: float | None = None) -> None:
        """``samples`` are not sent: a participant off the link reads its ports through zenoh."""
        data = report_message(tick, seqs, next_s)
        self._done_pub.put(data, attachment=None if self._key is None else tag(self._key, self._comp, data))

    def recv(self) -> bytes | None:
        """The master's next message, waited for without the GIL; ``b""`` after :meth:`wake`,
        None once closed."""
        while True:
            try:
                sample = self._ticks.recv()
            except Exception:  # the subscriber was undeclared
                return None
            data = self._checked(sample)
            if data is not None:
                return data

    def poll(self) -> bytes | None:
        """The master's next message if one is there, else None (never waits)."""
        while True:
            try:
                sample = self._ticks.try_recv()
            except Exception:  # the subscriber was undeclared
                return None
            if sample is None:
                return None
            data = self._checked(sample)
            if data is not None:
                return data

    def _checked(self, sample: zenoh.Sample) -> bytes | None:
        """The sample's payload, if the master's (or the empty wake-up); None, counted, if not."""
        data = sample.payload.to_bytes()
        if self._key is None or not data:
            return data
        given = sample.attachment
        if is_tag_of(self._key, TICK_SCOPE, data, None if given is None else given.to_bytes()):
            return data
        self.refused += 1
        return None

    def wake(self) -> None:
        """Make a blocked :meth:`recv` return ``b""``."""
        self._session.put(self._clock_key, b"", allowed_destination=zenoh.Locality.SESSION_LOCAL)

    def close(self) -> None:
        self._ticks.undeclare()
        self._done_pub.undeclare()


class LockstepClock:
    """A participant's clock: time advances only with the master's ticks."""

    may_drop_samples = False

    def __init__(self, session: zenoh.Session, ns: str, comp: str, link: str | None = None,
                 key: bytes | None = None):
        """``link``: the master's link address (same machine), else ticks come through Zenoh.
        ``key``: the run's key (:mod:`genomz.runtime.lockstep.auth`), by default the one the
        launcher put in the environment, if any."""
        self._comp = comp
        self._cond = threading.Condition()
        self._tick = -1
        self._t_s = 0.0
        self._pending: tuple[int, float, dict] | None = None
        self._order: list[str] = []
        self._order_set: frozenset[str] = frozenset()
        self._waiting: dict[str, float] = {}
        self._running: str | None = None
        self._reported = True
        self._stopped = False
        self._ports = PinnedPorts({})
        self._out_samples: OutSamples = dict
        self._relayed_ports: frozenset[str] = frozenset()
        self._sent_seqs: dict[str, int] = {}
        self._report: tuple[int, dict[str, int], dict[str, bytes], float | None] | None = None
        """The last report sent, for a resend: the samples it carries are in no other."""
        key = key if key is not None else key_from_env()
        self._ticks: ParticipantLink | ZenohTicks = (ParticipantLink(link, comp, key) if link
                                                     else ZenohTicks(session, ns, comp, key))
        self._receiving = False

    def attach(self, periodic_tasks: list[str], ports: Mapping[str, object], out_samples: OutSamples) -> None:
        """Called by the host before its tasks start: who takes turns, which ports to pin, and
        where the out ports' sequence numbers and last sample bytes are."""
        with self._cond:
            self._order = list(periodic_tasks)
            self._order_set = frozenset(periodic_tasks)
            self._ports = PinnedPorts(ports)
            self._out_samples = out_samples
            self._relayed_ports = frozenset(n for n, p in ports.items()
                                            if p.decl.direction == "out" and relayed(p.decl.type))

    def now_s(self) -> float:
        return self._t_s

    @property
    def tick(self) -> int:
        return self._tick

    def wait_until(self, task: str, t_s: float) -> bool:
        with self._cond:
            self._waiting[task] = t_s
            self._report_if_done()
            while not self._stopped:
                self._advance_if_ready()
                if self._running is None and self._turn() == task:
                    del self._waiting[task]
                    self._running = task
                    return True
                if self._reported and self._pending is None and not self._receiving:
                    self._receive_tick()
                    continue
                if self._pending is not None and not self._receiving:
                    self._take_waiting_message()  # a tick sent again, if one of ours was lost
                self._cond.wait(CATCH_UP_POLL_S if self._pending is not None else 0.5)
            return False

    def cycle_done(self, task: str, t_s: float) -> None:
        with self._cond:
            self._running = None
            self._cond.notify_all()

    def port_listener(self) -> Callable[[], None]:
        return self.port_changed

    def port_changed(self) -> None:
        """An in port received its first sample or its writer came or went: a pending tick may
        wait for it. With no tick pending, nobody waits (the tick's arrival checks the ports)."""
        with self._cond:
            if self._pending is not None:
                self._cond.notify_all()

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify_all()
            if self._receiving:  # wake it with an empty message (ignored), then let it go
                self._ticks.wake()
                self._cond.wait_for(lambda: not self._receiving, STOP_WAKE_TIMEOUT_S)
        self._ticks.close()

    # -- inside the condition -------------------------------------------------------------
    def _turn(self) -> str | None:
        """The first task, in declaration order, due at the current tick and not yet run."""
        if self._tick < 0:
            return None
        for name in self._order:
            if name in self._waiting and self._waiting[name] <= self._t_s + EPS_S:
                return name
        return None

    def _report_if_done(self) -> None:
        """Every task waits for a later tick: this tick is done, tell the master."""
        if self._reported or self._running is not None or self._tick < 0:
            return
        if self._waiting.keys() >= self._order_set and self._turn() is None:
            self._reported = True
            self._send_report()

    def _send_report(self) -> None:
        """Tell the master the tick we are at is done, with the out seqs reached and the last
        sample of each relayed port written since the last report."""
        last = self._out_samples()
        seqs = {n: seq for n, (seq, _) in last.items()}
        samples = {n: data for n, (seq, data) in last.items()
                   if n in self._relayed_ports and data is not None and seq != self._sent_seqs.get(n)}
        self._sent_seqs = seqs
        self._report = (self._tick, seqs, samples, self._next_due_s())
        self._ticks.report(*self._report)

    def _next_due_s(self) -> float | None:
        """When the task due first waits to run: the master need not tick us before. None (at every
        tick) without periodic tasks, or while one has not begun waiting (at the census)."""
        due = [self._waiting.get(name) for name in self._order]
        return None if not due or None in due else min(due)

    def _resend_report(self) -> None:
        """The report of this tick again (the master missed it), or a first one (the census)."""
        if self._report is not None and self._report[0] == self._tick:
            self._ticks.report(*self._report)
        else:
            self._send_report()

    def _advance_if_ready(self) -> None:
        if self._pending is None or not self._reported:
            return
        tick, t_s, seqs = self._pending
        targets = self._ports.targets(seqs)
        if not self._ports.caught_up(targets):
            return
        self._ports.pin(targets)
        self._pending = None
        self._tick, self._t_s, self._reported = tick, t_s, False
        self._report_if_done()  # nothing due at this tick: report at once

    def _receive_tick(self) -> None:
        """Wait for the master's next message, the condition released: the task that reported
        last does it, so a tick wakes that thread directly (no callback thread in between)."""
        self._receiving = True
        self._cond.release()
        try:
            data = self._ticks.recv()  # None once closed: stop() follows
        finally:
            self._cond.acquire()
            self._receiving = False
        if data:
            self._take_tick(data)
        self._cond.notify_all()

    def _may_skip_to(self, t_s: float) -> bool:
        """Whether a tick at ``t_s`` comes no later than the task due first said it needs one."""
        due_s = self._report[3] if self._report is not None and self._report[0] == self._tick else None
        return due_s is not None and t_s <= due_s + EPS_S

    def _take_waiting_message(self) -> None:
        """Take a message already there, without waiting: a pending tick waits for samples,
        and those that travel with the ticks come again only with the tick, sent again."""
        data = self._ticks.poll()
        if data:
            self._take_tick(data)

    def _take_tick(self, data: bytes) -> None:
        message = parsed_tick(data)
        if message is None:  # not the master's
            return
        if message.samples:
            self._ports.take_relayed(message.samples)
        if message.tick is None:  # a part: more samples of the tick that follows
            return
        tick, t_s, seqs = message.tick, message.t_s, message.seqs
        if tick <= self._tick:
            if tick == self._tick and self._reported:  # the master missed our report: resend
                self._resend_report()
            return
        if self._tick >= 0 and tick > self._tick + 1 and not (self._ticks.authentic or self._may_skip_to(t_s)):
            return  # the master skips only ticks at which nothing of ours is due: not its
        self._pending = (tick, t_s, seqs)
