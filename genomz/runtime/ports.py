"""Ports of a hosted component: typed out ports that publish, in ports that keep the latest.

An out port publishes ``[timestamp_s, seq, value]`` and answers queries on its own key with the
last sample, so that a late joiner gets the last value at once. An in port subscribes to its
source and also queries it once when (re)connected. ``read()`` returns ``None`` while nothing
was ever written: that state is distinct from every value.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Callable

import zenoh

from genomz.model import Port
from genomz.transport import LOSSY, RELIABLE, pack_sample, port_key, unpack_sample

__all__ = ["Sample", "OutPort", "InPort"]


@dataclass(frozen=True)
class Sample:
    """A port value with its source timestamp (seconds, writer's clock) and sequence number."""

    value: Any
    timestamp: float
    seq: int


class OutPort:
    def __init__(self, decl: Port, session: zenoh.Session, ns: str, comp: str,
                 now_s: Callable[[], float]):
        self.decl = decl
        self.key = port_key(ns, comp, decl.name)
        self._now_s = now_s
        self._lock = threading.Lock()
        self._seq = 0
        self._last: bytes | None = None
        self._last_sample: Sample | None = None
        self._publisher = session.declare_publisher(
            self.key, congestion_control=LOSSY if decl.lossy else RELIABLE)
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
            return self._seq

    def read(self) -> Sample | None:
        """The last sample written here, or None."""
        return self._last_sample

    @property
    def seq(self) -> int:
        return self._seq

    def _answer_last(self, query: zenoh.Query) -> None:
        last = self._last
        if last is not None:
            query.reply(self.key, last)
        query.drop()

    def close(self) -> None:
        self._queryable.undeclare()
        self._publisher.undeclare()


class InPort:
    """The reading side: the latest sample of the out port it is connected to."""

    def __init__(self, decl: Port, session: zenoh.Session, ns: str):
        self.decl = decl
        self._session = session
        self._ns = ns
        self._lock = threading.Lock()
        self._latest: Sample | None = None
        self._subscriber: zenoh.Subscriber | None = None
        self.remote: str | None = None
        self.changed = threading.Condition(self._lock)

    def connect(self, remote: str) -> None:
        """Read ``COMPONENT/PORT`` from now on (``COMPONENT`` alone: its port of our name)."""
        comp, _, port = remote.partition("/")
        port = port or self.decl.name
        key = port_key(self._ns, comp, port)
        self.disconnect()
        with self._lock:
            self._latest = None
            self.remote = f"{comp}/{port}"
        self._subscriber = self._session.declare_subscriber(key, self._on_sample)
        for reply in self._session.get(key, timeout=1.0):
            if reply.ok is not None:
                self._store(reply.ok.payload.to_bytes(), only_if_empty=True)

    def disconnect(self) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None

    def read(self) -> Sample | None:
        with self._lock:
            return self._latest

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._store(sample.payload.to_bytes())

    def _store(self, data: bytes, only_if_empty: bool = False) -> None:
        try:
            t, seq, value = unpack_sample(data)
        except (ValueError, TypeError):
            return  # not a sample: ignore rather than hand garbage to a codel
        with self._lock:
            if only_if_empty and self._latest is not None:
                return
            self._latest = Sample(value, t, seq)
            self.changed.notify_all()

    def close(self) -> None:
        self.disconnect()
