"""Robustness: a fixed mix of hostile requests against a live demo component (its own process,
``genomz run components/demo.py``) whose 10 ms motion task runs an activity the whole time.

    .venv/bin/python benchmarks/robustness.py [--flood-s 10] [--flooders 4]

First one attack at a time — malformed requests, oversized ones (2 MB, 50 MB), wildcard queries,
result ids out of range — each measured alone: its replies (a valid reply, a typed error,
silence, ``genomz::internal``), the motion task's periods skipped meanwhile (genom_state), and
afterwards whether the component still answers (a crash otherwise: it is then restarted) and,
for a wildcard, whether a service ran (the speed changed, the running activity ended, or the
component stopped). Then ``--flooders`` processes send the same kinds of requests in a loop for
``--flood-s`` seconds; the same flood then hits a bare zenoh queryable (no runtime), whose RSS
growth is what zenoh itself keeps per peer. Prints one table (a row per kind of attack, and the flood) and, last,
one JSON object. Goals: 0 crashes, 0 services run by a wildcard, at most 5 skipped periods for
any single request, RSS growth of the component under 50 MB.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import msgpack

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import genomz  # noqa: E402
from genomz.transport import open_session  # noqa: E402

SPEED = 0.1
"""The speed the component keeps while attacked (m/s); a wildcard SetSpeed would change it."""
LONG_DISTANCE = 9.0
"""The activity that keeps the motion task busy: 90 s at SPEED, longer than the benchmark."""
REPLY_TIMEOUT_S = 30.0
GOAL_SKIPPED_PER_REQUEST = 5
GOAL_RSS_GROWTH_MB = 50.0
MB = 1 << 20


@dataclass(frozen=True)
class Attack:
    kind: str
    """malformed | oversized | wildcard | result id"""
    name: str
    key: str
    """The key expression after ``<ns>/`` (a selector: parameters after ``?``)."""
    payload: bytes | None


def request(inputs: object) -> bytes:
    return msgpack.packb({"input": inputs})


def attacks(huge: bool = True) -> list[Attack]:
    """The fixed mix; ``huge`` adds the 50 MB request (the flooders leave it out)."""
    fixed = [
        Attack("malformed", "not MessagePack", "demo/rq/SetSpeed", b"\xc1\xc1\xc1"),
        Attack("malformed", "an array", "demo/rq/SetSpeed", msgpack.packb([1, 2])),
        Attack("malformed", "input not a map", "demo/rq/SetSpeed", msgpack.packb({"input": 3})),
        Attack("malformed", "empty payload to kill", "demo/rq/kill", None),
        Attack("malformed", "{} to kill", "demo/rq/kill", msgpack.packb({})),
        Attack("malformed", "truncated", "demo/rq/SetSpeed", request({"speed": 0.5})[:-3]),
        Attack("malformed", "nested 3000 deep", "demo/rq/SetSpeed",
               msgpack.packb({"input": {"speed": None}})[:-1] + b"\x91" * 3000 + b"\xc0"),
        Attack("malformed", "NaN speed", "demo/rq/SetSpeed", request({"speed": float("nan")})),
        Attack("malformed", "2^64-1 speed", "demo/rq/SetSpeed", request({"speed": 2**64 - 1})),
        Attack("malformed", "500 kB string", "demo/rq/SetSpeed", request({"speed": "x" * 500_000})),
        Attack("malformed", "300 kB unknown key", "demo/rq/SetSpeed", request({"k" * 300_000: 1.0})),
        Attack("oversized", "2 MB", "demo/rq/SetSpeed", request({"speed": "x" * 2 * MB})),
        Attack("wildcard", "<ns>/** (no payload)", "**", None),
        Attack("wildcard", "demo/rq/* {input: {}}", "demo/rq/*", request({})),
        Attack("wildcard", "*/rq/kill {input: {}}", "*/rq/kill", request({})),
        Attack("wildcard", "demo/rq/** speed 0.9", "demo/rq/**", request({"speed": 0.9})),
        Attack("wildcard", "demo/rq/@result/*", "demo/rq/@result/*", None),
        Attack("result id", "30 digits", "demo/rq/@result/" + "9" * 30, None),
        Attack("result id", "negative", "demo/rq/@result/-1", None),
        Attack("result id", "not a number", "demo/rq/@result/abc", None),
        Attack("result id", "wait=inf", "demo/rq/@result/1?wait=inf", None),
    ]
    if huge:
        fixed.insert(12, Attack("oversized", "50 MB", "demo/rq/SetSpeed", request({"speed": "x" * 50 * MB})))
    return fixed


def send(session, ns: str, attack: Attack) -> tuple[str, int]:
    """The outcome of one attack — valid, typed, internal or silence — and its replies' bytes.
    Only replies from requests' and results' keys count: a wildcard also gets the ports' last
    values and the interfaces, which is discovery, not a service."""
    outcomes, size_bytes = [], 0
    for r in session.get(f"{ns}/{attack.key}", payload=attack.payload, timeout=REPLY_TIMEOUT_S):
        ok = r.ok
        if ok is None or "/rq/" not in str(ok.key_expr):
            continue
        data = ok.payload.to_bytes()
        size_bytes += len(data)
        outcomes.append(_outcome(data))
    if not outcomes:
        return "silence", 0
    return ("internal" if "internal" in outcomes else outcomes[0]), size_bytes


def _outcome(data: bytes) -> str:
    try:
        reply = msgpack.unpackb(data, strict_map_key=False)
    except ValueError:
        return "internal"
    if reply.get("status") != "error":
        return "valid"
    return "internal" if reply["exception"]["name"] == "genomz::internal" else "typed"


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for process {pid}")


class Target:
    """The demo in its own process, moving, and a client of it; restarted after a crash."""

    def __init__(self, ns: str):
        self.ns = ns
        self.client = genomz.connect(ns=ns)
        self.restarts = 0
        self._start()

    def _start(self) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "run", "components/demo.py", "--ns", self.ns],
                                     cwd=ROOT, stderr=subprocess.DEVNULL)
        self.demo = self.client.component("demo", timeout=30)
        self.demo.SetSpeed(speed=SPEED)
        self.motion = self.demo.MoveDistance(distance=LONG_DISTANCE, wait=False)
        self._last_state_seq = 0

    def answers(self) -> bool:
        try:
            return self.proc.poll() is None and self.demo.GetSpeed() is not None
        except (genomz.NoAnswer, genomz.RemoteError):
            return False

    def intact(self) -> bool:
        """The speed it was given and its long activity still running."""
        try:
            return self.demo.GetSpeed() == {"speed": SPEED} and self.motion.poll()["status"] == "running"
        except (genomz.NoAnswer, genomz.RemoteError):
            return False

    def restart(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self.restarts += 1
        time.sleep(1.0)  # its liveliness token leaves the network
        self._start()

    def restore(self) -> None:
        """Give back the speed and the long activity (after a wildcard ran a service)."""
        self.demo.SetSpeed(speed=SPEED)
        self.motion.abort()
        self.motion = self.demo.MoveDistance(distance=LONG_DISTANCE, wait=False)

    def motion_task(self) -> dict:
        """The motion task's state from a genom_state sample newer than the last one read."""
        reader = self.demo.port("genom_state")
        end = time.monotonic() + 10
        while time.monotonic() < end:
            sample = reader.read()
            if sample is not None and sample.seq > self._last_state_seq:
                self._last_state_seq = sample.seq
                return next(t for t in sample.value["tasks"] if t["name"] == "motion")
            time.sleep(0.05)
        raise RuntimeError("genom_state did not advance in 10 s")

    def close(self) -> None:
        try:
            self.motion.abort()
            self.demo.kill()
            self.proc.wait(10)
        except (genomz.NoAnswer, genomz.RemoteError, subprocess.TimeoutExpired):
            self.proc.kill()
        self.client.close()


def single_attacks(target: Target, session) -> tuple[dict[str, Counter], list[dict]]:
    rows: dict[str, Counter] = {}
    details = []
    for attack in attacks():
        before = target.motion_task()["skipped"]
        outcome, size_bytes = send(session, target.ns, attack)
        after = target.motion_task()["skipped"]
        row = rows.setdefault(attack.kind, Counter())
        row["attacks"] += 1
        row[outcome] += 1
        row["skipped"] += after - before
        row["worst_skipped"] = max(row["worst_skipped"], after - before)
        row["worst_reply_bytes"] = max(row["worst_reply_bytes"], size_bytes)
        crashed = not target.answers()
        ran = attack.kind == "wildcard" and (crashed or not target.intact())
        row["crashes"] += crashed
        row["services_run"] += ran
        details.append({"kind": attack.kind, "attack": attack.name, "outcome": outcome, "reply_bytes": size_bytes,
                        "skipped": after - before, "crashed": crashed, "service_run": ran,
                        "rss_mb": round(rss_mb(target.proc.pid), 1)})
        if crashed:
            target.restart()
        elif ran:
            target.restore()
    return rows, details


def flood_from(ns: str, flooders: int, duration_s: float) -> Counter:
    """``flooders`` processes flooding namespace ``ns`` for ``duration_s``: their counts."""
    procs = [subprocess.Popen([sys.executable, __file__, "--flood-ns", ns, "--flood-s", str(duration_s)],
                              cwd=ROOT, stdout=subprocess.PIPE, text=True) for _ in range(flooders)]
    row: Counter = Counter()
    for p in procs:
        out, _ = p.communicate(timeout=duration_s + 120)
        row.update(json.loads(out.strip().splitlines()[-1]))
    return row


def flood(target: Target, flooders: int, duration_s: float) -> Counter:
    before = target.motion_task()["skipped"]
    row = flood_from(target.ns, flooders, duration_s)
    row["skipped"] = target.motion_task()["skipped"] - before
    row["crashes"] = 0 if target.answers() else 1
    row["services_run"] = 0 if target.intact() else 1
    return row


def flood_loop(ns: str, duration_s: float) -> None:
    """One flooder: the mix without the 50 MB request, again and again; prints its counts."""
    mix = attacks(huge=False) + [Attack("valid", "GetSpeed", "demo/rq/GetSpeed", request({}))]
    counts: Counter = Counter()
    session = open_session()
    try:
        ready_by = time.monotonic() + 30
        while send(session, ns, mix[-1])[0] == "silence" and time.monotonic() < ready_by:
            time.sleep(0.1)  # a fresh session finds its peers first
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            for attack in mix:
                outcome, _ = send(session, ns, attack)
                counts["attacks"] += 1
                counts[outcome] += 1
                if outcome == "silence":
                    counts["wildcard_silences" if attack.kind == "wildcard" else f"silence: {attack.name}"] += 1
    finally:
        session.close()
    print(json.dumps(counts))


def bare_queryable(ns: str) -> None:
    """The baseline: one zenoh queryable on the demo's request keys that answers every query
    with the same small error, no runtime at all; it runs until stdin closes."""
    reply = msgpack.packb({"status": "error", "exception": {"name": "genomz::bad_input", "detail": {}}})

    def answer(query) -> None:
        try:
            query.reply(query.key_expr, reply)
        except Exception:  # a reply on a wildcard key is refused: the baseline only needs the load
            pass
        query.drop()

    session = open_session()
    try:
        queryables = [session.declare_queryable(f"{ns}/demo/rq/{k}", answer) for k in ("*", "@result/*")]
        sys.stdin.read()
        for q in queryables:
            q.undeclare()
    finally:
        session.close()


def bare_rss_growth_mb(flooders: int, duration_s: float) -> tuple[float, float]:
    """RSS of the baseline process before and after the same flood (what zenoh itself keeps)."""
    ns = f"bench_robust_bare_{int(time.time() * 1000) % 10**8}"
    proc = subprocess.Popen([sys.executable, __file__, "--bare-ns", ns], cwd=ROOT, stdin=subprocess.PIPE)
    try:
        time.sleep(2.0)
        before = rss_mb(proc.pid)
        flood_from(ns, flooders, duration_s)
        time.sleep(1.0)
        return before, rss_mb(proc.pid)
    finally:
        proc.stdin.close()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def table(rows: dict[str, Counter]) -> list[str]:
    head = ["attack", "attacks", "valid", "typed", "silence", "internal", "crashes", "wildcard ran",
            "skipped", "worst skipped", "worst reply"]
    lines = [head]
    for kind, r in rows.items():
        lines.append([kind, r["attacks"], r["valid"], r["typed"], r["silence"], r["internal"], r["crashes"],
                      r["services_run"], r["skipped"], r.get("worst_skipped", "-"),
                      f"{r['worst_reply_bytes']} B" if "worst_reply_bytes" in r else "-"])
    widths = [max(len(str(line[i])) for line in lines) for i in range(len(head))]
    return ["  ".join(str(c).rjust(w) if i else str(c).ljust(w) for i, (c, w) in enumerate(zip(line, widths)))
            for line in lines]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--flood-s", type=float, default=10.0)
    p.add_argument("--flooders", type=int, default=4)
    p.add_argument("--flood-ns", help=argparse.SUPPRESS)
    p.add_argument("--bare-ns", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.flood_ns:
        flood_loop(args.flood_ns, args.flood_s)
        return 0
    if args.bare_ns:
        bare_queryable(args.bare_ns)
        return 0
    ns = f"bench_robust_{int(time.time() * 1000) % 10**8}"
    target = Target(ns)
    session = open_session()
    try:
        started = target.motion_task()
        rss_before = rss_mb(target.proc.pid)
        rows, details = single_attacks(target, session)
        flooded = rows[f"flood x{args.flooders} {args.flood_s:g} s"] = flood(target, args.flooders, args.flood_s)
        final = target.motion_task()
        rss_after = rss_mb(target.proc.pid)
    finally:
        session.close()
        target.close()
    bare_before, bare_after = bare_rss_growth_mb(args.flooders, args.flood_s)
    total = Counter()
    for r in rows.values():
        total.update({k: v for k, v in r.items() if not k.startswith("worst")})
    wildcard_silences = rows["wildcard"]["silence"] + flooded["wildcard_silences"]
    result = {
        "attacks": total["attacks"], "valid": total["valid"], "typed_errors": total["typed"],
        "silences": total["silence"] - wildcard_silences, "wildcard_silences": wildcard_silences,
        "internal_errors": total["internal"], "crashes": total["crashes"],
        "services_run_by_a_wildcard": total["services_run"],
        "worst_skipped_single_request": max(d["skipped"] for d in details),
        "skipped_total": final["skipped"], "skipped_during_attacks": total["skipped"],
        "worst_start_lateness_ms": round(final["lateness_max_s"] * 1e3, 2),
        "worst_start_lateness_before_attacks_ms": round(started["lateness_max_s"] * 1e3, 2),
        "p99_start_lateness_ms": round(final["lateness_p99_s"] * 1e3, 3),
        "rss_before_mb": round(rss_before, 1), "rss_after_mb": round(rss_after, 1),
        "rss_growth_mb": round(rss_after - rss_before, 1),
        "bare_zenoh_rss_growth_mb": round(bare_after - bare_before, 1),
        "worst_reply_bytes": max(d["reply_bytes"] for d in details),
        "per_request": details,
    }
    print("\n".join(table(rows)))
    print(f"\nsilences outside wildcards: {result['silences']}; wildcard queries answered by silence: "
          f"{wildcard_silences}; crashes: {result['crashes']}; services run by a wildcard: "
          f"{result['services_run_by_a_wildcard']}")
    print(f"skipped periods: worst single request {result['worst_skipped_single_request']} "
          f"(goal <= {GOAL_SKIPPED_PER_REQUEST}), total {result['skipped_total']}; worst start lateness "
          f"{result['worst_start_lateness_ms']} ms; RSS {result['rss_before_mb']} -> {result['rss_after_mb']} MB "
          f"(growth {result['rss_growth_mb']} MB, goal < {GOAL_RSS_GROWTH_MB:g}); a bare zenoh queryable under the "
          f"same flood: {bare_before:.1f} -> {bare_after:.1f} MB")
    print(json.dumps(result))
    met = (result["crashes"] == 0 and result["services_run_by_a_wildcard"] == 0
           and result["worst_skipped_single_request"] <= GOAL_SKIPPED_PER_REQUEST
           and result["rss_growth_mb"] < GOAL_RSS_GROWTH_MB)
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
