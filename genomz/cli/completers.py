"""Completion of ``genomz`` command lines in bash and zsh (argcomplete), from the live namespace.

``genomz completion bash`` (or ``zsh``) prints the script that activates it; ``eval "$(genomz
completion bash)"`` in ``~/.bashrc`` (zsh: ``eval "$(genomz completion zsh)"`` after
``compinit``). The shell then runs ``genomz`` with ``_ARGCOMPLETE=1`` at each Tab: :func:`main`
hands the line to argcomplete before anything else (:func:`autocomplete`). Verbs and options
complete from the parser; a verb's ``COMP``, ``COMP/PORT`` and ``COMP.SERVICE`` arguments from
the components alive in the line's namespace (``--ns``, else ``$GENOMZ_NS``), asked with a short
timeout, so that a namespace where nothing runs completes nothing rather than hanging the shell.

argcomplete is imported only while completing: other command lines start without it.
"""

from __future__ import annotations

import argparse
import os
from typing import Any, Callable

from genomz.cli.console import EXIT_OK
from genomz.cli.namespaces import live_namespaces
from genomz.transport import default_ns

__all__ = ["add_verbs", "attach", "autocomplete", "live_names", "LOOKUP_TIMEOUT_S"]

LOOKUP_TIMEOUT_S = 1.0
"""How long completion waits for a first live component, and for each interface."""
SETTLE_S = 0.3
"""How long it collects the other live components after the first."""
SHELLS = ("bash", "zsh")


def add_verbs(sub: argparse._SubParsersAction) -> None:
    """Define completion on the ``genomz`` command's subparsers."""
    p = sub.add_parser("completion", help="print the bash or zsh script that completes genomz command lines",
                       description='Add  eval "$(genomz completion bash)"  to ~/.bashrc (zsh: ~/.zshrc, '
                                   "after compinit).")
    p.add_argument("shell", choices=SHELLS)
    p.add_argument("--json", action="store_true", help='the script as JSON {"shell", "script"}')
    p.set_defaults(func=_completion)


def _completion(args: argparse.Namespace) -> int:
    import argcomplete

    script = argcomplete.shellcode(["genomz"], shell=args.shell)
    if args.json:
        args.console.print_json({"shell": args.shell, "script": script})
    else:
        args.console.out.write(script)
        args.console.out.flush()
    return EXIT_OK


def autocomplete(parser: argparse.ArgumentParser) -> None:
    """When the shell asks for completions (``_ARGCOMPLETE`` set), answer and exit; else nothing."""
    if "_ARGCOMPLETE" in os.environ:
        try:
            import argcomplete
        except ModuleNotFoundError:  # without the 'shell' extra: Tab completes nothing (and runs nothing)
            raise SystemExit(EXIT_OK) from None
        argcomplete.autocomplete(parser)


def live_names(kinds: tuple[str, ...], parsed_args: argparse.Namespace) -> list[str]:
    """The live names of ``kinds`` in the namespace of ``parsed_args``: ``COMP``, ``COMP/PORT``,
    ``COMP.SERVICE``; nothing when nothing answers in :data:`LOOKUP_TIMEOUT_S`."""
    from genomz.client import Client, NoAnswer
    from genomz.interface import InterfaceError

    ns = getattr(parsed_args, "ns", None) or default_ns()
    try:
        client = Client(ns)
    except NoAnswer:
        return []
    try:
        names = live_namespaces(client.session, LOOKUP_TIMEOUT_S, ns, SETTLE_S).get(ns, [])
        found = list(names) if "COMP" in kinds else []
        for comp in names if set(kinds) - {"COMP"} else []:
            try:
                iface = client.interface(comp, timeout=LOOKUP_TIMEOUT_S)
            except (NoAnswer, InterfaceError):
                continue
            if "COMP/PORT" in kinds:
                found += [f"{comp}/{p.name}" for p in iface.ports]
            if "COMP.SERVICE" in kinds:
                found += [f"{comp}.{s.name}" for s in iface.services]
        return found
    finally:
        client.close()


_KIND_OF_METAVAR = {"COMP": ("COMP",), "COMP/PORT": ("COMP/PORT",), "COMP.SERVICE": ("COMP.SERVICE",),
                    "COMP[.SERVICE|/PORT]": ("COMP", "COMP.SERVICE", "COMP/PORT")}
"""The live names a positional argument takes, by its metavar (every verb names them so)."""


def _completer(kinds: tuple[str, ...]) -> Callable[..., list[str]]:
    def complete(prefix: str, parsed_args: argparse.Namespace, **_: Any) -> list[str]:
        return [n for n in live_names(kinds, parsed_args) if n.startswith(prefix)]
    return complete


def attach(parser: argparse.ArgumentParser) -> None:
    """Give every verb's positional ``COMP``, ``COMP/PORT``, ``COMP.SERVICE`` argument its
    live completer (argcomplete reads ``action.completer``)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for verb_parser in action.choices.values():
                for a in verb_parser._actions:
                    kinds = _KIND_OF_METAVAR.get(str(a.metavar))
                    if kinds is not None and not a.option_strings:
                        a.completer = _completer(kinds)  # type: ignore[attr-defined]
