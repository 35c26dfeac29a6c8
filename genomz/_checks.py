"""Load-time checks of a component declaration (docs/architecture.md, "The component model").

Each check raises :class:`genomz.model.DeclarationError` with a message that starts with the
component and names the culprit, so that a refused component says what to fix.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any, Iterable

from genomz._vocabulary import ETHER, NAMESPACES, PAUSE, START, DeclarationError, codel_parameters
from genomz.types import contains_opaque

Component = Attribute = Activity = Codel = Any
"""The declarations of :mod:`genomz.model`, which imports this module: the checks tell a
service's kind by its ``kind``, never by importing the classes."""


def check_component(c: Component) -> None:
    _check_identifier(c.name, f"component name {c.name!r}")
    _check_unique(c.name, "service", (s.name for s in c.services))
    _check_unique(c.name, "port", (p.name for p in c.ports))
    _check_unique(c.name, "task", (t.name for t in c.tasks))
    _check_unique(c.name, "exception", (e.name for e in c.exceptions))
    for p in c.ports:
        _check_identifier(p.name, f"{c.name}: port name {p.name!r}")
        if contains_opaque(p.type):
            raise DeclarationError(f"{c.name}: port {p.name}: an opaque value cannot travel")
        if p.direction not in ("in", "out"):
            raise DeclarationError(f"{c.name}: port {p.name}: direction must be 'in' or 'out', not {p.direction!r}")
    for t in c.tasks:
        if t.period_s is not None and not 0 < t.period_s < math.inf:
            raise DeclarationError(f"{c.name}: task {t.name}: period_s must be > 0 and finite, got {t.period_s}")
        if t.phase_s and (t.period_s is None or not 0 <= t.phase_s < t.period_s):
            raise DeclarationError(f"{c.name}: task {t.name}: phase_s must be in [0, period_s), got {t.phase_s}")
        if t.cycle is not None and t.period_s is None:
            raise DeclarationError(f"{c.name}: task {t.name}: a cycle codel needs a period")
        for codel in (t.start, t.stop, t.cycle):
            if codel:
                _check_codel(c, codel, f"task {t.name}", inputs=(), outputs=(), locals_=())
    for name, d in c.drivers.items():
        _check_identifier(name, f"{c.name}: driver name {name!r}")
        if not d.kinds:
            raise DeclarationError(f"{c.name}: driver {name} offers no kinds")
        if d.default is not None and d.default not in d.kinds:
            raise DeclarationError(f"{c.name}: driver {name}: default {d.default!r} is not one of "
                                   f"{', '.join(sorted(d.kinds))}")
    services = {s.name for s in c.services}
    exceptions = {e.name for e in c.exceptions}
    for s in c.services:
        _check_identifier(s.name, f"{c.name}: service name {s.name!r}")
        where = f"service {s.name}"
        for i in s.interrupts:
            if i not in services:
                raise DeclarationError(f"{c.name}: {where} interrupts unknown service {i!r}")
        for t in s.throws:
            short = t.split("::", 1)[1] if t.startswith(c.name + "::") else t
            if "::" not in short and short not in exceptions:
                raise DeclarationError(f"{c.name}: {where} throws undeclared exception {t!r}")
        if s.kind == "attribute":
            _check_attribute(c, s)
        elif s.kind == "function":
            if s.codel:
                _check_codel(c, s.codel, where, s.inputs, s.outputs, ())
        elif s.kind == "activity":
            _check_activity(c, s)
        for kind, struct in (("input", c.inputs_of(s)), ("output", c.outputs_of(s))):
            opaque = [n for n, f in struct.fields.items() if contains_opaque(f.type)]
            if opaque:
                raise DeclarationError(f"{c.name}: {where}: {kind} {opaque[0]!r} is opaque and cannot travel")


def _check_identifier(name: str, what: str) -> None:
    if not name or not name.replace("_", "a").isalnum() or name[0].isdigit():
        raise DeclarationError(f"{what}: must be a non-empty identifier (letters, digits, _)")


def _check_unique(comp: str, what: str, names: Iterable[str]) -> None:
    dup = [n for n, k in Counter(names).items() if k > 1]
    if dup:
        raise DeclarationError(f"{comp}: duplicate {what} name {dup[0]!r}")


def _check_attribute(c: Component, s: Attribute) -> None:
    for n in s.sets + s.gets:
        if n not in c.ids.fields:
            raise DeclarationError(f"{c.name}: attribute {s.name} names ids field {n!r}, which does not exist")
    if s.validate:
        _check_codel(c, s.validate, f"attribute {s.name} validate", s.sets, (), ())
        if s.validate.writes:
            raise DeclarationError(f"{c.name}: attribute {s.name} validate codel {s.validate.name} "
                                   f"must not write ({', '.join(s.validate.writes)})")


def _check_activity(c: Component, s: Activity) -> None:
    where = f"activity {s.name}"
    if not s.task:
        raise DeclarationError(f"{c.name}: {where} has no task (an activity must run in an exec task)")
    if s.task not in {t.name for t in c.tasks}:
        raise DeclarationError(f"{c.name}: {where} names unknown task {s.task!r}")
    if not s.body:
        raise DeclarationError(f"{c.name}: {where} has no codels")
    owners: dict[str, str] = {}
    for codel in s.body:
        _check_codel(c, codel, where, s.inputs, s.outputs, s.locals)
        for st in codel.states:
            if st == ETHER or st.startswith(PAUSE):
                raise DeclarationError(f"{c.name}: {where}: codel {codel.name} cannot run in state {st!r}")
            if st in owners:
                raise DeclarationError(f"{c.name}: {where}: state {st!r} has two codels, "
                                       f"{owners[st]} and {codel.name}")
            owners[st] = codel.name
    if START not in owners:
        raise DeclarationError(f"{c.name}: {where} has no codel for state 'start'")
    for codel in s.body:
        for target in codel.targets():
            if target != ETHER and target not in owners:
                raise DeclarationError(f"{c.name}: {where}: codel {codel.name} yields to undeclared state {target!r}")
    _check_reaches_ether(c.name, where, s)


def _check_reaches_ether(comp: str, where: str, s: Activity) -> None:
    """Every state must have a path to ``ether``, or its activity could never end."""
    edges = {st: codel.targets() for codel in s.body for st in codel.states}
    good = {ETHER}
    changed = True
    while changed:
        changed = False
        for st, targets in edges.items():
            if st not in good and targets & good:
                good.add(st)
                changed = True
    stuck = sorted(st for st in edges if st not in good)
    if stuck:
        raise DeclarationError(f"{comp}: {where}: state {stuck[0]!r} cannot reach 'ether'")


def _check_codel(c: Component, codel: Codel, where: str, inputs: Iterable[str],
                 outputs: Iterable[str], locals_: Iterable[str]) -> None:
    known = {
        "ids": set(c.ids.fields), "input": set(inputs), "output": set(outputs),
        "port": {p.name for p in c.ports}, "local": set(locals_), "driver": set(c.drivers),
    }
    label = f"{c.name}: {where}: codel {codel.name}"
    for name in codel.names():
        ns, _, member = name.partition(".")
        if ns not in NAMESPACES or not member:
            raise DeclarationError(f"{label}: parameter {name!r} must be one of "
                                   f"{', '.join(n + '.<name>' for n in NAMESPACES)}")
        if member not in known[ns]:
            raise DeclarationError(f"{label}: parameter {name!r} names nothing "
                                   f"(known {ns}: {', '.join(sorted(known[ns])) or 'none'})")
    for name in codel.writes:
        ns, _, member = name.partition(".")
        if ns in ("input", "driver"):
            raise DeclarationError(f"{label}: {ns} is read-only, cannot write {name!r} (declare it in reads)")
        if ns == "port" and c.port(member).direction == "in":
            raise DeclarationError(f"{label}: cannot write in port {member!r}")
    _check_signature(label, codel)
    for y in codel.yields:
        if y.startswith(PAUSE) and y[len(PAUSE):] in (ETHER, ""):
            raise DeclarationError(f"{label}: cannot yield {y!r}")


def _check_signature(label: str, codel: Codel) -> None:
    """The function's parameters are exactly the namespaces it declares, plus ``clock``."""
    try:
        params = set(codel_parameters(codel.fn))
    except (TypeError, ValueError) as e:
        raise DeclarationError(f"{label}: not a function ({e})") from e
    used = codel.namespaces()
    unknown = params - used - {"clock"}
    if unknown:
        raise DeclarationError(f"{label}: function parameter {sorted(unknown)[0]!r} names nothing "
                               f"it declares (declared: {', '.join(sorted(used)) or 'none'})")
    missing = used - params
    if missing:
        raise DeclarationError(f"{label}: declares {sorted(missing)[0]}.* but the function "
                               f"has no parameter {sorted(missing)[0]!r}")
