"""The ``foxglove`` verb: serve a namespace live to Foxglove over its WebSocket protocol, until
SIGINT or SIGTERM (:mod:`genomz.foxglove.server`). It imports the SDK in its body: the other
verbs start without it."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from genomz.cli.console import EXIT_OK, EXIT_USAGE, UsageError
from genomz.signals import forward_signals
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES

__all__ = ["add_verbs"]

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765


def add_verbs(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("foxglove", help="serve the namespace live to Foxglove (WebSocket), until Ctrl-C")
    p.add_argument("--host", help=f"address to listen on (default the deployment's, else {DEFAULT_HOST})")
    p.add_argument("--port", type=_tcp_port,
                   help=f"TCP port (default the deployment's, else {DEFAULT_PORT}; 0: any free one)")
    p.add_argument("--view", metavar="MODULE",
                   help="the module whose make_view(deployment) draws the robot (default the deployment's)")
    p.add_argument("--deployment", metavar="FILE",
                   help="the deployment file: its [foxglove] view, host and port, and its namespace "
                        "unless --ns is given")
    p.add_argument("--log-dir", metavar="DIR", help="a run folder: its *.log lines go on /log")
    p.add_argument("--json", action="store_true", help="print the address as one JSON object")
    p.add_argument("--allow-remote", action="store_true",
                   help="let --host be an address other hosts reach (refused without: anyone there could connect)")
    p.add_argument("--origin", action="append", default=[], metavar="ORIGIN",
                   help="a web origin allowed to connect, besides the Foxglove app's (repeatable)")
    p.add_argument("--allow-service", action="append", default=[], metavar="[COMPONENT/]SERVICE",
                   help="serve it though it stops or rewires a component (kill, connect_port; repeatable)")
    p.add_argument("--deny-service", action="append", default=[], metavar="[COMPONENT/]SERVICE",
                   help="never serve it (repeatable)")
    p.add_argument("--anonymous-read", action="store_true",
                   help="under the deployment's ACL, a client without a token reads (it never calls)")
    p.add_argument("--tokens", metavar="FILE",
                   help="USER TOKEN lines (the file its owner's only): under the deployment's ACL, a client "
                        "giving ?token=TOKEN gets USER's rights")
    p.add_argument("--rights", metavar="FILE",
                   help="the rights genomz launch decided (a JSON file it writes): they replace the "
                        "deployment's and the flags'")
    p.add_argument("--tls-cert", metavar="PEM", help="serve wss:// with this certificate (and --tls-key)")
    p.add_argument("--tls-key", metavar="PEM", help="the certificate's private key")
    p.set_defaults(func=_foxglove)


def _tcp_port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"not a port number: {port} (0 to 65535)")
    return port


def _foxglove(args: argparse.Namespace) -> int:
    from genomz.foxglove.server import LiveServer, ServerError

    console = args.console
    deployment = _deployment(args.deployment)
    spec = getattr(deployment, "foxglove", None)
    ns = args.ns if deployment is None or getattr(args, "ns_explicit", True) else deployment.namespace
    log_dir = _log_dir(args.log_dir)
    host = args.host or getattr(spec, "host", None) or DEFAULT_HOST
    _refuse_a_remote_host_unless_allowed(host, args.allow_remote or getattr(spec, "allow_remote", False), console)
    access, policy = _rights(args, deployment)
    server = LiveServer(
        ns, host=host, access=access, policy=policy, tls=_tls(args),
        port=_first(args.port, getattr(spec, "port", None), DEFAULT_PORT),
        view=_view(args.view or getattr(spec, "view", None), deployment), log_dir=log_dir,
        max_payload_bytes=getattr(deployment, "max_payload_bytes", DEFAULT_MAX_PAYLOAD_BYTES),
        warn=lambda text: print(f"genomz foxglove: {text}", file=sys.stderr, flush=True))
    stop = threading.Event()
    restore = forward_signals([signal.SIGINT, signal.SIGTERM], lambda _: stop.set())
    try:
        try:
            url = server.start()
        except ServerError as e:
            console.error("foxglove", str(e))
            return EXIT_USAGE
        console.print(json.dumps({"url": url, "ns": ns}) if args.json else f"foxglove: serving {url}")
        stop.wait()
    finally:
        restore()
    server.stop()
    return EXIT_OK


def _refuse_a_remote_host_unless_allowed(host: str, allowed: bool, console: Any) -> None:
    from genomz.foxglove.access import is_loopback

    if is_loopback(host):
        return
    if not allowed:
        raise UsageError(f"--host {host} is not a loopback address: other hosts could connect; "
                         "add --allow-remote ([foxglove] allow_remote = true) if that is meant")
    console.error("foxglove", f"warning: serving on {host}, which other hosts may reach")


def _rights(args: argparse.Namespace, deployment: Any) -> tuple[Any, Any]:
    """``(access, policy)``: from ``--rights``, else from the deployment and the flags."""
    from genomz.foxglove.access import Access, AccessError, read_rights, read_tokens

    if not args.rights:
        return _access(args, deployment), _policy(args, getattr(deployment, "foxglove", None))
    try:
        rights = read_rights(Path(args.rights))
        tokens = read_tokens(Path(args.tokens)) if args.tokens else {}
    except AccessError as e:
        raise UsageError(str(e)) from None
    return Access(rights.acl, tokens, rights.anonymous, rights.origins), rights.policy


def _access(args: argparse.Namespace, deployment: Any) -> Any:
    """Who gets what: everyone all without an ACL; with one, a token's user its rights."""
    from genomz.foxglove.access import Access, AccessError, read_tokens

    spec = getattr(deployment, "foxglove", None)
    origins = tuple(getattr(spec, "origins", ())) + tuple(o.rstrip("/") for o in args.origin)
    acl = deployment.zenoh.acl if deployment is not None else {}
    if not acl:
        if args.tokens:
            raise UsageError(f"--tokens {args.tokens}: tokens need a --deployment with an ACL ([zenoh.acl])")
        return Access(origins=origins)
    try:
        tokens = read_tokens(Path(args.tokens)) if args.tokens else {}
    except AccessError as e:
        raise UsageError(str(e)) from None
    strangers = sorted(set(tokens.values()) - set(acl))
    if strangers:
        raise UsageError(f"--tokens {args.tokens}: {strangers[0]!r} is not a user of the deployment's ACL")
    anonymous = frozenset(getattr(spec, "anonymous", ())) | ({"read"} if args.anonymous_read else set())
    return Access({user: frozenset(rights) for user, rights in acl.items()}, tokens, anonymous, origins)


def _policy(args: argparse.Namespace, spec: Any) -> Any:
    """The deployment's ``[foxglove] services`` and the command line's, together."""
    from genomz.foxglove.access import SERVICE_ENTRY, ServicePolicy

    for flag, entries in (("--allow-service", args.allow_service), ("--deny-service", args.deny_service)):
        bad = [e for e in entries if not SERVICE_ENTRY.fullmatch(e)]
        if bad:
            raise UsageError(f"{flag} {bad[0]!r}: expected SERVICE or COMPONENT/SERVICE")
    return ServicePolicy(tuple(getattr(spec, "allow_services", ())) + tuple(args.allow_service),
                         tuple(getattr(spec, "deny_services", ())) + tuple(args.deny_service))


def _tls(args: argparse.Namespace) -> Any:
    if not args.tls_cert and not args.tls_key:
        return None
    if not (args.tls_cert and args.tls_key):
        raise UsageError("--tls-cert and --tls-key go together")
    import ssl

    context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    try:
        context.load_cert_chain(args.tls_cert, args.tls_key)
    except (OSError, ssl.SSLError) as e:
        raise UsageError(f"--tls-cert {args.tls_cert}: {e}") from None
    return context


def _first(*values: Any) -> Any:
    return next(v for v in values if v is not None)


def _deployment(path: str | None) -> Any:
    if path is None:
        return None
    from genomz.deploy.model import DeploymentError, load
    from genomz.deploy.project import use_project

    try:
        d = load(path)
    except DeploymentError as e:
        raise UsageError(str(e)) from None
    use_project(d.project)  # its view is imported from its project
    return d


def _view(module: str | None, deployment: Any) -> Any:
    if module is None:
        return None
    from genomz.foxglove.view import ViewError, load_view

    try:
        view = load_view(module, deployment)
    except ViewError as e:
        raise UsageError(str(e)) from None
    except Exception as e:  # the application's make_view failed: say how, in one line
        raise UsageError(f"view {module!r}: make_view failed: {type(e).__name__}: {e}") from None
    if not all(hasattr(view, name) for name in ("inputs", "robot_description", "asset", "start", "on_sample")):
        raise UsageError(f"view {module!r}: make_view returned a {type(view).__name__}, not a RobotView")
    return view


def _log_dir(path: str | None) -> Path | None:
    if path is None:
        return None
    folder = Path(path)
    if not folder.is_dir():
        raise UsageError(f"--log-dir {path}: not a folder")
    return folder
