"""Start-up time of ``genomz run components/demo.py``: from launch to its liveliness token.

    .venv/bin/python benchmarks/startup.py [--runs 10] [--ref DIR]

Each run launches the component in a fresh interpreter (this one's executable, the checkout on
its ``PYTHONPATH``, a namespace of its own) while a client of this process already listens for
the component's liveliness token; the time is from just before the launch to the token's
arrival. ``--ref DIR`` measures another checkout of genomz in the same run, the two interleaved
run by run so that the machine's load weighs on both alike.
Prints one table and, last, one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import zenoh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from genomz.transport import alive_key, open_session  # noqa: E402

SPEC = "components/demo.py"
ALIVE_TIMEOUT_S = 60.0
EXIT_TIMEOUT_S = 10.0


def launch(checkout: Path, ns: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(checkout))
    return subprocess.Popen([sys.executable, "-m", "genomz.cli", "run", SPEC, "--ns", ns], cwd=checkout,
                            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def stop(proc: subprocess.Popen) -> None:
    """SIGINT (the component's clean exit), SIGKILL if it lingers; then reap it."""
    for sig in (signal.SIGINT, signal.SIGKILL):
        if proc.poll() is None:
            proc.send_signal(sig)
            try:
                proc.wait(EXIT_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                pass
    if proc.stderr:
        proc.stderr.close()


def startup_s(session: zenoh.Session, checkout: Path) -> float:
    """One launch of the demo from ``checkout``: seconds until its liveliness token is seen."""
    ns = f"startup_{os.getpid()}_{uuid.uuid4().hex[:6]}"
    alive = threading.Event()
    seen_s: list[float] = []

    def on_token(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT and not alive.is_set():
            seen_s.append(time.monotonic())
            alive.set()

    sub = session.liveliness().declare_subscriber(alive_key(ns, "demo"), on_token)
    try:
        launched_s = time.monotonic()
        proc = launch(checkout, ns)
        try:
            if not alive.wait(ALIVE_TIMEOUT_S):
                proc.kill()
                why = proc.stderr.read().decode(errors="replace")[-500:] if proc.stderr else ""
                raise SystemExit(f"{checkout}: the demo was not alive within {ALIVE_TIMEOUT_S:g} s: {why}")
            return seen_s[0] - launched_s
        finally:
            stop(proc)
    finally:
        sub.undeclare()


def commit_of(checkout: Path) -> str:
    done = subprocess.run(["git", "-C", str(checkout), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return done.stdout.strip() or "?"


def summary(times_s: list[float]) -> dict[str, float]:
    return {"median_s": round(statistics.median(times_s), 4), "min_s": round(min(times_s), 4),
            "max_s": round(max(times_s), 4), "runs": len(times_s)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--ref", type=Path, help="another checkout of genomz, measured side by side")
    args = parser.parse_args()
    checkouts = {"this": ROOT} | ({"ref": args.ref.resolve()} if args.ref else {})
    times: dict[str, list[float]] = {label: [] for label in checkouts}
    session = open_session()
    try:
        for _ in range(args.runs):
            for label, checkout in checkouts.items():
                times[label].append(startup_s(session, checkout))
    finally:
        session.close()
    results = {label: {"checkout": str(checkouts[label]), "commit": commit_of(checkouts[label]),
                       **summary(t)} for label, t in times.items()}
    print(f"{'checkout':<40}{'commit':>9}{'runs':>6}{'median s':>10}{'min s':>8}{'max s':>8}")
    for r in results.values():
        print(f"{r['checkout']:<40}{r['commit']:>9}{r['runs']:>6}{r['median_s']:>10.3f}{r['min_s']:>8.3f}{r['max_s']:>8.3f}")
    print(json.dumps({"spec": SPEC, **results}))


if __name__ == "__main__":
    main()
