"""The runtime hosting real components in their own processes, driven by the client."""

import math
import signal
import subprocess
import sys
import threading
import time

import msgpack
import pytest

import genomz
from genomz.transport import request_key
from tests.support import DEMO, PROBE, ROOT, hosted, unique_ns


@pytest.fixture(scope="module")
def demo():
    ns = unique_ns("host_demo")
    with hosted(DEMO, "demo", ns) as (client, proxy, proc):
        yield client, proxy


@pytest.fixture(scope="module")
def probe():
    ns = unique_ns("host_probe")
    with hosted(PROBE, "probe", ns) as (client, proxy, proc):
        yield client, proxy


def test_attribute_set_get_and_refused_validate_leaves_ids_unchanged(demo):
    _, d = demo
    assert d.SetSpeed(speed=0.4) is None
    assert d.GetSpeed() == {"speed": 0.4}
    with pytest.raises(genomz.RemoteError) as e:
        d.SetSpeed(speed=1.5)
    assert e.value.name == "demo::bad_speed" and e.value.detail == {"speed": 1.5}
    assert d.GetSpeed() == {"speed": 0.4}


def test_function_and_activity_two_phase_reply(demo):
    _, d = demo
    d.SetSpeed(speed=1.0)
    rq = d.GotoPosition(position=0.5, wait=False)
    assert isinstance(rq.id, int) and rq.status in ("sent", "running")
    assert rq.wait(timeout=10) == {"position": 0.5}
    assert rq.status == "done"
    sample = d.port("Mobile").read()
    assert sample.value == {"position": 0.5, "speed": 0.0} and sample.seq > 0 and sample.timestamp > 0
    assert d.Stop() is None


def test_activity_interrupted_by_another(demo):
    _, d = demo
    d.SetSpeed(speed=0.1)
    first = d.MoveDistance(distance=5.0, wait=False)
    time.sleep(0.1)
    second = d.GotoPosition(position=0.0, wait=False)
    with pytest.raises(genomz.Interrupted) as e:
        first.wait(timeout=5)
    assert e.value.name == "genomz::interrupted" and e.value.detail == {"by": "GotoPosition"}
    assert second.wait(timeout=10) == {"position": 0.0}


def test_function_interrupts_and_abort_by_id(demo):
    _, d = demo
    d.SetSpeed(speed=0.1)
    rq = d.MoveDistance(distance=3.0, wait=False)
    time.sleep(0.05)
    d.Stop()
    with pytest.raises(genomz.Interrupted, match="Stop"):
        rq.wait(timeout=5)
    rq = d.MoveDistance(distance=-3.0, wait=False)
    time.sleep(0.05)
    rq.abort()
    with pytest.raises(genomz.Interrupted) as e:
        rq.wait(timeout=5)
    assert e.value.detail == {"by": "abort_activity"}
    moving = d.port("Mobile").read().value
    time.sleep(0.1)
    assert d.port("Mobile").read().value == moving  # stopped where it was (stop codel ran)
    with pytest.raises(genomz.RemoteError) as e:
        d.abort(99999)
    assert e.value.name == "genomz::unknown_activity"


def test_declared_exception_from_an_activity(demo):
    _, d = demo
    with pytest.raises(genomz.RemoteError) as e:
        d.GotoPosition(position=-11.0)
    assert e.value.name == "demo::out_of_range" and e.value.detail == {"position": -11.0}


def test_activity_survives_its_client_and_result_is_fetched_by_id(demo):
    client, d = demo
    d.SetSpeed(speed=1.0)
    start = d.port("Mobile").read().value["position"]
    script = (f"import genomz\nwith genomz.connect(ns={client.ns!r}) as g:\n"
              f"    print(g.component('demo').MoveDistance(distance=0.3, wait=False).id)\n")
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=30)
    rq_id = int(out.stdout.strip())
    assert d.request(rq_id).wait(timeout=10) == {"position": pytest.approx(start + 0.3)}
    assert d.request(rq_id).status == "done"


def test_bad_input_of_every_kind_gets_a_typed_error_and_state_is_intact(demo):
    client, d = demo
    d.SetSpeed(speed=0.7)
    cases = [
        (dict(speed="fast"), "speed", "expected a number"),
        (dict(), "speed", "missing"),
        (dict(speed=0.5, extra=1), "extra", "unknown field"),
        (dict(speed=math.nan), "speed", "finite"),
    ]
    for inputs, field, reason in cases:
        with pytest.raises(genomz.BadInput) as e:
            d.call("SetSpeed", **inputs)
        assert e.value.detail["field"] == field and reason in e.value.detail["reason"]
    key = request_key(client.ns, "demo", "SetSpeed")
    for garbage in (b"\xc1\xc1\xc1", msgpack.packb([1, 2]), msgpack.packb({"input": 3})):
        reply = next(r for r in client.session.get(key, payload=garbage, timeout=5) if r.ok)
        body = msgpack.unpackb(reply.ok.payload.to_bytes())
        assert body["exception"]["name"] == "genomz::bad_input"
    with pytest.raises(genomz.RemoteError) as e:
        d.call("Fly")
    assert e.value.name == "genomz::unknown_service" and "SetSpeed" in e.value.detail["known"]
    assert d.GetSpeed() == {"speed": 0.7}
    assert d.GotoPosition(position=0.0) is not None  # still serving


def test_codel_error_ends_the_activity_and_the_component_carries_on(probe):
    _, p = probe
    with pytest.raises(genomz.RemoteError) as e:
        p.Fail()
    assert e.value.name == "genomz::codel_error" and "ZeroDivisionError" in e.value.detail["what"]
    assert p.Echo(x=2.5) == {"x": 2.5}


def test_pause_advances_exactly_one_state_per_period(probe):
    _, p = probe
    counter = p.Counter(wait=False)
    time.sleep(0.05)
    counts = p.Steps(n=30, wait=False).wait(timeout=10)["counts"]
    counter.abort()
    diffs = {b - a for a, b in zip(counts, counts[1:])}
    assert len(counts) == 31 and diffs == {1}, counts


def test_overrun_is_counted_and_missed_periods_skipped(probe):
    _, p = probe

    def fast_task():
        return next(t for t in p.port("genom_state").read().value["tasks"] if t["name"] == "fast")

    time.sleep(0.6)
    before = fast_task()
    p.Overrun(sleep_s=0.25).wait(timeout=5)  # 25 periods of 10 ms in one cycle
    time.sleep(0.6)  # the state port is published every 0.5 s
    after = fast_task()
    # the long cycle is one overrun and skips the 24-25 deadlines it missed, with no burst of
    # catch-up cycles; a loaded machine may add a few overruns of its own, never dozens
    assert 1 <= after["overruns"] - before["overruns"] <= 5
    assert 24 <= after["skipped"] - before["skipped"] <= 35
    assert after["max_s"] >= 0.25


def test_attribute_validate_and_in_out_ports_and_never_written(probe):
    _, p = probe
    with pytest.raises(genomz.RemoteError, match="bad_label"):
        p.SetLabel(label="forbidden")
    assert p.GetLabel() == {"label": "initial"}
    assert p.port("Never").read(timeout=0.5) is None
    assert p.Read() == {"written": False, "x": None}
    p.Write(x=1.25)
    p.connect_port(local="In", remote="probe/Out")
    assert p.Read() == {"written": True, "x": 1.25}  # late joiner got the last value at once
    p.Write(x=-3.0)
    time.sleep(0.1)
    assert p.Read() == {"written": True, "x": -3.0}
    with pytest.raises(genomz.BadInput):
        p.connect_port(local="Out", remote="probe/Out")


def test_twenty_concurrent_clients_fifty_calls_each(probe):
    ns = probe[0].ns
    errors: list[str] = []

    def client_loop(k: int) -> None:
        with genomz.connect(ns=ns) as g:
            p = g.component("probe", timeout=10)
            for i in range(50):
                x = k * 1000.0 + i
                got = p.Echo(x=x)
                if got != {"x": x}:
                    errors.append(f"client {k} call {i}: {got}")

    threads = [threading.Thread(target=client_loop, args=(k,)) for k in range(20)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors and not any(t.is_alive() for t in threads)


def test_kill_runs_stop_codels_and_exits(tmp_path):
    ns = unique_ns("host_kill")
    marker = tmp_path / "stopped"
    with hosted(PROBE, "probe", ns) as (client, p, proc):
        p.SetMarker(marker_path=str(marker))
        p.Forever(wait=False)  # an activity running at kill time is interrupted, then stop codels run
        p.kill()
        assert proc.wait(10) == 0
        assert marker.read_text() == "stopped"
        assert client.components() == []


def test_ctrl_c_stops_a_hosted_component_cleanly(tmp_path):
    ns = unique_ns("host_sigint")
    marker = tmp_path / "stopped"
    with hosted(PROBE, "probe", ns) as (client, p, proc):
        p.SetMarker(marker_path=str(marker))
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10) == 0
        assert marker.read_text() == "stopped"


def test_no_component_says_so_plainly():
    with genomz.connect(ns=unique_ns("nobody")) as g:
        with pytest.raises(genomz.NoAnswer, match=r"no component 'x' in namespace '.*' \(not running, or access denied\)"):
            g.component("x", timeout=0.5)
