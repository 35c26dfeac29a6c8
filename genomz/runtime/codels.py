"""Calling codels: each gets views of exactly what it declared, under the ids locks it needs.

A codel declared with ``reads=["ids.speed"], writes=["ids.goal"]`` is called as
``fn(ids=view)`` where ``view.speed`` reads, ``view.goal = x`` writes (validated against the
field's type) and any other name raises ``AttributeError``. Locks: one per ids field, taken in
name order around the call, so codels of different tasks touching disjoint fields run
concurrently and no two codels touching the same field ever interleave.
"""

from __future__ import annotations

import threading
from typing import Any, Callable, Mapping, NamedTuple, Sequence

from genomz.model import Codel, Component, codel_parameters
from genomz.runtime.ports import InPort, OutPort
from genomz.transport import Sample
from genomz.types import Field

__all__ = ["CodelCaller", "HeldLocks", "IdsStore"]


class IdsStore:
    """The component's internal data, with one lock per field."""

    def __init__(self, component: Component, initial: Mapping[str, Any] | None = None):
        self.fields: Mapping[str, Field] = component.ids.fields
        self.values: dict[str, Any] = component.ids.validate(dict(initial or {}), "ids")
        self.locks = {name: threading.Lock() for name in self.fields}

    def locked(self, names: set[str]) -> "HeldLocks":
        """The locks of ``names``, to hold with ``with``: reusable, and cheap to enter (a
        codel's are built once, and its task enters them every cycle)."""
        return HeldLocks([self.locks[name] for name in sorted(names)])

    def snapshot(self, names: set[str]) -> dict[str, Any]:
        with self.locked(names):
            return {n: self.values[n] for n in names}


class HeldLocks:
    """Locks taken in their order on entering a ``with`` block, released in the reverse order."""

    __slots__ = ("_locks",)

    def __init__(self, locks: Sequence[threading.Lock]):
        self._locks = tuple(locks)

    def __enter__(self) -> None:
        taken = 0
        try:
            for lock in self._locks:
                lock.acquire()
                taken += 1
        except BaseException:  # interrupted while waiting: give back what was taken
            for lock in reversed(self._locks[:taken]):
                lock.release()
            raise

    def __exit__(self, *exc: object) -> None:
        for lock in reversed(self._locks):
            lock.release()


class _Access(NamedTuple):
    """What a codel may do with one namespace; built once per codel, shared by its views."""

    visible: frozenset
    """Names it reads or writes."""
    writable: frozenset
    label: str
    check: Callable[[str, Any], Any] | None = None


class _View:
    """Attribute access restricted to declared names."""

    __slots__ = ("_store", "_access")

    def __init__(self, store: Mapping, access: _Access):
        object.__setattr__(self, "_store", store)
        object.__setattr__(self, "_access", access)

    def __getattribute__(self, name: str) -> Any:
        # declared names first: __getattr__ would run only after a failed lookup had built an error
        access = object.__getattribute__(self, "_access")
        if name in access.visible:
            return object.__getattribute__(self, "_store")[name]
        try:
            return object.__getattribute__(self, name)  # __class__ and the like
        except AttributeError:
            raise AttributeError(f"{access.label} does not declare {name!r}") from None

    def __setattr__(self, name: str, value: Any) -> None:
        access = object.__getattribute__(self, "_access")
        if name not in access.writable:
            raise AttributeError(f"{access.label} does not declare writing {name!r}")
        object.__getattribute__(self, "_store")[name] = access.check(name, value) if access.check else value


class _PortView:
    """A port as a codel sees it: ``write`` for declared out ports, ``read`` for in ports."""

    __slots__ = ("_port", "_writable")

    def __init__(self, port: OutPort | InPort, writable: bool):
        self._port = port
        self._writable = writable

    def write(self, value: Any) -> int:
        if not self._writable:
            raise AttributeError(f"port {self._port.decl.name} is not declared as written")
        assert isinstance(self._port, OutPort)
        return self._port.write(value)

    def read(self) -> Sample | None:
        return self._port.read()

    def writer_alive(self) -> bool:
        """In ports: whether the writing component is alive (:meth:`InPort.writer_alive`)."""
        if not isinstance(self._port, InPort):
            raise AttributeError(f"port {self._port.decl.name} is an out port")
        return self._port.writer_alive()


def _split(names: tuple[str, ...], ns: str) -> frozenset:
    return frozenset(n.split(".", 1)[1] for n in names if n.startswith(ns + "."))


class CodelCaller:
    """A codel bound to its component's ids and ports; ``call`` runs it once.

    Everything but the views of the call's own input, output and locals is built here once."""

    def __init__(self, codel: Codel, ids: IdsStore, ports: Mapping[str, OutPort | InPort],
                 clock: Any, label: str, drivers: Mapping[str, Any] | None = None):
        self.codel = codel
        self.label = f"{label}: codel {codel.name}"
        self._ids = ids
        self._locks = ids.locked(codel.ids_fields())
        reads = {ns: _split(codel.reads, ns) for ns in ("ids", "input", "output", "local", "port", "driver")}
        writes = {ns: _split(codel.writes, ns) for ns in ("ids", "output", "local", "port")}
        namespaces = codel.namespaces()
        self._call_access = tuple(
            (ns, self._access(ns, reads[ns], writes.get(ns, frozenset())) if ns in namespaces else None)
            for ns in ("input", "output", "local"))
        """The namespaces whose views hold the call's own data, in the order of :meth:`call`'s
        arguments (None: not declared)."""
        self._fixed = self._fixed_arguments(namespaces, reads, writes, ports, clock,
                                            drivers if drivers is not None else {})
        self._uses_ids = "ids" in namespaces

    def _fixed_arguments(self, namespaces: set[str], reads: dict, writes: dict,
                         ports: Mapping[str, OutPort | InPort], clock: Any,
                         drivers: Mapping[str, Any]) -> dict[str, Any]:
        """The arguments that are the same at every call: views of ports, drivers and ids, the clock."""
        fixed: dict[str, Any] = {}
        if "port" in namespaces:
            views = {n: _PortView(ports[n], n in writes["port"]) for n in reads["port"] | writes["port"]}
            fixed["port"] = _View(views, self._access("port", frozenset(views)))
        if "driver" in namespaces:
            fixed["driver"] = _View(drivers, self._access("driver", reads["driver"]))
        if "clock" in codel_parameters(self.codel.fn):
            fixed["clock"] = clock
        if "ids" in namespaces:
            fixed["ids"] = _View(self._ids.values, self._access("ids", reads["ids"], writes["ids"], self._check_ids))
        return fixed

    def _access(self, ns: str, reads: frozenset, writes: frozenset = frozenset(),
                check: Callable[[str, Any], Any] | None = None) -> _Access:
        return _Access(reads | writes, writes, f"{self.label} {ns}", check)

    def call(self, input: Mapping[str, Any] | None = None, output: dict | None = None,
             local: dict | None = None) -> Any:
        kw = dict(self._fixed)
        for (ns, access), store in zip(self._call_access, (input, output, local)):
            if access is not None:
                kw[ns] = _View(store if store is not None else {}, access)
        if not self._uses_ids:
            return self.codel.fn(**kw)
        with self._locks:  # the ids view reads and writes under them
            return self.codel.fn(**kw)

    def _check_ids(self, name: str, value: Any) -> Any:
        return self._ids.fields[name].type.validate(value, f"ids.{name}")
