"""A component's services callable from Foxglove (the WebSocket protocol's services): each is a
Foxglove service ``/<component>/<service>`` (served by :mod:`genomz.foxglove.door`, to the
clients whose rights allow it) whose request is the service's inputs as a JSON
object and whose response is ``{"output": ...}`` (an activity's once it ended). A remote
exception, bad JSON or an activity still running after :data:`ACTIVITY_WAIT_S` fail the call
with one line, which Foxglove shows."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Callable

from genomz.client import Client, ComponentProxy, NoAnswer, RemoteError, Request
from genomz.excerpt import excerpt
from genomz.foxglove.ports import json_safe
from genomz.interface import Interface, ServiceInfo

__all__ = ["Service", "foxglove_services", "service_name", "ACTIVITY_WAIT_S", "MAX_REQUEST_BYTES"]

ACTIVITY_WAIT_S = 60.0
"""How long a call of an activity waits for its end before failing (the activity goes on)."""
MAX_REQUEST_BYTES = 64 * 1024
JSON = "json"


def service_name(comp: str, service: str) -> str:
    return f"/{comp}/{service}"


@dataclass(frozen=True)
class Service:
    """A service as Foxglove sees it: its name, schemas and the call (request bytes in, response
    bytes out; an exception's text is the failure the client gets)."""
    name: str
    comp: str
    service: str
    request_schema: dict
    response_schema: dict
    call: Callable[[bytes], bytes]

    def advertisement(self, service_id: int) -> dict:
        """Its entry in the protocol's ``advertiseServices``."""
        title = f"{self.comp}/{self.service}"
        return {"id": service_id, "name": self.name, "type": title,
                "request": _message_schema(f"{title} request", self.request_schema),
                "response": _message_schema(f"{title} response", self.response_schema)}


def foxglove_services(client: Client, interface: Interface) -> list[Service]:
    """One Foxglove service per service of ``interface``, calling it through ``client``."""
    proxy = ComponentProxy(client, interface.name, interface)
    return [_service(proxy, s) for s in interface.services]


def _service(proxy: ComponentProxy, s: ServiceInfo) -> Service:
    return Service(service_name(proxy.name, s.name), proxy.name, s.name, s.inputs,
                   {"type": "object", "properties": {"output": s.outputs}},
                   lambda payload: _call(proxy, s.name, payload))


def _message_schema(name: str, schema: dict) -> dict:
    return {"encoding": JSON, "schemaName": name, "schemaEncoding": "jsonschema", "schema": json.dumps(schema)}


def _call(proxy: ComponentProxy, service: str, payload: bytes) -> bytes:
    """The call, from the server's thread for blocking handlers; its failures as exceptions
    whose text the client gets."""
    label = f"{proxy.name}.{service}"
    inputs = _inputs(label, payload)
    try:
        result = proxy.call(service, wait=False, **inputs)
        if isinstance(result, Request):
            result = result.wait(ACTIVITY_WAIT_S)
    except RemoteError as e:
        raise RuntimeError(f"{label} threw {e}") from None
    except (NoAnswer, TimeoutError) as e:
        raise RuntimeError(f"{label}: {e}") from None
    return json.dumps({"output": json_safe(result)}).encode()


def _inputs(label: str, payload: bytes) -> dict[str, Any]:
    if len(payload) > MAX_REQUEST_BYTES:
        raise ValueError(f"{label}: a request of {len(payload)} bytes, over {MAX_REQUEST_BYTES}")
    if not payload.strip():
        return {}
    try:
        inputs = json.loads(payload)
    except (ValueError, RecursionError):
        raise ValueError(f"{label}: the request is not JSON: {excerpt(payload.decode('utf-8', 'replace'))}") from None
    if not isinstance(inputs, dict) or not all(isinstance(k, str) for k in inputs):
        raise ValueError(f"{label}: the request is not a JSON object of inputs")
    return inputs
