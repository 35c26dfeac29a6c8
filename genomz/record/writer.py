"""The recorder: zenoh samples into an MCAP file, chunks closed at least every second.

Zenoh callbacks only stamp the arrival time and queue the bytes; one writer thread owns the MCAP
writer. It opens a channel (and its schema, from the component's ``@interface``) on the first
message of a key, counts sequence gaps per channel, and closes the chunk in progress every
``flush_period_s`` even when idle, so that a killed recorder loses at most that much.

Embedding (a deployment's ``[record]`` section)::

    with Recorder("run.mcap", ns="lab", session=session,
                  metadata={META_DEPLOYMENT: {"path": path, "text": text}}):
        ...  # the deployment runs
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import queue
import shlex
import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import BinaryIO, Callable, Mapping, Sequence

import mcap.writer
import zenoh

import genomz
from genomz.interface import Interface, InterfaceError
from genomz.record.layout import (
    FLUSH_PERIOD_S, MESSAGE_ENCODING, META_GAPS, META_INTERFACE, META_RECORDING, SCHEMA_ENCODING, GapCounter,
    KeyInfo, KeyKind, classify_key, interface_metadata, sample_stamp, schema_for,
)
from genomz.record.stop_notice import RecordingStopped, disk_error_text, say_once, send_stop_notice
from genomz.transport import ZenohSettings, clock_key, default_ns, interface_key, open_session

__all__ = ["Recorder", "SessionWriter", "RecordingStats", "default_key_exprs"]

BATCH_S = 0.01
"""The writer sleeps this long after each batch: messages then queue up without waking it one
by one (a wake-up per message cost more CPU than writing it)."""
INTERFACE_TIMEOUT_S = 1.0
"""How long the writer waits for a component's ``@interface`` before using a generic schema."""
_STOP = object()
_MAX_TIME_NS = 2**64 - 1


def default_key_exprs(ns: str) -> list[str]:
    """Everything of namespace ``ns``: ``<ns>/**``, plus ``<ns>/@clock`` which ``**`` does not
    match (a chunk starting with ``@`` only matches itself)."""
    return [f"{ns}/**", clock_key(ns)]


@dataclass
class RecordingStats:
    """Messages written per topic, and messages missing from each topic's sequence numbers."""

    messages: dict[str, int] = field(default_factory=dict)
    gaps: dict[str, int] = field(default_factory=dict)
    stopped: RecordingStopped | None = None
    """Set when a disk error stopped the recording (its ``dropped``: messages lost since)."""
    damage: list[str] = field(default_factory=list)
    """What could not be read of the sources (a merge of damaged taps), one line each."""

    @property
    def total(self) -> int:
        return sum(self.messages.values())


@dataclass
class _Channel:
    id: int
    info: KeyInfo
    gaps: GapCounter = field(default_factory=GapCounter)
    count: int = 0


class SessionWriter:
    """The MCAP file of a recording: channels, schemas and metadata (:mod:`genomz.record.layout`), messages as
    they are given. The recorder feeds it from zenoh; :mod:`genomz.record.tap` from taps.

    ``find_interfaces(selector)`` is asked, once per component, for the declaration of a
    component whose port or trace comes before its interface was given (None: a generic schema).
    The file ``path`` is created, and must not exist unless ``overwrite``; or the writer writes
    into ``stream`` (left open), ``path`` being only its name. Disk errors are the caller's.
    """

    def __init__(self, path: str | os.PathLike[str], ns: str, key_exprs: Sequence[str],
                 metadata: Mapping[str, Mapping[str, str]] | None = None, command: str = "",
                 find_interfaces: Callable[[str], list[dict]] | None = None, *,
                 overwrite: bool = False, stream: BinaryIO | None = None):
        self.path = os.fspath(path)
        self.ns = ns
        self._find_interfaces = find_interfaces
        self._channels: dict[str, _Channel] = {}
        self._schemas: dict[str, int] = {}
        self._interfaces: dict[str, Interface | None] = {}
        self._last_log_ns = 0
        self.first_log_ns: int | None = None
        self._own_file = stream is None
        self._file = stream if stream is not None else open(self.path, "wb" if overwrite else "xb")
        self._mcap = mcap.writer.Writer(self._file, enable_data_crcs=True)
        self._mcap.start(library=f"genomz {genomz.__version__}")
        self._mcap.add_metadata(META_RECORDING, {
            "genomz_version": genomz.__version__, "command": command, "ns": ns,
            "key_exprs": json.dumps(list(key_exprs)),
            "started_at": datetime.now(timezone.utc).isoformat(timespec="milliseconds"),
        })
        for name, data in (metadata or {}).items():
            self._mcap.add_metadata(name, dict(data))

    @property
    def stats(self) -> RecordingStats:
        channels = list(self._channels.values())
        return RecordingStats({c.info.key: c.count for c in channels},
                              {c.info.key: c.gaps.missing for c in channels})

    @property
    def recorded_s(self) -> float:
        """From the first message written to the last."""
        return 0.0 if self.first_log_ns is None else (self._last_log_ns - self.first_log_ns) / 1e9

    def write(self, key: str, data: bytes, arrival_ns: int) -> None:
        channel = self._channels.get(key) or self._open_channel(key)
        stamp = sample_stamp(data)
        # arrival stamps taken on several threads may come a few µs out of order
        log_ns = self._last_log_ns = min(_MAX_TIME_NS, max(arrival_ns, self._last_log_ns))
        if self.first_log_ns is None:
            self.first_log_ns = log_ns
        publish_ns, seq = log_ns, 0
        if stamp is not None:
            publish_ns, seq = _publish_ns(stamp[0], log_ns), stamp[1]
            channel.gaps.observe(seq)
        channel.count += 1
        self._mcap.add_message(channel.id, log_time=log_ns, data=data, publish_time=publish_ns,
                               sequence=seq & 0xFFFFFFFF)

    def flush(self) -> None:
        """Close the chunk in progress: what was written survives a kill from now on."""
        self._mcap.flush()

    def finish(self) -> RecordingStats:
        """The gaps and the summary; the file closed."""
        stats = self.stats
        self._mcap.add_metadata(META_GAPS, {topic: str(n) for topic, n in stats.gaps.items()})
        self._mcap.finish()
        if self._own_file:
            self._file.close()
        return stats

    def abandon(self) -> None:
        """After a disk error: close the file as it is (what reached the disk stays readable,
        its last record perhaps cut short), never writing again."""
        try:
            self._file.close()
        except OSError:
            pass  # the data still buffered cannot go anywhere either

    def add_interfaces(self, ns: str, interfaces: list[dict]) -> None:
        """Keep them by the component's key (a reply to ``<ns>/*/@interface`` may come on that
        wildcard key: the name inside is what counts), each written once as metadata."""
        for interface in interfaces:
            name = interface.get("name") if isinstance(interface, dict) else None
            self.add_interface(interface_key(ns, str(name or "")), interface)

    def add_interface(self, key: str, interface: dict) -> None:
        """The interface a component answers on ``key`` (``<ns>/<comp>/@interface``), written
        once as metadata."""
        if self._interfaces.get(key) is None:
            try:
                parsed = Interface.from_json(interface)
            except InterfaceError:
                return  # not a genomz interface (a forged reply, a damaged tap): generic schemas
            self._interfaces[key] = parsed
            self._mcap.add_metadata(META_INTERFACE, interface_metadata(key.rsplit("/", 2)[0], parsed))

    def _interface_of(self, info: KeyInfo) -> Interface | None:
        """The component's interface, looked for once (None if not found)."""
        if info.interface_key not in self._interfaces:
            self._interfaces[info.interface_key] = None
            if self._find_interfaces is not None:
                self.add_interfaces(info.ns, self._find_interfaces(info.interface_key))
        return self._interfaces[info.interface_key]

    def _open_channel(self, key: str) -> _Channel:
        info = classify_key(key)
        interface = self._interface_of(info) if info.kind in (KeyKind.PORT, KeyKind.TRACE) else None
        name, schema = schema_for(info, interface)
        text = json.dumps(schema, sort_keys=True)
        schema_id = self._schemas.get(text)
        if schema_id is None:
            schema_id = self._schemas[text] = self._mcap.register_schema(
                name, SCHEMA_ENCODING, text.encode())
        channel_id = self._mcap.register_channel(
            key, MESSAGE_ENCODING, schema_id, info.channel_metadata(interface.digest if interface is not None else None))
        channel = self._channels[key] = _Channel(channel_id, info)
        return channel


def _publish_ns(timestamp_s: float, log_ns: int) -> int:
    """A sample's source timestamp as MCAP's publish time, within what MCAP holds (a forged
    infinite or NaN one: the log time)."""
    stamp_ns = timestamp_s * 1e9
    if not math.isfinite(stamp_ns):
        return log_ns
    return min(_MAX_TIME_NS, max(0, round(stamp_ns)))


class Recorder:
    """Records zenoh keys into the MCAP file ``path`` until :meth:`stop`.

    ``key_exprs`` default to everything of ``ns`` (:func:`default_key_exprs`). Give an open
    ``session`` to share it (it is left open), or ``settings`` to open one. ``metadata`` adds
    MCAP metadata records (name -> {key: text}); ``command`` is stored as the recording
    command (default: this process's command line). ``path`` must not exist unless
    ``overwrite``.

    A disk error while recording stops the writing for good: the file keeps what reached the
    disk, later messages are dropped and counted, :meth:`stop` returns normally with
    ``stats.stopped`` set, :attr:`stopped_event` is set at once, and the launcher of the run
    folder ``notice_dir`` (default: the file's folder) is told.
    """

    def __init__(self, path: str | os.PathLike[str], ns: str | None = None,
                 key_exprs: Sequence[str] = (), *, session: zenoh.Session | None = None,
                 settings: ZenohSettings | None = None,
                 metadata: Mapping[str, Mapping[str, str]] | None = None,
                 command: str | None = None, flush_period_s: float = FLUSH_PERIOD_S,
                 interface_timeout_s: float = INTERFACE_TIMEOUT_S, overwrite: bool = False,
                 notice_dir: str | os.PathLike[str] | None = None):
        self.path = os.fspath(path)
        self._overwrite = overwrite
        self._notice_dir = os.fspath(notice_dir) if notice_dir is not None else os.path.dirname(os.path.abspath(self.path))
        self.stopped_event = threading.Event()
        """Set when a disk error stopped the recording."""
        self._stopped: RecordingStopped | None = None
        self._dropped = 0
        self.ns = ns or default_ns()
        self.key_exprs = list(key_exprs) or default_key_exprs(self.ns)
        self.flush_period_s = flush_period_s
        self._given_session = session
        self._settings = settings
        self._metadata = {name: dict(data) for name, data in (metadata or {}).items()}
        self._command = command if command is not None else shlex.join(sys.argv)
        self._interface_timeout_s = interface_timeout_s
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._sink: SessionWriter | None = None
        self._subscribers: list[zenoh.Subscriber] = []
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    # -- life cycle ---------------------------------------------------------------------
    def start(self) -> "Recorder":
        self._sink = SessionWriter(self.path, self.ns, self.key_exprs, self._metadata, self._command,
                                   find_interfaces=self._query_interfaces, overwrite=self._overwrite)
        self.session = self._given_session or open_session(self._settings)
        self._sink.add_interfaces(self.ns, self._query_interfaces(f"{self.ns}/*/@interface"))
        self._thread = threading.Thread(target=self._run_writer, name="mcap-writer", daemon=True)
        self._thread.start()
        for expr in self.key_exprs:
            self._subscribers.append(self.session.declare_subscriber(expr, self._on_sample))
        return self

    def stop(self) -> RecordingStats:
        """Stop listening, write what is queued, the gaps and the summary; close the file."""
        if self._thread is None or self._sink is None:
            return self.stats
        for sub in self._subscribers:
            sub.undeclare()
        self._subscribers.clear()
        self._queue.put(_STOP)
        self._thread.join()
        self._thread = None
        stats = self._finish()
        if self._given_session is None:
            self.session.close()
        if self._error is not None:
            raise RuntimeError(f"recorder of {self.path} failed: {self._error}") from self._error
        return stats

    def _finish(self) -> RecordingStats:
        """The summary written, or, after a disk error (then or now), what was recorded."""
        assert self._sink is not None
        if self._stopped is None:
            try:
                return self._sink.finish()
            except OSError as e:
                self._stop_writing(e)
        stats = self._sink.stats
        stats.stopped = dataclasses.replace(self._stopped, dropped=self._dropped)
        send_stop_notice(self._notice_dir, stats.stopped)
        return stats

    def _stop_writing(self, e: OSError) -> None:
        """A disk error: the file closed as it is, never written again; said once."""
        assert self._sink is not None
        self._sink.abandon()
        self._stopped = RecordingStopped(os.path.basename(self.path), disk_error_text(e), self._sink.recorded_s)
        self.stopped_event.set()
        say_once(self._stopped)
        send_stop_notice(self._notice_dir, self._stopped)

    def __enter__(self) -> "Recorder":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def stats(self) -> RecordingStats:
        return self._sink.stats if self._sink is not None else RecordingStats()

    # -- zenoh side -----------------------------------------------------------------------
    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._queue.put((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def _query_interfaces(self, selector: str) -> list[dict]:
        found = []
        for reply in self.session.get(selector, timeout=self._interface_timeout_s):
            if reply.ok is not None:
                try:
                    found.append(json.loads(reply.ok.payload.to_bytes()))
                except ValueError:
                    continue  # not a genomz interface: the key gets a generic schema
        return found

    # -- writer thread ----------------------------------------------------------------------
    def _run_writer(self) -> None:
        assert self._sink is not None
        next_flush = time.monotonic() + self.flush_period_s
        try:
            while True:
                try:
                    item = self._queue.get(timeout=max(0.0, next_flush - time.monotonic()))
                except queue.Empty:
                    item = None
                if item is _STOP:
                    break
                if item is not None:
                    self._write(item)
                    if self._drain_queue():
                        break
                    time.sleep(BATCH_S)
                if time.monotonic() >= next_flush:
                    self._flush()
                    next_flush = time.monotonic() + self.flush_period_s
        except BaseException as e:  # reported by stop(); the file keeps what was flushed
            self._error = e
            print(f"genomz record: writer failed: {type(e).__name__}: {e}", file=sys.stderr, flush=True)

    def _drain_queue(self) -> bool:
        """Write what is queued, without waiting; True if the stop marker came."""
        assert self._sink is not None
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return False
            if item is _STOP:
                return True
            self._write(item)

    def _write(self, item: tuple[str, bytes, int]) -> None:
        assert self._sink is not None
        if self._stopped is not None:
            self._dropped += 1
            return
        try:
            self._sink.write(*item)
        except OSError as e:
            self._dropped += 1
            self._stop_writing(e)

    def _flush(self) -> None:
        assert self._sink is not None
        if self._stopped is None:
            try:
                self._sink.flush()
            except OSError as e:
                self._stop_writing(e)
