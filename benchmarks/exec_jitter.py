"""Exec-task timing: four hosted components, each with a 5 ms task, on this 2-core machine,
on the normal scheduler and on SCHED_FIFO (``[clock] priority``), one after the other.

    .venv/bin/python benchmarks/exec_jitter.py [--duration 60] [--priority 20]

Each component runs in its own process a light codel every period, for the whole duration;
the start lateness (cycle start minus its absolute deadline) and the overruns come from each
component's genom_state port, which every host publishes. Prints one table (a row per
scheduler, the worst component of four) with the ratio of their p99 lateness, and, last, one
JSON object. Goal: p99 lateness <= 0.5 ms, no overruns.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import genomz  # noqa: E402
from genomz.runtime.process import ComponentPlan, ProcessPlan  # noqa: E402

COMPONENTS = 4
GOAL_P99_S = 0.0005


def start(ns: str, folder: Path, priority: int | None) -> subprocess.Popen:
    plan = ProcessPlan(name=ns, ns=ns, realtime_priority=priority,
                       components=[ComponentPlan(spec=str(ROOT / "benchmarks/components/ticker.py"))])
    path = folder / f"{ns}.json"
    path.write_text(plan.to_json())
    return subprocess.Popen([sys.executable, "-m", "genomz.runtime.process", str(path)], cwd=ROOT,
                            stderr=subprocess.DEVNULL)


def measure(duration_s: float, priority: int | None) -> list[dict]:
    """The tick task's state of each of the components after ``duration_s`` of spinning."""
    stamp = int(time.time() * 1000) % 10**8
    namespaces = [f"bench_jitter_{stamp}_{k}" for k in range(COMPONENTS)]
    with tempfile.TemporaryDirectory() as tmp:
        procs = [start(ns, Path(tmp), priority) for ns in namespaces]
        clients = [genomz.connect(ns=ns) for ns in namespaces]
        try:
            tickers = [c.component("ticker", timeout=30) for c in clients]
            requests = [t.Spin(wait=False) for t in tickers]
            time.sleep(duration_s)
            time.sleep(0.6)  # one more state-port period
            tasks = [t.port("genom_state").read().value["tasks"][0] for t in tickers]
            for rq in requests:
                rq.abort()
            for t in tickers:
                t.kill()
        finally:
            for c in clients:
                c.close()
            for p in procs:
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
    return tasks


def summary(tasks: list[dict]) -> dict:
    return {"scheduling": sorted({t["scheduling"] for t in tasks}), "cycles": sum(t["cycles"] for t in tasks),
            "median_p50_ms": round(sorted(t["lateness_p50_s"] for t in tasks)[len(tasks) // 2] * 1e3, 3),
            "worst_p99_ms": round(max(t["lateness_p99_s"] for t in tasks) * 1e3, 3),
            "max_ms": round(max(t["lateness_max_s"] for t in tasks) * 1e3, 3),
            "overruns": sum(t["overruns"] for t in tasks),
            "mean_codel_us": round(sum(t["mean_s"] for t in tasks) / len(tasks) * 1e6, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of measurement per scheduler")
    ap.add_argument("--priority", type=int, default=20, help="the SCHED_FIFO priority of the second row")
    args = ap.parse_args()
    rows = {"normal": summary(measure(args.duration, None)),
            f"SCHED_FIFO {args.priority}": summary(measure(args.duration, args.priority))}
    print(f"{'scheduler':<16}{'runs on':<24}{'cycles':>8}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'overruns':>10}")
    for label, r in rows.items():
        print(f"{label:<16}{', '.join(r['scheduling'])[:23]:<24}{r['cycles']:>8}{r['median_p50_ms']:>9.3f}"
              f"{r['worst_p99_ms']:>9.3f}{r['max_ms']:>9.3f}{r['overruns']:>10}")
    normal, fifo = rows.values()
    ratio = fifo["worst_p99_ms"] / normal["worst_p99_ms"] if normal["worst_p99_ms"] else float("nan")
    print(f"p99 lateness SCHED_FIFO / normal: {ratio:.2f}; goal p99 <= {GOAL_P99_S * 1e3:.1f} ms and no overrun: "
          + ", ".join(f"{label} {'met' if r['worst_p99_ms'] <= GOAL_P99_S * 1e3 and not r['overruns'] else 'not met'}"
                      for label, r in rows.items()))
    print(json.dumps({"duration_s": args.duration, "rows": rows, "p99_ratio_fifo_over_normal": round(ratio, 3)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
