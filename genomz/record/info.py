"""``genomz info``: what a recording holds, from its messages (so also when it was not closed)."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field

from genomz.record.layout import META_INTERFACE, GapCounter, sample_stamp
from genomz.record.reader import RecordingDamaged, RecordingReader
from genomz.table import table

__all__ = ["ChannelSummary", "RecordingSummary", "summarize", "format_summary"]

_LONG_VALUE_CHARS = 72
MIN_RATE_MESSAGES = 3
"""The fewest messages a rate is computed from: two messages close together make no rate."""


@dataclass
class ChannelSummary:
    topic: str
    kind: str
    schema: str
    count: int = 0
    bytes: int = 0
    first_ns: int = 0
    last_ns: int = 0
    gaps: int = 0

    @property
    def rate_hz(self) -> float | None:
        """Messages a second, from the first to the last; None from fewer than MIN_RATE_MESSAGES."""
        span_s = (self.last_ns - self.first_ns) / 1e9
        return (self.count - 1) / span_s if self.count >= MIN_RATE_MESSAGES and span_s > 0 else None


@dataclass
class RecordingSummary:
    path: str
    closed: bool
    chunks: int
    channels: list[ChannelSummary] = field(default_factory=list)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    cut_at: int | None = None
    """Where a file that was not closed ends (its first incomplete record)."""
    damage: str | None = None
    """What is wrong with the file and where: the summary is then of what came before."""

    @property
    def messages(self) -> int:
        return sum(c.count for c in self.channels)

    @property
    def start_ns(self) -> int:
        return min((c.first_ns for c in self.channels if c.count), default=0)

    @property
    def end_ns(self) -> int:
        return max((c.last_ns for c in self.channels if c.count), default=0)

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    def to_json(self) -> dict:
        return {"path": self.path, "closed": self.closed, "chunks": self.chunks,
                "cut_at": self.cut_at, "damage": self.damage,
                "messages": self.messages, "duration_s": self.duration_s,
                "start_ns": self.start_ns, "end_ns": self.end_ns,
                "channels": [asdict(c) | {"rate_hz": c.rate_hz} for c in self.channels],
                "metadata": [{"name": n, "data": d} for n, d in self.metadata]}


def summarize(path: str | os.PathLike[str]) -> RecordingSummary:
    """What ``path`` holds; of a damaged file, what comes before the damage (``damage`` set)."""
    reader = RecordingReader(path)
    channels: dict[int, ChannelSummary] = {}
    gaps: dict[int, GapCounter] = {}
    try:
        _count(reader, channels, gaps)
    except RecordingDamaged as e:
        damage = str(e)
    else:
        damage = None
    for cid, c in channels.items():
        c.gaps = gaps[cid].missing
    return RecordingSummary(reader.path, reader.closed, reader.chunks,
                            sorted(channels.values(), key=lambda c: c.topic),
                            [(m.name, dict(m.metadata)) for m in reader.metadata], reader.cut_at, damage)


def _count(reader: RecordingReader, channels: dict[int, ChannelSummary], gaps: dict[int, GapCounter]) -> None:
    for m in reader.messages():
        cid = m.channel.id
        if cid not in channels:
            channels[cid] = ChannelSummary(m.topic, m.info.kind.value,
                                           m.schema.name if m.schema else "", first_ns=m.message.log_time)
            gaps[cid] = GapCounter()
        c = channels[cid]
        c.count += 1
        c.bytes += len(m.message.data)
        c.last_ns = m.message.log_time
        stamp = sample_stamp(m.message.data)
        if stamp is not None:
            gaps[cid].observe(stamp[1])


def format_summary(s: RecordingSummary) -> str:
    if s.damage:
        state = f"DAMAGED: what comes before the damage ({s.chunks} complete chunks): {s.damage}"
    elif s.closed:
        state = "closed properly"
    else:
        state = (f"NOT closed properly (the recorder died, or the file was cut at offset {s.cut_at}): "
                 f"{s.messages} messages read, all that its {s.chunks} complete chunks hold")
    lines = [f"file:      {s.path}", f"state:     {state}",
             f"duration:  {s.duration_s:.3f} s", f"messages:  {s.messages}", "channels:"]
    rows = [("topic", "count", "rate Hz", "gaps", "schema")]
    rows += [(_printable(c.topic), str(c.count), "-" if c.rate_hz is None else f"{c.rate_hz:.1f}", str(c.gaps),
              _printable(c.schema))
             for c in s.channels]
    lines += table(rows, right=(1, 2, 3))
    lines.append("metadata:")
    for name, data in s.metadata:
        if name == META_INTERFACE:
            lines.append(f"  {name}: {_shorten(data.get('ns', ''))}/{_shorten(data.get('component', ''))} "
                         f"digest {_shorten(data.get('digest', ''))}")
        else:
            lines.append(f"  {_shorten(name)}:")
            lines += [f"    {_shorten(k)}: {_shorten(v)}" for k, v in data.items()]
    return "\n".join(lines)


def _shorten(text: str) -> str:
    one_line = _printable(" ".join(text.split()))
    return one_line if len(one_line) <= _LONG_VALUE_CHARS else one_line[:_LONG_VALUE_CHARS - 1] + "…"


def _printable(text: str) -> str:
    """Without the control characters a file may hold (a terminal would obey them)."""
    return "".join(ch if ch.isprintable() else "?" for ch in text)
