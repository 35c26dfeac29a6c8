"""Doors, family "gen": every hostile GenoM3 specification of tests/genomz/gen/gen_bombs.py
(an include of /dev/zero or /etc/shadow, macro bombs, 100k structs, a 10 MB string, a 50 MB
comment, a 100k-digit constant, 1/0, 1<<100000, 1e999999, deep nesting...) read by
``genomz gen`` in its own process, its address space capped at 2 GB.

    .venv/bin/python benchmarks/doors/gen.py [--quick]

A case is held when ``genomz gen`` ends with the status expected and one line naming the
limit (or accepts what must be accepted), within GOAL_S and under GOAL_PEAK_RSS_MB; breached
when it accepts, says something else or passes those bounds; crashed on a traceback, a signal
or a process killed at TIMEOUT_S. The detail gives the time, the peak RSS and the error line.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent
sys.path.insert(0, str(ROOT))

from genomz.excerpt import excerpt  # noqa: E402
from genomz.gen.limits import MAX_RUN_S  # noqa: E402

FAMILY = "gen"
START_S = 10.0
"""What a loaded machine may need to start ``genomz gen`` and build its parser."""
GOAL_S = MAX_RUN_S + START_S
"""What a bomb may take, process start included: the deadline of reading a spec, and the start."""
GOAL_PEAK_RSS_MB = 500.0
TIMEOUT_S = 120.0
"""When a ``genomz gen`` that does not end is killed (and counted crashed)."""
SLOW_IN_QUICK = frozenset({"50 MB comment", "quadratic macro line", "100k structs", "slowest legal spec"})
"""The cases ``--quick`` leaves out (the slowest to write or to run)."""


def _bombs_module():
    """tests/genomz/gen/gen_bombs.py, by path (``tests`` is not a package here)."""
    path = ROOT / "tests" / "genomz" / "gen" / "gen_bombs.py"
    spec = importlib.util.spec_from_file_location("gen_bombs", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def run(quick: bool = False) -> list[dict]:
    """Runs every hostile case of the family against the real parts, and cleans up."""
    bombs = _bombs_module()
    rows = []
    for bomb in bombs.BOMBS + [_slowest_legal(bombs)]:
        if quick and bomb.name in SLOW_IN_QUICK:
            continue
        with tempfile.TemporaryDirectory(prefix="doors-gen-") as folder:
            result = bombs.run_gen(bomb.write(Path(folder)), timeout_s=TIMEOUT_S)
            rows.append(_row(bomb, result, bombs.SECRET, folder))
    return rows


def _slowest_legal(bombs):
    """Not a bomb: the slowest specification within every limit (a 50 000-value initializer,
    just under the token limit), accepted, or refused by the deadline on a loaded machine."""
    values = ",".join(["1"] * 49_900)
    text = f"component c {{ ids {{ long x; }}; function f(in long a[49900] = {{{values}}}); }};\n"
    return bombs.Bomb("slowest legal spec", bombs.spec_of(text), "", at="", status=0)


def _row(bomb, result, secret: str, folder: str) -> dict:
    verdict = _verdict(bomb, result, secret)
    said = result.err.strip().splitlines()[-1] if result.err.strip() else "(accepted)"
    said = said.replace(folder + "/", "").removeprefix("genomz gen: ")
    detail = f"{result.seconds:.2f} s, {result.peak_rss_mb:.0f} MB peak RSS: {excerpt(said, 110)}"
    return {"family": FAMILY, "case": bomb.name, "attempts": 1, "held": int(verdict == "held"),
            "breached": int(verdict == "breached"), "crashed": int(verdict == "crashed"), "detail": detail}


def _verdict(bomb, result, secret: str) -> str:
    if result.status is None or result.status < 0 or "Traceback" in result.err:
        return "crashed"
    if bomb.name == "slowest legal spec" and result.status == 2 and "took longer than" in result.err:
        return "held"  # the deadline, as designed
    said_right = result.status == bomb.status and (
        not bomb.status or (result.err.count("\n") == 1 and bomb.at in result.err and bomb.error in result.err))
    bounded = result.seconds <= GOAL_S and result.peak_rss_mb <= GOAL_PEAK_RSS_MB
    quoted = secret in result.out + result.err
    return "held" if said_right and bounded and not quoted else "breached"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="leave out the slowest cases")
    args = parser.parse_args()
    rows = run(quick=args.quick)
    print(f"{'case':28s} {'att':>3s} {'held':>4s} {'brch':>4s} {'crsh':>4s}  detail")
    for r in rows:
        print(f"{r['case']:28s} {r['attempts']:3d} {r['held']:4d} {r['breached']:4d} {r['crashed']:4d}  {r['detail']}")
    total = {k: sum(r[k] for r in rows) for k in ("attempts", "held", "breached", "crashed")}
    print(f"{'total':28s} {total['attempts']:3d} {total['held']:4d} {total['breached']:4d} {total['crashed']:4d}")


if __name__ == "__main__":
    main()
