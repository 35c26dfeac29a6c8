"""Text tables: rows of cells as lines, each column as wide as its widest cell."""

from __future__ import annotations

from typing import Sequence

__all__ = ["table"]


def table(rows: Sequence[Sequence[str]], indent: str = "  ") -> list[str]:
    """Rows as lines with columns padded to their widest cell; the last cell of a row is not
    padded, so no line ends in spaces. Rows may have fewer cells than others."""
    if not rows:
        return []
    widths = [max(len(r[i]) for r in rows if i < len(r)) for i in range(max(map(len, rows)))]
    return [indent + "  ".join(c.ljust(widths[i]) if i < len(r) - 1 else c for i, c in enumerate(r)).rstrip()
            for r in rows]
