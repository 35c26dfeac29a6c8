"""Transport overhead: genomz ports and calls against raw zenoh, in one run, two processes.

    .venv/bin/python benchmarks/transport.py [--samples 2000]

The same ~200-byte payload four ways: raw zenoh pub/sub one-way, raw zenoh query round trip,
genomz port one-way (validation, framing, decoding included) and genomz function-call round
trip. Raw zenoh uses the options genomz uses (express: unbatched), so that the ratios measure
genomz's own cost. One-way latency uses CLOCK_MONOTONIC stamps, shared by all processes of a
machine.
Prints one table and, last, one JSON object. Goals: port ratio <= 1.2, call ratio <= 1.3.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import genomz  # noqa: E402
from genomz.runtime.host import ComponentHost  # noqa: E402
from genomz.runtime.loader import load_component  # noqa: E402
from genomz.transport import open_session  # noqa: E402

RAW_SIZE = 200
ONE_WAY_ROUNDS = 4


def raw_payload() -> bytes:
    return time.monotonic_ns().to_bytes(8, "big") + bytes(RAW_SIZE - 8)


def serve(ns: str) -> None:
    """The far process: raw echo and blast on plain zenoh, plus the hosted echo component."""
    session = open_session()
    raw_pub = session.declare_publisher(f"{ns}/raw/data", express=True)  # the options genomz uses

    def on_echo(query):
        query.reply(query.key_expr, query.payload.to_bytes(), express=True)
        query.drop()

    def on_blast(query):
        n = int(query.parameters.get("n"))
        query.reply(query.key_expr, b"ok")
        query.drop()
        threading.Thread(target=blast, args=(n,), daemon=True).start()

    def blast(n: int) -> None:
        next_t = time.monotonic()
        for _ in range(n):
            next_t += 0.001
            while time.monotonic() < next_t:
                time.sleep(0.0002)
            raw_pub.put(raw_payload())

    q1 = session.declare_queryable(f"{ns}/raw/echo", on_echo)
    q2 = session.declare_queryable(f"{ns}/raw/blast", on_blast)
    host = ComponentHost(load_component(str(ROOT / "benchmarks/components/echo.py")), ns=ns,
                         session=session).start()
    try:
        host.wait()
    except KeyboardInterrupt:
        pass
    finally:
        host.shutdown()
        q1.undeclare()
        q2.undeclare()
        raw_pub.undeclare()
        session.close()


def one_way(session, key: str, start, n: int, decode_stamp) -> np.ndarray:
    """Latencies (s) of ``n`` samples on ``key`` after ``start()`` triggers the sender."""
    lat: list[float] = []
    done = threading.Event()

    def on_sample(sample):
        lat.append((time.monotonic_ns() - decode_stamp(sample.payload.to_bytes())) * 1e-9)
        if len(lat) >= n:
            done.set()

    sub = session.declare_subscriber(key, on_sample)
    time.sleep(0.3)
    start()
    done.wait(n * 0.002 + 30)
    sub.undeclare()
    return np.array(lat[:n])


def round_trips(calls: dict, n: int) -> dict[str, np.ndarray]:
    """Round-trip times (s) of each call, alternated so that machine noise hits all alike."""
    for call in calls.values():
        for _ in range(50):
            call()  # warm up
    out = {name: np.empty(n) for name in calls}
    for i in range(n):
        for name, call in calls.items():
            t0 = time.perf_counter()
            call()
            out[name][i] = time.perf_counter() - t0
    return out


def measure(ns: str, n: int) -> dict[str, np.ndarray]:
    with genomz.connect(ns=ns) as g:
        echo = g.component("echo", timeout=15)
        s = g.session
        blob = {"t_ns": 0, "data": [0.123456789] * 20}
        payload = raw_payload()

        def raw_call():
            for r in s.get(f"{ns}/raw/echo", payload=payload, timeout=5, express=True):
                r.ok.payload.to_bytes()

        results = round_trips({"raw query round trip": raw_call,
                               "genomz call round trip": lambda: echo.Echo(blob=blob)}, n)
        raw_lat, port_lat = [], []
        chunk = max(n // ONE_WAY_ROUNDS, 1)
        for _ in range(ONE_WAY_ROUNDS):  # alternate the streams, for the same reason
            raw_lat.append(one_way(s, f"{ns}/raw/data",
                                   lambda: list(s.get(f"{ns}/raw/blast?n={chunk}", timeout=5)), chunk,
                                   lambda b: int.from_bytes(b[:8], "big")))
            port_lat.append(one_way(s, echo.port("Data").key, lambda: echo.Emit(n=chunk, wait=False), chunk,
                                    lambda b: genomz.client._sample(b).value["t_ns"]))
        results["raw pub/sub one-way"] = np.concatenate(raw_lat)
        results["genomz port one-way"] = np.concatenate(port_lat)
        return results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--serve", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve:
        serve(args.serve)
        return 0
    ns = f"bench_transport_{int(time.time())}"
    far = subprocess.Popen([sys.executable, __file__, "--serve", ns], cwd=ROOT)
    try:
        results = measure(ns, args.samples)
    finally:
        with genomz.connect(ns=ns) as g:
            try:
                g.component("echo", timeout=2).kill()
            except genomz.NoAnswer:
                pass
        try:
            far.wait(10)
        except subprocess.TimeoutExpired:
            far.kill()
    med = {k: float(np.median(v)) * 1e6 for k, v in results.items()}
    p99 = {k: float(np.percentile(v, 99)) * 1e6 for k, v in results.items()}
    print(f"{'path':<26}{'samples':>8}{'median µs':>12}{'p99 µs':>10}")
    for k in results:
        print(f"{k:<26}{len(results[k]):>8}{med[k]:>12.1f}{p99[k]:>10.1f}")
    port_ratio = med["genomz port one-way"] / med["raw pub/sub one-way"]
    call_ratio = med["genomz call round trip"] / med["raw query round trip"]
    print(f"port ratio genomz/raw (median) {port_ratio:.2f}  (goal <= 1.2)")
    print(f"call ratio genomz/raw (median) {call_ratio:.2f}  (goal <= 1.3)")
    print(json.dumps({"port_ratio": round(port_ratio, 3), "call_ratio": round(call_ratio, 3),
                      "median_us": {k: round(v, 1) for k, v in med.items()},
                      "p99_us": {k: round(v, 1) for k, v in p99.items()}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
