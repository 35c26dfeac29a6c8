"""From the parsed tree to a resolved component: properties put in place, interfaces merged
(``provides``, ``uses``, genom3's implicit ``genom``), types mapped onto genomz types,
codel parameters given their source. Misplaced properties and bad initializers are syntax
errors (status 2), as genom3 reports them while parsing; the rest of the checks are in
:mod:`genomz.gen.check`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from genomz.gen import tree as t
from genomz.gen.scope import Scope, Unresolved
from genomz.types import Array, Optional, Struct, Type

__all__ = ["RParam", "RCodel", "RPort", "RTask", "RService", "RComponent", "build"]

PROPS = {
    "component": {"doc", "version", "lang", "email", "require", "codels-require", "clock-rate", "provides",
                  "uses", "throws"},
    "interface": {"doc", "version", "lang", "email", "require", "codels-require", "clock-rate", "provides",
                  "uses", "extends", "throws"},
    "task": {"doc", "period", "delay", "priority", "scheduling", "stack", "codel", "throws"},
    "port": {"doc"},
    "attribute": {"doc", "validate", "throws", "interrupts", "before", "after"},
    "function": {"doc", "validate", "throws", "interrupts", "before", "after", "codel", "local"},
    "activity": {"doc", "validate", "throws", "interrupts", "before", "after", "codel", "local", "task"},
}
"""Which property each construct takes."""
TIME_UNITS_S = {"s": 1.0, "ms": 1e-3, "us": 1e-6, None: 1.0}


@dataclass
class RParam:
    src: str
    """``ids``, ``local`` (a service parameter or local), ``port``, ``remote``, or ``unresolved``."""
    dir: str
    path: list[Any]
    name: str
    pos: t.Pos

    def ref(self) -> str:
        """What it designates: ``ids.body.mass``, ``local.x``, ``port.state``, ``ids`` (whole)."""
        names = [p for p in self.path if isinstance(p, str)]
        return ".".join([self.src, *names]) if names else self.src


@dataclass
class RCodel:
    name: str
    params: list[RParam]
    pos: t.Pos
    states: list[str] | None = None
    yields: list[str] = field(default_factory=list)
    is_async: bool = False
    owner: str = ""
    """``task:NAME`` or ``service:NAME``."""


@dataclass
class RPort:
    name: str
    direction: str
    multiple: bool
    type: Type
    doc: str
    pos: t.Pos


@dataclass
class RTask:
    name: str
    pos: t.Pos
    period_s: float | None = None
    delay_s: float | None = None
    priority: int | None = None
    stack: int | None = None
    codels: list[RCodel] = field(default_factory=list)
    throws: list[str] = field(default_factory=list)
    doc: str = ""


@dataclass
class RField:
    name: str
    type: Type
    doc: str | None = None
    default: Any = None
    has_default: bool = False
    path: list[Any] = field(default_factory=list)
    """For an attribute, the ids member it reads or writes."""


@dataclass
class RService:
    name: str
    kind: str
    pos: t.Pos
    task: str | None = None
    inputs: list[RField] = field(default_factory=list)
    outputs: list[RField] = field(default_factory=list)
    locals: list[RField] = field(default_factory=list)
    throws: list[str] = field(default_factory=list)
    interrupts: list[tuple[str, t.Pos]] = field(default_factory=list)
    before: list[str] = field(default_factory=list)
    after: list[str] = field(default_factory=list)
    validate: RCodel | None = None
    codels: list[RCodel] = field(default_factory=list)
    doc: str = ""
    origin: str = ""
    """The interface it comes from (``genom`` for the standard services), or ``""``."""


@dataclass
class RComponent:
    name: str
    kind: str
    pos: t.Pos
    version: str | None = None
    lang: str | None = None
    email: str | None = None
    doc: str = ""
    require: list[str] = field(default_factory=list)
    codels_require: list[str] = field(default_factory=list)
    clock_rate_s: float | None = None
    provides: list[str] = field(default_factory=list)
    uses: list[str] = field(default_factory=list)
    extends: list[str] = field(default_factory=list)
    ids: list[RField] = field(default_factory=list)
    ids_pos: dict[str, t.Pos] = field(default_factory=dict)
    ports: list[RPort] = field(default_factory=list)
    tasks: list[RTask] = field(default_factory=list)
    services: list[RService] = field(default_factory=list)
    exceptions: list[tuple[str, Struct]] = field(default_factory=list)
    unresolved_interfaces: list[str] = field(default_factory=list)

    def ids_struct(self) -> Struct:
        return Struct({f.name: f.type for f in self.ids})


def build(spec: t.Specification, scope: Scope) -> list[RComponent]:
    """Every component and interface of ``spec``, resolved, in order."""
    scope.declare_all("", [s for s in spec.statements if not isinstance(s, t.ComponentD)])
    for c in _components(spec):
        scope.declare_all(c.name, [s for s in c.body if _is_idl(s)])
        ids = [m for s in c.body if isinstance(s, t.Ids) for m in s.members]
        for m in ids:
            scope.declare_nested(f"{c.name}::ids", m.type)
    scope.evaluate_constants()
    built: dict[str, RComponent] = {}
    for c in _components(spec):
        built[c.name] = _Builder(c, scope, built).build()
    return list(built.values())


def _components(spec: t.Specification) -> list[t.ComponentD]:
    return [s for s in spec.statements if isinstance(s, t.ComponentD)]


def _is_idl(s: Any) -> bool:
    return isinstance(s, (list, t.Module, t.Typedef, t.Native, t.Const, t.ExceptionD, t.TypeStatement))


def _doc(props: list[t.Prop]) -> str:
    return "\n".join(p.value[0] for p in props if p.name == "doc")


class _Builder:
    def __init__(self, c: t.ComponentD, scope: Scope, others: dict[str, RComponent]):
        self.c, self.scope, self.others = c, scope, others
        self.r = others.get(c.name) or RComponent(c.name, c.kind, c.pos)
        self.named_at: dict[str, t.Pos] = {}
        """Where each interface this one provides or extends is named."""

    def build(self) -> RComponent:
        r, c = self.r, self.c
        self._ids()
        for s in c.body:
            if isinstance(s, t.Prop):
                self._component_prop(s)
        for s in c.body:
            if isinstance(s, t.Port):
                self._port(s)
            elif isinstance(s, t.Task):
                self._task(s)
            elif isinstance(s, t.ExceptionD):
                r.exceptions.append((s.name, self.scope.genomz_type(t.Named(s.name, s.pos), c.name)))
            elif isinstance(s, list):
                for e in s:
                    if isinstance(e, t.ExceptionD):
                        r.exceptions.append((e.name, self.scope.genomz_type(t.Named(e.name, e.pos), c.name)))
        for s in c.body:
            if isinstance(s, t.Service):
                self._service(s)
        for name in r.provides + r.extends:
            self._merge_interface(name, provided=True, pos=self.named_at.get(name))
        return r

    # -- component level --
    def _ids(self) -> None:
        r = self.r
        for s in self.c.body:
            if isinstance(s, t.Ids):
                for m in s.members:
                    if m.name in r.ids_pos:
                        raise t.GenError(m.pos, f"duplicate ids member {m.name}")
                    r.ids.append(RField(m.name, self.scope.genomz_type(m.type, f"{r.name}::ids", m.pos)))
                    r.ids_pos[m.name] = m.pos
        self.scope.declare(r.name, "ids", r.ids_struct())

    def _component_prop(self, p: t.Prop) -> None:
        r = self.r
        self._allowed(p, r.kind, r.name)
        v = p.value
        if p.name in ("version", "lang", "email"):
            setattr(r, p.name, v[0])
        elif p.name == "doc":
            r.doc = "\n".join(filter(None, [r.doc, v[0]]))
        elif p.name == "require":
            r.require += v[0]
        elif p.name == "codels-require":
            r.codels_require += v[0]
        elif p.name == "clock-rate":
            rate = self._duration(v, p.pos)
            if r.clock_rate_s is not None and rate != r.clock_rate_s:
                raise t.GenError(p.pos, f"conflicting clock-rate for {r.name}")
            r.clock_rate_s = rate
        elif p.name in ("provides", "uses", "extends"):
            getattr(r, p.name).extend(n for n in v[0] if n not in getattr(r, p.name))
            self.named_at.update((n, p.pos) for n in v[0] if n not in self.named_at)
            if p.name == "uses":
                for name in v[0]:
                    self._merge_interface(name, provided=False, pos=p.pos)

    def _allowed(self, p: t.Prop, kind: str, name: str) -> None:
        if p.name not in PROPS[kind]:
            raise t.GenError(p.pos, f"{p.name} property not allowed in {kind} {name}", 2)

    def _duration(self, v: list, pos: t.Pos) -> float | None:
        value = self.scope.value(v[0], self.r.name, pos)
        unit = v[1][1] if len(v) > 1 else None
        return None if value is None else float(value) * TIME_UNITS_S[unit]

    def _merge_interface(self, name: str, provided: bool, pos: t.Pos | None = None) -> None:
        r = self.r
        other = self.others.get(name)
        if other is None:
            if name == "genom":
                return
            self.scope.missing(name, pos or r.pos, "interface")
            if name not in r.unresolved_interfaces:
                r.unresolved_interfaces.append(name)
            return
        if other.kind != "interface":
            raise t.GenError(pos or r.pos, f"{name} is not an interface")
        if other.clock_rate_s is not None:
            if r.clock_rate_s is not None and r.clock_rate_s != other.clock_rate_s:
                raise t.GenError(pos or r.pos, f"conflicting clock-rate in {r.name} from {name}")
            r.clock_rate_s = other.clock_rate_s
        if not provided:
            return
        for f in other.ids:
            if f.name in r.ids_pos:
                raise t.GenError(r.ids_pos[f.name], f"ids member {f.name} conflicts with interface {name}")
            r.ids.append(f)
            r.ids_pos[f.name] = other.ids_pos[f.name]
        own_ports = {p.name for p in r.ports}
        r.ports += [p for p in other.ports if p.name not in own_ports]
        own = {s.name for s in r.services}
        r.services += [RService(**{**s.__dict__, "origin": s.origin or name}) for s in other.services
                       if s.name not in own]
        known = {e for e, _ in r.exceptions}
        r.exceptions += [e for e in other.exceptions if e[0] not in known]
        for n in other.unresolved_interfaces:
            if n not in r.unresolved_interfaces:
                r.unresolved_interfaces.append(n)

    # -- ports and tasks --
    def _port(self, p: t.Port) -> None:
        r = self.r
        for prop in p.props:
            self._allowed(prop, "port", p.name)
        if any(q.name == p.name for q in r.ports):
            raise t.GenError(p.pos, f"duplicate port {p.name}")
        r.ports.append(RPort(p.name, p.direction, p.multiple, self.scope.genomz_type(p.type, r.name, p.pos),
                             _doc(p.props), p.pos))

    def _task(self, task: t.Task) -> None:
        r = self.r
        if any(x.name == task.name for x in r.tasks):
            raise t.GenError(task.pos, f"duplicate task {task.name}")
        rt = RTask(task.name, task.pos, doc=_doc(task.props))
        for p in task.props:
            self._allowed(p, "task", task.name)
            if p.name == "period":
                rt.period_s = self._duration(p.value, p.pos)
            elif p.name == "delay":
                rt.delay_s = self._duration(p.value, p.pos)
            elif p.name == "priority":
                rt.priority = self.scope.value(p.value[0], r.name, p.pos)
            elif p.name == "stack":
                size = self.scope.value(p.value[0], r.name, p.pos)
                unit = p.value[1][1] if len(p.value) > 1 else None
                rt.stack = None if size is None else size * {"k": 1024, "m": 2**20, "M": 2**20, None: 1}[unit]
            elif p.name == "throws":
                rt.throws += [n for n, _ in p.value]
            elif p.name == "codel":
                codel = p.value[0]
                if codel.states is None:
                    raise t.GenError(codel.pos, f"codel {codel.name} in task {task.name} needs states", 2)
                rt.codels.append(self._codel(codel, f"task:{task.name}", []))
        r.tasks.append(rt)

    # -- services --
    def _service(self, s: t.Service) -> None:
        r = self.r
        if any(x.name == s.name and not x.origin for x in r.services):
            raise t.GenError(s.pos, f"duplicate service {s.name}")
        rs = RService(s.name, s.kind, s.pos, doc=_doc(s.props))
        self._parameters(s, rs)
        for p in s.props:
            self._allowed(p, s.kind, s.name)
            if p.name == "task":
                rs.task = p.value[0]
            elif p.name == "throws":
                rs.throws += [n for n, _ in p.value]
            elif p.name == "interrupts":
                rs.interrupts += [(n, p.pos) for n in p.value[0]]
            elif p.name in ("before", "after"):
                getattr(rs, p.name).extend(p.value[0])
            elif p.name == "local":
                type_, declarators = p.value
                for name, dims in declarators:
                    rs.locals.append(RField(str(name), self.scope.genomz_type(
                        t.ArrayT(type_, dims) if dims else type_, r.name, p.pos)))
        locals_ = [f.name for f in rs.inputs + rs.outputs + rs.locals]
        for p in s.props:
            if p.name == "validate":
                rs.validate = self._codel(p.value[0], f"service:{s.name}", locals_)
            elif p.name == "codel":
                rs.codels.append(self._codel(p.value[0], f"service:{s.name}", locals_))
        r.services = [x for x in r.services if x.name != s.name] + [rs]

    def _parameters(self, s: t.Service, rs: RService) -> None:
        for p in s.params:
            if s.kind == "attribute":
                type_ = self._ids_type(p.path, p.pos)
            else:
                type_ = self.scope.genomz_type(p.type, self.r.name, p.pos)
            default, doc, has = self.scope.initial(type_, p.init, self.r.name)
            path = [x if isinstance(x, str) else self.scope.value(x[1], self.r.name, p.pos) for x in p.path]
            f = RField(p.name, type_, doc, default, has, path)
            if p.dir in ("in", "inout"):
                rs.inputs.append(f)
            if p.dir in ("out", "inout"):
                rs.outputs.append(RField(p.name, type_, doc, None, False, path))

    def _ids_type(self, path: list[Any], pos: t.Pos) -> Type:
        """The type of an ids member path (``body.mass``, ``b[2].c``)."""
        type_: Type = self.r.ids_struct()
        for part in path:
            type_ = _member_type(type_, part, pos)
        return type_

    # -- codels --
    def _codel(self, codel: t.Codel, owner: str, locals_: list[str]) -> RCodel:
        params = [self._codel_param(p, owner, locals_) for p in codel.params]
        states = None if codel.states is None else [str(e) for e in codel.states]
        return RCodel(codel.name, params, codel.pos, states, [str(e) for e in codel.yields], codel.is_async, owner)

    def _codel_param(self, p: t.CodelParam, owner: str, locals_: list[str]) -> RParam:
        if not p.path:
            if p.rename != "ids":
                raise t.GenError(p.pos, f"unknown parameter ::{p.rename}")
            return RParam("ids", p.dir, [], "ids", p.pos)
        base = p.base
        if p.src is not None:
            self._check_source(p.src, base, p, owner, locals_)
            return RParam(p.src, p.dir, p.path, p.name, p.pos)
        found = [src for src, names in (("ids", self.r.ids_pos), ("local", locals_ if owner.startswith("service") else []),
                                        ("port", [q.name for q in self.r.ports])) if base in names]
        if len(found) > 1:
            raise t.GenError(p.pos, f"missing source qualifier for parameter {base}")
        if not found:
            if self.r.unresolved_interfaces and self.scope.opaque_missing:
                self.scope.missing(base, p.pos, "parameter")
                return RParam("unresolved", p.dir, p.path, p.name, p.pos)
            raise t.GenError(p.pos, f"unknown parameter {base}")
        return RParam(found[0], p.dir, p.path, p.name, p.pos)

    def _check_source(self, src: str, base: str, p: t.CodelParam, owner: str, locals_: list[str]) -> None:
        if src == "remote":
            return  # remotes are the services of used interfaces, called through genomz's client
        known = {"ids": list(self.r.ids_pos), "local": locals_, "port": [q.name for q in self.r.ports]}[src]
        if base not in known and not (self.r.unresolved_interfaces and self.scope.opaque_missing):
            raise t.GenError(p.pos, f"unknown {src} parameter {base}")


def _member_type(type_: Type, part: Any, pos: t.Pos) -> Type:
    """The type of member (a name) or element (``("index", expr)``) ``part`` of ``type_``."""
    while isinstance(type_, Optional):
        type_ = type_.item
    if isinstance(type_, Unresolved):
        return type_
    if isinstance(part, str):
        if isinstance(type_, Struct) and part in type_.fields:
            return type_.fields[part].type
        raise t.GenError(pos, f"unknown ids member {part}")
    if isinstance(type_, Array):
        return type_.item
    raise t.GenError(pos, "not an array")
