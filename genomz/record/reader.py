"""Reading a recording, also one whose recorder died: what the complete records hold.

A killed recorder leaves a file without summary or footer, its last record cut short. The
reader streams records in file order and stops quietly at the first one that the file does not
hold whole; :attr:`RecordingReader.closed` then stays False.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import BinaryIO, Iterator

from mcap.exceptions import EndOfFile
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from genomz.record.layout import META_RECORDING, KeyInfo, classify_key

__all__ = ["RecordingReader", "RecordedMessage", "recorded_ns", "time_range_ns"]


class _WholeReads:
    """A file whose short reads raise :class:`EndOfFile`: a record cut by the end of the file
    is never parsed half."""

    def __init__(self, f: BinaryIO):
        self._f = f

    def read(self, n: int) -> bytes:
        data = self._f.read(n)
        if len(data) < n:
            raise EndOfFile()
        return data


@dataclass(frozen=True)
class RecordedMessage:
    topic: str
    info: KeyInfo
    schema: Schema | None
    channel: Channel
    message: Message


class RecordingReader:
    """Streams a recording's messages in file order (the recorder writes them in log-time
    order); schemas, channels and metadata are collected on the way."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = os.fspath(path)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: list[Metadata] = []
        self.closed = False
        """True once the footer was read: the recorder stopped properly."""
        self.chunks = 0
        """Complete chunks read."""

    def messages(self) -> Iterator[RecordedMessage]:
        infos: dict[int, KeyInfo] = {}
        for r in self._flat_records():
            if isinstance(r, Message):
                channel = self.channels[r.channel_id]
                yield RecordedMessage(channel.topic, infos[channel.id],
                                      self.schemas.get(channel.schema_id), channel, r)
            elif isinstance(r, Channel):
                self.channels[r.id] = r
                infos[r.id] = classify_key(r.topic)
            elif isinstance(r, Schema):
                self.schemas[r.id] = r
            elif isinstance(r, Metadata):
                self.metadata.append(r)
            elif isinstance(r, Footer):
                self.closed = True

    def _flat_records(self) -> Iterator[object]:
        for record in _complete_records(self.path):
            if isinstance(record, Chunk):
                self.chunks += 1
                yield from breakup_chunk(record)
            else:
                yield record

    def read_all(self) -> list[RecordedMessage]:
        return list(self.messages())

    def metadata_named(self, name: str) -> list[dict[str, str]]:
        return [dict(m.metadata) for m in self.metadata if m.name == name]

    def schema_json(self, schema: Schema | None) -> dict:
        return json.loads(schema.data) if schema is not None and schema.data else {}


def _complete_records(path: str) -> Iterator[object]:
    """The file's records, chunks left whole, up to the first one cut by the end of the file."""
    with open(path, "rb") as f:
        records = StreamReader(_WholeReads(f), emit_chunks=True).records  # type: ignore[arg-type]
        try:
            yield from records
        except EndOfFile:
            return


def recorded_ns(path: str | os.PathLike[str]) -> str:
    """The namespace the recorder was given ('' if the file does not say). The recorder writes
    its metadata before the first chunk, so this reads only the head of the file."""
    for record in _complete_records(os.fspath(path)):
        if isinstance(record, Metadata) and record.name == META_RECORDING:
            return record.metadata.get("ns", "")
        if isinstance(record, Chunk):
            break
    return ""


def time_range_ns(path: str | os.PathLike[str]) -> tuple[int, int] | None:
    """First and last log times of the complete chunks, without decompressing them."""
    start = end = None
    for record in _complete_records(os.fspath(path)):
        if isinstance(record, Chunk):
            start = record.message_start_time if start is None else min(start, record.message_start_time)
            end = record.message_end_time if end is None else max(end, record.message_end_time)
    return None if start is None else (start, end)
