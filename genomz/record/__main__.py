"""``python -m genomz.record VERB ...``: the recording verbs without the ``genomz`` command."""

import argparse
import sys

from genomz.record.verbs import add_verbs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m genomz.record")
    add_verbs(parser.add_subparsers(dest="verb", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
