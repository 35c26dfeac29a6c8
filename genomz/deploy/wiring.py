"""Wiring: which out port each in port of a deployment reads (docs/deployment.md, "Connecting ports").

A declaration names no peer; the deployment says, reader first (as dora's ``inputs``, GenoM's
``connect_port(local, remote)``), in either of two places:

- ``[component.READER] connections = { IN_PORT = "WRITER/OUT_PORT" }``, one component's;
- ``[connect] "READER/IN_PORT" = "WRITER/OUT_PORT"``, the whole robot's in one table.

``WRITER`` alone means its out port of the in port's name. :func:`read_wiring` checks what needs
no declaration (the forms, both components in the deployment, one writer per in port);
:func:`check_wiring` what does (both ports exist, in to out, the same type); :func:`wire` does
both and leaves each component's connections as ``COMPONENT/PORT``. An in port connected to
nothing is no error (a tool may write it: ``genomz pub``), but :func:`unconnected_warnings`
says it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

from genomz.deploy.reader import Reader, did_you_mean, read_toml
from genomz.excerpt import excerpt
from genomz.model import Component, Port

if TYPE_CHECKING:
    from genomz.deploy.specs import ComponentSpec

__all__ = ["Wire", "read_wiring", "check_wiring", "wire", "file_wiring", "unconnected", "unconnected_warnings",
           "CONNECT"]

CONNECT = "connect"
"""The top-level table of the deployment's wiring."""
_PART = r"[A-Za-z0-9_\-]+"
_READER = re.compile(rf"({_PART})/({_PART})")
_WRITER = re.compile(rf"({_PART})(?:/({_PART}))?")


@dataclass(frozen=True)
class Wire:
    """In port ``reader/in_port`` reads out port ``writer/out_port``, said at ``path`` in the file."""

    reader: str
    in_port: str
    writer: str
    out_port: str
    path: tuple[Any, ...]

    @property
    def remote(self) -> str:
        return f"{self.writer}/{self.out_port}"

    def where(self) -> str:
        """Where the file says it, in its words: ``[connect]`` or ``component.NAME.connections``."""
        return "[connect]" if self.path[0] == CONNECT else ".".join(map(str, self.path[:3]))


def read_wiring(raw: Mapping[str, Any], r: Reader, components: list[str]) -> list[Wire]:
    """Every wire of the file, per component and in ``[connect]``, both ends among ``components``
    and each in port wired once; no declaration needed."""
    wires: dict[tuple[str, str], Wire] = {}
    for name in components:
        table = raw.get("component", {}).get(name)
        table = table if isinstance(table, dict) else {}
        path = ["component", name, "connections"]
        for local, remote in r.get(table, path[:2], "connections", dict, {}).items():
            _add(wires, _wire(r, path + [local], name, local, remote, components), r)
    for key, remote in r.get(raw, [], CONNECT, dict, {}).items():
        reader = _READER.fullmatch(key)
        if reader is None:
            raise r.fail([CONNECT, key], f'expected "COMPONENT/IN_PORT" = "COMPONENT/OUT_PORT", got {excerpt(key)!r}')
        path = [CONNECT, key]
        _known_component(r, path, reader.group(1), components)
        _add(wires, _wire(r, path, reader.group(1), reader.group(2), remote, components), r)
    return list(wires.values())


def _wire(r: Reader, path: list[Any], reader: str, local: str, remote: Any, components: list[str]) -> Wire:
    writer = _WRITER.fullmatch(remote) if isinstance(remote, str) else None
    if writer is None:
        raise r.fail(path, f"expected COMPONENT or COMPONENT/PORT, got {excerpt(remote)}")
    _known_component(r, path, writer.group(1), components)
    return Wire(reader, local, writer.group(1), writer.group(2) or local, tuple(path))


def _known_component(r: Reader, path: list[Any], name: str, components: list[str]) -> None:
    if name not in components:
        raise r.fail(path, f"unknown component {excerpt(name)!r}"
                     + (did_you_mean(name, components) or f" (one of {', '.join(components)})"))


def _add(wires: dict[tuple[str, str], Wire], w: Wire, r: Reader) -> None:
    first = wires.get((w.reader, w.in_port))
    if first is not None:
        raise r.fail(list(w.path), f"{w.reader}/{w.in_port} already reads {first.remote} ({first.where()}): "
                                   f"an in port has one writer")
    wires[(w.reader, w.in_port)] = w


def check_wiring(wires: list[Wire], r: Reader, declarations: Mapping[str, Component]) -> None:
    """Each wire goes from an out port to an in port of the same type."""
    for w in wires:
        path = list(w.path)
        local = _port(r, path, declarations[w.reader], w.in_port, "in")
        remote = _port(r, path, declarations[w.writer], w.out_port, "out")
        if local.type.describe() != remote.type.describe():
            raise r.fail(path, f"type mismatch: {w.reader}/{w.in_port} reads {excerpt(local.type.describe())}, "
                               f"{w.remote} writes {excerpt(remote.type.describe())}")


def _port(r: Reader, path: list[Any], decl: Component, name: str, direction: str) -> Port:
    port = next((p for p in decl.ports if p.name == name), None)
    if port is not None and port.direction == direction:
        return port
    if port is not None:
        raise r.fail(path, f"{decl.name}/{name} is an {port.direction} port: an in port reads an out port")
    names = [p.name for p in decl.ports if p.direction == direction]
    raise r.fail(path, f"{decl.name} has no {direction} port {excerpt(name)!r}"
                       + (did_you_mean(name, names) or f" (its {direction} ports: {', '.join(names) or 'none'})"))


def wire(raw: Mapping[str, Any], r: Reader, specs: Mapping[str, ComponentSpec]) -> list[Wire]:
    """Read the file's wiring and set each component's connections to what it reads
    (``IN_PORT -> WRITER/OUT_PORT``, from either place); the wires, which :func:`check_wiring`
    checks against the declarations once they are loaded (:mod:`genomz.deploy.resolve`)."""
    wires = read_wiring(raw, r, list(specs))
    for c in specs.values():
        c.connections = {w.in_port: w.remote for w in wires if w.reader == c.name}
    return wires


def file_wiring(path: str | Path) -> dict[str, dict[str, str]]:
    """What each component of deployment file ``path`` reads, ``{READER: {IN_PORT: WRITER/OUT_PORT}}``,
    its specs not loaded (so unchecked against the declarations): the robot's wiring for a test or
    a benchmark that hosts its components without the launcher."""
    file = Path(path)
    text, raw = read_toml(file)
    r = Reader(file, text)
    out: dict[str, dict[str, str]] = {}
    for w in read_wiring(raw, r, list(r.get(raw, [], "component", dict, {}))):
        out.setdefault(w.reader, {})[w.in_port] = w.remote
    return out


def unconnected(specs: Mapping[str, ComponentSpec]) -> list[tuple[str, str]]:
    """(component, in port) of every in port the deployment connects to nothing."""
    return [(n, p.name) for n, c in specs.items() if c.declaration is not None
            for p in c.declaration.ports if p.direction == "in" and p.name not in c.connections]


def unconnected_warnings(r: Reader, specs: Mapping[str, ComponentSpec]) -> list[str]:
    """A located line per unconnected in port: ``FILE:LINE: component.NAME: in port X reads nothing ...``."""
    return [str(r.fail(["component", name], f"in port {port} is connected to nothing "
                                            f"(it reads what connect_port or genomz pub gives it)"))
            for name, port in unconnected(specs)]
