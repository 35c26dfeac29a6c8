"""Recording where the samples are made: each process logs what it publishes, merged afterwards.

A recorder that subscribes to everything receives every sample a second time: on a lockstep
deployment that is 10 of the 18 receptions of a tick, each a wake-up of the recorder's threads,
and every publication goes out on one more link. A launched deployment records instead through
taps: every process appends the samples its out ports and traces publish, and the clock master
its ticks, to a tap file of the run folder (``<process>.tap``), with the wall time of
publication; when the deployment has stopped, the launcher merges the taps, in time order, into
the MCAP file of a recording (the same channels, schemas and metadata as the recorder writes).

A tap is a MessagePack stream of records: ``["interface", key, interface_json]`` once per
hosted component (for the schemas), then ``["sample", key, log_time_ns, data]``. It is flushed
at least every ``FLUSH_PERIOD_S``: a process killed loses at most that much of its tap, and a
tap cut short is read up to its last whole record.
"""

from __future__ import annotations

import dataclasses
import json
import os
import threading
import time
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import msgpack
import zenoh

from genomz.record.stop_notice import RecordingStopped, disk_error_text, say_once, send_stop_notice
from genomz.record.layout import FLUSH_PERIOD_S

__all__ = ["Tap", "read_tap", "read_tap_checked", "TAP_SUFFIX"]

TAP_SUFFIX = ".tap"
_INTERFACE, _SAMPLE = "interface", "sample"
MAX_PENDING_BYTES = 64 * 2**20
"""What a tap keeps in memory for its flusher at most (a disk that stalls): beyond, samples are
dropped and counted."""
CLOSE_TIMEOUT_S = 2.0


class Tap:
    """Appends the samples of the keys ``key_exprs`` match (all when empty) to ``path``.

    Publishing only packs the record into memory; the flusher thread writes it to the disk.
    A disk error (no space, read-only, quota, I/O) stops the tap for good: what reached the
    file stays readable, later samples are dropped and counted (:attr:`dropped`), the error
    never reaches the publisher, and the launcher is told once (:mod:`genomz.record.stop_notice`).
    """

    def __init__(self, path: str | os.PathLike[str], key_exprs: Sequence[str] = (),
                 flush_period_s: float = FLUSH_PERIOD_S):
        self.path = Path(path)
        self._exprs = [zenoh.KeyExpr(e) for e in key_exprs]
        self._wanted: dict[str, bool] = {}
        self._lock = threading.Lock()
        self._packer = msgpack.Packer(use_bin_type=True)
        self._pending = bytearray()
        self._pending_last_ns = 0
        self._opened_ns = self._kept_until_ns = time.time_ns()
        self.dropped = 0
        """Samples that never reached the file: after a disk error, or beyond MAX_PENDING_BYTES."""
        self.stopped: RecordingStopped | None = None
        self._fd: int | None = None
        self._closed = threading.Event()
        self._flusher = threading.Thread(target=self._flush_every, args=(flush_period_s,),
                                         name="tap-flush", daemon=True)
        try:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_CLOEXEC, 0o666)
        except OSError as e:
            self._stop(e)
            return
        self._flusher.start()

    def wants(self, key: str) -> bool:
        wanted = self._wanted.get(key)
        if wanted is None:
            wanted = self._wanted[key] = not self._exprs or any(e.intersects(zenoh.KeyExpr(key)) for e in self._exprs)
        return wanted

    def sample(self, key: str, data: bytes) -> None:
        """Log ``data`` as published on ``key`` now."""
        if self.wants(key):
            now_ns = time.time_ns()
            with self._lock:
                self._append([_SAMPLE, key, now_ns, data], now_ns)

    def interface(self, key: str, interface: Mapping) -> None:
        """Log a component's declaration (``<ns>/<comp>/@interface``), for the schemas."""
        with self._lock:
            self._append([_INTERFACE, key, json.dumps(interface)], self._pending_last_ns)

    def close(self) -> None:
        """Write what is pending and close the file (a stopped tap says how many it dropped)."""
        self._closed.set()
        if self._flusher.is_alive():
            self._flusher.join(CLOSE_TIMEOUT_S)
        if self._fd is not None and not self._flusher.is_alive():
            try:
                os.close(self._fd)
            except OSError as e:
                self._stop(e)
            self._fd = None
        if self.stopped is not None:
            self.stopped = dataclasses.replace(self.stopped, dropped=self.dropped)
            send_stop_notice(self.path.parent, self.stopped)

    def _append(self, record: list, stamp_ns: int) -> None:
        """Under the lock: ``record`` into the pending bytes, or counted as dropped."""
        if self.stopped is not None or self._closed.is_set() or len(self._pending) > MAX_PENDING_BYTES:
            self.dropped += record[0] == _SAMPLE
            return
        self._pending += self._packer.pack(record)
        self._pending_last_ns = stamp_ns

    def _flush_every(self, period_s: float) -> None:
        while not self._closed.wait(period_s):
            self._write_pending()
        self._write_pending()

    def _write_pending(self) -> None:
        with self._lock:
            batch, last_ns = self._pending, self._pending_last_ns
            self._pending = bytearray()
        if not batch or self.stopped is not None:
            return
        written = 0
        try:
            while written < len(batch):
                written += os.write(self._fd, memoryview(batch)[written:])
        except OSError as e:
            self.dropped += _samples_in(batch) - _samples_in(batch[:written])  # the whole ones stay
            self._stop(e)
            return
        self._kept_until_ns = max(self._kept_until_ns, last_ns)

    def _stop(self, e: OSError) -> None:
        """Stop writing for good on a disk error; say so once."""
        with self._lock:
            self.dropped += _samples_in(self._pending)
            self._pending = bytearray()
            if self.stopped is not None:
                return
            self.stopped = RecordingStopped(self.path.name, disk_error_text(e),
                                            (self._kept_until_ns - self._opened_ns) / 1e9, self.dropped)
        say_once(self.stopped)
        send_stop_notice(self.path.parent, self.stopped)


def _samples_in(data: bytes | bytearray) -> int:
    """The whole sample records at the start of ``data`` (a disk error's accounting)."""
    unpacker = msgpack.Unpacker(raw=False, max_buffer_size=max(1, len(data)))
    unpacker.feed(data)
    try:
        return sum(1 for record in unpacker if isinstance(record, list) and record and record[0] == _SAMPLE)
    except (ValueError, TypeError, msgpack.UnpackException):
        return 0


def read_tap(path: str | os.PathLike[str]) -> tuple[dict[str, dict], list[tuple[int, str, bytes]]]:
    """A tap's interfaces (by key) and samples ``(log_time_ns, key, data)``, up to its last
    whole record (or up to its first record that is not a tap record)."""
    interfaces, samples, _ = read_tap_checked(path)
    return interfaces, samples


def read_tap_checked(path: str | os.PathLike[str]) -> tuple[dict[str, dict], list[tuple[int, str, bytes]], str | None]:
    """:func:`read_tap`, and the tap's damage if a record in it is not a tap record (one line:
    the file, the record's number and offset), None for a tap whole or only cut short."""
    interfaces: dict[str, dict] = {}
    samples: list[tuple[int, str, bytes]] = []
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        unpacker = msgpack.Unpacker(f, raw=False, strict_map_key=False, max_buffer_size=max(1, min(size, 2**31 - 1)))
        offset = 0
        try:
            for record in unpacker:
                if not _take_record(record, interfaces, samples):
                    return interfaces, samples, _tap_damage(path, len(samples) + len(interfaces), offset)
                offset = unpacker.tell()
        except (ValueError, TypeError, msgpack.UnpackException, RecursionError):  # TypeError: a list as a map key
            return interfaces, samples, _tap_damage(path, len(samples) + len(interfaces), offset)
    return interfaces, samples, None  # a record torn by a kill: what came before stands


def _tap_damage(path: str | os.PathLike[str], records: int, offset: int) -> str:
    return f"{os.fspath(path)}: record {records + 1} (offset {offset}) is not a tap record"


def _take_record(record: object, interfaces: dict[str, dict], samples: list[tuple[int, str, bytes]]) -> bool:
    """Keep a well-formed record; False for anything else."""
    if not isinstance(record, list) or not record:
        return False
    if record[0] == _SAMPLE and len(record) == 4:
        _, key, log_ns, data = record
        if isinstance(key, str) and isinstance(log_ns, int) and 0 <= log_ns < 2**64 and isinstance(data, bytes):
            samples.append((log_ns, key, data))
            return True
    elif record[0] == _INTERFACE and len(record) == 3 and isinstance(record[1], str) and isinstance(record[2], str):
        try:
            interface = json.loads(record[2])
        except (ValueError, RecursionError):
            return False
        if isinstance(interface, dict):
            interfaces[record[1]] = interface
            return True
    return False
