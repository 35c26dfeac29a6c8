"""Property-based fuzzing of the request decoder against a live demo component (its own process):
every generated payload sent to a real service key, or every generated id on the result key,
gets exactly one reply, valid or a typed error, never silence and never ``genomz::internal``;
afterwards the component still answers, its speed is what the accepted requests set, and its
10 ms task kept its period."""

from __future__ import annotations

import math
import time

import msgpack
import pytest
import zenoh
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from genomz.runtime.loader import load_component
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES, request_key, result_key
from tests.support import DEMO, ROOT, hosted, task_stats, unique_ns

SERVICES = [s.name for s in load_component(DEMO, ROOT).services if s.name != "kill"]
"""The demo's services, kill aside: a well-formed kill request would rightly end the component."""
TYPED_ERRORS = {"genomz::bad_input", "genomz::too_large", "genomz::unknown_activity",
                "demo::bad_speed", "demo::out_of_range"}
"""The errors a request may get from the demo; genomz::internal is not one of them."""
PERIOD_S = 0.01
"""The demo's motion task."""
MAX_SKIPPED_SHARE = 0.1
"""The share of the fuzzing's periods the task may skip: on two cores the fuzzing client, zenoh
and the component compete for the CPU (a 50 MB request decoded used to skip 100 at once)."""
FUZZ = settings(max_examples=1000, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

scalars = (st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats()
           | st.text(max_size=40) | st.binary(max_size=40))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(max_size=8) | st.integers(-3, 3), inner, max_size=4),
                      max_leaves=16)
odd_numbers = st.sampled_from([math.nan, math.inf, -math.inf, 2**63 - 1, -(2**63), 2**64 - 1, 1e308, -0.0,
                               5e-324, 0.5, 1.0, 1.5, 10.0, 11.0, -3.0, 0, 1, True])
input_names = st.sampled_from(["speed", "position", "distance", "id", "local", "remote", "", "input", "x" * 300])
inputs = st.dictionaries(input_names | st.text(max_size=12), odd_numbers | values, max_size=3)


NESTED_SPEED = msgpack.packb({"input": {"speed": None}})[:-1]
"""A request up to its speed's value, which the fuzzer nests deeper than a packer would."""


requests = st.one_of(
    st.binary(max_size=300),                                                     # random bytes
    values.map(msgpack.packb),                                                   # random MessagePack
    inputs.map(lambda i: msgpack.packb({"input": i})),                           # odd inputs
    st.tuples(inputs, st.dictionaries(st.text(max_size=6), values, min_size=1, max_size=2)).map(
        lambda t: msgpack.packb({"input": t[0], **t[1]})),                      # extra keys
    values.map(lambda v: msgpack.packb({"input": v})),                           # input not a map
    st.tuples(inputs.map(lambda i: msgpack.packb({"input": i})), st.integers(0, 50)).map(
        lambda t: t[0][: t[1]]),                                                 # truncated
    st.integers(1, 3000).map(lambda n: NESTED_SPEED + b"\x91" * n + b"\xc0"),        # deep nesting
    st.integers(1000, 3000).map(lambda n: b"\x91" * n + b"\xc0"),
    st.integers(1, 65536).map(lambda n: bytes(DEFAULT_MAX_PAYLOAD_BYTES + n)),    # oversize
)


def one_reply(session: zenoh.Session, selector: str, payload: bytes | None = None) -> dict:
    """The one reply to a query, a valid reply or a typed error; an activity's own outcome
    (a reply with its id) may be any error but genomz::internal."""
    got = [r.ok.payload.to_bytes() for r in session.get(selector, payload=payload, timeout=30) if r.ok is not None]
    assert len(got) == 1, f"{len(got)} replies to {selector}"
    reply = msgpack.unpackb(got[0], strict_map_key=False)
    assert reply["status"] in ("done", "sent", "running", "error"), reply
    if reply["status"] == "error":
        name = reply["exception"]["name"]
        assert name in TYPED_ERRORS or ("id" in reply and name != "genomz::internal"), reply
    return reply


@pytest.fixture(scope="module")
def demo():
    with hosted(DEMO, "demo", unique_ns("fuzz")) as (client, proxy, proc):
        yield client, proxy, proc


def test_every_fuzzed_request_gets_one_valid_or_typed_reply_and_the_component_is_intact(demo):
    client, d, proc = demo
    d.SetSpeed(speed=0.25)
    expected = {"speed": 0.25}
    outcomes: dict[str, int] = {}
    before, started_s = task_stats(d, "motion"), time.monotonic()

    @FUZZ
    @given(service=st.sampled_from(SERVICES), payload=requests)
    @example(service="SetSpeed", payload=msgpack.packb({"input": {"speed": 0.5}}))    # a valid request of each
    @example(service="GotoPosition", payload=msgpack.packb({"input": {"position": 1.0}}))  # kind, whatever is drawn
    def fuzz(service: str, payload: bytes) -> None:
        reply = one_reply(client.session, request_key(client.ns, "demo", service), payload)
        outcome = reply["exception"]["name"] if reply["status"] == "error" else reply["status"]
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        if service == "SetSpeed" and reply["status"] == "done":
            expected["speed"] = float(msgpack.unpackb(payload, strict_map_key=False)["input"]["speed"])

    fuzz()
    d.Stop()
    assert proc.poll() is None
    assert d.GetSpeed() == expected
    position = d.port("Mobile").read().value["position"]
    assert math.isfinite(position) and -10.0 <= position <= 10.0
    after, periods = task_stats(d, "motion"), (time.monotonic() - started_s) / PERIOD_S
    skipped, cycles = after["skipped"] - before["skipped"], after["cycles"] - before["cycles"]
    assert skipped <= MAX_SKIPPED_SHARE * periods, f"{skipped} of {periods:.0f} periods skipped during the fuzzing"
    assert cycles >= 0.5 * periods, f"{cycles} cycles in {periods:.0f} periods"
    assert sum(outcomes.values()) >= 1000
    assert {"done", "sent", "genomz::bad_input", "genomz::too_large"} <= set(outcomes), outcomes


@FUZZ
@given(rq_id=st.text(alphabet="0123456789-+._eExX@", min_size=1, max_size=40).filter(lambda t: "@" not in t[:1]))
def test_every_fuzzed_result_id_gets_one_typed_reply(demo, rq_id):
    client, d, proc = demo
    one_reply(client.session, result_key(client.ns, "demo", rq_id))
    assert proc.poll() is None
