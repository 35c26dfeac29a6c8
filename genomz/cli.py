"""The ``genomz`` command line (DESIGN §7).

Verbs here: ``run`` (host one component), ``list``, ``doc``, ``call``, ``abort``, ``echo``,
``hz`` and ``shell`` (:mod:`genomz.shell`). Other modules add theirs: each module of
:data:`VERB_MODULES` that exists has ``add_verbs(subparsers)``, which adds subparsers whose
``func`` default takes the parsed arguments and returns the exit code.

Exit codes: 0 done; 1 the service threw (``run``: a component of that name is already alive in
the namespace); 2 usage or input error; 3 nothing answered (the component is not running, or
access is denied); 130 the user stopped waiting (Ctrl-C).

The pieces the shell reuses are plain functions: :func:`parse_command` and :func:`dispatch`
run one command line; :func:`inputs_from_args` turns call arguments into inputs;
:func:`format_value` prints values; :class:`RateMeter` measures a port's rate.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import importlib.util
import json
import math
import os
import re
import signal
import statistics
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Sequence, TextIO

from genomz.client import (
    Client, ComponentProxy, NoAnswer, PortReader, RemoteError, Request, Sample, connect, is_alive, remote_error,
)
from genomz.signals import forward_signals
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES, default_ns

__all__ = [
    "main", "build_parser", "parse_command", "dispatch", "Console", "UsageError", "VERB_MODULES",
    "EXIT_OK", "EXIT_THREW", "EXIT_USAGE", "EXIT_NO_ANSWER", "EXIT_STOPPED",
    "inputs_from_args", "parse_value", "format_value", "describe_schema", "service_usage",
    "extract_field", "exit_code_for", "RateMeter", "Rate", "format_rate",
]

VERB_MODULES = ["genomz.deploy", "genomz.record"]
"""Modules that add verbs with ``add_verbs(subparsers)``, when they exist."""

EXIT_OK, EXIT_THREW, EXIT_USAGE, EXIT_NO_ANSWER = 0, 1, 2, 3
EXIT_STOPPED = 130
DEFAULT_TIMEOUT_S = 2.0
"""How long a verb waits for a component to show up before it says nothing answered."""
RUN_ALIVE_CHECK_S = 0.5
"""How long ``run`` looks for a component of the same name already alive in its namespace."""
REPORT_EVERY_S = 1.0
"""How often ``hz`` prints its statistics."""
WAIT_SLICE_S = 0.25
"""An activity is waited for in slices this long: the live line's refresh, Ctrl-C's latency."""
INPUT_ERRORS = frozenset({"genomz::bad_input", "genomz::unknown_service", "genomz::unknown_activity"})
"""Remote exceptions that mean the request itself was wrong: exit 2, not 1."""
_NAME_VALUE = re.compile(r"^([A-Za-z_]\w*)=(.*)$", re.DOTALL)


class UsageError(Exception):
    """A usage or input error, detected before anything was sent: exit 2."""


@dataclass
class Console:
    """Where verbs write, and the clients they use (one per namespace, closed together).

    On the command line, errors are prefixed with ``genomz VERB:`` and hints spell commands
    ``genomz abort ...``; in the shell (``in_shell``) both go without the ``genomz``.
    """

    out: TextIO = field(default_factory=lambda: sys.stdout)
    err: TextIO = field(default_factory=lambda: sys.stderr)
    in_shell: bool = False
    _clients: dict[str, Client] = field(default_factory=dict)

    @property
    def live(self) -> bool:
        """True on a terminal: show live progress lines (on stderr, never on stdout)."""
        return self.err.isatty()

    def command(self, text: str) -> str:
        """How to type ``text`` here: ``genomz abort demo 3``, or ``abort demo 3`` in the shell."""
        return text if self.in_shell else f"genomz {text}"

    def client(self, ns: str) -> Client:
        """The client of namespace ``ns``, opened once."""
        if ns not in self._clients:
            self._clients[ns] = connect(ns)
        return self._clients[ns]

    def print(self, text: str = "") -> None:
        print(text, file=self.out, flush=True)

    def error(self, verb: str, text: str) -> None:
        print(text if self.in_shell else f"genomz {verb}: {text}", file=self.err, flush=True)

    def close(self) -> None:
        for c in self._clients.values():
            c.close()
        self._clients.clear()


# -- the interface as text ------------------------------------------------------------------

def describe_schema(schema: dict) -> str:
    """A JSON Schema of the interface as a short type name: ``float``, ``float[6]``,
    ``{x: float, y: float}``, ``enum{a|b}``, ``int?``."""
    if "anyOf" in schema:
        others = [s for s in schema["anyOf"] if s.get("type") != "null"]
        inner = " | ".join(describe_schema(s) for s in others)
        return f"{inner}?" if len(others) < len(schema["anyOf"]) else inner
    kind = schema.get("type")
    if "enum" in schema:
        return "enum{" + "|".join(map(str, schema["enum"])) + "}"
    if kind == "array":
        fixed = schema.get("minItems") is not None and schema.get("minItems") == schema.get("maxItems")
        return f"{describe_schema(schema.get('items', {}))}[{schema['minItems'] if fixed else ''}]"
    if kind == "object":
        props = schema.get("properties", {})
        return "{" + ", ".join(f"{n}: {describe_schema(p)}" for n, p in props.items()) + "}"
    return {"number": "float", "integer": "int", "boolean": "bool", "string": "str"}.get(kind, "any")


def input_signature(name: str, schema: dict) -> str:
    """``speed: float = 0.1`` or ``position: float``."""
    text = f"{name}: {describe_schema(schema)}"
    return f"{text} = {json.dumps(schema['default'])}" if "default" in schema else text


def service_usage(component: str, service: dict) -> str:
    """How to call it: ``demo.GotoPosition position=<float>``, optional inputs in brackets."""
    parts = [f"{component}.{service['name']}"]
    required = set(service["inputs"].get("required", []))
    for name, schema in service["inputs"].get("properties", {}).items():
        arg = f"{name}=<{describe_schema(schema)}>"
        parts.append(arg if name in required else f"[{arg}]")
    return " ".join(parts)


def shorten(text: str, width: int = 60) -> str:
    return text if len(text) <= width else text[: width - 3] + "..."


def table(rows: Sequence[Sequence[str]], indent: str = "  ") -> list[str]:
    """Rows as lines with columns padded to their widest cell (the last one is not padded)."""
    if not rows:
        return []
    widths = [max(len(r[i]) for r in rows if i < len(r)) for i in range(max(map(len, rows)))]
    return [indent + "  ".join(c.ljust(widths[i]) if i < len(r) - 1 else c for i, c in enumerate(r)).rstrip()
            for r in rows]


def find_service(interface: dict, service: str) -> dict:
    """The declaration of ``service``, or a :class:`UsageError` that lists the known ones."""
    known = [s["name"] for s in interface["services"]]
    for s in interface["services"]:
        if s["name"] == service:
            return s
    raise UsageError(f"{interface['name']} has no service {service!r}{_did_you_mean(service, known)}"
                     f" (services: {', '.join(known)})")


def find_port(interface: dict, port: str) -> dict:
    known = [p["name"] for p in interface["ports"]]
    for p in interface["ports"]:
        if p["name"] == port:
            return p
    raise UsageError(f"{interface['name']} has no port {port!r}{_did_you_mean(port, known)}"
                     f" (ports: {', '.join(known)})")


def _did_you_mean(name: str, known: Sequence[str]) -> str:
    close = [k for k in known if k.lower().startswith(name.lower())] or difflib.get_close_matches(name, known, n=1)
    return f"; did you mean {close[0]}?" if close else ""


def split_target(target: str, separator: str, what: str) -> tuple[str, str]:
    """``demo.SetSpeed`` → (demo, SetSpeed); ``demo/Mobile`` with separator "/"."""
    comp, sep, name = target.partition(separator)
    if not (comp and sep and name):
        raise UsageError(f"expected COMPONENT{separator}{what}, got {target!r}")
    return comp, name


# -- call arguments -------------------------------------------------------------------------

def parse_value(text: str, schema: dict | None = None) -> Any:
    """A command-line value: JSON when it parses (``0.5``, ``-2``, ``true``, ``{"x": 1}``),
    else the text itself. For a string input, the text is taken as it is unless quoted JSON."""
    try:
        value = json.loads(text)
    except ValueError:
        return text
    if schema is not None and schema.get("type") == "string" and not isinstance(value, str):
        return text
    return value


def inputs_from_args(service: dict, tokens: Sequence[str], input_json: str | None = None) -> list[Any]:
    """The full input list of a call, in declaration order, defaults filled in, from
    ``name=value`` tokens, positional tokens (declaration order) and ``--input`` JSON.
    Raises :class:`UsageError` naming the argument at fault."""
    props: dict[str, dict] = service["inputs"].get("properties", {})
    names = list(props)
    given: dict[str, Any] = _json_object(input_json) if input_json is not None else {}
    for name in given:
        _check_input_name(service, name)
    positional = 0
    for token in tokens:
        if token == "--":
            continue
        if token.startswith("--"):
            raise UsageError(f"unknown option {token}")
        named = _NAME_VALUE.match(token)
        if named:
            name, text = named.groups()
            _check_input_name(service, name)
        else:
            if positional >= len(names):
                raise UsageError(f"takes {len(names)} input{'s' * (len(names) != 1)}, got an extra argument {token!r}")
            name, text = names[positional], token
            positional += 1
        if name in given:
            raise UsageError(f"input {name!r} given twice")
        given[name] = parse_value(text, props[name])
    missing = [n for n in service["inputs"].get("required", []) if n not in given]
    if missing:
        n = missing[0]
        raise UsageError(f"missing input {n!r} ({describe_schema(props[n])}"
                         f"{': ' + props[n]['description'] if props[n].get('description') else ''})")
    return [given[n] if n in given else props[n].get("default") for n in names]


def _check_input_name(service: dict, name: str) -> None:
    names = list(service["inputs"].get("properties", {}))
    if name not in names:
        raise UsageError(f"no input {name!r}{_did_you_mean(name, names)} (inputs: {', '.join(names) or 'none'})")


def _json_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except ValueError as e:
        raise UsageError(f"--input is not JSON: {e}") from None
    if not isinstance(value, dict):
        raise UsageError("--input must be a JSON object {\"name\": value, ...}")
    return value


# -- values as text -------------------------------------------------------------------------

def format_scalar(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return json.dumps(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        text = f"{value:.10g}"
        return text if any(c in text for c in ".e") else text + ".0"
    if isinstance(value, str):
        return value if value and value.strip() == value and "\n" not in value else json.dumps(value)
    return str(value)


def format_value(value: Any, indent: str = "") -> list[str]:
    """A value as readable lines: ``name: value``, nested structs indented, arrays of numbers
    inline, arrays of structs as ``- `` items."""
    if isinstance(value, dict):
        lines = []
        for k, v in value.items():
            if _is_inline(v):
                lines.append(f"{indent}{k}: {_inline(v)}")
            else:
                lines.append(f"{indent}{k}:")
                lines += format_value(v, indent + "  ")
        return lines or [f"{indent}{{}}"]
    if isinstance(value, list) and not _is_inline(value):
        lines = []
        for item in value:
            sub = format_value(item, indent + "  ")
            lines.append(f"{indent}- {sub[0].lstrip()}")
            lines += sub[1:]
        return lines
    return [f"{indent}{_inline(value)}"]


def _is_inline(value: Any) -> bool:
    if isinstance(value, dict):
        return not value
    if isinstance(value, list):
        return all(not isinstance(v, (dict, list)) for v in value)
    return True


def _inline(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(format_scalar(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{}"
    return format_scalar(value)


def print_value(console: Console, value: Any, as_json: bool) -> None:
    if as_json:
        console.print(json.dumps(value))
    else:
        console.print("\n".join(format_value(value)))


def extract_field(value: Any, path: str | None) -> Any:
    """``value`` at a dotted path: ``pose.x``, ``tasks.0.name`` (or ``tasks[0].name``)."""
    if not path:
        return value
    here = value
    for part in path.replace("[", ".").replace("]", "").split("."):
        if isinstance(here, dict) and part in here:
            here = here[part]
        elif isinstance(here, list) and part.lstrip("-").isdigit() and -len(here) <= int(part) < len(here):
            here = here[int(part)]
        else:
            there = (f"fields {', '.join(here)}" if isinstance(here, dict) else
                     f"indexes 0..{len(here) - 1}" if isinstance(here, list) else "a value, no fields")
            raise UsageError(f"no field {part!r} in {path!r} (there: {there})")
    return here


# -- remote errors --------------------------------------------------------------------------

def exit_code_for(name: str) -> int:
    """The exit code of a remote exception: 2 when the request was wrong, else 1."""
    return EXIT_USAGE if name in INPUT_ERRORS else EXIT_THREW


def describe_remote_error(label: str, e: RemoteError, interface: dict | None = None) -> str:
    """What a remote exception means, for a person."""
    d = e.detail
    if e.name == "genomz::bad_input":
        where = f"input {d['field']!r}: " if d.get("field") else "bad input: "
        return f"{label}: {where}{d.get('reason', '')}"
    if e.name == "genomz::unknown_service":
        return f"{label}: no such service (services: {', '.join(d.get('known', []))})"
    if e.name == "genomz::unknown_activity":
        return f"{label}: no activity {d.get('id')} (finished ones are kept for a while, then forgotten)"
    docs = {x["name"]: x.get("doc", "") for x in (interface or {}).get("exceptions", [])}
    doc = docs.get(e.name)
    return f"{label} threw {e}{': ' + doc if doc else ''}"


def report_remote_error(console: Console, verb: str, label: str, e: RemoteError, interface: dict | None = None) -> int:
    console.error(verb, describe_remote_error(label, e, interface))
    return exit_code_for(e.name)


# -- rate statistics ------------------------------------------------------------------------

@dataclass(frozen=True)
class Rate:
    """Statistics of the intervals between samples, over a window; ``dropped`` counts the
    sequence gaps since the start."""

    rate_hz: float
    min_s: float
    max_s: float
    jitter_s: float
    """Standard deviation of the intervals between arrivals."""
    samples: int
    dropped: int


class RateMeter:
    """Rate, jitter and dropped samples of a port, from the samples' source timestamps and
    sequence numbers. A sequence number that goes back means the writer restarted: not a drop."""

    def __init__(self, window: int = 100):
        self._times: deque[float] = deque(maxlen=max(2, window))
        self._last_seq: int | None = None
        self.dropped = 0
        self.received = 0

    def add(self, timestamp_s: float, seq: int) -> None:
        if self._last_seq is not None and seq > self._last_seq + 1:
            self.dropped += seq - self._last_seq - 1
        self._last_seq = seq
        self._times.append(timestamp_s)
        self.received += 1

    def rate(self) -> Rate | None:
        """The statistics so far; None before two samples arrived."""
        t = list(self._times)
        if len(t) < 2 or t[-1] <= t[0]:
            return None
        intervals = [b - a for a, b in zip(t, t[1:])]
        return Rate(rate_hz=len(intervals) / (t[-1] - t[0]), min_s=min(intervals), max_s=max(intervals),
                    jitter_s=statistics.pstdev(intervals), samples=len(t), dropped=self.dropped)


def format_rate(name: str, rate: Rate | None) -> str:
    if rate is None:
        return f"{name}: fewer than two samples so far"
    return (f"{name}: {rate.rate_hz:.2f} Hz  interval min {rate.min_s * 1e3:.2f} ms, max {rate.max_s * 1e3:.2f} ms,"
            f" jitter {rate.jitter_s * 1e3:.2f} ms  (window {rate.samples}, dropped {rate.dropped})")


# -- verbs ----------------------------------------------------------------------------------

def _component(args: argparse.Namespace, name: str) -> ComponentProxy:
    return args.console.client(args.ns).component(name, timeout=args.timeout)


def _run(args: argparse.Namespace) -> int:
    from genomz.model import DeclarationError
    from genomz.runtime.host import ComponentHost
    from genomz.runtime.loader import load_component
    from genomz.runtime.scheduling import TaskScheduling
    from genomz.transport import open_session

    try:
        comp = load_component(args.spec)
    except DeclarationError as e:
        print(f"genomz run: {e}", file=sys.stderr)
        return 2
    session = open_session()
    try:
        try:
            host = ComponentHost(comp, ns=args.ns, scheduling=TaskScheduling(priority=args.priority),
                                 max_payload_bytes=args.max_payload_bytes, session=session)
        except ValueError as e:
            print(f"genomz run: --priority: {e}", file=sys.stderr)
            return 2
        if is_alive(session, host.ns, comp.name, RUN_ALIVE_CHECK_S):
            print(f"genomz run: a component {comp.name!r} is already alive in namespace {host.ns!r}; "
                  f"stop it, or run this one in another namespace (--ns OTHER)", file=sys.stderr)
            return 1
        return _host_until_stopped(host)
    finally:
        session.close()


def _host_until_stopped(host: "ComponentHost") -> int:
    host.start()
    forward_signals([signal.SIGTERM], lambda _: host.shutdown())  # for the process's life
    print(f"{host.component.name} running in namespace {host.ns}", file=sys.stderr, flush=True)
    try:
        host.wait()
    except KeyboardInterrupt:
        pass
    finally:
        host.shutdown()
    return 0


def _list(args: argparse.Namespace) -> int:
    console = args.console
    client = console.client(args.ns)
    names = _live_components(client, args.timeout)
    if not names:
        console.error("list", f"no live component in namespace {client.ns!r} (not running, or access denied)")
        return EXIT_NO_ANSWER
    interfaces = [client.interface(n, timeout=args.timeout) for n in names]
    if args.json:
        console.print(json.dumps(interfaces))
        return EXIT_OK
    for i, iface in enumerate(interfaces):
        console.print(("\n" if i else "") + "\n".join(list_lines(iface)))
    return EXIT_OK


def _live_components(client: Client, timeout_s: float) -> list[str]:
    """The live components, asking again for up to ``timeout_s`` while there is none."""
    end = time.monotonic() + timeout_s
    while True:
        names = client.components(timeout_s=min(1.0, timeout_s))
        if names or time.monotonic() >= end:
            return names
        time.sleep(0.1)


def list_lines(interface: dict) -> list[str]:
    """One component for ``genomz list``: its services (kind, inputs) and ports."""
    services = [[s["name"], s["kind"], ", ".join(input_signature(n, p) for n, p in
                                                  s["inputs"].get("properties", {}).items())]
                for s in interface["services"]]
    ports = [[p["name"], p["direction"], shorten(p["type"])] for p in interface["ports"]]
    return [f"{interface['name']}  {interface.get('doc', '')}".rstrip(),
            "  services:", *table(services, "    "), "  ports:", *table(ports, "    ")]


def _doc(args: argparse.Namespace) -> int:
    comp, _, service = args.target.partition(".")
    iface = _component(args, comp).interface
    lines = service_doc(iface, find_service(iface, service)) if service else component_doc(iface)
    args.console.print("\n".join(lines))
    return EXIT_OK


def component_doc(iface: dict) -> list[str]:
    lines = [f"{iface['name']} {iface.get('version', '')}  {iface.get('doc', '')}".rstrip(), ""]
    if iface.get("tasks"):
        lines += ["tasks:", *table([[t["name"], _period(t["period_s"]), t.get("doc", "")]
                                    for t in iface["tasks"]])]
    lines += ["services:", *table([[s["name"], s["kind"], s.get("doc", "")] for s in iface["services"]])]
    lines += ["ports:", *table([[p["name"], p["direction"], shorten(p["type"], 40), p.get("doc", "")]
                                for p in iface["ports"]])]
    if iface.get("exceptions"):
        lines += ["exceptions:", *table([[x["name"] + " " + describe_schema(x["detail"]), x.get("doc", "")]
                                         for x in iface["exceptions"]])]
    return lines


def service_doc(iface: dict, s: dict) -> list[str]:
    """The help text of one service: usage, inputs, outputs, exceptions, interrupts, task."""
    where = f" in task {s['task']} ({_period(s['period_s'])})" if s.get("task") else ""
    lines = [f"{iface['name']}.{s['name']}  {s['kind']}{where}"]
    if s.get("doc"):
        lines.append(f"  {s['doc']}")
    lines += ["", f"usage: {service_usage(iface['name'], s)}"]
    lines += _fields_doc("inputs", s["inputs"], show_required=True)
    lines += _fields_doc("outputs", s["outputs"], show_required=False)
    docs = {x["name"]: x for x in iface.get("exceptions", [])}
    if s.get("throws"):
        lines += ["throws:", *table([[t + (" " + describe_schema(docs[t]["detail"]) if t in docs else ""),
                                      docs.get(t, {}).get("doc", "")] for t in s["throws"]])]
    if s.get("interrupts"):
        lines.append(f"interrupts: {', '.join(s['interrupts'])}")
    return lines


def _fields_doc(title: str, schema: dict, show_required: bool) -> list[str]:
    props = schema.get("properties", {})
    if not props:
        return [f"{title}: none"]
    required = set(schema.get("required", []))
    rows = [[input_signature(n, p) if show_required else f"{n}: {describe_schema(p)}",
             ("(required) " if show_required and n in required else "") + p.get("description", "")]
            for n, p in props.items()]
    return [f"{title}:", *table(rows)]


def _period(period_s: float | None) -> str:
    return "no period" if period_s is None else f"period {period_s:g} s"


def _call(args: argparse.Namespace) -> int:
    console = args.console
    comp, service = split_target(args.target, ".", "SERVICE")
    proxy = _component(args, comp)
    decl = find_service(proxy.interface, service)
    label = f"{comp}.{service}"
    try:
        values = inputs_from_args(decl, args.extra, args.input)
    except UsageError as e:
        raise UsageError(f"{label}: {e}; usage: {service_usage(comp, decl)}") from None
    try:
        result = proxy.call(service, *values, wait=False)
        if isinstance(result, Request):
            if args.no_wait:
                return _report_sent(console, comp, result, args.json)
            result = _wait(console, label, result)
    except RemoteError as e:
        return report_remote_error(console, "call", label, e, proxy.interface)
    except KeyboardInterrupt:
        return EXIT_STOPPED
    if args.json:
        console.print(json.dumps(result or {}))
    else:
        console.print("\n".join(format_value(result)) if result else "done")
    return EXIT_OK


def _report_sent(console: Console, comp: str, rq: Request, as_json: bool) -> int:
    console.print(json.dumps({"id": rq.id}) if as_json else str(rq.id))
    if console.live:
        console.err.write(f"{comp}.{rq.service} #{rq.id} sent; abort it with: "
                          f"{console.command(f'abort {comp} {rq.id}')}\n")
    return EXIT_OK


def _wait(console: Console, label: str, rq: Request) -> Any:
    """Wait for an activity, with a live line on a terminal; on Ctrl-C say how to abort it."""
    show: Callable[[dict], None] | None = None
    if console.live:
        def show(status: dict) -> None:
            console.err.write(f"\r\x1b[K{progress_text(label, rq.id, status)}")
            console.err.flush()
    try:
        if show is not None:
            show(rq.last)
        return wait_for(rq, show)
    except KeyboardInterrupt:
        comp = label.split(".", 1)[0]
        console.err.write(f"\nstopped waiting: {label} #{rq.id} keeps running; abort it with: "
                          f"{console.command(f'abort {comp} {rq.id}')}\n")
        raise
    finally:
        if show is not None:
            console.err.write("\r\x1b[K")
            console.err.flush()


def wait_for(rq: Request, show: Callable[[dict], None] | None = None) -> Any:
    """The outputs of activity ``rq`` once it ends (or its exception), waiting in slices of
    :data:`WAIT_SLICE_S` so that Ctrl-C is seen and ``show`` gets each status."""
    while True:
        try:
            return rq.wait(WAIT_SLICE_S)
        except TimeoutError:
            if show is not None:
                show(rq.last)


def progress_text(label: str, rq_id: int, status: dict) -> str:
    """The live line: ``demo.GotoPosition #3 running main 1.2 s``."""
    parts = [f"{label} #{rq_id}", str(status.get("status", ""))]
    if status.get("state"):
        parts.append(str(status["state"]))
    if status.get("elapsed_s") is not None:
        parts.append(f"{status['elapsed_s']:.1f} s")
    return " ".join(parts)


def _abort(args: argparse.Namespace) -> int:
    console = args.console
    proxy = _component(args, args.component)
    label = f"{args.component} #{args.id}"
    status = proxy.request(args.id).poll()
    if status.get("status") == "error" and status["exception"].get("name") == "genomz::unknown_activity":
        console.error("abort", f"{args.component} has no activity {args.id} (finished ones are kept for a while)")
        return EXIT_USAGE
    if status.get("status") in ("done", "error"):
        console.print(f"{label} had already ended ({_final_text(status)})")
        return EXIT_OK
    proxy.abort(args.id)
    console.print(f"{label} aborted (it was {status.get('status')} in state {status.get('state')})")
    return EXIT_OK


def _final_text(status: dict) -> str:
    return "done" if status.get("status") == "done" else str(remote_error(status.get("exception") or {}))


def _echo(args: argparse.Namespace) -> int:
    console = args.console
    comp, port = split_target(args.target, "/", "PORT")
    proxy = _component(args, comp)
    find_port(proxy.interface, port)
    reader = proxy.port(port).subscribe()
    if reader.read() is None:
        console.err.write(f"{args.target} was never written; waiting for a first value\n")
    count = 1 if args.once else args.count
    try:
        for n, sample in enumerate(reader.samples(), start=1):
            value = extract_field(sample.value, args.field)
            print_value(console, value, args.json)
            if not args.json and not _is_inline(value):
                console.print("---")
            if count and n >= count:
                break
    except KeyboardInterrupt:
        pass
    finally:
        reader.close()
    return EXIT_OK


def _hz(args: argparse.Namespace) -> int:
    console = args.console
    comp, port = split_target(args.target, "/", "PORT")
    proxy = _component(args, comp)
    find_port(proxy.interface, port)
    reader = proxy.port(port)
    before = reader.read()
    old_seq = before.seq if before is not None else 0  # what a late joiner gets first: no arrival
    meter = RateMeter(args.window)
    end = None if args.duration is None else time.monotonic() + args.duration
    last_report = time.monotonic()
    try:
        for sample in samples_until(reader, end):
            if sample is not None and (meter.received or sample.seq > old_seq):
                meter.add(sample.timestamp, sample.seq)
            if time.monotonic() >= last_report + REPORT_EVERY_S:
                last_report = time.monotonic()
                console.print(_rate_line(args.target, meter))
    except KeyboardInterrupt:
        pass
    finally:
        reader.close()
    if time.monotonic() - last_report > REPORT_EVERY_S / 4:
        console.print(_rate_line(args.target, meter))
    return EXIT_OK


def _rate_line(name: str, meter: RateMeter) -> str:
    return format_rate(name, meter.rate()) if meter.received else f"{name}: no new samples"


def samples_until(reader: PortReader, end: float | None, tick_s: float = 0.1) -> Iterator[Sample | None]:
    """Samples as they arrive, and None after every ``tick_s`` without one, until ``end``
    (``time.monotonic()``; None: forever)."""
    while end is None or time.monotonic() < end:
        for sample in reader.samples(timeout=tick_s):
            yield sample
            if end is not None and time.monotonic() >= end:
                return
        yield None


def _shell(args: argparse.Namespace) -> int:
    if args.console.in_shell:
        args.console.error("shell", "already in the shell")
        return EXIT_USAGE
    from genomz.shell import run_shell

    return run_shell(args.ns)


# -- the parser -----------------------------------------------------------------------------

def _add_timeout(p: argparse.ArgumentParser) -> None:
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="S",
                   help=f"seconds to wait for the component (default {DEFAULT_TIMEOUT_S:g})")


def _add_port_target(p: argparse.ArgumentParser) -> None:
    p.add_argument("target", metavar="COMP/PORT")
    _add_timeout(p)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _add_own_verbs(sub: Any) -> None:
    run = sub.add_parser("run", help="host one component in this process")
    run.add_argument("spec", help="components/demo.py, or a module name such as components.demo")
    run.add_argument("--priority", type=int, metavar="N",
                     help="run the periodic exec tasks on SCHED_FIFO at priority N (1-99)")
    run.add_argument("--max-payload-bytes", type=_positive_int, default=DEFAULT_MAX_PAYLOAD_BYTES, metavar="N",
                     help=f"refuse requests and in-port samples larger than N bytes, undecoded "
                          f"(default {DEFAULT_MAX_PAYLOAD_BYTES})")
    run.set_defaults(func=_run)

    ls = sub.add_parser("list", help="live components, their services and ports")
    ls.add_argument("--json", action="store_true", help="the interfaces as JSON")
    _add_timeout(ls)
    ls.set_defaults(func=_list)

    doc = sub.add_parser("doc", help="a component's or a service's declaration, as help text")
    doc.add_argument("target", metavar="COMP[.SERVICE]")
    _add_timeout(doc)
    doc.set_defaults(func=_doc)

    call = sub.add_parser("call", help="call a service: COMP.SERVICE [name=value | value ...]",
                          usage="genomz call COMP.SERVICE [name=value | value ...] [--input JSON] [--json] "
                                "[--no-wait] [--timeout S] [--ns NS]",
                          description="Arguments: name=value (JSON when it parses, else a string), "
                                      "or values in declaration order, or --input JSON.")
    call.add_argument("target", metavar="COMP.SERVICE")
    call.add_argument("--input", metavar="JSON", help="the inputs as one JSON object")
    call.add_argument("--json", action="store_true", help="print the outputs as JSON")
    call.add_argument("--no-wait", action="store_true", help="activities: print the id and return")
    _add_timeout(call)
    call.set_defaults(func=_call, takes_extra=True)

    abort = sub.add_parser("abort", help="abort an activity by id")
    abort.add_argument("component", metavar="COMP")
    abort.add_argument("id", type=int, metavar="ID")
    _add_timeout(abort)
    abort.set_defaults(func=_abort)

    echo = sub.add_parser("echo", help="print a port's values as they come")
    _add_port_target(echo)
    echo.add_argument("--once", action="store_true", help="print one value and exit")
    echo.add_argument("--count", type=int, metavar="N", help="exit after N values")
    echo.add_argument("--json", action="store_true", help="one JSON value per line")
    echo.add_argument("--field", metavar="A.B", help="print only this field (a.b, or a.0.b)")
    echo.set_defaults(func=_echo)

    hz = sub.add_parser("hz", help="a port's rate, jitter and dropped samples, every second")
    _add_port_target(hz)
    hz.add_argument("--window", type=int, default=100, metavar="N", help="samples per statistic (default 100)")
    hz.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    hz.set_defaults(func=_hz)

    shell = sub.add_parser("shell", help="interactive prompt: the same verbs, completion, history")
    shell.set_defaults(func=_shell)


def _add_module_verbs(sub: Any) -> None:
    """Let each module of VERB_MODULES that exists add its verbs (one still being written,
    without ``add_verbs`` yet, adds none)."""
    for name in VERB_MODULES:
        if importlib.util.find_spec(name) is not None:
            add_verbs = getattr(importlib.import_module(name), "add_verbs", None)
            if add_verbs is not None:
                add_verbs(sub)


def _add_ns_everywhere(sub: Any) -> None:
    """``--ns`` after the verb too, where it overrides the one before the verb (or its default);
    a verb module's own ``--ns`` is left as it is."""
    for verb_parser in sub.choices.values():
        try:
            verb_parser.add_argument("--ns", default=argparse.SUPPRESS,
                                     help="namespace (default $GENOMZ_NS or h2bis)")
        except argparse.ArgumentError:
            pass


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="genomz", description="GenoM-style components over Zenoh.")
    p.add_argument("--ns", default=default_ns(), help="namespace (default $GENOMZ_NS or h2bis)")
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB")
    _add_own_verbs(sub)
    _add_module_verbs(sub)
    _add_ns_everywhere(sub)
    return p


def parse_command(parser: argparse.ArgumentParser, argv: Sequence[str]) -> argparse.Namespace:
    """Parse one command line. ``call`` keeps what argparse does not know (its arguments,
    negative numbers included) in ``args.extra``; other verbs refuse it (SystemExit 2)."""
    args, extra = parser.parse_known_args(list(argv))
    if extra and not getattr(args, "takes_extra", False):
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    args.extra = extra
    return args


def dispatch(args: argparse.Namespace, console: Console) -> int:
    """Run a parsed command on ``console``; errors become messages and exit codes."""
    args.console = console
    try:
        return args.func(args)
    except UsageError as e:
        console.error(args.verb, str(e))
        return EXIT_USAGE
    except NoAnswer as e:
        console.error(args.verb, str(e))
        return EXIT_NO_ANSWER
    except RemoteError as e:
        return report_remote_error(console, args.verb, args.verb, e)


def main(argv: list[str] | None = None) -> int:
    args = parse_command(build_parser(), sys.argv[1:] if argv is None else argv)
    console = Console()
    try:
        return dispatch(args, console)
    except BrokenPipeError:  # `genomz list | head`: the reader left, which is not an error
        sys.stdout = open(os.devnull, "w")
        return EXIT_OK
    finally:
        console.close()


if __name__ == "__main__":
    sys.exit(main())
