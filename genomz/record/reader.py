"""Reading a recording, also one whose recorder died: what the complete records hold.

A killed recorder leaves a file without summary or footer, its last record cut short. The
reader streams records in file order and stops quietly at the first one that the file does not
hold whole; :attr:`RecordingReader.closed` then stays False.

Messages are parsed one at a time as they are asked for (a chunk is decompressed when its first
message is wanted, its records parsed lazily, message indexes skipped unparsed), so a caller
with deadlines, such as replay, decides when the reading happens.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from io import BytesIO
from typing import Iterator

from mcap.data_stream import ReadDataStream
from mcap.exceptions import InvalidMagic
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import get_chunk_data_stream

from genomz.record.layout import META_RECORDING, KeyInfo, classify_key

__all__ = ["RecordingReader", "RecordedMessage", "recorded_ns", "time_range_ns"]

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")
_MESSAGE_HEADER = struct.Struct("<HIQQ")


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
        self._infos: dict[int, KeyInfo] = {}

    def messages(self) -> Iterator[RecordedMessage]:
        for opcode, body in _complete_records(self.path):
            if opcode == Opcode.CHUNK:
                self.chunks += 1
                yield from self._chunk_messages(body)
            elif opcode == Opcode.FOOTER:
                self.closed = True
            else:
                self._take(opcode, body)

    def _chunk_messages(self, body: bytes) -> Iterator[RecordedMessage]:
        stream, size = get_chunk_data_stream(Chunk.read(_stream(body)))
        data = stream.read(size)
        for opcode, record in _records_in(data):
            if opcode == Opcode.MESSAGE:
                yield self._message(record)
            else:
                self._take(opcode, record)

    def _message(self, record: memoryview) -> RecordedMessage:
        channel_id, sequence, log_time, publish_time = _MESSAGE_HEADER.unpack_from(record)
        message = Message(channel_id=channel_id, log_time=log_time, data=bytes(record[_MESSAGE_HEADER.size:]),
                          publish_time=publish_time, sequence=sequence)
        channel = self.channels[channel_id]
        return RecordedMessage(channel.topic, self._infos[channel_id],
                               self.schemas.get(channel.schema_id), channel, message)

    def _take(self, opcode: int, body: bytes | memoryview) -> None:
        """Keep a schema, channel or metadata record; skip the others (indexes, statistics)."""
        if opcode == Opcode.SCHEMA:
            schema = Schema.read(_stream(body))
            self.schemas[schema.id] = schema
        elif opcode == Opcode.CHANNEL:
            channel = Channel.read(_stream(body))
            self.channels[channel.id] = channel
            self._infos[channel.id] = classify_key(channel.topic)
        elif opcode == Opcode.METADATA:
            self.metadata.append(Metadata.read(_stream(body)))


def _stream(body: bytes | memoryview) -> ReadDataStream:
    return ReadDataStream(BytesIO(body))


def _complete_records(path: str) -> Iterator[tuple[int, bytes]]:
    """``(opcode, body)`` of the file's top-level records, up to the footer, or up to the
    first record that the end of the file cuts short."""
    with open(path, "rb") as f:
        magic = f.read(len(MAGIC))
        if magic != MAGIC:
            raise InvalidMagic(magic)
        while True:
            header = f.read(_RECORD_HEADER.size)
            if len(header) < _RECORD_HEADER.size:
                return
            opcode, length = _RECORD_HEADER.unpack(header)
            body = f.read(length)
            if len(body) < length:
                return
            yield opcode, body
            if opcode == Opcode.FOOTER:
                return


def _records_in(data: bytes) -> Iterator[tuple[int, memoryview]]:
    view = memoryview(data)
    pos, end = 0, len(data)
    while pos + _RECORD_HEADER.size <= end:
        opcode, length = _RECORD_HEADER.unpack_from(view, pos)
        pos += _RECORD_HEADER.size
        yield opcode, view[pos:pos + length]
        pos += length


def recorded_ns(path: str | os.PathLike[str]) -> str:
    """The namespace the recorder was given ('' if the file does not say). The recorder writes
    its metadata before the first chunk, so this reads only the head of the file."""
    for opcode, body in _complete_records(os.fspath(path)):
        if opcode == Opcode.METADATA:
            metadata = Metadata.read(_stream(body))
            if metadata.name == META_RECORDING:
                return metadata.metadata.get("ns", "")
        elif opcode == Opcode.CHUNK:
            break
    return ""


def time_range_ns(path: str | os.PathLike[str]) -> tuple[int, int] | None:
    """First and last log times of the complete chunks, without decompressing them."""
    start = end = None
    for opcode, body in _complete_records(os.fspath(path)):
        if opcode == Opcode.CHUNK:
            chunk_start, chunk_end = struct.unpack_from("<QQ", body)
            start = chunk_start if start is None else min(start, chunk_start)
            end = chunk_end if end is None else max(end, chunk_end)
    return None if start is None else (start, end)
