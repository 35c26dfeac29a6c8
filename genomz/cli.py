"""The ``genomz`` command line (DESIGN §7)."""

from __future__ import annotations

import argparse
import signal
import sys

from genomz.transport import default_ns

__all__ = ["main"]


def _run(args: argparse.Namespace) -> int:
    from genomz.model import DeclarationError
    from genomz.runtime.host import ComponentHost
    from genomz.runtime.loader import load_component

    try:
        comp = load_component(args.spec)
    except DeclarationError as e:
        print(f"genomz run: {e}", file=sys.stderr)
        return 2
    host = ComponentHost(comp, ns=args.ns).start()
    signal.signal(signal.SIGTERM, lambda *_: host.shutdown())
    print(f"{comp.name} running in namespace {host.ns}", file=sys.stderr, flush=True)
    try:
        host.wait()
    except KeyboardInterrupt:
        pass
    finally:
        host.shutdown()
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="genomz", description="GenoM-style components over Zenoh.")
    sub = p.add_subparsers(dest="verb", required=True)
    run = sub.add_parser("run", help="host one component in this process")
    run.add_argument("spec", help="components/demo.py, or a module name such as components.demo")
    run.add_argument("--ns", default=default_ns(), help="namespace (default $GENOMZ_NS or h2bis)")
    run.set_defaults(func=_run)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
