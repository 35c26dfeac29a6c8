"""The control context against hostile or clumsy peers: wildcards, malformed and oversized
requests, result ids out of range, a second component of the same name. Components run in their
own processes (``genomz run``); the peer is a raw zenoh session."""

import subprocess
import sys
import threading
import time

import msgpack
import pytest
import zenoh

import genomz
from genomz.runtime import results as results_module
from genomz.runtime.host import ComponentHost
from genomz.runtime.loader import load_component
from genomz.transport import ZenohSettings, request_key, result_key, trace_key
from tests.support import DEMO, ROOT, hosted, skipped_periods, unique_ns, wait_for


def replies(session: zenoh.Session, selector: str, payload: bytes | None = None,
            timeout_s: float = 5.0) -> list[tuple[str, bytes]]:
    """Every reply to one query: (key, payload bytes)."""
    out = []
    for r in session.get(selector, payload=payload, timeout=timeout_s):
        ok = r.ok
        if ok is not None:
            out.append((str(ok.key_expr), ok.payload.to_bytes()))
    return out


def answer(session: zenoh.Session, key: str, payload: bytes | None = None, timeout_s: float = 30.0) -> tuple[dict, int]:
    """The one reply to a query on an exact key, decoded, and its size in bytes."""
    got = replies(session, key, payload, timeout_s)
    assert len(got) == 1, f"{key}: {len(got)} replies"
    return msgpack.unpackb(got[0][1]), len(got[0][1])


def error_of(reply: dict) -> tuple[str, dict]:
    assert reply["status"] == "error", reply
    return reply["exception"]["name"], reply["exception"]["detail"]


@pytest.fixture(scope="module")
def demo():
    with hosted(DEMO, "demo", unique_ns("hostile")) as (client, proxy, proc):
        yield client, proxy, proc


def test_wildcard_queries_run_no_service_and_discovery_still_answers():
    ns = unique_ns("wildcard")
    with hosted(DEMO, "demo", ns) as (client, d, proc):
        d.SetSpeed(speed=0.3)
        s = client.session
        explored = replies(s, f"{ns}/**")  # z_get-style exploration, no payload: kill used to run
        assert f"{ns}/demo/port/Mobile" in {k for k, _ in explored}
        assert not [k for k, _ in explored if "/rq/" in k]
        for selector, inputs in [(f"{ns}/demo/rq/*", {}), (f"{ns}/demo/rq/*", {"speed": 0.9}),
                                 (f"{ns}/demo/rq/*", {"distance": 1.0}), (f"{ns}/*/rq/kill", {}),
                                 (f"{ns}/demo/rq/**", {"position": 2.0}), (f"{ns}/demo/rq/Set$*", {"speed": 0.8}),
                                 (f"{ns}/demo/rq/@result/*", None), (f"{ns}/demo/rq/@result/**", None),
                                 (f"{ns}/demo/rq/@result/1$*", None)]:
            payload = None if inputs is None else msgpack.packb({"input": inputs})
            assert replies(s, selector, payload) == [], selector  # silence: nothing ran
        assert proc.poll() is None
        assert d.GetSpeed() == {"speed": 0.3}
        assert d.MoveDistance(distance=0.0, wait=False).id == 1  # no activity was started before
        assert client.interface("demo").name == "demo"
        assert [k for k, _ in replies(s, f"{ns}/*/@interface")] == [f"{ns}/demo/@interface"]


@pytest.mark.parametrize("rest, name, detail", [
    ("NoSuch", "genomz::unknown_service", {"service": "NoSuch"}),
    ("setspeed", "genomz::unknown_service", {"service": "setspeed", "did_you_mean": "SetSpeed"}),
    ("SetSpedd", "genomz::unknown_service", {"service": "SetSpedd", "did_you_mean": "SetSpeed"}),
    ("SetSpeed/extra", "genomz::bad_key", {"key": "rq/SetSpeed/extra"}),
    ("kill/now", "genomz::bad_key", {"key": "rq/kill/now"}),
    ("@result", "genomz::bad_key", {"key": "rq/@result"}),
    ("@result/1/extra", "genomz::bad_key", {"key": "rq/@result/1/extra"}),
])
def test_a_request_key_that_names_no_service_gets_a_typed_error_and_runs_nothing(demo, rest, name, detail):
    """A raw zenoh client that misspells a key learns why, instead of waiting for a timeout."""
    client, d, proc = demo
    d.SetSpeed(speed=0.3)
    got = answer(client.session, f"{client.ns}/demo/rq/{rest}", msgpack.packb({"input": {"speed": 0.9}}))[0]
    got_name, got_detail = error_of(got)
    assert got_name == name and detail.items() <= got_detail.items(), got_detail
    assert "SetSpeed" in got_detail.get("known", ["SetSpeed"]) and got_detail.get("reason", "x")
    assert proc.poll() is None and d.GetSpeed() == {"speed": 0.3}  # nothing ran
    assert answer(client.session, request_key(client.ns, "demo", "GetSpeed"), msgpack.packb({"input": {}}))[0] == {
        "status": "done", "output": {"speed": 0.3}}  # a service's own key: one reply, its own


def test_a_request_must_be_a_map_with_its_input_map_an_empty_payload_is_none(demo):
    client, d, proc = demo
    s = client.session
    for service, payload in [("kill", None), ("kill", b""), ("GetSpeed", None), ("kill", msgpack.packb({})),
                             ("kill", msgpack.packb({"input": {}, "extra": 1})), ("kill", msgpack.packb(None))]:
        name, detail = error_of(answer(s, request_key(client.ns, "demo", service), payload)[0])
        assert name == "genomz::bad_input" and "a request is a map {input: {...}}" in detail["reason"]
    assert proc.poll() is None
    assert set(d.GetSpeed()) == {"speed"}  # the client sends {input: {}} for a service without inputs


def test_error_details_quote_only_an_excerpt_of_a_refused_value(demo):
    client, d, _ = demo
    key = request_key(client.ns, "demo", "SetSpeed")
    for inputs, field in [({"speed": "x" * 300_000}, "speed"), ({"k" * 300_000: 1.0}, None),
                          ({"speed": [[1.5] * 1000] * 50}, "speed")]:
        reply, size_bytes = answer(client.session, key, msgpack.packb({"input": inputs}))
        name, detail = error_of(reply)
        assert name == "genomz::bad_input" and size_bytes < 400, (size_bytes, detail)
        assert detail["field"] == field if field else len(detail["field"]) <= 80
    name, detail = error_of(answer(client.session, key, b"\x92" + b"\xa5hello" * 100_000)[0])
    assert name == "genomz::bad_input" and len(detail["reason"]) <= 80


def test_a_request_over_the_bound_is_refused_by_its_size():
    ns = unique_ns("too_large")
    with hosted(DEMO, "demo", ns, "--max-payload-bytes", "4096") as (client, d, _):
        key = request_key(ns, "demo", "SetSpeed")
        big = msgpack.packb({"input": {"speed": 0.5, "pad": "x" * 5000}})
        reply, size_bytes = answer(client.session, key, big)
        assert error_of(reply) == ("genomz::too_large", {"size_bytes": len(big), "max_bytes": 4096})
        assert size_bytes < 200
        under = msgpack.packb({"input": {"speed": 0.5, "pad": "x" * 4000}})
        assert error_of(answer(client.session, key, under)[0])[1]["field"] == "pad"  # decoded, then refused
        assert d.GetSpeed() == {"speed": 0.1}
    r = subprocess.run([sys.executable, "-m", "genomz.cli", "run", DEMO, "--ns", ns, "--max-payload-bytes", "0"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--max-payload-bytes: expected a positive integer, got '0'" in r.stderr


def test_a_50_mb_request_neither_stalls_the_task_nor_comes_back_whole(demo):
    client, d, _ = demo
    payload = msgpack.packb({"input": {"speed": "x" * 50_000_000}})
    before = skipped_periods(d, "motion")
    reply, size_bytes = answer(client.session, request_key(client.ns, "demo", "SetSpeed"), payload, 60)
    after = skipped_periods(d, "motion")
    assert error_of(reply) == ("genomz::too_large", {"size_bytes": len(payload), "max_bytes": 1 << 20})
    assert size_bytes < 200
    assert after - before <= 20, after - before  # decoding it skipped ~100 periods of 10 ms


def shared_memory_mapped(pid: int) -> list[str]:
    """The shared-memory files (``/dev/shm``) process ``pid`` maps."""
    with open(f"/proc/{pid}/maps") as maps:
        return sorted({line.split()[-1] for line in maps if " /dev/shm/" in line})


def test_a_peer_s_large_requests_leave_none_of_its_shared_memory_mapped_in_the_component():
    """Requests over 3 kB from a peer that offers zenoh's shared memory: with it, the component
    would map a 16 MiB segment per such peer and keep it (four flooding peers: 69 MB)."""
    ns = unique_ns("shm")
    with hosted(DEMO, "demo", ns) as (_, d, proc):
        config = ZenohSettings().to_config()
        config.insert_json5("transport/shared_memory/enabled", "true")
        peer = zenoh.open(config)
        try:
            key = request_key(ns, "demo", "SetSpeed")
            assert wait_for(lambda: len(replies(peer, key, msgpack.packb({"input": {"speed": 0.2}}))) == 1, 15)
            for size in (4096, 100_000, 500_000):
                big = msgpack.packb({"input": {"speed": "x" * size}})
                assert error_of(answer(peer, key, big)[0])[0] == "genomz::bad_input"
        finally:
            peer.close()
        assert d.GetSpeed() == {"speed": 0.2}
        assert shared_memory_mapped(proc.pid) == []


def test_the_trace_of_a_refused_request_is_bounded(demo):
    client, d, _ = demo
    traced: list[bytes] = []
    sub = client.session.declare_subscriber(trace_key(client.ns, "demo", "SetSpeed"),
                                            lambda s: traced.append(s.payload.to_bytes()))
    try:
        key = request_key(client.ns, "demo", "SetSpeed")
        refused = msgpack.packb({"input": {"speed": -1.0}})
        assert wait_for(lambda: answer(client.session, key, refused) and traced, 10)  # the host heard of us
        payload = msgpack.packb({"input": {"speed": "x" * 2_000_000}})
        assert error_of(answer(client.session, key, payload)[0])[0] == "genomz::too_large"
        shown = {"event": "request", "input": {"size_bytes": len(payload)}}
        assert wait_for(lambda: any(msgpack.unpackb(t)[2] == shown for t in list(traced)), 10)
        assert max(map(len, traced)) < 400
    finally:
        sub.undeclare()


def test_result_ids_out_of_range_get_a_typed_error_never_silence(demo):
    client, d, _ = demo
    s = client.session
    for rq_id in ["1" * 30, "12.5", "abc", "0x10", "9223372036854775808"]:
        name, detail = error_of(answer(s, result_key(client.ns, "demo", rq_id))[0])
        assert name == "genomz::bad_input" and detail["field"] == "id", rq_id
    for rq_id in ["-3", "0", "999999"]:
        name, detail = error_of(answer(s, result_key(client.ns, "demo", rq_id))[0])
        assert name == "genomz::unknown_activity" and detail["evicted"] is False, rq_id
        assert detail["reason"].startswith("never given")
    rq = d.MoveDistance(distance=0.5, wait=False)
    try:
        for wait in ["inf", "nan", "-1", "1e9", "soon"]:
            started = time.monotonic()
            name, detail = error_of(answer(s, f"{result_key(client.ns, 'demo', rq.id)}?wait={wait}")[0])
            assert name == "genomz::bad_input" and detail["field"] == "wait" and time.monotonic() - started < 10
    finally:
        rq.abort()


def test_results_are_kept_beyond_a_thousand_activities(demo):
    client, d, _ = demo
    first = d.MoveDistance(distance=0.0, wait=False)
    first.wait(timeout=10)
    for _ in range(1100):  # each interrupts the one before: they end within a period or two
        d.MoveDistance(distance=0.0, wait=False)
    time.sleep(1.5)  # results are pruned every 0.5 s
    assert d.request(first.id).poll()["status"] == "done"


@pytest.fixture
def local_demo():
    """The demo hosted in this process, so that a test may shrink the host's bounds."""
    ns = unique_ns("local")
    host = ComponentHost(load_component(DEMO, ROOT), ns=ns, log=lambda _: None).start()
    client = genomz.connect(ns=ns)
    try:
        yield client, client.component("demo", timeout=15)
    finally:
        client.close()
        host.shutdown()


def test_results_are_evicted_oldest_first_by_count_and_age_and_say_so(local_demo, monkeypatch):
    monkeypatch.setattr(results_module, "MAX_RESULTS", 3)
    monkeypatch.setattr(results_module, "RESULT_RETENTION_S", 3.0)
    _, d = local_demo
    finished = [d.MoveDistance(distance=0.0).id for _ in range(5)]
    for rq_id in finished[:2]:
        assert error_of(d.request(rq_id).poll()) == ("genomz::unknown_activity", {
            "id": rq_id, "evicted": True, "reason": "evicted (results are kept 3 s, at most 3)"})
    assert [d.request(rq_id).poll()["status"] for rq_id in finished[2:]] == ["done"] * 3
    assert error_of(d.request(finished[-1] + 1).poll())[1] == {
        "id": finished[-1] + 1, "evicted": False, "reason": f"never given (ids go from 1 to {finished[-1]} so far)"}
    assert wait_for(lambda: d.request(finished[-1]).poll()["status"] == "error", 15)  # evicted by age


def test_held_result_queries_are_bounded_those_beyond_are_answered_at_once(local_demo, monkeypatch):
    monkeypatch.setattr(results_module, "MAX_HELD_RESULT_QUERIES", 3)
    client, d = local_demo
    d.SetSpeed(speed=0.1)
    rq = d.MoveDistance(distance=5.0, wait=False)
    answered: list[dict] = []
    try:
        def ask() -> None:
            for r in client.session.get(f"{rq._key()}?wait=30", timeout=60):
                if r.ok is not None:
                    answered.append(msgpack.unpackb(r.ok.payload.to_bytes()))
        threads = [threading.Thread(target=ask) for _ in range(6)]
        for t in threads:
            t.start()
        assert wait_for(lambda: len(answered) == 3, 20), answered
        assert {a["status"] for a in answered} <= {"sent", "running"}
        rq.abort()
        for t in threads:
            t.join(60)
        assert len(answered) == 6 and answered[-1]["exception"]["name"] == "genomz::interrupted"
    finally:
        rq.abort()


def test_a_second_run_of_a_live_name_is_refused_and_the_first_goes_on(demo):
    client, d, proc = demo
    try:
        r = subprocess.run([sys.executable, "-m", "genomz.cli", "run", DEMO, "--ns", client.ns],
                           cwd=ROOT, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("the second genomz run was accepted")
    assert r.returncode == 1
    assert f"a component 'demo' is already alive in namespace '{client.ns}'" in r.stderr and "--ns" in r.stderr
    assert proc.poll() is None and d.GetSpeed() is not None
