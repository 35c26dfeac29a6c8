"""The recorder: zenoh samples into an MCAP file, chunks closed at least every second.

Zenoh callbacks only stamp the arrival time and queue the bytes; one writer thread owns the MCAP
writer. It opens a channel (and its schema, from the component's ``@interface``) on the first
message of a key, counts sequence gaps per channel, and closes the chunk in progress every
``flush_period_s`` even when idle, so that a killed recorder loses at most that much.

Embedding (a deployment's ``[record]`` section)::

    with Recorder("run.mcap", ns="h2bis", session=session,
                  metadata={META_DEPLOYMENT: {"path": path, "text": text}}):
        ...  # the deployment runs
"""

from __future__ import annotations

import json
import os
import queue
import shlex
import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Callable, Mapping, Sequence

import mcap.writer
import zenoh

import genomz
from genomz.record.layout import (
    MESSAGE_ENCODING, META_GAPS, META_INTERFACE, META_RECORDING, SCHEMA_ENCODING, GapCounter,
    KeyInfo, KeyKind, classify_key, interface_metadata, sample_stamp, schema_for,
)
from genomz.transport import ZenohSettings, clock_key, default_ns, interface_key, open_session

__all__ = ["Recorder", "SessionWriter", "RecordingStats", "default_key_exprs", "FLUSH_PERIOD_S"]

FLUSH_PERIOD_S = 0.5
"""The longest a message waits in an open chunk: what a killed recorder loses, at most."""
BATCH_S = 0.01
"""The writer sleeps this long after each batch: messages then queue up without waking it one
by one (a wake-up per message cost more CPU than writing it)."""
INTERFACE_TIMEOUT_S = 1.0
"""How long the writer waits for a component's ``@interface`` before using a generic schema."""
_STOP = object()


def default_key_exprs(ns: str) -> list[str]:
    """Everything of namespace ``ns``: ``<ns>/**``, plus ``<ns>/@clock`` which ``**`` does not
    match (a chunk starting with ``@`` only matches itself)."""
    return [f"{ns}/**", clock_key(ns)]


@dataclass
class RecordingStats:
    """Messages written per topic, and messages missing from each topic's sequence numbers."""

    messages: dict[str, int] = field(default_factory=dict)
    gaps: dict[str, int] = field(default_factory=dict)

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
    """The MCAP file of a recording: channels, schemas and metadata (DESIGN §8), messages as
    they are given. The recorder feeds it from zenoh; :mod:`genomz.record.tap` from taps.

    ``find_interfaces(selector)`` is asked, once per component, for the declaration of a
    component whose port or trace comes before its interface was given (None: a generic schema).
    """

    def __init__(self, path: str | os.PathLike[str], ns: str, key_exprs: Sequence[str],
                 metadata: Mapping[str, Mapping[str, str]] | None = None, command: str = "",
                 find_interfaces: Callable[[str], list[dict]] | None = None):
        self.path = os.fspath(path)
        self.ns = ns
        self._find_interfaces = find_interfaces
        self._channels: dict[str, _Channel] = {}
        self._schemas: dict[str, int] = {}
        self._interfaces: dict[str, dict | None] = {}
        self._last_log_ns = 0
        self._file = open(self.path, "wb")
        self._mcap = mcap.writer.Writer(self._file)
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

    def write(self, key: str, data: bytes, arrival_ns: int) -> None:
        channel = self._channels.get(key) or self._open_channel(key)
        stamp = sample_stamp(data)
        # arrival stamps taken on several threads may come a few µs out of order
        log_ns = self._last_log_ns = max(arrival_ns, self._last_log_ns)
        publish_ns, seq = log_ns, 0
        if stamp is not None:
            publish_ns, seq = max(0, round(stamp[0] * 1e9)), stamp[1]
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
        self._file.close()
        return stats

    def add_interfaces(self, ns: str, interfaces: list[dict]) -> None:
        """Keep them by the component's key (a reply to ``<ns>/*/@interface`` may come on that
        wildcard key: the name inside is what counts), each written once as metadata."""
        for interface in interfaces:
            self.add_interface(interface_key(ns, str(interface.get("name", ""))), interface)

    def add_interface(self, key: str, interface: dict) -> None:
        """The interface a component answers on ``key`` (``<ns>/<comp>/@interface``), written
        once as metadata."""
        if self._interfaces.get(key) is None:
            self._interfaces[key] = interface
            self._mcap.add_metadata(META_INTERFACE, interface_metadata(key.rsplit("/", 2)[0], interface))

    def _interface_of(self, info: KeyInfo) -> dict | None:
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
            key, MESSAGE_ENCODING, schema_id, info.channel_metadata((interface or {}).get("digest")))
        channel = self._channels[key] = _Channel(channel_id, info)
        return channel


class Recorder:
    """Records zenoh keys into the MCAP file ``path`` until :meth:`stop`.

    ``key_exprs`` default to everything of ``ns`` (:func:`default_key_exprs`). Give an open
    ``session`` to share it (it is left open), or ``settings`` to open one. ``metadata`` adds
    MCAP metadata records (name -> {key: text}); ``command`` is stored as the recording
    command (default: this process's command line).
    """

    def __init__(self, path: str | os.PathLike[str], ns: str | None = None,
                 key_exprs: Sequence[str] = (), *, session: zenoh.Session | None = None,
                 settings: ZenohSettings | None = None,
                 metadata: Mapping[str, Mapping[str, str]] | None = None,
                 command: str | None = None, flush_period_s: float = FLUSH_PERIOD_S,
                 interface_timeout_s: float = INTERFACE_TIMEOUT_S):
        self.path = os.fspath(path)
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
                                   find_interfaces=self._query_interfaces)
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
        stats = self._sink.finish()
        if self._given_session is None:
            self.session.close()
        if self._error is not None:
            raise RuntimeError(f"recorder of {self.path} failed: {self._error}") from self._error
        return stats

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
                    self._sink.write(*item)
                    if self._drain_queue():
                        break
                    time.sleep(BATCH_S)
                if time.monotonic() >= next_flush:
                    self._sink.flush()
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
            self._sink.write(*item)
