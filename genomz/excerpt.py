"""Short renderings of refused values, for error messages that must not repeat what they refuse."""

from __future__ import annotations

import reprlib
from typing import Any

__all__ = ["EXCERPT_CHARS", "excerpt"]

EXCERPT_CHARS = 80
"""How much of a refused value an error message quotes."""

_SHORT_REPR = reprlib.Repr()  # Python 3.11's takes no keyword arguments
_SHORT_REPR.maxlevel, _SHORT_REPR.maxdict, _SHORT_REPR.maxlist, _SHORT_REPR.maxtuple = 3, 6, 8, 8
_SHORT_REPR.maxstring = _SHORT_REPR.maxother = _SHORT_REPR.maxlong = EXCERPT_CHARS


def excerpt(value: Any, limit_chars: int = EXCERPT_CHARS) -> str:
    """A short, printable rendering of ``value``: at most ``limit_chars`` characters, and bounded
    work however large the value (a refused 50 MB request must not come back whole in its error,
    nor cost a full ``repr`` to describe). Bytes show as hex, a cut value ends with an ellipsis."""
    if isinstance(value, (bytes, bytearray, memoryview)):
        head = bytes(value[: limit_chars // 2])
        if len(value) > len(head):
            head = head[: (limit_chars - 1) // 2]  # two hex digits a byte, and room for the ellipsis
            return head.hex() + "…"
        return head.hex()
    text = value[: limit_chars + 1] if isinstance(value, str) else _SHORT_REPR.repr(value)
    text = "".join(ch if ch.isprintable() else "?" for ch in text[: limit_chars + 1])
    return text if len(text) <= limit_chars else text[: limit_chars - 1] + "…"
