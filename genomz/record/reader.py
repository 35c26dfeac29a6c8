"""Reading a recording, also one whose recorder died: what the complete records hold.

A killed recorder leaves a file without summary or footer, its last record cut short. The
reader streams records in file order and stops quietly at the first one that the file does not
hold whole; :attr:`RecordingReader.closed` then stays False and :attr:`RecordingReader.cut_at`
says where the file ends.

Every byte of the file is checked before it is trusted: a length is compared with what is left
of the file (or of its chunk) before anything is read or allocated, and with what the record's
own fields take (:func:`~genomz.record.records.check_extent`), a chunk's CRC is checked before
any of its messages is given out, the data section's and the summary's CRCs (when the writer
stored them) are checked when the reader reaches them, and every field is parsed with bounds.
What the records say of each other must agree too: a message index points inside the chunk
before it, a chunk's messages lie within its time range, the summary's chunk indexes and
statistics count the chunks and messages the data section holds.

Anything else than a file cut short is damage: :class:`RecordingDamaged`, raised from
:meth:`RecordingReader.messages` once what came before it was given out, says what and where in
one line. A file is cut short only where its last record runs past its end with fields that
agree with its length (a length that a flipped bit made run past the end is damage, even when
the footer is damaged too), and only if it does not end as a closed file does, with the closing
magic or a footer record's header; a record that such a file does not hold whole is damage.

Messages are parsed one at a time as they are asked for (a chunk is decompressed when its first
message is wanted, its records parsed lazily), so a caller with deadlines, such as replay,
decides when the reading happens.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from dataclasses import dataclass
from typing import BinaryIO, Callable, Iterator

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Metadata, Schema

from genomz.record.layout import META_RECORDING, KeyInfo, classify_key
from genomz.record.records import (
    MESSAGE_HEADER, ChunkHead, Damage, Fields, check_attachment, check_extent, check_message_index, parse_channel,
    parse_metadata, parse_schema, record_name,
)
from genomz.excerpt import excerpt

__all__ = ["RecordingReader", "RecordedMessage", "RecordingDamaged", "RecordingContents", "recorded_ns",
           "recording_contents", "time_range_ns", "MAX_CHUNK_BYTES"]

MAGIC = b"\x89MCAP0\r\n"
MAX_CHUNK_BYTES = 256 * 2**20
"""The most a chunk may hold once decompressed. genomz writes 1 MiB chunks (one message more at
most); a chunk that claims more is refused before anything is allocated for it."""
_RECORD_HEADER = struct.Struct("<BQ")
_CHUNK_TIMES = struct.Struct("<QQ")
_FOOTER = struct.Struct("<QQI")
_FOOTER_RECORD_BYTES = _RECORD_HEADER.size + _FOOTER.size
_CHUNK_INDEX_PLACE = struct.Struct("<16xQQ")
"""A chunk index's chunk start offset and chunk length (after the chunk's two times)."""
_STATISTICS_MESSAGES = struct.Struct("<Q")
_STATISTICS_CHUNKS = struct.Struct("<22xI")
"""The statistics' chunk count (after the message count and the other counts)."""
_IN_CHUNK = frozenset({Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE})
_IN_DATA = frozenset({Opcode.CHUNK, Opcode.MESSAGE_INDEX, Opcode.METADATA, Opcode.ATTACHMENT,
                      Opcode.DATA_END, Opcode.FOOTER})
"""Where each record may be (a bit flipped in an opcode must not make a record another one that
reads): in the data section, these, and before its first chunk, what chunks hold too; in the
summary, only what the summary holds."""
_IN_SUMMARY = frozenset({Opcode.SCHEMA, Opcode.CHANNEL, Opcode.STATISTICS, Opcode.CHUNK_INDEX,
                         Opcode.ATTACHMENT_INDEX, Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET,
                         Opcode.FOOTER})
_READ_BLOCK_BYTES = 1 << 20


class RecordingDamaged(McapError):
    """A recording that is not what an MCAP writer writes: what is wrong and where, in one line.
    ``messages``: how many messages were read (and given out) before the damage."""

    def __init__(self, path: str, what: str, offset: int, messages: int = 0):
        self.path, self.what, self.offset, self.messages = path, what, offset, messages
        super().__init__(f"{path}: {what} at offset {offset} (after {messages} messages)")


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
        self.messages_read = 0
        self.cut_at: int | None = None
        """Where a file that was not closed ends: the offset of its first incomplete record."""
        self._infos: dict[int, KeyInfo] = {}

    def messages(self) -> Iterator[RecordedMessage]:
        """Every message, in file order; :class:`RecordingDamaged` at the first damage."""
        scan = _Scan(self.path)
        try:
            for offset, opcode, body in scan.records():
                if opcode == Opcode.CHUNK:
                    for message in self._chunk_messages(offset, body):
                        self.messages_read += 1
                        yield message
                    self.chunks += 1
                elif opcode == Opcode.MESSAGE:
                    message = self._message(offset, memoryview(body))
                    self.messages_read += 1
                    yield message
                elif opcode == Opcode.FOOTER:
                    self.closed = True
                else:
                    self._take(offset, opcode, memoryview(body))
        except Damage as e:
            raise RecordingDamaged(self.path, e.what, e.offset, self.messages_read) from None
        self.cut_at = scan.cut_at

    def _chunk_messages(self, offset: int, body: bytes) -> Iterator[RecordedMessage]:
        head = ChunkHead(memoryview(body), offset)
        data = _chunk_records(head)
        view = memoryview(data)
        pos = 0
        while pos < len(data):
            where = f"(byte {pos} of its records)"  # the damage is the chunk's, at ``offset``
            if pos + _RECORD_HEADER.size > len(data):
                raise Damage(f"chunk's last record cut short {where}", offset)
            opcode, length = _RECORD_HEADER.unpack_from(view, pos)
            pos += _RECORD_HEADER.size
            if length > len(data) - pos:
                raise Damage(f"chunk's record of {length} bytes overruns it {where}", offset)
            if opcode not in _IN_CHUNK:
                raise Damage(f"chunk holds a record of opcode 0x{opcode:02x} {where}", offset)
            record = view[pos:pos + length]
            pos += length
            if opcode == Opcode.MESSAGE:
                message = self._message(offset, record)
                if not head.start_ns <= message.message.log_time <= head.end_ns:
                    raise Damage(f"chunk's message logged at {message.message.log_time} ns, outside the chunk's "
                                 f"{head.start_ns}..{head.end_ns} ns {where}", offset)
                yield message
            else:
                check_extent(opcode, length, lambda at, n: record[at:at + n], length, offset)
                self._take(offset, opcode, record)

    def _message(self, offset: int, record: memoryview) -> RecordedMessage:
        if len(record) < MESSAGE_HEADER.size:
            raise Damage(f"message record of {len(record)} bytes (the header alone takes {MESSAGE_HEADER.size})",
                         offset)
        channel_id, sequence, log_time, publish_time = MESSAGE_HEADER.unpack_from(record)
        channel = self.channels.get(channel_id)
        if channel is None:
            raise Damage(f"message on channel {channel_id}, which no channel record declared", offset)
        message = Message(channel_id=channel_id, log_time=log_time, data=bytes(record[MESSAGE_HEADER.size:]),
                          publish_time=publish_time, sequence=sequence)
        return RecordedMessage(channel.topic, self._infos[channel_id],
                               self.schemas.get(channel.schema_id), channel, message)

    def _take(self, offset: int, opcode: int, body: memoryview) -> None:
        """Keep a schema, channel or metadata record, check the statistics' message count; skip
        the others (indexes).
        A schema or a channel declared again must be the same."""
        if opcode == Opcode.SCHEMA:
            schema = parse_schema(Fields(body, offset, "schema"))
            if self.schemas.setdefault(schema.id, schema) != schema:
                raise Damage(f"schema {schema.id} declared again, differently", offset)
        elif opcode == Opcode.CHANNEL:
            channel = parse_channel(Fields(body, offset, "channel"))
            if channel.schema_id and channel.schema_id not in self.schemas:
                raise Damage(f"channel {excerpt(channel.topic)} on schema {channel.schema_id}, which no "
                             f"schema record declared", offset)
            if self.channels.setdefault(channel.id, channel) != channel:
                raise Damage(f"channel {channel.id} declared again, differently", offset)
            self._infos[channel.id] = classify_key(channel.topic)
        elif opcode == Opcode.METADATA:
            self.metadata.append(parse_metadata(Fields(body, offset, "metadata")))
        elif opcode == Opcode.STATISTICS:
            (count,) = _STATISTICS_MESSAGES.unpack_from(body)
            if count != self.messages_read:
                raise Damage(f"statistics count {count} messages, the chunks hold {self.messages_read}", offset)


# -- the file's records ------------------------------------------------------------------------
class _Scan:
    """The top-level records of a file, each length checked against what is left of the file,
    the data section's and the summary's CRCs checked where the file has them."""

    def __init__(self, path: str):
        self.path = path
        self.cut_at: int | None = None
        self._data_crc = zlib.crc32(MAGIC)
        """Of the magic and every record before the data end record, as the writer computes it."""
        self._summary_crc = 0
        self._in_summary = False
        self._chunked = False
        self._previous = Opcode.HEADER
        self._chunk: ChunkHead | None = None
        """The last chunk: the message indexes after it point into it."""
        self._chunk_lengths: dict[int, int] = {}
        """Every chunk's record length, by offset: what the summary's chunk indexes must say."""
        self._summary_start = 0

    def records(self) -> Iterator[tuple[int, int, bytes]]:
        """``(offset, opcode, body)`` up to the footer, or up to the first record that the end
        of a file that was not closed cuts short."""
        with open(self.path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            ends_closed = _ends_like_a_closed_file(f, size)
            if not self._starts_with_magic(f, size):
                self.cut_at = 0
                return
            offset = len(MAGIC)
            while True:
                if size - offset < _RECORD_HEADER.size:
                    self._cut(offset, size, ends_closed, "a record header")
                    return
                header = _read_exactly(f, _RECORD_HEADER.size)
                opcode, length = _RECORD_HEADER.unpack(header)
                self._check_opcode(opcode, offset)
                left = size - offset - _RECORD_HEADER.size
                if length > left:
                    self._cut(offset, size, ends_closed, f"a {record_name(opcode)} record of {length} bytes")
                    # cut short inside this record, unless its fields disagree with its length
                    check_extent(opcode, length, _file_bytes(f, offset + _RECORD_HEADER.size), left, offset)
                    return
                body = _read_exactly(f, length)
                check_extent(opcode, length, lambda pos, n: body[pos:pos + n], length, offset)
                self._check_crcs(opcode, header, body, offset)
                if self._in_summary:
                    self._check_summary_record(opcode, body, offset)
                else:
                    self._check_data_record(opcode, body, offset)
                end = offset + _RECORD_HEADER.size + length
                if opcode == Opcode.FOOTER:
                    if self._closes(f, end, size):
                        yield offset, opcode, body
                    return
                yield offset, opcode, body
                offset = end

    def _starts_with_magic(self, f: BinaryIO, size: int) -> bool:
        """True if the file starts with the magic; False if it is cut short inside it."""
        if size == 0:
            raise Damage("empty file (0 bytes): nothing was recorded", 0)
        magic = f.read(len(MAGIC))
        if magic != MAGIC[:len(magic)]:
            raise Damage("not an MCAP file (no MCAP magic)", 0)
        return len(magic) == len(MAGIC)

    def _check_opcode(self, opcode: int, offset: int) -> None:
        """The record may be here: a header first, then what its section holds."""
        if offset == len(MAGIC):
            if opcode != Opcode.HEADER:
                raise Damage(f"first record is opcode 0x{opcode:02x}, not a header", offset)
            return
        if self._in_summary:
            allowed = _IN_SUMMARY
        else:
            allowed = _IN_DATA if self._chunked else _IN_DATA | _IN_CHUNK
            self._chunked |= opcode == Opcode.CHUNK
        if opcode not in allowed:
            where = "the summary" if self._in_summary else "the data section" + (" after a chunk" if self._chunked else "")
            raise Damage(f"record of opcode 0x{opcode:02x} in {where}", offset)

    def _check_data_record(self, opcode: int, body: bytes, offset: int) -> None:
        """A record the readers skip must still be whole and where it may be: a chunk whose
        opcode a flipped bit made a message index (or an attachment, metadata, a data end)
        would otherwise vanish, and the next chunk's messages follow as if nothing were
        missing; the data section's CRC would tell only at its end."""
        if opcode == Opcode.CHUNK:
            self._chunk = ChunkHead(memoryview(body), offset)
            self._chunk_lengths[offset] = len(body)
        elif opcode == Opcode.MESSAGE_INDEX:
            if self._previous not in (Opcode.CHUNK, Opcode.MESSAGE_INDEX):
                raise Damage(f"message index after a record of opcode 0x{self._previous:02x}, not a chunk", offset)
            check_message_index(body, offset, self._chunk)
        elif opcode == Opcode.ATTACHMENT:
            check_attachment(Fields(memoryview(body), offset, "attachment"))
        elif opcode == Opcode.METADATA:
            parse_metadata(Fields(memoryview(body), offset, "metadata"))
        self._previous = opcode

    def _check_summary_record(self, opcode: int, body: bytes, offset: int) -> None:
        """The summary's chunk indexes and statistics agree with the chunks the file holds."""
        if opcode == Opcode.CHUNK_INDEX:
            chunk_offset, chunk_bytes = _CHUNK_INDEX_PLACE.unpack_from(body)
            if self._chunk_lengths.get(chunk_offset, -1) + _RECORD_HEADER.size != chunk_bytes:
                raise Damage(f"chunk index of a {chunk_bytes}-byte chunk at offset {chunk_offset}, which the "
                             f"data section does not hold", offset)
        elif opcode == Opcode.STATISTICS:
            (chunks,) = _STATISTICS_CHUNKS.unpack_from(body)
            if chunks != len(self._chunk_lengths):
                raise Damage(f"statistics count {chunks} chunks, the data section holds {len(self._chunk_lengths)}",
                             offset)

    def _cut(self, offset: int, size: int, ends_closed: bool, what: str) -> None:
        """The file ends inside a record: a file cut short, or (for a file that ends as a closed
        one does) a corrupted length."""
        if ends_closed:
            raise Damage(f"{what} runs past the end of the file ({size} bytes)", offset)
        self.cut_at = offset

    def _check_crcs(self, opcode: int, header: bytes, body: bytes, offset: int) -> None:
        if opcode == Opcode.DATA_END:
            self._check_data_end(body, offset)
            self._in_summary = True
            self._summary_start = offset + _RECORD_HEADER.size + len(body)
        elif opcode == Opcode.FOOTER:
            self._check_footer(header, body, offset)
        elif self._in_summary:
            self._summary_crc = zlib.crc32(body, zlib.crc32(header, self._summary_crc))
        else:
            self._data_crc = zlib.crc32(body, zlib.crc32(header, self._data_crc))

    def _check_data_end(self, body: bytes, offset: int) -> None:
        if self._in_summary:
            raise Damage("a second data end record", offset)
        (stored,) = struct.unpack_from("<I", body)
        if stored and stored != self._data_crc:
            raise Damage(f"data section CRC mismatch (stored {stored:08x}, computed {self._data_crc:08x})", offset)

    def _check_footer(self, header: bytes, body: bytes, offset: int) -> None:
        summary_start, _, stored = _FOOTER.unpack_from(body)
        if summary_start not in (0, self._summary_start):
            raise Damage(f"footer says the summary starts at offset {summary_start}, not "
                         f"{self._summary_start}", offset)
        computed = zlib.crc32(body[:16], zlib.crc32(header, self._summary_crc))
        if stored and stored != computed:
            raise Damage(f"summary CRC mismatch (stored {stored:08x}, computed {computed:08x})", offset)

    def _closes(self, f: BinaryIO, offset: int, size: int) -> bool:
        """True if the closing magic ends the file; False if the file is cut short inside it."""
        closing = f.read(len(MAGIC))
        if len(closing) < len(MAGIC) and MAGIC.startswith(closing):
            self.cut_at = offset
            return False
        if closing != MAGIC:
            raise Damage("no MCAP magic after the footer", offset)
        if size > offset + len(MAGIC):
            raise Damage(f"{size - offset - len(MAGIC)} bytes after the closing magic", offset + len(MAGIC))
        return True


def _ends_like_a_closed_file(f: BinaryIO, size: int) -> bool:
    """Whether the file ends with a footer record's header or the closing magic, where a closed
    file has them (a file cut short ends with neither, a flipped bit spoils one at most): a
    record that runs past its end is then a corrupted length, not a file cut short."""
    if size < len(MAGIC) * 2 + _FOOTER_RECORD_BYTES:
        return False
    f.seek(size - len(MAGIC) - _FOOTER_RECORD_BYTES)
    tail = f.read(len(MAGIC) + _FOOTER_RECORD_BYTES)
    f.seek(0)
    opcode, length = _RECORD_HEADER.unpack_from(tail)
    return tail.endswith(MAGIC) or (opcode == Opcode.FOOTER and length == _FOOTER.size)


def _file_bytes(f: BinaryIO, start: int) -> Callable[[int, int], bytes]:
    """``read(pos, n)``: the ``n`` bytes at ``start + pos`` (what the file holds of them)."""
    return lambda pos, n: os.pread(f.fileno(), n, start + pos)


def _read_exactly(f: BinaryIO, length: int) -> bytes:
    """``length`` bytes, which the caller knows the file holds (read in blocks, so that a file
    that shrinks meanwhile costs no more than it holds)."""
    if length <= _READ_BLOCK_BYTES:
        data = f.read(length)
    else:
        parts, left = [], length
        while left and (part := f.read(min(left, _READ_BLOCK_BYTES))):
            parts.append(part)
            left -= len(part)
        data = b"".join(parts)
    if len(data) != length:
        raise Damage(f"the file shrank while it was read ({len(data)} of {length} bytes)", f.tell())
    return data


# -- chunks ----------------------------------------------------------------------------------
def _chunk_records(head: ChunkHead) -> bytes:
    """The records a chunk holds, decompressed within its declared size, CRC checked."""
    if head.uncompressed_size > MAX_CHUNK_BYTES:
        raise Damage(f"chunk claims {head.uncompressed_size} bytes uncompressed (at most {MAX_CHUNK_BYTES})",
                     head.offset)
    data = _decompress(head.compression, head.compressed, head.uncompressed_size, head.offset)
    if head.crc and zlib.crc32(data) != head.crc:
        raise Damage("chunk CRC mismatch", head.offset)
    return data


def _decompress(compression: str, data: memoryview, size: int, offset: int) -> bytes:
    """Exactly ``size`` bytes out of ``data``, never more allocated than ``size`` + 1."""
    if compression == "":
        out = bytes(data)
    elif compression == "zstd":
        out = _zstd_at_most(data, size + 1, offset)
    elif compression == "lz4":
        out = _lz4_at_most(data, size + 1, offset)
    else:
        raise Damage(f"chunk compressed with {excerpt(compression)}, which genomz does not read", offset)
    if len(out) != size:
        raise Damage(f"chunk holds {'more than ' if len(out) > size else ''}{min(len(out), size)} bytes "
                     f"uncompressed, not the {size} it claims", offset)
    return out


def _zstd_at_most(data: memoryview, limit: int, offset: int) -> bytes:
    import zstandard

    try:
        reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data), read_across_frames=True)
        parts, left = [], limit
        while left and (part := reader.read(left)):
            parts.append(part)
            left -= len(part)
        return b"".join(parts)
    except zstandard.ZstdError as e:
        raise Damage(f"chunk's zstd data is corrupt ({e})", offset) from None


def _lz4_at_most(data: memoryview, limit: int, offset: int) -> bytes:
    import lz4.frame

    try:
        return lz4.frame.LZ4FrameDecompressor().decompress(bytes(data), max_length=limit)
    except RuntimeError as e:
        raise Damage(f"chunk's lz4 data is corrupt ({e})", offset) from None


# -- quick looks -------------------------------------------------------------------------------
def recorded_ns(path: str | os.PathLike[str]) -> str:
    """The namespace the recorder was given ('' if the file does not say). The recorder writes
    its metadata before the first chunk, so this reads only the head of the file.
    :class:`RecordingDamaged` if the head is damaged."""
    path = os.fspath(path)
    try:
        for offset, opcode, body in _Scan(path).records():
            if opcode == Opcode.METADATA:
                metadata = parse_metadata(Fields(memoryview(body), offset, "metadata"))
                if metadata.name == META_RECORDING:
                    return metadata.metadata.get("ns", "")
            elif opcode == Opcode.CHUNK:
                break
    except Damage as e:
        raise RecordingDamaged(path, e.what, e.offset) from None
    return ""


def time_range_ns(path: str | os.PathLike[str]) -> tuple[int, int] | None:
    """First and last log times of the complete chunks, without decompressing them (their
    contents are checked when the messages are read)."""
    path = os.fspath(path)
    start = end = None
    try:
        for offset, opcode, body in _Scan(path).records():
            if opcode == Opcode.CHUNK:
                if len(body) < _CHUNK_TIMES.size:
                    raise Damage(f"chunk record of {len(body)} bytes", offset)
                chunk_start, chunk_end = _CHUNK_TIMES.unpack_from(body)
                start = chunk_start if start is None else min(start, chunk_start)
                end = chunk_end if end is None else max(end, chunk_end)
    except Damage as e:
        raise RecordingDamaged(path, e.what, e.offset) from None
    return None if start is None else (start, end)


@dataclass(frozen=True)
class RecordingContents:
    """A recording's channels (topics) and metadata records, without its messages."""

    topics: list[str]
    metadata: list[Metadata]


def recording_contents(path: str | os.PathLike[str]) -> RecordingContents:
    """The channels and metadata of ``path``: from its top-level records and summary when it
    was closed (no chunk is decompressed), else from reading all of it. Of a damaged file, what
    comes before the damage (whoever reads the messages says where the damage is)."""
    path = os.fspath(path)
    try:
        contents = _closed_file_contents(path)
    except Damage:
        contents = None
    if contents is not None:
        return contents
    reader = RecordingReader(path)
    try:
        for _ in reader.messages():
            pass
    except RecordingDamaged:
        pass
    return RecordingContents(sorted({c.topic for c in reader.channels.values()}), reader.metadata)


def _closed_file_contents(path: str) -> RecordingContents | None:
    """The contents from the top-level records, if the file ends with its footer and a summary
    that lists its channels; else None."""
    topics, metadata, closed = set(), [], False
    for offset, opcode, body in _Scan(path).records():
        if opcode == Opcode.CHANNEL:
            topics.add(parse_channel(Fields(memoryview(body), offset, "channel")).topic)
        elif opcode == Opcode.METADATA:
            metadata.append(parse_metadata(Fields(memoryview(body), offset, "metadata")))
        elif opcode == Opcode.FOOTER:
            closed = True
    return RecordingContents(sorted(topics), metadata) if closed and topics else None
