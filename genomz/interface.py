"""A component's interface as its peers see it: the JSON it answers on ``<ns>/<comp>/@interface``
(built by :meth:`genomz.model.Component.interface`), parsed and checked once into frozen
dataclasses that the client, the CLI, the recorder, the replay and the Foxglove server read.

Every byte of it is hostile until it passed here (a reply may be forged, a recording damaged):
:meth:`Interface.from_bytes` bounds the text, :meth:`Interface.from_json` refuses what is not a
genomz interface with an :class:`InterfaceError` naming the field at fault
(``ports[2].name: 'a/b' is not a name``). Fields a genomz component always sends but an older
or a hand-written interface may lack (docs, types, tasks, ...) take a neutral default.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from typing import Any, Callable, TypeVar

from genomz.excerpt import excerpt

__all__ = ["Interface", "PortInfo", "ServiceInfo", "TaskInfo", "ExceptionInfo", "InterfaceError",
           "MAX_INTERFACE_BYTES", "is_name"]

MAX_INTERFACE_BYTES = 1 << 20
"""The largest ``@interface`` text read (a component's is a few kB)."""
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]{0,63}")
_EMPTY_OBJECT: dict = {"type": "object", "properties": {}}
_T = TypeVar("_T")


class InterfaceError(ValueError):
    """Text or data that is not a genomz interface; the message names the field at fault."""


def is_name(value: Any) -> bool:
    """Whether ``value`` can name a component, a port, a service or a task (and so a key chunk)."""
    return isinstance(value, str) and bool(_NAME.fullmatch(value))


@dataclass(frozen=True)
class PortInfo:
    name: str
    direction: str
    """``in`` or ``out``."""
    schema: dict
    """The JSON Schema of the port's values."""
    type: str = ""
    """The type as the declaration spells it (``{x: float, y: float}``)."""
    doc: str = ""
    lossy: bool = False
    raw: dict = field(default_factory=dict, compare=False, repr=False)
    """The entry as it came."""


@dataclass(frozen=True)
class ServiceInfo:
    name: str
    inputs: dict
    """The JSON Schema (an object) of the inputs, in declaration order."""
    outputs: dict = field(default_factory=lambda: dict(_EMPTY_OBJECT))
    kind: str = ""
    """``attribute``, ``function`` or ``activity``."""
    doc: str = ""
    throws: tuple[str, ...] = ()
    interrupts: tuple[str, ...] = ()
    task: str | None = None
    period_s: float | None = None
    raw: dict = field(default_factory=dict, compare=False, repr=False)
    """The entry as it came."""

    def input_names(self) -> list[str]:
        """The inputs' names, in declaration order (the order of positional arguments)."""
        return list(self.inputs.get("properties", {}))

    def required(self) -> set[str]:
        return set(self.inputs.get("required", []))


@dataclass(frozen=True)
class TaskInfo:
    name: str
    period_s: float | None = None
    phase_s: float = 0.0
    doc: str = ""


@dataclass(frozen=True)
class ExceptionInfo:
    name: str
    """Qualified: ``demo::bad_speed``."""
    detail: dict = field(default_factory=lambda: dict(_EMPTY_OBJECT))
    doc: str = ""


@dataclass(frozen=True)
class Interface:
    """One component's interface; ``raw`` is the JSON object as it came (what ``--json`` shows
    and a recording keeps)."""
    name: str
    ports: tuple[PortInfo, ...] = ()
    services: tuple[ServiceInfo, ...] = ()
    doc: str = ""
    version: str = ""
    digest: str = ""
    tasks: tuple[TaskInfo, ...] = ()
    exceptions: tuple[ExceptionInfo, ...] = ()
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def from_bytes(cls, data: bytes) -> "Interface":
        """The interface in the JSON text ``data`` (an ``@interface`` reply, a recorded copy)."""
        if len(data) > MAX_INTERFACE_BYTES:
            raise InterfaceError(f"interface of {len(data)} bytes, over {MAX_INTERFACE_BYTES}")
        try:
            raw = json.loads(data)
        except (ValueError, RecursionError) as e:
            raise InterfaceError(f"interface is not JSON: {type(e).__name__}") from None
        return cls.from_json(raw)

    @classmethod
    def from_json(cls, raw: Any) -> "Interface":
        """The interface in the decoded JSON ``raw``, checked field by field."""
        if not isinstance(raw, dict):
            raise InterfaceError(f"interface is not an object: {_shown(raw)}")
        return cls(name=_name(raw, "name", ""),
                   ports=_entries(raw, "ports", _port, required=True),
                   services=_entries(raw, "services", _service, required=True),
                   doc=_text(raw, "doc", ""), version=_text(raw, "version", ""), digest=_text(raw, "digest", ""),
                   tasks=_entries(raw, "tasks", _task), exceptions=_entries(raw, "exceptions", _exception),
                   raw=raw)

    def port(self, name: str) -> PortInfo | None:
        return next((p for p in self.ports if p.name == name), None)

    def service(self, name: str) -> ServiceInfo | None:
        return next((s for s in self.services if s.name == name), None)

    def exception(self, name: str) -> ExceptionInfo | None:
        return next((x for x in self.exceptions if x.name == name), None)

    def out_ports(self) -> list[PortInfo]:
        """The ports it publishes."""
        return [p for p in self.ports if p.direction == "out"]

    def in_ports(self) -> list[PortInfo]:
        return [p for p in self.ports if p.direction == "in"]


# -- the checks, one per kind of entry -------------------------------------------------------
def _entries(raw: dict, key: str, parse: Callable[[dict, str], _T], required: bool = False) -> tuple[_T, ...]:
    """The entries of list ``raw[key]``, each parsed by ``parse(entry, where)``."""
    if key not in raw and not required:
        return ()
    value = raw.get(key)
    if not isinstance(value, list):
        raise InterfaceError(f"{key}: {'missing' if key not in raw else 'not a list: ' + _shown(value)}")
    parsed = []
    for i, entry in enumerate(value):
        where = f"{key}[{i}]"
        if not isinstance(entry, dict):
            raise InterfaceError(f"{where}: not an object: {_shown(entry)}")
        parsed.append(parse(entry, where + "."))
    names = [getattr(e, "name") for e in parsed]
    twice = next((n for i, n in enumerate(names) if n in names[:i]), None)
    if twice is not None:
        raise InterfaceError(f"{key}: {twice!r} declared twice")
    return tuple(parsed)


def _port(p: dict, where: str) -> PortInfo:
    direction = p.get("direction")
    if direction not in ("in", "out"):
        raise InterfaceError(f"{where}direction: {_shown(direction)} is neither 'in' nor 'out'")
    lossy = p.get("lossy", False)
    if not isinstance(lossy, bool):
        raise InterfaceError(f"{where}lossy: not a boolean: {_shown(lossy)}")
    return PortInfo(_name(p, "name", where), direction, _object(p, "schema", where, required=True),
                    _text(p, "type", where), _text(p, "doc", where), lossy, p)


def _service(s: dict, where: str) -> ServiceInfo:
    task = s.get("task")
    if task is not None and not is_name(task):
        raise InterfaceError(f"{where}task: {_shown(task)} is not a name")
    return ServiceInfo(_name(s, "name", where), _fields(s, "inputs", where, required=True),
                       _fields(s, "outputs", where), _text(s, "kind", where), _text(s, "doc", where),
                       _texts(s, "throws", where), _texts(s, "interrupts", where), task,
                       _seconds(s, "period_s", where, None), s)


def _task(t: dict, where: str) -> TaskInfo:
    return TaskInfo(_name(t, "name", where), _seconds(t, "period_s", where, None),
                    _seconds(t, "phase_s", where, 0.0) or 0.0, _text(t, "doc", where))


def _exception(x: dict, where: str) -> ExceptionInfo:
    name = x.get("name")
    if not isinstance(name, str) or not name:
        raise InterfaceError(f"{where}name: {_shown(name)} is not an exception name")
    return ExceptionInfo(name, _fields(x, "detail", where), _text(x, "doc", where))


def _name(entry: dict, key: str, where: str) -> str:
    value = entry.get(key)
    if not is_name(value):
        raise InterfaceError(f"{where}{key}: {'missing' if key not in entry else _shown(value) + ' is not a name'}")
    return value


def _text(entry: dict, key: str, where: str) -> str:
    value = entry.get(key, "")
    if value is None:
        return ""
    if not isinstance(value, str):
        raise InterfaceError(f"{where}{key}: not a string: {_shown(value)}")
    return value


def _texts(entry: dict, key: str, where: str) -> tuple[str, ...]:
    value = entry.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise InterfaceError(f"{where}{key}: not a list of strings: {_shown(value)}")
    return tuple(value)


def _object(entry: dict, key: str, where: str, required: bool = False) -> dict:
    if key not in entry and not required:
        return dict(_EMPTY_OBJECT)
    value = entry.get(key)
    if not isinstance(value, dict):
        raise InterfaceError(f"{where}{key}: {'missing' if key not in entry else 'not an object: ' + _shown(value)}")
    return value


def _fields(entry: dict, key: str, where: str, required: bool = False) -> dict:
    """The JSON Schema of a struct (inputs, outputs, an exception's detail): an object whose
    ``properties``, if any, are objects and whose ``required``, if any, names some of them."""
    schema = _object(entry, key, where, required)
    props = schema.get("properties", {})
    if not isinstance(props, dict) or not all(isinstance(p, dict) for p in props.values()):
        raise InterfaceError(f"{where}{key}.properties: not an object of schemas: {_shown(props)}")
    needed = schema.get("required", [])
    if not isinstance(needed, list) or not all(isinstance(n, str) and n in props for n in needed):
        raise InterfaceError(f"{where}{key}.required: not a list of its properties: {_shown(needed)}")
    return schema


def _seconds(entry: dict, key: str, where: str, default: float | None) -> float | None:
    value = entry.get(key, default)
    if value is None:
        return None
    if type(value) not in (int, float) or not math.isfinite(value) or value < 0:
        raise InterfaceError(f"{where}{key}: not a duration in seconds: {_shown(value)}")
    return float(value)


def _shown(value: Any) -> str:
    """``value`` short, a string quoted (``'a/b'``, ``3``, ``None``)."""
    return repr(excerpt(value)) if isinstance(value, str) else excerpt(value)
