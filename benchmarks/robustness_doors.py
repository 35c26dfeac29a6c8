"""Robustness of the doors beside the wire: Foxglove, replay, lockstep, recordings, ``genomz gen``
and the smaller ones, each family's hostile cases counted the way ``robustness.py`` counts the
wire's.

    .venv/bin/python benchmarks/robustness_doors.py [--quick] [--family NAME ...]

Each family is a module ``benchmarks/doors/<family>.py`` with ``FAMILY`` and ``run(quick)``,
which runs its cases against the real parts (servers, processes, files) and returns one row a
case: how many attempts were *held* (refused or handled as designed), *breached* (the attack got
through: a service ran, the clock wedged, messages were lost in silence, a limit did not hold)
and *crashed* (a traceback, a dead or hung process). Prints one table, a row a case and a total a
family, then one JSON object. Goal: 0 breached and 0 crashed in every family.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
import traceback
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from genomz.table import table  # noqa: E402

DOORS = Path(__file__).resolve().parent / "doors"
COUNTS = ("attempts", "held", "breached", "crashed")


def load_families(only: list[str]) -> list[ModuleType]:
    """Every ``doors/*.py`` (or those named), loaded by path: the folder is no package."""
    modules = []
    for path in sorted(DOORS.glob("*.py")):
        if only and path.stem not in only:
            continue
        spec = importlib.util.spec_from_file_location(f"doors_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # a dataclass of the module looks its module up there
        spec.loader.exec_module(module)
        modules.append(module)
    missing = set(only) - {m.__name__.removeprefix("doors_") for m in modules}
    if missing:
        raise SystemExit(f"no such family: {', '.join(sorted(missing))} "
                         f"(have: {', '.join(p.stem for p in sorted(DOORS.glob('*.py')))})")
    return modules


def run_family(module: ModuleType, quick: bool) -> tuple[list[dict], float]:
    """Its rows and the seconds it took; a family whose run raises is one crashed row."""
    start = time.monotonic()
    try:
        rows = module.run(quick=quick)
    except Exception as e:  # a benchmark that breaks is a result to show, not a reason to stop
        traceback.print_exc()
        rows = [{"family": module.FAMILY, "case": "the family's run", "attempts": 1, "held": 0,
                 "breached": 0, "crashed": 1, "detail": f"raised {type(e).__name__}: {e}"}]
    return rows, time.monotonic() - start


def check_row(row: dict) -> None:
    if row["attempts"] != row["held"] + row["breached"] + row["crashed"]:
        raise ValueError(f"{row['family']}/{row['case']}: attempts {row['attempts']} != held + breached + crashed")


def family_total(family: str, rows: list[dict]) -> dict:
    return {"family": family, "case": "all", **{k: sum(r[k] for r in rows) for k in COUNTS}}


def table_rows(rows: list[dict], totals: list[dict]) -> list[list[str]]:
    out = []
    for total in totals:
        for r in (r for r in rows if r["family"] == total["family"]):
            out.append([r["family"], r["case"], *(str(r[k]) for k in COUNTS), r.get("detail", "")[:70]])
        out.append([total["family"], "ALL", *(str(total[k]) for k in COUNTS), ""])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer attempts a case (each family in about a minute)")
    parser.add_argument("--family", action="append", default=[], help="run only this family (repeatable)")
    args = parser.parse_args(argv)
    rows, totals, seconds = [], [], {}
    for module in load_families(args.family):
        family_rows, seconds[module.FAMILY] = run_family(module, args.quick)
        for row in family_rows:
            check_row(row)
        rows += family_rows
        totals.append(family_total(module.FAMILY, family_rows))
        print(f"{module.FAMILY}: {len(family_rows)} cases in {seconds[module.FAMILY]:.0f} s", file=sys.stderr)
    header = [["family", "case", *COUNTS, "what was seen"]]
    print("\n".join(table(header + table_rows(rows, totals), indent="", right=(2, 3, 4, 5))))
    goal_met = all(t["breached"] == 0 and t["crashed"] == 0 for t in totals)
    print(json.dumps({"families": {t["family"]: {k: t[k] for k in COUNTS} for t in totals},
                      "cases": rows, "seconds": {k: round(v, 1) for k, v in seconds.items()},
                      "goal_met": goal_met}))
    return 0 if goal_met else 1


if __name__ == "__main__":
    sys.exit(main())
