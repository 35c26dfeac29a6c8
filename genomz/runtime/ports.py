"""Ports of a hosted component: typed out ports that publish, in ports that keep the latest.

An out port publishes ``[timestamp_s, seq, value]`` and answers queries on its own key with the
last sample, so that a late joiner gets the last value at once. An in port subscribes to its
source and also queries it once when (re)connected. ``read()`` returns ``None`` while nothing
was ever written: that state is distinct from every value.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable

import zenoh

from genomz.model import Port
from genomz.record.tap import Tap
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES, LOSSY, RELIABLE, alive_key, pack_sample, port_key, unpack_sample

__all__ = ["Sample", "OutPort", "InPort"]


@dataclass(frozen=True)
class Sample:
    """A port value with its source timestamp (seconds, writer's clock) and sequence number."""

    value: Any
    timestamp: float
    seq: int


class OutPort:
    def __init__(self, decl: Port, session: zenoh.Session, ns: str, comp: str,
                 now_s: Callable[[], float], may_drop: bool = True, tap: Tap | None = None):
        """``tap``: where this process records what it publishes (:mod:`genomz.record.tap`)."""
        self.decl = decl
        self._tap = tap
        self.key = port_key(ns, comp, decl.name)
        self._now_s = now_s
        self._lock = threading.Lock()
        self._seq = 0
        self._last: bytes | None = None
        self._last_sample: Sample | None = None
        self._publisher = session.declare_publisher(
            self.key, congestion_control=LOSSY if decl.lossy and may_drop else RELIABLE,
            express=True)  # robot data is latency-bound, not throughput-bound: never wait for a batch
        self._queryable = session.declare_queryable(self.key, self._answer_last)

    def write(self, value: Any) -> int:
        """Validate, stamp and publish ``value``; returns its sequence number."""
        value = self.decl.type.validate(value, f"port.{self.decl.name}")
        with self._lock:
            self._seq += 1
            t = self._now_s()
            data = pack_sample(t, self._seq, value)
            self._last, self._last_sample = data, Sample(value, t, self._seq)
            self._publisher.put(data)
            if self._tap is not None:
                self._tap.sample(self.key, data)
            return self._seq

    def read(self) -> Sample | None:
        """The last sample written here, or None."""
        return self._last_sample

    @property
    def seq(self) -> int:
        return self._seq

    def last(self) -> tuple[int, bytes | None]:
        """The sequence number reached and that sample's bytes, read together."""
        with self._lock:
            return self._seq, self._last

    def has_subscribers(self) -> bool:
        """Whether this writer's session knows of a subscriber (it learns of them asynchronously:
        what is published before then reaches nobody)."""
        return self._publisher.matching_status.matching

    def _answer_last(self, query: zenoh.Query) -> None:
        last = self._last
        if last is not None:
            query.reply(self.key, last)
        query.drop()

    def close(self) -> None:
        self._queryable.undeclare()
        self._publisher.undeclare()


class InPort:
    """The reading side: the latest sample of the out port it is connected to.

    Samples wait in the subscriber's ring channel (zenoh's receiving thread puts them there,
    no Python runs) and are decoded when the port is read: a sample costs no thread wake-up,
    and one that has arrived is always seen, whichever thread looks first.

    Under lockstep the clock *pins* the port at the start of each tick to the sequence number
    its writer reached at the end of the previous tick: ``read()`` then returns that sample,
    even when newer ones have already arrived (see :mod:`genomz.runtime.lockstep`). When the
    writer is on the same clock link, its samples come with the ticks instead
    (:meth:`take_relayed`), and the zenoh subscription goes.
    """

    HISTORY = 256
    """Samples kept for pinned reads: more than a writer can publish ahead in one tick."""

    def __init__(self, decl: Port, session: zenoh.Session, ns: str,
                 on_change: Callable[[], None] | None = None,
                 max_payload_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES):
        """``max_payload_bytes``: samples larger than this are refused by size, undecoded."""
        self.decl = decl
        self.max_payload_bytes = max_payload_bytes
        self._session = session
        self._ns = ns
        self._lock = threading.Lock()
        self._history: deque[Sample] = deque(maxlen=self.HISTORY)
        self._pinned: int | None = None
        self._subscriber: zenoh.Subscriber | None = None
        self._liveliness: zenoh.Subscriber | None = None
        self._writer_alive = True
        self._on_change = on_change
        self.remote: str | None = None

    def connect(self, remote: str) -> None:
        """Read ``COMPONENT/PORT`` from now on (``COMPONENT`` alone: its port of our name)."""
        comp, _, port = remote.partition("/")
        port = port or self.decl.name
        key = port_key(self._ns, comp, port)
        self.disconnect()
        subscriber = self._session.declare_subscriber(key, zenoh.handlers.RingChannel(self.HISTORY))
        with self._lock:
            self._history.clear()
            self.remote = f"{comp}/{port}"
            self._subscriber = subscriber
        self._writer_alive = True  # until its liveliness token is seen going
        self._liveliness = self._session.liveliness().declare_subscriber(alive_key(self._ns, comp),
                                                                         self._on_liveliness)
        for reply in self._session.get(key, timeout=1.0):
            if reply.ok is not None:
                self._store_initial(reply.ok.payload.to_bytes())

    def disconnect(self) -> None:
        with self._lock:
            subscriber, self._subscriber = self._subscriber, None
        if subscriber is not None:
            subscriber.undeclare()
        if self._liveliness is not None:
            self._liveliness.undeclare()
            self._liveliness = None

    def writer_alive(self) -> bool:
        """False once the writing component's liveliness token went away (its process died or
        its link broke), True again when it comes back: a dead writer is known at once, where
        staleness takes a timeout. Without a connection, or before any news, True."""
        return self._writer_alive

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        self._writer_alive = sample.kind != zenoh.SampleKind.DELETE
        if self._on_change:
            self._on_change()

    def read(self) -> Sample | None:
        """The latest sample (at most the pinned one under lockstep), or None."""
        with self._lock:
            self._drain()
            if self._pinned is None:
                return self._history[-1] if self._history else None
            for sample in reversed(self._history):
                if sample.seq <= self._pinned:
                    return sample
            return None

    def take_relayed(self, remote: str, data: bytes) -> None:
        """A sample of ``remote`` (``COMP/PORT``) that came with a lockstep tick
        (:mod:`genomz.runtime.clock_link`): if we still read that port, its writer relays every
        sample of it from now on, so the zenoh subscription (a delivery through two more threads
        a side) goes. A sample already here is not taken twice."""
        try:
            t, seq, value = unpack_sample(data)
        except (ValueError, TypeError):
            return
        with self._lock:
            if remote != self.remote:  # connected elsewhere since the tick was read
                return
            self._drain()
            subscriber, self._subscriber = self._subscriber, None
            if subscriber is not None:  # the first: zenoh may have brought it, and newer ones
                known = any(s.seq == seq for s in self._history)
            else:
                known = bool(self._history) and self._history[-1].seq == seq
            if not known:
                self._history.append(Sample(value, t, seq))
        if subscriber is not None:
            subscriber.undeclare()

    def seq_received(self) -> int:
        with self._lock:
            self._drain()
            return self._history[-1].seq if self._history else 0

    def pin(self, seq: int | None) -> None:
        """Read at most sample ``seq`` from now on (None: the latest)."""
        with self._lock:
            self._pinned = seq

    def _drain(self) -> None:
        """Decode what the ring channel received since the last look (under ``_lock``)."""
        subscriber = self._subscriber
        if subscriber is None:
            return
        while (sample := subscriber.try_recv()) is not None:
            self._append(sample.payload.to_bytes())

    def _append(self, data: bytes) -> None:
        try:
            t, seq, value = unpack_sample(data)
        except (ValueError, TypeError):
            return  # not a sample: ignore rather than hand garbage to a codel
        self._history.append(Sample(value, t, seq))

    def _store_initial(self, data: bytes) -> None:
        """The answer of the query made when connecting, unless a published sample came first."""
        with self._lock:
            self._drain()
            if not self._history:
                self._append(data)
        if self._on_change:
            self._on_change()

    def close(self) -> None:
        self.disconnect()
