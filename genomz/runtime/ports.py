"""Ports of a hosted component: typed out ports that publish, in ports that keep the latest.

An out port publishes ``[timestamp_s, seq, value]`` and answers queries on its own key with the
last sample, so that a late joiner gets the last value at once. An in port subscribes to its
source and also queries it once when (re)connected. ``read()`` returns ``None`` while nothing
was ever written: that state is distinct from every value.

Whatever an in port receives is hostile until checked: a sample larger than its
``max_payload_bytes`` is refused by size, undecoded; one that is not ``[timestamp_s, seq,
value]`` with a finite timestamp, a 64-bit integer seq and a value of the port's type is
dropped. Both are counted (:meth:`InPort.counters`, published on ``genom_state``); codels never
see them. A writer whose seq goes back (it restarted, or someone forged a sample) begins a new
*epoch*: the sample is taken, what the port kept of the writer's earlier epoch goes.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import Any, Callable

import zenoh

from genomz.model import Port
from genomz.runtime.sink import Sink
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES, LOSSY, RELIABLE, Sample, alive_key, pack_sample, port_key
from genomz.types import Type, ValidationError, decode

__all__ = ["OutPort", "InPort", "InvalidSample", "decode_sample", "is_seq"]

_SEQ_MIN, _SEQ_END = -(1 << 63), 1 << 63
"""A seq is a signed 64-bit integer."""


def is_seq(value: Any) -> bool:
    """Whether ``value`` is a sequence number: a 64-bit integer (not a bool)."""
    return type(value) is int and _SEQ_MIN <= value < _SEQ_END


class InvalidSample(ValueError):
    """Bytes that are not a sample of the port's type."""


def decode_sample(data: bytes, value_type: Type) -> Sample:
    """The sample ``data`` holds, checked: ``[timestamp_s, seq, value]`` with a finite number
    for the timestamp, a 64-bit integer (not a bool) for the seq and a valid ``value_type``
    value; else :class:`InvalidSample`. Size is the caller's to bound, before calling."""
    try:
        fields = decode(data)
    except ValueError as e:
        raise InvalidSample(str(e)) from None
    if type(fields) is not list or len(fields) != 3:
        raise InvalidSample("not [timestamp_s, seq, value]")
    t, seq, value = fields
    if (type(t) is not float and type(t) is not int) or not math.isfinite(t):
        raise InvalidSample("the timestamp is not a finite number")
    if not is_seq(seq):
        raise InvalidSample("the seq is not a 64-bit integer")
    try:
        return Sample(value_type.validate(value), float(t), seq)
    except ValidationError as e:
        raise InvalidSample(str(e)) from None


class OutPort:
    def __init__(self, decl: Port, session: zenoh.Session, ns: str, comp: str,
                 now_s: Callable[[], float], may_drop: bool = True, sink: Sink | None = None):
        """``sink``: where this process records what it publishes (:mod:`genomz.runtime.sink`)."""
        self.decl = decl
        self._sink = sink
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
            if self._sink is not None:
                self._sink.sample(self.key, data)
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

    Every sample is checked once, when decoded (:func:`decode_sample`); the history holds only
    valid samples of the writer's current epoch, in the order of their seqs.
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
        self._on_writer_gone: Callable[[], None] | None = None
        self.remote: str | None = None
        self.received = 0
        """Samples taken (valid, and not one already here)."""
        self.dropped_invalid = 0
        self.dropped_too_large = 0
        self.epochs = 0
        """Times a writer's seq went back (a restart, or a forged sample): new epochs begun."""
        self._epoch_before_last_seq = 0
        """The highest last seq of the epochs before the current one (0: none): forged samples
        beginning epochs one after the other must not hide what the writer's own epoch reached."""

    def connect(self, remote: str, on_writer_gone: Callable[[], None] | None = None) -> None:
        """Read ``COMPONENT/PORT`` from now on (``COMPONENT`` alone: its port of our name).
        ``on_writer_gone`` is called (from a zenoh thread) when that writer's liveliness token
        goes, while the port still reads it."""
        comp, _, port = remote.partition("/")
        port = port or self.decl.name
        key = port_key(self._ns, comp, port)
        self.disconnect()
        subscriber = self._session.declare_subscriber(key, zenoh.handlers.RingChannel(self.HISTORY))
        with self._lock:
            self._history.clear()
            self._epoch_before_last_seq = 0
            self.remote = f"{comp}/{port}"
            self._subscriber = subscriber
        self._on_writer_gone = on_writer_gone
        self._writer_alive = True  # until its liveliness token is seen going
        self._liveliness = self._session.liveliness().declare_subscriber(alive_key(self._ns, comp),
                                                                         self._on_liveliness)
        for reply in self._session.get(key, timeout=1.0):
            if reply.ok is not None:
                self._store_initial(reply.ok.payload)

    def disconnect(self) -> None:
        """Read nowhere from now on; the last value read stays."""
        with self._lock:
            subscriber, self._subscriber = self._subscriber, None
            self.remote = None
        self._on_writer_gone = None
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
        if not self._writer_alive and self._on_writer_gone is not None:
            self._on_writer_gone()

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
        (:mod:`genomz.runtime.lockstep.link`): if we still read that port, its writer relays every
        sample of it from now on, so the zenoh subscription (a delivery through two more threads
        a side) goes. A sample already here is not taken twice."""
        with self._lock:
            if remote != self.remote:  # connected elsewhere since the tick was read
                return
            sample = self._checked(data)
            if sample is None:
                return
            self._drain()
            subscriber, self._subscriber = self._subscriber, None
            if subscriber is None or not self._has(sample):
                self._take(sample)  # the first: zenoh may have brought it, and newer ones
        if subscriber is not None:
            subscriber.undeclare()

    def progress(self) -> tuple[int, int, int]:
        """Where the writer is, as lockstep needs it: the epochs begun, the latest seq of the
        current epoch (0: none) and the highest last seq of the epochs before it (0: none)."""
        with self._lock:
            self._drain()
            return self.epochs, self._history[-1].seq if self._history else 0, self._epoch_before_last_seq

    def ask_writer(self) -> None:
        """Ask the writer for its last sample, without waiting; the answer is taken when it comes,
        unless already here. A restarted writer's first samples may have reached nobody: the
        link relays a sample only with the tick after the report that brought it."""
        remote = self.remote
        if remote is not None:
            comp, _, port = remote.partition("/")
            self._session.get(port_key(self._ns, comp, port), lambda reply: self._take_answer(remote, reply),
                              timeout=1.0)

    def _take_answer(self, remote: str, reply: zenoh.Reply) -> None:
        if reply.ok is None:
            return
        with self._lock:
            if remote != self.remote:
                return
            sample = self._checked(reply.ok.payload)
            if sample is None:
                return
            self._drain()
            if not self._has(sample):
                self._take(sample)
        if self._on_change:
            self._on_change()

    def counters(self) -> dict[str, Any]:
        """This port's counts for ``genom_state``: samples taken, dropped and epochs begun."""
        with self._lock:
            self._drain()
            return {"name": self.decl.name, "received": self.received, "dropped_invalid": self.dropped_invalid,
                    "dropped_too_large": self.dropped_too_large, "epochs": self.epochs}

    def pin(self, seq: int | None) -> None:
        """Read at most sample ``seq`` from now on (None: the latest)."""
        with self._lock:
            self._pinned = seq

    def _drain(self) -> None:
        """Decode what the ring channel received since the last look (under ``_lock``)."""
        subscriber = self._subscriber
        if subscriber is None:
            return
        while (received := subscriber.try_recv()) is not None:
            sample = self._checked(received.payload)
            if sample is not None:
                self._take(sample)

    def _checked(self, data: bytes | zenoh.ZBytes) -> Sample | None:
        """The sample ``data`` holds, or None, counted as dropped; one over the size bound is
        neither copied out of zenoh's buffer nor decoded (under ``_lock``)."""
        if len(data) > self.max_payload_bytes:
            self.dropped_too_large += 1
            return None
        try:
            return decode_sample(data if isinstance(data, bytes) else data.to_bytes(), self.decl.type)
        except InvalidSample:
            self.dropped_invalid += 1
            return None

    def _has(self, sample: Sample) -> bool:
        """Whether this very sample is here: its seq, and its writer's timestamp (the same seq
        in another epoch of the writer is another sample) (under ``_lock``)."""
        return any(s.seq == sample.seq and s.timestamp == sample.timestamp for s in self._history)

    def _take(self, sample: Sample) -> None:
        """Keep ``sample``; a seq below the latest begins a new epoch of the writer (it
        restarted, or the sample is forged): what was kept of the earlier one goes. The latest
        sample again is not taken twice (under ``_lock``)."""
        history = self._history
        if history:
            latest = history[-1].seq
            if sample.seq == latest:
                return
            if sample.seq < latest:
                self._epoch_before_last_seq = max(self._epoch_before_last_seq, latest)
                self.epochs += 1
                history.clear()
        history.append(sample)
        self.received += 1

    def _store_initial(self, data: zenoh.ZBytes) -> None:
        """The answer of the query made when connecting, unless a published sample came first."""
        with self._lock:
            self._drain()
            if not self._history:
                sample = self._checked(data)
                if sample is not None:
                    self._take(sample)
        if self._on_change:
            self._on_change()

    def close(self) -> None:
        self.disconnect()
