"""The Foxglove server's front door (docs/architecture.md, "Foxglove", "Rights"): the only
address Foxglove clients reach. The SDK's server cannot check an Origin, a credential or a
handshake's time, so it listens on a private loopback port and the door, a ``websockets``
server on the public address, stands before it:

- the handshake: an ``Origin`` not allowed is refused (403), a wrong token (401), a client
  whose rights are none (401); a handshake not done within :data:`HANDSHAKE_TIMEOUT_S` is
  closed, and past :data:`MAX_CLIENTS` connections a new one is refused (503);
- each accepted client gets a connection of its own to the SDK's server, and frames are
  relayed both ways: to a client without ``read`` only the server's info and statuses, from
  a client only subscriptions and asset fetches (with ``read``) and service calls;
- services are the door's own (:class:`Table`): the SDK's server has none, so that its private
  port calls nothing; a client with ``call`` sees them advertised and calls them, a client
  without sees none and a call is refused.
"""

from __future__ import annotations

import asyncio
import json
import logging
import ssl
import struct
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable

from websockets.asyncio.client import connect
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from genomz.foxglove.access import CALL, READ, Access, token_of_request
from genomz.foxglove.services import Service

__all__ = ["Door", "DoorError", "DoorCounters", "HANDSHAKE_TIMEOUT_S", "MAX_CLIENTS", "SUBPROTOCOL"]

SUBPROTOCOL = "foxglove.sdk.v1"
"""The one subprotocol foxglove-sdk 0.30 serves (a Foxglove client offers it first)."""
HANDSHAKE_TIMEOUT_S = 5.0
"""A connection that has not finished its opening handshake by then is closed."""
MAX_CLIENTS = 32
MAX_CLIENT_FRAME_BYTES = 1 << 20
"""The largest frame a client may send (a service request is at most 64 KiB)."""
MAX_CALLS_IN_FLIGHT = 8
"""Per connection: a call past these fails at once rather than queue."""
CALL_THREADS = 16
STOP_S = 5.0
SERVICE_CALL_REQUEST, SERVICE_CALL_RESPONSE = 2, 3
CLIENT_OPS = frozenset({"subscribe", "unsubscribe", "fetchAsset"})
"""The text messages relayed from a client that may read; every other is dropped."""
NO_READ_OPS = frozenset({"serverInfo", "status", "removeStatus"})
"""The server's text messages a client without ``read`` still gets."""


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
    user: str | None
    rights: frozenset[str]
    ready: bool = False
    """serverInfo forwarded: advertisements may follow."""
    calls: int = 0


class Table:
    """The services served, by id; changed from any thread, read on the door's loop."""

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
    upstream_port: int
    """The SDK's server, on 127.0.0.1."""
    access: Access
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
            self._loop.call_soon_threadsafe(call)

    async def _main(self, started: threading.Event, failure: list[BaseException]) -> None:
        self._loop, self._stopped = asyncio.get_running_loop(), asyncio.Event()
        quiet = logging.getLogger("genomz.foxglove.door")
        quiet.propagate, quiet.level = False, logging.CRITICAL  # what goes wrong is counted and said by us
        try:
            server: Server = await serve(
                self._serve, self.host, self.port, process_request=self._handshake, subprotocols=[SUBPROTOCOL],
                open_timeout=HANDSHAKE_TIMEOUT_S, max_size=MAX_CLIENT_FRAME_BYTES, ssl=self.tls, logger=quiet, compression=None,
                server_header=None)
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
        client = _Client(ws, user, rights)
        try:
            async with connect(f"ws://127.0.0.1:{self.upstream_port}", subprotocols=[SUBPROTOCOL],
                               max_size=None, open_timeout=HANDSHAKE_TIMEOUT_S, compression=None) as up:
                self._clients.add(client)
                relays = [asyncio.create_task(self._downstream(up, client)),
                          asyncio.create_task(self._upstream(client, up))]
                await asyncio.wait(relays, return_when=asyncio.FIRST_COMPLETED)
                for task in relays:
                    task.cancel()
        except ConnectionClosed:
            pass
        except Exception as e:  # the SDK's side unreachable, or a bug of ours: this client only
            self._warn_once(f"relay:{type(e).__name__}", f"relaying a client failed: {type(e).__name__}: {e}")
        finally:
            self._clients.discard(client)

    async def _downstream(self, up: Any, client: _Client) -> None:
        """The SDK's frames to the client, as its rights allow."""
        async for frame in up:
            if isinstance(frame, str):
                op = _op(frame)
                if READ not in client.rights and op not in NO_READ_OPS:
                    continue
                if op == "serverInfo":
                    await client.ws.send(_server_info(frame, client.rights))
                    client.ready = True
                    await self._send_services(client, list(self._table.by_id.items()))
                    continue
            elif READ not in client.rights:
                continue
            await client.ws.send(frame)

    async def _upstream(self, client: _Client, up: Any) -> None:
        """The client's frames: those it may send to the SDK, its service calls to the door."""
        async for frame in client.ws:
            if isinstance(frame, bytes):
                if frame[:1] == bytes([SERVICE_CALL_REQUEST]) and len(frame) >= 13:
                    asyncio.create_task(self._call(client, frame))
                else:
                    self.counters.dropped_frames += 1
            elif READ in client.rights and _op(frame) in CLIENT_OPS:
                await up.send(frame)
            else:
                self.counters.dropped_frames += 1

    # -- services --------------------------------------------------------------------------
    async def _call(self, client: _Client, frame: bytes) -> None:
        service_id, call_id, n = struct.unpack_from("<III", frame, 1)
        encoding, payload = frame[13:13 + n], frame[13 + n:]
        service = self._table.by_id.get(service_id)
        if CALL not in client.rights or service is None:
            self.counters.refused_calls += 1
            await _fail(client, service_id, call_id, "no such service (or not yours to call)")
            return
        if client.calls >= MAX_CALLS_IN_FLIGHT:
            self.counters.refused_calls += 1
            await _fail(client, service_id, call_id, f"too many calls in flight (at most {MAX_CALLS_IN_FLIGHT})")
            return
        client.calls += 1
        try:
            response = await asyncio.get_running_loop().run_in_executor(self._calls, service.call, payload)
        except Exception as e:  # the call's failure: its one line goes to the client
            await _fail(client, service_id, call_id, str(e) or type(e).__name__)
            return
        finally:
            client.calls -= 1
        await _send(client, struct.pack("<BIII", SERVICE_CALL_RESPONSE, service_id, call_id, len(encoding))
                    + encoding + response)

    def _advertise(self, added: list[tuple[int, Service]]) -> None:
        for client in list(self._clients):
            asyncio.ensure_future(self._send_services(client, added))

    async def _send_services(self, client: _Client, services: list[tuple[int, Service]]) -> None:
        if services and client.ready and CALL in client.rights:
            await _send(client, json.dumps({"op": "advertiseServices",
                                            "services": [s.advertisement(sid) for sid, s in services]}))

    def _unadvertise(self, gone: list[int]) -> None:
        text = json.dumps({"op": "unadvertiseServices", "serviceIds": gone})
        for client in list(self._clients):
            if gone and client.ready and CALL in client.rights:
                asyncio.ensure_future(_send(client, text))

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.warn(text)


def _op(frame: str) -> Any:
    try:
        message = json.loads(frame)
    except (ValueError, RecursionError):
        return None
    return message.get("op") if isinstance(message, dict) else None


def _server_info(frame: str, rights: frozenset[str]) -> str:
    """The SDK's serverInfo, without the services capability for a client that may not call."""
    info = json.loads(frame)
    if CALL not in rights:
        info["capabilities"] = [c for c in info.get("capabilities", []) if c != "services"]
    return json.dumps(info)


async def _fail(client: _Client, service_id: int, call_id: int, text: str) -> None:
    await _send(client, json.dumps({"op": "serviceCallFailure", "serviceId": service_id, "callId": call_id,
                                    "message": text}))


async def _send(client: _Client, message: str | bytes) -> None:
    try:
        await client.ws.send(message)
    except ConnectionClosed:
        pass
