"""What a replay serves besides the samples, so that the tools see the recorded components as
live ones (``genomz list``, ``doc``, ``echo``, ``hz``): per component, its liveliness token and
its ``@interface`` answered with the recorded text; per replayed port, the last sample sent, to
a late joiner (as an out port does); per service, an error saying that this is a replay.

The interfaces come from the recording's metadata (:data:`genomz.record.layout.META_INTERFACE`),
hostile like any byte of a file: a record that is not a genomz interface
(:meth:`genomz.interface.Interface.from_bytes` refuses it), or not the one of the component
and namespace it is filed under, is left out (its samples are still replayed).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Iterable, Sequence

import zenoh
from mcap.records import Metadata

from genomz.interface import Interface, InterfaceError
from genomz.record.filters import is_name, is_namespace
from genomz.record.layout import META_INTERFACE, remap_ns
from genomz.transport import RELIABLE, alive_key, alive_prefix, interface_key, request_key
from genomz.types import encode

__all__ = ["RecordedInterface", "recorded_interfaces", "ServedPort", "ServedComponents", "AliveWatch",
           "REPLAY_EXCEPTION"]

REPLAY_EXCEPTION = "genomz::replay"
"""The exception a service of a replayed component answers with."""


@dataclass(frozen=True)
class RecordedInterface:
    ns: str
    component: str
    text: bytes
    """The interface as the component answered it (JSON)."""
    services: tuple[str, ...]


def recorded_interfaces(metadata: Iterable[Metadata]) -> list[RecordedInterface]:
    """The components' interfaces among ``metadata``, the last of each component's."""
    found: dict[tuple[str, str], RecordedInterface] = {}
    for m in metadata:
        if m.name != META_INTERFACE:
            continue
        ns, comp, text = m.metadata.get("ns", ""), m.metadata.get("component"), m.metadata.get("interface", "")
        try:
            interface = Interface.from_bytes(text.encode())
        except InterfaceError:
            continue
        if is_name(comp) and interface.name == comp and is_namespace(ns):
            found[(ns, comp)] = RecordedInterface(ns, comp, text.encode(), tuple(s.name for s in interface.services))
    return list(found.values())


class ServedPort:
    """A replayed key: its samples published; for a port, the last one answered to whoever asks."""

    def __init__(self, session: zenoh.Session, key: str, is_port: bool):
        self.key = key
        self._last: bytes | None = None
        self._publisher = session.declare_publisher(key, congestion_control=RELIABLE, express=True)
        self._queryable = session.declare_queryable(key, self._answer_last) if is_port else None

    def put(self, data: bytes) -> None:
        self._last = data
        self._publisher.put(data)

    def _answer_last(self, query: zenoh.Query) -> None:
        try:
            last = self._last
            if last is not None:
                query.reply(self.key, last)
        finally:
            query.drop()

    def close(self) -> None:
        if self._queryable is not None:
            self._queryable.undeclare()
        self._publisher.undeclare()


class ServedComponents:
    """The recorded components, served in namespace ``to_ns`` (their ``ns`` moved there from
    ``from_ns``, as their samples are) until :meth:`close`."""

    def __init__(self, session: zenoh.Session, interfaces: Sequence[RecordedInterface], from_ns: str,
                 to_ns: str, file: str):
        self._refusal = encode({"status": "error", "exception": {"name": REPLAY_EXCEPTION, "detail": {
            "what": f"this is a replay of {file}; services are not served"}}})
        self._queryables: list[zenoh.Queryable] = []
        self._tokens: list[zenoh.LivelinessToken] = []
        self.names = [f"{served_ns(i.ns, from_ns, to_ns)}/{i.component}" for i in interfaces]
        """The components served, as ``ns/comp``."""
        try:
            for i in interfaces:
                self._serve(session, i, served_ns(i.ns, from_ns, to_ns))
        except BaseException:
            self.close()
            raise

    def _serve(self, session: zenoh.Session, i: RecordedInterface, ns: str) -> None:
        key = interface_key(ns, i.component)
        self._queryables.append(session.declare_queryable(key, lambda q: _answer(q, key, i.text)))
        for service in i.services:
            own_key = request_key(ns, i.component, service)
            self._queryables.append(session.declare_queryable(own_key, lambda q, k=own_key: self._refuse(q, k)))
        self._tokens.append(session.liveliness().declare_token(alive_key(ns, i.component)))

    def _refuse(self, query: zenoh.Query, own_key: str) -> None:
        """A request to a service: its exact key only gets the error (a wildcard gets silence,
        as it does from a live component)."""
        if str(query.key_expr) != own_key:
            query.drop()
            return
        _answer(query, own_key, self._refusal)

    def close(self) -> None:
        """Withdraw the tokens first: the components are gone before their queryables are."""
        for t in self._tokens:
            t.undeclare()
        for q in self._queryables:
            q.undeclare()
        self._tokens.clear()
        self._queryables.clear()


def _answer(query: zenoh.Query, key: str, payload: bytes) -> None:
    try:
        query.reply(key, payload)
    finally:
        query.drop()


def served_ns(recorded_ns: str, from_ns: str, to_ns: str) -> str:
    """Where a component of namespace ``recorded_ns`` is served, as :func:`remap_ns` moves its keys."""
    return remap_ns(recorded_ns + "/", from_ns, to_ns)[:-1] if recorded_ns else recorded_ns


class AliveWatch:
    """Which of ``names`` (``(ns, component)``) are alive, as ``ns/component``, kept up to date
    by liveliness subscribers until :meth:`close`: a token that appears, or goes, is seen as
    soon as it reaches this session. Zenoh tells one token per key (the first that appears, the
    last that goes): a token this session declares itself for a name hides another's."""

    def __init__(self, session: zenoh.Session, names: Iterable[tuple[str, str]]):
        names = list(names)
        self._wanted = {alive_key(ns, comp): f"{ns}/{comp}" for ns, comp in names}
        self._alive: set[str] = set()
        self._lock = threading.Lock()
        self._subscribers = [session.liveliness().declare_subscriber(alive_prefix(ns) + "*", self._seen, history=True)
                             for ns in sorted({ns for ns, _ in names})] if self._wanted else []

    def _seen(self, sample: zenoh.Sample) -> None:
        name = self._wanted.get(str(sample.key_expr))
        if name is not None:
            with self._lock:
                (self._alive.add if sample.kind == zenoh.SampleKind.PUT else self._alive.discard)(name)

    def alive(self) -> list[str]:
        with self._lock:
            return sorted(self._alive)

    def is_alive(self, ns: str, component: str) -> bool:
        with self._lock:
            return f"{ns}/{component}" in self._alive

    def close(self) -> None:
        for s in self._subscribers:
            s.undeclare()
        self._subscribers.clear()

