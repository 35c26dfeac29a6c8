"""The live Foxglove server: one namespace served over Foxglove's WebSocket protocol with the
official SDK (docs/architecture.md, "Foxglove").

- Components are found by their liveliness tokens; each out port of a live component is a JSON
  channel ``/<component>/<port>`` with its JSON Schema (:mod:`genomz.foxglove.ports`), closed
  when the token goes. Zenoh is subscribed for a port only while a Foxglove client subscribes
  to its channel, or while the view reads it.
- Time is the deployment's clock: while ``<ns>/@clock`` ticks (lockstep), a message's log time
  is its sample's own timestamp (simulated time); otherwise the wall time it was received at.
  The server time Foxglove shows (the Time capability) follows the same clock.
- The view (:mod:`genomz.foxglove.view`) gives ``/robot_description``, the assets, the static
  scene, and the typed messages (``/tf``, ``/scene``, ``/log``) of its input ports' samples.
  ``/robot_description`` and the static scene are sent again to each new subscriber.
- The processes' log lines (``--log-dir``) go on ``/log`` as ``foxglove.Log``.
- Services are Foxglove services (:mod:`genomz.foxglove.services`), those the deployment's
  :class:`~genomz.foxglove.access.ServicePolicy` serves.
- Clients reach the door (:mod:`genomz.foxglove.door`), which checks their origin and rights
  and serves the channels of the hub (:mod:`genomz.foxglove.hub`) and the services.

One thread (the pump) does everything with channels, subscriptions and the view, in the order
events came: zenoh's and the door's callbacks only queue. Samples wait in a bounded queue (the
oldest dropped past :data:`MAX_QUEUED_SAMPLES` or :data:`MAX_QUEUED_BYTES`, and counted); bytes
that do not decode are refused and counted (:mod:`genomz.foxglove.wire`), never fatal.
"""

from __future__ import annotations

import ssl
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import foxglove.messages
import zenoh
from foxglove.messages import FrameTransforms, Log, LogLevel, SceneUpdate

from genomz.client import Client
from genomz.foxglove.access import Access, ServicePolicy
from genomz.foxglove.door import Door, DoorError
from genomz.foxglove.hub import Hub, HubChannel
from genomz.foxglove.logtail import LogTail
from genomz.foxglove.ports import port_message, port_schema, port_topic
from genomz.foxglove.services import foxglove_services
from genomz.foxglove.view import LOG, ROBOT_DESCRIPTION, SCENE, TF, Emitted, RobotView
from genomz.foxglove.wellknown import ROBOT_DESCRIPTION_SCHEMA, log_level, timestamp
from genomz.foxglove.wire import BoundedQueue, Refused, is_component_name, parse_interface, sample_value
from genomz.interface import Interface
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES, alive_prefix, clock_key, interface_key, port_key

__all__ = ["LiveServer", "ServerError", "Counters"]

CLOCK_STALE_S = 2.0
"""``<ns>/@clock`` silent this long (wall time): the deployment is no longer in lockstep."""
FIRST_CLOCK_WAIT_S = 0.5
"""How long the server waits for a first tick before the view's start (its time)."""
MAX_QUEUED_SAMPLES = 10000
MAX_QUEUED_BYTES = 64 << 20
POLL_S = 0.1
"""The pump's longest sleep: log files are read and the server time sent this often."""
INTERFACE_TIMEOUT_S = 2.0
INTERFACE_TRIES = 4
INTERFACE_RETRY_S = 0.5
"""A component's token may come before its interface queryable: ask again after this long."""
SERVER_LOG_NAME = "genomz foxglove"
WELL_KNOWN = {TF: FrameTransforms, SCENE: SceneUpdate, LOG: Log}
"""The view's topics and their message classes, as the view contract has them."""


class ServerError(Exception):
    """The server cannot start (its port taken, say)."""


@dataclass
class Counters:
    """What the server refused, dropped or failed to do, said when it stops."""
    refused: int = 0
    """Samples that were not samples (:mod:`genomz.foxglove.wire`)."""
    dropped: int = 0
    """Samples dropped unread, the queue full."""
    view_errors: int = 0
    failed: int = 0
    """Events whose handling raised."""

    def summary(self) -> str:
        """``3 samples refused, ...``: what went wrong, or the empty string."""
        counts = ((self.refused, "samples refused"), (self.dropped, "samples dropped (queue full)"),
                  (self.view_errors, "view calls failed"), (self.failed, "events failed"))
        return ", ".join(f"{n} {what}" for n, what in counts if n)


@dataclass
class _Live:
    """A live component: its interface, channels and zenoh subscriptions."""
    interface: Interface
    channels: dict[str, HubChannel] = field(default_factory=dict)
    subscribers: dict[str, zenoh.Subscriber] = field(default_factory=dict)
    services: list[str] = field(default_factory=list)


class LiveServer:
    def __init__(self, ns: str, host: str = "127.0.0.1", port: int = 8765, view: RobotView | None = None,
                 log_dir: Path | None = None, max_payload_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES,
                 warn: Callable[[str], None] = lambda text: None, access: Access | None = None,
                 policy: ServicePolicy | None = None, tls: ssl.SSLContext | None = None):
        self.ns, self.host, self.port = ns, host, port
        self.access, self.policy, self.tls = access or Access(), policy or ServicePolicy(), tls
        self.view = view
        self.counters = Counters()
        self._inputs = frozenset(view.inputs) if view else frozenset()
        self._log_tail = LogTail(log_dir) if log_dir else None
        self._max_bytes = max_payload_bytes
        self._warn = warn
        self._cond = threading.Condition()
        self._samples = BoundedQueue(MAX_QUEUED_SAMPLES, MAX_QUEUED_BYTES)
        self._control: deque[tuple] = deque()
        self._stopping = False
        self._clock_t_s: float | None = None
        self._clock_seen_at = -1e9
        self._first_tick = threading.Event()
        self._view_lock = threading.Lock()
        self._live: dict[str, _Live] = {}
        self._alive: set[str] = set()
        self._watchers: dict[int, set[int]] = {}
        self._port_of_channel: dict[int, tuple[str, str]] = {}
        self._typed: dict[str, Any] = {}
        self._latched: dict[int, list[tuple[Any, Any]]] = {}
        self._latched_lockstep = False
        self._warned: set[str] = set()
        self._hub = Hub(lambda channel_id, client_id, up: self._push_control(("watch", channel_id, client_id, up)))
        self._client: Client | None = None
        self._door: Door | None = None
        self._threads: list[threading.Thread] = []
        self._zenoh_handles: list[Any] = []

    # -- life ------------------------------------------------------------------------------
    def start(self) -> str:
        """Open the session, listen, start discovering; the URL it serves on. Raises
        :class:`ServerError` when it cannot listen, :class:`genomz.client.NoAnswer` when zenoh
        cannot be joined."""
        self._client = Client(self.ns)
        self._door = Door(self.host, self.port, self._hub, self.access, f"genomz {self.ns}", self._asset, self.tls,
                          self._warn)
        try:
            self._door.start()
        except DoorError as e:  # port in use, bad address
            self._client.close()
            raise ServerError(f"cannot serve on {self.host}:{self.port}: {e}") from None
        session = self._client.session
        self._zenoh_handles.append(session.declare_subscriber(clock_key(self.ns), self._on_clock))
        self._zenoh_handles.append(session.liveliness().declare_subscriber(
            alive_prefix(self.ns) + "*", self._on_alive, history=True))
        self._threads = [threading.Thread(target=self._pump, name="foxglove-pump", daemon=True)]
        for t in self._threads:
            t.start()
        host = f"[{self.host}]" if ":" in self.host else self.host  # an IPv6 address
        return f"{'wss' if self.tls else 'ws'}://{host}:{self._door.bound_port}"

    def stop(self) -> None:
        """Close every channel and subscription, the server and the session."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        for t in self._threads:
            t.join(10.0)
        summary = ", ".join(filter(None, [self.counters.summary(), self._door.counters.summary() if self._door else ""]))
        if summary:
            self._warn(f"stopping: {summary}")
        for handle in self._zenoh_handles:
            handle.undeclare()
        for name in list(self._live):
            self._component_gone(name)
        for channel in self._typed.values():
            channel.close()
        if self._door is not None:
            self._door.stop()
        if self._client is not None:
            self._client.close()

    # -- callbacks (zenoh's threads, the SDK's): queue only ----------------------------------
    def _push_control(self, event: tuple) -> None:
        with self._cond:
            self._control.append(event)
            self._cond.notify()

    def _push_sample(self, comp: str, port: str, sample: zenoh.Sample) -> None:
        received_s = time.time()
        size = len(sample.payload)
        data = sample.payload.to_bytes() if size <= self._max_bytes else b""
        with self._cond:
            self._samples.push((comp, port, data, size, received_s), len(data))
            self._cond.notify()

    def _on_clock(self, sample: zenoh.Sample) -> None:
        try:
            t_s, _ = sample_value(sample.payload.to_bytes(), self._max_bytes)
        except Refused:
            return
        self._clock_t_s, self._clock_seen_at = t_s, time.monotonic()
        self._first_tick.set()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr)[len(alive_prefix(self.ns)):]
        if is_component_name(name):
            self._push_control(("alive", name, sample.kind == zenoh.SampleKind.PUT))

    def _asset(self, uri: str) -> bytes | None:
        if self.view is None:
            return None
        with self._view_lock:
            try:
                return self.view.asset(uri)
            except Exception as e:  # the application's code: say so, serve nothing
                self._view_failed("asset", e)
                return None

    # -- time ------------------------------------------------------------------------------
    def lockstep(self) -> bool:
        """Whether ``<ns>/@clock`` ticks: the deployment's time is the simulated one."""
        return time.monotonic() - self._clock_seen_at < CLOCK_STALE_S

    def now_s(self) -> float:
        """The deployment's time now: the last tick's, or the wall clock's."""
        t = self._clock_t_s
        return t if t is not None and self.lockstep() else time.time()

    # -- the pump --------------------------------------------------------------------------
    def _pump(self) -> None:
        self._well_known_channels()
        self._first_tick.wait(FIRST_CLOCK_WAIT_S)
        self._start_view()
        next_poll = 0.0
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._stopping or self._control or self._samples, POLL_S)
                if self._stopping:
                    return
                control, self._control = self._control, deque()
                samples = self._samples.take()
                self.counters.dropped = self._samples.dropped
            for event in control:
                self._guarded(self._on_control, event)
            for sample in samples:
                self._guarded(self._on_sample, *sample)
            if time.monotonic() >= next_poll:
                next_poll = time.monotonic() + POLL_S
                self._poll()

    def _guarded(self, handle: Callable[..., None], *event: Any) -> None:
        """``handle(*event)``; what it raises is said once per kind and the pump goes on: one
        event gone wrong must not end the serving of all the others."""
        try:
            handle(*event)
        except Exception as e:
            self.counters.failed += 1
            self._warn_once(f"failed:{handle.__name__}:{type(e).__name__}",
                            f"{handle.__name__.strip('_').replace('_', ' ')} failed: {type(e).__name__}: {e}")

    def _poll(self) -> None:
        self._follow_the_clock()
        self._hub.broadcast_time(_ns(self.now_s()))
        if self._log_tail is not None:
            for line in self._log_tail.poll():
                self._log_line(line.name, line.text)

    def _on_control(self, event: tuple) -> None:
        kind = event[0]
        if kind == "alive":
            _, name, up = event
            if up:
                self._alive.add(name)
                threading.Thread(target=self._discover, args=(name,), name=f"foxglove-discover-{name}",
                                 daemon=True).start()
            else:
                self._alive.discard(name)
                self._component_gone(name)
        elif kind == "up":
            if event[1].name in self._alive:
                self._component_up(event[1])
        elif kind == "watch":
            self._on_watch(*event[1:])
        elif kind == "warning":
            self._log_line(SERVER_LOG_NAME, event[1], LogLevel.Warning)

    # -- components ------------------------------------------------------------------------
    def _discover(self, name: str) -> None:
        """Ask for ``name``'s interface (a thread of its own: a silent component must not stall
        the pump) and queue it."""
        for attempt in range(INTERFACE_TRIES):
            if self._stopping:
                return
            if attempt:
                time.sleep(INTERFACE_RETRY_S)
            try:
                replies = self._client.session.get(interface_key(self.ns, name), timeout=INTERFACE_TIMEOUT_S)
                data = next((r.ok.payload.to_bytes() for r in replies if r.ok is not None), None)
            except zenoh.ZError:  # the session closed under us: we are stopping
                return
            if data is not None:
                try:
                    self._push_control(("up", parse_interface(data, name)))
                except Refused as e:
                    self._warn_once(f"interface:{name}", f"component {name}: {e}; not served")
                return
        self._warn_once(f"silent:{name}", f"component {name} is alive but did not answer its interface query")

    def _component_up(self, interface: Interface) -> None:
        name = interface.name
        self._component_gone(name)
        live = self._live[name] = _Live(interface)
        for port in interface.out_ports():
            try:
                channel = self._hub.json_channel(port_topic(name, port.name),
                                                 port_schema(port.schema, f"{name}/{port.name}", port.doc))
            except (ValueError, TypeError, RecursionError) as e:  # a schema JSON cannot carry
                self._warn_once(f"schema:{name}/{port.name}", f"port {name}/{port.name}: {e}; not served")
                continue
            live.channels[port.name] = channel
            self._port_of_channel[channel.id()] = (name, port.name)
            if f"{name}/{port.name}" in self._inputs:
                self._subscribe(live, port.name)
        self._add_services(live)

    def _add_services(self, live: _Live) -> None:
        services = [s for s in foxglove_services(self._client, live.interface) if self.policy.serves(s.comp, s.service)]
        self._door.add_services(services)
        live.services = [s.name for s in services]

    def _component_gone(self, name: str) -> None:
        live = self._live.pop(name, None)
        if live is None:
            return
        for sub in live.subscribers.values():
            sub.undeclare()
        for channel in live.channels.values():
            self._port_of_channel.pop(channel.id(), None)
            self._watchers.pop(channel.id(), None)
            channel.close()
        if live.services and self._door is not None:
            self._door.remove_services(live.services)

    def _subscribe(self, live: _Live, port: str) -> None:
        if port not in live.subscribers:
            comp = live.interface.name
            live.subscribers[port] = self._client.session.declare_subscriber(
                port_key(self.ns, comp, port), lambda s: self._push_sample(comp, port, s))

    def _on_watch(self, channel_id: int, client_id: int, subscribed: bool) -> None:
        """A Foxglove client (un)subscribed: zenoh follows for ports; latched topics are sent again."""
        watchers = self._watchers.setdefault(channel_id, set())
        (watchers.add if subscribed else watchers.discard)(client_id)
        if subscribed:
            self._send_latched(self._latched.get(channel_id, []))
        where = self._port_of_channel.get(channel_id)
        if where is None or where[0] not in self._live:
            return
        comp, port = where
        live = self._live[comp]
        if watchers:
            self._subscribe(live, port)
        elif f"{comp}/{port}" not in self._inputs and port in live.subscribers:
            live.subscribers.pop(port).undeclare()

    # -- samples ---------------------------------------------------------------------------
    def _on_sample(self, comp: str, port: str, data: bytes, size: int, received_s: float) -> None:
        live = self._live.get(comp)
        channel = live.channels.get(port) if live else None
        if channel is None:
            return
        try:
            if size > self._max_bytes:
                raise Refused(f"{size} bytes, over {self._max_bytes}")
            t_s, value = sample_value(data, self._max_bytes)
        except Refused as e:
            self.counters.refused += 1
            self._warn_once(f"refused:{comp}/{port}", f"{comp}/{port}: a sample refused ({e}); "
                                                      "such samples are dropped")
            return
        time_s = t_s if self.lockstep() else received_s
        if channel.has_sinks():
            try:
                channel.log(port_message(value), log_time=_ns(time_s))
            except (ValueError, TypeError, RecursionError) as e:
                self.counters.refused += 1
                self._warn_once(f"json:{comp}/{port}", f"{comp}/{port}: a value not JSON-ready ({e})")
                return
        if f"{comp}/{port}" in self._inputs:
            self._view_call("on_sample", lambda: self.view.on_sample(comp, port, time_s, value), time_s)

    # -- the view --------------------------------------------------------------------------
    def _well_known_channels(self) -> None:
        """The view's topics and ``/log`` (the server's own warnings at least) advertised from
        the start, each with its schema."""
        for topic, make in WELL_KNOWN.items():
            if self.view is not None or topic == LOG:
                self._typed[topic] = self._hub.typed_channel(topic, make)

    def _start_view(self) -> None:
        if self.view is None:
            return
        t_s = self.now_s()
        self._latched_lockstep = self.lockstep()
        urdf = self._view_result("robot_description", self.view.robot_description)
        if isinstance(urdf, str):
            channel = self._hub.json_channel(ROBOT_DESCRIPTION, ROBOT_DESCRIPTION_SCHEMA)
            self._typed[ROBOT_DESCRIPTION] = channel
            self._latch(channel, {"data": urdf}, t_s)
        for topic, message in self._view_result("start", lambda: self.view.start(t_s)) or []:
            channel = self._typed_channel(topic, message)
            if channel is not None:
                self._latch(channel, message, t_s)

    def _latch(self, channel: Any, message: Any, t_s: float) -> None:
        """Log ``message`` now, and again to every later subscriber of its channel."""
        self._latched.setdefault(channel.id(), []).append((channel, message))
        channel.log(message, log_time=_ns(t_s))

    def _send_latched(self, latched: list[tuple[Any, Any]]) -> None:
        for channel, message in latched:
            channel.log(message, log_time=_ns(self.now_s()))

    def _follow_the_clock(self) -> None:
        """The latched messages again when the clock starts or stops ticking: logged at wall
        time before the first tick, they would lie far ahead of the simulated time after it."""
        lockstep = self.lockstep()
        if lockstep != self._latched_lockstep:
            self._latched_lockstep = lockstep
            for latched in self._latched.values():
                self._send_latched(latched)

    def _view_call(self, what: str, call: Callable[[], list[Emitted]], time_s: float) -> None:
        for topic, message in self._view_result(what, call) or []:
            channel = self._typed_channel(topic, message)
            if channel is not None:
                channel.log(message, log_time=_ns(time_s))

    def _view_result(self, what: str, call: Callable[[], Any]) -> Any:
        with self._view_lock:
            try:
                return call()
            except Exception as e:  # the application's code: count it, say it once, go on
                self._view_failed(what, e)
                return None

    def _view_failed(self, what: str, e: Exception) -> None:
        self.counters.view_errors += 1
        self._warn_once(f"view:{what}:{type(e).__name__}", f"the view's {what} failed: {type(e).__name__}: {e}")

    def _typed_channel(self, topic: Any, message: Any) -> Any:
        """The channel of ``topic`` for messages of ``message``'s class (``foxglove.messages``),
        made the first time; None (said once) for a topic of another class or no class."""
        kind = type(message).__name__
        channel = self._typed.get(topic)
        if channel is None:
            make = getattr(foxglove.messages, kind, None)
            if not isinstance(topic, str) or make is not type(message) or not hasattr(make, "get_schema"):
                self._warn_once(f"type:{topic}:{kind}", f"the view gave a {kind} on {topic!r}: not a Foxglove message")
                return None
            channel = self._typed[topic] = self._hub.typed_channel(topic, make)
        elif channel.schema_name() != f"foxglove.{kind}":
            self._warn_once(f"type:{topic}:{kind}",
                            f"the view gave a {kind} on {topic}, a {channel.schema_name()} topic")
            return None
        return channel

    # -- /log ------------------------------------------------------------------------------
    def _log_line(self, name: str, text: str, level: LogLevel | None = None) -> None:
        message = Log(timestamp=timestamp(_ns(self.now_s())), level=level or log_level(text),
                      message=text, name=name)
        channel = self._typed_channel(LOG, message)
        if channel is not None:
            channel.log(message, log_time=_ns(self.now_s()))

    def _warn_once(self, key: str, text: str) -> None:
        """Say ``text`` on stderr and on ``/log`` (from the pump), once per ``key``."""
        with self._cond:
            if key in self._warned:
                return
            self._warned.add(key)
        self._warn(text)
        self._push_control(("warning", text))


def _ns(time_s: float) -> int:
    return max(0, round(time_s * 1e9))
