"""What the live server takes from the network, checked before use: port samples and component
interfaces. Every byte is hostile until it passed here: a sample or an interface that does not
fit is refused with :class:`Refused` (the server counts it and goes on), never an exception of
another kind, whatever the bytes."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

from genomz.excerpt import excerpt
from genomz.interface import Interface, InterfaceError, is_name
from genomz.types import decode

__all__ = ["Refused", "sample_value", "parse_interface", "is_component_name", "BoundedQueue"]


class Refused(ValueError):
    """Bytes that are not what they claim to be (a sample, an interface)."""


def is_component_name(name: str) -> bool:
    """Whether ``name`` (from a liveliness key) can name a component and its topics."""
    return is_name(name)


def sample_value(data: bytes, max_bytes: int) -> tuple[float, Any]:
    """``(timestamp_s, value)`` of a port sample ``[timestamp_s, seq, value]``."""
    if len(data) > max_bytes:
        raise Refused(f"{len(data)} bytes, over {max_bytes}")
    try:
        fields = decode(data)
    except Exception as e:  # msgpack's own errors, whatever the bytes
        raise Refused(f"not MessagePack: {type(e).__name__}") from None
    if type(fields) is not list or len(fields) != 3:
        raise Refused("not [timestamp_s, seq, value]")
    t, seq, value = fields
    if type(t) not in (float, int) or not math.isfinite(t):
        raise Refused("the timestamp is not a finite number")
    if type(seq) is not int:
        raise Refused("the seq is not an integer")
    return float(t), value


class BoundedQueue:
    """Items waiting for their reader, at most ``max_items`` of them and ``max_bytes`` of their
    sizes: past either, the oldest are dropped (and counted), so that a flood of large samples
    cannot take the memory while the reader is behind. Not thread-safe: the caller locks."""

    def __init__(self, max_items: int, max_bytes: int):
        self.max_items, self.max_bytes = max_items, max_bytes
        self.dropped = 0
        self._items: deque[tuple[int, Any]] = deque()
        self._bytes = 0

    def __len__(self) -> int:
        return len(self._items)

    def push(self, item: Any, size: int) -> None:
        self._items.append((size, item))
        self._bytes += size
        while len(self._items) > self.max_items or self._bytes > self.max_bytes:
            self._bytes -= self._items.popleft()[0]
            self.dropped += 1

    def take(self) -> list[Any]:
        """Every item queued, oldest first; the queue is empty after."""
        items = [item for _, item in self._items]
        self._items.clear()
        self._bytes = 0
        return items


def parse_interface(data: bytes, name: str) -> Interface:
    """Component ``name``'s interface from the JSON of its ``@interface`` reply, checked by
    :meth:`genomz.interface.Interface.from_bytes`; one that is not a genomz interface, or is
    another component's, is refused saying why."""
    try:
        interface = Interface.from_bytes(data)
    except InterfaceError as e:
        raise Refused(str(e)) from None
    if interface.name != name:
        raise Refused(f"interface of component {excerpt(interface.name)}, not of {name}")
    return interface
