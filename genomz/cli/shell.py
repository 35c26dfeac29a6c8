"""``genomz shell``: an interactive prompt over the live components.

The verbs of the command line (``list``, ``doc``, ``call``, ``abort``, ``echo``, ``hz``, ...),
without the ``genomz``, plus a short form for calls: ``demo.SetSpeed speed=0.5``. A trailing
``&`` sends a call without waiting. Tab completes verbs, components, services, ports, argument
names and activity ids from the live interfaces. History persists in ``$GENOMZ_HISTORY``, else
``~/.genomz_history``. Ctrl-C stops waiting (the activity keeps running, and the shell says how
to abort it); Ctrl-D leaves.

prompt_toolkit is loaded when the prompt opens, not with this module: the other verbs start
without it.
"""

from __future__ import annotations

import argparse
import os
import shlex
from pathlib import Path
from typing import Iterable

from genomz.cli.console import EXIT_USAGE, Console, UsageError, dispatch, parse_command
from genomz.transport import default_ns

__all__ = ["add_verbs", "run_shell", "Shell", "history_path", "to_argv", "verb_options"]

LEAVE = frozenset({"exit", "quit"})
HELP = """\
verbs: {verbs}
  demo.SetSpeed speed=0.5     short for: call demo.SetSpeed speed=0.5
  demo.GotoPosition 2 &       send without waiting (prints the activity id)
  VERB -h                     a verb's options
Tab completes; Ctrl-C stops waiting (the activity keeps running); Ctrl-D or exit leaves."""


def add_verbs(sub: argparse._SubParsersAction) -> None:
    """Define shell on the ``genomz`` command's subparsers."""
    shell = sub.add_parser("shell", help="interactive prompt: the same verbs, completion, history")
    shell.set_defaults(func=_shell)


def _shell(args: argparse.Namespace) -> int:
    if args.console.in_shell:
        args.console.error("shell", "already in the shell")
        return EXIT_USAGE
    return run_shell(args.parser, args.ns)


def history_path() -> Path:
    """``$GENOMZ_HISTORY``, else ``~/.genomz_history``."""
    return Path(os.environ.get("GENOMZ_HISTORY") or Path.home() / ".genomz_history")


def to_argv(line: str, verbs: Iterable[str]) -> list[str]:
    """A shell line as a command line: ``demo.X a=1`` becomes ``call demo.X a=1``, and a
    trailing ``&`` becomes ``--no-wait``. Raises :class:`UsageError` on bad quoting."""
    try:
        words = shlex.split(line)
    except ValueError as e:
        raise UsageError(f"cannot split the line: {e}") from None
    background = bool(words) and words[-1].endswith("&")
    if background:
        words[-1] = words[-1][:-1]
        words = [w for w in words if w]
    if words and words[0] not in verbs and "." in words[0]:
        words.insert(0, "call")
    if background:
        if not words or words[0] != "call":
            raise UsageError("'&' sends a call without waiting: COMP.SERVICE [ARGS] &")
        words.append("--no-wait")
    return words


def verb_options(parser: argparse.ArgumentParser) -> dict[str, list[str]]:
    """Each verb's option strings (``--json``, ...), for completion."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {verb: sorted(o for a in p._actions for o in a.option_strings if o.startswith("--"))
            for verb, p in sub.choices.items()}


class Shell:
    """Reads lines, runs them as commands on one console, until Ctrl-D or ``exit``.

    ``parser`` is the ``genomz`` command's (:func:`genomz.cli.build_parser`): each line is one
    of its command lines, in namespace ``ns`` unless it says ``--ns``."""

    def __init__(self, parser: argparse.ArgumentParser, ns: str | None = None):
        self.ns = ns or default_ns()
        self.parser = parser
        self.parser.set_defaults(ns=self.ns)  # a line without --ns works in the shell's namespace
        self.console = Console(in_shell=True)
        self._verbs = set(verb_options(self.parser))

    def run_line(self, line: str) -> int:
        """Run one line; its exit code (as on the command line)."""
        if line.strip() in ("help", "?"):
            self.console.print(HELP.format(verbs=", ".join(sorted(self._verbs))))
            return 0
        try:
            argv = to_argv(line, self._verbs)
        except UsageError as e:
            self.console.error("shell", str(e))
            return EXIT_USAGE
        if not argv:
            return 0
        try:
            args = parse_command(self.parser, argv)
        except SystemExit as e:  # argparse said why (or printed -h)
            return e.code if isinstance(e.code, int) else 2
        return dispatch(args, self.console)

    def loop(self) -> int:
        from prompt_toolkit import PromptSession
        from prompt_toolkit.completion import ThreadedCompleter
        from prompt_toolkit.history import FileHistory

        from genomz.cli.completion import InterfaceCache, LiveCompleter

        cache = InterfaceCache(self.console.client(self.ns))
        session: PromptSession[str] = PromptSession(
            history=FileHistory(str(history_path())), complete_while_typing=False,
            completer=ThreadedCompleter(LiveCompleter(cache, verb_options(self.parser))))
        self.console.print(f"genomz shell on namespace {self.ns!r}: help, Tab, Ctrl-D to leave")
        while True:
            try:
                line = session.prompt(f"{self.ns}> ")
            except KeyboardInterrupt:
                continue
            except EOFError:
                return 0
            if line.strip() in LEAVE:
                return 0
            try:
                self.run_line(line)
            except KeyboardInterrupt:
                self.console.print("interrupted")

    def close(self) -> None:
        self.console.close()


def run_shell(parser: argparse.ArgumentParser, ns: str | None = None) -> int:
    """``genomz shell``: the prompt until Ctrl-D; 0."""
    shell = Shell(parser, ns)
    try:
        return shell.loop()
    finally:
        shell.close()
