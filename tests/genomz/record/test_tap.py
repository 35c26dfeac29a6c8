"""Taps: what a process publishes, logged where it is made, merged into the session's MCAP."""

import json
import time

import msgpack
from mcap.reader import make_reader

from genomz.record.layout import META_DEPLOYMENT, META_INTERFACE
from genomz.record.merge import merge_taps
from genomz.record.tap import Tap, read_tap
from genomz.transport import pack_sample

INTERFACE = {"name": "demo", "digest": "d1", "ports": [
    {"name": "Mobile", "direction": "out", "schema": {"type": "object", "properties": {"x": {"type": "number"}}}}],
    "services": []}


def test_a_tap_keeps_what_its_key_expressions_match_in_order(tmp_path):
    tap = Tap(tmp_path / "p.tap", ["t/demo/**"])
    tap.interface("t/demo/@interface", INTERFACE)
    for seq in range(1, 4):
        tap.sample("t/demo/port/Mobile", pack_sample(seq * 0.01, seq, {"x": seq}))
        tap.sample("t/other/port/Y", b"not wanted")
    tap.close()
    interfaces, samples = read_tap(tmp_path / "p.tap")
    assert interfaces == {"t/demo/@interface": INTERFACE}
    assert [key for _, key, _ in samples] == ["t/demo/port/Mobile"] * 3
    assert [msgpack.unpackb(data)[1] for _, _, data in samples] == [1, 2, 3]
    times = [t for t, _, _ in samples]
    assert times == sorted(times)


def test_a_tap_cut_short_is_read_up_to_its_last_whole_record(tmp_path):
    tap = Tap(tmp_path / "p.tap")
    for seq in range(1, 6):
        tap.sample("t/demo/port/Mobile", pack_sample(0.0, seq, {"x": 0.0}))
    tap.close()
    whole = (tmp_path / "p.tap").read_bytes()
    (tmp_path / "cut.tap").write_bytes(whole[:-3])  # the process died in the middle of a write
    _, samples = read_tap(tmp_path / "cut.tap")
    assert [msgpack.unpackb(d)[1] for _, _, d in samples] == [1, 2, 3, 4]


def test_a_tap_is_flushed_while_its_process_runs(tmp_path):
    tap = Tap(tmp_path / "p.tap", flush_period_s=0.05)
    try:
        tap.sample("t/demo/port/Mobile", pack_sample(0.0, 1, {"x": 0.0}))
        time.sleep(0.3)
        _, samples = read_tap(tmp_path / "p.tap")  # read while the tap is open: as after a kill
        assert len(samples) == 1
    finally:
        tap.close()


def test_merged_taps_are_one_recording_in_time_order_with_schemas_and_metadata(tmp_path):
    a, b = Tap(tmp_path / "a.tap"), Tap(tmp_path / "b.tap")
    a.interface("t/demo/@interface", INTERFACE)
    for seq in range(1, 4):  # the two processes publish in turn
        a.sample("t/demo/port/Mobile", pack_sample(seq * 0.01, seq, {"x": float(seq)}))
        b.sample("t/@clock", pack_sample(seq * 0.01, seq, {"tick": seq}))
    a.close()
    b.close()
    out = tmp_path / "session.mcap"
    stats = merge_taps([a.path, b.path], out, "t", ["t/**"], metadata={META_DEPLOYMENT: {"path": "d.toml", "text": "x"}},
                       command="genomz launch d.toml")
    assert stats.messages == {"t/demo/port/Mobile": 3, "t/@clock": 3} and stats.gaps == {"t/demo/port/Mobile": 0, "t/@clock": 0}
    with open(out, "rb") as f:
        reader = make_reader(f)
        messages = [(c.topic, m.log_time) for _, c, m in reader.iter_messages(log_time_order=False)]
        schemas = {c.topic: s for s, c, _ in reader.iter_messages()}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert [t for t, _ in messages] == ["t/demo/port/Mobile", "t/@clock"] * 3  # as they were made
    assert [lt for _, lt in messages] == sorted(lt for _, lt in messages)
    mobile = json.loads(schemas["t/demo/port/Mobile"].data)
    assert schemas["t/demo/port/Mobile"].name == "demo.Mobile"
    assert mobile["prefixItems"][2] == INTERFACE["ports"][0]["schema"]
    assert json.loads(metadata[META_INTERFACE]["interface"]) == INTERFACE
    assert metadata[META_DEPLOYMENT] == {"path": "d.toml", "text": "x"}
