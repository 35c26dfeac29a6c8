"""Did-you-mean: the name a mistyped one most likely meant, for error messages."""

from __future__ import annotations

import difflib
from typing import Sequence

__all__ = ["closest"]


def closest(name: str, choices: Sequence[str]) -> str | None:
    """The choice that ``name`` begins (case aside), else the closest spelling (difflib's), else
    None: ``Goto`` and ``GotoPositon`` both mean ``GotoPosition``."""
    for choice in choices:
        if choice.lower().startswith(name.lower()):
            return choice
    close = difflib.get_close_matches(name, choices, n=1)
    return close[0] if close else None
