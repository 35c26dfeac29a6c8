"""``genomz export``: a recording as JSON messages with their JSON Schemas, for Foxglove.

Same channels, times and metadata; each message decoded from MessagePack and written as a JSON
object: a sample ``[timestamp_s, seq, value]`` becomes ``{"timestamp_s", "seq", "value"}``,
anything else ``{"value": ...}`` (:func:`genomz.record.layout.json_message_of`). Byte strings
become base64 text; NaN and infinities, which JSON lacks, become null.
"""

from __future__ import annotations

import base64
import json
import math
import os
import sys
from dataclasses import dataclass
from typing import Any

import mcap.writer

import genomz
from genomz.record.layout import JSON_ENCODING, SCHEMA_ENCODING, json_message_of, json_schema_of
from genomz.record.output import written_at_the_end
from genomz.record.reader import RecordingDamaged, RecordingReader
from genomz.excerpt import excerpt
from genomz.types import decode

__all__ = ["ExportStats", "export_json", "META_EXPORT"]

META_EXPORT = "genomz.export"


@dataclass
class ExportStats:
    messages: int = 0
    skipped: int = 0
    """Messages that were not MessagePack, or did not fit their schema's framing."""
    source_closed: bool = True
    damage: RecordingDamaged | None = None
    """The source's damage: what came before it was exported."""


def export_json(source: str | os.PathLike[str], output: str | os.PathLike[str], force: bool = False) -> ExportStats:
    """Export ``source`` into ``output``, written whole or not at all (it appears once complete;
    an existing one is replaced only with ``force``). Of a damaged source, what comes before
    the damage is exported, and ``stats.damage`` says what."""
    reader = RecordingReader(source)
    stats = ExportStats()
    with written_at_the_end(output, force) as f:
        writer = mcap.writer.Writer(f, enable_data_crcs=True)
        writer.start(library=f"genomz {genomz.__version__}")
        try:
            _export_messages(reader, writer, stats)
        except RecordingDamaged as e:
            stats.damage = e
        stats.source_closed = reader.closed
        for record in reader.metadata:
            writer.add_metadata(record.name, dict(record.metadata))
        writer.add_metadata(META_EXPORT, {"source": os.fspath(source),
                                          "source_closed": str(reader.closed).lower(),
                                          "source_damage": str(stats.damage or "")})
        writer.finish()
    return stats


def _export_messages(reader: RecordingReader, writer: mcap.writer.Writer, stats: ExportStats) -> None:
    schemas: dict[int, tuple[int, dict]] = {}
    channels: dict[int, int] = {}
    for m in reader.messages():
        if m.channel.id not in channels:
            channels[m.channel.id] = _open_channel(writer, m.channel, m.schema, schemas)
        recorded = schemas[m.channel.schema_id][1] if m.channel.schema_id in schemas else {}
        text = _json_text(m.message.data, recorded, m.topic)
        if text is None:
            stats.skipped += 1
            continue
        writer.add_message(channels[m.channel.id], log_time=m.message.log_time, data=text,
                           publish_time=m.message.publish_time, sequence=m.message.sequence)
        stats.messages += 1


def _open_channel(writer: mcap.writer.Writer, channel: Any, schema: Any,
                  schemas: dict[int, tuple[int, dict]]) -> int:
    if channel.schema_id not in schemas:
        recorded = _recorded_schema(schema)
        converted = json_schema_of(recorded)
        title = converted.get("title")
        new_id = writer.register_schema(title if isinstance(title, str) else (schema.name if schema else ""),
                                        SCHEMA_ENCODING, json.dumps(converted).encode())
        schemas[channel.schema_id] = (new_id, recorded)
    return writer.register_channel(channel.topic, JSON_ENCODING, schemas[channel.schema_id][0],
                                   dict(channel.metadata))


def _recorded_schema(schema: Any) -> dict:
    """The recorded JSON Schema; {} (any value) for one that is not a JSON object."""
    try:
        recorded = json.loads(schema.data) if schema is not None and schema.data else {}
    except (ValueError, RecursionError):
        print(f"genomz export: schema {excerpt(schema.name)}: not JSON, taken as any value", file=sys.stderr)
        return {}
    return recorded if isinstance(recorded, dict) else {}


def _json_text(data: bytes, recorded_schema: dict, topic: str) -> bytes | None:
    try:
        obj = json_message_of(decode(data), recorded_schema)
        return json.dumps(_json_safe(obj), allow_nan=False).encode()
    except (ValueError, TypeError, RecursionError) as e:
        print(f"genomz export: {excerpt(topic)}: message skipped: {excerpt(str(e))}", file=sys.stderr)
        return None


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (bytes, bytearray)):
        return base64.b64encode(value).decode()
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value
