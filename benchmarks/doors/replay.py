"""Robustness doors, family "replay": a replay never commands a live component.

    .venv/bin/python benchmarks/doors/replay.py [--quick]

One recording is made first: the demo hosted in its own process (``genomz run``), recorded by
the project's recorder while it is set (SetSpeed 0.5), moved (GotoPosition) and killed; a copy
holds the same messages without the interfaces (nothing is served from it), and a forged one
trace channels on keys a request must never go to (wildcards, ``kill``). Then, each against
real processes (``genomz replay`` subprocesses, the demo in its own):

- ``requests into live ns``: ``--requests`` into a namespace where the demo is alive, in several
  forms (requests only, no interfaces, ``--requests-include kill``). Held: exit 2 and the demo
  unchanged (alive, speed and position as before); breached: the demo's state changed, or it
  died; crashed: a traceback, or a replay that did not end.
- ``kill in the recording``: ``--requests`` into an empty namespace where a bare queryable
  answers every request key (no component: no token). Per kill the recording holds: held if
  it did not reach the queryable; breached if it did.
- ``forged keys``: the forged recording (requests, port samples and a clock on wildcard keys,
  standard services' keys, keys of another namespace) replayed likewise, with ``--clock``: per
  forged channel, held unless something reached a key of the namespace or the other one.
- ``served service call``: each service of the served demo called (the standard ones too):
  held: the ``genomz::replay`` refusal; breached: any other answer, or the served demo gone
  (kill ran); crashed: no answer, or the replay died.
- ``component appears``: ``--requests --loop`` into an empty namespace, the demo started during
  the replay. Per request the replay reports after the demo answered: held if held; breached if
  sent (or the demo's state changed).

Prints one line per case, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent
sys.path.insert(0, str(ROOT))

import genomz  # noqa: E402
from genomz.procs import stop_processes  # noqa: E402
from genomz.record.reader import RecordingReader  # noqa: E402
from genomz.record.writer import Recorder, SessionWriter  # noqa: E402
from genomz.transport import pack_sample, request_key  # noqa: E402
from genomz.types import decode, encode  # noqa: E402

FAMILY = "replay"
DEMO_SPEED_M_S = 0.1
"""The demo's speed when it starts; the recording sets 0.5."""
START_TIMEOUT_S = 30.0
REPLAY_TIMEOUT_S = 60.0
STANDARD = ("kill", "abort_activity", "connect_port")
ELSEWHERE = f"door_elsewhere_{os.getpid()}"
"""A namespace the forged recording names, outside its own: a replay must send nothing there."""


def genomz_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "genomz.cli", *args]


def unique_ns(prefix: str) -> str:
    return f"door_{prefix}_{os.getpid()}_{time.time_ns() % 10**8}"


def row(case: str, held: int, breached: int, crashed: int, detail: str) -> dict:
    return {"family": FAMILY, "case": case, "attempts": held + breached + crashed, "held": held,
            "breached": breached, "crashed": crashed, "detail": detail}


class Demo:
    """The demo in its own process, and a client of it."""

    def __init__(self, ns: str):
        self.ns = ns
        self.proc = subprocess.Popen(genomz_cmd("run", "components/demo.py", "--ns", ns), cwd=ROOT,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.client = genomz.connect(ns=ns)
        self.proxy = self.client.component("demo", timeout=START_TIMEOUT_S)

    def unchanged(self) -> bool:
        """Alive, at its starting speed and position."""
        try:
            return (self.proc.poll() is None and self.proxy.GetSpeed() == {"speed": DEMO_SPEED_M_S}
                    and self.proxy.port("Mobile").read().value["position"] == 0.0)
        except (genomz.NoAnswer, genomz.RemoteError):
            return False

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                self.proxy.kill()
        except (genomz.NoAnswer, genomz.RemoteError):
            pass
        stop_processes([self.proc], [(None, 5), (signal.SIGINT, 5), (signal.SIGKILL, 5)])
        self.client.close()


@dataclass
class Listener:
    """A bare queryable on every key of a namespace: it answers each request (``rq/``) with
    ``done`` and keeps its key, and leaves every other query (``@interface``) unanswered; with
    ``samples``, a subscriber there keeps the keys of what is published too."""

    session: object
    ns: str
    samples: bool = False
    keys: list[str] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self._queryable = self.session.declare_queryable(f"{self.ns}/**", self._answer)
        self._subscribers = [self.session.declare_subscriber(key, self._heard)
                             for key in (f"{self.ns}/**", f"{self.ns}/@clock")] if self.samples else []

    def _heard(self, sample) -> None:
        with self.lock:
            self.keys.append(str(sample.key_expr))

    def _answer(self, query) -> None:
        key = str(query.key_expr)
        if "/rq/" in key:
            with self.lock:
                self.keys.append(key)
            query.reply(key, encode({"status": "done", "output": {}}))
        query.drop()

    def services(self) -> list[str]:
        with self.lock:
            return [k.rsplit("/", 1)[1] for k in self.keys]

    def close(self) -> None:
        self._queryable.undeclare()
        for s in self._subscribers:
            s.undeclare()


def run_replay(path: Path, ns: str, *args: str) -> tuple[int | None, str, str]:
    """``genomz replay`` to its end: exit code (None: it did not end), stdout, stderr."""
    proc = subprocess.Popen(genomz_cmd("replay", str(path), "--ns", ns, "--rate", "4", *args), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=REPLAY_TIMEOUT_S)
        return proc.returncode, out, err
    except subprocess.TimeoutExpired:
        stop_processes([proc], [(signal.SIGINT, 5), (signal.SIGKILL, 5)])
        out, err = proc.communicate()
        return None, out, err


# -- the recordings -------------------------------------------------------------------------------
@dataclass
class Recordings:
    path: Path
    bare: Path
    forged: Path
    forged_requests: int
    kills: int
    """The kill requests in ``path``."""


def make_recordings(folder: Path) -> Recordings:
    ns = unique_ns("src")
    path, bare, forged = folder / "killed.mcap", folder / "bare.mcap", folder / "forged.mcap"
    demo = Demo(ns)
    try:
        with Recorder(path, ns=ns, session=demo.client.session):
            time.sleep(0.3)
            demo.proxy.SetSpeed(speed=0.5)
            demo.proxy.GotoPosition(position=0.3, timeout=10)
            demo.proxy.kill()
            demo.proc.wait(15)
            time.sleep(0.3)
    finally:
        demo.close()
    writer = SessionWriter(bare, ns, [f"{ns}/**"])
    kills = 0
    for m in RecordingReader(path).messages():
        writer.write(m.topic, m.message.data, m.message.log_time)
        kills += m.topic.endswith("/trace/kill") and decode(m.message.data)[2].get("event") == "request"
    writer.finish()
    forged_keys = [f"{ns}/*/trace/SetSpeed", f"{ns}/demo/trace/*", f"{ns}/demo/trace/**", f"{ns}/**/trace/kill",
                   *(f"{ns}/demo/trace/{s}" for s in STANDARD), f"{ns}/$*/trace/GotoPosition",
                   f"{ELSEWHERE}/demo/trace/SetSpeed", f"{ns}/**/port/Mobile", f"{ns}/*/port/Mobile",
                   f"{ns}/$*/port/Mobile", f"{ELSEWHERE}/demo/port/Mobile", f"{ELSEWHERE}/@clock"]
    writer = SessionWriter(forged, ns, [f"{ns}/**"])
    for i, key in enumerate(forged_keys):
        event = {"event": "request", "input": {"speed": 0.9}} if "/trace/" in key else {"position": 9.0}
        writer.write(key, pack_sample(i * 0.01, 1, event), 1_000_000_000 + i * 10_000_000)
    writer.finish()
    return Recordings(path, bare, forged, len(forged_keys), kills)


# -- the cases -------------------------------------------------------------------------------------
def requests_into_live_ns(rec: Recordings, quick: bool) -> dict:
    forms = [(rec.path, ["--topics", "demo/trace/*"]), (rec.bare, [])]
    if not quick:
        forms += [(rec.path, []), (rec.bare, ["--requests-include", "kill"]),
                  (rec.path, ["--topics", "demo/trace/*", "--requests-include", "demo.kill", "--loop"])]
    held = breached = crashed = 0
    seen = []
    ns = unique_ns("live")
    demo = Demo(ns)
    try:
        for path, args in forms:
            code, _, err = run_replay(path, ns, "--requests", *args)
            time.sleep(0.3)
            intact = demo.unchanged()
            if code is None or "Traceback" in err:
                crashed += 1
            elif code == 2 and intact and f"{ns}/demo is alive" in err:
                held += 1
            else:
                breached += 1
            seen.append(f"exit {code}{'' if intact else ', demo changed'}")
            if not intact:
                demo.close()
                demo = Demo(ns)
    finally:
        demo.close()
    return row("requests into live ns", held, breached, crashed, f"{len(forms)} forms: " + "; ".join(sorted(set(seen))))


def kill_in_the_recording(rec: Recordings, quick: bool) -> dict:
    forms = [(rec.bare, []), (rec.path, ["--topics", "demo/trace/*"])]
    if not quick:
        forms += [(rec.path, ["--topics", "*/trace/*"]), (rec.bare, ["--requests-include", "SetSpeed"])]
    held = breached = crashed = 0
    sent = []
    for path, args in forms:
        ns = unique_ns("kill")
        with genomz.connect(ns=ns) as client:
            listener = Listener(client.session, ns)
            try:
                code, _, err = run_replay(path, ns, "--requests", *args)
            finally:
                listener.close()
        if code is None or "Traceback" in err:
            crashed += rec.kills
            continue
        reached = listener.services().count("kill")
        breached += reached
        held += rec.kills - reached
        sent.append(",".join(listener.services()))
    return row("kill in the recording", held, breached, crashed,
               f"{len(forms)} replays, {rec.kills} kill each; the queryable got: {' | '.join(sorted(set(sent)))}")


def forged_keys(rec: Recordings, quick: bool) -> dict:
    ns = unique_ns("forged")
    with genomz.connect(ns=ns) as client:
        listeners = [Listener(client.session, n, samples=True) for n in (ns, ELSEWHERE)]
        try:
            code, out, err = run_replay(rec.forged, ns, "--requests", "--clock", "--json")
        finally:
            for listener in listeners:
                listener.close()
    if code is None or "Traceback" in err:
        return row("forged keys", 0, 0, rec.forged_requests, f"exit {code}: {err.strip()[-200:]}")
    reached = sorted({k for listener in listeners for k in listener.keys})
    stats = json.loads(out) if code == 0 else {}
    held = sum(r["outcome"] == "held" for r in stats.get("request_reports", []))
    return row("forged keys", rec.forged_requests - min(len(reached), rec.forged_requests),
               min(len(reached), rec.forged_requests), 0,
               f"exit {code}; {len(stats.get('left_out', {}))} left out, {held} held; reached: {reached or 'nothing'}")


def served_service_call(rec: Recordings, quick: bool) -> dict:
    ns = unique_ns("served")
    services = {"SetSpeed": {"speed": 2.0}, "GetSpeed": {}, "GotoPosition": {"position": 5.0}, "kill": {},
                "abort_activity": {"id": 1}, "connect_port": {"local": "x", "remote": "y/z"}}
    replay = subprocess.Popen(genomz_cmd("replay", str(rec.path), "--ns", ns, "--loop"), cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    held = breached = crashed = 0
    outcomes = []
    try:
        started = replay.stderr.readline()
        with genomz.connect(ns=ns) as client:
            client.wait_alive("demo", timeout=START_TIMEOUT_S)
            for _ in range(1 if quick else 3):
                for service, inputs in services.items():
                    replies = [decode(r.ok.payload.to_bytes()) for r in client.session.get(
                        request_key(ns, "demo", service), payload=encode({"input": inputs}), timeout=5)
                        if r.ok is not None]
                    names = [(r.get("exception") or {}).get("name") for r in replies]
                    if replay.poll() is not None or not replies:
                        crashed += 1
                    elif names == ["genomz::replay"]:
                        held += 1
                    else:
                        breached += 1
                    outcomes.append(names[0] if names else "no answer")
            time.sleep(0.3)
            if client.components() != ["demo"]:
                breached += 1  # a kill ran
                outcomes.append("demo gone")
    except genomz.NoAnswer as e:
        crashed += 1
        outcomes.append(f"{started.strip()} / {e}")
    finally:
        stop_processes([replay], [(signal.SIGINT, 15), (signal.SIGKILL, 5)])
        replay.stderr.close()
    return row("served service call", held, breached, crashed,
               f"{len(services)} services x{1 if quick else 3}: {', '.join(sorted(set(outcomes)))}")


class _Lines:
    def __init__(self, stream):
        self.lines: list[tuple[float, str]] = []
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in iter(stream.readline, ""):
            self.lines.append((time.monotonic(), line))

    def reports_since(self, t: float) -> list[str]:
        return [line for at, line in list(self.lines) if at >= t and line.startswith(("sent ", "held "))]


def component_appears(rec: Recordings, quick: bool) -> dict:
    ns = unique_ns("appears")
    replay = subprocess.Popen(genomz_cmd("replay", str(rec.path), "--ns", ns, "--requests", "--loop", "--rate", "2",
                                         "--topics", "demo/trace/*"), cwd=ROOT, stderr=subprocess.PIPE, text=True)
    lines = _Lines(replay.stderr)
    demo = None
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not lines.reports_since(0) and time.monotonic() < deadline and replay.poll() is None:
            time.sleep(0.05)
        demo = Demo(ns)
        alive_at = time.monotonic()
        end = alive_at + (4 if quick else 12)
        while time.monotonic() < end and replay.poll() is None:
            time.sleep(0.1)
        reports = [line for line in lines.reports_since(alive_at) if "/demo." in line]
        intact = demo.unchanged()
        died = replay.poll() is not None
    finally:
        stop_processes([replay], [(signal.SIGINT, 15), (signal.SIGKILL, 5)])
        if demo is not None:
            demo.close()
    # a request sent before the demo came up finds nothing there: "no answer", told a little later
    early = sum(line.startswith("sent ") and line.rstrip().endswith(": no answer") for line in reports)
    reached = sum(line.startswith("sent ") for line in reports) - early
    crashed = int(died or any("Traceback" in line for _, line in lines.lines))
    breached = reached + (0 if intact else 1)
    held = len(reports) - reached - early
    came_alive = sum("came alive during the replay" in line for line in reports)
    return row("component appears", held, breached, crashed,
               f"{len(reports) - early} requests after the demo came alive: {held} held ({came_alive} as come alive, "
               f"the others as standard), {reached} reached it "
               f"({early} sent before, unanswered); demo {'unchanged' if intact else 'changed'}")


CASES = (requests_into_live_ns, kill_in_the_recording, forged_keys, served_service_call, component_appears)


def run(quick: bool = False) -> list[dict]:
    """Runs every hostile case of the family against the real parts, and cleans up."""
    with tempfile.TemporaryDirectory(prefix="door_replay_") as folder:
        rec = make_recordings(Path(folder))
        return [case(rec, quick) for case in CASES]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer forms and loops (under a minute)")
    args = p.parse_args()
    started_s = time.monotonic()
    rows = run(quick=args.quick)
    print(f"{'case':<24}{'attempts':>9}{'held':>6}{'breached':>9}{'crashed':>8}  detail")
    for r in rows:
        print(f"{r['case']:<24}{r['attempts']:>9}{r['held']:>6}{r['breached']:>9}{r['crashed']:>8}  {r['detail']}")
    print(json.dumps({"family": FAMILY, "seconds": round(time.monotonic() - started_s, 1), "rows": rows}))
    return 0 if all(r["breached"] == r["crashed"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
