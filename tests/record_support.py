"""A real recording made by the project's own writer, and everything a reader gives out of one."""

from __future__ import annotations

from pathlib import Path

from genomz.record.reader import RecordingDamaged, RecordingReader
from genomz.record.writer import SessionWriter
from genomz.transport import pack_sample

MESSAGES = 600
FLUSH_EVERY = 60
"""Ten chunks or so: damage can land in any of them, or between."""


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
