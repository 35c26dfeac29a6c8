"""Property-based fuzzing of the in-port sample decoder against a live component in another
process: whatever is published on the key an in port reads, the component lives on, its codel
sees only valid values, genom_state accounts for every drop and its task keeps its period."""

import math
import subprocess
import sys
import threading
import time

import msgpack
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import genomz
from genomz.process import ComponentPlan, ProcessPlan
from genomz.transport import pack_sample, port_key
from genomz.types import ValidationError
from tests.fixtures.components.port_echo import VALUE
from tests.support import ROOT, unique_ns, wait_for

ECHO = str(ROOT / "tests" / "fixtures" / "components" / "port_echo.py")
MAX_PAYLOAD_BYTES = 4096
EXAMPLES = 1000
VALID_EVERY = 3
"""One valid sample after every third hostile one."""
INT64 = st.integers(-(2**63), 2**63 - 1)

wire_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=12)
    | st.binary(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=4),
    max_leaves=12)
"""Any value MessagePack carries."""


def is_valid(value) -> bool:
    try:
        VALUE.validate(value)
        return True
    except ValidationError:
        return False


valid_values = st.builds(lambda x, n: {"x": x, "n": n}, st.floats(allow_nan=False, allow_infinity=False), INT64)
bad_values = wire_values.filter(lambda v: not is_valid(v))
bad_timestamps = st.sampled_from([math.nan, math.inf, -math.inf, None, True, "0.5", b"\x00"]) | st.lists(st.floats(), max_size=2)
bad_seqs = (st.floats() | st.integers(2**63, 2**64 - 1) | st.sampled_from([True, False, None, "7", math.inf, -math.inf, math.nan])
            | st.lists(INT64, max_size=2))

invalid = st.one_of(
    st.binary(max_size=64),  # random bytes
    wire_values.filter(lambda v: not (isinstance(v, list) and len(v) == 3)).map(msgpack.packb),  # not a sample
    st.lists(wire_values, max_size=6).filter(lambda v: len(v) != 3).map(msgpack.packb),  # wrong shape
    st.tuples(bad_timestamps, INT64, valid_values).map(lambda s: msgpack.packb(list(s))),
    st.tuples(st.floats(allow_nan=False, allow_infinity=False), bad_seqs, valid_values).map(lambda s: msgpack.packb(list(s))),
    st.tuples(st.floats(allow_nan=False, allow_infinity=False), INT64, bad_values).map(lambda s: msgpack.packb(list(s))),
)
too_large = st.one_of(
    st.binary(min_size=MAX_PAYLOAD_BYTES + 1, max_size=2 * MAX_PAYLOAD_BYTES),
    st.integers(MAX_PAYLOAD_BYTES, 2 * MAX_PAYLOAD_BYTES).map(
        lambda size: pack_sample(1.0, 1, {"x": 1.0, "n": 1, "pad": "p" * size})),
)
negative_seq = st.tuples(st.integers(-(2**63), -1), valid_values)
"""A valid value with a seq no writer gives: taken, as a new epoch of the writer."""

hostile = st.one_of(
    invalid.map(lambda data: ("dropped_invalid", data)),
    too_large.map(lambda data: ("dropped_too_large", data)),
    negative_seq.map(lambda s: ("taken", s)),
)


class Expected:
    """The port's counters as they must be, from what was published (the epoch rule: a seq below
    the latest taken begins an epoch, the latest again is not taken twice)."""

    def __init__(self):
        self.counts = {"received": 0, "dropped_invalid": 0, "dropped_too_large": 0, "epochs": 0}
        self.latest: int | None = None
        self.taken_values: list[dict] = []

    def take(self, seq: int, value: dict) -> None:
        if seq == self.latest:
            return
        if self.latest is not None and seq < self.latest:
            self.counts["epochs"] += 1
        self.latest = seq
        self.counts["received"] += 1
        self.taken_values.append(VALUE.validate(value))


def test_hostile_samples_on_an_in_port_s_key_never_reach_its_codel_and_are_all_counted(tmp_path):
    ns = unique_ns("port_fuzz")
    plan = ProcessPlan(name="p_echo", ns=ns, components=[ComponentPlan(
        spec=ECHO, connections={"In": "fuzzer/X"}, max_payload_bytes=MAX_PAYLOAD_BYTES)])
    (tmp_path / "plan.json").write_text(plan.to_json())
    proc = subprocess.Popen([sys.executable, "-m", "genomz.process", str(tmp_path / "plan.json")], cwd=ROOT)
    echoed: list[dict] = []
    lock = threading.Lock()

    def on_echo(sample) -> None:
        with lock:
            echoed.append(msgpack.unpackb(sample.payload.to_bytes())[2])

    with genomz.connect(ns=ns) as g:
        try:
            echo = g.component("echo", timeout=15)
            out_sub = g.session.declare_subscriber(port_key(ns, "echo", "Out"), on_echo)
            publisher = g.session.declare_publisher(port_key(ns, "fuzzer", "X"))
            assert wait_for(lambda: publisher.matching_status.matching, 10)
            expected = Expected()
            valid_seq = iter(range(1, EXAMPLES))
            published = [0]

            @settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                      suppress_health_check=list(HealthCheck))
            @given(hostile, valid_values)
            def publish(attack, valid):
                kind, payload = attack
                if kind == "taken":
                    seq, value = payload
                    publisher.put(pack_sample(2.0, seq, value))
                    expected.take(seq, value)
                else:
                    publisher.put(payload)
                    expected.counts[kind] += 1
                published[0] += 1
                if published[0] % VALID_EVERY == 0:
                    seq = next(valid_seq)
                    publisher.put(pack_sample(1.0, seq, valid))
                    expected.take(seq, valid)

            def task_state() -> dict:
                return echo.port("genom_state").read(timeout=5).value

            before = task_state()["tasks"][0]["cycles"]
            started = time.monotonic()
            publish()
            assert published[0] >= EXAMPLES

            def in_counts() -> dict:
                return {k: v for k, v in task_state()["ports"][0].items() if k not in ("name", "remote")}

            assert wait_for(lambda: in_counts() == expected.counts, 15), (in_counts(), expected.counts)
            elapsed_s = time.monotonic() - started
            counts = echo.GetCounts()
            assert counts["bad"] == 0 and counts["echoed"] > 0
            time.sleep(0.2)
            with lock:
                assert echoed and all(value in expected.taken_values for value in echoed)
            state = task_state()
            cycles = state["tasks"][0]["cycles"] - before
            assert cycles >= 0.5 * elapsed_s / 0.01, f"{cycles} cycles in {elapsed_s:.1f} s of a 10 ms task"
            print(f"{published[0]} hostile samples and {expected.counts['received']} taken in {elapsed_s:.1f} s; "
                  f"counts {expected.counts}; task: {cycles} cycles, {state['tasks'][0]['skipped']} skipped")
            out_sub.undeclare()
            publisher.undeclare()
            echo.kill()
            proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
