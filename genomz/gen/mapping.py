"""A resolved GenoM3 component as a :class:`genomz.model.Component`, its codels taken from a
Python package by the names the ``.gen`` gives them.

The mapping (docs/genom3.md): ids members → ids fields (their initial value and doc: the
default and doc of the attribute parameter that sets them); ports → ports (``multiple``
ones as one port); tasks → exec tasks, their permanent codels as start/stop codels, or, when
they form a longer state machine, as start/cycle/stop codels that run it; attributes →
attributes (those reaching into members of ids members → functions doing the copy);
functions and activities → the same, codel parameters → the codel's reads and writes
(``in`` reads, ``out`` writes, ``inout`` both; a service parameter is ``input.x`` or
``output.x``, a local ``local.x``, an ids member ``ids.x``, a port ``port.p``). genom3's
implicit ``genom`` interface is genomz's standard services and ``genom_state`` port.
Every service may throw ``not_implemented``, what a generated codel stub throws.
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType
from typing import Any, Callable, Iterable

from genomz.gen.build import RCodel, RComponent, RField, RService, RTask
from genomz.gen.compose import codels_beside, codels_path, copying_function, fsm_task, sequence, validated
from genomz.model import (
    Activity, Attribute, Codel, Component, DeclarationError, ExceptionDecl, Field, Function, Port, Task,
)

__all__ = ["NOT_IMPLEMENTED", "to_component", "component_from_gen", "codels_of_package", "codel_access", "codel_names"]

NOT_IMPLEMENTED = "not_implemented"
"""The exception a generated codel stub throws until it is written."""
NOT_IMPLEMENTED_DOC = "a codel is not written yet (a generated stub)"

CodelLookup = Callable[[str], Callable[..., Any]]


def codels_of_package(package: str, wanted: Iterable[str]) -> dict[str, Callable[..., Any]]:
    """The functions named ``wanted`` in ``package`` or its modules; a :class:`DeclarationError`
    names those it lacks."""
    try:
        root = importlib.import_module(package)
    except ImportError as e:
        raise DeclarationError(f"--codels {package}: no such package ({e})") from None
    modules = [root]
    for info in pkgutil.iter_modules(getattr(root, "__path__", [])):
        modules.append(importlib.import_module(f"{package}.{info.name}"))
    return _functions_in(modules, wanted, f"--codels {package}", "in the package or one of its modules")


def _functions_in(modules: list[ModuleType], wanted: Iterable[str], label: str, where: str) -> dict[str, Callable[..., Any]]:
    """The functions named ``wanted`` in the first of ``modules`` that has each; a
    :class:`DeclarationError` (``label: no codel ...``) names those none has."""
    found: dict[str, Callable[..., Any]] = {}
    for name in wanted:
        fn = next((getattr(m, name) for m in modules if callable(getattr(m, name, None))), None)
        if fn is not None:
            found[name] = fn
    missing = sorted(set(wanted) - set(found))
    if missing:
        raise DeclarationError(f"{label}: no codel {', '.join(missing)} (a function of that name, {where})")
    return found


def codel_access(c: RComponent, codel: RCodel, service: RService | None) -> tuple[list[str], list[str]]:
    """What a codel reads and writes, as genomz names (``ids.x``, ``input.y``, ``port.p``)."""
    reads: list[str] = []
    writes: list[str] = []
    inputs = {f.name for f in service.inputs} if service else set()
    outputs = {f.name for f in service.outputs} if service else set()
    locals_ = {f.name for f in service.locals} if service else set()
    in_ports = {p.name for p in c.ports if p.direction == "in"}
    for p in codel.params:
        reading, writing = p.dir in ("in", "inout"), p.dir in ("out", "inout")
        names: list[tuple[str, bool, bool]] = []
        if p.src == "ids":
            tops = [p.path[0]] if p.path else [f.name for f in c.ids]
            names = [(f"ids.{n}", reading, writing) for n in tops]
        elif p.src == "port":
            names = [(f"port.{p.path[0]}", reading or p.path[0] in in_ports, writing and p.path[0] not in in_ports)]
        elif p.src == "local":
            base = p.path[0]
            if base in locals_:
                names = [(f"local.{base}", reading, writing)]
            else:
                names = [(f"input.{base}", reading and base in inputs, False),
                         (f"output.{base}", False, writing and base in outputs)]
                if base in inputs and base not in outputs and writing:
                    names.append((f"input.{base}", True, False))
        for name, r, w in names:
            if r and name not in reads:
                reads.append(name)
            if w and name not in writes:
                writes.append(name)
    return reads, writes


def to_component(c: RComponent, codel: CodelLookup) -> Component:
    """``c`` as a genomz declaration, checked; codels from ``codel(name)``."""
    comp = Component(
        name=c.name, doc=c.doc, version=c.version or "0.1.0", ids=ids_fields(c),
        ports=[Port(p.name, p.type, p.direction, p.doc) for p in c.ports if p.name != "genom_state"],
        tasks=[_task(c, t, codel) for t in c.tasks],
        services=[_service(c, s, codel) for s in c.services if s.origin != "genom"],
        exceptions=[ExceptionDecl(name, **detail.fields) for name, detail in c.exceptions]
        + [ExceptionDecl(NOT_IMPLEMENTED, doc=NOT_IMPLEMENTED_DOC)],
    )
    return comp.check()


def ids_fields(c: RComponent) -> dict[str, Field]:
    """The ids as genomz fields: initial value and doc from the attribute parameter setting
    each member (GenoM3 gives ids members neither), else the type's own default."""
    defaults = _attribute_defaults(c)
    return {f.name: Field(f.type, *defaults.get(f.name, (f.type.default(), ""))) for f in c.ids}


def _attribute_defaults(c: RComponent) -> dict[str, tuple[Any, str]]:
    """Per ids member: the default and doc an attribute parameter setting it gives."""
    found: dict[str, tuple[Any, str]] = {}
    for s in c.services:
        if s.kind != "attribute":
            continue
        for f in s.inputs + s.outputs:
            if len(f.path) == 1 and f.path[0] not in found and (f.has_default or f.doc):
                ids_field = next(x for x in c.ids if x.name == f.path[0])
                default = f.default if f.has_default else ids_field.type.default()
                found[f.path[0]] = (default, f.doc or "")
    return found


# -- tasks and services -----------------------------------------------------------------------

def _task(c: RComponent, t: RTask, lookup: CodelLookup) -> Task:
    return fsm_task(t.name, t.period_s, [_codel(c, k, None, lookup) for k in t.codels], t.doc)


def _codel(c: RComponent, k: RCodel, service: RService | None, lookup: CodelLookup) -> Codel:
    reads, writes = codel_access(c, k, service)
    if k.states is None:
        return Codel(lookup(k.name), reads=reads, writes=writes)
    return Codel(lookup(k.name), states=k.states, yields=k.yields, reads=reads, writes=writes)


def fields(fields: list[RField]) -> dict[str, Field]:
    """Service parameters as genomz fields (type, default when given, doc)."""
    return {f.name: Field(f.type, f.default, f.doc or "") if f.has_default else Field(f.type, doc=f.doc or "")
            for f in fields}


def service_common(c: RComponent, s: RService) -> dict:
    """What every kind of service declares: doc, throws (``not_implemented`` too), interrupts."""
    names = [n for n, _ in s.interrupts]
    if "all" in names:
        names = [x.name for x in c.services if x.kind == "activity" and x.origin != "genom"]
    return dict(doc=s.doc, throws=[*s.throws, NOT_IMPLEMENTED], interrupts=names)


def is_plain_attribute(c: RComponent, s: RService) -> bool:
    """An attribute genomz has as such: its parameters are whole ids members, not renamed,
    and its validate codel writes nothing."""
    whole = all(len(f.path) == 1 and f.path[0] == f.name for f in s.inputs + s.outputs)
    return whole and not (s.validate and codel_access(c, s.validate, s)[1])


def _service(c: RComponent, s: RService, lookup: CodelLookup) -> Attribute | Function | Activity:
    common = service_common(c, s)
    validate = _codel(c, s.validate, s, lookup) if s.validate else None
    if s.kind == "attribute" and is_plain_attribute(c, s):
        return Attribute(s.name, sets=[f.name for f in s.inputs], gets=[f.name for f in s.outputs],
                         validate=validate, inputs_doc={f.name: f.doc for f in s.inputs if f.doc}, **common)
    if s.kind == "attribute":
        return copying_function(s.name, fields(s.inputs), fields(s.outputs),
                                {f.name: f.path for f in s.inputs + s.outputs}, validate, **common)
    codels = [_codel(c, k, s, lookup) for k in s.codels]
    if s.kind == "function":
        steps = ([validate] if validate else []) + codels
        if len(steps) == 1 and not s.locals:
            codel: Codel | None = steps[0]
        else:
            codel = sequence(f"{s.name}_codels", steps, fields(s.locals)) if steps else None
        return Function(s.name, codel=codel, inputs=fields(s.inputs), outputs=fields(s.outputs), **common)
    if validate is not None:
        codels = [validated(validate, k) if "start" in k.states else k for k in codels]
    return Activity(s.name, s.task, codels, inputs=fields(s.inputs), outputs=fields(s.outputs),
                    locals=fields(s.locals), **common)


def component_from_gen(path: str, package: str | None, include_dirs: Iterable[str] = (),
                       defines: Iterable[str] = (), opaque_missing: bool = False) -> Component:
    """``genomz run FILE.gen [--codels PACKAGE]``: the file's component with the package's codels,
    or without a package those of the project's rule (:func:`~genomz.gen.compose.codels_path`);
    a :class:`DeclarationError` says why it cannot be hosted."""
    from genomz.gen import GenError, load
    try:
        loaded = load(path, list(include_dirs), list(defines), opaque_missing)
    except GenError as e:
        raise DeclarationError(str(e)) from None
    c = loaded.main()
    if c is None or c.kind != "component":
        raise DeclarationError(f"{path}: declares no component")
    functions = codels_of_package(package, codel_names(c)) if package else _codels_by_rule(path, c)
    return to_component(c, functions.__getitem__)


def _codels_by_rule(path: str, c: RComponent) -> dict[str, Callable[..., Any]]:
    """The codels of ``c`` in ``codels/<name>/codels.py`` of the project (no ``--codels`` given)."""
    try:
        module = codels_beside(path, c.name)
    except DeclarationError as e:
        raise DeclarationError(f"{e}; or give --codels PACKAGE") from None
    return _functions_in([module], codel_names(c), str(codels_path(path, c.name)), "in that file")


def codel_names(c: RComponent) -> list[str]:
    """Every codel the component's tasks and services name, once each, in order."""
    names: list[str] = []
    for codel in [k for t in c.tasks for k in t.codels] + [
            k for s in c.services if s.origin != "genom" for k in ([s.validate] if s.validate else []) + s.codels]:
        if codel.name not in names:
            names.append(codel.name)
    return names
