"""``genomz export``: a recording as Foxglove opens it (docs/architecture.md, "Foxglove").

Raw channels, as JSON with their JSON Schemas: a port ``<ns>/<c>/port/<p>`` becomes
``/<c>/<p>`` whose messages are the port's value (:func:`genomz.foxglove.ports.port_message`:
``/twin/truth.pen_position[0]``), a trace ``/<c>/trace/<s>`` its event the same way; the clock
``/clock`` and any other key (``/`` and the key without the recorded namespace) keep the
``{"timestamp_s", "seq", "value"}`` form. Keys of another namespace than the recorded one keep
it: ``/<ns>/<c>/<p>``. Byte strings become base64 text; NaN and infinities, null.

Beside them, the well-known channels of a robot view (:mod:`genomz.foxglove.view`: the
recording's deployment's ``[foxglove] view``, or the one given; the caller loads the recorded
deployment, the exporter knows no deployment file): ``/robot_description`` (and the
URDF as an attachment), ``/tf``, ``/scene`` and ``/log`` (protobuf), from the view's input ports'
samples in file order; the processes' log files on ``/log`` too.

Times (``time``): ``clock`` puts each sample at its own ``timestamp_s`` (the deployment's clock:
simulated time under lockstep, so a 73.6 s mission spans 73.6 s), a message without a sample
stamp at that of the latest sample before it; ``wall`` keeps the recorded log times (the
arrivals at the recorder). By default ``clock`` for a lockstep recording (a ``@clock`` message
among its first :data:`CLOCK_PRESCAN_MESSAGES`: the clock ticks from the start), else ``wall``.

Log lines carry no time: every line of a log file is put at its process's first start as the
launcher's ``launch.json`` beside the logs says (a wall time, brought onto the export's time
line through the recorded arrival times), else at the recording's first message.
"""

from __future__ import annotations

import json
import os
import time
from bisect import bisect_right
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Callable

import mcap.writer

import genomz
from genomz.excerpt import excerpt
from genomz.foxglove import wellknown
from genomz.foxglove.ports import DATA_FIELD, json_safe, port_message, port_schema, port_topic
from genomz.foxglove.view import LOG, ROBOT_DESCRIPTION, ViewError, load_view
from genomz.record.layout import (JSON_ENCODING, META_DEPLOYMENT, META_RECORDING, SCHEMA_ENCODING, KeyKind,
                                  json_message_of, json_schema_of)
from genomz.record.output import written_at_the_end
from genomz.record.reader import MAGIC, RecordedMessage, RecordingDamaged, RecordingReader, time_range_ns
from genomz.types import decode

__all__ = ["ExportStats", "ExportError", "DeploymentLoader", "export_json", "why_not_mcap", "META_EXPORT", "TIME_CLOCK", "TIME_WALL",
           "CLOCK_PRESCAN_MESSAGES"]

META_EXPORT = "genomz.export"
TIME_CLOCK, TIME_WALL = "clock", "wall"
CLOCK_PRESCAN_MESSAGES = 10_000
_TIME_MAP_EVERY = 64
"""One (recorded, exported) time pair kept every so many messages, to place the log lines."""
_PROGRESS_PERIOD_S = 0.2
MAX_NOTES = 20
_SEQUENCE_BOUND = 2**32
_MAX_TIME_S = 2**63 / 1e9
"""The latest time an MCAP log time (unsigned 64-bit nanoseconds) holds, s."""


class ExportError(Exception):
    """The export cannot be made: the view given cannot be loaded."""


DeploymentLoader = Callable[[str], Any]
"""Loads the text of the recorded deployment file into what a view's ``make_view`` takes; a
``ValueError`` says why it does not load."""


@dataclass
class ExportStats:
    messages: int = 0
    """Raw messages written."""
    skipped: int = 0
    """Messages that were not MessagePack, or did not fit their schema's framing."""
    wellknown: dict[str, int] = field(default_factory=dict)
    """Messages written per well-known topic."""
    time: str = TIME_WALL
    view: str | None = None
    source_closed: bool = True
    damage: RecordingDamaged | None = None
    """The source's damage: what came before it was exported."""
    notes: list[str] = field(default_factory=list)
    """What was left out and why (a skipped message, a deployment that does not load)."""

    def as_json(self) -> dict:
        figures = {f.name: getattr(self, f.name) for f in fields(self)}
        return {**figures, "damage": str(self.damage) if self.damage is not None else None}


@dataclass(frozen=True)
class _Options:
    time: str
    view: str | None
    log_dir: Path | None
    progress: Callable[[float], None] | None
    load_deployment: DeploymentLoader | None


def export_json(source: str | os.PathLike[str], output: str | os.PathLike[str], force: bool = False, *,
                view: str | None = None, time_mode: str | None = None, log_dir: str | os.PathLike[str] | None = None,
                progress: Callable[[float], None] | None = None,
                load_deployment: DeploymentLoader | None = None) -> ExportStats:
    """Export ``source`` into ``output``, written whole or not at all (it appears once complete;
    an existing one is replaced only with ``force``). Of a damaged source, what comes before
    the damage is exported, and ``stats.damage`` says what. ``view``: the view module (default:
    the recorded deployment's); ``time_mode``: ``clock`` or ``wall`` (default: module
    docstring); ``log_dir``: the processes' log files (default: the recording's folder);
    ``progress(fraction)`` is called now and then; ``load_deployment`` loads the recorded
    deployment (None: the recorded deployment is not read, and only ``view`` gives a view).
    :class:`ExportError` when the view given cannot be loaded."""
    reader = RecordingReader(source)
    stats = ExportStats(time=time_mode or (TIME_CLOCK if _is_lockstep(source) else TIME_WALL))
    options = _Options(stats.time, view, Path(log_dir) if log_dir is not None else Path(source).parent, progress,
                       load_deployment)
    with written_at_the_end(output, force) as f:
        writer = mcap.writer.Writer(f, enable_data_crcs=True)
        writer.start(library=f"genomz {genomz.__version__}")
        out = _Output(writer, reader, options, stats, _Progress(source, progress))
        _export_messages(reader, out, stats)
        out.finish()
        stats.source_closed = reader.closed
        for record in reader.metadata:
            writer.add_metadata(record.name, dict(record.metadata))
        writer.add_metadata(META_EXPORT, {"source": os.fspath(source), "time": stats.time,
                                          "view": stats.view or "",
                                          "source_closed": str(reader.closed).lower(),
                                          "source_damage": str(stats.damage or "")})
        writer.finish()
    return stats


def why_not_mcap(source: str | os.PathLike[str]) -> str | None:
    """Why ``source`` is no recording at all (one line), or None. A file cut short inside the
    magic is one whose recorder died at once: it reads as empty. The library exports anything
    (of a non-MCAP file, nothing: it is damage at offset 0); the verb refuses what this names."""
    with open(source, "rb") as f:
        head = f.read(len(MAGIC))
    if not head:
        return f"{os.fspath(source)}: empty file (0 bytes): nothing to export"
    if not MAGIC.startswith(head):
        return f"{os.fspath(source)}: not an MCAP file (it does not start with MCAP's magic)"
    return None


def _is_lockstep(source: str | os.PathLike[str]) -> bool:
    """A ``@clock`` message among the first :data:`CLOCK_PRESCAN_MESSAGES`."""
    try:
        for i, m in enumerate(RecordingReader(source).messages()):
            if m.info.kind is KeyKind.CLOCK:
                return True
            if i >= CLOCK_PRESCAN_MESSAGES:
                break
    except RecordingDamaged:
        pass
    return False


def _export_messages(reader: RecordingReader, out: "_Output", stats: ExportStats) -> None:
    """Every message into ``out``; of a damaged source, those before the damage
    (``stats.damage`` says what)."""
    try:
        for m in reader.messages():
            out.message(m)
    except RecordingDamaged as e:
        stats.damage = e


class _Progress:
    """``progress(fraction)`` of the recording's time range, at most every
    :data:`_PROGRESS_PERIOD_S`."""

    def __init__(self, source: str | os.PathLike[str], progress: Callable[[float], None] | None):
        self.progress = progress
        self.range_ns = None
        if progress is not None:
            try:
                self.range_ns = time_range_ns(source)
            except RecordingDamaged:
                pass
        self._next_s = 0.0

    def update(self, log_time_ns: int) -> None:
        if self.progress is None or self.range_ns is None or time.monotonic() < self._next_s:
            return
        self._next_s = time.monotonic() + _PROGRESS_PERIOD_S
        start, end = self.range_ns
        self.progress(min(1.0, max(0.0, (log_time_ns - start) / max(end - start, 1))))


@dataclass
class _RawChannel:
    id: int
    recorded_schema: dict
    flattened: bool
    """Its messages are the samples' values (ports, traces)."""
    wrapped: bool
    """... in a ``data`` field: the value's schema is not an object's (or says nothing)."""


class _Output:
    """What goes into the exported file: raw channels, well-known channels, their times."""

    def __init__(self, writer: mcap.writer.Writer, reader: RecordingReader, options: _Options, stats: ExportStats,
                 progress: _Progress):
        self.writer, self.reader, self.options, self.stats, self.progress = writer, reader, options, stats, progress
        self.clock = options.time == TIME_CLOCK
        self.ns: str | None = None
        self.view: Any = None
        self.view_inputs: frozenset[str] = frozenset()
        self.raw: dict[int, _RawChannel] = {}
        self.schemas: dict[tuple[int, bool], int] = {}
        """(recorded schema id, flattened) -> exported schema id."""
        self.wellknown: dict[tuple[str, str], int] = {}
        self.latest_ns = 0
        self.first_ns: int | None = None
        self.time_map: list[tuple[int, int]] = []
        """(recorded log time, exported time) pairs, ns, for the log lines."""

    # -- messages ---------------------------------------------------------------------------------
    def message(self, m: RecordedMessage) -> None:
        try:
            value, error = decode(m.message.data), None
        except (ValueError, TypeError, RecursionError) as e:
            value, error = None, e
        stamp = _stamp(value) if m.info.kind is not KeyKind.OTHER else None
        if self.clock:
            time_ns = round(stamp[0] * 1e9) if stamp is not None else self.latest_ns
            publish_ns = time_ns
        else:
            time_ns, publish_ns = m.message.log_time, m.message.publish_time
        if stamp is not None:
            self.latest_ns = time_ns
        if self.first_ns is None:
            self.first_ns = time_ns
            self._start(time_ns)
        if self.stats.messages % _TIME_MAP_EVERY == 0:
            self.time_map.append((m.message.log_time, time_ns))
        self.progress.update(m.message.log_time)
        if error is None and self._raw(m, value, time_ns, publish_ns, stamp) and m.info.kind is KeyKind.PORT \
                and m.info.ns == self.ns and f"{m.info.component}/{m.info.name}" in self.view_inputs:
            self._emit(self.view.on_sample(m.info.component, m.info.name, time_ns / 1e9, value[2]), time_ns)
        elif error is not None:
            self._skip(m, error)

    def _raw(self, m: RecordedMessage, value: Any, time_ns: int, publish_ns: int, stamp) -> bool:
        """Write ``m`` as JSON; False when it does not fit its channel's framing (skipped)."""
        channel = self.raw.get(m.channel.id) or self._open_raw(m)
        try:
            text = _port_json(value[2], channel.wrapped) if channel.flattened \
                else _json_text(json_message_of(value, channel.recorded_schema))
        except (ValueError, TypeError, RecursionError, IndexError, KeyError) as e:
            self._skip(m, e)
            return False
        sequence = stamp[1] if stamp is not None and 0 <= stamp[1] < _SEQUENCE_BOUND else m.message.sequence
        self.writer.add_message(channel.id, log_time=time_ns, data=text, publish_time=publish_ns, sequence=sequence)
        self.stats.messages += 1
        return True

    def _skip(self, m: RecordedMessage, error: Exception) -> None:
        self.stats.skipped += 1
        self._note(f"{excerpt(m.topic)}: message skipped: {excerpt(str(error))}")

    def _open_raw(self, m: RecordedMessage) -> _RawChannel:
        recorded = _recorded_schema(m.schema, self._note)
        info = m.info
        flattened = info.kind in (KeyKind.PORT, KeyKind.TRACE) and _value_schema(recorded) is not None
        key = (m.channel.schema_id, flattened)
        if key not in self.schemas:
            title = recorded.get("title")
            title = title if isinstance(title, str) else (m.schema.name if m.schema else "")
            converted = port_schema(_value_schema(recorded) or {}, title, str(recorded.get("description", ""))) \
                if flattened else json_schema_of(recorded)
            schema_id = self.writer.register_schema(title, SCHEMA_ENCODING, json.dumps(converted).encode())
            self.schemas[key] = schema_id
        schema_id = self.schemas[key]
        metadata = {**dict(m.channel.metadata), "key": m.topic}
        channel_id = self.writer.register_channel(self._topic(m), JSON_ENCODING, schema_id, metadata)
        wrapped = (_value_schema(recorded) or {}).get("type") != "object"
        self.raw[m.channel.id] = _RawChannel(channel_id, recorded, flattened, wrapped)
        return self.raw[m.channel.id]

    def _topic(self, m: RecordedMessage) -> str:
        """``/<c>/<p>``, ``/<c>/trace/<s>``, ``/clock``, ``/<key>``; another namespace than the
        recorded one stays in front."""
        info = m.info
        prefix = "" if info.ns == self.ns else f"/{info.ns}"
        if info.kind is KeyKind.PORT:
            return prefix + port_topic(info.component, info.name)
        if info.kind is KeyKind.TRACE:
            return f"{prefix}/{info.component}/trace/{info.name}"
        if info.kind is KeyKind.CLOCK:
            return f"{prefix}/clock"
        if self.ns and m.topic.startswith(self.ns + "/"):
            return m.topic[len(self.ns):]
        return "/" + m.topic

    # -- the view ---------------------------------------------------------------------------------
    def _start(self, time_ns: int) -> None:
        """At the first message, once the recording's head (its metadata) was read: the
        namespace, the view, the robot description and the static scene."""
        metadata = {r.name: dict(r.metadata) for r in self.reader.metadata}
        self.ns = metadata.get(META_RECORDING, {}).get("ns", "")
        deployment = _recorded_deployment(metadata.get(META_DEPLOYMENT), self.options.load_deployment, self._note)
        module = self.options.view or _view_of(deployment)
        if module is None:
            self._note("no robot view (no [foxglove] view in the recorded deployment): no /tf, /scene, "
                       "robot description; --view MODULE gives one")
            return
        try:
            self.view = load_view(module, deployment)
        except ViewError as e:
            if self.options.view is not None:
                raise ExportError(str(e)) from None
            self._note(f"{e}: exported without the robot")
            return
        self.stats.view = module
        self.view_inputs = frozenset(self.view.inputs)
        urdf = self.view.robot_description()
        self.writer.add_attachment(create_time=time_ns, log_time=time_ns, name="robot_description.urdf",
                                   media_type=wellknown.URDF_MEDIA_TYPE, data=urdf.encode())
        schema_id = self.writer.register_schema(wellknown.ROBOT_DESCRIPTION_SCHEMA["title"], SCHEMA_ENCODING,
                                                json.dumps(wellknown.ROBOT_DESCRIPTION_SCHEMA).encode())
        channel_id = self.writer.register_channel(ROBOT_DESCRIPTION, JSON_ENCODING, schema_id)
        self.writer.add_message(channel_id, log_time=time_ns, publish_time=time_ns, sequence=0,
                                data=wellknown.robot_description_message(urdf))
        self._count(ROBOT_DESCRIPTION)
        self._emit(self.view.start(time_ns / 1e9), time_ns)

    def _emit(self, emitted: list, time_ns: int) -> None:
        for topic, message in emitted:
            name, encoding, data = wellknown.protobuf_schema(message)
            key = (topic, name)
            if key not in self.wellknown:
                schema_id = self.writer.register_schema(name, encoding, data)
                self.wellknown[key] = self.writer.register_channel(topic, wellknown.PROTOBUF, schema_id)
            self.writer.add_message(self.wellknown[key], log_time=time_ns, publish_time=time_ns,
                                    sequence=self.stats.wellknown.get(topic, 0), data=message.encode())
            self._count(topic)

    def _count(self, topic: str) -> None:
        self.stats.wellknown[topic] = self.stats.wellknown.get(topic, 0) + 1

    # -- the end ----------------------------------------------------------------------------------
    def finish(self) -> None:
        """The processes' log lines (module docstring: at their process's start)."""
        log_dir = self.options.log_dir
        if log_dir is None or not log_dir.is_dir():
            return
        try:
            lines = wellknown.process_log_lines(log_dir)
        except OSError as e:
            self._note(f"{log_dir}: log files not read: {excerpt(str(e))}")
            return
        starts = _process_starts_ns(log_dir / "launch.json")
        for line in lines:
            wall_ns = starts.get(line.process)
            time_ns = self._exported_time(wall_ns) if wall_ns is not None else (self.first_ns or 0)
            self._emit([(LOG, wellknown.log_message(line, time_ns))], time_ns)

    def _exported_time(self, recorded_ns: int) -> int:
        """The exported time of a recorded (wall) time: that of the last message recorded
        before it, the first one's for earlier times."""
        if not self.time_map:
            return 0
        i = bisect_right(self.time_map, (recorded_ns, float("inf")))
        return self.time_map[max(i - 1, 0)][1]

    def _note(self, text: str) -> None:
        if len(self.stats.notes) < MAX_NOTES:
            self.stats.notes.append(text)
        elif len(self.stats.notes) == MAX_NOTES:
            self.stats.notes.append("(more notes left out)")


def _stamp(value: Any) -> tuple[float, int] | None:
    """``(timestamp_s, seq)`` of a sample ``[timestamp_s, seq, value]`` whose time an MCAP log
    time can hold; None for anything else."""
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        return None
    t, seq = value[0], value[1]
    if not isinstance(t, (int, float)) or isinstance(t, bool) or not isinstance(seq, int) or isinstance(seq, bool):
        return None
    return (float(t), seq) if 0.0 <= t < _MAX_TIME_S else None


def _json_text(obj: Any) -> bytes:
    """``obj`` as JSON; what JSON lacks made JSON-safe (only when there is any: it costs)."""
    try:
        return json.dumps(obj, allow_nan=False).encode()
    except (ValueError, TypeError):
        return json.dumps(json_safe(obj), allow_nan=False).encode()


def _port_json(value: Any, wrapped: bool) -> bytes:
    """:func:`~genomz.foxglove.ports.port_message` of ``value`` as JSON (``wrapped``: always in
    a ``data`` field, as :func:`~genomz.foxglove.ports.port_schema` says of a schema that is
    not an object's), without its JSON-safe copy when the value needs none (most do not)."""
    obj = {DATA_FIELD: value} if wrapped else value
    try:
        return json.dumps(obj if isinstance(obj, dict) else {DATA_FIELD: obj}, allow_nan=False).encode()
    except (ValueError, TypeError):
        return json.dumps(port_message(obj), allow_nan=False).encode()


def _value_schema(recorded: dict) -> dict | None:
    """The value's schema of a recorded sample schema ``[timestamp_s, seq, value]``; one of
    objects (a trace's request or reply) is an object's."""
    items = recorded.get("prefixItems")
    if recorded.get("type") != "array" or not isinstance(items, list) or len(items) != 3 \
            or not isinstance(items[2], dict):
        return None
    value = items[2]
    branches = value.get("oneOf")
    if "type" not in value and isinstance(branches, list) and branches \
            and all(isinstance(b, dict) and b.get("type") == "object" for b in branches):
        return {"type": "object", **value}
    return value


def _recorded_schema(schema: Any, warn: Callable[[str], None]) -> dict:
    """The recorded JSON Schema; {} (any value) for one that is not a JSON object."""
    try:
        recorded = json.loads(schema.data) if schema is not None and schema.data else {}
    except (ValueError, RecursionError):
        warn(f"schema {excerpt(schema.name)}: not JSON, taken as any value")
        return {}
    return recorded if isinstance(recorded, dict) else {}


# -- the recorded deployment -------------------------------------------------------------------------
def _recorded_deployment(record: dict | None, load: DeploymentLoader | None, warn: Callable[[str], None]) -> Any:
    """The deployment the recording holds (its ``text``), loaded by ``load``; None when there
    is none, or no ``load``, or it does not load (``warn`` says why)."""
    if not record or not isinstance(record.get("text"), str) or load is None:
        return None
    try:
        return load(record["text"])
    except ValueError as e:
        warn(f"recorded deployment not loaded: {excerpt(str(e), 300)}")
        return None


def _view_of(deployment: Any) -> str | None:
    fox = getattr(deployment, "foxglove", None)
    return fox.view if fox is not None else None


def _process_starts_ns(launch_json: Path) -> dict[str, int]:
    """Each process's first start (wall time, ns) as the launcher wrote it; {} when unknown."""
    try:
        processes = json.loads(launch_json.read_text()).get("processes", {})
    except (OSError, ValueError, AttributeError):
        return {}
    starts = {}
    for name, p in (processes.items() if isinstance(processes, dict) else ()):
        started = p.get("started") if isinstance(p, dict) else None
        if isinstance(started, list) and started and isinstance(started[0], (int, float)) \
                and not isinstance(started[0], bool) and 0 <= started[0] < 2**33:
            starts[str(name)] = round(started[0] * 1e9)
    return starts
