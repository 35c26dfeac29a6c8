"""The declaration API: what a component offers, as plain data.

A component declares its internal data (``ids``), its ports, its execution tasks and its
services (attributes, functions, activities). Activities are state machines of codels: plain
functions that name, in their declaration, exactly what they read and write::

    Codel(goto_start, states=["start"], yields=["pause::main", "ether"],
          reads=["input.position"], writes=["ids.goal"])

The function receives one argument per namespace it uses (``ids``, ``input``, ``output``,
``port``, ``local``) and may ask for ``clock``; each is a view that admits only the declared
names. It returns the next state: ``"s"`` (run ``s`` now), ``"pause::s"`` (run ``s`` at the
task's next period) or ``"ether"`` (done). It ends its activity with an exception by raising
:class:`Throw`.

:meth:`Component.check` refuses a bad declaration with a :class:`DeclarationError` that names
the culprit; the runtime calls it before hosting anything.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Sequence

from genomz._checks import check_component
from genomz._vocabulary import ETHER, NAMESPACES, PAUSE, START, STOP, DeclarationError, codel_parameters
from genomz.types import Array, Field, Float, Int, Optional, Str, Struct, Type, as_type

__all__ = [
    "Component", "Port", "Task", "Codel", "Attribute", "Function", "Activity", "ExceptionDecl",
    "Throw", "DeclarationError", "Field", "Driver", "ETHER", "START", "STOP", "PAUSE", "NAMESPACES",
    "codel_parameters",
]

class Throw(Exception):
    """Raised by a codel to end its activity (or refuse a request) with a declared exception.

    ``name`` is the exception's short name (``"bad_speed"``) or its full name
    (``"demo::bad_speed"``); ``detail`` its declared fields.
    """

    def __init__(self, name: str, **detail: Any):
        self.name = name
        self.detail = detail
        super().__init__(f"{name} {detail}" if detail else name)


@dataclass(frozen=True)
class ExceptionDecl:
    """A typed exception a service may throw, with its detail fields."""

    name: str
    detail: Struct = field(default_factory=Struct)
    doc: str = ""

    def __init__(self, name: str, doc: str = "", **detail: Any):
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "detail", Struct(detail))
        object.__setattr__(self, "doc", doc)


@dataclass(frozen=True)
class Port:
    """A typed data port. ``out`` ports are written by codels; ``in`` ports read the out port a
    deployment connects them to (``[connect]`` or ``connections``), or ``connect_port`` at run
    time: a declaration names no peer (docs/deployment.md, "Connecting ports")."""

    name: str
    type: Type
    direction: str = "out"
    doc: str = ""
    lossy: bool = False
    """True for high-rate sensor data that may drop under congestion (visible in ``seq``)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "type", as_type(self.type))

    @classmethod
    def out(cls, name: str, type: Any, doc: str = "", lossy: bool = False) -> "Port":
        return cls(name, as_type(type), "out", doc, lossy)

    @classmethod
    def in_(cls, name: str, type: Any, doc: str = "") -> "Port":
        return cls(name, as_type(type), "in", doc)


@dataclass(frozen=True)
class Driver:
    """A hardware access point of a component, used by codels through ``protocol``.

    ``kinds`` maps the names a deployment may choose (``"twin"``, ``"bridge"``) to factories
    ``factory(context) -> driver`` (context: :class:`genomz.runtime.drivers.DriverContext`).
    Codels name it like any other parameter: ``reads=["driver.platform"]``.
    """

    protocol: type
    kinds: Mapping[str, Callable[..., Any]]
    default: str | None = None
    doc: str = ""


@dataclass(frozen=True)
class Codel:
    """A plain function bound to the states it runs in, the states it yields to, and the
    names (``ids.x``, ``input.y``, ``output.z``, ``port.P``, ``local.t``) it reads and writes."""

    fn: Callable[..., Any]
    states: tuple[str, ...] = (START,)
    yields: tuple[str, ...] = (ETHER,)
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()

    def __init__(self, fn: Callable[..., Any], states: Iterable[str] = (START,),
                 yields: Iterable[str] = (ETHER,), reads: Iterable[str] = (),
                 writes: Iterable[str] = ()):
        object.__setattr__(self, "fn", fn)
        object.__setattr__(self, "states", tuple(states))
        object.__setattr__(self, "yields", tuple(yields))
        object.__setattr__(self, "reads", tuple(reads))
        object.__setattr__(self, "writes", tuple(writes))

    @property
    def name(self) -> str:
        return getattr(self.fn, "__name__", repr(self.fn))

    def names(self) -> tuple[str, ...]:
        return self.reads + self.writes

    def namespaces(self) -> set[str]:
        return {n.split(".", 1)[0] for n in self.names()}

    def ids_fields(self) -> set[str]:
        """The ids fields this codel touches: what the runtime locks around it."""
        return {n.split(".", 1)[1] for n in self.names() if n.startswith("ids.")}

    def targets(self) -> set[str]:
        """The states this codel may hand over to (``pause::s`` and ``s`` both lead to ``s``)."""
        return {y[len(PAUSE):] if y.startswith(PAUSE) else y for y in self.yields}


@dataclass(frozen=True)
class Task:
    """An execution task: a thread that runs its activities every ``period_s`` (``None``: as
    requests come), with optional permanent ``start``/``stop`` codels run at launch and exit,
    and an optional permanent ``cycle`` codel run at every period before the activities (the
    task's own loop: sensor reading, servo loops, watchdogs; GenoM's permanent activity)."""

    name: str
    period_s: float | None = None
    start: Codel | None = None
    stop: Codel | None = None
    doc: str = ""
    cycle: Codel | None = None
    phase_s: float = 0.0
    """Deadlines fall at ``k * period_s + phase_s`` on the clock's time line, the same grid in
    every process: a task that consumes another's output can run ``phase_s`` after it."""


@dataclass(frozen=True)
class _Service:
    name: str
    doc: str = ""
    throws: tuple[str, ...] = ()
    interrupts: tuple[str, ...] = ()

    kind = "service"

    def codels(self) -> Sequence[Codel]:
        return ()


def _fields(spec: Mapping[str, Any] | None) -> dict[str, Field]:
    return {n: f if isinstance(f, Field) else Field(f) for n, f in (spec or {}).items()}


@dataclass(frozen=True)
class Attribute(_Service):
    """Get or set ids fields directly. ``sets`` are input names equal to ids fields;
    ``gets`` the ids fields returned. ``validate`` runs before anything is written: when it
    throws, the ids is left unchanged. Inputs take their types from the ids declaration and
    their docs from ``inputs_doc``, else from the ids declaration."""

    sets: tuple[str, ...] = ()
    gets: tuple[str, ...] = ()
    validate: Codel | None = None
    inputs_doc: Mapping[str, str] = field(default_factory=dict)

    kind = "attribute"

    def __init__(self, name: str, sets: Iterable[str] = (), gets: Iterable[str] = (),
                 validate: Codel | None = None, doc: str = "", throws: Iterable[str] = (),
                 interrupts: Iterable[str] = (), inputs_doc: Mapping[str, str] | None = None):
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "doc", doc)
        object.__setattr__(self, "throws", tuple(throws))
        object.__setattr__(self, "interrupts", tuple(interrupts))
        object.__setattr__(self, "sets", tuple(sets))
        object.__setattr__(self, "gets", tuple(gets))
        object.__setattr__(self, "validate", validate)
        object.__setattr__(self, "inputs_doc", dict(inputs_doc or {}))

    def codels(self) -> Sequence[Codel]:
        return (self.validate,) if self.validate else ()


@dataclass(frozen=True)
class Function(_Service):
    """Runs one codel once, synchronously, in the control context; must be short."""

    codel: Codel | None = None
    inputs: Mapping[str, Field] = field(default_factory=dict)
    outputs: Mapping[str, Field] = field(default_factory=dict)

    kind = "function"

    def __init__(self, name: str, codel: Codel | None = None, inputs: Mapping[str, Any] | None = None,
                 outputs: Mapping[str, Any] | None = None, doc: str = "", throws: Iterable[str] = (),
                 interrupts: Iterable[str] = ()):
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "doc", doc)
        object.__setattr__(self, "throws", tuple(throws))
        object.__setattr__(self, "interrupts", tuple(interrupts))
        object.__setattr__(self, "codel", codel)
        object.__setattr__(self, "inputs", _fields(inputs))
        object.__setattr__(self, "outputs", _fields(outputs))

    def codels(self) -> Sequence[Codel]:
        return (self.codel,) if self.codel else ()


@dataclass(frozen=True)
class Activity(_Service):
    """A state machine of codels run by ``task``: from ``start`` to ``ether``; an interrupted
    activity runs its ``stop`` codel, if any, before it ends."""

    task: str | None = None
    body: tuple[Codel, ...] = ()
    inputs: Mapping[str, Field] = field(default_factory=dict)
    outputs: Mapping[str, Field] = field(default_factory=dict)
    locals: Mapping[str, Field] = field(default_factory=dict)

    kind = "activity"

    def __init__(self, name: str, task: str | None, codels: Iterable[Codel],
                 inputs: Mapping[str, Any] | None = None, outputs: Mapping[str, Any] | None = None,
                 locals: Mapping[str, Any] | None = None, doc: str = "", throws: Iterable[str] = (),
                 interrupts: Iterable[str] = ()):
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "doc", doc)
        object.__setattr__(self, "throws", tuple(throws))
        object.__setattr__(self, "interrupts", tuple(interrupts))
        object.__setattr__(self, "task", task)
        object.__setattr__(self, "body", tuple(codels))
        object.__setattr__(self, "inputs", _fields(inputs))
        object.__setattr__(self, "outputs", _fields(outputs))
        object.__setattr__(self, "locals", _fields(locals))

    def codels(self) -> Sequence[Codel]:
        return self.body

    def codel_for(self, state: str) -> Codel | None:
        return next((c for c in self.body if state in c.states), None)

    def states(self) -> set[str]:
        return {s for c in self.body for s in c.states}


Service = Attribute | Function | Activity


@dataclass(frozen=True)
class Component:
    """A whole component declaration."""

    name: str
    doc: str = ""
    ids: Struct = field(default_factory=Struct)
    ports: tuple[Port, ...] = ()
    tasks: tuple[Task, ...] = ()
    services: tuple[Service, ...] = ()
    exceptions: tuple[ExceptionDecl, ...] = ()
    drivers: Mapping[str, Driver] = field(default_factory=dict)
    version: str = "0.1.0"

    def __init__(self, name: str, doc: str = "", ids: Mapping[str, Any] | Struct | None = None,
                 ports: Iterable[Port] = (), tasks: Iterable[Task] = (),
                 services: Iterable[Service] = (), exceptions: Iterable[ExceptionDecl] = (),
                 drivers: Mapping[str, Driver] | None = None, version: str = "0.1.0"):
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "doc", doc)
        object.__setattr__(self, "ids", ids if isinstance(ids, Struct) else Struct(ids or {}))
        object.__setattr__(self, "ports", tuple(ports) + (STATE_PORT,))
        object.__setattr__(self, "tasks", tuple(tasks))
        object.__setattr__(self, "services", tuple(services) + _standard_services())
        object.__setattr__(self, "exceptions", tuple(exceptions))
        object.__setattr__(self, "drivers", dict(drivers or {}))
        object.__setattr__(self, "version", version)

    # -- look-ups -------------------------------------------------------------------------
    def service(self, name: str) -> Service:
        for s in self.services:
            if s.name == name:
                return s
        raise KeyError(name)

    def port(self, name: str) -> Port:
        for p in self.ports:
            if p.name == name:
                return p
        raise KeyError(name)

    def task(self, name: str) -> Task:
        for t in self.tasks:
            if t.name == name:
                return t
        raise KeyError(name)

    def exception(self, name: str) -> ExceptionDecl:
        short = name.split("::", 1)[1] if name.startswith(self.name + "::") else name
        for e in self.exceptions:
            if e.name == short:
                return e
        raise KeyError(name)

    def inputs_of(self, s: Service) -> Struct:
        """The input struct of a service; an attribute's inputs are typed by its ids fields
        and always required (setting a field to its initial value must be said)."""
        if isinstance(s, Attribute):
            return Struct({n: Field(self.ids.fields[n].type, doc=s.inputs_doc.get(n, self.ids.fields[n].doc))
                           for n in s.sets})
        return Struct(s.inputs) if isinstance(s, (Function, Activity)) else Struct()

    def outputs_of(self, s: Service) -> Struct:
        if isinstance(s, Attribute):
            return Struct({n: Field(self.ids.fields[n].type, doc=self.ids.fields[n].doc) for n in s.gets})
        return Struct(s.outputs) if isinstance(s, (Function, Activity)) else Struct()

    # -- checks and interface --------------------------------------------------------------
    def check(self) -> "Component":
        """Refuse a bad declaration; returns self so that ``component = Component(...).check()``."""
        check_component(self)
        return self

    def interface(self) -> dict:
        """The declaration as JSON-ready data: what ``@interface`` serves and shells complete."""
        body = {
            "name": self.name,
            "doc": self.doc,
            "version": self.version,
            "ports": [_port_json(p) for p in self.ports],
            "tasks": [{"name": t.name, "period_s": t.period_s, "phase_s": t.phase_s, "doc": t.doc}
                      for t in self.tasks],
            "services": [self._service_json(s) for s in self.services],
            "exceptions": [{"name": f"{self.name}::{e.name}", "doc": e.doc, "detail": e.detail.schema()}
                           for e in self.exceptions],
            "drivers": {n: {"kinds": sorted(d.kinds), "default": d.default, "doc": d.doc,
                            "protocol": d.protocol.__name__} for n, d in self.drivers.items()},
        }
        body["digest"] = hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]
        return body

    def _service_json(self, s: Service) -> dict:
        task = s.task if isinstance(s, Activity) else None
        period = self.task(task).period_s if task else None
        return {
            "name": s.name, "kind": s.kind, "doc": s.doc,
            "inputs": self.inputs_of(s).schema(), "outputs": self.outputs_of(s).schema(),
            "throws": [t if "::" in t else f"{self.name}::{t}" for t in s.throws],
            "interrupts": list(s.interrupts), "task": task, "period_s": period,
        }


def _port_json(p: Port) -> dict:
    return {"name": p.name, "direction": p.direction, "doc": p.doc, "schema": p.type.schema(),
            "type": p.type.describe(), "lossy": p.lossy}


STATE_PORT = Port.out("genom_state", Struct(
    digest=Field(Str(), doc="interface digest"),
    tasks=Array(Struct(
        name=Str(), period_s=Optional(Float()), cycles=Int(),
        last_s=Field(Float(), doc="duration of the last cycle's codels"),
        max_s=Float(), mean_s=Float(),
        overruns=Field(Int(), doc="cycles that ran past their next deadline"),
        skipped=Field(Int(), doc="periods skipped after overruns (never run late)"),
        lateness_p50_s=Float(), lateness_p99_s=Float(), lateness_max_s=Float(),
        running=Field(Array(Str()), doc="activities running in this task"),
        scheduling=Field(Str(), doc="the task thread's scheduler: other, fifo:N, or other (fifo:N refused: why)"),
    )),
    activities=Array(Struct(id=Int(), service=Str(), state=Str(), status=Str())),
    ports=Field(Array(Struct(
        name=Str(),
        received=Field(Int(), doc="samples taken (valid; a sample already here is not counted again)"),
        dropped_invalid=Field(Int(), doc="samples dropped undelivered: not [timestamp, seq, value] with a "
                                         "finite timestamp, a 64-bit integer seq and a value of the port's type"),
        dropped_too_large=Field(Int(), doc="samples refused by size, undecoded (over max_payload_bytes)"),
        epochs=Field(Int(), doc="times the writer's seq went back (it restarted, or a forged sample): "
                                "new writer epochs begun, the earlier one's samples dropped"),
        remote=Field(Optional(Str()), doc="the COMPONENT/PORT it reads now (none: connected to nothing)"),
    )), [], doc="per in port, what it reads, received and dropped since the component started"),
), doc="Per task: codel durations, overruns, start lateness, running activities; per in port: samples "
       "received and dropped, and what it reads; the interface digest.")
"""The state port every component has (GenoM's ``genom_state``)."""


def _standard_services() -> tuple[Service, ...]:
    """The services every component has; the runtime implements them (no codels)."""
    return (
        Function("kill", doc="Interrupt every activity, run the tasks' stop codels, exit."),
        Function("abort_activity", inputs={"id": Field(int, doc="activity id")},
                 doc="Abort a running activity by id (it ends with genomz::interrupted)."),
        Function("connect_port", inputs={"local": Field(Str(), doc="in port name"),
                                         "remote": Field(Str(), doc="COMPONENT/PORT to read")},
                 outputs={"previous": Field(Optional(Str()), None,
                                            doc="the COMPONENT/PORT it read before (none: nowhere)")},
                 doc="Rewire an in port to another component's out port."),
    )


STANDARD_SERVICES = frozenset(s.name for s in _standard_services())

