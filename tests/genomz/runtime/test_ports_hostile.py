"""In ports facing hostile writers: samples that are not samples of the port's type, or too large,
are dropped and counted and never reach a codel; a writer whose seq goes back begins an epoch."""

import math

import msgpack

from genomz.model import Port
from genomz.runtime.ports import InPort
from genomz.transport import Sample, open_session, pack_sample, port_key
from tests.support import PROBE, hosted, unique_ns, wait_for

X = Port.in_("X", float)


def forged_samples(too_large_bytes: int) -> tuple[list[bytes], list[bytes]]:
    """Bytes that are not a float port's samples, and a well-formed one over ``too_large_bytes``."""
    invalid = [msgpack.packb(v) for v in (
        [1.0, 2, "a string"], [1.0, 2, {"a": "map"}], [1.0, math.inf, 0.5], [1.0, True, 0.5],
        [math.nan, 2, 0.5], [1.0, 2**64 - 1, 0.5], [1.0, 2.0, 0.5], [1.0, 2], "not a list",
        [1.0, 2, math.inf])] + [b"\xc1\x00garbage", b""]
    too_large = [msgpack.packb([1.0, 2, 0.5]) + b" " * too_large_bytes]
    return invalid, too_large


def test_forged_samples_never_reach_a_codel_and_are_counted_on_genom_state():
    ns = unique_ns("forged")
    with hosted(PROBE, "probe", ns) as (client, probe, _):
        probe.connect_port(local="In", remote="forger/X")
        writer = open_session()
        try:
            publisher = writer.declare_publisher(port_key(ns, "forger", "X"))
            assert wait_for(lambda: publisher.matching_status.matching, 10)
            invalid, too_large = forged_samples(1 << 20)
            publisher.put(pack_sample(1.0, 1, 1.5))
            for data in invalid + too_large:
                publisher.put(data)

            def counts() -> dict:
                ports = probe.port("genom_state").read(timeout=5).value.get("ports", [])
                return next((p for p in ports if p["name"] == "In"), {})

            assert wait_for(lambda: counts().get("dropped_too_large") == 1, 10), counts()
            assert counts() == {"name": "In", "received": 1, "dropped_invalid": len(invalid),
                                "dropped_too_large": 1, "epochs": 0, "remote": "forger/X"}
            assert probe.Read() == {"written": True, "x": 1.5}  # the valid one, and the codel ran
            publisher.undeclare()
        finally:
            writer.close()


def test_a_query_reply_or_a_relayed_sample_that_is_not_a_sample_is_dropped_and_counted():
    ns = unique_ns("forged_reply")
    writer, reader = open_session(), open_session()
    queryable = writer.declare_queryable(port_key(ns, "w", "X"),
                                         lambda q: q.reply(q.key_expr, msgpack.packb([1.0, 1, "no float"])))
    port = InPort(X, reader, ns, max_payload_bytes=64)
    try:  # two fresh sessions find each other over a while: the port's one query must reach the forger
        assert wait_for(lambda: any(r.ok is not None for r in reader.get(port_key(ns, "w", "X"), timeout=1.0)), 20)
        port.connect("w/X")  # its query is answered by the forger
        assert port.read() is None and port.dropped_invalid == 1
        invalid, too_large = forged_samples(64)
        for data in invalid + too_large:
            port.take_relayed("w/X", data)
        assert port.read() is None
        assert (port.received, port.dropped_invalid, port.dropped_too_large) == (0, 1 + len(invalid), 1)
        port.take_relayed("w/X", pack_sample(2.0, 7, 0.25))
        assert port.read() == Sample(0.25, 2.0, 7)
    finally:
        port.close()
        queryable.undeclare()
        writer.close()
        reader.close()


def test_a_seq_that_goes_back_begins_a_new_epoch_of_the_writer_and_the_old_one_goes():
    reader = open_session()
    port = InPort(X, reader, unique_ns("epochs"))
    try:
        port.connect("w/X")  # nobody there: the samples come relayed
        for seq in (1, 2, 3, 3):
            port.take_relayed("w/X", pack_sample(float(seq), seq, float(seq)))
        assert port.progress() == (0, 3, 0) and port.received == 3  # the second 3 is not taken twice
        port.take_relayed("w/X", pack_sample(10.0, 1, -1.0))  # the writer restarted
        assert port.progress() == (1, 1, 3)
        port.pin(2)
        assert port.read() == Sample(-1.0, 10.0, 1)  # never sample 2 of the epoch before
        port.take_relayed("w/X", pack_sample(11.0, -5, 5.0))  # forged
        port.pin(None)
        assert port.read().seq == -5 and port.counters() == {
            "name": "X", "received": 5, "dropped_invalid": 0, "dropped_too_large": 0, "epochs": 2}
    finally:
        port.close()
        reader.close()


def test_a_sample_refused_by_size_is_never_decoded():
    """A bound under a sample's size refuses it whatever it holds, however well formed."""
    ns = unique_ns("too_large")
    writer, reader = open_session(), open_session()
    port = InPort(X, reader, ns, max_payload_bytes=100)
    try:
        port.connect("w/X")
        publisher = writer.declare_publisher(port_key(ns, "w", "X"))
        assert wait_for(lambda: publisher.matching_status.matching, 10)
        publisher.put(pack_sample(1.0, 1, 0.5) + b"\0" * 100)  # valid MessagePack then padding
        publisher.put(pack_sample(1.0, 2, 0.5))
        assert wait_for(lambda: port.counters()["received"] == 1, 10)
        assert port.dropped_too_large == 1 and port.dropped_invalid == 0 and port.read().seq == 2
        publisher.undeclare()
    finally:
        port.close()
        writer.close()
        reader.close()
