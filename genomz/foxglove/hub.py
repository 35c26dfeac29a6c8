"""The channels the live server serves and who subscribes to them: Foxglove's WebSocket
protocol (its ``foxglove.sdk.v1`` flavour, frames as foxglove-sdk 0.30 sends them) on the
server's side, without the network (the door, :mod:`genomz.foxglove.door`, owns the sockets).

A channel is JSON (a JSON Schema, messages ``json.dumps``'d) or one of the SDK's well-known
messages (``foxglove.messages``: its protobuf schema and ``encode()``). Logging to a channel
queues a message-data frame to each of its subscribers; each client's queue is bounded
(:data:`BACKLOG`): past it the oldest data frame is dropped, and a client whose control frames
alone pass :data:`MAX_CONTROL` is dropped (it does not read). Thread-safe: the server's pump
logs, the door's loop subscribes.
"""

from __future__ import annotations

import base64
import json
import struct
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

__all__ = ["Hub", "HubChannel", "Peer", "BACKLOG", "MAX_CONTROL", "MAX_SUBSCRIPTIONS"]

BACKLOG = 1024
"""Data frames (messages, time) queued per client before the oldest is dropped (the SDK's default)."""
MAX_CONTROL = 4096
MAX_SUBSCRIPTIONS = 4096
"""Per client: subscriptions past these are ignored."""
MESSAGE_DATA, TIME = 1, 2


@dataclass(eq=False)
class Peer:
    """A client as the hub sees it: its frames to send, woken by ``wake`` (from any thread)."""
    id: int
    wake: Callable[[], None]
    frames: deque[tuple[bool, str | bytes]] = field(default_factory=deque)
    """``(is_data, frame)``, oldest first."""
    subscriptions: dict[int, int] = field(default_factory=dict)
    """subscription id -> channel id."""
    dropped: int = 0
    gone: bool = False


class HubChannel:
    """What the server logs to (the SDK's ``Channel`` methods it used)."""

    def __init__(self, hub: "Hub", channel_id: int, topic: str, encoding: str, schema_name: str,
                 schema_encoding: str, schema: str):
        self._hub, self._id, self.topic, self.encoding = hub, channel_id, topic, encoding
        self._schema_name, self._schema_encoding, self._schema = schema_name, schema_encoding, schema

    def id(self) -> int:
        return self._id

    def schema_name(self) -> str:
        return self._schema_name

    def has_sinks(self) -> bool:
        return self._hub.has_subscribers(self._id)

    def log(self, message: Any, log_time: int) -> None:
        """``message``: a JSON-ready object on a JSON channel, a ``foxglove.messages`` one on a typed one.
        Raises ValueError, TypeError or RecursionError for a value JSON cannot carry."""
        payload = json.dumps(message).encode() if self.encoding == "json" else message.encode()
        self._hub.publish(self._id, payload, log_time)

    def close(self) -> None:
        self._hub.close(self._id)

    def advertisement(self) -> dict:
        return {"id": self._id, "topic": self.topic, "encoding": self.encoding, "schemaName": self._schema_name,
                "schemaEncoding": self._schema_encoding, "schema": self._schema}


class Hub:
    """Every channel, every client, and who subscribes to what."""

    def __init__(self, on_watch: Callable[[int, int, bool], None]):
        """``on_watch(channel_id, client_id, subscribed)``: a client (un)subscribed (a client that
        goes unsubscribes from everything)."""
        self._on_watch = on_watch
        self._lock = threading.Lock()
        self._channels: dict[int, HubChannel] = {}
        self._peers: set[Peer] = set()
        self._subscribers: dict[int, dict[Peer, int]] = {}
        """channel id -> the subscribed clients and their subscription id."""
        self._next_id = 1

    # -- channels (the server's pump) ------------------------------------------------------
    def json_channel(self, topic: str, schema: dict) -> HubChannel:
        """Raises TypeError or ValueError for a schema JSON cannot carry."""
        text = json.dumps(schema)
        return self._add(topic, "json", str(schema.get("title") or topic), "jsonschema", text)

    def typed_channel(self, topic: str, message_class: Any) -> HubChannel:
        schema = message_class.get_schema()
        return self._add(topic, schema.encoding, schema.name, schema.encoding,
                         base64.b64encode(bytes(schema.data)).decode())

    def _add(self, topic: str, encoding: str, schema_name: str, schema_encoding: str, schema: str) -> HubChannel:
        with self._lock:
            channel = HubChannel(self, self._next_id, topic, encoding, schema_name, schema_encoding, schema)
            self._next_id += 1
            self._channels[channel.id()] = channel
            self._subscribers[channel.id()] = {}
            self._broadcast_control(json.dumps({"op": "advertise", "channels": [channel.advertisement()]}))
        return channel

    def close(self, channel_id: int) -> None:
        with self._lock:
            if self._channels.pop(channel_id, None) is None:
                return
            for peer in self._subscribers.pop(channel_id, {}):
                peer.subscriptions = {s: c for s, c in peer.subscriptions.items() if c != channel_id}
            self._broadcast_control(json.dumps({"op": "unadvertise", "channelIds": [channel_id]}))

    def has_subscribers(self, channel_id: int) -> bool:
        return bool(self._subscribers.get(channel_id))

    def publish(self, channel_id: int, payload: bytes, log_time_ns: int) -> None:
        with self._lock:
            for peer, subscription in self._subscribers.get(channel_id, {}).items():
                _push(peer, True, struct.pack("<BIQ", MESSAGE_DATA, subscription, log_time_ns) + payload)

    def broadcast_time(self, time_ns: int) -> None:
        frame = struct.pack("<BQ", TIME, time_ns)
        with self._lock:
            for peer in self._peers:
                _push(peer, True, frame)

    def _broadcast_control(self, frame: str) -> None:
        for peer in self._peers:
            _push(peer, False, frame)

    # -- clients (the door's loop) ---------------------------------------------------------
    def join(self, peer: Peer, server_info: str, reads: bool) -> None:
        """``peer`` gets ``server_info`` and, if it ``reads``, every channel and what follows."""
        with self._lock:
            _push(peer, False, server_info)
            if reads:
                self._peers.add(peer)
                if self._channels:
                    _push(peer, False, json.dumps({"op": "advertise", "channels": [
                        c.advertisement() for c in self._channels.values()]}))

    def leave(self, peer: Peer) -> None:
        with self._lock:
            self._peers.discard(peer)
            gone = list(peer.subscriptions)
        self.unsubscribe(peer, gone)

    def subscribe(self, peer: Peer, subscriptions: list[tuple[int, int]]) -> None:
        watched = []
        with self._lock:
            for subscription, channel_id in subscriptions:
                subscribers = self._subscribers.get(channel_id)
                if subscribers is None or subscription in peer.subscriptions or peer in subscribers \
                        or len(peer.subscriptions) >= MAX_SUBSCRIPTIONS:
                    continue
                peer.subscriptions[subscription] = channel_id
                subscribers[peer] = subscription
                watched.append(channel_id)
        for channel_id in watched:
            self._on_watch(channel_id, peer.id, True)

    def unsubscribe(self, peer: Peer, subscriptions: list[int]) -> None:
        unwatched = []
        with self._lock:
            for subscription in subscriptions:
                channel_id = peer.subscriptions.pop(subscription, None)
                if channel_id is not None and self._subscribers.get(channel_id, {}).pop(peer, None) is not None:
                    unwatched.append(channel_id)
        for channel_id in unwatched:
            self._on_watch(channel_id, peer.id, False)

    def send(self, peer: Peer, frame: str | bytes) -> None:
        """A frame of the door's own (a service's reply, an asset) to ``peer``."""
        with self._lock:
            _push(peer, False, frame)

    def take(self, peer: Peer) -> list[str | bytes]:
        """``peer``'s frames to send now, oldest first."""
        with self._lock:
            frames = [frame for _, frame in peer.frames]
            peer.frames.clear()
        return frames


def _push(peer: Peer, is_data: bool, frame: str | bytes) -> None:
    """Queue ``frame`` (the caller holds the hub's lock): past :data:`BACKLOG` the oldest data
    frame goes, past :data:`MAX_CONTROL` frames the peer is gone."""
    if peer.gone:
        return
    peer.frames.append((is_data, frame))
    if len(peer.frames) > BACKLOG:
        oldest = next((i for i, (data, _) in enumerate(peer.frames) if data), None)
        if oldest is not None:
            del peer.frames[oldest]
            peer.dropped += 1
        elif len(peer.frames) > MAX_CONTROL:
            peer.gone = True
    if len(peer.frames) == 1 or peer.gone:
        peer.wake()
