"""A replay never commands a live component: ``--requests`` into a namespace where a recorded
component is alive is refused, whatever the filters (requests only: no port served) and
whether or not the recording holds the interfaces (nothing served then); into an empty
namespace the recorded requests go out, said one line each, but not ``kill`` unless named, nor
a forged key's; a component that comes alive during the replay gets none; a served component's
services, the standard ones included, only refuse.

The recording: the demo hosted in its own process, recorded by the project's recorder while it
is set, moved and killed; replays run as ``genomz replay`` subprocesses.
"""

from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

import genomz
from genomz.procs import stop_processes
from genomz.record.reader import RecordingReader
from genomz.record.writer import Recorder, SessionWriter
from genomz.transport import pack_sample, request_key
from genomz.types import decode, encode
from tests.genomz.record.test_record import genomz_cmd, run_verb
from tests.support import DEMO, ROOT, hosted, start_host, stop_host, unique_ns, wait_for

SPEED_M_S = 0.5
MOTION_M = 0.3
DEMO_SPEED_M_S = 0.1
"""The demo's speed when it starts."""
RECORDED_SERVICES = ("SetSpeed", "GotoPosition", "kill")


@dataclass
class KillRecording:
    path: Path
    """Recorded by the recorder: the interfaces as metadata."""
    bare: Path
    """The same messages without the interfaces: the replay serves no component of it."""
    ns: str


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> KillRecording:
    ns = unique_ns("rrq_src")
    folder = tmp_path_factory.mktemp("requests")
    path, bare = folder / "killed.mcap", folder / "bare.mcap"
    with hosted(DEMO, "demo", ns) as (client, demo, proc):
        with Recorder(path, ns=ns, session=client.session):
            time.sleep(0.3)
            demo.SetSpeed(speed=SPEED_M_S)
            demo.GotoPosition(position=MOTION_M, timeout=10)
            demo.kill()
            assert wait_for(lambda: proc.poll() is not None, 15)
            time.sleep(0.3)
    writer = SessionWriter(bare, ns, [f"{ns}/**"])
    for m in RecordingReader(path).messages():
        writer.write(m.topic, m.message.data, m.message.log_time)
    writer.finish()
    traced = {m.topic.rsplit("/", 1)[1] for m in RecordingReader(path).messages() if "/trace/" in m.topic}
    assert set(RECORDED_SERVICES) <= traced, traced
    return KillRecording(path, bare, ns)


@dataclass
class RequestListener:
    """Queryables on a component's request keys that answer ``done`` and keep what they were
    asked: something that answers requests, but is no component (it holds no liveliness token)."""

    session: object
    ns: str
    component: str = "demo"
    asked: list[tuple[str, dict]] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self._queryables = [self.session.declare_queryable(request_key(self.ns, self.component, s),
                                                           lambda q, s=s: self._answer(q, s))
                            for s in RECORDED_SERVICES]

    def _answer(self, query, service: str) -> None:
        with self._lock:
            self.asked.append((service, decode(query.payload.to_bytes())["input"]))
        query.reply(str(query.key_expr), encode({"status": "done", "output": {}}))
        query.drop()

    def services(self) -> list[str]:
        with self._lock:
            return [s for s, _ in self.asked]

    def close(self) -> None:
        for q in self._queryables:
            q.undeclare()


def replay_requests(path: Path, ns: str, *args: str) -> subprocess.CompletedProcess:
    return run_verb("replay", str(path), "--ns", ns, "--rate", "4", "--requests", *args, timeout_s=60)


def sent_and_held(stderr: str) -> tuple[list[str], list[str]]:
    """The services of the ``sent ...`` and ``held ...`` lines."""
    def of(verb: str) -> list[str]:
        return [line.split()[1].rsplit(".", 1)[1] for line in stderr.splitlines() if line.startswith(verb + " ")]
    return of("sent"), of("held")


# -- into a namespace with the live demo -------------------------------------------------------------
@pytest.mark.parametrize("which, args", [
    ("path", ["--topics", "demo/trace/*"]),  # requests only: no port served
    ("bare", []),  # no interface recorded: nothing served
    ("bare", ["--requests-include", "kill"]),
])
def test_requests_into_a_namespace_with_the_live_demo_are_refused_and_the_demo_lives(recording, which, args):
    ns = unique_ns("rrq_live")
    with hosted(DEMO, "demo", ns) as (client, demo, proc):
        done = replay_requests(getattr(recording, which), ns, *args)
        assert done.returncode == 2, done.stderr
        assert f"{ns}/demo is alive: a replay never commands a live component (replay into another --ns)" \
            in done.stderr
        assert len(done.stderr.strip().splitlines()) == 1, done.stderr
        time.sleep(0.5)
        assert proc.poll() is None
        assert demo.GetSpeed() == {"speed": DEMO_SPEED_M_S}
        assert demo.port("Mobile").read().value["position"] == 0.0


def test_port_data_into_a_namespace_with_the_live_demo_is_refused_without_interfaces_too(recording):
    ns = unique_ns("rrq_port")
    with hosted(DEMO, "demo", ns) as (client, demo, proc):
        done = run_verb("replay", str(recording.bare), "--ns", ns, "--topics", "demo/Mobile")
        assert done.returncode == 2, done.stderr
        assert f"{ns}/demo is alive: a replay would pose as it" in done.stderr


# -- into an empty namespace -------------------------------------------------------------------------
def test_requests_into_an_empty_namespace_go_out_and_say_so_but_not_kill(recording):
    ns = unique_ns("rrq_empty")
    with genomz.connect(ns=ns) as client:
        listener = RequestListener(client.session, ns)
        try:
            done = replay_requests(recording.bare, ns)
        finally:
            listener.close()
    assert done.returncode == 0, done.stderr
    assert listener.asked == [("SetSpeed", {"speed": SPEED_M_S}), ("GotoPosition", {"position": MOTION_M})]
    sent, held = sent_and_held(done.stderr)
    assert sent == ["SetSpeed", "GotoPosition"] and held == ["kill"], done.stderr
    assert f"sent {ns}/demo.SetSpeed at " in done.stderr and ": done" in done.stderr
    assert "a standard service (re-issued only if named: --requests-include kill)" in done.stderr
    assert "2 requests sent (2 answered, 0 no answer, 0 failed), 1 held" in done.stderr


def test_kill_goes_out_only_when_named_and_json_says_what_was_sent(recording):
    ns = unique_ns("rrq_kill")
    with genomz.connect(ns=ns) as client:
        listener = RequestListener(client.session, ns)
        try:
            done = replay_requests(recording.path, ns, "--topics", "demo/trace/*", "--requests-include", "demo.kill",
                                   "--json")
        finally:
            listener.close()
    assert done.returncode == 0, done.stderr
    assert listener.services() == ["SetSpeed", "GotoPosition", "kill"]
    stats = json.loads(done.stdout)
    assert [(r["service"], r["outcome"]) for r in stats["request_reports"]] == \
        [("SetSpeed", "done"), ("GotoPosition", "done"), ("kill", "done")]
    assert stats["requests"] == 3 and stats["requests_held"] == 0 and stats["request_errors"] == 0
    assert all(r["component"] == f"{ns}/demo" for r in stats["request_reports"])
    assert done.stderr == ""


def test_with_nothing_there_requests_go_unanswered_without_failing(recording):
    done = replay_requests(recording.bare, unique_ns("rrq_none"), "--json")
    assert done.returncode == 0, done.stderr
    stats = json.loads(done.stdout)
    assert [(r["service"], r["outcome"]) for r in stats["request_reports"]] == \
        [("SetSpeed", "no answer"), ("GotoPosition", "no answer"), ("kill", "held")]
    assert stats["requests_unanswered"] == 2


def test_channels_on_forged_keys_are_left_out_and_nothing_reaches_their_keys(tmp_path):
    ns, to_ns, elsewhere = unique_ns("rrq_forged_src"), unique_ns("rrq_forged"), unique_ns("rrq_elsewhere")
    forged = [f"{ns}/*/trace/SetSpeed", f"{ns}/demo/trace/**", f"{ns}/$*/trace/SetSpeed", f"{ns}/**/port/Mobile",
              f"{ns}/*/port/Mobile", f"{elsewhere}/demo/port/Mobile", f"{elsewhere}/demo/trace/SetSpeed"]
    path = tmp_path / "forged.mcap"
    writer = SessionWriter(path, ns, [f"{ns}/**"])
    for i, key in enumerate([*forged, f"{ns}/demo/trace/kill"]):
        event = {"event": "request", "input": {"speed": 0.9}} if "/trace/" in key else {"position": 9.0}
        writer.write(key, pack_sample(i * 0.01, 1, event), 1_000_000_000 + i * 10_000_000)
    writer.finish()
    asked, heard = [], []
    with genomz.connect(ns=to_ns) as client:
        catch_all = [client.session.declare_queryable(f"{n}/**", lambda q: (asked.append(str(q.key_expr)), q.drop()))
                     for n in (to_ns, elsewhere)]
        catch_all += [client.session.declare_subscriber(f"{n}/**", lambda s: heard.append(str(s.key_expr)))
                      for n in (to_ns, elsewhere)]
        try:
            done = replay_requests(path, to_ns, "--json")
        finally:
            for c in catch_all:
                c.undeclare()
    assert done.returncode == 0, done.stderr
    stats = json.loads(done.stdout)
    assert sorted(stats["left_out"]) == sorted(forged)
    assert stats["left_out"][f"{ns}/**/port/Mobile"].startswith("not a plain key")
    assert stats["left_out"][f"{elsewhere}/demo/port/Mobile"] == f"outside the recorded namespace {ns} (it would go there)"
    assert [(r["service"], r["outcome"]) for r in stats["request_reports"]] == [("kill", "held")]
    assert asked == [] and heard == []


@pytest.mark.parametrize("args, says", [
    (["--requests-include", "kil"], "--requests-include kil: no recorded request to such a service (did you mean kill?)"),
    (["--topics", "demo/trace/kill"], "--topics demo/trace/kill: matches only demo/trace/kill: a standard service"),
])
def test_a_request_selection_that_sends_nothing_is_refused(recording, args, says):
    done = replay_requests(recording.path, unique_ns("rrq_sel"), *args)
    assert done.returncode == 2
    assert says in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr


@pytest.mark.parametrize("ns", ["a/**", "a/*/b", "a//b"])
def test_a_replay_into_a_namespace_with_wildcards_is_refused(recording, ns):
    done = replay_requests(recording.path, ns)
    assert done.returncode == 2
    assert f"--ns {ns}: not a namespace" in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_requests_include_without_requests_is_refused(recording):
    done = run_verb("replay", str(recording.path), "--ns", unique_ns("rrq_inc"), "--requests-include", "kill")
    assert done.returncode == 2
    assert "--requests-include names requests to re-issue: give --requests too" in done.stderr


# -- a component that comes alive during the replay --------------------------------------------------
class Lines:
    """A process's stderr lines, read as they come."""

    def __init__(self, proc: subprocess.Popen):
        self.lines: list[str] = []
        self._thread = threading.Thread(target=lambda: self.lines.extend(iter(proc.stderr.readline, "")), daemon=True)
        self._thread.start()

    def starting(self, prefix: str) -> list[str]:
        return [line for line in list(self.lines) if line.startswith(prefix)]


def test_a_component_that_comes_alive_during_the_replay_gets_no_request(recording):
    ns = unique_ns("rrq_late")
    replay = subprocess.Popen(genomz_cmd("replay", str(recording.bare), "--ns", ns, "--requests", "--loop",
                                         "--topics", "demo/trace/*"), cwd=ROOT, stderr=subprocess.PIPE, text=True)
    lines = Lines(replay)
    demo_proc = client = None
    try:
        assert wait_for(lambda: lines.starting(f"sent {ns}/demo.SetSpeed"), 30), lines.lines
        demo_proc = start_host(DEMO, ns)
        client = genomz.connect(ns=ns)
        demo = client.component("demo", timeout=30)
        came_alive = f"held {ns}/demo.SetSpeed at "
        assert wait_for(lambda: lines.starting(came_alive), 30), lines.lines
        sent_before = len(lines.starting("sent "))
        assert wait_for(lambda: len(lines.starting(came_alive)) >= 2, 30), lines.lines  # a loop later
        assert len(lines.starting("sent ")) == sent_before
        assert "came alive during the replay" in lines.starting(came_alive)[0]
        assert demo.GetSpeed() == {"speed": DEMO_SPEED_M_S} and demo_proc.poll() is None
    finally:
        if replay.poll() is None:
            replay.send_signal(signal.SIGINT)
        stop_processes([replay], [(signal.SIGINT, 15), (signal.SIGKILL, 5)])
        if demo_proc is not None:
            stop_host(demo_proc, client, "demo")
            demo_proc.stdout.close()
        if client is not None:
            client.close()


# -- served services ----------------------------------------------------------------------------------
@pytest.mark.parametrize("service, inputs", [("SetSpeed", {"speed": 2.0}), ("kill", {}), ("abort_activity", {"id": 1}),
                                             ("connect_port", {"local": "x", "remote": "y/z"})])
def test_every_service_of_a_served_component_only_refuses(recording, service, inputs):
    ns = unique_ns("rrq_served")
    replay = subprocess.Popen(genomz_cmd("replay", str(recording.path), "--ns", ns, "--loop"), cwd=ROOT,
                              stderr=subprocess.PIPE, text=True)
    try:
        assert "serving 1 component" in replay.stderr.readline()
        with genomz.connect(ns=ns) as client:
            client.wait_alive("demo", timeout=10)
            replies = [decode(r.ok.payload.to_bytes()) for r in
                       client.session.get(request_key(ns, "demo", service), payload=encode({"input": inputs}), timeout=5)
                       if r.ok is not None]
            assert [r["exception"]["name"] for r in replies] == ["genomz::replay"]
            time.sleep(0.3)
            assert replay.poll() is None and client.components() == ["demo"]  # kill did not run
    finally:
        replay.send_signal(signal.SIGINT)
        stop_processes([replay], [(signal.SIGINT, 15), (signal.SIGKILL, 5)])
