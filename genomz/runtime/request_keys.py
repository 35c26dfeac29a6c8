"""Request keys that name no service: the typed errors a component answers them with.

A component answers requests on ``<ns>/<comp>/rq/<service>`` and result queries on
``<ns>/<comp>/rq/@result/<id>``, one queryable each; a catch-all on ``<ns>/<comp>/rq/**``
answers every other key under ``rq/`` so that a raw Zenoh client gets a reason, not a timeout.
A key with a wildcard still gets silence from it (docs/architecture.md, "A request's path"),
and the catch-all never runs a service.
"""

from __future__ import annotations

from typing import Sequence

from genomz.excerpt import excerpt
from genomz.runtime.activity import exception_reply
from genomz.suggest import closest

__all__ = ["key_refusal", "RESULT_CHUNK"]

RESULT_CHUNK = "@result"


def key_refusal(rest: str, services: Sequence[str]) -> dict | None:
    """The reply to a query on ``rq/<rest>``, or None when the key is not the catch-all's to
    answer: a wildcard (silence), a service's own key or a result query's (their queryables
    answer)."""
    if "*" in rest:  # '*', '**' and '$*': an exploration, never a request
        return None
    chunks = rest.split("/")
    if chunks[0] == RESULT_CHUNK:
        if len(chunks) == 2:
            return None
        return _bad_key(rest, f"a result query's key is rq/{RESULT_CHUNK}/<id>, one chunk after {RESULT_CHUNK}")
    if len(chunks) > 1:
        return _bad_key(rest, "a request's key ends with the service's name: rq/<service>")
    if rest in services:
        return None
    return exception_reply("genomz::unknown_service", service=excerpt(rest), known=list(services),
                           did_you_mean=closest(rest, services))


def _bad_key(rest: str, reason: str) -> dict:
    return exception_reply("genomz::bad_key", key=excerpt(f"rq/{rest}"), reason=reason)
