"""A tiny Foxglove WebSocket protocol client for the tests (the protocol's spec: text messages
are JSON objects with an ``op``; binary ones start with an opcode byte, integers little-endian),
and ``genomz foxglove`` run as a subprocess."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

from websockets.sync.client import ClientConnection, connect

from genomz.procs import stop_processes
from tests.support import ROOT

FIXTURE_VIEWS = ROOT / "tests" / "fixtures" / "foxglove"
VIEW = "fixture_robot_view"
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA, TIME, SERVICE_CALL_RESPONSE, FETCH_ASSET_RESPONSE = 1, 2, 3, 4
SERVICE_CALL_REQUEST = 2


@dataclass
class Message:
    subscription: int
    log_time_ns: int
    payload: bytes


@dataclass
class FoxgloveClient:
    """What the server said so far: its info, channels and services by id, messages, time."""

    ws: ClientConnection
    server_info: dict | None = None
    channels: dict[int, dict] = field(default_factory=dict)
    services: dict[int, dict] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    times_ns: list[int] = field(default_factory=list)
    replies: dict[int, Any] = field(default_factory=dict)
    assets: dict[int, tuple[int, str, bytes]] = field(default_factory=dict)
    statuses: list[dict] = field(default_factory=list)
    _subscriptions: dict[int, int] = field(default_factory=dict)
    _next_id: int = 1

    @classmethod
    @contextmanager
    def open(cls, url: str) -> Iterator["FoxgloveClient"]:
        with connect(url, subprotocols=SUBPROTOCOLS, open_timeout=10, max_size=None, max_queue=None) as ws:
            yield cls(ws)

    # -- reading ---------------------------------------------------------------------------
    def until(self, predicate: Callable[[], Any], timeout_s: float = 20.0) -> Any:
        """Read messages until ``predicate()`` is true (its value), or fail after ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while not (value := predicate()):
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f"not seen within {timeout_s} s: {predicate}; channels "
                                     f"{sorted(c['topic'] for c in self.channels.values())}")
            try:
                self._take(self.ws.recv(timeout=min(left, 1.0)))
            except TimeoutError:
                pass
        return value

    def _take(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            self._take_text(json.loads(frame))
            return
        op = frame[0]
        if op == MESSAGE_DATA:
            sub, t = struct.unpack_from("<IQ", frame, 1)
            self.messages.append(Message(sub, t, frame[13:]))
        elif op == TIME:
            self.times_ns.append(struct.unpack_from("<Q", frame, 1)[0])
        elif op == SERVICE_CALL_RESPONSE:
            _, call, n = struct.unpack_from("<III", frame, 1)
            self.replies[call] = json.loads(frame[13 + n:])
        elif op == FETCH_ASSET_RESPONSE:
            request, status, n = struct.unpack_from("<IBI", frame, 1)
            self.assets[request] = (status, frame[10:10 + n].decode(), frame[10 + n:])

    def _take_text(self, msg: dict) -> None:
        op = msg["op"]
        if op == "serverInfo":
            self.server_info = msg
        elif op == "advertise":
            self.channels.update({c["id"]: c for c in msg["channels"]})
        elif op == "unadvertise":
            for cid in msg["channelIds"]:
                self.channels.pop(cid, None)
        elif op == "advertiseServices":
            self.services.update({s["id"]: s for s in msg["services"]})
        elif op == "unadvertiseServices":
            for sid in msg["serviceIds"]:
                self.services.pop(sid, None)
        elif op == "serviceCallFailure":
            self.replies[msg["callId"]] = {"failure": msg["message"]}
        elif op == "status":
            self.statuses.append(msg)

    # -- asking ----------------------------------------------------------------------------
    def channel(self, topic: str) -> dict | None:
        return next((c for c in self.channels.values() if c["topic"] == topic), None)

    def subscribe(self, topic: str, timeout_s: float = 20.0) -> int:
        """Subscribe to ``topic`` once advertised: the subscription id."""
        channel = self.until(lambda: self.channel(topic), timeout_s)
        sub = self._new_id()
        self._subscriptions[sub] = channel["id"]
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": sub, "channelId": channel["id"]}]}))
        return sub

    def unsubscribe(self, sub: int) -> None:
        self.ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [sub]}))

    def received(self, sub: int) -> list[Message]:
        return [m for m in self.messages if m.subscription == sub]

    def json_messages(self, sub: int) -> list[tuple[int, dict]]:
        return [(m.log_time_ns, json.loads(m.payload)) for m in self.received(sub)]

    def call(self, name: str, request: dict, timeout_s: float = 30.0) -> Any:
        """Call service ``name`` (JSON): its decoded reply, or ``{"failure": text}``."""
        service = self.until(lambda: next((s for s in self.services.values() if s["name"] == name), None))
        call = self._new_id()
        encoding = b"json"
        self.ws.send(struct.pack("<BIII", SERVICE_CALL_REQUEST, service["id"], call, len(encoding))
                     + encoding + json.dumps(request).encode())
        self.until(lambda: call in self.replies, timeout_s)
        return self.replies[call]

    def call_by_id(self, service_ids: Any, request: dict, timeout_s: float = 30.0) -> list[Any]:
        """Call each of ``service_ids``, advertised or not (as a hostile client would): the replies."""
        calls = []
        for service_id in service_ids:
            call = self._new_id()
            calls.append(call)
            self.ws.send(struct.pack("<BIII", SERVICE_CALL_REQUEST, service_id, call, 4) + b"json"
                         + json.dumps(request).encode())
        self.until(lambda: all(c in self.replies for c in calls), timeout_s)
        return [self.replies[c] for c in calls]

    def fetch_asset(self, uri: str) -> tuple[int, str, bytes]:
        """``(status, error, data)`` of asset ``uri``."""
        request = self._new_id()
        self.ws.send(json.dumps({"op": "fetchAsset", "uri": uri, "requestId": request}))
        return self.until(lambda: self.assets.get(request))

    def _new_id(self) -> int:
        self._next_id += 1
        return self._next_id


@dataclass
class Served:
    proc: subprocess.Popen
    url: str


def server_command(ns: str, *options: str) -> list[str]:
    return [sys.executable, "-m", "genomz.cli", "--ns", ns, "foxglove", *options]


def server_env() -> dict[str, str]:
    """The environment in which ``--view fixture_robot_view`` imports (the fixture's folder)."""
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(FIXTURE_VIEWS), os.environ.get("PYTHONPATH", "")])}


def start_server(ns: str, *options: str) -> Served:
    """``genomz --ns NS foxglove --port 0 --json OPTIONS``, once it printed where it serves."""
    proc = subprocess.Popen(server_command(ns, "--port", "0", "--json", *options), cwd=ROOT, env=server_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    if not line:
        raise AssertionError(f"genomz foxglove did not start: {stop_server(proc)}")
    return Served(proc, json.loads(line)["url"])


def stop_server(proc: subprocess.Popen) -> tuple[int | None, str]:
    """SIGINT, then SIGKILL if it lingers: its exit code and stderr."""
    stop_processes([proc], [(signal.SIGINT, 20.0), (signal.SIGKILL, 0.0)])
    err = proc.stderr.read() if proc.stderr else ""
    for stream in (proc.stdout, proc.stderr):
        if stream:
            stream.close()
    return proc.returncode, err


def protobuf_fields(data: bytes) -> dict[int, list[Any]]:
    """The top-level fields of a protobuf message by number: varints as ints, 64-bit fields as
    doubles, length-delimited ones as bytes (a nested message: call again on it)."""
    fields: dict[int, list[Any]] = {}
    i = 0
    while i < len(data):
        key, i = _varint(data, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _varint(data, i)
        elif wire == 1:
            value, i = struct.unpack_from("<d", data, i)[0], i + 8
        elif wire == 2:
            n, i = _varint(data, i)
            value, i = data[i:i + n], i + n
        elif wire == 5:
            value, i = struct.unpack_from("<I", data, i)[0], i + 4
        else:
            raise ValueError(f"wire type {wire}")
        fields.setdefault(number, []).append(value)
    return fields


def _varint(data: bytes, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[i]
        i += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            return value, i


def log_entry(payload: bytes) -> tuple[str, str]:
    """``(name, message)`` of a ``foxglove.Log``."""
    fields = protobuf_fields(payload)
    return fields.get(4, [b""])[0].decode(), fields.get(3, [b""])[0].decode()


def frames(payload: bytes) -> dict[str, float]:
    """The x translation of each child frame of a ``foxglove.FrameTransforms``, by name."""
    out = {}
    for transform in protobuf_fields(payload).get(1, []):
        fields = protobuf_fields(transform)
        out[fields[3][0].decode()] = protobuf_fields(fields[4][0]).get(1, [0.0])[0] if 4 in fields else 0.0
    return out
