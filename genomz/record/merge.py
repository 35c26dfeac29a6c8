"""Merging the taps a run left (:mod:`genomz.record.tap`) into one MCAP file, in time order.

Apart from the taps themselves: a process that records through a tap never loads the MCAP
writer; the launcher (or ``genomz merge``) does, once the run has stopped. :class:`TapSamples`
gives what the merged file holds on some keys without writing or reading it (the launcher's
report reads the mission from it while the merge runs: docs/deployment.md).
"""

from __future__ import annotations

import heapq
import os
from pathlib import Path
from typing import Callable, Iterable, Iterator, Mapping, Sequence

from genomz.record.output import written_at_the_end
from genomz.record.tap import read_tap_checked
from genomz.record.writer import RecordingStats, SessionWriter, default_key_exprs

__all__ = ["merge_taps", "merged_samples", "TapSamples"]

PROGRESS_EVERY = 10_000
"""How many samples are written between two calls of ``merge_taps``'s ``progress``."""

TapRead = tuple[dict[str, dict], list[tuple[int, str, bytes]], "str | None"]
"""What :func:`~genomz.record.tap.read_tap_checked` gives of a tap."""


def merge_taps(taps: Iterable[str | os.PathLike[str]], path: str | os.PathLike[str], ns: str,
               key_exprs: Sequence[str] = (), metadata: Mapping[str, Mapping[str, str]] | None = None,
               command: str = "", progress: Callable[[int, int], None] | None = None) -> RecordingStats:
    """Write the taps' samples, in time order, into the MCAP file ``path``; ``key_exprs`` are
    what the taps kept (default: everything of ``ns``), stored as the recording's. ``path``
    appears once complete (never replacing a file); of a damaged tap, what comes before the
    damage is merged, and ``stats.damage`` says what."""
    read = [read_tap_checked(t) for t in taps]
    with written_at_the_end(path) as f:
        writer = SessionWriter(path, ns, list(key_exprs) or default_key_exprs(ns), metadata=metadata,
                               command=command, stream=f)
        for interfaces, _, _ in read:
            for key, interface in interfaces.items():
                writer.add_interface(key, interface)
        total = sum(len(samples) for _, samples, _ in read)
        for written, (log_ns, key, data) in enumerate(merged_samples(read), 1):
            writer.write(key, data, log_ns)
            if progress is not None and written % PROGRESS_EVERY == 0:
                progress(written, total)
        stats = writer.finish()
    stats.damage = [damage for _, _, damage in read if damage]
    return stats


def merged_samples(read: Sequence[TapRead]) -> Iterator[tuple[int, str, bytes]]:
    """The taps' samples ``(log_ns, key, data)`` in the merged file's order, with its log
    times: a sample stamped a few µs before the one merged ahead of it (stamps taken on
    several threads) takes that one's time, so that log times never go back."""
    last_ns = 0
    for log_ns, key, data in heapq.merge(*(samples for _, samples, _ in read)):
        last_ns = max(log_ns, last_ns)
        yield last_ns, key, data


class TapSamples:
    """The samples of a run's taps as :func:`merge_taps` would write them, in memory: the
    same order, the same log times; read from the taps when asked."""

    def __init__(self, taps: Iterable[str | os.PathLike[str]]):
        self.taps = [Path(t) for t in taps]

    def of(self, keys: Iterable[str]) -> dict[str, list[tuple[int, bytes]]]:
        """``{key: [(log_ns, data), ...]}`` for each of ``keys`` (an empty list for a key never
        recorded)."""
        wanted: dict[str, list[tuple[int, bytes]]] = {k: [] for k in keys}
        for log_ns, key, data in merged_samples([read_tap_checked(t) for t in self.taps]):
            samples = wanted.get(key)
            if samples is not None:
                samples.append((log_ns, data))
        return wanted
