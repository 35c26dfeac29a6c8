"""What the live server reads from the network and the disk, checked before use: samples,
interfaces, its bounded queue, the log files it follows."""

from __future__ import annotations

import json

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from genomz.foxglove.logtail import MAX_LINE_BYTES, LogLine, LogTail
from genomz.foxglove.wire import BoundedQueue, Refused, is_component_name, parse_interface, sample_value
from genomz.transport import pack_sample


@given(st.binary(max_size=512))
@settings(max_examples=400, deadline=None)
def test_any_bytes_are_a_sample_or_refused(data):
    try:
        t, _ = sample_value(data, 1 << 20)
    except Refused:
        return
    assert isinstance(t, float)


@pytest.mark.parametrize("data,why", [
    (b"\x00" * 101, "over 100"), (b"\xc1", "not MessagePack"), (msgpack.packb({"a": 1}), r"not \[timestamp_s"),
    (msgpack.packb([float("inf"), 1, 0]), "timestamp"), (msgpack.packb([True, 1, 0]), "timestamp"),
    (msgpack.packb([1.0, 1.5, 0]), "seq"), (b"\x91" * 90 + b"\x00", r"not \["), (b"\x91" * 100 + b"\x00", "over 100"),
])
def test_what_is_not_a_sample_is_refused_saying_why(data, why):
    with pytest.raises(Refused, match=why):
        sample_value(data, 100)


def test_a_sample_gives_its_time_and_value():
    assert sample_value(pack_sample(12.5, 3, {"x": [1.0, 2.0]}), 100) == (12.5, {"x": [1.0, 2.0]})


INTERFACE = {"name": "demo", "ports": [
    {"name": "Mobile", "direction": "out", "schema": {"type": "object"}, "doc": "d"},
    {"name": "cmd", "direction": "in", "schema": {"type": "object"}},
], "services": [{"name": "Go", "kind": "activity", "inputs": {"type": "object"}}]}


def test_an_interface_gives_its_out_ports_and_services():
    interface = parse_interface(json.dumps(INTERFACE).encode(), "demo")
    assert [p.name for p in interface.out_ports()] == ["Mobile"]
    assert [s.name for s in interface.services] == ["Go"]
    assert interface.services[0].outputs == {"type": "object", "properties": {}}


@pytest.mark.parametrize("entry,why", [
    ({"name": "bad name/../x", "direction": "out", "schema": {}}, r"ports\[2\]\.name: .* is not a name"),
    ({"name": "noschema", "direction": "out"}, r"ports\[2\]\.schema: missing"), ("junk", r"ports\[2\]: not an object"),
])
def test_an_interface_with_an_entry_that_does_not_fit_is_refused_naming_it(entry, why):
    with pytest.raises(Refused, match=why):
        parse_interface(json.dumps(dict(INTERFACE, ports=INTERFACE["ports"] + [entry])).encode(), "demo")


@pytest.mark.parametrize("data", [b"", b"[" * 5000, b"[]", b'{"ports": 3}', b"\xff\xfe", b" " * (2 << 20),
                                  json.dumps(dict(INTERFACE, name="other")).encode()])
def test_an_interface_that_is_not_one_is_refused(data):
    with pytest.raises(Refused):
        parse_interface(data, "demo")


def test_component_names_are_plain_words():
    assert is_component_name("twin") and is_component_name("demo_2")
    assert not any(map(is_component_name, ["", "a/b", "**", "$x", "x" * 100]))


def test_the_queue_drops_its_oldest_past_its_count_or_its_bytes():
    q = BoundedQueue(max_items=3, max_bytes=100)
    for i in range(5):
        q.push(i, 1)
    assert (q.take(), q.dropped, len(q)) == ([2, 3, 4], 2, 0)
    q.push("a", 60)
    q.push("b", 60)  # 120 bytes: "a" goes
    q.push("c", 10)
    assert (q.take(), q.dropped) == (["b", "c"], 3)


def test_the_log_tail_gives_whole_lines_of_old_and_new_files(tmp_path):
    (tmp_path / "twin.log").write_text("one\ntwo\npart")
    (tmp_path / "notes.txt").write_text("not a log\n")
    tail = LogTail(tmp_path)
    assert tail.poll() == [LogLine("twin", "one"), LogLine("twin", "two")]
    with (tmp_path / "twin.log").open("a") as f:
        f.write("ial\n\n   \n")
    (tmp_path / "arm.log").write_bytes(b"\xff\xfe arm\r\n" + b"x" * (MAX_LINE_BYTES * 3) + b"\n")
    lines = tail.poll()
    assert lines[0] == LogLine("arm", "\ufffd\ufffd arm")
    assert lines[1] == LogLine("arm", "x" * MAX_LINE_BYTES)
    assert lines[2:] == [LogLine("twin", "partial")]
    (tmp_path / "twin.log").write_text("again\n")  # replaced by a shorter file: read from its start
    assert tail.poll() == [LogLine("twin", "again")]
    assert tail.poll() == []
