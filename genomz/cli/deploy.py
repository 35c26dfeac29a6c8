"""The deployment verbs: ``check FILE`` validates, ``launch FILE`` runs (docs/deployment.md).

Both run the deployment in the namespace the command line gives explicitly (``--ns``, before
or after the verb, or ``$GENOMZ_NS``) instead of the file's ``namespace``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from genomz.cli.values import positive_s
from genomz.deploy.model import Deployment, DeploymentError, in_namespace, load
from genomz.deploy.reader import Reader, read_toml
from genomz.deploy.wiring import unconnected, unconnected_warnings
from genomz.runtime.loader import LOAD_TIMEOUT_S
from genomz.transport import NS_ENV, default_ns

__all__ = ["add_verbs", "model_summary"]


def add_verbs(subparsers: argparse._SubParsersAction) -> None:
    """Define check and launch on the ``genomz`` command's subparsers."""
    check = subparsers.add_parser("check", help="validate a deployment file")
    _add_file_options(check, "print the validated deployment as one JSON object")
    check.set_defaults(func=_check)
    launch = subparsers.add_parser("launch", help="start a deployment, run its mission, stop it")
    _add_file_options(launch, "say what happens on stderr, and print the run's outcome on stdout as one "
                              "JSON object at the end")
    launch.add_argument("--run-dir", help="folder for logs and results (default runs/<time>-<name>)")
    launch.add_argument("--alive-timeout", type=float, default=30.0,
                        help="seconds each process has to bring its components up")
    launch.set_defaults(func=_launch)


def _add_file_options(verb: argparse.ArgumentParser, json_help: str) -> None:
    verb.add_argument("file")
    verb.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="override a key (value read as JSON when it parses)")
    verb.add_argument("--load-timeout", type=positive_s, default=LOAD_TIMEOUT_S, metavar="S",
                      help="seconds the component specs have to load, in a child process "
                           f"(default {LOAD_TIMEOUT_S:g})")
    verb.add_argument("--json", action="store_true", help=json_help)


def explicit_ns(args: argparse.Namespace) -> tuple[str, str] | None:
    """The namespace the command line gives, and how (``--ns`` or ``$GENOMZ_NS``); None when it
    gives none, and the file's applies. ``args.ns_explicit`` says whether one was given; a
    parser that does not set it: an ``--ns`` other than the default, or ``$GENOMZ_NS``, is."""
    ns = getattr(args, "ns", None)
    explicit = getattr(args, "ns_explicit", None)
    if explicit is None:
        explicit = ns is not None and (ns != default_ns() or NS_ENV in os.environ)
    if not explicit or ns is None:
        return None
    return ns, ("$GENOMZ_NS" if os.environ.get(NS_ENV) == ns else "--ns")


def _error(verb: str, args: argparse.Namespace, text: str) -> None:
    console = getattr(args, "console", None)
    if console is not None:
        console.error(verb, text)
    else:
        print(f"genomz {verb}: {text}", file=sys.stderr, flush=True)


def _load(verb: str, args: argparse.Namespace) -> Deployment | None:
    """The validated deployment, resolved (its specs loaded and checked against), in the
    namespace it runs in, or None after saying why."""
    from genomz.deploy.resolve import resolve

    try:
        d = resolve(load(args.file, args.set), load_timeout_s=args.load_timeout)
        given = explicit_ns(args)
        return in_namespace(d, *given) if given else d
    except DeploymentError as e:
        _error(verb, args, str(e))
        return None


def model_summary(d: Deployment) -> dict:
    """The validated deployment, as ``check --json`` prints it."""
    fox = d.foxglove
    return {
        "file": str(d.file), "namespace": d.namespace, "namespace_from": d.namespace_from or "file",
        "clock": {"mode": d.clock, "rate_hz": d.rate_hz, "pace": d.pace, "priority": d.realtime_priority,
                  "text": d.clock_text()},
        "processes": [{"name": p.name, "components": p.components, "host": p.host, "after": p.after,
                       "restart": p.restart, "max_restarts": p.max_restarts} for p in d.start_order()],
        "components": {n: {"spec": c.spec, "params": c.params, "connections": c.connections,
                           "drivers": c.drivers} for n, c in d.components.items()},
        "unconnected": [f"{c}/{p}" for c, p in unconnected(d.components)],
        "mission": None if d.mission is None else {
            "call": d.mission.call, "args": d.mission.args, "timeout_s": d.mission.timeout_s,
            "progress": None if d.mission.progress is None else {
                "port": d.mission.progress.port, "fields": d.mission.progress.fields}},
        "record": None if d.record is None else {
            "enabled": d.record.enabled, "path": d.record.path, "topics": d.record.topics, "mode": d.record.mode},
        "foxglove": None if fox is None else {"port": fox.port, "host": fox.host, "view": fox.view},
        "report": d.report,
        "cpus": sorted(d.cpus),
    }


def _check(args: argparse.Namespace) -> int:
    d = _load("check", args)
    if d is None:
        return 2
    if args.json:
        print(json.dumps(model_summary(d), default=str), flush=True)
        return 0
    for line in _unconnected_warnings(d):
        _error("check", args, f"warning: {line}")
    procs = ", ".join(f"{p.name}[{' '.join(p.components)}]" for p in d.start_order())
    fox = d.foxglove
    print(f"{args.file}: ok — namespace {d.namespace_text()}, clock {d.clock_text()}, processes {procs}"
          + (f", mission {d.mission.call}" if d.mission else "")
          + (f", cpu placements for {', '.join(map(str, sorted(d.cpus)))} cores" if d.cpus else "")
          + (f", foxglove on {fox.host}:{fox.port}" if fox and fox.port else ""))
    return 0


def _unconnected_warnings(d: Deployment) -> list[str]:
    """The in ports ``d`` connects to nothing, located in the file as it is (``d.text`` may have
    a namespace line more); unlocated if it cannot be read again."""
    try:
        text = read_toml(d.file)[0]
    except DeploymentError:
        text = ""
    return unconnected_warnings(Reader(d.file, text), d.components)


def _launch(args: argparse.Namespace) -> int:
    from genomz.deploy.launch import Launcher

    d = _load("launch", args)
    if d is None:
        return 2
    if not args.json:
        return Launcher(d, Path(args.run_dir) if args.run_dir else None, alive_timeout_s=args.alive_timeout).run()
    launcher = Launcher(d, Path(args.run_dir) if args.run_dir else None, out=sys.stderr,
                        alive_timeout_s=args.alive_timeout, error=lambda text: _error("launch", args, text))
    code = launcher.run()
    print(json.dumps(launcher.result(code), default=str), flush=True)
    return code
