"""Recording and replay: throughput with nothing lost, the recorder's effect on port latency,
replay timing errors. One run, several processes.

    .venv/bin/python benchmarks/record.py [--quick]

1. Throughput: a far process publishes port samples (reliable, like a genomz out port) at a
   target rate; an in-process :class:`~genomz.record.writer.Recorder` records them. Nothing lost means
   every published sample is in the file, with no sequence gap.
2. Latency: the far process publishes at 1 kHz; this process measures one-way latency
   (CLOCK_MONOTONIC stamps, shared by the processes of a machine) with no recorder, then with
   ``genomz record`` running in its own process, alternating, in the same run.
3. Replay: a recording of a 100 Hz (and a 2 kHz) stream, replayed by ``genomz replay`` at rates
   1 and 4; errors of the inter-arrival times seen here against the recorded ones, and the
   replay's own lateness against its schedule.

Prints tables and, last, one JSON object.
"""

from __future__ import annotations

import argparse
import json
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import genomz  # noqa: E402
from genomz.record.writer import Recorder  # noqa: E402
from genomz.record.reader import RecordingReader  # noqa: E402
from genomz.transport import RELIABLE, open_session, pack_sample, unpack_sample  # noqa: E402

KEY = "bench/port/data"
PAYLOAD_FLOATS = 12
DISCOVERY_S = 0.5
THROUGHPUT_RATES_HZ = [1_000, 10_000, 50_000, 100_000, 200_000]
LATENCY_RATE_HZ = 1_000


# -- the far process ---------------------------------------------------------------------------
def publish(ns: str, rate_hz: float, seconds: float) -> None:
    """Publish ``rate_hz`` samples a second for ``seconds`` (absolute schedule), stamped with
    CLOCK_MONOTONIC; print how many, and the rate reached."""
    session = open_session()
    pub = session.declare_publisher(f"{ns}/{KEY}", congestion_control=RELIABLE)
    time.sleep(DISCOVERY_S)
    n = int(rate_hz * seconds)
    value = {"q": [0.1] * PAYLOAD_FLOATS}
    start_s = time.perf_counter()
    for seq in range(1, n + 1):
        ahead_s = start_s + seq / rate_hz - time.perf_counter()
        if ahead_s > 0:
            time.sleep(ahead_s)  # no spinning: this process must not take a CPU from the others
        pub.put(pack_sample(time.perf_counter(), seq, value))
    elapsed_s = time.perf_counter() - start_s
    time.sleep(0.2)
    pub.undeclare()
    session.close()
    print(json.dumps({"sent": n, "rate_hz": n / elapsed_s}), flush=True)


def far(ns: str, rate_hz: float, seconds: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, __file__, "--publish", ns, str(rate_hz), str(seconds)],
                            cwd=ROOT, stdout=subprocess.PIPE, text=True)


def far_result(proc: subprocess.Popen) -> dict:
    out, _ = proc.communicate(timeout=120)
    return json.loads(out.strip().splitlines()[-1])


# -- 1. throughput -------------------------------------------------------------------------------
def throughput(rate_hz: float, seconds: float, tmp: Path) -> dict:
    ns = f"bench_rec_tp_{time.time_ns()}"
    path = tmp / f"tp_{int(rate_hz)}.mcap"
    with Recorder(path, ns=ns) as recorder:
        sent = far_result(far(ns, rate_hz, seconds))
        drained_at_s = time.perf_counter()
    drain_s = time.perf_counter() - drained_at_s
    stats = recorder.stats
    key = f"{ns}/{KEY}"
    in_file = sum(1 for m in RecordingReader(path).messages() if m.topic == key)
    return {"target_hz": rate_hz, "published_hz": sent["rate_hz"], "sent": sent["sent"],
            "recorded": in_file, "lost": sent["sent"] - in_file, "gaps": stats.gaps.get(key, 0),
            "stop_s": drain_s}


# -- 2. latency with and without a recorder ---------------------------------------------------------
def latencies_s(ns: str, seconds: float) -> np.ndarray:
    got: list[float] = []
    lock = threading.Lock()

    def on_sample(sample) -> None:
        arrival_s = time.perf_counter()
        sent_s, _, _ = unpack_sample(sample.payload.to_bytes())
        with lock:
            got.append(arrival_s - sent_s)

    with genomz.connect(ns=ns) as client:
        sub = client.session.declare_subscriber(f"{ns}/{KEY}", on_sample)
        far_result(far(ns, LATENCY_RATE_HZ, seconds))
        sub.undeclare()
    return np.array(got)


def latency(seconds: float, rounds: int, tmp: Path) -> dict[str, np.ndarray]:
    results: dict[str, list[np.ndarray]] = {"no recorder": [], "recorder": []}
    for i in range(rounds):
        ns = f"bench_rec_lat_{time.time_ns()}"
        results["no recorder"].append(latencies_s(ns, seconds))
        recorder = start_recorder(tmp / f"lat_{i}.mcap", ns)
        try:
            results["recorder"].append(latencies_s(ns, seconds))
        finally:
            stop_recorder(recorder)
    return {k: np.concatenate(v) for k, v in results.items()}


def start_recorder(path: Path, ns: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "record", "-o", str(path), "--ns", ns],
                            cwd=ROOT, stderr=subprocess.PIPE, text=True)
    proc.stderr.readline()
    time.sleep(0.3)
    return proc


def stop_recorder(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=30)


# -- 3. replay timing --------------------------------------------------------------------------------
def record_stream(rate_hz: float, seconds: float, tmp: Path) -> Path:
    ns = f"bench_rec_src_{time.time_ns()}"
    path = tmp / f"src_{int(rate_hz)}.mcap"
    with Recorder(path, ns=ns):
        far_result(far(ns, rate_hz, seconds))
    return path


def replay_errors(path: Path, rate: float) -> dict:
    ns = f"bench_rec_replay_{time.time_ns()}"
    arrivals: list[float] = []
    with genomz.connect(ns=ns) as client:
        sub = client.session.declare_subscriber(f"{ns}/**", lambda s: arrivals.append(time.perf_counter()))
        done = subprocess.run([sys.executable, "-m", "genomz.cli", "replay", str(path), "--ns", ns,
                               "--rate", str(rate)], cwd=ROOT, capture_output=True, text=True)
        time.sleep(0.2)
        sub.undeclare()
    recorded_s = np.array([m.message.log_time / 1e9 for m in RecordingReader(path).messages()])
    got = np.array(arrivals)
    n = min(len(got), len(recorded_s))
    errors = np.abs(np.diff(got[:n]) - np.diff(recorded_s[:n]) / rate)
    lateness = re.search(r"lateness p99 ([0-9.]+) ms", done.stderr)
    return {"messages": len(recorded_s), "received": len(got),
            "p50_ms": float(np.median(errors)) * 1e3, "p99_ms": float(np.percentile(errors, 99)) * 1e3,
            "sender_p99_ms": float(lateness.group(1)) if lateness else float("nan"),
            "drift_ms": float((got[n - 1] - got[0]) - (recorded_s[n - 1] - recorded_s[0]) / rate) * 1e3}


# -- main --------------------------------------------------------------------------------------------
def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter streams")
    ap.add_argument("--publish", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.publish:
        publish(args.publish[0], float(args.publish[1]), float(args.publish[2]))
        return 0
    seconds = 1.0 if args.quick else 2.0
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        tp = [throughput(r, seconds, tmp) for r in THROUGHPUT_RATES_HZ]
        lat = latency(seconds, 1 if args.quick else 2, tmp)
        streams = {"100 Hz": record_stream(100, seconds, tmp), "2 kHz": record_stream(2_000, seconds, tmp)}
        rp = {(name, rate): replay_errors(path, rate) for name, path in streams.items() for rate in (1.0, 4.0)}

    print(f"{'target Hz':>10}{'published Hz':>14}{'sent':>8}{'recorded':>10}{'lost':>6}{'gaps':>6}{'stop s':>8}")
    for r in tp:
        print(f"{r['target_hz']:>10}{r['published_hz']:>14.0f}{r['sent']:>8}{r['recorded']:>10}"
              f"{r['lost']:>6}{r['gaps']:>6}{r['stop_s']:>8.2f}")
    lossless = [r["published_hz"] for r in tp if r["lost"] == 0 and r["gaps"] == 0]
    best_hz = max(lossless, default=0.0)
    print(f"recorded with nothing lost: up to {best_hz:.0f} msgs/s (publisher-bound above that)")

    med = {k: float(np.median(v)) * 1e6 for k, v in lat.items()}
    p99 = {k: float(np.percentile(v, 99)) * 1e6 for k, v in lat.items()}
    print(f"\n{'port latency, 1 kHz':<22}{'samples':>8}{'median µs':>12}{'p99 µs':>10}")
    for k in lat:
        print(f"{k:<22}{len(lat[k]):>8}{med[k]:>12.1f}{p99[k]:>10.1f}")
    latency_ratio = med["recorder"] / med["no recorder"]
    print(f"latency ratio with/without recorder (median) {latency_ratio:.2f}")

    print(f"\n{'replay':<10}{'rate':>6}{'msgs':>7}{'recv':>7}{'err p50 ms':>12}{'err p99 ms':>12}"
          f"{'sender p99 ms':>15}{'drift ms':>10}")
    for (name, rate), r in rp.items():
        print(f"{name:<10}{rate:>6g}{r['messages']:>7}{r['received']:>7}{r['p50_ms']:>12.3f}{r['p99_ms']:>12.3f}"
              f"{r['sender_p99_ms']:>15.2f}{r['drift_ms']:>10.2f}")
    print(json.dumps({
        "lossless_msgs_per_s": round(best_hz), "throughput": tp,
        "latency_median_us": {k: round(v, 1) for k, v in med.items()},
        "latency_p99_us": {k: round(v, 1) for k, v in p99.items()},
        "latency_ratio": round(latency_ratio, 3),
        "replay": {f"{name} x{rate:g}": {k: round(v, 3) for k, v in r.items()} for (name, rate), r in rp.items()},
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
