"""Exec-task timing: four hosted components, each with a 5 ms task, on this 2-core machine,
on the normal scheduler and on SCHED_FIFO (``[clock] priority``), beside a baseline of four bare
loops (the same realtime clock, deadlines and lateness histogram, no runtime, no Zenoh) on each
scheduler: what the machine itself does to a 5 ms loop.

    .venv/bin/python benchmarks/exec_jitter.py [--duration 60] [--priority 20]

Each component runs in its own process a light codel every period, for the whole duration;
the start lateness (cycle start minus its absolute deadline) and the overruns come from each
component's genom_state port, which every host publishes. The four rows run one after the
other. Prints one table (a row per case, the worst of four processes) with the ratios of the
p99 lateness — genomz over the bare loop on the same scheduler, SCHED_FIFO over normal — and,
last, one JSON object. Goal: p99 lateness <= 0.5 ms, no overruns.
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
from genomz.process import ComponentPlan, ProcessPlan  # noqa: E402

COMPONENTS = 4
PERIOD_S = 0.005
"""The period of the ticker component's task (benchmarks/components/ticker.py) and of the bare loops."""
GOAL_P99_S = 0.0005


def start(ns: str, folder: Path, priority: int | None) -> subprocess.Popen:
    plan = ProcessPlan(name=ns, ns=ns, realtime_priority=priority,
                       components=[ComponentPlan(spec=str(ROOT / "benchmarks/components/ticker.py"))])
    path = folder / f"{ns}.json"
    path.write_text(plan.to_json())
    return subprocess.Popen([sys.executable, "-m", "genomz.process", str(path)], cwd=ROOT,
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


def bare_loop(duration_s: float, priority: int | None) -> dict:
    """A 5 ms loop on the runtime's realtime clock, measured like an exec task (its stats())."""
    from genomz.runtime.clock import RealtimeClock
    from genomz.runtime.scheduling import use_fifo
    from genomz.runtime.task import LatenessHistogram, first_deadline, missed_periods

    scheduling = use_fifo(priority)
    clock, lateness, overruns, cycles = RealtimeClock(), LatenessHistogram(), 0, 0
    deadline = first_deadline(clock.now_s(), PERIOD_S, 0.0)
    end = clock.now_s() + duration_s
    while clock.now_s() < end:
        clock.wait_until("tick", deadline)
        lateness.add(clock.now_s() - deadline)
        cycles += 1
        deadline += PERIOD_S
        missed = missed_periods(deadline, PERIOD_S, clock.now_s())
        if missed:
            overruns += 1
            deadline += missed * PERIOD_S
    return {"scheduling": scheduling, "cycles": cycles, "lateness_p50_s": lateness.quantile(0.5),
            "lateness_p99_s": lateness.quantile(0.99), "lateness_max_s": lateness.max_s,
            "overruns": overruns, "mean_s": 0.0}


def measure_bare(duration_s: float, priority: int | None) -> list[dict]:
    """Four bare loops, each in its own process, at once."""
    command = [sys.executable, __file__, "--duration", str(duration_s), "--bare-worker", str(priority or "none")]
    procs = [subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, text=True) for _ in range(COMPONENTS)]
    return [json.loads(p.communicate(timeout=duration_s + 60)[0]) for p in procs]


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
    ap.add_argument("--priority", type=int, default=20, help="the SCHED_FIFO priority of the SCHED_FIFO rows")
    ap.add_argument("--bare-worker", metavar="PRIORITY", help=argparse.SUPPRESS)  # N or none
    args = ap.parse_args()
    if args.bare_worker:  # one bare loop, its stats on stdout (see measure_bare)
        print(json.dumps(bare_loop(args.duration, None if args.bare_worker == "none" else int(args.bare_worker))))
        return 0
    fifo = f"SCHED_FIFO {args.priority}"
    rows = {("bare loop", "normal"): summary(measure_bare(args.duration, None)),
            ("bare loop", fifo): summary(measure_bare(args.duration, args.priority)),
            ("genomz", "normal"): summary(measure(args.duration, None)),
            ("genomz", fifo): summary(measure(args.duration, args.priority))}
    print(f"{'loop':<10}{'scheduler':<15}{'cycles':>8}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'overruns':>10}")
    for (loop, scheduler), r in rows.items():
        print(f"{loop:<10}{scheduler + ('' if r['scheduling'] != ['other'] or scheduler == 'normal' else ' (refused)'):<15}"
              f"{r['cycles']:>8}{r['median_p50_ms']:>9.3f}{r['worst_p99_ms']:>9.3f}{r['max_ms']:>9.3f}{r['overruns']:>10}")

    def p99_ratio(a: tuple[str, str], b: tuple[str, str]) -> float:
        return rows[a]["worst_p99_ms"] / rows[b]["worst_p99_ms"] if rows[b]["worst_p99_ms"] else float("nan")
    ratios = {"genomz/bare, normal": p99_ratio(("genomz", "normal"), ("bare loop", "normal")),
              f"genomz/bare, {fifo}": p99_ratio(("genomz", fifo), ("bare loop", fifo)),
              "genomz fifo/normal": p99_ratio(("genomz", fifo), ("genomz", "normal"))}
    print("p99 lateness ratios: " + ", ".join(f"{k} {v:.2f}" for k, v in ratios.items()))
    print(f"goal p99 <= {GOAL_P99_S * 1e3:.1f} ms and no overrun: "
          + ", ".join(f"genomz {scheduler} {'met' if r['worst_p99_ms'] <= GOAL_P99_S * 1e3 and not r['overruns'] else 'not met'}"
                      for (loop, scheduler), r in rows.items() if loop == "genomz"))
    print(json.dumps({"duration_s": args.duration, "rows": {" / ".join(k): r for k, r in rows.items()},
                      "p99_ratios": {k: round(v, 3) for k, v in ratios.items()}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
