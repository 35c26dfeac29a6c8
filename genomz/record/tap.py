"""Recording where the samples are made: each process logs what it publishes, merged afterwards.

A recorder that subscribes to everything receives every sample a second time: on a lockstep
deployment that is 10 of the 18 receptions of a tick, each a wake-up of the recorder's threads,
and every publication goes out on one more link. A launched deployment records instead through
taps: every process appends the samples its out ports and traces publish, and the clock master
its ticks, to a tap file of the run folder (``<process>.tap``), with the wall time of
publication; when the deployment has stopped, the launcher merges the taps, in time order, into
the MCAP file of DESIGN §8 (the same channels, schemas and metadata as the recorder writes).

A tap is a MessagePack stream of records: ``["interface", key, interface_json]`` once per
hosted component (for the schemas), then ``["sample", key, log_time_ns, data]``. It is flushed
at least every ``FLUSH_PERIOD_S``: a process killed loses at most that much of its tap, and a
tap cut short is read up to its last whole record.
"""

from __future__ import annotations

import heapq
import json
import os
import threading
import time
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import msgpack
import zenoh

from genomz.record.writer import FLUSH_PERIOD_S, RecordingStats, SessionWriter, default_key_exprs

__all__ = ["Tap", "read_tap", "merge_taps", "TAP_SUFFIX"]

TAP_SUFFIX = ".tap"
_INTERFACE, _SAMPLE = "interface", "sample"


class Tap:
    """Appends the samples of the keys ``key_exprs`` match (all when empty) to ``path``."""

    def __init__(self, path: str | os.PathLike[str], key_exprs: Sequence[str] = (),
                 flush_period_s: float = FLUSH_PERIOD_S):
        self.path = Path(path)
        self._exprs = [zenoh.KeyExpr(e) for e in key_exprs]
        self._wanted: dict[str, bool] = {}
        self._lock = threading.Lock()
        self._packer = msgpack.Packer(use_bin_type=True)
        self._file = open(self.path, "ab")
        self._closed = threading.Event()
        self._flusher = threading.Thread(target=self._flush_every, args=(flush_period_s,),
                                         name="tap-flush", daemon=True)
        self._flusher.start()

    def wants(self, key: str) -> bool:
        wanted = self._wanted.get(key)
        if wanted is None:
            wanted = self._wanted[key] = not self._exprs or any(e.intersects(zenoh.KeyExpr(key)) for e in self._exprs)
        return wanted

    def sample(self, key: str, data: bytes) -> None:
        """Log ``data`` as published on ``key`` now."""
        if not self.wants(key):
            return
        with self._lock:
            if not self._file.closed:
                self._file.write(self._packer.pack([_SAMPLE, key, time.time_ns(), data]))

    def interface(self, key: str, interface: Mapping) -> None:
        """Log a component's declaration (``<ns>/<comp>/@interface``), for the schemas."""
        with self._lock:
            self._file.write(self._packer.pack([_INTERFACE, key, json.dumps(interface)]))

    def close(self) -> None:
        self._closed.set()
        self._flusher.join(2)
        with self._lock:
            self._file.close()

    def _flush_every(self, period_s: float) -> None:
        while not self._closed.wait(period_s):
            with self._lock:
                if not self._file.closed:
                    self._file.flush()


def read_tap(path: str | os.PathLike[str]) -> tuple[dict[str, dict], list[tuple[int, str, bytes]]]:
    """A tap's interfaces (by key) and samples ``(log_time_ns, key, data)``, up to its last
    whole record."""
    interfaces: dict[str, dict] = {}
    samples: list[tuple[int, str, bytes]] = []
    unpacker = msgpack.Unpacker(raw=False, strict_map_key=False)
    with open(path, "rb") as f:
        unpacker.feed(f.read())
    try:
        for record in unpacker:
            if record[0] == _SAMPLE:
                samples.append((int(record[2]), str(record[1]), bytes(record[3])))
            elif record[0] == _INTERFACE:
                interfaces[str(record[1])] = json.loads(record[2])
    except (ValueError, TypeError, IndexError, msgpack.UnpackException):
        pass  # a record torn by a kill: what came before stands
    return interfaces, samples


def merge_taps(taps: Iterable[str | os.PathLike[str]], path: str | os.PathLike[str], ns: str,
               key_exprs: Sequence[str] = (), metadata: Mapping[str, Mapping[str, str]] | None = None,
               command: str = "") -> RecordingStats:
    """Write the taps' samples, in time order, into the MCAP file ``path``; ``key_exprs`` are
    what the taps kept (default: everything of ``ns``), stored as the recording's."""
    read = [read_tap(t) for t in taps]
    writer = SessionWriter(path, ns, list(key_exprs) or default_key_exprs(ns), metadata=metadata, command=command)
    for interfaces, _ in read:
        for key, interface in interfaces.items():
            writer.add_interface(key, interface)
    for log_ns, key, data in heapq.merge(*(samples for _, samples in read)):
        writer.write(key, data, log_ns)
    return writer.finish()
