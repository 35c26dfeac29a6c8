"""Recording, inspecting, replaying, exporting and plotting live sessions.

The recording under test comes from a live session: the demo component hosted in its own
process, driven by the client, recorded by ``genomz record`` in another process. Files are
read back with the ``mcap`` library directly, and compared with what the test itself received.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import msgpack
import pytest
from mcap.reader import make_reader

import genomz
from genomz.record.layout import META_DEPLOYMENT, META_GAPS, META_INTERFACE, META_RECORDING
from genomz.record.writer import Recorder
from genomz.record.layout import GapCounter, KeyKind, classify_key, sample_stamp
from genomz.transport import pack_sample
from tests.support import DEMO, ROOT, hosted, unique_ns

SPEED_M_S = 0.5
MOTION_M = 1.0
MOBILE_PERIOD_S = 0.01
CLOCK_SAMPLES = 3
FAKE_SEQS = [1, 2, 5, 6]  # two missing: 3 and 4
SUBSCRIPTION_SETTLE_S = 0.4
TIMING_ATTEMPTS = 3
TIMING_P99_BOUND_S = 0.008
TIMING_DRIFT_BOUND_S = 0.05
"""Behaviour bounds: a replay that bursts or ignores the rate drifts by a large part of the
recording's duration (seconds here), and one that keeps no schedule is off by the sample
interval; a busy machine adds a few ms of wake-up delay. The 2 ms p99 goal is measured by
benchmarks/record.py, since tests check behaviour, not timings, on a shared machine."""


# -- helpers ----------------------------------------------------------------------------------
def genomz_cmd(*args: str) -> list[str]:
    """The recording verbs through ``genomz``."""
    return [sys.executable, "-m", "genomz.cli", *args]


def run_verb(*args: str, timeout_s: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run(genomz_cmd(*args), cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)


@dataclass
class Received:
    key: str
    data: bytes
    arrival_s: float


@dataclass
class Collector:
    """Everything published on a namespace, as received by the test."""

    messages: list[Received] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def subscribe(self, session, ns: str) -> list:
        return [session.declare_subscriber(expr, self._on_sample) for expr in (f"{ns}/**", f"{ns}/@clock")]

    def _on_sample(self, sample) -> None:
        with self.lock:
            self.messages.append(Received(str(sample.key_expr), sample.payload.to_bytes(), time.perf_counter()))

    def on(self, key: str) -> list[Received]:
        with self.lock:
            return [m for m in self.messages if m.key == key]


class RecorderProcess:
    """``genomz record`` in its own process, ready once it said so and subscriptions settled.
    (``--ns`` before the verb: replays give it after the verb.)"""

    def __init__(self, path: Path, ns: str):
        self.proc = subprocess.Popen(genomz_cmd("--ns", ns, "record", "-o", str(path)), cwd=ROOT,
                                     stderr=subprocess.PIPE, text=True)
        line = self.proc.stderr.readline()
        assert line.startswith("recording"), line + self.proc.stderr.read()
        time.sleep(SUBSCRIPTION_SETTLE_S)

    def interrupt(self) -> str:
        self.proc.send_signal(signal.SIGINT)
        _, err = self.proc.communicate(timeout=15)
        assert self.proc.returncode == 0, err
        return err

    def kill(self) -> None:
        self.proc.kill()
        self.proc.communicate(timeout=15)

    def cleanup(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.communicate(timeout=15)


def read_mcap(path: Path) -> tuple[dict[str, list], dict[str, object], dict[str, dict], list]:
    """With the mcap library: messages and channels per topic, schemas by name, metadata."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        messages: dict[str, list] = {}
        channels, schemas = {}, {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            messages.setdefault(channel.topic, []).append(message)
            channels[channel.topic] = channel
            schemas[channel.topic] = schema
        f.seek(0)
        metadata = list(make_reader(f).iter_metadata())
    return messages, channels, schemas, metadata


def payloads_in_common_window(a: list[bytes], b: list[bytes]) -> tuple[list[bytes], list[bytes]]:
    """The samples of both lists whose sequence numbers both lists cover."""
    seq = lambda data: sample_stamp(data)[1]  # noqa: E731
    lo, hi = max(seq(a[0]), seq(b[0])), min(seq(a[-1]), seq(b[-1]))
    return [d for d in a if lo <= seq(d) <= hi], [d for d in b if lo <= seq(d) <= hi]


def replay_into(path: Path, ns: str, *args: str, settle_s: float = 0.2) -> tuple[Collector, subprocess.CompletedProcess]:
    """Replay ``path`` into ``ns`` while the test listens there."""
    collector = Collector()
    with genomz.connect(ns=ns) as client:
        subs = collector.subscribe(client.session, ns)
        done = run_verb("replay", str(path), "--ns", ns, *args)
        time.sleep(settle_s)
        for s in subs:
            s.undeclare()
    assert done.returncode == 0, done.stderr
    return collector, done


# -- the live session everything below reads ---------------------------------------------------
@dataclass
class Session:
    path: Path
    ns: str
    received: Collector
    interface: dict

    def key(self, rest: str) -> str:
        return f"{self.ns}/{rest}"


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Session:
    ns = unique_ns("rec_a")
    path = tmp_path_factory.mktemp("rec") / "a.mcap"
    received = Collector()
    with hosted(DEMO, "demo", ns) as (client, demo, _):
        subs = received.subscribe(client.session, ns)
        recorder = RecorderProcess(path, ns)
        try:
            demo.SetSpeed(speed=SPEED_M_S)
            for tick in range(1, CLOCK_SAMPLES + 1):
                client.session.put(f"{ns}/@clock", pack_sample(tick * 0.01, tick, {"tick": tick}))
            for seq in FAKE_SEQS:
                client.session.put(f"{ns}/fake/port/X", pack_sample(seq * 0.1, seq, {"x": float(seq)}))
            demo.GotoPosition(position=MOTION_M, timeout=10)
            time.sleep(0.3)
            recorder.interrupt()
        finally:
            recorder.cleanup()
            for s in subs:
                s.undeclare()
        interface = client.interface("demo").raw
    return Session(path, ns, received, interface)


# -- the recording, read back with the mcap library ------------------------------------------
def test_channels_schemas_and_encodings(session):
    _, channels, schemas, _ = read_mcap(session.path)
    expected = {session.key(k) for k in ("demo/port/Mobile", "demo/port/genom_state", "demo/trace/SetSpeed",
                                         "demo/trace/GotoPosition", "@clock", "fake/port/X")}
    assert set(channels) == expected
    assert {c.message_encoding for c in channels.values()} == {"msgpack"}
    assert {s.encoding for s in schemas.values()} == {"jsonschema"}
    mobile = json.loads(schemas[session.key("demo/port/Mobile")].data)
    declared = next(p for p in session.interface["ports"] if p["name"] == "Mobile")
    assert mobile["prefixItems"][2] == declared["schema"]
    trace = json.loads(schemas[session.key("demo/trace/GotoPosition")].data)
    request_schema = trace["prefixItems"][2]["oneOf"][0]["properties"]["input"]
    assert request_schema["properties"]["position"]["type"] == "number"
    assert channels[session.key("demo/port/Mobile")].metadata["digest"] == session.interface["digest"]
    assert schemas[session.key("fake/port/X")].name == "genomz.sample"  # no @interface answered


def test_payloads_equal_what_was_published(session):
    messages, _, _, _ = read_mcap(session.path)
    mobile = [m.data for m in messages[session.key("demo/port/Mobile")]]
    assert mobile == [m.data for m in session.received.on(session.key("demo/port/Mobile"))]
    assert len(mobile) == pytest.approx(MOTION_M / SPEED_M_S / MOBILE_PERIOD_S, abs=2)
    for rest in ("demo/port/genom_state", "demo/trace/GotoPosition", "demo/trace/SetSpeed", "@clock",
                 "fake/port/X"):
        recorded = [m.data for m in messages[session.key(rest)]]
        seen = [m.data for m in session.received.on(session.key(rest))]
        common_recorded, common_seen = payloads_in_common_window(recorded, seen)
        assert common_recorded and common_recorded == common_seen, rest
    events = [msgpack.unpackb(m.data)[2] for m in messages[session.key("demo/trace/GotoPosition")]]
    assert [e["event"] for e in events] == ["request", "reply", "reply"]
    assert events[0]["input"] == {"position": MOTION_M}
    assert [e["reply"]["status"] for e in events[1:]] == ["sent", "done"]


def test_times_are_arrival_and_source_timestamp(session):
    messages, _, _, _ = read_mcap(session.path)
    mobile = messages[session.key("demo/port/Mobile")]
    for m in mobile:
        assert m.publish_time == round(msgpack.unpackb(m.data)[0] * 1e9)
        assert m.sequence == msgpack.unpackb(m.data)[1]
    log_times = [m.log_time for m in mobile]
    assert log_times == sorted(log_times)
    assert (log_times[-1] - log_times[0]) / 1e9 == pytest.approx(MOTION_M / SPEED_M_S, abs=0.2)


def test_metadata_interfaces_command_and_gaps(session):
    _, _, _, metadata = read_mcap(session.path)
    by_name = {}
    for m in metadata:
        by_name.setdefault(m.name, []).append(m.metadata)
    recording = by_name[META_RECORDING][0]
    assert recording["ns"] == session.ns and "record" in recording["command"]
    assert recording["genomz_version"] == genomz.__version__
    (demo,) = [i for i in by_name[META_INTERFACE] if i["component"] == "demo"]
    assert demo["digest"] == session.interface["digest"]
    assert json.loads(demo["interface"]) == session.interface
    gaps = by_name[META_GAPS][0]
    assert gaps[session.key("fake/port/X")] == "2"
    assert gaps[session.key("demo/port/Mobile")] == "0"


def test_info_reports_duration_counts_rates_and_gaps(session):
    done = run_verb("info", str(session.path), "--json")
    assert done.returncode == 0, done.stderr
    info = json.loads(done.stdout)
    assert info["closed"] is True
    channels = {c["topic"]: c for c in info["channels"]}
    mobile = channels[session.key("demo/port/Mobile")]
    assert mobile["count"] == len(session.received.on(session.key("demo/port/Mobile")))
    assert mobile["rate_hz"] == pytest.approx(1 / MOBILE_PERIOD_S, rel=0.1)
    assert channels[session.key("fake/port/X")]["gaps"] == 2
    assert info["duration_s"] > MOTION_M / SPEED_M_S
    text = run_verb("info", str(session.path)).stdout
    assert "closed properly" in text and session.key("demo/port/Mobile") in text


# -- a killed recorder -------------------------------------------------------------------------
def test_sigkilled_recorder_loses_at_most_a_second(tmp_path):
    ns = unique_ns("rec_kill")
    path = tmp_path / "killed.mcap"
    received = Collector()
    mobile_key = f"{ns}/demo/port/Mobile"
    with hosted(DEMO, "demo", ns) as (client, demo, _):
        subs = received.subscribe(client.session, ns)
        recorder = RecorderProcess(path, ns)
        try:
            demo.SetSpeed(speed=0.1)
            demo.GotoPosition(position=5.0, wait=False)  # 50 s of Mobile at 100 Hz
            time.sleep(2.5)
            killed_at_s = time.perf_counter()
            recorder.kill()
            demo.Stop()
        finally:
            recorder.cleanup()
            for s in subs:
                s.undeclare()
    seen = [sample_stamp(m.data)[1] for m in received.on(mobile_key) if m.arrival_s < killed_at_s]

    done = run_verb("info", str(path), "--json")
    assert done.returncode == 0, done.stderr
    info = json.loads(done.stdout)
    assert info["closed"] is False
    recorded = {c["topic"]: c["count"] for c in info["channels"]}.get(mobile_key, 0)
    lost_s = (len(seen) - recorded) * MOBILE_PERIOD_S
    assert recorded > 0 and lost_s <= 1.0, (len(seen), recorded)
    assert "NOT closed properly" in run_verb("info", str(path)).stdout

    replayed, _ = replay_into(path, unique_ns("rec_kill_replay"), "--rate", "8")
    mobile = [m for m in replayed.messages if m.key.endswith("/demo/port/Mobile")]
    assert [sample_stamp(m.data)[1] for m in mobile] == seen[:recorded]


# -- replay --------------------------------------------------------------------------------------
def replay_timing_errors_s(session: Session, rate: float) -> tuple[float, float]:
    """Replay the Mobile port at ``rate``: the p99 of inter-arrival errors against the
    recording, and the drift over the whole stream."""
    ns = unique_ns("rec_timing")
    replayed, _ = replay_into(session.path, ns, "--rate", str(rate), "--topics", "demo/port/Mobile")
    messages, _, _, _ = read_mcap(session.path)
    recorded_s = [m.log_time / 1e9 for m in messages[session.key("demo/port/Mobile")]]
    arrivals_s = [m.arrival_s for m in replayed.messages]
    assert {m.key for m in replayed.messages} == {f"{ns}/demo/port/Mobile"}
    assert len(arrivals_s) == len(recorded_s)
    errors_s = sorted(abs((a1 - a0) - (r1 - r0) / rate) for a0, a1, r0, r1
                      in zip(arrivals_s, arrivals_s[1:], recorded_s, recorded_s[1:]))
    drift_s = (arrivals_s[-1] - arrivals_s[0]) - (recorded_s[-1] - recorded_s[0]) / rate
    return errors_s[int(0.99 * len(errors_s))], drift_s


@pytest.mark.parametrize("rate", [1.0, 4.0])
def test_replay_keeps_the_recorded_timing(session, rate):
    # Two thread wake-ups per message (zenoh's sender and receiver) sometimes take 1-2 ms on a
    # small or busy machine, whatever the replay does: up to TIMING_ATTEMPTS tries, so that a
    # passing burst of other work does not fail the test. A replay that keeps bad time (drift,
    # bursts, wrong rate) fails them all.
    tries = []
    for _ in range(TIMING_ATTEMPTS):
        p99_s, drift_s = replay_timing_errors_s(session, rate)
        tries.append(f"p99 {p99_s * 1e3:.2f} ms, drift {drift_s * 1e3:.2f} ms")
        if p99_s <= TIMING_P99_BOUND_S and abs(drift_s) <= TIMING_DRIFT_BOUND_S:
            return
    pytest.fail(f"inter-arrival errors at rate {rate}: " + "; ".join(tries))


def test_replay_into_a_second_recorder_is_equivalent(session, tmp_path):
    ns = unique_ns("rec_b")
    path_b = tmp_path / "b.mcap"
    deployment = {"path": "deploy/test.toml", "text": "[record]\n"}
    with genomz.connect(ns=ns) as client:
        with Recorder(path_b, ns=ns, session=client.session, metadata={META_DEPLOYMENT: deployment},
                      interface_timeout_s=0.2) as recorder:
            time.sleep(SUBSCRIPTION_SETTLE_S)
            done = run_verb("replay", str(session.path), "--ns", ns, "--rate", "4")
            assert done.returncode == 0, done.stderr
            time.sleep(0.2)
        assert not client.session.is_closed()  # a given session is the caller's
    a, _, _, _ = read_mcap(session.path)
    b, _, _, metadata_b = read_mcap(path_b)
    replayed = {t for t in a if classify_key(t).kind is KeyKind.PORT}
    assert set(b) == {t.replace(session.ns, ns, 1) for t in replayed}  # no clock, no traces
    for topic in replayed:
        assert [m.data for m in b[topic.replace(session.ns, ns, 1)]] == [m.data for m in a[topic]], topic
    assert recorder.stats.total == sum(len(a[t]) for t in replayed)
    assert [m.metadata for m in metadata_b if m.name == META_DEPLOYMENT] == [deployment]


def test_replay_clock_only_on_request(session):
    ns = unique_ns("rec_clock")
    replayed, _ = replay_into(session.path, ns, "--rate", "8", "--clock", "--topics", "@clock")
    messages, _, _, _ = read_mcap(session.path)
    assert [m.data for m in replayed.messages] == [m.data for m in messages[session.key("@clock")]]
    assert {m.key for m in replayed.messages} == {f"{ns}/@clock"}
    without = run_verb("replay", str(session.path), "--ns", unique_ns("rec_noclock"), "--topics", "@clock")
    assert without.returncode == 2
    assert "--topics @clock: matches only @clock, replayed with --clock only" in without.stderr


def test_replay_start_offset_skips_the_beginning(session):
    offset_s = 1.0
    replayed, _ = replay_into(session.path, unique_ns("rec_offset"), "--rate", "8",
                              "--start-offset", str(offset_s), "--topics", "*/Mobile")
    messages, _, _, _ = read_mcap(session.path)
    first_ns = min(m.log_time for ms in messages.values() for m in ms)
    expected = [m.data for m in messages[session.key("demo/port/Mobile")]
                if m.log_time >= first_ns + offset_s * 1e9]
    assert 0 < len(expected) < len(messages[session.key("demo/port/Mobile")])
    assert [m.data for m in replayed.messages] == expected


def test_replay_loop_starts_again(session):
    ns = unique_ns("rec_loop")
    collector = Collector()
    with genomz.connect(ns=ns) as client:
        subs = collector.subscribe(client.session, ns)
        proc = subprocess.Popen(genomz_cmd("replay", str(session.path), "--ns", ns, "--rate", "8", "--loop",
                                           "--topics", "fake/port/X"), cwd=ROOT, stderr=subprocess.PIPE, text=True)
        try:
            time.sleep(2.5)  # the 2.5 s recording at rate 8 lasts about 0.3 s
        finally:
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=15)
            for s in subs:
                s.undeclare()
    assert proc.returncode == 0, err
    seqs = [sample_stamp(m.data)[1] for m in collector.messages]
    assert len(seqs) >= 3 * len(FAKE_SEQS) and seqs[:2 * len(FAKE_SEQS)] == FAKE_SEQS * 2


def test_replay_requests_reissues_them_in_order_where_no_component_is_alive(session):
    # into a live demo they are refused (tests/genomz/record/test_replay_requests.py)
    ns = unique_ns("rec_rq")
    done = run_verb("replay", str(session.path), "--ns", ns, "--rate", "4", "--requests", "--topics", "demo/trace/*")
    assert done.returncode == 0, done.stderr
    sent = [line.split()[1] for line in done.stderr.splitlines() if line.startswith("sent ")]
    assert sent == [f"{ns}/demo.SetSpeed", f"{ns}/demo.GotoPosition"], done.stderr
    assert "2 requests sent (0 answered, 2 no answer, 0 failed), 0 held" in done.stderr


def test_replay_of_traces_without_requests_is_refused_and_sends_none(session):
    ns = unique_ns("rec_norq")
    with hosted(DEMO, "demo", ns) as (client, demo, _):
        done = run_verb("replay", str(session.path), "--ns", ns, "--rate", "8", "--topics", "demo/trace/*")
        assert done.returncode == 2, done.stderr
        assert "--topics demo/trace/*: matches only demo/trace/" in done.stderr and "--requests only" in done.stderr
        assert demo.GetSpeed() == {"speed": 0.1}


# -- export and plot -----------------------------------------------------------------------------
EXPORTED_TOPICS = {"demo/port/Mobile": "/demo/Mobile", "demo/port/genom_state": "/demo/genom_state",
                   "demo/trace/SetSpeed": "/demo/trace/SetSpeed", "demo/trace/GotoPosition": "/demo/trace/GotoPosition",
                   "@clock": "/clock", "fake/port/X": "/fake/X"}


def test_export_is_json_that_validates_against_its_schemas(session, tmp_path):
    out = tmp_path / "g.mcap"
    done = run_verb("export", str(session.path), "-o", str(out), "--time", "wall")
    assert done.returncode == 0, done.stderr
    source, _, _, _ = read_mcap(session.path)
    exported, channels, schemas, metadata = read_mcap(out)
    assert set(exported) == set(EXPORTED_TOPICS.values())
    assert {c.message_encoding for c in channels.values()} == {"json"}
    for key, topic in EXPORTED_TOPICS.items():
        schema = json.loads(schemas[topic].data)
        assert schemas[topic].encoding == "jsonschema" and channels[topic].metadata["key"] == session.key(key)
        originals = source[session.key(key)]
        assert len(exported[topic]) == len(originals)
        for m, original in zip(exported[topic], originals):
            value = json.loads(m.data)
            check_json_schema(value, schema)
            timestamp_s, seq, inner = msgpack.unpackb(original.data)
            if key == "@clock":
                assert value == {"timestamp_s": timestamp_s, "seq": seq, "value": inner}
            else:  # the value itself: /demo/Mobile.position, as short as a ROS user's field path
                assert value == (inner if key.startswith("demo/port/") or "trace" in key else {"data": inner})
                assert m.sequence == seq
            assert (m.log_time, m.publish_time) == (original.log_time, original.publish_time)
    assert META_INTERFACE in {m.name for m in metadata}


def test_export_of_a_clocked_recording_puts_each_sample_at_its_own_time(session, tmp_path):
    out = tmp_path / "c.mcap"
    done = run_verb("export", str(session.path), "-o", str(out), "--json")
    assert done.returncode == 0, done.stderr
    stats = json.loads(done.stdout)
    assert stats["time"] == "clock" and stats["messages"] == sum(len(v) for v in read_mcap(session.path)[0].values())
    source, _, _, _ = read_mcap(session.path)
    exported, _, _, _ = read_mcap(out)
    for key, topic in EXPORTED_TOPICS.items():
        stamps = [round(msgpack.unpackb(m.data)[0] * 1e9) for m in source[session.key(key)]]
        assert [m.log_time for m in exported[topic]] == stamps
        assert [m.publish_time for m in exported[topic]] == stamps


def test_plot_writes_a_png(session, tmp_path):
    out = tmp_path / "fig.png"
    done = run_verb("plot", str(session.path), "--fields", "demo/Mobile.position", "demo/Mobile.speed",
                    "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    assert "demo/Mobile.position (" in done.stderr
    listed = run_verb("plot", str(session.path), "--fields", "demo/Mobile.position", "demo/Mobile.speed",
                      "-o", str(tmp_path / "fig.svg"), "--json")
    assert listed.returncode == 0, listed.stderr
    plotted = json.loads(listed.stdout)
    assert [(f["field"], f["unit"], f["kind"]) for f in plotted["fields"]] == [
        ("demo/Mobile.position", "m", "numbers"), ("demo/Mobile.speed", "m/s", "numbers")]  # the demo's schema
    assert all(f["samples"] > 10 for f in plotted["fields"]) and plotted["output"] == str(tmp_path / "fig.svg")
    assert (tmp_path / "fig.svg").read_text().lstrip().startswith("<?xml")
    missing = run_verb("plot", str(session.path), "--fields", "demo/Mobile.nothing", "-o", str(out), "--force")
    assert missing.returncode == 2 and "demo/Mobile has no field 'nothing'" in missing.stderr


# -- pieces ----------------------------------------------------------------------------------------
def test_gap_counter_counts_missing_and_restarts():
    gaps = GapCounter()
    for seq in [7, 8, 10, 13, 1, 2, 4]:  # the first is never a gap; 1 after 13: the writer restarted
        gaps.observe(seq)
    assert gaps.missing == 1 + 2 + 1


def test_classify_key():
    assert classify_key("a/b/demo/port/Mobile").kind is KeyKind.PORT
    info = classify_key("a/b/demo/trace/GotoPosition")
    assert (info.kind, info.ns, info.component, info.name) == (KeyKind.TRACE, "a/b", "demo", "GotoPosition")
    assert classify_key("ns/@clock").kind is KeyKind.CLOCK
    assert classify_key("ns/demo/rq/x").kind is KeyKind.OTHER


def test_sample_stamp_reads_only_the_framing():
    assert sample_stamp(pack_sample(1.5, 3, {"a": [1, 2]})) == (1.5, 3)
    assert sample_stamp(msgpack.packb({"a": 1})) is None
    assert sample_stamp(msgpack.packb(["t", 1, 2])) is None
    assert sample_stamp(b"\xc1") is None


# -- a JSON Schema checker for the keywords genomz emits (refuses any other) ----------------
_KEYWORDS = {"$schema", "title", "description", "default", "type", "properties", "required", "items",
             "prefixItems", "minItems", "maxItems", "enum", "const", "anyOf", "oneOf", "minimum",
             "maximum", "maxLength", "additionalProperties"}
_TYPES = {
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "integer": lambda v: (isinstance(v, int) and not isinstance(v, bool)) or (isinstance(v, float) and v.is_integer()),
    "string": lambda v: isinstance(v, str), "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None, "array": lambda v: isinstance(v, list), "object": lambda v: isinstance(v, dict),
}


def _matches(value, schema) -> bool:
    try:
        check_json_schema(value, schema)
        return True
    except AssertionError:
        return False


def check_json_schema(value, schema: dict, path: str = "$") -> None:
    assert not set(schema) - _KEYWORDS, f"{path}: unsupported keywords {set(schema) - _KEYWORDS}"
    if "type" in schema:
        assert _TYPES[schema["type"]](value), f"{path}: {value!r} is not {schema['type']}"
    if "enum" in schema:
        assert value in schema["enum"], f"{path}: {value!r} not in {schema['enum']}"
    if "const" in schema:
        assert value == schema["const"], f"{path}: {value!r} != {schema['const']!r}"
    if "minimum" in schema:
        assert value >= schema["minimum"], path
    if "maximum" in schema:
        assert value <= schema["maximum"], path
    if "maxLength" in schema:
        assert len(value) <= schema["maxLength"], path
    if "anyOf" in schema:
        assert any(_matches(value, s) for s in schema["anyOf"]), f"{path}: matches none of anyOf"
    if "oneOf" in schema:
        assert sum(_matches(value, s) for s in schema["oneOf"]) == 1, f"{path}: must match exactly one of oneOf"
    if isinstance(value, dict):
        for name in schema.get("required", []):
            assert name in value, f"{path}: {name} missing"
        for name, sub in schema.get("properties", {}).items():
            if name in value:
                check_json_schema(value[name], sub, f"{path}.{name}")
        if schema.get("additionalProperties") is False:
            assert not set(value) - set(schema.get("properties", {})), f"{path}: extra properties"
    if isinstance(value, list):
        assert len(value) >= schema.get("minItems", 0), path
        assert len(value) <= schema.get("maxItems", len(value)), path
        prefix = schema.get("prefixItems", [])
        for i, item in enumerate(value):
            sub = prefix[i] if i < len(prefix) else schema.get("items")
            if sub is not None:
                check_json_schema(item, sub, f"{path}[{i}]")
