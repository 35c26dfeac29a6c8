"""The verbs on live components: ``run`` (host one component), ``list``, ``doc``, ``call``,
``abort``, ``echo`` and ``hz`` (``pub`` and ``bw``: :mod:`genomz.cli.pub`, :mod:`genomz.cli.bandwidth`).

With ``--json``: ``run`` prints one object when hosting starts (``{"component", "ns", "status":
"running"}``) and one when it stops (``"status": "stopped"``); ``doc`` the declaration (the
interface, a service's or a port's); ``abort`` ``{"id", "status"}``; ``echo`` one value a line
(``{"timestamp_s", "seq", "value"}`` with ``--timestamps``); ``hz`` one statistic a line."""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from typing import TYPE_CHECKING, Any, Callable, Iterator

from genomz.cli.console import (
    EXIT_NO_ANSWER, EXIT_OK, EXIT_STOPPED, EXIT_USAGE, Console, UsageError, report_remote_error,
)
from genomz.cli.columns import csv_columns, csv_row, sub_schema
from genomz.cli.namespaces import live_namespaces, namespace_lines
from genomz.cli.rates import RateMeter, rate_json, rate_line
from genomz.cli.render import (
    component_doc, format_value, is_inline, list_lines, port_doc, print_value, progress_text, service_doc,
    service_usage,
)
from genomz.cli.values import (
    add_timeout, component_name, extract_field, find_port, find_service, inputs_from_args, positive_int, split_target,
)
from genomz.client import Client, ComponentProxy, PortReader, RemoteError, Request, Sample, is_alive, remote_error
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES

if TYPE_CHECKING:
    import zenoh

    from genomz.model import Component
    from genomz.runtime.host import ComponentHost

__all__ = ["add_verbs", "wait_for", "samples_until"]

RUN_ALIVE_CHECK_S = 0.5
"""How long ``run`` looks for a component of the same name already alive in its namespace."""
REPORT_EVERY_S = 1.0
"""How often ``hz`` prints its statistics."""
WAIT_SLICE_S = 0.25
"""An activity is waited for in slices this long: the live line's refresh, Ctrl-C's latency."""


def add_verbs(sub: argparse._SubParsersAction) -> None:
    """Define run, list, doc, call, abort, echo and hz on the ``genomz`` command's subparsers."""
    run = sub.add_parser("run", help="host one component in this process")
    run.add_argument("spec", help="components/demo.py, or a module name such as components.demo")
    run.add_argument("--priority", type=int, metavar="N",
                     help="run the periodic exec tasks on SCHED_FIFO at priority N (1-99)")
    run.add_argument("--max-payload-bytes", type=positive_int, default=DEFAULT_MAX_PAYLOAD_BYTES, metavar="N",
                     help=f"refuse requests and in-port samples larger than N bytes, undecoded "
                          f"(default {DEFAULT_MAX_PAYLOAD_BYTES})")
    run.add_argument("--json", action="store_true", help="one JSON line when hosting starts, one when it stops")
    run.set_defaults(func=_run)
    ls = sub.add_parser("list", help="live components, their services and ports (--all: the namespaces in use)")
    ls.add_argument("--json", action="store_true", help="the interfaces as JSON")
    ls.add_argument("--all", action="store_true", help="the namespaces in use and their components")
    add_timeout(ls)
    ls.set_defaults(func=_list)

    doc = sub.add_parser("doc", help="a component's, a service's or a port's declaration, as help text")
    doc.add_argument("target", metavar="COMP[.SERVICE|/PORT]")
    doc.add_argument("--json", action="store_true", help="the declaration as JSON")
    add_timeout(doc)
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
    add_timeout(call)
    call.set_defaults(func=_call, takes_extra=True)

    abort = sub.add_parser("abort", help="abort an activity by id")
    abort.add_argument("component", metavar="COMP")
    abort.add_argument("id", type=int, metavar="ID")
    abort.add_argument("--json", action="store_true", help='print {"id", "status"}')
    add_timeout(abort)
    abort.set_defaults(func=_abort)

    echo = sub.add_parser("echo", help="print a port's values as they come")
    _add_port_target(echo)
    echo.add_argument("--once", action="store_true", help="print one value and exit")
    echo.add_argument("--count", type=int, metavar="N", help="exit after N values")
    echo.add_argument("--json", action="store_true", help="one JSON value per line")
    echo.add_argument("--csv", action="store_true", help="CSV: a header from the port's fields (a.b, a[0]), "
                                                         "one row per value")
    echo.add_argument("--timestamps", action="store_true", help="with each value its timestamp_s and seq")
    echo.add_argument("--field", metavar="A.B", help="print only this field (a.b, or a.0.b)")
    echo.set_defaults(func=_echo)

    hz = sub.add_parser("hz", help="a port's rate, jitter and dropped samples, every second")
    _add_port_target(hz)
    hz.add_argument("--window", type=int, default=100, metavar="N", help="samples per statistic (default 100)")
    hz.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    hz.add_argument("--json", action="store_true", help="one JSON object per report (rate_hz null: too few samples)")
    hz.set_defaults(func=_hz)


def _add_port_target(p: argparse.ArgumentParser) -> None:
    p.add_argument("target", metavar="COMP/PORT")
    add_timeout(p)


def _component(args: argparse.Namespace, name: str) -> ComponentProxy:
    return args.console.client(args.ns).component(component_name(name), timeout=args.timeout)


def _run(args: argparse.Namespace) -> int:
    """Host one component through the deployment processes' :func:`~genomz.process.run_plan`:
    a plan of one component, on the realtime clock."""
    from genomz.cli.gen import gen_component
    from genomz.model import DeclarationError
    from genomz.process import ComponentPlan, ProcessPlan, run_plan, task_scheduling
    from genomz.runtime.loader import load_component
    from genomz.transport import default_ns

    try:
        comp = gen_component(args) if args.spec.endswith(".gen") else load_component(args.spec)
    except DeclarationError as e:
        raise UsageError(str(e)) from None
    plan = ProcessPlan(name=comp.name, ns=args.ns or default_ns(), realtime_priority=args.priority,
                       components=[ComponentPlan(spec=args.spec, max_payload_bytes=args.max_payload_bytes)])
    try:
        task_scheduling(plan)  # a bad priority is a usage error, said before anything opens
    except ValueError as e:
        raise UsageError(f"--priority: {e}") from None
    return run_plan(plan, [comp], RunFront(args.console, args.json))


class RunFront:
    """``genomz run``'s side of :func:`~genomz.process.run_plan`: it refuses a component whose name
    is already alive in the namespace, says when hosting starts and (``--json``) stops, and its
    host's lines are ``[COMP] ...``."""

    def __init__(self, console: Console, as_json: bool):
        self._console = console
        self._as_json = as_json
        self._ns = ""

    def admit(self, session: zenoh.Session, ns: str, comp: Component) -> bool:
        self._ns = ns
        if not is_alive(session, ns, comp.name, RUN_ALIVE_CHECK_S):
            return True
        self._console.error("run", f"a component {comp.name!r} is already alive in namespace {ns!r}; "
                                   f"stop it, or run this one in another namespace (--ns OTHER)")
        return False

    def log(self, comp: str) -> Callable[[str], None]:
        return lambda msg: print(f"[{comp}] {msg}", file=sys.stderr, flush=True)

    def up(self, host: ComponentHost) -> None:
        self._say(host.component.name, "running")

    def down(self, hosts: list[ComponentHost]) -> None:
        if self._as_json:
            for host in hosts:
                self._say(host.component.name, "stopped")

    def _say(self, comp: str, status: str) -> None:
        if self._as_json:
            self._console.print_json({"component": comp, "ns": self._ns, "status": status})
        else:
            self._console.err.write(f"{comp} {status} in namespace {self._ns}\n")
            self._console.err.flush()


def _list(args: argparse.Namespace) -> int:
    console = args.console
    client = console.client(args.ns)
    if args.all:
        return _list_namespaces(console, client, args)
    names = _live_components(client, args.timeout)
    if not names:
        console.error("list", f"no live component in namespace {client.ns!r} (not running, or access denied)")
        return EXIT_NO_ANSWER
    interfaces = [client.interface(n, timeout=args.timeout) for n in names]
    if args.json:
        console.print(json.dumps([i.raw for i in interfaces]))
        return EXIT_OK
    for i, iface in enumerate(interfaces):
        console.print(("\n" if i else "") + "\n".join(list_lines(iface)))
    return EXIT_OK


def _list_namespaces(console: Console, client: Client, args: argparse.Namespace) -> int:
    namespaces = live_namespaces(client.session, args.timeout)
    if args.json:
        console.print_json([{"ns": ns, "components": comps} for ns, comps in namespaces.items()])
        return EXIT_OK
    if not namespaces:
        console.error("list", "no live component in any namespace (not running, or access denied)")
        return EXIT_NO_ANSWER
    console.print("\n".join(namespace_lines(namespaces)))
    return EXIT_OK


def _live_components(client: Client, timeout_s: float) -> list[str]:
    """The live components, asking again for up to ``timeout_s`` while there is none."""
    end = time.monotonic() + timeout_s
    while True:
        names = client.components(timeout_s=min(1.0, timeout_s))
        if names or time.monotonic() >= end:
            return names
        time.sleep(0.1)


def _doc(args: argparse.Namespace) -> int:
    comp, sep, name = _doc_target(args.target)
    iface = _component(args, comp).interface
    if sep == "/":
        decl = find_port(iface, name)
        lines = port_doc(iface, decl)
    elif name:
        decl = find_service(iface, name)
        lines = service_doc(iface, decl)
    else:
        decl, lines = iface, component_doc(iface)
    if args.json:
        args.console.print_json(decl.raw)
    else:
        args.console.print("\n".join(lines))
    return EXIT_OK


def _doc_target(target: str) -> tuple[str, str, str]:
    """``demo`` / ``demo.SetSpeed`` / ``demo/Mobile`` as (comp, separator, name)."""
    port_at, service_at = target.find("/"), target.find(".")
    sep = "/" if port_at >= 0 and (service_at < 0 or port_at < service_at) else "." if service_at >= 0 else ""
    comp, _, name = target.partition(sep) if sep else (target, "", "")
    if sep and not (comp and name):
        raise UsageError(f"expected COMP, COMP.SERVICE or COMP/PORT, got {target!r}")
    return component_name(comp), sep, name and component_name(name, "port" if sep == "/" else "service")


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
    show = _live_line(console, label, rq.id) if console.live else None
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


def _live_line(console: Console, label: str, rq_id: int) -> Callable[[dict], None]:
    """What shows an activity's status on stderr, in place."""
    def show(status: dict) -> None:
        console.err.write(f"\r\x1b[K{progress_text(label, rq_id, status)}")
        console.err.flush()
    return show


def wait_for(rq: Request, show: Callable[[dict], None] | None = None) -> Any:
    """The outputs of activity ``rq`` once it ends (or its exception), waiting in slices of
    :data:`WAIT_SLICE_S` so that Ctrl-C is seen and ``show`` gets each status."""
    while True:
        try:
            return rq.wait(WAIT_SLICE_S)
        except TimeoutError:
            if show is not None:
                show(rq.last)


def _abort(args: argparse.Namespace) -> int:
    console = args.console
    proxy = _component(args, args.component)
    label = f"{args.component} #{args.id}"
    status = proxy.request(args.id).poll()
    if status.get("status") == "error" and status["exception"].get("name") == "genomz::unknown_activity":
        console.error("abort", f"{args.component} has no activity {args.id} (finished ones are kept for a while)")
        return EXIT_USAGE
    if status.get("status") in ("done", "error"):
        if args.json:
            console.print_json({"id": args.id, "status": "ended", "outcome": _final_text(status)})
        else:
            console.print(f"{label} had already ended ({_final_text(status)})")
        return EXIT_OK
    proxy.abort(args.id)
    if args.json:
        console.print_json({"id": args.id, "status": "aborted", "was": status.get("status"),
                            "state": status.get("state")})
    else:
        console.print(f"{label} aborted (it was {status.get('status')} in state {status.get('state')})")
    return EXIT_OK


def _final_text(status: dict) -> str:
    return "done" if status.get("status") == "done" else str(remote_error(status.get("exception") or {}))


def _echo(args: argparse.Namespace) -> int:
    console = args.console
    if args.csv and args.json:
        raise UsageError("--csv or --json, not both")
    comp, port = split_target(args.target, "/", "PORT")
    proxy = _component(args, comp)
    schema = sub_schema(find_port(proxy.interface, port).schema, args.field)
    show = _csv_printer(console, schema, args.timestamps) if args.csv else _value_printer(console, args)
    reader = proxy.port(port).subscribe()
    if reader.read() is None:
        console.err.write(f"{args.target} was never written; waiting for a first value\n")
    count = 1 if args.once else args.count
    try:
        for n, sample in enumerate(reader.samples(), start=1):
            show(sample, extract_field(sample.value, args.field))
            if count and n >= count:
                break
    except KeyboardInterrupt:
        pass
    finally:
        reader.close()
    return EXIT_OK


def _value_printer(console: Console, args: argparse.Namespace) -> Callable[[Sample, Any], None]:
    """How ``echo`` prints a value: as JSON (``{"timestamp_s", "seq", "value"}`` with
    ``--timestamps``), or as text (after a ``t=... seq=...`` line with ``--timestamps``)."""
    def show(sample: Sample, value: Any) -> None:
        if args.json:
            console.print_json({"timestamp_s": sample.timestamp, "seq": sample.seq, "value": value}
                               if args.timestamps else value)
            return
        if args.timestamps:
            console.print(f"t={sample.timestamp:.6f} seq={sample.seq}")
        print_value(console, value, False)
        if not is_inline(value):
            console.print("---")
    return show


def _csv_printer(console: Console, schema: dict, timestamps: bool) -> Callable[[Sample, Any], None]:
    """How ``echo --csv`` prints: the header from ``schema`` at once, then a row per value."""
    writer = csv.writer(console.out, lineterminator="\n")
    stamp = ["timestamp_s", "seq"] if timestamps else []
    writer.writerow(stamp + csv_columns(schema))
    console.out.flush()

    def show(sample: Sample, value: Any) -> None:
        writer.writerow(([repr(sample.timestamp), str(sample.seq)] if timestamps else []) + csv_row(value, schema))
        console.out.flush()
    return show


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
            if sample is not None and (meter.received or sample.seq != old_seq):
                meter.add(sample.timestamp, sample.seq)
            if time.monotonic() >= last_report + REPORT_EVERY_S:
                last_report = time.monotonic()
                _print_rate(console, args, meter)
    except KeyboardInterrupt:
        pass
    finally:
        reader.close()
    if time.monotonic() - last_report > REPORT_EVERY_S / 4:
        _print_rate(console, args, meter)
    return EXIT_OK


def _print_rate(console: Console, args: argparse.Namespace, meter: RateMeter) -> None:
    if args.json:
        console.print_json(rate_json(args.target, meter))
    else:
        console.print(rate_line(args.target, meter))


def samples_until(reader: PortReader, end: float | None, tick_s: float = 0.1) -> Iterator[Sample | None]:
    """Samples as they arrive, and None after every ``tick_s`` without one, until ``end``
    (``time.monotonic()``; None: forever)."""
    while end is None or time.monotonic() < end:
        for sample in reader.samples(timeout=tick_s):
            yield sample
            if end is not None and time.monotonic() >= end:
                return
        yield None
