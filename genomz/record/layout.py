"""The MCAP layout of a genomz recording (docs/deployment.md, "Recording").

One channel per zenoh key, its topic the key itself; messages are the bytes as they travelled
(message encoding ``msgpack``), each with a ``jsonschema`` schema from the declared types:

=========================  ================================  =================================
key                        channel ``kind`` / schema name     schema
=========================  ================================  =================================
``<ns>/<c>/port/<p>``      ``port`` / ``<c>.<p>``            ``[timestamp_s, seq, value]``,
                                                             value: the port's declared type
``<ns>/<c>/trace/<s>``     ``trace`` / ``<c>.<s>.trace``     ``[timestamp_s, seq, event]``,
                                                             event: request (the service's
                                                             inputs) or reply
``<ns>/@clock``            ``clock`` / ``genomz.clock``      ``[t_s, tick, {...}]``
anything else              ``other`` / ``genomz.any``        any MessagePack value
=========================  ================================  =================================

A port or trace key whose component did not answer its ``@interface`` query gets the generic
sample schema ``genomz.sample``. Channel metadata: ``kind``, ``ns``, ``component``, ``name``
(port or service) and ``digest`` (the component's interface digest) where they apply.
Log time is the arrival at the recorder, publish time the source timestamp of the sample.

File metadata records: :data:`META_RECORDING` (``genomz_version``, ``command``, ``ns``,
``key_exprs`` as JSON, ``started_at``), one :data:`META_INTERFACE` per component (``ns``,
``component``, ``digest``, ``interface`` as JSON), whatever the embedding program adds (a
deployment adds :data:`META_DEPLOYMENT` with ``path`` and ``text``), and, written at close,
:data:`META_GAPS`: per topic, the number of messages missing from its sequence numbers.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from enum import Enum
from typing import Any

import msgpack

from genomz.interface import Interface, ServiceInfo

__all__ = [
    "MESSAGE_ENCODING", "SCHEMA_ENCODING", "META_RECORDING", "META_INTERFACE", "META_GAPS",
    "META_DEPLOYMENT", "KeyKind", "KeyInfo", "classify_key", "remap_ns", "schema_for",
    "sample_stamp", "GapCounter", "JSON_ENCODING", "json_schema_of", "json_message_of",
    "FLUSH_PERIOD_S",
]

FLUSH_PERIOD_S = 0.5
"""The longest a message waits unwritten (an open chunk, a tap's pending bytes): what a killed
recorder or process loses, at most."""

MESSAGE_ENCODING = "msgpack"
JSON_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
DIALECT = "https://json-schema.org/draft/2020-12/schema"

META_RECORDING = "genomz.recording"
META_INTERFACE = "genomz.interface"
META_GAPS = "genomz.gaps"
META_DEPLOYMENT = "genomz.deployment"


class KeyKind(str, Enum):
    PORT = "port"
    TRACE = "trace"
    CLOCK = "clock"
    OTHER = "other"


@dataclass(frozen=True)
class KeyInfo:
    """What a key is: its kind, and for ports and traces the namespace, component and name."""

    key: str
    kind: KeyKind
    ns: str = ""
    component: str = ""
    name: str = ""

    @property
    def interface_key(self) -> str:
        return f"{self.ns}/{self.component}/@interface"

    def channel_metadata(self, digest: str | None) -> dict[str, str]:
        meta = {"kind": self.kind.value, "ns": self.ns, "component": self.component,
                "name": self.name, "digest": digest or ""}
        return {k: v for k, v in meta.items() if v}


def classify_key(key: str) -> KeyInfo:
    """``<ns>/<c>/port/<p>``, ``<ns>/<c>/trace/<s>``, ``<ns>/@clock``, or something else."""
    chunks = key.split("/")
    if len(chunks) >= 2 and chunks[-1] == "@clock":
        return KeyInfo(key, KeyKind.CLOCK, ns="/".join(chunks[:-1]))
    if len(chunks) >= 4 and chunks[-2] in (KeyKind.PORT.value, KeyKind.TRACE.value):
        return KeyInfo(key, KeyKind(chunks[-2]), ns="/".join(chunks[:-3]), component=chunks[-3],
                       name=chunks[-1])
    return KeyInfo(key, KeyKind.OTHER)


def remap_ns(key: str, from_ns: str, to_ns: str) -> str:
    """``key`` moved from namespace ``from_ns`` to ``to_ns`` (unchanged if not under it)."""
    if from_ns and key.startswith(from_ns + "/"):
        return to_ns + key[len(from_ns):]
    return key


# -- schemas --------------------------------------------------------------------------------
def _sample_schema(title: str, value: dict, description: str = "") -> dict:
    schema = {
        "$schema": DIALECT, "title": title, "type": "array",
        "prefixItems": [{"type": "number", "description": "timestamp_s: source time, s"},
                        {"type": "integer", "description": "seq: per-key sequence number"},
                        value],
        "minItems": 3, "maxItems": 3,
    }
    if description:
        schema["description"] = description
    return schema


ANY_SCHEMA: dict = {"$schema": DIALECT, "title": "genomz.any",
                    "description": "undeclared key: any MessagePack value"}
CLOCK_SCHEMA = _sample_schema("genomz.clock", {"type": "object"}, "the simulated clock: [t_s, tick, {...}]")
SAMPLE_SCHEMA = _sample_schema("genomz.sample", {}, "a sample of an undeclared type")


def _reply_schema(outputs: dict) -> dict:
    return {"type": "object", "required": ["status"], "properties": {
        "status": {"type": "string", "enum": ["done", "error", "sent", "running"]},
        "id": {"type": "integer"},
        "output": outputs,
        "exception": {"type": "object", "required": ["name"],
                      "properties": {"name": {"type": "string"}, "detail": {"type": "object"}}},
        "state": {"type": "string"},
        "elapsed_s": {"type": "number"},
    }}


def _trace_event_schema(service: ServiceInfo) -> dict:
    request = {"type": "object", "required": ["event", "input"], "properties": {
        "event": {"const": "request"}, "input": service.inputs}}
    reply = {"type": "object", "required": ["event", "reply"], "properties": {
        "event": {"const": "reply"}, "id": {"anyOf": [{"type": "integer"}, {"type": "null"}]},
        "reply": _reply_schema(service.outputs)}}
    return {"oneOf": [request, reply]}


def schema_for(info: KeyInfo, interface: Interface | None) -> tuple[str, dict]:
    """The schema name and JSON Schema of the messages on ``info.key``."""
    if info.kind is KeyKind.CLOCK:
        return CLOCK_SCHEMA["title"], CLOCK_SCHEMA
    if info.kind is KeyKind.OTHER:
        return ANY_SCHEMA["title"], ANY_SCHEMA
    port = interface.port(info.name) if interface is not None and info.kind is KeyKind.PORT else None
    if port is not None:
        name = f"{info.component}.{info.name}"
        return name, _sample_schema(name, port.schema, port.doc)
    service = interface.service(info.name) if interface is not None and info.kind is KeyKind.TRACE else None
    if service is not None:
        name = f"{info.component}.{info.name}.trace"
        return name, _sample_schema(name, _trace_event_schema(service),
                                    f"requests to and replies of {info.component}.{info.name}")
    return SAMPLE_SCHEMA["title"], SAMPLE_SCHEMA


# -- JSON form, for export ------------------------------------------------------------------
def json_schema_of(schema: dict) -> dict:
    """The JSON Schema of :func:`json_message_of`'s objects, from a recorded schema: a sample
    becomes ``{timestamp_s, seq, value}``, anything else ``{value}``."""
    items = schema.get("prefixItems")
    title = schema.get("title", "genomz.any")
    if schema.get("type") == "array" and isinstance(items, list) and len(items) == 3:
        props = {"timestamp_s": items[0], "seq": items[1], "value": items[2]}
        required = list(props)
    else:
        props = {"value": {k: v for k, v in schema.items() if k not in ("$schema", "title")}}
        required = []
    out = {"$schema": DIALECT, "title": title, "type": "object", "properties": props,
           "required": required}
    if "description" in schema:
        out["description"] = schema["description"]
    return out


def json_message_of(value: Any, schema: dict) -> dict:
    """A decoded message as the object :func:`json_schema_of` describes."""
    if json_schema_of(schema)["required"]:
        timestamp_s, seq, inner = value
        return {"timestamp_s": timestamp_s, "seq": seq, "value": inner}
    return {"value": value}


# -- stamps and gaps ------------------------------------------------------------------------
def sample_stamp(data: bytes) -> tuple[float, int] | None:
    """``(timestamp_s, seq)`` of a ``[timestamp_s, seq, value]`` sample, without decoding the
    value; None when ``data`` is not such a sample."""
    unpacker = msgpack.Unpacker(raw=False, strict_map_key=False)
    unpacker.feed(data)
    try:
        if unpacker.read_array_header() != 3:
            return None
        timestamp_s, seq = unpacker.unpack(), unpacker.unpack()
    except (ValueError, TypeError, msgpack.UnpackException, msgpack.OutOfData):
        return None
    if not isinstance(timestamp_s, (int, float)) or isinstance(timestamp_s, bool) \
            or not isinstance(seq, int) or isinstance(seq, bool):
        return None
    return float(timestamp_s), seq


class GapCounter:
    """Messages missing from a channel, from its sequence numbers. A sequence number that goes
    back (the writer restarted) starts counting afresh; the first one seen is never a gap."""

    def __init__(self) -> None:
        self.missing = 0
        self._last: int | None = None

    def observe(self, seq: int) -> None:
        if self._last is not None and seq > self._last + 1:
            self.missing += seq - self._last - 1
        self._last = seq


def interface_metadata(ns: str, interface: Interface) -> dict[str, str]:
    return {"ns": ns, "component": interface.name, "digest": interface.digest, "interface": json.dumps(interface.raw)}
