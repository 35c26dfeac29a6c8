"""Damaged recordings: every reader says what is wrong and where, in one line, and never reads
a corrupted chunk as fine, never allocates what a forged length claims, never ends on a traceback.

The corpus is a real recording made by the project's own writer, then truncated and bit-flipped
at many offsets (hypothesis); every outcome must be either a read of what the file holds (all
of it, or for a file cut short a prefix of it) or :class:`RecordingDamaged` after a prefix.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import mcap.writer
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from genomz.foxglove.export import export_json
from genomz.record.info import summarize
from genomz.record.reader import MAX_CHUNK_BYTES, RecordingDamaged, recorded_ns, time_range_ns
from genomz.transport import pack_sample
from tests.record_support import (
    FLUSH_EVERY, MESSAGES, RECORD_HEADER, assert_one_line_error, chunk_offsets, genomz, make_recording,
    read_everything,
)

FUZZ = settings(max_examples=int(os.environ.get("GENOMZ_FUZZ_EXAMPLES", "300")), deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


class Corpus(tuple):
    """A file's bytes and what reads out of it; shown short in a failing example."""

    def __repr__(self) -> str:
        return f"<{len(self[0])} bytes>"


@pytest.fixture(scope="module")
def original(tmp_path_factory) -> Corpus:
    path = make_recording(tmp_path_factory.mktemp("orig") / "session.mcap")
    got, reader, damage = read_everything(path)
    assert damage is None and reader.closed and len(got) == MESSAGES
    return Corpus((path.read_bytes(), got, [(m.name, m.metadata) for m in reader.metadata]))


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("damaged")


def check_every_reader(path: Path, original_messages: list[tuple], original_metadata: list, out: Path) -> None:
    """The reader's outcome is a whole read, a prefix of a file cut short, or damage after a
    prefix; info, export and replay's quick looks end the same way, never otherwise."""
    got, reader, damage = read_everything(path)
    assert got == original_messages[:len(got)], "a corrupted chunk was read as fine"
    if damage is None and reader.closed:
        assert got == original_messages
        assert [(m.name, m.metadata) for m in reader.metadata] == original_metadata
    if damage is not None:
        assert "\n" not in str(damage) and str(damage).startswith(f"{path}: ") and " at offset " in str(damage)
    summary = summarize(path)
    assert summary.messages == len(got) and (summary.damage is None) == (damage is None)
    out.unlink(missing_ok=True)
    stats = export_json(path, out)
    assert stats.messages == len(got) and (stats.damage is None) == (damage is None)
    exported, _, exported_damage = read_everything(out)
    assert exported_damage is None and len(exported) == len(got)
    for look in (recorded_ns, time_range_ns):
        try:
            look(path)
        except RecordingDamaged:
            pass


@FUZZ
@given(cut=st.integers(min_value=0, max_value=10**9))
def test_a_file_truncated_anywhere_reads_up_to_the_cut_or_says_where_it_is_damaged(original, work, cut):
    data, messages, metadata = original
    path = work / "cut.mcap"
    path.write_bytes(data[:cut % (len(data) + 1)])
    check_every_reader(path, messages, metadata, work / "cut.json.mcap")


@FUZZ
@given(flips=st.lists(st.tuples(st.integers(min_value=0, max_value=10**9), st.integers(0, 7)), min_size=1, max_size=3))
def test_bits_flipped_anywhere_are_read_as_damage_never_as_fine(original, work, flips):
    data, messages, metadata = original
    damaged = bytearray(data)
    for at, bit in flips:
        damaged[at % len(data)] ^= 1 << bit
    path = work / "flipped.mcap"
    path.write_bytes(bytes(damaged))
    check_every_reader(path, messages, metadata, work / "flipped.json.mcap")


@FUZZ
@given(cut=st.integers(min_value=0, max_value=10**9),
       flips=st.lists(st.tuples(st.integers(min_value=0, max_value=10**9), st.integers(0, 7)), min_size=1, max_size=3))
def test_bits_flipped_in_a_file_cut_short_are_damage_or_a_prefix(original, work, cut, flips):
    """A recorder killed (no footer, so no data or summary CRC), then damaged."""
    data, messages, metadata = original
    damaged = bytearray(data[:cut % (len(data) + 1)])
    for at, bit in flips:
        if damaged:
            damaged[at % len(damaged)] ^= 1 << bit
    path = work / "cut_flipped.mcap"
    path.write_bytes(bytes(damaged))
    check_every_reader(path, messages, metadata, work / "cut_flipped.json.mcap")


def test_a_truncation_sweep_never_ends_otherwise(original, work):
    data, messages, metadata = original
    path = work / "sweep.mcap"
    for cut in range(0, len(data) + 1, 211):
        path.write_bytes(data[:cut])
        check_every_reader(path, messages, metadata, work / "sweep.json.mcap")


def test_a_2_to_the_62_record_length_is_compared_with_the_file_not_allocated(original, work):
    data, _, _ = original
    offset = chunk_offsets(data)[1]
    damaged = bytearray(data)
    struct.pack_into("<Q", damaged, offset + 1, 2**62)
    path = work / "huge_length.mcap"
    path.write_bytes(bytes(damaged))
    got, _, damage = read_everything(path)
    assert damage is not None and damage.offset == offset and "runs past the end of the file" in str(damage)
    assert len(got) == FLUSH_EVERY  # the first chunk still reads


def test_a_chunk_claiming_2_to_the_62_bytes_uncompressed_is_refused_before_decompressing(original, work):
    data, _, _ = original
    offset = chunk_offsets(data)[0]
    damaged = bytearray(data)
    struct.pack_into("<Q", damaged, offset + RECORD_HEADER.size + 16, 2**62)  # after the two times
    path = work / "huge_chunk.mcap"
    path.write_bytes(bytes(damaged))
    got, _, damage = read_everything(path)
    assert got == [] and damage is not None and damage.offset == offset
    assert f"claims {2**62} bytes uncompressed (at most {MAX_CHUNK_BYTES})" in str(damage)


def test_one_corrupted_chunk_is_a_crc_mismatch_at_its_offset(tmp_path):
    path = tmp_path / "plain.mcap"
    with open(path, "wb") as f:  # uncompressed chunks: a flipped byte decompresses "fine"
        writer = mcap.writer.Writer(f, compression=mcap.writer.CompressionType.NONE)
        writer.start()
        schema = writer.register_schema("s", "jsonschema", b"{}")
        channel = writer.register_channel("t/x", "msgpack", schema)
        for i in range(10):
            writer.add_message(channel, log_time=i, publish_time=i, data=b"payload %d" % i)
        writer.finish()
    data = bytearray(path.read_bytes())
    at = data.index(b"payload 7")
    data[at] ^= 0x01
    path.write_bytes(bytes(data))
    chunk = chunk_offsets(bytes(data))[0]
    got, _, damage = read_everything(path)
    assert got == [] and damage is not None
    assert str(damage) == f"{path}: chunk CRC mismatch at offset {chunk} (after 0 messages)"


def test_a_file_cut_short_is_not_damage_and_says_where_it_ends(original, work):
    data, messages, _ = original
    cut = chunk_offsets(data)[3] + 100  # inside the fourth chunk
    path = work / "killed.mcap"
    path.write_bytes(data[:cut])
    got, reader, damage = read_everything(path)
    assert damage is None and not reader.closed and reader.cut_at == chunk_offsets(data)[3]
    assert got == messages[:3 * FLUSH_EVERY]


def test_an_empty_file_is_damage_not_a_recording(work):
    path = work / "empty.mcap"
    path.write_bytes(b"")
    _, _, damage = read_everything(path)
    assert damage is not None and "empty file (0 bytes)" in str(damage)


# -- the verbs, as a user types them -----------------------------------------------------------
def flipped_in_chunk(data: bytes, path: Path, chunk_index: int) -> Path:
    damaged = bytearray(data)
    offset = chunk_offsets(data)[chunk_index]
    damaged[offset + 60] ^= 0x10  # inside the compressed records
    path.write_bytes(bytes(damaged))
    return path


def test_info_shows_what_comes_before_the_damage_and_exits_1(original, tmp_path):
    path = flipped_in_chunk(original[0], tmp_path / "s.mcap", 2)
    done = genomz("info", str(path))
    assert_one_line_error(done, "info", str(path), f"at offset {chunk_offsets(original[0])[2]}",
                          f"after {2 * FLUSH_EVERY} messages", "shown: what comes before it")
    assert "DAMAGED" in done.stdout and f"messages:  {2 * FLUSH_EVERY}" in done.stdout


def test_export_of_a_damaged_file_exports_what_comes_before_and_exits_1(original, tmp_path):
    path = flipped_in_chunk(original[0], tmp_path / "s.mcap", 2)
    out = tmp_path / "s.json.mcap"
    done = genomz("export", str(path), "-o", str(out))
    assert_one_line_error(done, "export", "exported what came before it")
    exported, reader, damage = read_everything(out)
    assert damage is None and reader.closed and len(exported) == 2 * FLUSH_EVERY


def test_export_of_a_damaged_file_with_json_says_it_in_its_figures(original, tmp_path):
    path = flipped_in_chunk(original[0], tmp_path / "s.mcap", 2)
    done = genomz("export", str(path), "-o", str(tmp_path / "s.json.mcap"), "--json")
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    figures = json.loads(done.stdout)
    assert figures["messages"] == 2 * FLUSH_EVERY and f"at offset {chunk_offsets(original[0])[2]}" in figures["damage"]


@pytest.mark.parametrize("content", [b"", b"\x89MCA", b"not a recording at all", b"\x89MCAP1\r\n" + b"\0" * 40])
def test_export_refuses_a_file_that_is_not_mcap_and_writes_nothing(tmp_path, content):
    path = tmp_path / "s.mcap"
    path.write_bytes(content)
    out = tmp_path / "s.json.mcap"
    done = genomz("export", str(path), "-o", str(out))
    if content == b"\x89MCA":  # cut inside the magic: a recorder that died at once, read as empty
        assert done.returncode == 0 and "exported 0 messages" in done.stderr, done.stderr
        return
    assert done.returncode == 2, done.stderr
    why = "empty file (0 bytes): nothing to export" if not content else \
        "not an MCAP file (it does not start with MCAP's magic)"
    assert done.stderr.splitlines() == [f"genomz export: {path}: {why}"]
    assert not out.exists()


def test_replay_of_a_damaged_file_stops_there_and_exits_1(original, tmp_path):
    path = flipped_in_chunk(original[0], tmp_path / "s.mcap", 1)
    done = genomz("replay", str(path), "--rate", "50", "--ns", f"dmg_replay_{tmp_path.name[-8:]}")
    assert_one_line_error(done, "replay", "replayed what came before it")
    assert f"replayed {FLUSH_EVERY} messages" in done.stderr  # the first chunk: both channels are ports


def test_plot_of_a_damaged_file_exits_1(original, tmp_path):
    path = flipped_in_chunk(original[0], tmp_path / "s.mcap", 0)
    done = genomz("plot", str(path), "--fields", "demo/Mobile.position", "-o", str(tmp_path / "p.png"))
    assert_one_line_error(done, "plot", "nothing plotted")
    assert not (tmp_path / "p.png").exists()


@pytest.mark.parametrize("garbage", [b"\x00" * 3, b"\x94\xa6sample\xc0\x01\x02", b"\xc1\xc1\xc1"])
def test_merge_of_a_damaged_tap_merges_what_came_before_and_exits_1(tmp_path, garbage):
    from genomz.record.tap import Tap

    run = tmp_path / "run"
    run.mkdir()
    tap = Tap(run / "p.tap")
    for seq in range(1, 6):
        tap.sample("t/demo/port/Mobile", pack_sample(seq * 0.01, seq, {"x": 0.0}))
    tap.close()
    with open(run / "p.tap", "ab") as f:
        f.write(garbage + b"\x94\xa6sample\xa1k\x01\xc4\x01z")  # a good record after the garbage
    done = genomz("merge", str(run))
    assert_one_line_error(done, "merge", "p.tap: record 6", "is not a tap record", "merged what came before")
    got, _, damage = read_everything(run / "session.mcap")
    assert damage is None and len(got) == 5


@pytest.fixture(scope="module")
def original_tap(tmp_path_factory) -> Corpus:
    from genomz.record.tap import Tap

    path = tmp_path_factory.mktemp("tap") / "p.tap"
    tap = Tap(path)
    tap.interface("t/demo/@interface", {"name": "demo", "digest": "d", "ports": [], "services": []})
    for seq in range(1, 201):
        tap.sample("t/demo/port/Mobile", pack_sample(seq * 0.01, seq, {"x": float(seq)}))
    tap.close()
    return Corpus((path.read_bytes(),))


@FUZZ
@given(cut=st.integers(min_value=0, max_value=10**9),
       flips=st.lists(st.tuples(st.integers(min_value=0, max_value=10**9), st.integers(0, 7)), max_size=3))
def test_a_damaged_tap_merges_what_comes_before_its_damage_and_never_raises(original_tap, work, cut, flips):
    from genomz.record.merge import merge_taps

    data = original_tap[0]
    damaged = bytearray(data[:cut % (len(data) + 1)])
    for at, bit in flips:
        if damaged:
            damaged[at % len(damaged)] ^= 1 << bit
    run = work / "taprun"
    run.mkdir(exist_ok=True)
    (run / "p.tap").write_bytes(bytes(damaged))
    (run / "session.mcap").unlink(missing_ok=True)
    stats = merge_taps([run / "p.tap"], run / "session.mcap", "t")
    assert all("\n" not in d and "p.tap: record " in d for d in stats.damage)
    got, reader, damage = read_everything(run / "session.mcap")
    assert damage is None and reader.closed and len(got) == stats.total
    assert sorted(p.name for p in run.iterdir()) == ["p.tap", "session.mcap"]  # no temporary file left


@pytest.mark.parametrize("opcode", [0x07, 0x04, 0x0C, 0x0F])
def test_a_chunk_whose_opcode_is_flipped_to_another_data_record_is_damage_not_skipped(original, work, opcode):
    """A chunk read as a message index (one bit), an attachment, metadata or a data end would be
    skipped, and the next chunk's messages given out as if it followed the one before."""
    data, messages, _ = original
    offset = chunk_offsets(data)[6]
    damaged = bytearray(data)
    damaged[offset] = opcode
    path = work / "opcode.mcap"
    path.write_bytes(bytes(damaged))
    got, _, damage = read_everything(path)
    assert damage is not None and damage.offset == offset
    assert got == messages[:6 * FLUSH_EVERY]
