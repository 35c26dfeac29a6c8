"""The fields of MCAP records, read with bounds, and the extent each record's own fields give.

Every record but a message is made of fixed-size fields and length-prefixed ones, so its fields
say how many bytes it takes: :func:`check_extent` compares that with the length in the record's
header. A flipped bit in a length is then seen at the record it lies in, whether or not the
file holds as many bytes as the length claims (a length that runs past the end of a file that
was not closed is told apart from a file cut short this way: see :mod:`genomz.record.reader`).
MCAP lets a later version of the format append fields to a record; genomz reads what its own
writers (the mcap library's) write, so a record longer than its known fields is damage.
"""

from __future__ import annotations

import struct
import zlib
from typing import Callable

from mcap.opcode import Opcode
from mcap.records import Channel, Metadata, Schema

__all__ = ["Damage", "Fields", "parse_schema", "parse_channel", "parse_metadata", "check_message_index",
           "check_attachment", "check_extent", "record_name", "ChunkHead", "MESSAGE_HEADER"]

MESSAGE_HEADER = struct.Struct("<HIQQ")
"""A message's channel id, sequence, log and publish times; its data is the rest of the record."""


class Damage(Exception):
    """Damage found while parsing, before the reader names the file and counts the messages."""

    def __init__(self, what: str, offset: int):
        super().__init__(what)
        self.what, self.offset = what, offset


# -- extents -----------------------------------------------------------------------------------
_U32_SIZED, _U64_SIZED, _FREE = -4, -8, 0
"""In a layout, besides a number of fixed bytes: a u32 or u64 byte length and that many bytes;
the rest of the record, whatever its size (a message's data)."""
_LAYOUTS: dict[int, tuple[int, ...]] = {
    Opcode.HEADER: (_U32_SIZED, _U32_SIZED),
    Opcode.FOOTER: (20,),
    Opcode.SCHEMA: (2, _U32_SIZED, _U32_SIZED, _U32_SIZED),
    Opcode.CHANNEL: (4, _U32_SIZED, _U32_SIZED, _U32_SIZED),
    Opcode.MESSAGE: (MESSAGE_HEADER.size, _FREE),
    Opcode.CHUNK: (28, _U32_SIZED, _U64_SIZED),
    Opcode.MESSAGE_INDEX: (2, _U32_SIZED),
    Opcode.CHUNK_INDEX: (32, _U32_SIZED, 8, _U32_SIZED, 16),
    Opcode.ATTACHMENT: (16, _U32_SIZED, _U32_SIZED, _U64_SIZED, 4),
    Opcode.ATTACHMENT_INDEX: (40, _U32_SIZED, _U32_SIZED),
    Opcode.STATISTICS: (42, _U32_SIZED),
    Opcode.METADATA: (_U32_SIZED, _U32_SIZED),
    Opcode.METADATA_INDEX: (16, _U32_SIZED),
    Opcode.SUMMARY_OFFSET: (17,),
    Opcode.DATA_END: (4,),
}


def _extent(layout: tuple[int, ...], read: Callable[[int, int], bytes], available: int) -> tuple[int | None, int]:
    """``(exact, at_least)``: the bytes the fields take by their own lengths, read with
    ``read(pos, n)`` from the ``available`` bytes of the record there are; ``exact`` is None
    when a length lies beyond them, or when the record ends in free data."""
    pos = 0
    for part in layout:
        if part == _FREE:
            return None, pos
        if part > 0:
            pos += part
            continue
        if pos - part > available:
            return None, pos - part
        pos += -part + int.from_bytes(read(pos, -part), "little")
    return pos, pos


def check_extent(opcode: int, length: int, read: Callable[[int, int], bytes], available: int, offset: int) -> None:
    """The record's fields take ``length`` bytes, as its header says (for a message, at least
    its header): else its length or one of its fields' lengths is corrupted."""
    exact, at_least = _extent(_LAYOUTS[opcode], read, min(length, available))
    if exact is not None and exact != length or at_least > length:
        takes = f"{exact}" if exact is not None else f"at least {at_least}"
        raise Damage(f"{record_name(opcode)} record claims {length} bytes, its fields take {takes} "
                     f"(a corrupted length)", offset)


def record_name(opcode: int) -> str:
    """``chunk``, ``message index``: what a record of ``opcode`` is."""
    try:
        return Opcode(opcode).name.lower().replace("_", " ")
    except ValueError:
        return f"opcode 0x{opcode:02x}"


# -- fields ----------------------------------------------------------------------------------
class Fields:
    """A record's fields, read in order, each bounded by what is left of the record."""

    def __init__(self, body: memoryview, offset: int, kind: str):
        self._body, self._pos, self._offset, self._kind = body, 0, offset, kind

    def _take(self, length: int, what: str) -> memoryview:
        if length > len(self._body) - self._pos:
            raise Damage(f"{self._kind} record: {what} of {length} bytes runs past the record's end", self._offset)
        part = self._body[self._pos:self._pos + length]
        self._pos += length
        return part

    def u16(self) -> int:
        return int.from_bytes(self._take(2, "a field"), "little")

    def u32(self) -> int:
        return int.from_bytes(self._take(4, "a field"), "little")

    def u64(self) -> int:
        return int.from_bytes(self._take(8, "a field"), "little")

    def sized_bytes(self, length: int) -> memoryview:
        return self._take(length, "a byte string")

    def string(self) -> str:
        raw = self._take(self.u32(), "a string")
        try:
            return str(raw, "utf-8")
        except UnicodeDecodeError:
            raise Damage(f"{self._kind} record: a string that is not UTF-8", self._offset) from None

    def string_map(self) -> dict[str, str]:
        inner = Fields(self._take(self.u32(), "a map"), self._offset, self._kind)
        pairs = {}
        while not inner.done:
            key = inner.string()
            pairs[key] = inner.string()
        return pairs

    @property
    def done(self) -> bool:
        return self._pos >= len(self._body)

    @property
    def offset(self) -> int:
        return self._offset

    def consumed(self) -> memoryview:
        """The bytes read so far."""
        return self._body[:self._pos]

    def end(self) -> None:
        """The record holds nothing after its last field."""
        if not self.done:
            raise Damage(f"{self._kind} record: {len(self._body) - self._pos} bytes after its last field", self._offset)


def parse_schema(fields: Fields) -> Schema:
    schema_id, name, encoding = fields.u16(), fields.string(), fields.string()
    return Schema(id=schema_id, name=name, encoding=encoding, data=bytes(fields.sized_bytes(fields.u32())))


def parse_channel(fields: Fields) -> Channel:
    channel_id, schema_id = fields.u16(), fields.u16()
    topic, encoding = fields.string(), fields.string()
    return Channel(id=channel_id, schema_id=schema_id, topic=topic, message_encoding=encoding,
                   metadata=fields.string_map())


def parse_metadata(fields: Fields) -> Metadata:
    name = fields.string()
    metadata = Metadata(name=name, metadata=fields.string_map())
    fields.end()
    return metadata


class ChunkHead:
    """A chunk's fields (its extent checked): what its records must add up to."""

    def __init__(self, body: memoryview, offset: int):
        fields = Fields(body, offset, "chunk")
        self.offset = offset
        self.start_ns, self.end_ns = fields.u64(), fields.u64()
        self.uncompressed_size, self.crc = fields.u64(), fields.u32()
        self.compression = fields.string()
        self.compressed = fields.sized_bytes(fields.u64())


_MESSAGE_INDEX_HEAD = struct.Struct("<HI")
_MESSAGE_INDEX_ENTRY = struct.Struct("<QQ")
"""A message's log time and its offset in the chunk's records."""


def check_message_index(body: bytes, offset: int, chunk: ChunkHead | None) -> None:
    """Whole entries, each a message inside the chunk before it: an offset within its records,
    a log time within its time range."""
    _, entries_bytes = _MESSAGE_INDEX_HEAD.unpack_from(body)
    if entries_bytes % _MESSAGE_INDEX_ENTRY.size:
        raise Damage(f"message index record of {len(body)} bytes claims {entries_bytes} bytes of entries", offset)
    if chunk is None:
        return
    for log_ns, at in _MESSAGE_INDEX_ENTRY.iter_unpack(memoryview(body)[_MESSAGE_INDEX_HEAD.size:]):
        if at >= chunk.uncompressed_size or not chunk.start_ns <= log_ns <= chunk.end_ns:
            raise Damage(f"message index points outside the chunk at offset {chunk.offset} (a message at byte "
                         f"{at} of its {chunk.uncompressed_size}, logged at {log_ns} ns)", offset)


def check_attachment(fields: Fields) -> None:
    """Its fields whole, and its CRC (when the writer stored one) that of what precedes it."""
    fields.u64(), fields.u64()  # log and create times
    fields.string(), fields.string()  # name, media type
    fields.sized_bytes(fields.u64())
    covered = fields.consumed()
    stored = fields.u32()
    fields.end()
    if stored and zlib.crc32(covered) != stored:
        raise Damage("attachment CRC mismatch", fields.offset)
