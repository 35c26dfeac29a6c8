"""Exec-task timing: four hosted components, each with a 5 ms task, on this 2-core machine.

    .venv/bin/python benchmarks/exec_jitter.py [--duration 60]

Each component runs in its own process a light codel every period, for the whole duration;
the start lateness (cycle start minus its absolute deadline) and the overruns come from each
component's genom_state port, which every host publishes. Prints one table and, last, one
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


def start(ns: str, folder: Path) -> subprocess.Popen:
    plan = ProcessPlan(name=ns, ns=ns, components=[ComponentPlan(spec=str(ROOT / "benchmarks/components/ticker.py"))])
    path = folder / f"{ns}.json"
    path.write_text(plan.to_json())
    return subprocess.Popen([sys.executable, "-m", "genomz.runtime.process", str(path)], cwd=ROOT,
                            stderr=subprocess.DEVNULL)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of measurement")
    args = ap.parse_args()
    stamp = int(time.time())
    namespaces = [f"bench_jitter_{stamp}_{k}" for k in range(COMPONENTS)]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        procs = [start(ns, Path(tmp)) for ns in namespaces]
        clients = [genomz.connect(ns=ns) for ns in namespaces]
        try:
            tickers = [c.component("ticker", timeout=30) for c in clients]
            requests = [t.Spin(wait=False) for t in tickers]
            time.sleep(args.duration)
            time.sleep(0.6)  # one more state-port period
            for ns, t in zip(namespaces, tickers):
                task = t.port("genom_state").read().value["tasks"][0]
                rows.append((ns.rsplit("_", 1)[1], task))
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
    print(f"{'component':<10}{'cycles':>8}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'overruns':>10}{'mean codel µs':>15}")
    for k, t in rows:
        print(f"ticker {k:<3}{t['cycles']:>8}{t['lateness_p50_s'] * 1e3:>9.3f}{t['lateness_p99_s'] * 1e3:>9.3f}"
              f"{t['lateness_max_s'] * 1e3:>9.3f}{t['overruns']:>10}{t['mean_s'] * 1e6:>15.1f}")
    worst_p99 = max(t["lateness_p99_s"] for _, t in rows)
    overruns = sum(t["overruns"] for _, t in rows)
    print(f"worst p99 lateness {worst_p99 * 1e3:.3f} ms (goal <= 0.5 ms): ratio to goal {worst_p99 / 0.0005:.2f}; "
          f"overruns {overruns} (goal 0)")
    print(json.dumps({"duration_s": args.duration, "worst_p99_lateness_ms": round(worst_p99 * 1e3, 3),
                      "median_p50_lateness_ms": round(sorted(t["lateness_p50_s"] for _, t in rows)[len(rows) // 2] * 1e3, 3),
                      "max_lateness_ms": round(max(t["lateness_max_s"] for _, t in rows) * 1e3, 3),
                      "overruns": overruns}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
