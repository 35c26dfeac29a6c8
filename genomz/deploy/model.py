"""Deployment files: parsed and validated into a plain model before anything starts.

A deployment (TOML) says which components run, in which processes, on which clock, with which
drivers and parameters, over which Zenoh set-up (see ``docs/deployment.md``). :func:`load`
refuses a bad file with a :class:`DeploymentError` naming the file, the line and the key.
"""

from __future__ import annotations

import datetime
import difflib
import json
import math
import re
import stat
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from genomz.model import Component, DeclarationError
from genomz.runtime.drivers import driver_choices
from genomz.runtime.loader import LOAD_TIMEOUT_S, describe_load_error, load_component, probe_components
from genomz.runtime.lockstep import STUCK_AFTER_S
from genomz.runtime.scheduling import check_priority
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES, excerpt
from genomz.types import ValidationError, fields_of

__all__ = [
    "Deployment", "ProcessSpec", "ComponentSpec", "ZenohSpec", "MissionSpec", "ProgressSpec", "RecordSpec",
    "DeploymentError", "load", "apply_override", "RESTART_POLICIES",
]

RESTART_POLICIES = ("never", "on-failure", "always")
ACL_RIGHTS = ("read", "call", "write")
REDACTED = "<redacted>"
"""What the run folder's copy of a deployment file shows in place of each password."""
MAX_FILE_BYTES = 1 << 20
"""The largest deployment file read."""
MAX_NESTING = 32
"""The deepest nesting of arrays and tables a deployment file may have."""
NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_\-]{0,63}")
"""A process or component name: it names files in the run folder and key chunks in Zenoh."""
RESERVED_PROCESS_NAMES = ("launcher", "recorder")
"""Their files in the run folder (``launcher.tap``, ``recorder.log``) are the launcher's own."""
RECORD_FILE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,127}\.mcap")
USER_FILE_SEPARATOR = ":"
"""Between a user name and its password in the router's user file (zenoh splits at the first)."""


class DeploymentError(ValueError):
    """A deployment file is refused: ``file:line: key: message``."""

    def __init__(self, file: str, line: int | None, key: str, message: str):
        self.file, self.line, self.key, self.message = file, line, key, message
        where = f"{file}:{line}" if line else file
        shown = excerpt(key)  # a key from the file may hold anything: one short printable line
        super().__init__(f"{where}: {shown}: {message}" if key else f"{where}: {message}")


@dataclass
class ComponentSpec:
    name: str
    spec: str
    params: dict[str, Any] = field(default_factory=dict)
    connections: dict[str, str] = field(default_factory=dict)
    drivers: dict[str, Any] = field(default_factory=dict)
    declaration: Component | None = None
    max_payload_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES
    """The largest request or in-port sample the component decodes."""


@dataclass
class ProcessSpec:
    name: str
    components: list[str]
    restart: str = "never"
    max_restarts: int = 3
    after: list[str] = field(default_factory=list)
    host: str = "127.0.0.1"
    """The address this process's zenoh session binds to (127.0.0.x stand in for hosts)."""


@dataclass
class ZenohSpec:
    router: bool = False
    listen: list[str] = field(default_factory=lambda: ["tcp/127.0.0.1:0"])
    connect: list[str] = field(default_factory=list)
    users: dict[str, str] = field(default_factory=dict)
    """user -> password; with users, every session must authenticate to the router."""
    acl: dict[str, list[str]] = field(default_factory=dict)
    """user -> rights among read, call, write; components' own user has all."""
    component_user: str | None = None
    tls: dict[str, str] = field(default_factory=dict)


@dataclass
class MissionSpec:
    call: str
    args: dict[str, Any] = field(default_factory=dict)
    timeout_s: float | None = None
    progress: ProgressSpec | None = None


@dataclass
class ProgressSpec:
    """``[mission] progress``: while the mission runs, the launcher prints a line each time one
    of ``fields`` of out port ``port`` (``COMPONENT/PORT``, a struct) changes."""

    port: str
    fields: list[str]


RECORD_MODES = ("taps", "subscriber")


@dataclass
class RecordSpec:
    enabled: bool = True
    path: str = "session.mcap"
    topics: list[str] = field(default_factory=list)
    mode: str = "taps"
    """``taps``: every process records what it publishes, merged at the end (genomz.record.tap);
    ``subscriber``: a recorder process subscribes to the namespace, as ``genomz record`` does
    (it also records what publishers outside the deployment send)."""

    @property
    def by_subscriber(self) -> bool:
        return self.enabled and self.mode == "subscriber"


@dataclass(frozen=True)
class Cores:
    """Where a pinned process's threads run, as indices among the usable cores: its execution
    tasks' threads on ``tasks``, its other threads (Zenoh's, the main thread, the tap's) on
    ``others``. A plain list in ``[cpus]`` gives both."""

    tasks: tuple[int, ...]
    others: tuple[int, ...]

    @property
    def split(self) -> bool:
        return self.tasks != self.others


@dataclass
class Deployment:
    file: Path
    text: str
    """The file's text with every password replaced by :data:`REDACTED`: what is copied into the
    run folder and recordings (the passwords themselves are in :attr:`zenoh`)."""
    namespace: str
    clock: str
    rate_hz: float | None
    pace: float | None
    zenoh: ZenohSpec
    processes: list[ProcessSpec]
    components: dict[str, ComponentSpec]
    mission: MissionSpec | None
    record: RecordSpec | None
    report: str | None = None
    """A module whose ``report(run_dir, deployment, outcome)`` runs after the deployment stopped."""
    realtime_priority: int | None = None
    """``clock.priority``: SCHED_FIFO priority of every periodic exec task (realtime clock)."""
    cpus: dict[int, dict[str, Cores]] = field(default_factory=dict)
    """``[cpus]``: for a machine with that many usable cores, the cores (indices among the
    usable ones) each named process, the ``launcher`` and the ``recorder`` are pinned to."""
    cpu_latency_us: int | None = None
    """``clock.cpu_latency_us``: the longest wake-up from idle the CPUs may take while the
    deployment runs (Linux's CPU latency QoS, held by the launcher); None: no request."""
    max_payload_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES
    """The deployment-wide bound on requests and in-port samples (a component may set its own)."""
    stuck_after_s: float = STUCK_AFTER_S
    """``clock.stuck_after_s``: wall seconds a lockstep tick may wait for a report before the
    run ends, naming whom it waited for."""

    @property
    def base(self) -> Path:
        return self.file.parent

    def clock_text(self) -> str:
        """The clock in words: ``lockstep at 200 Hz``, ``realtime``, ``realtime (SCHED_FIFO 20)``."""
        if self.clock == "lockstep":
            return f"lockstep at {self.rate_hz:g} Hz"
        return "realtime" + (f" (SCHED_FIFO {self.realtime_priority})" if self.realtime_priority else "")

    def process_of(self, component: str) -> ProcessSpec:
        return next(p for p in self.processes if component in p.components)

    def start_order(self) -> list[ProcessSpec]:
        """Processes in an order that honours ``after`` (validated acyclic): each time, the first
        in the file of those whose ``after`` have all started."""
        done: set[str] = set()
        order: list[ProcessSpec] = []
        pending = list(self.processes)
        while pending:
            ready = next(p for p in pending if done.issuperset(p.after))
            done.add(ready.name)
            order.append(ready)
            pending.remove(ready)
        return order


# -- where keys are in the file -----------------------------------------------------------

_PARTS = r"""(?:"[^"\n]*"|'[^'\n]*'|[A-Za-z0-9_\-]+)(?:\s*\.\s*(?:"[^"\n]*"|'[^'\n]*'|[A-Za-z0-9_\-]+))*"""
"""A dotted key: bare or quoted parts, blanks only around the dots (no two ways to match a
blank: a hostile line of blanks costs linear time)."""
_HEADER = re.compile(rf"^\s*\[\[?\s*({_PARTS})\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(rf"^\s*({_PARTS})\s*=")
_KEY_PART = re.compile(r""""[^"]*"|'[^']*'|[^."'\s]+""")


def _key_parts(dotted: str) -> list[str]:
    """``a."b.c".d`` -> ``["a", "b.c", "d"]``: a key path as the file writes it."""
    return [p[1:-1] if p[0] in "\"'" else p for p in _KEY_PART.findall(dotted)]


class _Locator:
    """Finds the line of a key path in TOML text (tomllib gives values, not positions).

    The line whose full key path equals the wanted one, else the one holding its longest
    prefix (a key inside an inline table, a table whose key is missing)."""

    def __init__(self, text: str):
        self.lines = text.splitlines()

    def line(self, path: list[str]) -> int | None:
        table: list[str] = []
        counts: dict[str, int] = {}
        best, best_len = None, 0
        for i, raw in enumerate(self.lines, 1):
            header = _HEADER.match(raw)
            key = None if header else _KEY.match(raw)
            if header:
                table = _key_parts(header.group(1))
                if raw.lstrip().startswith("[["):
                    name = ".".join(table)
                    counts[name] = counts.get(name, -1) + 1
                    table = table + [str(counts[name])]
                full = table
            elif key:
                full = table + _key_parts(key.group(1))
            else:
                continue
            n = _common_prefix(full, path)
            if n == len(full) == len(path):
                return i
            if n == len(full) and n > best_len:
                best, best_len = i, n
        return best


def _common_prefix(a: list[str], b: list[str]) -> int:
    n = 0
    while n < min(len(a), len(b)) and a[n] == b[n]:
        n += 1
    return n


class _Reader:
    """Typed access to the raw dict, every refusal located in the file."""

    def __init__(self, file: Path, text: str):
        self.file = file
        self.where = _Locator(text)

    def fail(self, path: list[Any], message: str) -> DeploymentError:
        key = ".".join(str(p) for p in path)
        return DeploymentError(str(self.file), self.where.line([str(p) for p in path]), key, message)

    def known(self, table: Mapping[str, Any], path: list[Any], allowed: tuple[str, ...]) -> None:
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else f" (known: {', '.join(allowed)})"
                raise self.fail(path + [key], f"unknown key{hint}")

    def get(self, table: Mapping[str, Any], path: list[Any], key: str, kind: type | tuple[type, ...],
            default: Any = ...) -> Any:
        if key not in table:
            if default is ...:
                raise self.fail(path + [key], "missing")
            return default
        value = table[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (isinstance(value, bool) and kind in (int, float)):
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            raise self.fail(path + [key], f"expected {_toml_kind(names)}, got {excerpt(value)}")
        return value

    def positive(self, table: Mapping[str, Any], path: list[Any], key: str, default: float | None) -> float | None:
        """A number of seconds, a speed-up, a rate: positive and finite (not nan, not inf)."""
        value = self.get(table, path, key, float, default)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise self.fail(path + [key], f"expected a positive finite number, got {value}")
        return value

    def count(self, table: Mapping[str, Any], path: list[Any], key: str, default: int) -> int:
        """A positive integer (a size in bytes)."""
        value = self.get(table, path, key, int, default)
        if value <= 0:
            raise self.fail(path + [key], f"expected a positive integer, got {value}")
        return value

    def text(self, table: Mapping[str, Any], path: list[Any], key: str, default: Any = ...) -> Any:
        """A string without control characters (newline, CR, NUL, any C0 or DEL)."""
        value = self.get(table, path, key, str, default)
        if isinstance(value, str):
            self.printable(value, path + [key])
        return value

    def printable(self, value: str, path: list[Any]) -> None:
        bad = next((ch for ch in value if ch < " " or ch == "\x7f"), None)
        if bad is not None:
            raise self.fail(path, f"control character {bad!r} refused")

    def texts(self, table: Mapping[str, Any], path: list[Any], key: str, default: Any = ...) -> list[str]:
        """An array of strings without control characters."""
        values = self.get(table, path, key, list, default)
        for i, value in enumerate(values):
            if not isinstance(value, str):
                raise self.fail(path + [key, i], f"expected a string, got {excerpt(value)}")
            self.printable(value, path + [key, i])
        return values

    def name(self, value: str, path: list[Any], what: str) -> str:
        """A process or component name: letters, digits, ``_`` and ``-``, at most 64."""
        if not NAME.fullmatch(value):
            raise self.fail(path, f"{what} name {excerpt(value)!r} refused: expected letters, digits, _ and - "
                                  f"(not first), at most 64 (it names files in the run folder)")
        return value


def _did_you_mean(name: str, choices: list[str]) -> str:
    """' (did you mean 'x'?)' for the closest of ``choices``, or nothing."""
    close = difflib.get_close_matches(name, choices, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _toml_kind(python_names: str) -> str:
    return (python_names.replace("str", "a string").replace("list", "an array")
            .replace("dict", "a table").replace("bool", "true/false").replace("float", "a number")
            .replace("int", "an integer"))


# -- loading ------------------------------------------------------------------------------

TOP = ("namespace", "clock", "zenoh", "process", "component", "mission", "record", "report", "cpus",
       "max_payload_bytes")
MAX_CPU_LATENCY_US = 2_000_000_000
"""The largest CPU latency request Linux takes (its default: no constraint)."""
PINNED_HELPERS = ("launcher", "recorder")
"""What ``[cpus]`` may pin besides the processes: the launcher (with the clock master) and the
recorder (``[record] mode = "subscriber"``)."""


def load(path: str | Path, overrides: list[str] | None = None,
         load_timeout_s: float = LOAD_TIMEOUT_S) -> Deployment:
    """Parse, override (``key=value``) and validate a deployment file. Its component specs are
    first loaded in a child process, at most ``load_timeout_s`` in all (a spec that exits or
    hangs at import is refused), then here."""
    file = Path(path)
    text = _read(file)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        line = re.search(r"line (\d+)", str(e))
        raise DeploymentError(str(file), int(line.group(1)) if line else None, "", f"not TOML: {e}") from e
    except RecursionError:
        line, key = _deepest_line(text)
        raise DeploymentError(str(file), line, key, f"nested deeper than {MAX_NESTING} levels") from None
    except ValueError as e:  # tomllib's own int() refusing a 5000-digit integer
        line, key = _line_and_key(text, _LONG_NUMBER.search(text))
        raise DeploymentError(str(file), line, key, f"not TOML: {excerpt(str(e))}") from None
    r = _Reader(file, text)
    for o in overrides or []:
        apply_override(raw, o, r)
    return _validate(raw, r, file, text, load_timeout_s)


def _read(file: Path) -> str:
    """The file's text: a regular file (a FIFO would block the read for ever), at most
    :data:`MAX_FILE_BYTES`, UTF-8."""
    try:
        if not stat.S_ISREG(file.stat().st_mode):
            raise DeploymentError(str(file), None, "", "not a regular file")
        with open(file, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise DeploymentError(str(file), None, "", f"cannot read: {e.strerror}") from e
    if len(data) > MAX_FILE_BYTES:
        raise DeploymentError(str(file), None, "", f"larger than {MAX_FILE_BYTES} bytes: not a deployment file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise DeploymentError(str(file), line, "", f"not UTF-8 text (byte {e.start})") from None


_LONG_NUMBER = re.compile(r"(?<![0-9_])[0-9_]{4000,}")


def _line_and_key(text: str, found: re.Match | None) -> tuple[int | None, str]:
    """The line of ``found`` in ``text`` and the key set on it, when known."""
    if found is None:
        return None, ""
    start = text.rfind("\n", 0, found.start()) + 1
    key = _KEY.match(text[start:found.start()])
    return text.count("\n", 0, found.start()) + 1, ".".join(_key_parts(key.group(1))) if key else ""


def _deepest_line(text: str) -> tuple[int | None, str]:
    """Where the nesting of ``[`` and ``{`` first goes beyond :data:`MAX_NESTING` (strings and
    comments skipped), and the key set on that line or last before it: for a file too deep for
    tomllib itself."""
    depth, key, line = 0, "", 1
    for token in _TOKEN.finditer(text):
        t = token.group()
        if t == "\n":
            line += 1
        elif t in "[{":
            depth += 1
            if depth > MAX_NESTING:
                return line, key
        elif t in "]}":
            depth = max(0, depth - 1)
        elif t[0] not in "\"'#":
            key = t.rstrip("= \t").strip()
        line += t.count("\n") if t != "\n" else 0
    return None, key


_TOKEN = re.compile(r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*|\n|[\[\]{}]|(?<![A-Za-z0-9_.\-])[A-Za-z0-9_.\-]+\s*=')
"""TOML strings, comments, newlines, brackets and ``key =``: enough to follow nesting and keys."""


def _check_values(raw: dict, r: _Reader) -> None:
    """Refuse arrays and tables nested deeper than :data:`MAX_NESTING` (without recursion), and
    TOML's dates and times, which nothing takes and the run folder's JSON files cannot hold."""
    stack: list[tuple[Any, list[Any]]] = [(raw, [])]
    while stack:
        value, path = stack.pop()
        if isinstance(value, (datetime.date, datetime.time)):
            raise r.fail(path, f"a date or time ({value.isoformat()}) is not a value genomz takes")
        if len(path) > MAX_NESTING:
            named = max(i for i, k in enumerate(path) if isinstance(k, str)) + 1
            raise r.fail(path[:named], f"nested deeper than {MAX_NESTING} levels")
        items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
        stack.extend((v, path + [k]) for k, v in items)


def redact(text: str, passwords: list[str]) -> str:
    """``text`` with every TOML string whose value is one of ``passwords`` replaced by
    :data:`REDACTED`; when a password still shows anywhere (in a comment, a key, an odd
    quoting), nothing of the file but a note saying so."""
    if not passwords:
        return text
    secrets = set(passwords)

    def hide(token: re.Match) -> str:
        t = token.group()
        return f'"{REDACTED}"' if t[0] in "\"'" and _string_value(t) in secrets else t
    out = _TOKEN.sub(hide, text)
    if any(p and p in out for p in secrets):
        return "# the deployment file is not copied: its passwords could not be told apart from the rest\n"
    return out


def _string_value(token: str) -> str | None:
    try:
        return tomllib.loads(f"v = {token}")["v"]
    except (tomllib.TOMLDecodeError, ValueError):
        return None


def apply_override(raw: dict, override: str, r: _Reader | None = None) -> None:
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


def _validate(raw: dict, r: _Reader, file: Path, text: str, load_timeout_s: float) -> Deployment:
    _check_values(raw, r)
    r.known(raw, [], TOP)
    ns = r.get(raw, [], "namespace", str, "h2bis")
    if not re.fullmatch(r"[A-Za-z0-9_\-]+", ns):
        raise r.fail(["namespace"], "expected letters, digits, - and _ only")
    clock, rate, pace, priority, cpu_latency, stuck_after_s = _clock(raw, r)
    max_payload_bytes = r.count(raw, [], "max_payload_bytes", DEFAULT_MAX_PAYLOAD_BYTES)
    zenoh = _zenoh(raw, r)
    components = _components(raw, r, file.parent, max_payload_bytes, load_timeout_s)
    processes = _processes(raw, r, components)
    mission = _mission(raw, r, components)
    record = _record(raw, r)
    return Deployment(file, redact(text, list(zenoh.users.values())), ns, clock, rate, pace, zenoh, processes,
                      components, mission, record, _report(raw, r), priority, _cpus(raw, r, processes, record),
                      cpu_latency, max_payload_bytes, stuck_after_s)


def _cpus(raw: dict, r: _Reader, processes: list[ProcessSpec],
          record: RecordSpec | None) -> dict[int, dict[str, Cores]]:
    """``[cpus]``: ``N = { name = [core, ...], ... }`` per count of usable cores ``N``; a
    process may take ``{ tasks = [core, ...], others = [core, ...] }`` instead of a list."""
    table = r.get(raw, [], "cpus", dict, {})
    process_names = [p.name for p in processes]
    names = process_names + [h for h in PINNED_HELPERS if h != "recorder" or (record and record.by_subscriber)]
    out: dict[int, dict[str, Cores]] = {}
    for key, placement in table.items():
        path = ["cpus", key]
        if not (re.fullmatch(r"[0-9]{1,6}", key) and int(key) >= 1):
            raise r.fail(path, f"expected a number of cores (1, 2, ...), got {excerpt(key)!r}")
        count = int(key)
        if not isinstance(placement, dict):
            raise r.fail(path, "expected a table: name = [core, ...]")
        out[count] = {}
        for name, value in placement.items():
            if name not in names:
                raise r.fail(path + [name], f"unknown process {excerpt(name)!r}"
                             + (_did_you_mean(name, names) or f" (one of {', '.join(names)})"))
            if isinstance(value, dict) and name in process_names:
                r.known(value, path + [name], ("tasks", "others"))
                out[count][name] = Cores(_core_list(value, path + [name], "tasks", count, r),
                                         _core_list(value, path + [name], "others", count, r))
            elif isinstance(value, dict):
                raise r.fail(path + [name], "expected a list of cores: only a process splits into tasks and others")
            else:
                cores = _core_list(placement, path, name, count, r)
                out[count][name] = Cores(cores, cores)
    return out


def _core_list(table: dict, path: list[str], key: str, count: int, r: _Reader) -> tuple[int, ...]:
    cores = r.get(table, path, key, list)
    if not cores or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c < count for c in cores):
        raise r.fail(path + [key], f"expected cores among 0..{count - 1} (a {count}-core machine), got {excerpt(cores)}")
    return tuple(sorted(set(cores)))


def _clock(raw: dict, r: _Reader) -> tuple[str, float | None, float | None, int | None, int | None, float]:
    c = r.get(raw, [], "clock", dict, {"mode": "realtime"})
    r.known(c, ["clock"], ("mode", "rate_hz", "pace", "priority", "cpu_latency_us", "stuck_after_s"))
    mode = r.get(c, ["clock"], "mode", str, "realtime")
    if mode not in ("realtime", "lockstep"):
        raise r.fail(["clock", "mode"], f"expected realtime or lockstep, got {mode!r}")
    rate = r.get(c, ["clock"], "rate_hz", float, 200.0 if mode == "lockstep" else None)
    if mode == "lockstep" and not (rate and 0 < rate <= 100_000):
        raise r.fail(["clock", "rate_hz"], f"expected a rate in (0, 100000] Hz, got {rate}")
    pace = r.positive(c, ["clock"], "pace", None)
    priority = r.get(c, ["clock"], "priority", int, None)
    if priority is not None and mode != "realtime":
        raise r.fail(["clock", "priority"], "a SCHED_FIFO priority is for mode = \"realtime\" (lockstep keeps no deadlines)")
    try:
        check_priority(priority)
    except ValueError as e:
        raise r.fail(["clock", "priority"], str(e)) from None
    cpu_latency = r.get(c, ["clock"], "cpu_latency_us", int, None)
    if cpu_latency is not None and not 0 <= cpu_latency <= MAX_CPU_LATENCY_US:
        raise r.fail(["clock", "cpu_latency_us"],
                     f"expected a wake-up latency in [0, {MAX_CPU_LATENCY_US}] µs, got {cpu_latency}")
    stuck_after_s = r.positive(c, ["clock"], "stuck_after_s", STUCK_AFTER_S)
    return mode, rate, pace, priority, cpu_latency, stuck_after_s


COMPONENT_KEYS = ("spec", "params", "connections", "drivers", "max_payload_bytes")


def _components(raw: dict, r: _Reader, base: Path, max_payload_bytes: int,
                load_timeout_s: float) -> dict[str, ComponentSpec]:
    tables = r.get(raw, [], "component", dict, {})
    specs = {}
    for name, table in tables.items():
        path = ["component", name]
        r.name(name, path, "component")
        if not isinstance(table, dict):
            raise r.fail(path, f"expected a table, got {excerpt(table)}")
        r.known(table, path, COMPONENT_KEYS)
        specs[name] = r.text(table, path, "spec")
    if not specs:
        raise r.fail(["component"], "no component declared")
    refused = probe_components(list(dict.fromkeys(specs.values())), base, load_timeout_s)
    out = {}
    for name, table in tables.items():
        path = ["component", name]
        if specs[name] in refused:
            raise r.fail(path + ["spec"], refused[specs[name]])
        decl = _declaration(specs[name], base, r, path)
        c = ComponentSpec(name, specs[name], r.get(table, path, "params", dict, {}),
                          r.get(table, path, "connections", dict, {}), r.get(table, path, "drivers", dict, {}),
                          decl, r.count(table, path, "max_payload_bytes", max_payload_bytes))
        _check_component(r, path, c, decl)
        out[name] = c
    return out


def _declaration(spec: str, base: Path, r: _Reader, path: list[Any]) -> Component:
    """The declaration ``spec`` holds, loaded here (a spec that behaves otherwise here than in
    the child that loaded it first still cannot end the checker)."""
    try:
        decl = load_component(spec, base)
    except (Exception, SystemExit) as e:  # the user's module failed: say so, located
        raise r.fail(path + ["spec"], describe_load_error(spec, e)) from None
    if decl.name != path[-1]:
        raise r.fail(path, f"the spec declares component {decl.name!r}, not {path[-1]!r}")
    return decl


def _check_component(r: _Reader, path: list, c: ComponentSpec, decl: Component) -> None:
    try:
        decl.ids.validate(c.params, "")
    except ValidationError as e:
        raise r.fail(path + ["params"] + ([e.path] if e.path else []), e.reason) from e
    for local, remote in c.connections.items():
        port = next((p for p in decl.ports if p.name == local), None)
        if port is None or port.direction != "in":
            raise r.fail(path + ["connections", local], f"{c.name} has no in port {local!r}")
        if not isinstance(remote, str) or not _REMOTE_PORT.fullmatch(remote.strip("/")):
            raise r.fail(path + ["connections", local], f"expected COMPONENT or COMPONENT/PORT, got {excerpt(remote)}")
    for slot, choice in c.drivers.items():
        kind = choice.get("kind") if isinstance(choice, dict) else choice
        if not isinstance(kind, str) and not (isinstance(choice, dict) and kind is None):
            raise r.fail(path + ["drivers", slot], f"expected a driver kind or {{ kind = ..., settings }}, "
                                                   f"got {excerpt(choice)}")
    try:
        driver_choices(decl, c.drivers)
    except DeclarationError as e:
        slot = next((s for s in c.drivers if s in str(e)), None)
        raise r.fail(path + ["drivers"] + ([slot] if slot else []), str(e).split(": ", 1)[1]) from e


_REMOTE_PORT = re.compile(r"[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)?")


def _processes(raw: dict, r: _Reader, components: dict[str, ComponentSpec]) -> list[ProcessSpec]:
    tables = r.get(raw, [], "process", list, [])
    out: list[ProcessSpec] = []
    placed: dict[str, str] = {}
    for i, t in enumerate(tables):
        path = ["process", i]
        if not isinstance(t, dict):
            raise r.fail(path, f"expected a table, got {excerpt(t)}")
        r.known(t, path, ("name", "components", "restart", "max_restarts", "after", "host"))
        name = r.name(r.get(t, path, "name", str), path + ["name"], "process")
        if name in RESERVED_PROCESS_NAMES:
            raise r.fail(path + ["name"], f"{name!r} is the launcher's own (its files in the run folder)")
        if any(p.name == name for p in out):
            raise r.fail(path + ["name"], f"duplicate process name {name!r}")
        comps = r.texts(t, path, "components")
        for c in comps:
            if c not in components:
                raise r.fail(path + ["components"], f"unknown component {excerpt(c)!r}" + _did_you_mean(c, list(components)))
            if c in placed:
                raise r.fail(path + ["components"], f"component {c!r} is already in process {placed[c]!r}")
            placed[c] = name
        restart = r.get(t, path, "restart", str, "never")
        if restart not in RESTART_POLICIES:
            raise r.fail(path + ["restart"], f"expected one of {', '.join(RESTART_POLICIES)}, got {restart!r}")
        max_restarts = r.get(t, path, "max_restarts", int, 3)
        if max_restarts < 0:
            raise r.fail(path + ["max_restarts"], "expected 0 or more")
        host = r.get(t, path, "host", str, "127.0.0.1")
        if not (re.fullmatch(r"127\.\d{1,3}\.\d{1,3}\.\d{1,3}", host) and max(map(int, host.split("."))) <= 255):
            raise r.fail(path + ["host"], f"expected a loopback address 127.x.y.z, got {host!r}")
        out.append(ProcessSpec(name, comps, restart, max_restarts, r.texts(t, path, "after", []), host))
    unplaced = [c for c in components if c not in placed]
    if unplaced and tables:
        raise r.fail(["component", unplaced[0]], "not in any process")
    if unplaced:
        out.append(ProcessSpec("main", unplaced))  # no [[process]]: one process hosts all
    names = [p.name for p in out]
    for i, p in enumerate(out):
        for a in p.after:
            if a not in names:
                raise r.fail(["process", i, "after"], f"unknown process {excerpt(a)!r}")
    _check_acyclic(r, out)
    return out


def _check_acyclic(r: _Reader, processes: list[ProcessSpec]) -> None:
    """Depth first along ``after``, with a stack of its own (a chain of thousands of processes
    must not exhaust Python's); a process met again on the current trail closes a cycle."""
    after = {p.name: p.after for p in processes}
    done: set[str] = set()
    for p in processes:
        trail: list[str] = []
        on_trail: set[str] = set()
        stack: list[tuple[str, int]] = [(p.name, 0)]
        while stack:
            n, next_i = stack.pop()
            if next_i == 0:
                if n in on_trail:
                    _refuse_cycle(r, processes, trail[trail.index(n):] + [n])
                if n in done:
                    continue
                trail.append(n)
                on_trail.add(n)
            if next_i < len(after[n]):
                stack.append((n, next_i + 1))
                stack.append((after[n][next_i], 0))
            else:
                trail.pop()
                on_trail.discard(n)
                done.add(n)


def _refuse_cycle(r: _Reader, processes: list[ProcessSpec], cycle: list[str]) -> None:
    idx = next(i for i, p in enumerate(processes) if p.name == cycle[0])
    shown = cycle if len(cycle) <= 8 else cycle[:4] + ["…"] + cycle[-3:]
    raise r.fail(["process", idx, "after"], f"cycle in after: {' -> '.join(shown)}")


def _zenoh(raw: dict, r: _Reader) -> ZenohSpec:
    z = r.get(raw, [], "zenoh", dict, {})
    path = ["zenoh"]
    r.known(z, path, ("router", "listen", "connect", "users", "acl", "component_user", "tls"))
    spec = ZenohSpec(router=r.get(z, path, "router", bool, False),
                     listen=r.texts(z, path, "listen", ["tcp/127.0.0.1:0"]),
                     connect=r.texts(z, path, "connect", []),
                     users=_users(z, r),
                     acl=r.get(z, path, "acl", dict, {}),
                     component_user=r.text(z, path, "component_user", None),
                     tls=r.get(z, path, "tls", dict, {}))
    for key in ("listen", "connect"):
        for i, e in enumerate(getattr(spec, key)):
            if not _ENDPOINT.fullmatch(e):
                raise r.fail(path + [key, i], f"expected endpoints like tcp/127.0.0.1:7447, got {excerpt(e)!r}")
    if (spec.users or spec.acl) and not spec.router:
        raise r.fail(path + ["users"], "authentication and access control need router = true")
    if spec.users and spec.component_user not in spec.users:
        raise r.fail(path + ["component_user"], "expected the user (one of users) the components connect as")
    for user in spec.acl:
        rights = r.texts(spec.acl, path + ["acl"], user)
        if user not in spec.users:
            raise r.fail(path + ["acl", user], "not one of users")
        bad = [x for x in rights if x not in ACL_RIGHTS]
        if bad:
            raise r.fail(path + ["acl", user], f"unknown right {excerpt(bad[0])!r} (rights: {', '.join(ACL_RIGHTS)})")
    r.known(spec.tls, path + ["tls"], TLS_FILES)
    for key in spec.tls:
        r.text(spec.tls, path + ["tls"], key)
    return spec


_ENDPOINT = re.compile(r"[a-z][a-z0-9\-]*/[^\s]+")
TLS_FILES = ("root_ca_certificate", "listen_certificate", "listen_private_key")


def _users(z: dict, r: _Reader) -> dict[str, str]:
    """``[zenoh.users]``: user -> password, both written in the router's user file (a line each,
    ``user:password``): no control character in either (a newline would add a user), no ``:``
    in a user name, no empty user name."""
    path = ["zenoh", "users"]
    users = r.get(z, ["zenoh"], "users", dict, {})
    for user in users:
        r.printable(user, path + [user])
        if not user or USER_FILE_SEPARATOR in user:
            raise r.fail(path + [user], f"user name {excerpt(user)!r} refused: expected a non-empty name "
                                        f"without {USER_FILE_SEPARATOR!r}")
        r.text(users, path, user)
    return users


def _mission(raw: dict, r: _Reader, components: dict[str, ComponentSpec]) -> MissionSpec | None:
    m = r.get(raw, [], "mission", dict, None)
    if m is None:
        return None
    path = ["mission"]
    r.known(m, path, ("call", "args", "timeout_s", "progress"))
    call = r.get(m, path, "call", str)
    comp, _, service = call.partition(".")
    decl = _declaration_of(comp, components, r, path + ["call"], f"unknown component {excerpt(comp)!r}")
    try:
        s = decl.service(service)
    except KeyError:
        raise r.fail(path + ["call"], f"{comp} has no service {excerpt(service)!r}"
                     + _did_you_mean(service, [x.name for x in decl.services])) from None
    args = r.get(m, path, "args", dict, {})
    try:
        decl.inputs_of(s).validate(args, "")
    except ValidationError as e:
        raise r.fail(path + ["args"] + ([e.path] if e.path else []), e.reason) from e
    timeout = r.positive(m, path, "timeout_s", None)
    return MissionSpec(call, args, timeout, _progress(m, r, components))


def _declaration_of(comp: str, components: dict[str, ComponentSpec], r: _Reader, path: list[Any],
                    unknown: str) -> Component:
    """The loaded declaration of component ``comp``; refused at ``path`` with ``unknown``."""
    if comp not in components:
        raise r.fail(path, unknown)
    decl = components[comp].declaration
    assert decl is not None
    return decl


def _progress(m: dict, r: _Reader, components: dict[str, ComponentSpec]) -> ProgressSpec | None:
    p = r.get(m, ["mission"], "progress", dict, None)
    if p is None:
        return None
    path = ["mission", "progress"]
    r.known(p, path, ("port", "fields"))
    name = r.get(p, path, "port", str)
    comp, _, port = name.partition("/")
    decl = _declaration_of(comp, components, r, path + ["port"], f"unknown component {excerpt(comp)!r} (expected "
                           f"COMPONENT/PORT)" + _did_you_mean(comp, list(components)))
    outs = [x.name for x in decl.ports if x.direction == "out"]
    if port not in outs:
        raise r.fail(path + ["port"], f"{comp} has no out port {excerpt(port)!r}" + _did_you_mean(port, outs))
    known = list(fields_of(decl.port(port).type))
    fields = r.texts(p, path, "fields")
    for i, f in enumerate(fields):
        if f not in known:
            raise r.fail(path + ["fields", str(i)], f"{name} has no field {excerpt(f)!r}" + _did_you_mean(f, known))
    if not fields:
        raise r.fail(path + ["fields"], "name at least one field to show")
    return ProgressSpec(name, list(fields))


def _report(raw: dict, r: _Reader) -> str | None:
    rep = r.get(raw, [], "report", dict, None)
    if rep is None:
        return None
    r.known(rep, ["report"], ("module",))
    module = r.get(rep, ["report"], "module", str)
    if not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", module):
        raise r.fail(["report", "module"], f"expected a module name (a.b.c), got {excerpt(module)!r}")
    import importlib.util

    try:
        found = importlib.util.find_spec(module)  # imports the packages above it
    except (Exception, SystemExit) as e:
        raise r.fail(["report", "module"], f"cannot find {module}: {type(e).__name__}: {excerpt(str(e))}") from None
    if found is None:
        raise r.fail(["report", "module"], f"no module {module!r}")
    return module


def _record(raw: dict, r: _Reader) -> RecordSpec | None:
    rec = r.get(raw, [], "record", dict, None)
    if rec is None:
        return None
    path = ["record"]
    r.known(rec, path, ("enabled", "path", "topics", "mode"))
    mode = r.get(rec, path, "mode", str, "taps")
    if mode not in RECORD_MODES:
        raise r.fail(path + ["mode"], f"expected {' or '.join(RECORD_MODES)}, got {excerpt(mode)!r}")
    file = r.get(rec, path, "path", str, "session.mcap")
    if not RECORD_FILE.fullmatch(file) or ".." in file:
        raise r.fail(path + ["path"], f"expected a file name ending in .mcap, written in the run folder "
                                      f"(no folder, no ..), got {excerpt(file)!r}")
    topics = r.texts(rec, path, "topics", [])
    if not all(topics):
        raise r.fail(path + ["topics"], "expected key expressions, got an empty one")
    return RecordSpec(r.get(rec, path, "enabled", bool, True), file, topics, mode)
