"""The lockstep's run key: ticks, hellos and reports that only the run's own processes can make.

Anyone on the deployment's network may put on ``<ns>/@clock/done/<comp>`` or send a datagram to
the clock link's socket (its abstract name is listed in ``/proc/net/unix``). The launcher draws a
fresh key for each run (:func:`new_key`) and hands it to its processes in their environment
(:data:`CLOCK_KEY_ENV`, never in a file); the master and the participants then tag what they send
with an HMAC of it keyed by it, bound to the component it is from or for, and drop what carries no
valid tag. A peer that sees the traffic learns tags, never the key: a copy of a report or a tick
already sent is all it can replay, and the protocol ignores those (:mod:`genomz.runtime.lockstep`).

A master or a participant given no key (a test, a process started by hand) tags nothing and
checks nothing, as before.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets

__all__ = ["CLOCK_KEY_ENV", "TAG_BYTES", "TICK_SCOPE", "new_key", "key_from_env", "tag", "is_tag_of", "seal",
           "opened"]

CLOCK_KEY_ENV = "GENOMZ_CLOCK_KEY"
"""Where the launcher puts the run's key for its processes (hex)."""
TAG_BYTES = 16
"""A tag is the HMAC-SHA256 truncated to this many bytes."""
TICK_SCOPE = "@clock"
"""What a tick's tag is bound to (a report's is bound to its component's name)."""


def new_key() -> bytes:
    return secrets.token_bytes(32)


def key_from_env() -> bytes | None:
    """The run's key the launcher gave this process, None without one (or a malformed one)."""
    text = os.environ.get(CLOCK_KEY_ENV)
    try:
        return bytes.fromhex(text) if text else None
    except ValueError:
        return None


def tag(key: bytes, scope: str, data: bytes) -> bytes:
    """The tag of ``data`` sent by or to ``scope`` (a component's name, or :data:`TICK_SCOPE`)."""
    return hmac.digest(key, scope.encode() + b"\0" + data, hashlib.sha256)[:TAG_BYTES]


def is_tag_of(key: bytes, scope: str, data: bytes, given: bytes | None) -> bool:
    return given is not None and hmac.compare_digest(tag(key, scope, data), given)


def seal(key: bytes | None, scope: str, data: bytes) -> bytes:
    """``data`` with its tag in front (itself without a key): a datagram of the clock link."""
    return data if key is None else tag(key, scope, data) + data


def opened(key: bytes | None, scope: str, sealed: bytes) -> bytes | None:
    """What :func:`seal` sealed, its tag checked (None: no valid tag); ``sealed`` itself without a key."""
    if key is None:
        return sealed
    data = sealed[TAG_BYTES:]
    return data if is_tag_of(key, scope, data, sealed[:TAG_BYTES]) else None
