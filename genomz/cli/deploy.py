"""The deployment verbs: ``check FILE`` validates, ``launch FILE`` runs (docs/deployment.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from genomz.cli.values import positive_s
from genomz.deploy.model import Deployment, DeploymentError, load
from genomz.runtime.loader import LOAD_TIMEOUT_S

__all__ = ["add_verbs"]


def add_verbs(subparsers: argparse._SubParsersAction) -> None:
    """Define check and launch on the ``genomz`` command's subparsers."""
    check = subparsers.add_parser("check", help="validate a deployment file")
    _add_file_options(check)
    check.set_defaults(func=_check)
    launch = subparsers.add_parser("launch", help="start a deployment, run its mission, stop it")
    _add_file_options(launch)
    launch.add_argument("--run-dir", help="folder for logs and results (default runs/<time>-<name>)")
    launch.add_argument("--alive-timeout", type=float, default=30.0,
                        help="seconds each process has to bring its components up")
    launch.set_defaults(func=_launch)


def _add_file_options(verb: argparse.ArgumentParser) -> None:
    verb.add_argument("file")
    verb.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="override a key (value read as JSON when it parses)")
    verb.add_argument("--load-timeout", type=positive_s, default=LOAD_TIMEOUT_S, metavar="S",
                      help="seconds the component specs have to load, in a child process "
                           f"(default {LOAD_TIMEOUT_S:g})")


def _load(verb: str, args: argparse.Namespace) -> Deployment | None:
    """The validated deployment, or None after saying why on stderr."""
    try:
        return load(args.file, args.set, load_timeout_s=args.load_timeout)
    except DeploymentError as e:
        print(f"genomz {verb}: {e}", file=sys.stderr)
        return None


def _check(args: argparse.Namespace) -> int:
    d = _load("check", args)
    if d is None:
        return 2
    procs = ", ".join(f"{p.name}[{' '.join(p.components)}]" for p in d.start_order())
    print(f"{args.file}: ok — namespace {d.namespace}, clock {d.clock_text()}, processes {procs}"
          + (f", mission {d.mission.call}" if d.mission else "")
          + (f", cpu placements for {', '.join(map(str, sorted(d.cpus)))} cores" if d.cpus else ""))
    return 0


def _launch(args: argparse.Namespace) -> int:
    from genomz.deploy.launch import Launcher

    d = _load("launch", args)
    if d is None:
        return 2
    return Launcher(d, Path(args.run_dir) if args.run_dir else None,
                    alive_timeout_s=args.alive_timeout).run()
