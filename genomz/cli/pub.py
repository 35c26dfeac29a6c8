"""``genomz pub COMP/PORT VALUE``: write an in port by hand, GenoM's way.

``pub`` makes a temporary out port of the in port's type, owned by a writer of its own,
``pub-<pid>`` (its liveliness token, its interface and the last sample on its port key, as a
component's: ``list`` shows it, and the in port sees a live writer), connects the in port to it
with the standard ``connect_port`` service, and publishes the value at ``--rate``. When it
stops (Ctrl-C, SIGTERM, ``--count`` reached, or an error) it connects the in port back to the
source it had before (what ``connect_port`` answered, ``previous``), then leaves: its token
goes, so a component that watches its writer's liveliness knows at once. The writer's name is
no component's, so the in port holds it on a lease: when its token goes without pub connecting
back (pub was killed), the host connects the port back to ``previous`` itself. An in port that
read nowhere before reads nowhere again, and keeps the last value it read.

``--count N`` publishes N samples, one period apart, and stops one period after the last (as
ROS 2's ``topic pub --times N``; ``--count 1`` for ``--once``): a port without a source keeps
the last value it read; one with a watchdog (``locomotion/speed_cmd``) obeys only from the
second sample on (its first sample is of unknown age), and stops when pub ends.

Under an access-control list, ``pub`` needs the call right (``connect_port``: a denied call is
said to be one) and the write right (its samples: the router drops them silently otherwise).
Its liveliness token and queryables are not granted by those rights: there, the in port takes
its writer for alive (no news of it), nothing lists it, and a killed pub's lease never ends.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import threading
import time
from typing import Any

import zenoh

from genomz.cli.console import EXIT_NO_ANSWER, EXIT_OK, Console, UsageError
from genomz.cli.values import add_timeout, find_port, port_value, positive_hz, positive_int, split_target
from genomz.client import ComponentProxy, NoAnswer, RemoteError
from genomz.interface import PortInfo
from genomz.signals import forward_signals
from genomz.transport import RELIABLE, alive_key, interface_key, pack_sample, port_key

__all__ = ["add_verbs", "PortWriter", "DEFAULT_RATE_HZ"]

DEFAULT_RATE_HZ = 10.0


def add_verbs(sub: argparse._SubParsersAction) -> None:
    """Define pub on the ``genomz`` command's subparsers."""
    p = sub.add_parser("pub", help="write an in port by hand: connect it to a temporary writer while pub runs",
                       usage="genomz pub COMP/PORT VALUE... [--rate HZ] [--count N] [--json] [--timeout S] [--ns NS]",
                       description="VALUE: one JSON value ('{\"v_mps\": 0.2, \"omega_radps\": 0, \"stamp_s\": 0}'), "
                                   "or name=value pairs for the fields. The in port is connected to pub's writer "
                                   "while pub runs, and back to its previous source when it stops.")
    p.add_argument("target", metavar="COMP/PORT")
    p.add_argument("value", nargs="+", metavar="VALUE")
    p.add_argument("--rate", type=positive_hz, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help=f"samples per second (default {DEFAULT_RATE_HZ:g})")
    p.add_argument("--count", type=positive_int, metavar="N", help="stop after N samples (default: Ctrl-C)")
    p.add_argument("--json", action="store_true", help="print the outcome as JSON")
    add_timeout(p)
    p.set_defaults(func=_pub)


class PortWriter:
    """A temporary out port ``<name>/<port>``, as a component's: samples ``[timestamp_s, seq,
    value]`` on its key, the last one to queries, an interface with that one port, and a
    liveliness token."""

    def __init__(self, session: zenoh.Session, ns: str, name: str, decl: PortInfo, doc: str):
        self.name = name
        self.port = decl.name
        self.remote = f"{name}/{self.port}"
        self.key = port_key(ns, name, self.port)
        self._interface = _writer_interface(name, decl, doc)
        self._lock = threading.Lock()
        self._seq = 0
        self._last: bytes | None = None
        self._session = session
        self._queryables = [session.declare_queryable(self.key, self._answer_last),
                            session.declare_queryable(interface_key(ns, name), self._answer_interface)]
        self._token = session.liveliness().declare_token(alive_key(ns, name))

    @property
    def published(self) -> int:
        return self._seq

    def write(self, value: Any) -> None:
        """Publish ``value`` (already checked against the port's type), stamped on the
        monotonic clock, as realtime components stamp theirs. A put of the session, not of a
        declared publisher: behind a router whose access control hides the subscribers from a
        user with the write right, a publisher would see none and drop every sample."""
        with self._lock:
            self._seq += 1
            self._last = pack_sample(time.monotonic(), self._seq, value)
            self._session.put(self.key, self._last, congestion_control=RELIABLE, express=True)

    def _answer_last(self, query: zenoh.Query) -> None:
        try:
            if self._last is not None:
                query.reply(self.key, self._last)
        finally:
            query.drop()

    def _answer_interface(self, query: zenoh.Query) -> None:
        try:
            query.reply(query.key_expr, json.dumps(self._interface).encode())
        finally:
            query.drop()

    def close(self) -> None:
        self._token.undeclare()
        for q in self._queryables:
            q.undeclare()


def _writer_interface(name: str, decl: PortInfo, doc: str) -> dict:
    port = {"name": decl.name, "direction": "out", "doc": doc, "schema": decl.schema, "type": decl.type,
            "lossy": decl.lossy}
    body = {"name": name, "doc": doc, "version": "", "ports": [port], "tasks": [], "services": [],
            "exceptions": [], "drivers": {}}
    body["digest"] = hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]
    return body


def _pub(args: argparse.Namespace) -> int:
    console = args.console
    comp, port = split_target(args.target, "/", "PORT")
    client = console.client(args.ns)
    proxy = client.component(comp, timeout=args.timeout)
    decl = find_port(proxy.interface, port)
    if decl.direction != "in":
        raise UsageError(f"{args.target} is an {decl.direction} port: pub writes in ports "
                         f"(in ports of {comp}: {', '.join(_in_ports(proxy)) or 'none'})")
    value = port_value(args.value, decl.schema)
    previous: str | None = None
    writer = PortWriter(client.session, client.ns, f"pub-{os.getpid()}", decl,
                        f"genomz pub: a temporary writer of {args.target}")
    stop = threading.Event()
    restore_signals = forward_signals([signal.SIGINT, signal.SIGTERM], lambda _: stop.set())
    connected = False
    try:
        writer.write(value)  # before connecting: the in port asks for the last sample as it connects
        previous = _previous_source(_connect(proxy, port, writer.remote, f"connect {args.target} to pub's writer"))
        connected = True
        if not args.json:
            console.err.write(f"publishing {args.target} at {args.rate:g} Hz from {writer.remote} "
                              f"(source before: {previous or 'none'}); Ctrl-C stops\n")
            console.err.flush()
        _publish(writer, value, 1.0 / args.rate, args.count, stop)
    finally:
        try:
            reconnected = connected and _reconnect(console, proxy, port, previous)
        finally:
            writer.close()
            restore_signals()
    return _report(console, args, writer, previous, reconnected)


def _in_ports(proxy: ComponentProxy) -> list[str]:
    return [p.name for p in proxy.interface.in_ports()]


def _connect(proxy: ComponentProxy, port: str, remote: str, what: str) -> dict | None:
    """``connect_port(port, remote)``'s outputs, a silence said to be one (not running, or the
    call right denied)."""
    try:
        return proxy.call("connect_port", local=port, remote=remote)
    except NoAnswer as e:
        raise NoAnswer(f"{what}: {e}") from None


def _previous_source(outputs: dict | None) -> str | None:
    """Where the in port read before, ``COMP/PORT``, from ``connect_port``'s outputs (None: nowhere,
    or a component whose ``connect_port`` does not say)."""
    return None if outputs is None else outputs.get("previous")


def _publish(writer: PortWriter, value: Any, period_s: float, count: int | None, stop: threading.Event) -> None:
    """Write ``value`` every ``period_s`` (the first is written), ``count`` times in all or
    until ``stop``; after the last, one more period passes (the reader's chance to read it)."""
    next_s = time.monotonic() + period_s
    while not stop.wait(max(0.0, next_s - time.monotonic())):
        if count is not None and writer.published >= count:
            return
        writer.write(value)
        next_s = max(next_s + period_s, time.monotonic())  # late (a loaded machine): no burst to catch up


def _reconnect(console: Console, proxy: ComponentProxy, port: str, previous: str | None) -> bool:
    """Connect the in port back to ``previous``; False when there is none or it failed (said)."""
    if previous is None:
        return False
    try:
        _connect(proxy, port, previous, f"connect {proxy.name}/{port} back to {previous}")
        return True
    except (NoAnswer, RemoteError) as e:
        console.error("pub", str(e))
        return False


def _report(console: Console, args: argparse.Namespace, writer: PortWriter, previous: str | None,
            reconnected: bool) -> int:
    if args.json:
        console.print_json({"port": args.target, "writer": writer.remote, "published": writer.published,
                            "rate_hz": args.rate, "source": previous, "reconnected": reconnected})
    else:
        back = (f"connected back to {previous}" if reconnected else
                "no source before: it keeps the last value" if previous is None else f"NOT connected back to {previous}")
        console.print(f"published {writer.published} sample{'s' * (writer.published != 1)} on {args.target}; {back}")
    return EXIT_OK if reconnected or previous is None else EXIT_NO_ANSWER
