"""One command on a console: where verbs write, how a command line is parsed and run, and how
errors become one line and an exit code.

With ``--json`` on the command line (``console.json``), an error is ONE JSON object on stderr,
``{"verb": VERB, "error": TEXT}``, argparse's usage errors included.

Exit codes: 0 done; 1 the service threw (``run``: a component of that name is already alive in
the namespace); 2 usage or input error; 3 nothing answered (the component is not running, or
access is denied); 130 the user stopped waiting (Ctrl-C).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass, field
from typing import Sequence, TextIO

from genomz.client import Client, NoAnswer, RemoteError, connect
from genomz.extras import missing_extra
from genomz.interface import Interface, InterfaceError
from genomz.transport import DEFAULT_NS, NS_ENV, default_ns

__all__ = [
    "Console", "UsageError", "parse_command", "dispatch", "exit_code_for", "describe_remote_error",
    "report_remote_error", "CommandParser", "NS_HELP", "EXIT_OK", "EXIT_THREW", "EXIT_USAGE", "EXIT_NO_ANSWER", "EXIT_STOPPED",
]

EXIT_OK, EXIT_THREW, EXIT_USAGE, EXIT_NO_ANSWER = 0, 1, 2, 3
EXIT_STOPPED = 130
NS_HELP = f"namespace (default $GENOMZ_NS or {DEFAULT_NS})"
"""The help of ``--ns``, before the verb and after it; after it, it overrides the one before (or
its default), so a verb's ``--ns`` leaves the value alone unless given."""
INPUT_ERRORS = frozenset({"genomz::bad_input", "genomz::unknown_service", "genomz::unknown_activity"})
"""Remote exceptions that mean the request itself was wrong: exit 2, not 1."""


class UsageError(Exception):
    """A usage or input error, detected before anything was sent: exit 2."""


class _BadCommandLine(Exception):
    """What argparse refused, raised by :class:`CommandParser` instead of exiting."""

    def __init__(self, parser: argparse.ArgumentParser, message: str):
        super().__init__(message)
        self.parser = parser


class CommandParser(argparse.ArgumentParser):
    """The ``genomz`` parser and its verbs' (argparse gives subparsers their parent's class):
    a refused command line raises, so that :func:`parse_command` reports it as text or as JSON."""

    def error(self, message: str):  # type: ignore[override]
        raise _BadCommandLine(self, message)


@dataclass
class Console:
    """Where verbs write, and the clients they use (one per namespace, closed together).

    On the command line, errors are prefixed with ``genomz VERB:`` and hints spell commands
    ``genomz abort ...``; in the shell (``in_shell``) both go without the ``genomz``.
    """

    out: TextIO = field(default_factory=lambda: sys.stdout)
    err: TextIO = field(default_factory=lambda: sys.stderr)
    in_shell: bool = False
    json: bool = False
    """Errors as one JSON object (set by :func:`dispatch` from ``args.json``)."""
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
        if self.json:
            print(json.dumps({"verb": verb, "error": text}), file=self.err, flush=True)
        else:
            print(text if self.in_shell else f"genomz {verb}: {text}", file=self.err, flush=True)

    def print_json(self, value: object) -> None:
        """One JSON value on one line of stdout."""
        self.print(json.dumps(value))

    def close(self) -> None:
        for c in self._clients.values():
            c.close()
        self._clients.clear()


def exit_code_for(name: str) -> int:
    """The exit code of a remote exception: 2 when the request was wrong, else 1."""
    return EXIT_USAGE if name in INPUT_ERRORS else EXIT_THREW


def describe_remote_error(label: str, e: RemoteError, interface: Interface | None = None) -> str:
    """What a remote exception means, for a person."""
    d = e.detail
    if e.name == "genomz::bad_input":
        where = f"input {d['field']!r}: " if d.get("field") else "bad input: "
        return f"{label}: {where}{d.get('reason', '')}"
    if e.name == "genomz::unknown_service":
        return f"{label}: no such service (services: {', '.join(d.get('known', []))})"
    if e.name == "genomz::unknown_activity":
        return f"{label}: no activity {d.get('id')} (finished ones are kept for a while, then forgotten)"
    declared = interface.exception(e.name) if interface is not None else None
    doc = declared.doc if declared is not None else ""
    return f"{label} threw {e}{': ' + doc if doc else ''}"


def report_remote_error(console: Console, verb: str, label: str, e: RemoteError,
                        interface: Interface | None = None) -> int:
    console.error(verb, describe_remote_error(label, e, interface))
    return exit_code_for(e.name)


def parse_command(parser: argparse.ArgumentParser, argv: Sequence[str], ns: str | None = None,
                  ns_explicit: bool = False, err: TextIO | None = None) -> argparse.Namespace:
    """Parse one command line. ``call`` keeps what argparse does not know (its arguments,
    negative numbers included) in ``args.extra``; other verbs refuse it (SystemExit 2, the
    reason on ``err`` (stderr), as JSON when ``--json`` is on the line). ``args.parser`` is
    ``parser``: the shell reads its own lines with it.

    ``args.ns`` is the ``--ns`` given anywhere on the line, else ``ns`` (the shell's), else
    :func:`~genomz.transport.default_ns`; ``args.ns_explicit`` says whether a namespace was
    chosen: ``--ns`` on the line, ``ns_explicit`` (``genomz shell --ns``), or ``$GENOMZ_NS``."""
    argv = list(argv)
    try:
        args, extra = parser.parse_known_args(argv)
        if extra and not getattr(args, "takes_extra", False):
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
    except _BadCommandLine as e:
        _refuse(e, _verb_of(parser, argv), "--json" in argv, err or sys.stderr)
    given = getattr(args, "ns", None)
    args.ns_explicit = given is not None or ns_explicit or bool(os.environ.get(NS_ENV))
    args.ns = given if given is not None else ns or default_ns()
    args.extra = extra
    args.parser = parser
    return args


def _verb_of(parser: argparse.ArgumentParser, argv: Sequence[str]) -> str:
    """The verb of a command line argparse refused: its first word that is one, else ``genomz``."""
    verbs = next((a.choices for a in parser._actions if isinstance(a, argparse._SubParsersAction)), {})
    return next((word for word in argv if word in verbs), "genomz")


def _refuse(e: _BadCommandLine, verb: str, as_json: bool, err: TextIO) -> None:
    """argparse's refusal: its usage and reason, or one JSON object; exit 2."""
    if as_json:
        print(json.dumps({"verb": verb, "error": str(e)}), file=err, flush=True)
    else:
        e.parser.print_usage(err)
        print(f"{e.parser.prog}: error: {e}", file=err, flush=True)
    raise SystemExit(EXIT_USAGE)


def dispatch(args: argparse.Namespace, console: Console) -> int:
    """Run a parsed command on ``console``; errors become messages and exit codes."""
    args.console = console
    console.json = bool(getattr(args, "json", False))
    try:
        return args.func(args)
    except (UsageError, _BadCommandLine) as e:  # the latter: a verb that called its parser's error()
        console.error(args.verb, str(e))
        return EXIT_USAGE
    except NoAnswer as e:
        console.error(args.verb, str(e))
        return EXIT_NO_ANSWER
    except InterfaceError as e:  # a component answered its interface query with something else
        console.error(args.verb, f"not a genomz interface: {e}")
        return EXIT_THREW
    except RemoteError as e:
        return report_remote_error(console, args.verb, args.verb, e)
    except ModuleNotFoundError as e:  # a library of an extra not installed: say which extra
        needs = missing_extra(e, args.verb)
        if needs is None:
            raise
        console.error(args.verb, needs)
        return EXIT_USAGE
