"""Calling codels: each gets views of exactly what it declared, under the ids locks it needs.

A codel declared with ``reads=["ids.speed"], writes=["ids.goal"]`` is called as
``fn(ids=view)`` where ``view.speed`` reads, ``view.goal = x`` writes (validated against the
field's type) and any other name raises ``AttributeError``. Locks: one per ids field, taken in
name order around the call, so codels of different tasks touching disjoint fields run
concurrently and no two codels touching the same field ever interleave.
"""

from __future__ import annotations

import threading
from contextlib import ExitStack
from typing import Any, Callable, Mapping

from genomz.model import Codel, Component, codel_parameters
from genomz.runtime.ports import InPort, OutPort, Sample
from genomz.types import Field

__all__ = ["CodelCaller", "IdsStore"]


class IdsStore:
    """The component's internal data, with one lock per field."""

    def __init__(self, component: Component, initial: Mapping[str, Any] | None = None):
        self.fields: Mapping[str, Field] = component.ids.fields
        self.values: dict[str, Any] = component.ids.validate(dict(initial or {}), "ids")
        self.locks = {name: threading.Lock() for name in self.fields}

    def locked(self, names: set[str]) -> ExitStack:
        stack = ExitStack()
        for name in sorted(names):
            stack.enter_context(self.locks[name])
        return stack

    def snapshot(self, names: set[str]) -> dict[str, Any]:
        with self.locked(names):
            return {n: self.values[n] for n in names}


class _View:
    """Attribute access restricted to declared names."""

    __slots__ = ("_store", "_readable", "_writable", "_label", "_check")

    def __init__(self, store: dict, readable: frozenset, writable: frozenset, label: str,
                 check: Callable[[str, Any], Any] | None = None):
        object.__setattr__(self, "_store", store)
        object.__setattr__(self, "_readable", readable)
        object.__setattr__(self, "_writable", writable)
        object.__setattr__(self, "_label", label)
        object.__setattr__(self, "_check", check)

    def __getattr__(self, name: str) -> Any:
        if name in self._readable or name in self._writable:
            return self._store[name]
        raise AttributeError(f"{self._label} does not declare {name!r}")

    def __setattr__(self, name: str, value: Any) -> None:
        if name not in self._writable:
            raise AttributeError(f"{self._label} does not declare writing {name!r}")
        self._store[name] = self._check(name, value) if self._check else value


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
    """A codel bound to its component's ids and ports; ``call`` runs it once."""

    def __init__(self, codel: Codel, ids: IdsStore, ports: Mapping[str, OutPort | InPort],
                 clock: Any, label: str, drivers: Mapping[str, Any] | None = None):
        self.codel = codel
        self.label = f"{label}: codel {codel.name}"
        self._ids = ids
        self._clock = clock
        self._lock_fields = codel.ids_fields()
        self._reads = {ns: _split(codel.reads, ns) for ns in ("ids", "input", "output", "local", "port", "driver")}
        self._drivers = drivers if drivers is not None else {}
        self._writes = {ns: _split(codel.writes, ns) for ns in ("ids", "output", "local", "port")}
        self._namespaces = codel.namespaces()
        self._wants_clock = "clock" in codel_parameters(codel.fn)
        self._ports = {n: _PortView(ports[n], n in self._writes["port"])
                       for n in self._reads["port"] | self._writes["port"]}

    def call(self, input: Mapping[str, Any] | None = None, output: dict | None = None,
             local: dict | None = None) -> Any:
        kw: dict[str, Any] = {}
        if "input" in self._namespaces:
            kw["input"] = _View(dict(input or {}), self._reads["input"], frozenset(), f"{self.label} input")
        if "output" in self._namespaces:
            kw["output"] = _View(output if output is not None else {}, self._reads["output"],
                                 self._writes["output"], f"{self.label} output")
        if "local" in self._namespaces:
            kw["local"] = _View(local if local is not None else {}, self._reads["local"],
                                self._writes["local"], f"{self.label} local")
        if "port" in self._namespaces:
            kw["port"] = _View(self._ports, frozenset(self._ports), frozenset(), f"{self.label} port")
        if "driver" in self._namespaces:
            kw["driver"] = _View(self._drivers, self._reads["driver"], frozenset(), f"{self.label} driver")
        if self._wants_clock:
            kw["clock"] = self._clock
        if "ids" not in self._namespaces:
            return self.codel.fn(**kw)
        with self._ids.locked(self._lock_fields):
            kw["ids"] = _View(self._ids.values, self._reads["ids"], self._writes["ids"],
                              f"{self.label} ids", self._check_ids)
            return self.codel.fn(**kw)

    def _check_ids(self, name: str, value: Any) -> Any:
        return self._ids.fields[name].type.validate(value, f"ids.{name}")
