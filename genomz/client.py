"""The Python client: component proxies, request handles, port readers.

::

    import genomz
    with genomz.connect(ns="lab") as g:
        demo = g.component("demo", timeout=5.0)
        demo.SetSpeed(speed=0.5)
        rq = demo.MoveDistance(distance=1.0, wait=False)
        rq.wait(timeout=10.0)
        s = demo.port("Mobile").read()

Remote exceptions raise :class:`RemoteError` (``.name``, ``.detail``); a component that does
not answer raises :class:`NoAnswer`, whose message says plainly that it is not running, or, when
its liveliness token is seen, that it is alive but did not answer (an ACL denial looks exactly
like silence).
"""

from __future__ import annotations

import contextlib
import threading
import time
from functools import partial
from typing import Any, Callable, Iterator

import zenoh

from genomz.interface import Interface, ServiceInfo
from genomz.transport import (
    RELIABLE, Sample, ZenohSettings, alive_key, alive_prefix, default_ns, interface_key, open_session,
    port_key, request_key, result_key, unpack_sample,
)
from genomz.types import decode, encode

__all__ = [
    "connect", "Client", "ComponentProxy", "Request", "PortReader", "RemoteError", "Interrupted",
    "BadInput", "NoAnswer", "Sample", "is_alive",
]

CALL_TIMEOUT_S = 10.0
ALIVE_CHECK_S = 1.0
"""How long a client looks for a silent component's liveliness token before saying why it is silent."""
WAIT_SLICE_S = 2.0
"""A wait is a series of held queries of this length, so a dead component is noticed."""
MISSED_WAIT_ANSWERS = 3
"""A wait gives up after this many held status queries in a row went unanswered by a component
still alive: one answer late on a loaded machine (the component answers held queries from its
housekeeping) is not the end of the activity. A component gone ends the wait at once."""


class RemoteError(Exception):
    """The component answered with an exception. ``name`` such as ``demo::bad_speed``."""

    def __init__(self, name: str, detail: dict | None = None):
        self.name = name
        self.detail = dict(detail or {})
        text = ", ".join(f"{k}={v!r}" for k, v in self.detail.items())
        super().__init__(f"{name}{' {' + text + '}' if text else ''}")


class Interrupted(RemoteError):
    """``genomz::interrupted``: the activity was interrupted (``detail['by']`` says by what)."""


class BadInput(RemoteError):
    """``genomz::bad_input``: the request's input did not fit (``detail['field']``, ``['reason']``)."""


class NoAnswer(ConnectionError):
    """Nothing answered: the component is not running, or access is denied. ``alive``: its
    liveliness token was seen meanwhile (it runs, and was silent)."""

    def __init__(self, message: str, alive: bool = False):
        super().__init__(message)
        self.alive = alive


_SUBCLASSES = {"genomz::interrupted": Interrupted, "genomz::bad_input": BadInput}


def remote_error(exception: dict) -> RemoteError:
    name = str(exception.get("name", "genomz::unknown"))
    return _SUBCLASSES.get(name, RemoteError)(name, exception.get("detail") or {})


def is_alive(session: zenoh.Session, ns: str, name: str, timeout_s: float) -> bool:
    """Whether component ``name``'s liveliness token is seen within ``timeout_s`` (a fresh
    session hears of the others' tokens over a while: a subscriber with history waits for it)."""
    alive = threading.Event()
    sub = session.liveliness().declare_subscriber(
        alive_key(ns, name), lambda s: alive.set() if s.kind == zenoh.SampleKind.PUT else None, history=True)
    try:
        return alive.wait(timeout_s)
    finally:
        sub.undeclare()


def connect(ns: str | None = None, settings: ZenohSettings | None = None) -> "Client":
    """Open a client on namespace ``ns`` (default ``$GENOMZ_NS`` or ``genomz``)."""
    return Client(ns, settings)


class Client:
    """A zenoh session plus the namespace it works in. Use as a context manager."""

    def __init__(self, ns: str | None = None, settings: ZenohSettings | None = None):
        self.ns = ns or default_ns()
        try:
            self.session = open_session(settings)
        except zenoh.ZError as e:  # a router that refuses our credentials, or none there
            reason = str(e).split("  at ")[0].strip()
            raise NoAnswer(f"no answer from the zenoh network (not running, or access denied): {reason}") from e
        self._readers: list[PortReader] = []

    def close(self) -> None:
        for r in self._readers:
            r.close()
        if not self.session.is_closed():
            with contextlib.suppress(zenoh.ZError):  # a close that timed out (a loaded machine): it goes anyway
                self.session.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def components(self, timeout_s: float = 1.0) -> list[str]:
        """Names of the live components of this namespace (from their liveliness tokens)."""
        prefix = alive_prefix(self.ns)
        names = set()
        for reply in self.session.liveliness().get(prefix + "*", timeout=timeout_s):
            if reply.ok is not None:
                names.add(str(reply.ok.key_expr)[len(prefix):])
        return sorted(names)

    def wait_alive(self, name: str, timeout: float = 5.0) -> None:
        """Block until component ``name`` is alive, or raise :class:`NoAnswer`."""
        if not is_alive(self.session, self.ns, name, timeout):
            raise NoAnswer(self._no_component(name))

    def interface(self, name: str, timeout: float = 2.0) -> Interface:
        """Component ``name``'s interface; :class:`genomz.interface.InterfaceError` (a ValueError)
        when what it answered is not one."""
        for reply in self.session.get(interface_key(self.ns, name), timeout=timeout):
            if reply.ok is not None:
                return Interface.from_bytes(reply.ok.payload.to_bytes())
        raise self._silent(name, "its interface query")

    def component(self, name: str, timeout: float = 5.0) -> "ComponentProxy":
        """A proxy of ``name``, once it is alive (waits up to ``timeout`` seconds)."""
        self.wait_alive(name, timeout)
        return ComponentProxy(self, name, self.interface(name))

    def _no_component(self, name: str) -> str:
        return f"no component {name!r} in namespace {self.ns!r} (not running, or access denied)"

    def _silent(self, name: str, what: str) -> NoAnswer:
        """Why component ``name`` did not answer ``what``: gone, or alive and silent (a router's
        access control drops a denied query without a word)."""
        if is_alive(self.session, self.ns, name, ALIVE_CHECK_S):
            return NoAnswer(f"component {name!r} in namespace {self.ns!r} is alive but did not answer {what} "
                            f"(access denied?)", alive=True)
        return NoAnswer(self._no_component(name))

    def _register(self, reader: "PortReader") -> None:
        self._readers.append(reader)


class ComponentProxy:
    """Services as methods (``demo.SetSpeed(speed=0.5)``), ports by name."""

    def __init__(self, client: Client, name: str, interface: Interface):
        self._client = client
        self.name = name
        self.interface = interface
        self.services: dict[str, ServiceInfo] = {s.name: s for s in interface.services}

    def __getattr__(self, service: str) -> Callable[..., Any]:
        if service.startswith("_") or service not in self.__dict__.get("services", {}):
            raise AttributeError(f"{self.name} has no service {service!r}")
        method = partial(self.call, service)
        setattr(self, service, method)  # found without __getattr__ from now on
        return method

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(self.services))

    def call(self, service: str, *args: Any, wait: bool = True, timeout: float | None = None,
             **inputs: Any) -> Any:
        """Call ``service``: an attribute or function returns its outputs (a dict, or None
        when it has none); an activity returns a :class:`Request`, already waited for unless
        ``wait=False``. Positional arguments follow the declaration order of the inputs."""
        declared = self.services.get(service)
        if declared is None:
            raise RemoteError("genomz::unknown_service", {"service": service, "known": list(self.services)})
        names = declared.input_names()
        if len(args) > len(names):
            raise TypeError(f"{self.name}.{service} takes {len(names)} inputs, got {len(args)}")
        for n, v in zip(names, args):
            if n in inputs:
                raise TypeError(f"{self.name}.{service}: input {n!r} given twice")
            inputs[n] = v
        first = self._request(service, inputs, CALL_TIMEOUT_S if timeout is None else timeout)
        if first.get("status") == "sent":
            rq = Request(self, int(first["id"]), service)
            if wait:
                rq.wait(timeout)
            return rq
        return _outputs(first)

    def _request(self, service: str, inputs: dict, timeout: float) -> dict:
        payload = encode({"input": inputs})  # always a map with its input map, even an empty one
        return self._query(request_key(self._client.ns, self.name, service), payload, timeout, service)

    def _query(self, key: str, payload: bytes | None, timeout: float, what: str,
               parameters: str = "") -> dict:
        """The first reply to a query on ``key`` (``what`` names it in a :class:`NoAnswer`)."""
        selector = f"{key}?{parameters}" if parameters else key
        for reply in self._client.session.get(selector, payload=payload, timeout=timeout,
                                              congestion_control=RELIABLE, express=True):
            ok = reply.ok  # one conversion: each read of it builds a new object
            if ok is not None:
                return decode(ok.payload.to_bytes())
        raise self._client._silent(self.name, what)

    def request(self, rq_id: int) -> "Request":
        """A handle on an activity by id, for instance one started by another client."""
        return Request(self, rq_id, "")

    def abort(self, rq_id: int) -> None:
        _outputs(self._request("abort_activity", {"id": rq_id}, CALL_TIMEOUT_S))

    def kill(self) -> None:
        _outputs(self._request("kill", {}, CALL_TIMEOUT_S))

    def port(self, name: str) -> "PortReader":
        reader = PortReader(self._client, self.name, name)
        self._client._register(reader)
        return reader


def _outputs(reply: dict) -> Any:
    status = reply.get("status")
    if status == "error":
        raise remote_error(reply.get("exception") or {})
    if status != "done":
        raise RemoteError("genomz::protocol", {"reply": str(reply)[:200]})
    return reply.get("output") or None


class Request:
    """An activity request: its id, its status, and its final outputs or exception."""

    def __init__(self, proxy: ComponentProxy, rq_id: int, service: str):
        self._proxy = proxy
        self.id = rq_id
        self.service = service
        self._final: dict | None = None
        self.last: dict = {"status": "sent", "id": rq_id}

    @property
    def status(self) -> str:
        """'sent' | 'running' | 'done' | 'error' (asks the component unless already final)."""
        return self.poll()["status"]

    def poll(self) -> dict:
        """The latest status reply: ``status``, and ``state``/``elapsed_s`` while running."""
        if self._final is None:
            self._update(self._proxy._query(self._key(), None, CALL_TIMEOUT_S, self._what()))
        return self.last

    def wait(self, timeout: float | None = None,
             on_progress: Callable[[dict], None] | None = None) -> Any:
        """Block until the activity ends: its outputs, or raise its exception.
        ``on_progress`` is called with each intermediate status (every ~WAIT_SLICE_S)."""
        end = None if timeout is None else time.monotonic() + timeout
        missed = 0
        while self._final is None:
            remaining = WAIT_SLICE_S if end is None else min(WAIT_SLICE_S, end - time.monotonic())
            if remaining <= 0:
                raise TimeoutError(f"{self._proxy.name} activity {self.id} still {self.last.get('status')} "
                                   f"after {timeout} s")
            try:
                reply = self._proxy._query(self._key(), None, remaining + 1.0, self._what(), f"wait={remaining:.3f}")
            except NoAnswer as e:
                missed += 1
                if not e.alive or missed >= MISSED_WAIT_ANSWERS:
                    raise
                continue
            missed = 0
            self._update(reply)
            if self._final is None and on_progress:
                on_progress(self.last)
        return _outputs(self._final)

    def abort(self) -> None:
        self._proxy.abort(self.id)

    def _key(self) -> str:
        return result_key(self._proxy._client.ns, self._proxy.name, self.id)

    def _what(self) -> str:
        return f"the status query of activity {self.id}"

    def _update(self, reply: dict) -> None:
        self.last = reply
        if reply.get("status") in ("done", "error"):
            self._final = reply


class PortReader:
    """Reads a remote out port. ``read()`` asks for the last value; ``subscribe()`` keeps the
    latest as it comes and lets ``samples()`` iterate over arrivals."""

    def __init__(self, client: Client, comp: str, port: str):
        self._client = client
        self.key = port_key(client.ns, comp, port)
        self.name = f"{comp}/{port}"
        self._latest: Sample | None = None
        self._cond = threading.Condition()
        self._queue: list[Sample] = []
        self._subscriber: zenoh.Subscriber | None = None

    def read(self, timeout: float = 2.0) -> Sample | None:
        """The latest sample (with ``timestamp`` and ``seq``), or None if never written."""
        if self._subscriber is not None and self._latest is not None:
            return self._latest
        for reply in self._client.session.get(self.key, timeout=timeout):
            if reply.ok is not None:
                return _sample(reply.ok.payload.to_bytes())
        return None

    def subscribe(self) -> "PortReader":
        if self._subscriber is None:
            self._subscriber = self._client.session.declare_subscriber(self.key, self._on_sample)
            last = self.read()
            with self._cond:
                if self._latest is None and last is not None:
                    self._push(last)
        return self

    def samples(self, timeout: float | None = None) -> Iterator[Sample]:
        """Samples as they arrive; stops after ``timeout`` seconds without one."""
        self.subscribe()
        while True:
            with self._cond:
                if not self._queue and not self._cond.wait_for(lambda: self._queue, timeout):
                    return
                batch, self._queue = self._queue, []
            yield from batch

    def _on_sample(self, sample: zenoh.Sample) -> None:
        s = _sample(sample.payload.to_bytes())
        with self._cond:
            self._push(s)

    def _push(self, s: Sample) -> None:
        self._latest = s
        self._queue.append(s)
        if len(self._queue) > 10000:
            del self._queue[:5000]  # nobody is iterating: keep memory bounded
        self._cond.notify_all()

    def close(self) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None


def _sample(data: bytes) -> Sample:
    t, seq, value = unpack_sample(data)
    return Sample(value, t, seq)
