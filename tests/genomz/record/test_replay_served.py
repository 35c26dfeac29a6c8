"""A replay the tools can see: ``genomz list``, ``doc``, ``echo``, ``hz`` on a replayed recording
as on a live system; filters in ``comp/port`` form for replay and record, and every filter (or
offset) that selects nothing refused with exit 2; the recording verbs' ``--json``.

The recording comes from the demo component hosted in its own process and recorded by the
project's recorder; replays, records and the tools all run as ``genomz`` subprocesses.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Metadata

import genomz
from genomz.procs import stop_processes
from genomz.record.filters import record_filter
from genomz.record.layout import META_INTERFACE
from genomz.record.served import recorded_interfaces
from genomz.record.tap import Tap
from genomz.record.writer import Recorder, SessionWriter
from genomz.transport import interface_key, pack_sample, request_key, unpack_sample
from genomz.types import decode
from tests.genomz.record.test_record import Collector, genomz_cmd, run_verb
from tests.support import DEMO, ROOT, hosted, unique_ns, wait_for

SPEED_M_S = 0.5
MOTION_M = 1.0
RECORDED_HZ = 100.0
"""The demo's motion task writes Mobile at this rate."""
START_TIMEOUT_S = 30.0


@dataclass
class Recording:
    path: Path
    ns: str
    interface_text: bytes
    """What the live demo answered to its interface query."""
    mobile_values: list[dict]


def mcap_messages(path: Path) -> dict[str, list]:
    with open(path, "rb") as f:
        messages: dict[str, list] = {}
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            messages.setdefault(channel.topic, []).append(message)
    return messages


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Recording:
    ns = unique_ns("rsv_src")
    path = tmp_path_factory.mktemp("served") / "demo.mcap"
    with hosted(DEMO, "demo", ns) as (client, demo, _):
        with Recorder(path, ns=ns, session=client.session):
            time.sleep(0.3)
            demo.SetSpeed(speed=SPEED_M_S)
            demo.GotoPosition(position=MOTION_M, timeout=10)
            time.sleep(0.3)
        reply = next(iter(client.session.get(interface_key(ns, "demo"), timeout=5)))
        interface_text = reply.ok.payload.to_bytes()
    mobile = [unpack_sample(m.data)[2] for m in mcap_messages(path)[f"{ns}/demo/port/Mobile"]]
    return Recording(path, ns, interface_text, mobile)


def interrupt(proc: subprocess.Popen) -> tuple[int, str, str]:
    """Ctrl-C, then its exit code and what it printed (killed if it lingers)."""
    try:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
    finally:
        stop_processes([proc], [(signal.SIGKILL, 5)])
    return proc.returncode, out or "", err or ""


class ReplayProcess:
    """``genomz replay`` in its own process, started once it said what it serves."""

    def __init__(self, path: Path, ns: str, *args: str):
        self.proc = subprocess.Popen(genomz_cmd("replay", str(path), "--ns", ns, *args), cwd=ROOT,
                                     stderr=subprocess.PIPE, text=True)
        self.started = self.proc.stderr.readline()
        assert "serving" in self.started, self.started + self.proc.stderr.read()

    def interrupt(self) -> tuple[int, str]:
        code, _, err = interrupt(self.proc)
        return code, err

    def cleanup(self) -> None:
        stop_processes([self.proc], [(signal.SIGKILL, 5)])


@pytest.fixture(scope="module")
def replaying(recording) -> str:
    """The recording replayed in a loop into a namespace of its own, for the whole module."""
    ns = unique_ns("rsv_replay")
    replay = ReplayProcess(recording.path, ns, "--loop")
    try:
        yield ns
        code, err = replay.interrupt()
        assert code == 0, err
    finally:
        replay.cleanup()


def tool(ns: str, *args: str, timeout_s: float = 30) -> subprocess.CompletedProcess:
    return run_verb("--ns", ns, *args, timeout_s=timeout_s)


# -- the tools on a replay ----------------------------------------------------------------------
def test_list_shows_the_recorded_component_with_exactly_its_recorded_interface(recording, replaying):
    done = tool(replaying, "list")
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("demo") and "Mobile" in done.stdout
    as_json = tool(replaying, "list", "--json")
    assert as_json.returncode == 0, as_json.stderr
    assert json.loads(as_json.stdout) == [json.loads(recording.interface_text)]
    with genomz.connect(ns=replaying) as client:
        client.wait_alive("demo", timeout=10)  # a fresh session learns of the others after a while
        reply = next(iter(client.session.get(interface_key(replaying, "demo"), timeout=5)))
        assert reply.ok.payload.to_bytes() == recording.interface_text  # byte for byte


def test_doc_describes_the_recorded_component(replaying):
    done = tool(replaying, "doc", "demo")
    assert done.returncode == 0, done.stderr
    assert "GotoPosition" in done.stdout and "Mobile" in done.stdout


def test_echo_shows_recorded_values_at_once(recording, replaying):
    done = tool(replaying, "echo", "demo/Mobile", "--count", "3", "--json")
    assert done.returncode == 0, done.stderr
    values = [json.loads(line) for line in done.stdout.splitlines()]
    assert len(values) == 3 and all(v in recording.mobile_values for v in values)
    assert "never written" not in done.stderr  # a late joiner got the last value at once


def test_a_late_joiner_reads_the_last_replayed_sample(recording, replaying):
    with genomz.connect(ns=replaying) as client:
        sample = client.component("demo", timeout=10).port("Mobile").read(timeout=5)
    assert sample is not None and sample.value in recording.mobile_values


def test_hz_measures_the_recorded_rate_at_the_replay_rate(recording):
    # a replay of its own, joined during its first motion: hz counts from the first sample newer
    # than the last it read, and a loop starts the recorded sequence numbers again
    ns, rate = unique_ns("rsv_hz"), 0.5
    replay = ReplayProcess(recording.path, ns, "--loop", "--rate", str(rate))
    try:
        done = tool(ns, "hz", "demo/Mobile", "--duration", "2")
    finally:
        replay.cleanup()
    assert done.returncode == 0, done.stderr
    rate_hz = float(done.stdout.splitlines()[-1].split(": ")[1].split(" Hz")[0])
    assert RECORDED_HZ * rate / 3 < rate_hz < RECORDED_HZ * rate * 3, done.stdout  # a replay, not a flood


def test_a_service_of_a_replay_answers_that_it_is_a_replay(recording, replaying):
    done = tool(replaying, "call", "demo.GetSpeed")
    assert done.returncode == 1
    assert "genomz::replay" in done.stderr and f"this is a replay of {recording.path}" in done.stderr
    with genomz.connect(ns=replaying) as client:  # a wildcard is not a request: silence, as from the host
        client.wait_alive("demo", timeout=10)
        exact = list(client.session.get(request_key(replaying, "demo", "GetSpeed"), timeout=5))
        wildcard = list(client.session.get(request_key(replaying, "demo", "*"), timeout=1))
    assert [decode(r.ok.payload.to_bytes())["exception"]["name"] for r in exact] == ["genomz::replay"]
    assert wildcard == []


def test_a_replay_refuses_a_namespace_where_its_component_is_alive(recording, replaying):
    listened = Collector()
    with genomz.connect(ns=replaying) as client:
        subs = listened.subscribe(client.session, replaying)
        done = run_verb("replay", str(recording.path), "--ns", replaying)
        for s in subs:
            s.undeclare()
    assert done.returncode == 2
    assert f"{replaying}/demo is alive" in done.stderr and "another --ns" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_a_stopped_replay_withdraws_its_component(recording):
    ns = unique_ns("rsv_stop")
    replay = ReplayProcess(recording.path, ns, "--loop")
    try:
        with genomz.connect(ns=ns) as client:
            assert wait_for(lambda: client.components() == ["demo"], 10)
            code, err = replay.interrupt()
            assert code == 0, err
            assert wait_for(lambda: client.components(timeout_s=0.2) == [], 10)
            assert list(client.session.get(interface_key(ns, "demo"), timeout=0.5)) == []
    finally:
        replay.cleanup()


# -- replay filters ---------------------------------------------------------------------------------
def replayed_keys(path: Path, *args: str) -> tuple[set[str], str, subprocess.CompletedProcess]:
    ns = unique_ns("rsv_keys")
    listened = Collector()
    with genomz.connect(ns=ns) as client:
        subs = listened.subscribe(client.session, ns)
        done = run_verb("replay", str(path), "--ns", ns, "--rate", "8", *args)
        time.sleep(0.2)
        for s in subs:
            s.undeclare()
    return {m.key for m in listened.messages}, ns, done


@pytest.mark.parametrize("form", ["demo/Mobile", "*/Mobile", "demo/port/Mobile", "{ns}/demo/port/Mobile"])
def test_replay_topics_take_comp_port_and_the_older_key_forms(recording, form):
    keys, ns, done = replayed_keys(recording.path, "--topics", form.format(ns=recording.ns))
    assert done.returncode == 0, done.stderr
    assert keys == {f"{ns}/demo/port/Mobile"}


def test_replay_topics_comp_star_is_every_port_of_the_component(recording):
    keys, ns, done = replayed_keys(recording.path, "--topics", "demo/*")
    assert done.returncode == 0, done.stderr
    assert keys == {f"{ns}/demo/port/Mobile", f"{ns}/demo/port/genom_state"}


@pytest.mark.parametrize("args, says", [
    (["--topics", "demo/Mobil"], "--topics demo/Mobil: matches no channel of the recording (did you mean demo/Mobile?)"),
    (["--topics", "demo/Mobile", "other/*"], "--topics other/*: matches no channel of the recording"),
    (["--topics", "@clock"], "--topics @clock: matches no channel of the recording"),
    (["--start-offset", "100"], "--start-offset 100 s: past the end (the recording lasts "),
    (["--start-offset", "-1"], "--start-offset -1: must be >= 0"),
])
def test_a_replay_that_would_select_nothing_is_refused_before_publishing(recording, args, says):
    keys, _, done = replayed_keys(recording.path, *args)
    assert done.returncode == 2
    assert says in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert keys == set()


# -- record filters -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def live_demo():
    """The demo moving (writing Mobile) for the whole module."""
    ns = unique_ns("rsv_live")
    with hosted(DEMO, "demo", ns) as (client, demo, _):
        demo.SetSpeed(speed=0.1)
        demo.GotoPosition(position=10.0, wait=False)
        yield ns


def record_for_a_while(ns: str, output: Path, *args: str) -> tuple[int, str, str]:
    """``genomz record`` of ``args`` in ``ns`` for a second, then Ctrl-C."""
    proc = subprocess.Popen(genomz_cmd("--ns", ns, "record", "-o", str(output), *args), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(lambda: output.exists() or proc.poll() is not None, START_TIMEOUT_S)
        time.sleep(1.0)
    finally:
        code, out, err = interrupt(proc)
    return code, out, err


@pytest.mark.parametrize("form", ["demo/Mobile", "*/Mobile", "demo/port/Mobile", "{ns}/demo/port/Mobile"])
def test_record_takes_comp_port_and_the_older_key_forms_and_says_what_it_recorded_as_json(live_demo, tmp_path, form):
    out = tmp_path / "m.mcap"
    code, stdout, err = record_for_a_while(live_demo, out, form.format(ns=live_demo), "--json")
    assert code == 0, err
    stats = json.loads(stdout)
    in_file = {topic: len(ms) for topic, ms in mcap_messages(out).items()}
    assert stats["channels"] == in_file and set(in_file) == {f"{live_demo}/demo/port/Mobile"}
    assert stats["messages"] == in_file[f"{live_demo}/demo/port/Mobile"] > 0 and stats["output"] == str(out)
    assert err == ""  # --json: nothing but errors on stderr


@pytest.mark.parametrize("filter_, says", [
    ("demo/Mobil", "demo/Mobil: demo has no out port 'Mobil' (did you mean demo/Mobile?)"),
    ("*/Mobil", "*/Mobil: no live component has an out port 'Mobil' (did you mean */Mobile?)"),
    ("demo/trace/GotoPositon", "demo has no service 'GotoPositon' (did you mean demo/GotoPosition?)"),
    ("nodemo/Mobile", "nodemo/Mobile: no component 'nodemo' alive in namespace"),
    ("demo//Mobile", "demo//Mobile: not a filter"),
])
def test_a_record_filter_that_selects_nothing_is_refused_and_writes_nothing(live_demo, tmp_path, filter_, says):
    out = tmp_path / "none.mcap"
    done = run_verb("--ns", live_demo, "record", "-o", str(out), "demo/Mobile", filter_)
    assert done.returncode == 2
    assert says in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not out.exists()


def test_record_wait_records_a_component_not_alive_yet(tmp_path):
    ns = unique_ns("rsv_wait")
    out = tmp_path / "w.mcap"
    proc = subprocess.Popen(genomz_cmd("--ns", ns, "record", "-o", str(out), "demo/Mobile", "--wait"), cwd=ROOT,
                            stderr=subprocess.PIPE, text=True)
    try:
        note = proc.stderr.readline()
        assert "demo/Mobile: no component 'demo' alive yet" in note and "recorded once it starts" in note
        assert proc.stderr.readline().startswith(f"recording {ns}/demo/port/Mobile into")
        with hosted(DEMO, "demo", ns) as (client, demo, _):
            demo.SetSpeed(speed=SPEED_M_S)
            demo.GotoPosition(position=MOTION_M, timeout=10)
    finally:
        code, _, err = interrupt(proc)
    assert code == 0, err
    assert set(mcap_messages(out)) == {f"{ns}/demo/port/Mobile"}


# -- --json of replay, info and merge --------------------------------------------------------------------
def test_replay_json_is_its_final_statistics(recording):
    ns = unique_ns("rsv_json")
    done = run_verb("replay", str(recording.path), "--ns", ns, "--rate", "8", "--topics", "demo/Mobile", "--json")
    assert done.returncode == 0, done.stderr
    stats = json.loads(done.stdout)
    assert stats["published"] == len(recording.mobile_values) and stats["ns"] == ns
    assert stats["requests"] == 0 and stats["damage"] is None and stats["loops"] == 1
    assert 0 <= stats["lateness_p50_ms"] <= stats["lateness_p99_ms"]
    assert done.stderr == ""


def test_info_shows_no_rate_from_fewer_than_3_messages(tmp_path):
    path = tmp_path / "few.mcap"
    writer = SessionWriter(path, "t", ["t/**"])
    for seq, key in enumerate(["t/a/port/Two", "t/a/port/Two", "t/b/port/Three", "t/b/port/Three",
                               "t/b/port/Three"], start=1):
        writer.write(key, pack_sample(seq * 0.01, seq, {"x": seq}), 1_000_000_000 + seq * 15_000)
    writer.finish()
    done = run_verb("info", str(path), "--json")
    assert done.returncode == 0, done.stderr
    rates = {c["topic"]: c["rate_hz"] for c in json.loads(done.stdout)["channels"]}
    assert rates["t/a/port/Two"] is None and rates["t/b/port/Three"] == pytest.approx(2e9 / 30_000)
    rows = {line.split()[0]: line.split() for line in run_verb("info", str(path)).stdout.splitlines()
            if line.strip().startswith("t/")}
    assert rows["t/a/port/Two"][2] == "-" and rows["t/b/port/Three"][2] == f"{2e9 / 30_000:.1f}"


def test_merge_json_is_what_it_merged(tmp_path):
    for name, count in (("a", 3), ("b", 5)):
        tap = Tap(tmp_path / f"{name}.tap")
        for seq in range(1, count + 1):
            tap.sample(f"t/{name}/port/P", pack_sample(seq * 0.01, seq, {"x": seq}))
        tap.close()
    done = run_verb("merge", str(tmp_path), "-o", str(tmp_path / "m.mcap"), "--json")
    assert done.returncode == 0, done.stderr
    stats = json.loads(done.stdout)
    assert stats["messages"] == 8 and stats["channels"] == {"t/a/port/P": 3, "t/b/port/P": 5}
    assert stats["output"] == str(tmp_path / "m.mcap") and stats["damage"] == [] and len(stats["taps"]) == 2
    assert {t: len(ms) for t, ms in mcap_messages(tmp_path / "m.mcap").items()} == stats["channels"]


# -- pieces -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, key_expr, named", [
    ("demo/Mobile", "ns/demo/port/Mobile", ("demo", "Mobile")),
    ("*/Mobile", "ns/*/port/Mobile", ("*", "Mobile")),
    ("demo/Mob*", "ns/demo/port/Mob$*", ("demo", "Mob*")),
    ("demo/port/Mobile", "ns/demo/port/Mobile", ("demo", "Mobile")),
    ("demo/trace/Stop", "ns/demo/trace/Stop", ("demo", "Stop")),
    ("ns/demo/port/Mobile", "ns/demo/port/Mobile", None),
    ("ns/**", "ns/**", None),
    ("other/@clock", "other/@clock", None),
])
def test_record_filters_become_key_expressions_of_the_namespace(text, key_expr, named):
    f = record_filter(text, "ns")
    assert f.key_expr == key_expr
    assert (None if f.component is None else (f.component, f.member)) == named


def test_hostile_interface_records_are_not_served():
    good = {"name": "demo", "ports": [], "services": [{"name": "Stop", "inputs": {"type": "object"}}]}
    hostile = dict(good, name="hostile", services=[{"name": "a/*", "inputs": {}}])
    records = [
        Metadata(META_INTERFACE, {"ns": "t", "component": "demo", "interface": json.dumps(good)}),
        Metadata(META_INTERFACE, {"ns": "t", "component": "hostile", "interface": json.dumps(hostile)}),
        Metadata(META_INTERFACE, {"ns": "t", "component": "bad", "interface": "{not json"}),
        Metadata(META_INTERFACE, {"ns": "t", "component": "list", "interface": "[1, 2]"}),
        Metadata(META_INTERFACE, {"ns": "t", "component": "a/*", "interface": json.dumps({"name": "a/*", "services": []})}),
        Metadata(META_INTERFACE, {"ns": "t/**", "component": "x", "interface": json.dumps({"name": "x", "services": []})}),
        Metadata(META_INTERFACE, {"ns": "t", "component": "other", "interface": json.dumps({"name": "liar", "services": []})}),
    ]
    served = recorded_interfaces(records)
    assert [(i.ns, i.component, i.services) for i in served] == [("t", "demo", ("Stop",))]
    assert json.loads(served[0].text) == good
