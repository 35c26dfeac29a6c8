"""Resolving a deployment: its component specs loaded, and what the file says checked against
their declarations and the runtime (docs/deployment.md, "Checking a deployment").

:func:`genomz.deploy.model.load` reads and validates the file alone: it imports neither the
runtime nor any spec. :func:`resolve` is the second step, which ``genomz check`` and ``genomz
launch`` take after it: the deployment's project put on the import path (:mod:`genomz.deploy.project`),
the specs loaded first in a child process, bounded (a spec that exits or hangs at import is
refused), then here within the same bound; then :func:`check_resolved`, the one place where a
deployment is checked against its components' declarations. Every refusal is located in the
file, as the first step's are.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path
from typing import Any

from genomz.deploy.project import use_project
from genomz.deploy.reader import DeploymentError, Reader, did_you_mean
from genomz.deploy.specs import ComponentSpec, Deployment, MissionSpec
from genomz.deploy.wiring import check_wiring
from genomz.excerpt import excerpt
from genomz.model import Component, DeclarationError
from genomz.runtime.drivers import driver_choices
from genomz.runtime.loader import (LOAD_TIMEOUT_S, LoadTimeout, describe_load_error, load_component_within,
                                  probe_components, spec_file)
from genomz.runtime.lockstep import STUCK_AFTER_S
from genomz.runtime.scheduling import check_priority
from genomz.types import ValidationError, fields_of

__all__ = ["resolve", "check_resolved", "DeploymentError"]


def resolve(d: Deployment, load_timeout_s: float = LOAD_TIMEOUT_S) -> Deployment:
    """``d`` with its components' declarations, once every check against them and the runtime
    passed; else a located :class:`DeploymentError`."""
    r = d.reader if d.reader is not None else Reader(d.file, d.text)
    try:
        check_priority(d.realtime_priority)
    except ValueError as e:
        raise r.fail(["clock", "priority"], str(e)) from None
    use_project(d.project)
    resolved = dataclasses.replace(d, components=_declared(d, r, load_timeout_s),
                                   stuck_after_s=d.stuck_after_s or STUCK_AFTER_S)
    check_resolved(resolved, r)
    return resolved


def check_resolved(d: Deployment, r: Reader) -> None:
    """Every check of a deployment against its components' declarations (params, connections,
    drivers, the mission's call and progress) and the modules it names (report, Foxglove view):
    the one place where such checks go."""
    for name, c in d.components.items():
        _check_component(r, ["component", name], c, _declaration(d, name))
    check_wiring(d.wires, r, {name: _declaration(d, name) for name in d.components})
    if d.mission is not None:
        _check_mission(r, d, d.mission)
    if d.report is not None:
        _check_module(d.report, ["report", "module"], r)
    if d.foxglove is not None and d.foxglove.view is not None:
        _check_module(d.foxglove.view, ["foxglove", "view"], r)


def _declared(d: Deployment, r: Reader, load_timeout_s: float) -> dict[str, ComponentSpec]:
    """The components with their declarations and the file each spec was found in."""
    bases = [d.base, d.project]
    specs = list(dict.fromkeys(c.spec for c in d.components.values()))
    refused = probe_components(specs, bases, load_timeout_s)
    out = {}
    for name, c in d.components.items():
        path = ["component", name]
        if c.spec in refused:
            raise r.fail(path + ["spec"], refused[c.spec])
        out[name] = dataclasses.replace(c, declaration=_load(c.spec, bases, r, path, load_timeout_s),
                                        path=spec_file(c.spec, bases))
    return out


def _load(spec: str, bases: list[Path], r: Reader, path: list[Any], load_timeout_s: float) -> Component:
    """The declaration ``spec`` holds, loaded here within the same bound as in the child that
    loaded it first (a spec that behaves otherwise here, exits or hangs, still cannot end or
    freeze the checker)."""
    try:
        decl = load_component_within(spec, bases, load_timeout_s)
    except LoadTimeout as e:
        raise r.fail(path + ["spec"], str(e)) from None
    except (Exception, SystemExit) as e:  # the user's module failed: say so, located
        raise r.fail(path + ["spec"], describe_load_error(spec, e)) from None
    if decl.name != path[-1]:
        raise r.fail(path, f"the spec declares component {decl.name!r}, not {path[-1]!r}")
    return decl


def _declaration(d: Deployment, component: str) -> Component:
    decl = d.components[component].declaration
    assert decl is not None, "resolved deployments carry every declaration"
    return decl


def _check_component(r: Reader, path: list, c: ComponentSpec, decl: Component) -> None:
    try:
        decl.ids.validate(c.params, "")
    except ValidationError as e:
        raise r.fail(path + ["params"] + ([e.path] if e.path else []), e.reason) from e
    try:
        driver_choices(decl, c.drivers)
    except DeclarationError as e:
        slot = next((s for s in c.drivers if s in str(e)), None)
        raise r.fail(path + ["drivers"] + ([slot] if slot else []), str(e).split(": ", 1)[1]) from e


def _check_mission(r: Reader, d: Deployment, m: MissionSpec) -> None:
    comp, _, service = m.call.partition(".")
    decl = _declaration(d, comp)
    try:
        s = decl.service(service)
    except KeyError:
        raise r.fail(["mission", "call"], f"{comp} has no service {excerpt(service)!r}"
                     + did_you_mean(service, [x.name for x in decl.services])) from None
    try:
        decl.inputs_of(s).validate(m.args, "")
    except ValidationError as e:
        raise r.fail(["mission", "args"] + ([e.path] if e.path else []), e.reason) from e
    if m.progress is None:
        return
    path = ["mission", "progress"]
    comp, _, port = m.progress.port.partition("/")
    decl = _declaration(d, comp)
    outs = [x.name for x in decl.ports if x.direction == "out"]
    if port not in outs:
        raise r.fail(path + ["port"], f"{comp} has no out port {excerpt(port)!r}" + did_you_mean(port, outs))
    known = list(fields_of(decl.port(port).type))
    for i, f in enumerate(m.progress.fields):
        if f not in known:
            raise r.fail(path + ["fields", str(i)], f"{m.progress.port} has no field {excerpt(f)!r}"
                         + did_you_mean(f, known))


def _check_module(module: str, path: list[str], r: Reader) -> None:
    """A module the deployment names can be found from its project (its packages are imported
    to find it)."""
    try:
        found = importlib.util.find_spec(module)  # imports the packages above it
    except (Exception, SystemExit) as e:
        raise r.fail(path, f"cannot find {module}: {type(e).__name__}: {excerpt(str(e))}") from None
    if found is None:
        raise r.fail(path, f"no module {module!r}")
