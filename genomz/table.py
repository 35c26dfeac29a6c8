"""Text tables: rows of cells as lines, each column as wide as its widest cell."""

from __future__ import annotations

from typing import Collection, Sequence

__all__ = ["table"]


def table(rows: Sequence[Sequence[str]], indent: str = "  ", right: Collection[int] = ()) -> list[str]:
    """Rows as lines with columns padded to their widest cell, those of ``right`` (column
    indices: numbers) aligned to the right; the last cell of a row is not padded, so no line
    ends in spaces. Rows may have fewer cells than others."""
    if not rows:
        return []
    widths = [max(len(r[i]) for r in rows if i < len(r)) for i in range(max(map(len, rows)))]

    def cell(i: int, c: str, last: bool) -> str:
        if i in right:
            return c.rjust(widths[i])
        return c if last else c.ljust(widths[i])

    return [indent + "  ".join(cell(i, c, i == len(r) - 1) for i, c in enumerate(r)).rstrip() for r in rows]
