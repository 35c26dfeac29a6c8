"""Bounds on the packed size of a type's values: what a value of a port type may take on the wire.

The clock link (:mod:`genomz.runtime.lockstep.link`) relays in its datagrams only the samples of the
port types whose every value fits: it needs the bound before any value is written.
"""

from __future__ import annotations

from genomz.types import Array, Bool, Enum, Float, Int, Optional, Str, Struct, Type

__all__ = ["max_packed_bytes"]

_MSGPACK_HEADER_MAX = 5
"""The longest MessagePack header of a string, array or map (a marker and a 32-bit length)."""
_MSGPACK_NUMBER_MAX = 9
"""A float64, or an integer up to 64 bits, with its marker."""


def max_packed_bytes(t: Type) -> int | None:
    """An upper bound on the MessagePack size of any valid value of ``t``, or None when there is
    none (a string or an array without a maximum length, a runtime-only object)."""
    if isinstance(t, (Float, Int)):
        return _MSGPACK_NUMBER_MAX
    if isinstance(t, Bool):
        return 1
    if isinstance(t, Str):
        return None if t.max_length is None else _MSGPACK_HEADER_MAX + 4 * t.max_length  # UTF-8
    if isinstance(t, Enum):
        return _MSGPACK_HEADER_MAX + max(len(v.encode()) for v in t.values)
    if isinstance(t, Optional):
        return max_packed_bytes(t.item)
    if isinstance(t, Array):
        n = t.size if t.size is not None else t.max_size
        item = max_packed_bytes(t.item)
        return None if n is None or item is None else _MSGPACK_HEADER_MAX + n * item
    if isinstance(t, Struct):
        members = [max_packed_bytes(f.type) for f in t.fields.values()]
        if any(m is None for m in members):
            return None
        keys = sum(_MSGPACK_HEADER_MAX + len(n.encode()) for n in t.fields)
        return _MSGPACK_HEADER_MAX + keys + sum(members)
    return None  # Opaque: never travels
