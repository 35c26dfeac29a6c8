"""The Foxglove server's door (docs/architecture.md, "Foxglove", "Rights"): the one socket
Foxglove clients reach, a ``websockets`` server speaking Foxglove's WebSocket protocol with the
channels of :mod:`genomz.foxglove.hub`. foxglove-sdk's own server can check no Origin, no
credential and no handshake's time, and anyone on the machine (a web page too) could reach it
on any port it listened on: so there is none; the SDK gives the well-known messages and their
schemas.

- the handshake: an ``Origin`` not allowed is refused (403), a wrong token (401), a client
  whose rights are none (401); a handshake not done within :data:`HANDSHAKE_TIMEOUT_S` is
  closed, and past :data:`MAX_CLIENTS` connections a new one is refused (503);
- a client without ``read`` gets the server's info only; with it, the channels, and its
  subscriptions and asset fetches are served; every other message of a client is dropped;
- services are the door's own (:class:`Table`): a client with ``call`` sees them advertised
  and calls them, a client without sees none and a call is refused.
"""

from __future__ import annotations

import asyncio
import json
import logging
import ssl
import struct
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from genomz.foxglove.access import CALL, READ, Access, token_of_request
from genomz.foxglove.hub import Hub, Peer
from genomz.foxglove.services import Service

__all__ = ["Door", "DoorError", "DoorCounters", "HANDSHAKE_TIMEOUT_S", "MAX_CLIENTS", "SUBPROTOCOL"]

SUBPROTOCOL = "foxglove.sdk.v1"
"""The subprotocol served (what foxglove-sdk 0.30 serves; a Foxglove client offers it first)."""
HANDSHAKE_TIMEOUT_S = 5.0
"""A connection that has not finished its opening handshake by then is closed."""
MAX_CLIENTS = 32
MAX_CLIENT_FRAME_BYTES = 1 << 20
"""The largest frame a client may send (a service request is at most 64 KiB)."""
MAX_CALLS_IN_FLIGHT = 8
"""Per connection: a call (or an asset fetch) past these fails at once rather than queue."""
CALL_THREADS = 16
STOP_S = 5.0
SERVICE_CALL_REQUEST, SERVICE_CALL_RESPONSE, FETCH_ASSET_RESPONSE = 2, 3, 4
AssetHandler = Callable[[str], "bytes | None"]


class DoorError(Exception):
    """The door cannot listen (its port taken, say)."""


@dataclass
class DoorCounters:
    refused_origin: int = 0
    refused_credential: int = 0
    refused_full: int = 0
    dropped_frames: int = 0
    """Frames a client sent that it may not (or that were not frames of the protocol)."""
    refused_calls: int = 0

    def summary(self) -> str:
        counts = ((self.refused_origin, "handshakes refused (origin)"),
                  (self.refused_credential, "handshakes refused (credential)"),
                  (self.refused_full, "handshakes refused (too many clients)"),
                  (self.dropped_frames, "client frames dropped"), (self.refused_calls, "service calls refused"))
        return ", ".join(f"{n} {what}" for n, what in counts if n)


@dataclass(eq=False)
class _Client:
    ws: ServerConnection
    peer: Peer
    user: str | None
    rights: frozenset[str]
    in_flight: int = 0
    """Its service calls and asset fetches running."""


class Table:
    """The services served, by id; changed and read on the door's loop only."""

    def __init__(self) -> None:
        self.by_id: dict[int, Service] = {}
        self._next_id = 1

    def add(self, services: list[Service]) -> list[tuple[int, Service]]:
        added = []
        for service in services:
            self.remove([service.name])
            added.append((self._next_id, service))
            self.by_id[self._next_id] = service
            self._next_id += 1
        return added

    def remove(self, names: list[str]) -> list[int]:
        gone = [sid for sid, s in self.by_id.items() if s.name in names]
        for sid in gone:
            del self.by_id[sid]
        return gone


@dataclass
class Door:
    host: str
    port: int
    hub: Hub
    access: Access
    name: str = "genomz"
    assets: AssetHandler | None = None
    tls: ssl.SSLContext | None = None
    warn: Callable[[str], None] = lambda text: None
    counters: DoorCounters = field(default_factory=DoorCounters)
    bound_port: int = 0
    _table: Table = field(default_factory=Table)
    _clients: set[_Client] = field(default_factory=set)
    _loop: asyncio.AbstractEventLoop | None = None
    _stopped: asyncio.Event | None = None
    _thread: threading.Thread | None = None
    _calls: ThreadPoolExecutor = field(default_factory=lambda: ThreadPoolExecutor(CALL_THREADS, "foxglove-call"))
    _warned: set[str] = field(default_factory=set)
    _next_client_id: int = 1
    _session_id: str = field(default_factory=lambda: str(time.time_ns() // 1_000_000))

    # -- life (from the server's thread) ---------------------------------------------------
    def start(self) -> None:
        """Listen; raises :class:`DoorError` when it cannot."""
        started = threading.Event()
        failure: list[BaseException] = []
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main(started, failure)),
                                        name="foxglove-door", daemon=True)
        self._thread.start()
        started.wait()
        if failure:
            raise DoorError(str(failure[0]))

    def stop(self) -> None:
        if self._loop is not None and self._stopped is not None:
            self._loop.call_soon_threadsafe(self._stopped.set)
        if self._thread is not None:
            self._thread.join(STOP_S * 2)
        self._calls.shutdown(wait=False, cancel_futures=True)

    def add_services(self, services: list[Service]) -> None:
        self._on_loop(lambda: self._advertise(self._table.add(services)))

    def remove_services(self, names: list[str]) -> None:
        self._on_loop(lambda: self._unadvertise(self._table.remove(names)))

    def _on_loop(self, call: Callable[[], None]) -> None:
        if self._loop is not None and not self._loop.is_closed():
            try:
                self._loop.call_soon_threadsafe(call)
            except RuntimeError:  # the loop closed meanwhile: we are stopping
                pass

    async def _main(self, started: threading.Event, failure: list[BaseException]) -> None:
        self._loop, self._stopped = asyncio.get_running_loop(), asyncio.Event()
        quiet = logging.getLogger("genomz.foxglove.door")
        quiet.propagate, quiet.level = False, logging.CRITICAL  # what goes wrong is counted and said by us
        tls = {"ssl": self.tls, "ssl_handshake_timeout": HANDSHAKE_TIMEOUT_S} if self.tls else {}
        try:
            server: Server = await serve(
                self._serve, self.host, self.port, process_request=self._handshake, subprotocols=[SUBPROTOCOL],
                open_timeout=HANDSHAKE_TIMEOUT_S, max_size=MAX_CLIENT_FRAME_BYTES, logger=quiet,
                compression=None, server_header=None, **tls)
        except OSError as e:
            failure.append(e)
            started.set()
            return
        self.bound_port = server.sockets[0].getsockname()[1]
        started.set()
        await self._stopped.wait()
        server.close()
        await asyncio.wait_for(server.wait_closed(), STOP_S)

    # -- the handshake ---------------------------------------------------------------------
    def _handshake(self, connection: ServerConnection, request: Request) -> Response | None:
        origins = request.headers.get_all("Origin")
        if len(origins) > 1 or not self.access.origin_allowed(origins[0] if origins else None):
            self.counters.refused_origin += 1
            self._warn_once("origin", f"refused a connection from origin {origins[0][:80] if origins else '?'!r} "
                                      "(allowed: no origin, the Foxglove app's, [foxglove] origins)")
            return connection.respond(403, "origin not allowed\n")
        authorization = request.headers.get_all("Authorization")
        granted = self.access.rights(token_of_request(request.path, authorization[0] if authorization else None))
        if granted is None or not granted[1]:
            self.counters.refused_credential += 1
            return connection.respond(401, "a valid token is needed (ws://HOST:PORT/?token=...)\n")
        if len(self._clients) >= MAX_CLIENTS:
            self.counters.refused_full += 1
            return connection.respond(503, f"too many clients (at most {MAX_CLIENTS})\n")
        connection.genomz_granted = granted  # type: ignore[attr-defined]
        return None

    # -- a client --------------------------------------------------------------------------
    async def _serve(self, ws: ServerConnection) -> None:
        user, rights = ws.genomz_granted  # type: ignore[attr-defined]
        loop, wake = asyncio.get_running_loop(), asyncio.Event()
        peer = Peer(self._next_client_id, lambda: loop.call_soon_threadsafe(wake.set))
        self._next_client_id += 1
        client = _Client(ws, peer, user, rights)
        self._clients.add(client)
        self.hub.join(peer, self._server_info(rights), READ in rights)
        self._send_services(client, list(self._table.by_id.items()))
        sender = asyncio.create_task(self._send_frames(client, wake))
        try:
            async for frame in ws:
                self._take(client, frame)
        except ConnectionClosed:
            pass
        except Exception as e:  # a bug of ours: this client only
            self._warn_once(f"client:{type(e).__name__}", f"serving a client failed: {type(e).__name__}: {e}")
        finally:
            sender.cancel()
            self.hub.leave(peer)
            self._clients.discard(client)

    def _server_info(self, rights: frozenset[str]) -> str:
        capabilities = ["time"] + (["assets"] if self.assets and READ in rights else []) \
            + (["services"] if CALL in rights else [])
        return json.dumps({"op": "serverInfo", "name": self.name, "capabilities": capabilities,
                           "supportedEncodings": ["json"], "metadata": {}, "sessionId": self._session_id})

    async def _send_frames(self, client: _Client, wake: asyncio.Event) -> None:
        try:
            while True:
                await wake.wait()
                wake.clear()
                if client.peer.gone:
                    await client.ws.close(1008, "too slow: frames not read")
                    return
                for frame in self.hub.take(client.peer):
                    await client.ws.send(frame)
        except ConnectionClosed:
            pass

    def _take(self, client: _Client, frame: str | bytes) -> None:
        """A client's frame: its service calls; with ``read``, its subscriptions and asset fetches."""
        if isinstance(frame, bytes):
            if frame[:1] == bytes([SERVICE_CALL_REQUEST]) and len(frame) >= 13:
                asyncio.ensure_future(self._call(client, frame))
            else:
                self.counters.dropped_frames += 1
            return
        message = _json_object(frame)
        op = message.get("op")
        if READ not in client.rights or not self._take_reading(client, op, message):
            self.counters.dropped_frames += 1

    def _take_reading(self, client: _Client, op: Any, message: dict) -> bool:
        if op == "subscribe" and isinstance(message.get("subscriptions"), list):
            self.hub.subscribe(client.peer, [(s["id"], s["channelId"]) for s in message["subscriptions"]
                                             if isinstance(s, dict) and _ints(s.get("id"), s.get("channelId"))])
        elif op == "unsubscribe" and isinstance(message.get("subscriptionIds"), list):
            self.hub.unsubscribe(client.peer, [i for i in message["subscriptionIds"] if _ints(i)])
        elif op == "fetchAsset" and isinstance(message.get("uri"), str) and _ints(message.get("requestId")):
            asyncio.ensure_future(self._fetch(client, message["uri"], message["requestId"]))
        else:
            return False
        return True

    # -- services and assets ---------------------------------------------------------------
    async def _call(self, client: _Client, frame: bytes) -> None:
        service_id, call_id, n = struct.unpack_from("<III", frame, 1)
        encoding, payload = frame[13:13 + n], frame[13 + n:]
        service = self._table.by_id.get(service_id)
        if CALL not in client.rights or service is None:
            self.counters.refused_calls += 1
            self._fail(client, service_id, call_id, "no such service (or not yours to call)")
            return
        try:
            response = await self._in_thread(client, service.call, payload)
        except Exception as e:  # the call's failure: its one line goes to the client
            self._fail(client, service_id, call_id, str(e) or type(e).__name__)
            return
        self.hub.send(client.peer, struct.pack("<BIII", SERVICE_CALL_RESPONSE, service_id, call_id, len(encoding))
                      + encoding + response)

    async def _fetch(self, client: _Client, uri: str, request_id: int) -> None:
        try:
            data = await self._in_thread(client, self.assets, uri) if self.assets else None
            error = "" if data is not None else "not found"
        except Exception as e:  # the view's failure (said by the server), or too many in flight
            data, error = None, str(e) or type(e).__name__
        status = 0 if data is not None else 1
        self.hub.send(client.peer, struct.pack("<BIBI", FETCH_ASSET_RESPONSE, request_id, status, len(error.encode()))
                      + error.encode() + (data or b""))

    async def _in_thread(self, client: _Client, call: Callable[[Any], Any], argument: Any) -> Any:
        """``call(argument)`` in a thread of the door's pool, at most :data:`MAX_CALLS_IN_FLIGHT` per client."""
        if client.in_flight >= MAX_CALLS_IN_FLIGHT:
            self.counters.refused_calls += 1
            raise RuntimeError(f"too many calls in flight (at most {MAX_CALLS_IN_FLIGHT})")
        client.in_flight += 1
        try:
            return await asyncio.get_running_loop().run_in_executor(self._calls, call, argument)
        finally:
            client.in_flight -= 1

    def _fail(self, client: _Client, service_id: int, call_id: int, text: str) -> None:
        self.hub.send(client.peer, json.dumps({"op": "serviceCallFailure", "serviceId": service_id,
                                               "callId": call_id, "message": text}))

    def _advertise(self, added: list[tuple[int, Service]]) -> None:
        for client in list(self._clients):
            self._send_services(client, added)

    def _send_services(self, client: _Client, services: list[tuple[int, Service]]) -> None:
        if services and CALL in client.rights:
            self.hub.send(client.peer, json.dumps({"op": "advertiseServices",
                                                   "services": [s.advertisement(sid) for sid, s in services]}))

    def _unadvertise(self, gone: list[int]) -> None:
        for client in list(self._clients):
            if gone and CALL in client.rights:
                self.hub.send(client.peer, json.dumps({"op": "unadvertiseServices", "serviceIds": gone}))

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.warn(text)


def _json_object(frame: str) -> dict:
    try:
        message = json.loads(frame)
    except (ValueError, RecursionError):
        return {}
    return message if isinstance(message, dict) else {}


def _ints(*values: Any) -> bool:
    return all(type(v) is int and 0 <= v < 1 << 32 for v in values)
