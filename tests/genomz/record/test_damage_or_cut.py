"""A recording that lost messages is never called fine: a file cut short (its recorder died) is
"not closed properly" and reads every message before the cut; a file whose bytes contradict
each other (a damaged footer, and a length that a flipped bit made run past the end) is damage,
exit 1, whatever else is damaged with it.

The corpus is a real recording made by the project's own writer (tests/record_support.py).
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from genomz.record.info import summarize
from tests.record_support import (
    FLUSH_EVERY, FOOTER, MAGIC_BYTES, MESSAGES, RECORD_HEADER, assert_one_line_error, chunk_offsets, genomz,
    make_recording, messages_before, read_everything, top_level_records,
)

FUZZ = settings(max_examples=int(os.environ.get("GENOMZ_FUZZ_EXAMPLES", "300")), deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
DAMAGED_CHUNK = 3
"""The chunk whose length is flipped: the three before it read, the seven from it on are lost."""
MESSAGE_INDEX, CHUNK_INDEX, STATISTICS = 0x07, 0x08, 0x0B


@pytest.fixture(scope="module")
def original(tmp_path_factory) -> tuple[bytes, list[tuple]]:
    path = make_recording(tmp_path_factory.mktemp("orig") / "session.mcap")
    got, reader, damage = read_everything(path)
    assert damage is None and reader.closed and len(got) == MESSAGES
    return path.read_bytes(), got


def footer_offset(data: bytes) -> int:
    return next(offset for offset, opcode, _ in top_level_records(data) if opcode == FOOTER)


def flip(data: bytearray, at: int, bit: int) -> None:
    data[at] ^= 1 << bit


FOOTER_FLIPS = {
    "closing magic": lambda data: flip(data, len(data) - 3, 2),
    "footer opcode": lambda data: flip(data, footer_offset(data), 0),
    "footer length": lambda data: flip(data, footer_offset(data) + 1, 2),
}


def footer_and_chunk_length_flipped(data: bytes, footer: str, length_bit: int = 24) -> bytes:
    """One bit of the footer area and one of a chunk's length (a high one: it runs past the end)."""
    damaged = bytearray(data)
    FOOTER_FLIPS[footer](damaged)
    flip(damaged, chunk_offsets(data)[DAMAGED_CHUNK] + 1 + length_bit // 8, length_bit % 8)
    return bytes(damaged)


@pytest.mark.parametrize("footer", FOOTER_FLIPS)
def test_a_damaged_footer_and_a_chunk_length_one_bit_off_are_damage_for_info_and_export(original, tmp_path, footer):
    data, _ = original
    path = tmp_path / "s.mcap"
    path.write_bytes(footer_and_chunk_length_flipped(data, footer))
    chunk = chunk_offsets(data)[DAMAGED_CHUNK]
    done = genomz("info", str(path))
    assert_one_line_error(done, "info", f"at offset {chunk}", f"after {DAMAGED_CHUNK * FLUSH_EVERY} messages",
                          "shown: what comes before it")
    assert "DAMAGED" in done.stdout and "NOT closed" not in done.stdout
    out = tmp_path / "s.json.mcap"
    done = genomz("export", str(path), "-o", str(out))
    assert_one_line_error(done, "export", f"at offset {chunk}", "exported what came before it")
    assert "not closed" not in done.stderr
    exported, _, damage = read_everything(out)
    assert damage is None and len(exported) == DAMAGED_CHUNK * FLUSH_EVERY


def test_replay_and_plot_of_the_two_bit_recording_exit_1(original, tmp_path):
    data, _ = original
    path = tmp_path / "s.mcap"
    path.write_bytes(footer_and_chunk_length_flipped(data, "footer opcode"))
    chunk = chunk_offsets(data)[DAMAGED_CHUNK]
    done = genomz("replay", str(path), "--rate", "50", "--ns", f"dmg_two_bits_{tmp_path.name[-8:]}")
    assert_one_line_error(done, "replay", f"at offset {chunk}", "replayed what came before it")
    assert f"replayed {DAMAGED_CHUNK * FLUSH_EVERY} messages" in done.stderr
    done = genomz("plot", str(path), "--fields", "demo/Mobile.position", "-o", str(tmp_path / "p.png"))
    assert_one_line_error(done, "plot", f"at offset {chunk}", "nothing plotted")
    assert not (tmp_path / "p.png").exists()


@pytest.mark.parametrize("footer", FOOTER_FLIPS)
@pytest.mark.parametrize("length_bit", [13, 24, 40, 62])
def test_every_length_bit_past_the_end_with_a_damaged_footer_is_damage_at_the_chunk(original, tmp_path, footer,
                                                                                    length_bit):
    data, messages = original
    path = tmp_path / "s.mcap"
    path.write_bytes(footer_and_chunk_length_flipped(data, footer, length_bit))
    got, reader, damage = read_everything(path)
    assert damage is not None and damage.offset == chunk_offsets(data)[DAMAGED_CHUNK], damage
    assert got == messages[:DAMAGED_CHUNK * FLUSH_EVERY] and not reader.closed


def test_a_length_past_the_end_of_a_file_whose_whole_tail_is_garbage_is_damage(original, tmp_path):
    """Neither the footer's header nor the closing magic is left: the chunk's own fields, which
    end where the next record starts, tell its length is corrupted."""
    data, messages = original
    damaged = bytearray(footer_and_chunk_length_flipped(data, "closing magic"))
    flip(damaged, footer_offset(data), 0)
    path = tmp_path / "s.mcap"
    path.write_bytes(bytes(damaged))
    got, _, damage = read_everything(path)
    assert damage is not None and damage.offset == chunk_offsets(data)[DAMAGED_CHUNK]
    assert "chunk record claims 16" in str(damage) and "its fields take" in str(damage)
    assert got == messages[:DAMAGED_CHUNK * FLUSH_EVERY]


def test_a_chunk_length_past_the_end_of_a_file_cut_short_is_damage_not_the_cut(original, tmp_path):
    """A killed recorder's file (no footer at all), and a bit flipped in a chunk's length."""
    data, messages = original
    chunks = chunk_offsets(data)
    damaged = bytearray(data[:chunks[8] + 100])
    flip(damaged, chunks[DAMAGED_CHUNK] + 1 + 2, 0)
    path = tmp_path / "s.mcap"
    path.write_bytes(bytes(damaged))
    got, _, damage = read_everything(path)
    assert damage is not None and damage.offset == chunks[DAMAGED_CHUNK]
    assert got == messages[:DAMAGED_CHUNK * FLUSH_EVERY]


def cut_points(data: bytes) -> dict[str, int]:
    records = top_level_records(data)
    chunks = chunk_offsets(data)
    index = next(offset for offset, opcode, _ in records if opcode == MESSAGE_INDEX and offset > chunks[4])
    summary = next(offset for offset, opcode, _ in records if opcode == STATISTICS)
    return {"in a chunk's head": chunks[4] + 20, "in a chunk's data": chunks[4] + 500,
            "at a message index": index, "in a message index": index + 12, "in the summary": summary + 5,
            "in the footer": footer_offset(data) + 10, "before the closing magic": len(data) - MAGIC_BYTES,
            "in the closing magic": len(data) - 3, "after the first chunk": chunks[1]}


@pytest.mark.parametrize("where", ["in a chunk's head", "in a chunk's data", "at a message index",
                                   "in a message index", "in the summary", "in the footer",
                                   "before the closing magic", "in the closing magic", "after the first chunk"])
def test_a_file_cut_short_is_not_closed_properly_and_reads_every_message_before_the_cut(original, tmp_path, where):
    data, messages = original
    cut = cut_points(data)[where]
    path = tmp_path / "s.mcap"
    path.write_bytes(data[:cut])
    expected = messages_before(data, cut)
    got, reader, damage = read_everything(path)
    assert damage is None and not reader.closed and got == messages[:expected]
    done = genomz("info", str(path))
    assert done.returncode == 0, done.stderr
    assert f"NOT closed properly (the recorder died, or the file was cut at offset {reader.cut_at}): " \
           f"{expected} messages read" in done.stdout
    out = tmp_path / "s.json.mcap"
    done = genomz("export", str(path), "-o", str(out))
    assert done.returncode == 0 and f"exported {expected} messages" in done.stderr, done.stderr
    assert "source not closed properly" in done.stderr


def without_summary_crc(data: bytearray) -> None:
    """As a writer that stores no summary CRC (MCAP allows 0): the summary's content decides."""
    struct.pack_into("<I", data, footer_offset(bytes(data)) + RECORD_HEADER.size + 16, 0)


@pytest.mark.parametrize("what", ["chunk index offset", "statistics chunk count", "statistics message count"])
def test_a_summary_that_disagrees_with_the_chunks_is_damage(original, tmp_path, what):
    data, messages = original
    records = top_level_records(data)
    damaged = bytearray(data)
    without_summary_crc(damaged)
    if what == "chunk index offset":
        at = next(offset for offset, opcode, _ in records if opcode == CHUNK_INDEX) + RECORD_HEADER.size + 16
    else:
        statistics = next(offset for offset, opcode, _ in records if opcode == STATISTICS)
        at = statistics + RECORD_HEADER.size + (22 if what == "statistics chunk count" else 0)
    flip(damaged, at, 3)
    path = tmp_path / "s.mcap"
    path.write_bytes(bytes(damaged))
    got, _, damage = read_everything(path)
    assert damage is not None and got == messages
    assert ("chunk index" if what == "chunk index offset" else "statistics count") in str(damage)


def test_a_message_index_pointing_outside_its_chunk_is_damage_even_without_a_data_crc(original, tmp_path):
    """A file cut short has no data end, so no data CRC: the index is checked against its chunk."""
    data, messages = original
    chunks = chunk_offsets(data)
    index = next(offset for offset, opcode, _ in top_level_records(data) if opcode == MESSAGE_INDEX
                 and offset > chunks[2])
    damaged = bytearray(data[:chunks[6] + 100])
    flip(damaged, index + RECORD_HEADER.size + 6 + 8 + 5, 0)  # the first entry's offset, + 2**40
    path = tmp_path / "s.mcap"
    path.write_bytes(bytes(damaged))
    got, _, damage = read_everything(path)
    assert damage is not None and damage.offset == index and "points outside the chunk" in str(damage)
    assert got == messages[:3 * FLUSH_EVERY]


def test_a_chunk_whose_messages_lie_outside_its_time_range_is_damage(original, tmp_path):
    data, messages = original
    chunks = chunk_offsets(data)
    damaged = bytearray(data[:chunks[6] + 100])
    end_at = chunks[2] + RECORD_HEADER.size + 8
    (end_ns,) = struct.unpack_from("<Q", damaged, end_at)
    struct.pack_into("<Q", damaged, end_at, end_ns ^ 1 << (end_ns.bit_length() - 1))  # one bit: before the start
    path = tmp_path / "s.mcap"
    path.write_bytes(bytes(damaged))
    got, _, damage = read_everything(path)
    assert damage is not None and damage.offset == chunks[2] and "outside the chunk's" in str(damage)
    assert got == messages[:2 * FLUSH_EVERY]


# -- two random bits ---------------------------------------------------------------------------
def assert_all_or_damage(path: Path, messages: list[tuple]) -> None:
    """Never a silent loss: every message as recorded, from a closed file, or damage (which
    info reports too)."""
    got, reader, damage = read_everything(path)
    if damage is None:
        assert reader.closed and got == messages, f"{len(got)} of {len(messages)} messages, no damage"
    assert (summarize(path).damage is None) == (damage is None)


def length_bytes(data: bytes) -> list[int]:
    return [offset + 1 + i for offset, _, _ in top_level_records(data) for i in range(8)]


def footer_area(data: bytes) -> list[int]:
    return list(range(footer_offset(data), len(data)))


@FUZZ
@given(flips=st.lists(st.tuples(st.integers(min_value=0, max_value=10**9), st.integers(0, 7)), min_size=2,
                      max_size=2))
def test_two_bits_flipped_anywhere_read_all_messages_or_are_damage(original, tmp_path, flips):
    data, messages = original
    damaged = bytearray(data)
    for at, bit in flips:
        flip(damaged, at % len(data), bit)
    path = tmp_path / "two.mcap"
    path.write_bytes(bytes(damaged))
    assert_all_or_damage(path, messages)


@FUZZ
@given(footer_at=st.integers(min_value=0), length_at=st.integers(min_value=0), bits=st.tuples(st.integers(0, 7),
                                                                                           st.integers(0, 7)))
def test_a_bit_of_the_footer_area_and_one_of_any_length_read_all_messages_or_are_damage(original, tmp_path,
                                                                                       footer_at, length_at, bits):
    data, messages = original
    footer, lengths = footer_area(data), length_bytes(data)
    damaged = bytearray(data)
    flip(damaged, footer[footer_at % len(footer)], bits[0])
    flip(damaged, lengths[length_at % len(lengths)], bits[1])
    path = tmp_path / "footer_length.mcap"
    path.write_bytes(bytes(damaged))
    assert_all_or_damage(path, messages)

