"""The ``genomz`` command line (docs/deployment.md for ``check`` and ``launch``).

Every verb is declared the same way: each module of :data:`VERB_MODULES` (one family of verbs)
has ``add_verbs(subparsers)``, which adds one subparser per verb whose ``func`` default is the verb's
body: it takes the parsed arguments (``args.console`` is where it writes) and returns the exit
code (:mod:`genomz.cli.console`). Every verb takes ``--json`` (added to a verb that does not
declare it: its errors are then one JSON object on stderr) and ``--ns`` after the verb;
``args.ns_explicit`` says whether a namespace was chosen (:func:`parse_command`). ``--version``
prints the package's; bash/zsh completion: :mod:`genomz.cli.completers`.

The pieces the shell and other programs reuse: :func:`parse_command` and :func:`dispatch` run
one command line; :func:`inputs_from_args` turns call arguments into inputs;
:func:`format_value` prints values; :class:`RateMeter` measures a port's rate.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

import genomz
from genomz.cli import bandwidth, completers, components, deploy, foxglove, gen, new, plot, pub, record, shell
from genomz.cli.console import (
    EXIT_NO_ANSWER, EXIT_OK, EXIT_STOPPED, EXIT_THREW, EXIT_USAGE, NS_HELP, CommandParser, Console,
    UsageError, describe_remote_error, dispatch, exit_code_for, parse_command,
)
from genomz.cli.rates import Rate, RateMeter, format_rate
from genomz.cli.render import describe_schema, format_value, service_doc, service_usage
from genomz.cli.values import extract_field, inputs_from_args, parse_value

__all__ = [
    "main", "build_parser", "parse_command", "dispatch", "Console", "UsageError", "VERB_MODULES",
    "EXIT_OK", "EXIT_THREW", "EXIT_USAGE", "EXIT_NO_ANSWER", "EXIT_STOPPED",
    "inputs_from_args", "parse_value", "format_value", "describe_schema", "describe_remote_error",
    "service_usage", "service_doc", "extract_field", "exit_code_for", "RateMeter", "Rate", "format_rate",
]

VERB_MODULES = [components, pub, bandwidth, shell, completers, deploy, record, plot, foxglove, gen, new]
"""The modules whose ``add_verbs(subparsers)`` define the verbs, in the order ``--help`` lists them."""


JSON_ERRORS_HELP = "errors as one JSON object on stderr"


def _add_everywhere(sub: Any) -> None:
    """``--ns`` after the verb too, where it overrides the one before the verb (or its default),
    and ``--json`` on every verb (a verb without a JSON result of its own still reports its
    errors as JSON); a verb module's own ``--ns`` or ``--json`` is left as it is."""
    for verb_parser in sub.choices.values():
        for option, kwargs in (("--ns", {"default": argparse.SUPPRESS, "help": NS_HELP}),
                               ("--json", {"action": "store_true", "help": JSON_ERRORS_HELP})):
            try:
                verb_parser.add_argument(option, **kwargs)
            except argparse.ArgumentError:
                pass


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="genomz", description="GenoM-style components over Zenoh.")
    p.add_argument("--ns", default=argparse.SUPPRESS, help=NS_HELP)
    p.add_argument("--version", action="version", version=f"genomz {genomz.__version__}")
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB")
    for module in VERB_MODULES:
        module.add_verbs(sub)
    _add_everywhere(sub)
    completers.attach(p)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    completers.autocomplete(parser)
    args = parse_command(parser, sys.argv[1:] if argv is None else argv)
    console = Console()
    try:
        return dispatch(args, console)
    except BrokenPipeError:  # `genomz list | head`: the reader left, which is not an error
        sys.stdout = open(os.devnull, "w")
        return EXIT_OK
    except KeyboardInterrupt:  # Ctrl-C before a verb took it in hand: no traceback
        return EXIT_STOPPED
    finally:
        console.close()
