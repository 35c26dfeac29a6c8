"""``genomz shell``: an interactive prompt over the live components (DESIGN §7).

The verbs of the command line (``list``, ``doc``, ``call``, ``abort``, ``echo``, ``hz``, ...),
without the ``genomz``, plus a short form for calls: ``demo.SetSpeed speed=0.5``. A trailing
``&`` sends a call without waiting. Tab completes verbs, components, services, ports, argument
names and activity ids from the live interfaces. History persists in ``$GENOMZ_HISTORY``, else
``~/.genomz_history``. Ctrl-C stops waiting (the activity keeps running, and the shell says how
to abort it); Ctrl-D leaves.
"""

from __future__ import annotations

import argparse
import os
import shlex
import threading
import time
from pathlib import Path
from typing import Iterable, Iterator

from prompt_toolkit import PromptSession
from prompt_toolkit.completion import CompleteEvent, Completer, Completion, ThreadedCompleter
from prompt_toolkit.document import Document
from prompt_toolkit.history import FileHistory

from genomz.cli import Console, UsageError, build_parser, dispatch, parse_command
from genomz.client import Client, NoAnswer, PortReader
from genomz.model import STATE_PORT
from genomz.transport import default_ns

__all__ = ["run_shell", "Shell", "history_path", "to_argv", "LiveCompleter", "InterfaceCache"]

LEAVE = frozenset({"exit", "quit"})
HELP = """\
verbs: {verbs}
  demo.SetSpeed speed=0.5     short for: call demo.SetSpeed speed=0.5
  demo.GotoPosition 2 &       send without waiting (prints the activity id)
  VERB -h                     a verb's options
Tab completes; Ctrl-C stops waiting (the activity keeps running); Ctrl-D or exit leaves."""
CACHE_TTL_S = 3.0
"""How long the completer trusts what it learnt of the live components."""
LOOKUP_TIMEOUT_S = 0.5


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


class InterfaceCache:
    """What completion knows of the live components, refreshed after :data:`CACHE_TTL_S`."""

    def __init__(self, client: Client):
        self._client = client
        self._lock = threading.Lock()
        self._names: tuple[float, list[str]] = (0.0, [])
        self._interfaces: dict[str, tuple[float, dict]] = {}

    def components(self) -> list[str]:
        with self._lock:
            t, names = self._names
        if time.monotonic() - t > CACHE_TTL_S:
            names = self._client.components(timeout_s=LOOKUP_TIMEOUT_S)
            with self._lock:
                self._names = (time.monotonic(), names)
        return names

    def interface(self, name: str) -> dict | None:
        with self._lock:
            t, iface = self._interfaces.get(name, (0.0, None))
        if iface is None or time.monotonic() - t > CACHE_TTL_S:
            try:
                iface = self._client.interface(name, timeout=LOOKUP_TIMEOUT_S)
            except NoAnswer:
                return None
            with self._lock:
                self._interfaces[name] = (time.monotonic(), iface)
        return iface

    def running(self, name: str) -> list[dict]:
        """The activities ``name`` runs now (from its state port)."""
        sample = PortReader(self._client, name, STATE_PORT.name).read(timeout=LOOKUP_TIMEOUT_S)
        return list(sample.value.get("activities", [])) if sample is not None else []


def verb_options(parser: argparse.ArgumentParser) -> dict[str, list[str]]:
    """Each verb's option strings (``--json``, ...), for completion."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {verb: sorted(o for a in p._actions for o in a.option_strings if o.startswith("--"))
            for verb, p in sub.choices.items()}


class LiveCompleter(Completer):
    """Completes from the live interfaces: the verb (or ``COMP.SERVICE``), then what the verb
    takes: ``COMP.SERVICE`` and input names for ``call``, ``COMP/PORT`` for ``echo``/``hz``,
    ``COMP ID`` for ``abort``; options after ``-``."""

    def __init__(self, cache: InterfaceCache, options: dict[str, list[str]]):
        self._cache = cache
        self._options = options

    def get_completions(self, document: Document, complete_event: CompleteEvent) -> Iterator[Completion]:
        text = document.text_before_cursor
        words = text.split()
        word = "" if not words or text[-1].isspace() else words[-1]
        before = words[:-1] if word else words
        for candidate in self._candidates(before, word):
            if candidate.startswith(word):
                yield Completion(candidate, start_position=-len(word))

    def _candidates(self, before: list[str], word: str) -> list[str]:
        if not before:
            return sorted(self._options) + self._services()
        verb = before[0] if before[0] in self._options else "call"
        rest = before[1:] if before[0] in self._options else before
        if word.startswith("-"):
            return self._options.get(verb, [])
        if verb in ("call", "doc") and not rest:
            return self._services() + (self._cache.components() if verb == "doc" else [])
        if verb in ("echo", "hz") and not rest:
            return self._ports()
        if verb == "abort":
            return self._cache.components() if not rest else self._activity_ids(rest[0])
        if verb == "call" and rest:
            return self._input_names(rest[0], rest[1:])
        return []

    def _services(self) -> list[str]:
        return [f"{c}.{s['name']}" for c, iface in self._interfaces() for s in iface["services"]]

    def _ports(self) -> list[str]:
        return [f"{c}/{p['name']}" for c, iface in self._interfaces() for p in iface["ports"]]

    def _interfaces(self) -> list[tuple[str, dict]]:
        found = ((c, self._cache.interface(c)) for c in self._cache.components())
        return [(c, iface) for c, iface in found if iface is not None]

    def _input_names(self, target: str, given: list[str]) -> list[str]:
        comp, _, service = target.partition(".")
        iface = self._cache.interface(comp) if service else None
        decl = next((s for s in (iface or {}).get("services", []) if s["name"] == service), None)
        if decl is None:
            return []
        used = {g.split("=", 1)[0] for g in given}
        return [f"{n}=" for n in decl["inputs"].get("properties", {}) if n not in used]

    def _activity_ids(self, comp: str) -> list[str]:
        return [str(a["id"]) for a in self._cache.running(comp)]


class Shell:
    """Reads lines, runs them as commands on one console, until Ctrl-D or ``exit``."""

    def __init__(self, ns: str | None = None):
        self.ns = ns or default_ns()
        self.parser = build_parser()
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
            return 2
        if not argv:
            return 0
        try:
            args = parse_command(self.parser, argv)
        except SystemExit as e:  # argparse said why (or printed -h)
            return e.code if isinstance(e.code, int) else 2
        return dispatch(args, self.console)

    def loop(self) -> int:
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


def run_shell(ns: str | None = None) -> int:
    """``genomz shell``: the prompt until Ctrl-D; 0."""
    shell = Shell(ns)
    try:
        return shell.loop()
    finally:
        shell.close()
