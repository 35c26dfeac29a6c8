"""Hosting one component: the control context, its exec tasks, ports and standard services.

The control context answers requests on ``<ns>/<comp>/rq/<service>``: it checks
the request's size, decodes and validates the input, runs attributes and functions at once, and
hands activities to their task with a fresh id ("sent"); their final replies are kept by id
(:mod:`genomz.runtime.results`).
"""

from __future__ import annotations

import ctypes
import json
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import zenoh

from genomz.model import (
    STATE_PORT, Activity, Attribute, Codel, Component, Function, Service, Throw,
)
from genomz.runtime.activity import ActivityInstance, done_reply, exception_reply
from genomz.runtime.clock import Clock, RealtimeClock
from genomz.runtime.codels import CodelCaller, IdsStore
from genomz.runtime.drivers import build_drivers, close_drivers, driver_choices
from genomz.runtime.lockstep.participant import LockstepClock
from genomz.runtime.ports import InPort, OutPort
from genomz.runtime.request_keys import RESULT_CHUNK, key_refusal
from genomz.runtime.results import ResultStore, send_reply
from genomz.runtime.scheduling import NORMAL_SCHEDULING, TaskScheduling
from genomz.runtime.sink import Sink
from genomz.runtime.task import ExecTask
from genomz.excerpt import excerpt
from genomz.transport import (
    DEFAULT_MAX_PAYLOAD_BYTES, RELIABLE, ZenohSettings, alive_key, default_ns, interface_key, open_session,
    pack_sample, request_key, result_key, trace_key,
)
from genomz.types import Struct, ValidationError, decode

__all__ = ["ComponentHost"]

REQUEST_SHAPE = "a request is a map {input: {...}}"
INTERRUPT_WAIT_S = 5.0
"""How long a function or abort waits for the activities it interrupted to end."""
HOUSEKEEPING_PERIOD_S = 0.5


class ComponentHost:
    """A component brought to life on a zenoh session.

    ``params`` sets initial ids values; ``connections`` maps in ports to the ``COMP/PORT`` (or
    ``COMP``: its port of the same name) they read; an in port it leaves out reads nothing until
    ``connect_port`` (said in the log). ``clock`` is ``"realtime"`` (the default),
    ``"lockstep"`` (ticks from a :class:`~genomz.runtime.lockstep.ClockMaster`, through its
    ``clock_link`` when given: :mod:`genomz.runtime.lockstep.link`), or a clock.
    ``scheduling`` says how the exec tasks' threads run (:class:`~genomz.runtime.scheduling.TaskScheduling`:
    SCHED_FIFO, cores), the session's and the host's other threads staying as the process runs them.
    ``max_payload_bytes`` bounds what the component decodes from the network (requests and
    in-port samples), before decoding.
    """

    def __init__(self, component: Component, ns: str | None = None,
                 params: Mapping[str, Any] | None = None,
                 connections: Mapping[str, str] | None = None,
                 settings: ZenohSettings | None = None, clock: Clock | str | None = None,
                 session: zenoh.Session | None = None,
                 log: Callable[[str], None] | None = None,
                 drivers: Mapping[str, Any] | None = None,
                 clock_link: str | None = None, sink: Sink | None = None,
                 scheduling: TaskScheduling = NORMAL_SCHEDULING,
                 max_payload_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES):
        self.component = component.check()
        if not isinstance(max_payload_bytes, int) or max_payload_bytes <= 0:
            raise ValueError(f"max_payload_bytes must be a positive integer, got {max_payload_bytes!r}")
        self.max_payload_bytes = max_payload_bytes
        """The largest request or in-port sample decoded; larger ones are refused by size."""
        self._scheduling = scheduling
        self.ns = ns or default_ns()
        self._clock_choice = clock
        self._clock_link = clock_link
        self._sink = sink
        self._settings = settings
        self._given_session = session
        self._params = dict(params or {})
        self._connections = dict(connections or {})
        _check_connections(component, self._connections)  # refuse a port it has not before anything starts
        self._driver_config = dict(drivers or {})
        driver_choices(component, self._driver_config)  # refuse a bad choice before anything starts
        self._log = log or (lambda msg: print(f"[{component.name}] {msg}", file=sys.stderr, flush=True))
        self.interface = component.interface()
        self.stopped = threading.Event()
        self._refused_large = threading.Event()
        """A request was refused by its size since the last housekeeping: zenoh reassembled it
        in buffers since freed, which the allocator keeps unless told to give them back."""
        self._shutdown_lock = threading.Lock()
        self._started = False

    # -- life cycle ----------------------------------------------------------------------
    def start(self) -> "ComponentHost":
        c = self.component
        self.session = self._given_session or open_session(self._settings)
        self.clock = self._make_clock()
        self.results = ResultStore(self.clock.now_s)
        if self._sink is not None:  # first: the schemas of the samples to come
            self._sink.interface(interface_key(self.ns, c.name), self.interface)
        self.ids = IdsStore(c, self._params)
        self.ports: dict[str, OutPort | InPort] = {}
        for p in c.ports:
            self.ports[p.name] = (
                OutPort(p, self.session, self.ns, c.name, self.clock.now_s, may_drop=self.clock.may_drop_samples,
                        sink=self._sink)
                if p.direction == "out"
                else InPort(p, self.session, self.ns, self.clock.port_listener(),
                            max_payload_bytes=self.max_payload_bytes))
        self._connect_in_ports()
        self.drivers = build_drivers(c, self._driver_config, self.ports, self.clock, self._log)
        self.tasks = {t.name: ExecTask(t, self.clock, self._caller(t.start, f"task {t.name} start"),
                                       self._caller(t.stop, f"task {t.name} stop"),
                                       self._on_finished, self._log,
                                       self._caller(t.cycle, f"task {t.name} cycle"), self._scheduling)
                      for t in c.tasks}
        self._plans = {s.name: _plan(c, s, self._caller) for s in c.services}
        self._standard = {"kill": self._kill, "abort_activity": self._abort,
                          "connect_port": self._connect_port}
        """The standard functions the runtime carries out itself (when no codel replaces them)."""
        self._reported_ports = [(n, p) for n, p in self.ports.items()
                                if isinstance(p, OutPort) and n != STATE_PORT.name]
        self.clock.attach([t.name for t in c.tasks if t.period_s is not None], self.ports, self._out_samples)
        self._rq_prefix = request_key(self.ns, c.name, "")
        # one queryable per service: zenoh routes exact keys faster than a wildcard, and the
        # callback needs no key parsing (a client learns unknown services from the interface)
        self._queryables = [self.session.declare_queryable(self._rq_prefix + name, self._on_request(name))
                            for name in self._plans]
        self._result_queryable = self.session.declare_queryable(self._rq_prefix + RESULT_CHUNK + "/*",
                                                                self._on_result_query)
        # '@result' is a verbatim chunk, which '**' does not match: a catch-all of its own
        self._misaddressed_queryables = [self.session.declare_queryable(self._rq_prefix + keys, self._on_misaddressed)
                                         for keys in ("**", RESULT_CHUNK + "/**")]
        self._iface_queryable = self.session.declare_queryable(interface_key(self.ns, c.name),
                                                               self._on_interface)
        self._tracers = {s.name: self.session.declare_publisher(trace_key(self.ns, c.name, s.name),
                                                                congestion_control=RELIABLE)
                         for s in c.services}
        self._traced: set[str] = set()
        """Services whose trace someone subscribes to, kept by matching listeners (asking the
        publisher on every request would cost a round through zenoh each time)."""
        self._trace_listeners = [pub.declare_matching_listener(self._on_matching(name))
                                 for name, pub in self._tracers.items()]
        self._trace_seq = dict.fromkeys(self._tracers, 0)
        for t in self.tasks.values():
            t.start()
        self._housekeeper = threading.Thread(target=self._housekeeping, name="housekeeping", daemon=True)
        self._housekeeper.start()
        self._publish_state()
        self._token = self.session.liveliness().declare_token(alive_key(self.ns, c.name))
        self._started = True
        return self

    def _connect_in_ports(self) -> None:
        """Each in port to what ``connections`` says; the log names those left unconnected."""
        for name, port in self.ports.items():
            if isinstance(port, InPort) and name in self._connections:
                port.connect(self._connections[name])
            elif isinstance(port, InPort):
                self._log(f"in port {name} is connected to nothing: it reads nothing until connect_port")

    def _make_clock(self) -> Clock:
        choice = self._clock_choice
        if choice is None or choice == "realtime":
            return RealtimeClock()
        if choice == "lockstep":
            return LockstepClock(self.session, self.ns, self.component.name, link=self._clock_link)
        if isinstance(choice, str):
            raise ValueError(f"unknown clock {choice!r} (realtime or lockstep)")
        return choice

    def _out_samples(self) -> dict[str, tuple[int, bytes | None]]:
        """Out-port sequence numbers and last samples, for lockstep reports (the state port is
        wall-clock diagnostics and takes no part)."""
        return {n: p.last() for n, p in self._reported_ports}

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until the component stopped (``kill`` or :meth:`shutdown`); Ctrl-C still works."""
        end = None if timeout_s is None else time.monotonic() + timeout_s
        while not self.stopped.wait(0.2):
            if end is not None and time.monotonic() >= end:
                return False
        return True

    def shutdown(self) -> None:
        """Interrupt every activity, run the stop codels, leave the network, close the session."""
        with self._shutdown_lock:
            if self.stopped.is_set() or not self._started:
                return
            self._token.undeclare()
            for q in self._queryables:
                q.undeclare()
            self._result_queryable.undeclare()
            for q in self._misaddressed_queryables:
                q.undeclare()
            self._iface_queryable.undeclare()
            for t in self.tasks.values():
                t.request_stop()
            self.clock.stop()
            for t in self.tasks.values():
                t.stop()
            close_drivers(self.drivers)
            for listener in self._trace_listeners:
                listener.undeclare()
            for pub in self._tracers.values():
                pub.undeclare()
            self.results.release_all()
            for p in self.ports.values():
                p.close()
            if self._given_session is None:
                self.session.close()
            self.stopped.set()

    def __enter__(self) -> "ComponentHost":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    # -- requests ------------------------------------------------------------------------
    def _on_request(self, name: str) -> Callable[[zenoh.Query], None]:
        """The callback of service ``name``'s queryable: it answers its own exact key only.

        A query for a wildcard (``<ns>/**``, ``<ns>/demo/rq/*``) reaches every service queryable
        it matches, ``kill`` included; it gets silence, not a typed error: an exploration of a
        namespace is not a request to every service in it, and a reply from each service of each
        component would bury what it is after (ports, interfaces) under errors that all say the
        same thing. A client learns the services from ``@interface`` and calls them by name.
        """
        own_key = request_key(self.ns, self.component.name, name)

        def on_request(query: zenoh.Query) -> None:
            if str(query.key_expr) != own_key:
                query.drop()
                return
            try:
                received = self._receive(query.payload)  # one read: each builds a new object
                reply = received.refusal or self._carry_out(name, received.inputs)
                if self._wants_trace(name):
                    self._trace(name, received.shown, reply)
            except Exception as e:  # never let a request kill the control context
                reply = exception_reply("genomz::internal", what=excerpt(f"{type(e).__name__}: {e}"))
                self._log(f"request {name}: {type(e).__name__}: {excerpt(e)}")
            send_reply(query, reply)
        return on_request

    def _on_result_query(self, query: zenoh.Query) -> None:
        """Answer ``rq/@result/<id>``; a wildcard is not an id, and gets silence as a wildcard
        request does (:meth:`_on_request`)."""
        key, prefix = str(query.key_expr), result_key(self.ns, self.component.name, "")
        rq_id_text = key[len(prefix):]
        if not key.startswith(prefix) or "*" in rq_id_text:  # '*', '**' and '$*' are wildcards
            query.drop()
            return
        try:
            self.results.answer(query, rq_id_text)  # replies now, or holds the query until the end
        except Exception as e:
            self._log(f"result query {excerpt(rq_id_text)}: {type(e).__name__}: {excerpt(e)}")
            send_reply(query, exception_reply("genomz::internal", what=excerpt(f"{type(e).__name__}: {e}")))

    def _on_misaddressed(self, query: zenoh.Query) -> None:
        """Answer a key under ``rq/`` that names no service with why (an unknown service, a
        chunk more, ``@result`` without an id); every other key, a wildcard or one a service's
        or the results' queryable answers, is let go without a word (:mod:`genomz.runtime.request_keys`)."""
        key, prefix = str(query.key_expr), self._rq_prefix
        refusal = key_refusal(key[len(prefix):], list(self._plans)) if key.startswith(prefix) else None
        if refusal is None:
            query.drop()
        else:
            send_reply(query, refusal)

    def _trace(self, service: str, shown: dict, reply: dict) -> None:
        """Tell recorders, if any listen or tap, what was asked and answered."""
        self._trace_seq[service] += 1
        self._publish_trace(service, pack_sample(self.clock.now_s(), self._trace_seq[service],
                                                 {"event": "request", "input": shown}))
        self._trace_reply(service, reply.get("id"), reply)

    def _on_matching(self, service: str) -> Callable[[zenoh.MatchingStatus], None]:
        def update(status: zenoh.MatchingStatus) -> None:
            (self._traced.add if status.matching else self._traced.discard)(service)
        return update

    def _trace_reply(self, service: str, rq_id: int | None, reply: dict) -> None:
        if service not in self._tracers or not self._wants_trace(service):
            return
        self._trace_seq[service] += 1
        self._publish_trace(service, pack_sample(self.clock.now_s(), self._trace_seq[service],
                                                 {"event": "reply", "id": rq_id, "reply": reply}))

    def _wants_trace(self, service: str) -> bool:
        """Someone subscribes to the service's trace, or this process taps what it publishes."""
        return service in self._traced or self._sink is not None

    def _publish_trace(self, service: str, data: bytes) -> None:
        """To the subscribers if any, into the tap if any."""
        if service in self._traced:
            self._tracers[service].put(data)
        if self._sink is not None:
            self._sink.sample(trace_key(self.ns, self.component.name, service), data)

    def _receive(self, payload: zenoh.ZBytes | None) -> "_Received":
        """A request's input map, or why it is refused: by size first (``len`` of the ZBytes,
        before it is copied or decoded), then as MessagePack, then by shape."""
        size_bytes = len(payload) if payload is not None else 0
        if size_bytes == 0:
            return _Received.refused({"raw": ""}, exception_reply("genomz::bad_input", field="",
                                                           reason=f"empty payload: {REQUEST_SHAPE}"))
        if size_bytes > self.max_payload_bytes:
            self._refused_large.set()
            return _Received.refused({"size_bytes": size_bytes}, exception_reply(
                "genomz::too_large", size_bytes=size_bytes, max_bytes=self.max_payload_bytes))
        data = payload.to_bytes()
        try:
            message = decode(data)
        except ValueError as e:
            return _Received.refused({"raw": excerpt(data)},
                                     exception_reply("genomz::bad_input", field="", reason=excerpt(str(e))))
        if not (isinstance(message, dict) and message.keys() == {"input"} and isinstance(message["input"], dict)):
            return _Received.refused({"raw": excerpt(message)},
                                     exception_reply("genomz::bad_input", field="", reason=REQUEST_SHAPE))
        return _Received(message["input"], message["input"], None)

    def _carry_out(self, service_name: str, given: dict) -> dict:
        """Validate a well-formed request's input and run its service."""
        plan = self._plans.get(service_name)
        if plan is None:
            return exception_reply("genomz::unknown_service", service=service_name, known=list(self._plans))
        try:
            inputs = plan.inputs.validate(given, "")
        except ValidationError as e:
            return exception_reply("genomz::bad_input", field=e.path, reason=e.reason)
        if isinstance(plan.service, Attribute):
            return self._run_attribute(plan, inputs)
        if isinstance(plan.service, Activity):
            return self._start_activity(plan, inputs)
        return self._run_function(plan, inputs)

    def _run_attribute(self, plan: "_Plan", inputs: dict) -> dict:
        s = plan.service
        assert isinstance(s, Attribute)
        if plan.caller:
            try:
                plan.caller.call(inputs)
            except Throw as t:
                return self._qualify(s, t)
        self._interrupt(s, wait=True)
        with self.ids.locked(set(s.sets) | set(s.gets)):
            self.ids.values.update(inputs)
            return done_reply({n: self.ids.values[n] for n in s.gets})

    def _run_function(self, plan: "_Plan", inputs: dict) -> dict:
        s = plan.service
        assert isinstance(s, Function)
        if s.codel is None and s.name in self._standard:
            return self._standard[s.name](**inputs)
        self._interrupt(s, wait=True)
        output = plan.outputs.fresh_default()
        if plan.caller:
            try:
                plan.caller.call(inputs, output)
            except Throw as t:
                return self._qualify(s, t)
            except Exception as e:  # a codel bug answers the client, the component goes on
                return exception_reply("genomz::codel_error", codel=s.codel.name, what=f"{type(e).__name__}: {e}")
        try:
            return done_reply(plan.outputs.validate(output, "output"))
        except ValidationError as e:
            return exception_reply("genomz::codel_error", codel=s.name, what=str(e))

    def _start_activity(self, plan: "_Plan", inputs: dict) -> dict:
        s = plan.service
        assert isinstance(s, Activity)
        def make(rq_id: int) -> ActivityInstance:
            inst = ActivityInstance(rq_id, s, inputs, plan.states,
                                    lambda t: self._qualify(s, t), self.clock.now_s(), plan.outputs)
            inst.waiting_for = set(self._interrupt(s, wait=False))
            return inst
        inst = self.results.start(make)
        self.tasks[s.task].submit(inst)
        return {"status": "sent", "id": inst.id}

    def _interrupt(self, s: Service, wait: bool) -> list[ActivityInstance]:
        """Tell the activities ``s`` interrupts to stop; optionally wait until they ended."""
        if not s.interrupts:
            return []
        victims = [a for t in self.tasks.values() for a in t.instances()
                   if a.name in s.interrupts and not a.finished.is_set()]
        for a in victims:
            a.interrupt(by=s.name)
        if wait:
            for a in victims:
                a.finished.wait(INTERRUPT_WAIT_S)
        return victims

    def _qualify(self, s: Service, t: Throw) -> dict:
        """A codel's Throw as a reply: full name, detail checked against its declaration."""
        c = self.component
        full = t.name if "::" in t.name else f"{c.name}::{t.name}"
        declared = {x if "::" in x else f"{c.name}::{x}" for x in s.throws}
        if full not in declared:
            return exception_reply("genomz::codel_error", codel=s.name,
                                   what=f"threw undeclared exception {full}")
        try:
            detail = c.exception(full).detail.validate(t.detail, "detail")
        except (KeyError, ValidationError) as e:
            return exception_reply("genomz::codel_error", codel=s.name, what=f"exception {full}: {e}")
        return exception_reply(full, **detail)

    # -- standard services ------------------------------------------------------------------
    def _kill(self) -> dict:
        threading.Thread(target=self._shutdown_soon, name="kill", daemon=True).start()
        return done_reply({})

    def _shutdown_soon(self) -> None:
        time.sleep(0.05)  # let the reply to kill leave first
        self.shutdown()

    def _abort(self, id: int) -> dict:
        inst, kept = self.results.get(id)
        if inst is None:
            return done_reply({}) if kept else self.results.unknown(id)
        inst.interrupt(by="abort_activity")
        inst.finished.wait(INTERRUPT_WAIT_S)
        return done_reply({})

    def _connect_port(self, local: str, remote: str) -> dict:
        port = self.ports.get(local)
        if not isinstance(port, InPort):
            return exception_reply("genomz::bad_input", field="local", reason=f"{local!r} is not an in port")
        if "/" not in remote.strip("/"):
            return exception_reply("genomz::bad_input", field="remote", reason="expected COMPONENT/PORT")
        previous = port.remote
        comp, _, name = remote.partition("/")
        leased = f"{comp}/{name or local}"
        on_gone = None if _is_component_name(comp) else self._lease_end(port, leased, previous)
        port.connect(remote, on_writer_gone=on_gone)
        return done_reply({"previous": previous})

    def _lease_end(self, port: InPort, leased: str, previous: str | None) -> Callable[[], None]:
        """What ends a tool's lease on ``port``: a writer whose name no component may have
        (``genomz pub``'s ``pub-<pid>``) holds the port only while its liveliness token lives;
        when the token goes (the tool was killed), the port reads ``previous`` again, or nowhere.
        The reconnection runs in a thread of its own: it queries, which a zenoh callback must not."""
        def give_back() -> None:
            if port.remote != leased or self.stopped.is_set():
                return
            if previous is None:
                port.disconnect()
            else:
                port.connect(previous)
            self._log(f"in port {port.decl.name}: its writer {leased} went away; reading {previous or 'nowhere'} again")

        return lambda: threading.Thread(target=give_back, name="lease-end", daemon=True).start()

    def _on_finished(self, inst: ActivityInstance) -> None:
        reply, held = self.results.finish(inst)
        self._trace_reply(inst.name, inst.id, reply)
        for query in held:
            send_reply(query, reply)

    def _housekeeping(self) -> None:
        while not self.stopped.wait(HOUSEKEEPING_PERIOD_S):
            try:
                self.results.expire()
                if self._refused_large.is_set():
                    self._refused_large.clear()
                    _release_freed_memory()
                self._publish_state()
            except Exception as e:  # housekeeping must outlive a transient transport error
                if not self.stopped.is_set():
                    self._log(f"housekeeping: {type(e).__name__}: {e}")

    def _publish_state(self) -> None:
        active = self.results.active()
        state = {
            "digest": self.interface["digest"],
            "tasks": [t.stats() for t in self.tasks.values()],
            "activities": [{"id": a.id, "service": a.name, "state": a.state, "status": a.status}
                           for a in active],
            "ports": [dict(p.counters(), remote=p.remote) for p in self.ports.values() if isinstance(p, InPort)],
        }
        port = self.ports[STATE_PORT.name]
        assert isinstance(port, OutPort)
        port.write(state)

    def _on_interface(self, query: zenoh.Query) -> None:
        try:
            # on our own key: a query for <ns>/*/@interface must learn whose interface this is
            query.reply(interface_key(self.ns, self.component.name), json.dumps(self.interface).encode())
        finally:
            query.drop()

    def _caller(self, codel: Codel | None, label: str) -> CodelCaller | None:
        if codel is None:
            return None
        return CodelCaller(codel, self.ids, self.ports, self.clock, f"{self.component.name}: {label}",
                           self.drivers)


def _is_component_name(name: str) -> bool:
    """Whether ``name`` may name a component (an identifier: ``genomz._checks``); a tool's
    temporary writer is named otherwise."""
    return bool(name) and name.replace("_", "a").isalnum() and not name[0].isdigit()


def _release_freed_memory() -> None:
    """Give the memory freed in the process's heaps back to the system (glibc's malloc_trim;
    nothing elsewhere): after a 50 MB request, the allocator would otherwise keep its 50 MB."""
    trim = getattr(_LIBC, "malloc_trim", None)
    if trim is not None:
        trim(0)


_LIBC = ctypes.CDLL(None)


@dataclass(frozen=True)
class _Received:
    """A request as received: its input map when well-formed, else the reply that refuses it."""

    inputs: dict | None
    shown: dict
    """What a trace shows of it: the input, or for a refused payload a bounded description of
    it (``raw``: an excerpt, ``size_bytes``), which a replay sends back to be refused again."""
    refusal: dict | None

    @classmethod
    def refused(cls, shown: dict, reply: dict) -> "_Received":
        return cls(None, shown, reply)


@dataclass(frozen=True)
class _Plan:
    """What the control context needs to serve one service, prepared once at start."""

    service: Service
    inputs: Struct
    outputs: Struct
    caller: CodelCaller | None
    """The function's codel, or the attribute's validate codel."""
    states: Mapping[str, CodelCaller]
    """An activity's codels by state."""


def _check_connections(component: Component, connections: Mapping[str, str]) -> None:
    in_ports = {p.name for p in component.ports if p.direction == "in"}
    unknown = sorted(set(connections) - in_ports)
    if unknown:
        raise ValueError(f"{component.name} has no in port {unknown[0]!r} to connect")


def _plan(c: Component, s: Service, caller: Callable[[Codel | None, str], CodelCaller | None]) -> _Plan:
    one = s.codel if isinstance(s, Function) else s.validate if isinstance(s, Attribute) else None
    states = {st: caller(cd, s.name) for cd in s.codels() for st in cd.states} if isinstance(s, Activity) else {}
    return _Plan(s, c.inputs_of(s), c.outputs_of(s), caller(one, s.name), states)
