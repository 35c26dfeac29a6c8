"""A real recording made by the project's own writer, and everything a reader gives out of one;
where its records lie, and the ``genomz`` command run on it. Imports nothing of the tests' own
(benchmarks/doors/recording.py loads it by path)."""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

from genomz.record.reader import RecordingDamaged, RecordingReader
from genomz.record.writer import SessionWriter
from genomz.transport import pack_sample

ROOT = Path(__file__).resolve().parent.parent
MESSAGES = 600
FLUSH_EVERY = 60
"""Ten chunks or so: damage can land in any of them, or between."""
RECORD_HEADER = struct.Struct("<BQ")
CHUNK, FOOTER = 0x06, 0x02
MAGIC_BYTES = 8


def make_recording(path: Path) -> Path:
    writer = SessionWriter(path, "dmg", ["dmg/**"], metadata={"genomz.deployment": {"path": "d.toml", "text": "x"}})
    for i in range(MESSAGES):
        key = "dmg/demo/port/Mobile" if i % 3 else "dmg/demo/port/Status"
        writer.write(key, pack_sample(i * 0.01, i // 3 + 1, {"position": i * 0.001, "name": f"m{i}"}),
                     1_000_000_000 + i * 10_000_000)
        if i % FLUSH_EVERY == FLUSH_EVERY - 1:
            writer.flush()
    writer.finish()
    return path


def read_everything(path: Path) -> tuple[list[tuple], RecordingReader, RecordingDamaged | None]:
    """Every message the reader gives out, the reader, and the damage it ended on (if any)."""
    reader = RecordingReader(path)
    got = []
    try:
        for m in reader.messages():
            got.append((m.topic, m.message.log_time, m.message.publish_time, m.message.sequence, m.message.data))
    except RecordingDamaged as e:
        return got, reader, e
    return got, reader, None


def top_level_records(data: bytes) -> list[tuple[int, int, int]]:
    """``(offset, opcode, length)`` of a whole file's top-level records."""
    records, pos = [], MAGIC_BYTES
    while pos + RECORD_HEADER.size <= len(data):
        opcode, length = RECORD_HEADER.unpack_from(data, pos)
        records.append((pos, opcode, length))
        pos += RECORD_HEADER.size + length
        if opcode == FOOTER:
            break
    return records


def chunk_offsets(data: bytes) -> list[int]:
    return [offset for offset, opcode, _ in top_level_records(data) if opcode == CHUNK]


def messages_before(data: bytes, cut: int) -> int:
    """How many messages the chunks that end before ``cut`` hold (each chunk FLUSH_EVERY)."""
    return FLUSH_EVERY * sum(1 for offset, opcode, length in top_level_records(data)
                             if opcode == CHUNK and offset + RECORD_HEADER.size + length <= cut)


def genomz(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "genomz.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)


def assert_one_line_error(done: subprocess.CompletedProcess, verb: str, *words: str) -> str:
    assert done.returncode == 1, done.stdout + done.stderr
    assert "Traceback" not in done.stderr + done.stdout
    errors = [line for line in done.stderr.splitlines() if line.startswith(f"genomz {verb}: ")]
    assert len(errors) == 1, done.stderr
    assert all(w in errors[0] for w in words), errors[0]
    return errors[0]
