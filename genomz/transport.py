"""Zenoh: key layout, session configuration, message framing.

Keys, with ``ns`` the deployment namespace:

==================================  ===========================================================
``<ns>/<comp>/port/<port>``         port samples (put) and the last sample (queryable)
``<ns>/<comp>/rq/<service>``        requests (query) and their first reply
``<ns>/<comp>/rq/@result/<id>``     an activity's status or final reply (query; ``wait=S``
                                    holds the query until the activity ends or S seconds pass)
``<ns>/<comp>/trace/<service>``     what the control context received and answered, for
                                    recorders: ``[t, seq, {"event": "request", "input": ...}]``
                                    and ``[t, seq, {"event": "reply", "id": N, "reply": ...}]``
                                    (published only while someone subscribes)
``<ns>/<comp>/@interface``          the declaration as JSON, with its digest
``<ns>/@alive/<comp>``              liveliness token of a hosted component
``<ns>/@clock``                     the simulated clock (lockstep)
==================================  ===========================================================

Payloads are MessagePack. A port sample is ``[timestamp_s, seq, value]``; a request is
``{"input": {...}}``; a reply is ``{"status": "done", "output": {...}}``,
``{"status": "error", "exception": {"name": ..., "detail": {...}}}``, ``{"status": "sent",
"id": N}`` or ``{"status": "running", "id": N, "state": ..., "elapsed_s": ...}``.

Sessions: peers on loopback that find each other by multicast scouting restricted to the
loopback interface (no router, nothing leaves the machine). ``GENOMZ_ZENOH_CONNECT`` (comma
separated endpoints) makes the session a client of those (a deployment's router),
``GENOMZ_ZENOH_USER``/``GENOMZ_ZENOH_PASSWORD`` give credentials, ``GENOMZ_ZENOH_CONFIG`` names
a JSON5 file that replaces the whole configuration. Every session opened here is closed at interpreter
exit at the latest, because an open zenoh session hangs the interpreter.
"""

from __future__ import annotations

import atexit
import json
import os
import threading
from dataclasses import dataclass, field
from typing import Any

import zenoh

from genomz.types import decode, encode

__all__ = [
    "ZenohSettings", "open_session", "port_key", "request_key", "result_key", "interface_key",
    "alive_key", "alive_prefix", "clock_key", "trace_key", "pack_sample", "unpack_sample",
    "RELIABLE", "DEFAULT_NS", "NS_ENV", "default_ns", "Sample", "DEFAULT_MAX_PAYLOAD_BYTES",
]

RELIABLE = zenoh.CongestionControl.BLOCK
LOSSY = zenoh.CongestionControl.DROP

DEFAULT_MAX_PAYLOAD_BYTES = 1 << 20
"""The largest request or port sample a component decodes (1 MiB); larger ones are refused by
their size alone. A deployment and a component may set another bound (``max_payload_bytes``)."""
DEFAULT_NS = "genomz"
"""The namespace when none is given (neither ``--ns`` nor ``$GENOMZ_NS``, nor a deployment's
``namespace``): the middleware's own, no application's."""
NS_ENV = "GENOMZ_NS"
"""Where a user chooses the namespace of every command and client."""


def default_ns() -> str:
    """The namespace used when none is given: ``$GENOMZ_NS``, else :data:`DEFAULT_NS`."""
    return os.environ.get(NS_ENV) or DEFAULT_NS


def port_key(ns: str, comp: str, port: str) -> str:
    return f"{ns}/{comp}/port/{port}"


def request_key(ns: str, comp: str, service: str) -> str:
    return f"{ns}/{comp}/rq/{service}"


def result_key(ns: str, comp: str, rq_id: int | str) -> str:
    return f"{ns}/{comp}/rq/@result/{rq_id}"


def trace_key(ns: str, comp: str, service: str) -> str:
    return f"{ns}/{comp}/trace/{service}"


def interface_key(ns: str, comp: str) -> str:
    return f"{ns}/{comp}/@interface"


def alive_key(ns: str, comp: str) -> str:
    return f"{ns}/@alive/{comp}"


def alive_prefix(ns: str) -> str:
    return f"{ns}/@alive/"


def clock_key(ns: str) -> str:
    return f"{ns}/@clock"


@dataclass(frozen=True)
class Sample:
    """A port value with its source timestamp (seconds, writer's clock) and sequence number."""

    value: Any
    timestamp: float
    seq: int


def pack_sample(timestamp_s: float, seq: int, value: Any) -> bytes:
    return encode([timestamp_s, seq, value])


def unpack_sample(data: bytes) -> tuple[float, int, Any]:
    t, seq, value = decode(data)
    return float(t), int(seq), value


@dataclass
class ZenohSettings:
    """How a process joins the zenoh network. The defaults keep everything on loopback."""

    listen: list[str] = field(default_factory=lambda: ["tcp/127.0.0.1:0"])
    connect: list[str] = field(default_factory=list)
    multicast: bool = True
    multicast_interface: str = "lo"
    mode: str = "peer"
    extra: dict[str, Any] = field(default_factory=dict)
    """More zenoh configuration, as ``{"path/in/config": json5_value_text}``."""
    config_file: str | None = None

    @classmethod
    def from_env(cls) -> "ZenohSettings":
        """Defaults, changed by ``GENOMZ_ZENOH_CONNECT`` (endpoints: then a client of those,
        multicast off), ``GENOMZ_ZENOH_USER``/``GENOMZ_ZENOH_PASSWORD`` (credentials for a
        router that demands them), ``GENOMZ_ZENOH_TLS_ROOT_CA`` (the CA that signed a TLS
        router's certificate) and ``GENOMZ_ZENOH_CONFIG`` (a whole JSON5 configuration)."""
        s = cls()
        if os.environ.get("GENOMZ_ZENOH_CONNECT"):
            s.connect = [e.strip() for e in os.environ["GENOMZ_ZENOH_CONNECT"].split(",") if e.strip()]
            s.mode, s.listen, s.multicast = "client", [], False
        if os.environ.get("GENOMZ_ZENOH_USER"):
            s.extra["transport/auth/usrpwd/user"] = json.dumps(os.environ["GENOMZ_ZENOH_USER"])
            s.extra["transport/auth/usrpwd/password"] = json.dumps(os.environ.get("GENOMZ_ZENOH_PASSWORD", ""))
        if os.environ.get("GENOMZ_ZENOH_TLS_ROOT_CA"):
            s.extra["transport/link/tls/root_ca_certificate"] = json.dumps(os.environ["GENOMZ_ZENOH_TLS_ROOT_CA"])
        if os.environ.get("GENOMZ_ZENOH_CONFIG"):
            s.config_file = os.environ["GENOMZ_ZENOH_CONFIG"]
        return s

    def to_config(self) -> zenoh.Config:
        """The zenoh configuration, zenoh's shared memory off (``extra`` may turn it on).

        With it, zenoh carries every message over 3 kB between two processes of one machine
        through a 16 MiB segment of the sender's, resident in the receiver too while the two are
        connected: four peers flooding a component with such requests grew it by 69 MB, and a
        component's first interface reply (7 kB) costs it 16 MiB of its own."""
        if self.config_file:
            return zenoh.Config.from_file(self.config_file)
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("listen/endpoints", json.dumps(self.listen))
        conf.insert_json5("connect/endpoints", json.dumps(self.connect))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast))
        conf.insert_json5("scouting/multicast/interface", json.dumps(self.multicast_interface))
        conf.insert_json5("transport/shared_memory/enabled", "false")
        for path, value in self.extra.items():
            conf.insert_json5(path, value)
        return conf


_open_sessions: list[zenoh.Session] = []
_lock = threading.Lock()


def open_session(settings: ZenohSettings | None = None) -> zenoh.Session:
    """Open a zenoh session that will be closed at exit if the caller forgets."""
    session = zenoh.open((settings or ZenohSettings.from_env()).to_config())
    with _lock:
        _open_sessions[:] = [s for s in _open_sessions if not s.is_closed()]
        _open_sessions.append(session)
    return session


@atexit.register
def _close_forgotten_sessions() -> None:
    with _lock:
        sessions = list(_open_sessions)
    for s in sessions:
        try:
            if not s.is_closed():
                s.close()
        except Exception:  # a session half-torn-down at exit: nothing more to do
            pass
