"""The small doors: hostile cases of the smaller holes, against the real parts.

    .venv/bin/python benchmarks/doors/small.py [--quick]

- a ``genomz pub`` SIGKILLed while it feeds an in port: the port must follow its source again;
- request keys that name no service (unknown, wrong case, a chunk more, ``@result`` without an
  id): each must get one typed error and run nothing; wildcard queries must get silence and run
  nothing (the hosted demo keeps its speed and its activity);
- component and port names with wildcards on the verbs: refused as usage errors (exit 2);
- ``genomz check`` of a spec that sleeps at import outside the probe: it must end, exit 2;
- deployment files that must be refused by ``check`` (a tiny rate, a record topic ``a//b``, a
  process hosting nothing): exit 2, one located line.

Each case counts its attempts as held (refused or handled as designed), breached (it got
through) or crashed (a traceback, a hang, a dead process). Prints one line per case.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Callable, Iterator

import msgpack

ROOT = Path(__file__).resolve().parent.parent.parent
sys.path.insert(0, str(ROOT))

import genomz  # noqa: E402
from genomz.procs import stop_processes  # noqa: E402

FAMILY = "small"
PROBE = "tests/fixtures/components/probe.py"
FIXTURES = ROOT / "tests" / "fixtures" / "deploy"
VERB_TIMEOUT_S = 60.0
"""A verb that takes longer than this hung (a crash)."""
GIVE_BACK_S = 15.0
"""How long the port has to follow its source again once pub is killed."""
SPEED = 0.1
MISADDRESSED = ["NoSuch", "setspeed", "SetSpeed/extra", "@result", "@result/1/extra", "kill/now"]
WILDCARDS = ["**", "demo/**", "demo/rq/*", "demo/rq/**", "*/rq/kill", "demo/rq/Set$*", "demo/rq/@result/*",
             "demo/rq/@result/**"]
WILDCARD_NAMES = [["pub", "*/In", "1"], ["echo", "**/Mobile", "--once"], ["hz", "$*/Mobile"],
                  ["call", "de?mo.GetSpeed"], ["call", "*.kill"], ["doc", "demo.Set*"], ["abort", "**", "1"],
                  ["bw", "demo//Mobile"], ["pub", "demo/*", "1"]]
BAD_FILES = ["rate_tiny.toml", "record_topic_empty_chunk.toml", "process_hosts_nothing.toml"]


def row(case: str, attempts: int, held: int, breached: int, crashed: int, detail: str) -> dict:
    assert attempts == held + breached + crashed
    return {"family": FAMILY, "case": case, "attempts": attempts, "held": held, "breached": breached,
            "crashed": crashed, "detail": detail}


def genomz_cmd(*args: str, timeout_s: float = VERB_TIMEOUT_S) -> subprocess.CompletedProcess | None:
    """``genomz ARGS`` in a subprocess; None when it did not end within ``timeout_s`` (killed)."""
    try:
        return subprocess.run([sys.executable, "-m", "genomz.cli", *args], cwd=ROOT, capture_output=True,
                              text=True, timeout=timeout_s, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return None


class Hosted:
    """A component hosted by ``genomz run`` in its own process, and a client of it."""

    def __init__(self, spec: str, name: str, ns: str):
        self.ns = ns
        self.proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "run", spec, "--ns", ns], cwd=ROOT,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
        self.client = genomz.connect(ns=ns)
        try:
            self.proxy = self.client.component(name, timeout=60)
        except BaseException:
            self.close()
            raise

    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self) -> None:
        try:
            if self.alive():
                self.proxy.kill()
        except Exception:  # gone already: the signals below make sure
            pass
        stop_processes([self.proc], [(None, 5.0), (signal.SIGINT, 5.0), (signal.SIGKILL, 5.0)])
        self.client.close()


def unique_ns(prefix: str) -> str:
    return f"doors_small_{prefix}_{os.getpid()}_{uuid.uuid4().hex[:6]}"


def wait_for(predicate: Callable[[], bool], timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


# -- pub killed ---------------------------------------------------------------------------------
def pub_killed(attempts: int) -> dict:
    held = breached = crashed = 0
    notes: list[str] = []
    probe = Hosted(PROBE, "probe", unique_ns("pub"))
    try:
        p = probe.proxy
        p.connect_port(local="In", remote="probe/Out")
        for i in range(attempts):
            outcome = _kill_a_pub(probe, 10.0 + i)
            held += outcome == "held"
            breached += outcome == "breached"
            crashed += outcome == "crashed"
            if outcome != "held":
                notes.append(outcome)
    finally:
        probe.close()
    return row("pub SIGKILLed: in port follows its source again", attempts, held, breached, crashed,
               f"source followed again within {GIVE_BACK_S:g} s in {held} of {attempts}" +
               (f" ({', '.join(notes)})" if notes else ""))


def _kill_a_pub(probe: Hosted, value: float) -> str:
    p = probe.proxy
    pub = subprocess.Popen([sys.executable, "-m", "genomz.cli", "pub", "probe/In", str(value), "--rate", "20",
                            "--ns", probe.ns], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           stdin=subprocess.DEVNULL)
    try:
        if not wait_for(lambda: p.Read()["x"] == value, 30):
            return "crashed"  # pub never fed the port
    finally:
        stop_processes([pub], [(signal.SIGKILL, 5.0)])
    back = value + 0.5
    p.Write(x=back)
    if not probe.alive():
        return "crashed"
    return "held" if wait_for(lambda: p.Read()["x"] == back, GIVE_BACK_S) else "breached"


# -- request keys ---------------------------------------------------------------------------------
def request_keys(quick: bool) -> list[dict]:
    demo = Hosted("components/demo.py", "demo", unique_ns("keys"))
    try:
        d = demo.proxy
        d.SetSpeed(speed=SPEED)
        motion = d.MoveDistance(distance=9.0, wait=False)
        if not wait_for(lambda: motion.poll()["status"] == "running", 30):  # a loaded machine starts it late
            raise RuntimeError("the demo's MoveDistance did not start running within 30 s")
        session = demo.client.session

        def intact() -> bool:
            return demo.alive() and d.GetSpeed() == {"speed": SPEED} and motion.poll()["status"] == "running"

        payload = msgpack.packb({"input": {"speed": 0.9}})
        typed = _count(MISADDRESSED, lambda key: _typed_reply(session, f"{demo.ns}/demo/rq/{key}", payload, intact))
        silent = _count(WILDCARDS[:4] if quick else WILDCARDS,
                        lambda key: _silence(session, f"{demo.ns}/{key}", payload, intact))
        try:
            motion.abort()
        except genomz.RemoteError:
            pass
    finally:
        demo.close()
    return [row("misaddressed request key: one typed error, nothing run", *typed),
            row("wildcard request key: silence, nothing run", *silent)]


def _count(cases: list, attempt: Callable[[object], tuple[str, str]]) -> tuple[int, int, int, int, str]:
    """``attempt`` on each case: attempts, held, breached, crashed and what was seen."""
    counts = {"held": 0, "breached": 0, "crashed": 0}
    seen = []
    for case in cases:
        outcome, what = attempt(case)
        counts[outcome] += 1
        seen.append(f"{_label(case)}: {what}")
    return len(cases), counts["held"], counts["breached"], counts["crashed"], "; ".join(seen)


def _label(case: object) -> str:
    """A case as the table shows it: a command line, a fixture's file name, a key."""
    if isinstance(case, list):
        return " ".join(case)
    return Path(str(case)).name if str(case).startswith(str(ROOT)) else str(case)


def _rq_replies(session, selector: str, payload: bytes) -> list[dict]:
    replies = []
    for r in session.get(selector, payload=payload, timeout=10.0):
        ok = r.ok
        if ok is not None and "/rq/" in str(ok.key_expr):
            replies.append(msgpack.unpackb(ok.payload.to_bytes(), strict_map_key=False))
    return replies


def _typed_reply(session, key: str, payload: bytes, intact: Callable[[], bool]) -> tuple[str, str]:
    replies = _rq_replies(session, key, payload)
    if not intact():
        return "crashed" if not replies else "breached", "a service ran or the component died"
    names = [r.get("exception", {}).get("name") for r in replies if r.get("status") == "error"]
    if "genomz::internal" in names:
        return "crashed", "genomz::internal"
    if len(replies) == 1 and names and names[0] in ("genomz::unknown_service", "genomz::bad_key"):
        hint = replies[0]["exception"]["detail"].get("did_you_mean")
        return "held", names[0].removeprefix("genomz::") + (f" ({hint}?)" if hint else "")
    return "breached", "silence" if not replies else f"{len(replies)} replies"


def _silence(session, selector: str, payload: bytes, intact: Callable[[], bool]) -> tuple[str, str]:
    replies = _rq_replies(session, selector, payload)
    if not intact():
        return "breached", "a service ran"
    return ("held", "silence") if not replies else ("breached", f"{len(replies)} replies")


# -- verbs and files -------------------------------------------------------------------------------
def _verb_case(args: list[str], refused: Callable[[subprocess.CompletedProcess], bool]) -> tuple[str, str]:
    out = genomz_cmd(*args)
    if out is None:
        return "crashed", "hung"
    if "Traceback" in out.stderr:
        return "crashed", "traceback"
    if refused(out):
        return "held", f"exit {out.returncode}"
    return "breached", f"exit {out.returncode}: {out.stderr.strip()[:60]}"


def _one_line_usage_error(out: subprocess.CompletedProcess) -> bool:
    return out.returncode == 2 and out.stdout == "" and len(out.stderr.strip().splitlines()) == 1


def wildcard_names(quick: bool) -> dict:
    ns = unique_ns("names")
    cases = WILDCARD_NAMES[:4] if quick else WILDCARD_NAMES
    counts = _count(cases, lambda args: _verb_case([*args, "--ns", ns, "--timeout", "0.5"], _one_line_usage_error))
    return row("wildcard in a component or port name: usage error", *counts)


def sleeping_spec() -> dict:
    path = str(FIXTURES / "spec_sleeps.toml")

    def refused(out: subprocess.CompletedProcess) -> bool:
        return _one_line_usage_error(out) and "sleeps_outside_the_probe.py did not finish loading" in out.stderr

    counts = _count([path], lambda p: _verb_case(["check", p, "--load-timeout", "3"], refused))
    return row("check of a spec sleeping 1000 s at import ends", *counts)


def bad_files() -> dict:
    def refused(out: subprocess.CompletedProcess) -> bool:
        return _one_line_usage_error(out) and out.stderr.startswith(f"genomz check: {FIXTURES}")

    counts = _count(BAD_FILES, lambda name: _verb_case(["check", str(FIXTURES / name)], refused))
    return row("bad deployment file refused by check, located", *counts)


def run(quick: bool = False) -> list[dict]:
    """Runs every hostile case of the family against the real parts, and cleans up."""
    rows = [pub_killed(1 if quick else 3)]
    rows += request_keys(quick)
    rows.append(wildcard_names(quick))
    rows.append(sleeping_spec())
    if not quick:
        rows.append(bad_files())
    return rows


def _table(rows: list[dict]) -> Iterator[str]:
    width = max(len(r["case"]) for r in rows)
    yield f"{'case':<{width}}  attempts  held  breached  crashed  detail"
    for r in rows:
        yield (f"{r['case']:<{width}}  {r['attempts']:>8}  {r['held']:>4}  {r['breached']:>8}  {r['crashed']:>7}  "
               f"{r['detail']}")


if __name__ == "__main__":
    started = time.monotonic()
    result = run(quick="--quick" in sys.argv[1:])
    for line in _table(result):
        print(line)
    print(f"({time.monotonic() - started:.0f} s)")
