"""Deployment files: parsed and validated into a plain model before anything starts.

A deployment (TOML) says which components run, in which processes, on which clock, with which
drivers and parameters, over which Zenoh set-up (see ``docs/deployment.md``). :func:`load`
refuses a bad file with a :class:`DeploymentError` naming the file, the line and the key. It
reads the file alone: it loads no spec and imports no part of the runtime. Loading the specs
and checking the file against their declarations is the next step,
:func:`genomz.deploy.resolve.resolve`.
"""

from __future__ import annotations

import dataclasses
import json
import re
import tomllib
from pathlib import Path
from typing import Any

from genomz.deploy.project import project_root
from genomz.deploy.reader import (MAX_NESTING, REDACTED, DeploymentError, Reader, check_values, read_toml,
                                  redact)
from genomz.deploy.sections import (TOP, read_clock, read_components, read_cpus, read_foxglove, read_mission,
                                    read_processes, read_record, read_report, read_zenoh)
from genomz.deploy.specs import (RESTART_POLICIES, ComponentSpec, Cores, Deployment, FoxgloveSpec, MissionSpec,
                                 ProcessSpec, ProgressSpec, RecordSpec, ZenohSpec)
from genomz.deploy.wiring import wire
from genomz.excerpt import excerpt
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES, DEFAULT_NS

__all__ = [
    "Deployment", "ProcessSpec", "ComponentSpec", "ZenohSpec", "MissionSpec", "ProgressSpec", "RecordSpec", "FoxgloveSpec",
    "Cores", "DeploymentError", "load", "apply_override", "in_namespace", "with_namespace", "redact", "REDACTED", "RESTART_POLICIES",
]

NAMESPACE = re.compile(r"[A-Za-z0-9_\-]+")


def load(path: str | Path, overrides: list[str] | None = None) -> Deployment:
    """Parse, override (``key=value``) and validate a deployment file, on its own: its
    components' declarations are not loaded (:func:`genomz.deploy.resolve.resolve` does)."""
    file = Path(path)
    text, raw = read_toml(file)
    r = Reader(file, text)
    for o in overrides or []:
        apply_override(raw, o, r)
    return _validate(raw, r, file, text)


def apply_override(raw: dict, override: str, r: Reader | None = None) -> None:
    """``a.b.c=value``: set a key, the value read as JSON when it parses, else as a string;
    ``null`` removes the key (its default applies). ``process.NAME.key`` addresses a process by
    name."""
    key, sep, text = override.partition("=")
    if not sep or not key.strip():
        raise DeploymentError("--set", None, override, "expected key=value")
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        value = text
    except RecursionError:
        raise DeploymentError("--set", None, key, f"nested deeper than {MAX_NESTING} levels") from None
    parts = key.strip().split(".")
    node: Any = raw
    for i, part in enumerate(parts[:-1]):
        if isinstance(node, list):
            match = [p for p in node if isinstance(p, dict) and p.get("name") == part]
            if not match:
                raise DeploymentError("--set", None, key, f"no {'.'.join(parts[:i])} named {part!r}")
            node = match[0]
            continue
        node = node.setdefault(part, {})
        if not isinstance(node, (dict, list)):
            raise DeploymentError("--set", None, key, f"{'.'.join(parts[:i + 1])} is not a table")
    if isinstance(node, list):
        raise DeploymentError("--set", None, key, f"{'.'.join(parts[:-1])} is an array: name an element "
                                                   f"(process.NAME.key)")
    if value is None:
        node.pop(parts[-1], None)
    else:
        node[parts[-1]] = value


def in_namespace(d: Deployment, ns: str, given_by: str) -> Deployment:
    """The deployment run in namespace ``ns`` instead of its file's (``given_by``: ``--ns`` or
    ``$GENOMZ_NS``, said wherever the launcher names the namespace)."""
    if not NAMESPACE.fullmatch(ns):
        raise DeploymentError(given_by, None, "", f"namespace {excerpt(ns)!r} refused: expected letters, "
                                                  f"digits, - and _ only")
    return dataclasses.replace(d, namespace=ns, namespace_from=given_by, text=with_namespace(d.text, ns))


_TOP_NAMESPACE = re.compile(r"^namespace[ \t]*=.*$", re.M)
_FIRST_TABLE = re.compile(r"^[ \t]*\[", re.M)


def with_namespace(text: str, ns: str) -> str:
    """The file's ``text`` with ``namespace = "ns"`` at its top level (its own line replaced, or
    one put first), so that what the run folder keeps (and what ``genomz merge`` of a killed run
    reads) says where the run was; ``text`` itself if the result would not read back so."""
    table = _FIRST_TABLE.search(text)
    line = _TOP_NAMESPACE.search(text, 0, table.start() if table else len(text))
    given = f'namespace = "{ns}"'
    changed = text[:line.start()] + given + text[line.end():] if line else f"{given}\n{text}"
    try:
        ok = tomllib.loads(changed).get("namespace") == ns
    except tomllib.TOMLDecodeError:
        ok = False
    return changed if ok else text


def _validate(raw: dict, r: Reader, file: Path, text: str) -> Deployment:
    check_values(raw, r)
    r.known(raw, [], TOP)
    ns = r.get(raw, [], "namespace", str, DEFAULT_NS)
    if not NAMESPACE.fullmatch(ns):
        raise r.fail(["namespace"], "expected letters, digits, - and _ only")
    clock, rate, pace, priority, cpu_latency, stuck_after_s = read_clock(raw, r)
    max_payload_bytes = r.count(raw, [], "max_payload_bytes", DEFAULT_MAX_PAYLOAD_BYTES)
    zenoh = read_zenoh(raw, r)
    components = read_components(raw, r, max_payload_bytes)
    wires = wire(raw, r, components)
    processes = read_processes(raw, r, components)
    mission = read_mission(raw, r, components)
    record = read_record(raw, r, ns)
    foxglove = read_foxglove(raw, r)
    return Deployment(file, redact(text, list(zenoh.users.values())), ns, clock, rate, pace, zenoh, processes,
                      components, mission, record, read_report(raw, r), priority,
                      read_cpus(raw, r, processes, record, foxglove), cpu_latency, max_payload_bytes, stuck_after_s,
                      foxglove, project=project_root(file), reader=r, wires=wires)

