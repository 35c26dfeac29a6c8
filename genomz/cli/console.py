"""One command on a console: where verbs write, how a command line is parsed and run, and how
errors become one line and an exit code.

Exit codes: 0 done; 1 the service threw (``run``: a component of that name is already alive in
the namespace); 2 usage or input error; 3 nothing answered (the component is not running, or
access is denied); 130 the user stopped waiting (Ctrl-C).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from typing import Sequence, TextIO

from genomz.client import Client, NoAnswer, RemoteError, connect

__all__ = [
    "Console", "UsageError", "parse_command", "dispatch", "exit_code_for", "describe_remote_error",
    "report_remote_error", "NS_HELP", "EXIT_OK", "EXIT_THREW", "EXIT_USAGE", "EXIT_NO_ANSWER", "EXIT_STOPPED",
]

EXIT_OK, EXIT_THREW, EXIT_USAGE, EXIT_NO_ANSWER = 0, 1, 2, 3
EXIT_STOPPED = 130
NS_HELP = "namespace (default $GENOMZ_NS or h2bis)"
"""The help of ``--ns``, before the verb and after it; after it, it overrides the one before (or
its default), so a verb's ``--ns`` leaves the value alone unless given."""
INPUT_ERRORS = frozenset({"genomz::bad_input", "genomz::unknown_service", "genomz::unknown_activity"})
"""Remote exceptions that mean the request itself was wrong: exit 2, not 1."""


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


def parse_command(parser: argparse.ArgumentParser, argv: Sequence[str]) -> argparse.Namespace:
    """Parse one command line. ``call`` keeps what argparse does not know (its arguments,
    negative numbers included) in ``args.extra``; other verbs refuse it (SystemExit 2).
    ``args.parser`` is ``parser``: the shell reads its own lines with it."""
    args, extra = parser.parse_known_args(list(argv))
    if extra and not getattr(args, "takes_extra", False):
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    args.extra = extra
    args.parser = parser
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
