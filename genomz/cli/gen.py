"""``genomz gen``: read a GenoM3 specification as genom3 does (exit 0 accepted, 1 semantic
error, 2 syntax or input error), print it as JSON or write it as a genomz declaration with
codel stubs; and ``genomz run FILE.gen [--codels PACKAGE]`` (docs/genom3.md)."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from genomz.cli.console import EXIT_OK

if TYPE_CHECKING:
    from genomz.model import Component

__all__ = ["add_verbs", "gen_component"]


def add_verbs(sub: argparse._SubParsersAction) -> None:
    gen = sub.add_parser("gen", help="read a GenoM3 .gen specification (checks it as genom3 does)")
    gen.add_argument("file", metavar="FILE.gen")
    add_spec_options(gen)
    out = gen.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="the component's interface as one JSON object")
    out.add_argument("--python", metavar="OUT_DIR",
                     help="write OUT_DIR/components/<name>.py and OUT_DIR/codels/<name>/ (codel stubs)")
    gen.add_argument("--force", action="store_true", help="with --python, overwrite files already there")
    gen.set_defaults(func=_gen)
    run = sub.choices.get("run")
    if run is not None:
        run.add_argument("--codels", metavar="PACKAGE",
                         help="for a .gen spec: the Python package holding its codels, by name "
                              "(default: codels/<name>/codels.py in the project folder, beside the spec's folder)")
        add_spec_options(run)


def add_spec_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("-I", dest="include", action="append", default=[], metavar="DIR",
                   help="search #include files in DIR too (after the file's own folder)")
    p.add_argument("-D", dest="define", action="append", default=[], metavar="NAME[=VALUE]",
                   help="define a preprocessor macro")
    p.add_argument("--opaque-missing", action="store_true",
                   help="a missing include is no error: the types it would declare become opaque")


def _gen(args: argparse.Namespace) -> int:
    from genomz.gen import GenError, load

    console = args.console
    try:
        loaded = load(args.file, args.include, args.define, args.opaque_missing)
    except GenError as e:
        console.error("gen", str(e))
        return e.status
    if args.json:
        from genomz.gen.emit import to_json
        console.print(json.dumps(to_json(loaded)))
        return EXIT_OK
    if args.python:
        from genomz.gen.python import write_python
        try:
            written = write_python(loaded, args.python, force=args.force)
        except (GenError, OSError) as e:
            console.error("gen", str(e))
            return 2
        for path in written:
            console.print(f"wrote {path}")
        return EXIT_OK
    for c in loaded.components:
        own = [s for s in c.services if s.origin != "genom"]
        console.print(f"{c.kind} {c.name}: {len(own)} services, {len(c.ports)} ports, {len(c.tasks)} tasks")
    for p in loaded.pragmas:
        console.print(f"{p.file}:{p.line}: #pragma {p.text}")
    for m in loaded.missing:
        console.print(f"{m.file}:{m.line}: #include \"{m.name}\" not found: what it declares is opaque")
    if loaded.unresolved:
        console.print(f"opaque (declaration not found): {', '.join(loaded.unresolved)}")
    return EXIT_OK


def gen_component(args: argparse.Namespace) -> Component:
    """``genomz run FILE.gen [--codels PACKAGE]``: the declaration to host (DeclarationError
    when it cannot be)."""
    from genomz.gen.mapping import component_from_gen
    return component_from_gen(args.spec, args.codels, args.include, args.define, args.opaque_missing)
