"""The bounds on reading a GenoM3 specification: a hostile ``.gen`` (a file that never ends, a
macro that doubles forty times, a 10 MB string) ends on one clear error, status 2, within
seconds and a bounded amount of memory, never on a traceback or an exhausted machine.

Every limit is here, with its unit. The largest value seen in the real specifications read by
the tests (genom3's regression files and eight real components) is in parentheses: the limits
leave a wide margin over them. docs/genom3.md lists them.
"""

from __future__ import annotations

import os
import stat
import time

from genomz.gen import tree as t

__all__ = [
    "MAX_FILE_BYTES", "MAX_TOTAL_BYTES", "MAX_INCLUDE_DEPTH", "MAX_MACRO_DEPTH", "MAX_TOKENS",
    "MAX_TEXT_CHARS", "MAX_STRING_CHARS", "MAX_NUMBER_CHARS", "MAX_NAME_CHARS", "MAX_NESTING", "MAX_OPERATORS",
    "MAX_DECLARATIONS", "MAX_RUN_S", "GENOM_SUFFIXES", "Deadline", "TotalBytes", "read_source", "limit_error", "genom_named",
]

MAX_FILE_BYTES = 256 * 1024
"""One file, the specification or an included one (25 kB). The preprocessor holds a few
hundred bytes per token of a file at once: this bounds it near 100 MB."""
MAX_TOTAL_BYTES = 1024 * 1024
"""Every file read, each inclusion counted (25 kB)."""
MAX_INCLUDE_DEPTH = 16
"""Files including files (2)."""
MAX_MACRO_DEPTH = 64
"""Macros expanding into macros, one inside the other."""
MAX_TOKENS = 100_000
"""Tokens the preprocessor produces, each macro expansion counted at every level of its
rescanning (5 200): what bounds a macro that doubles at each step, and the parser's time (up
to 0.1 ms a token)."""
MAX_TEXT_CHARS = 2 * 1024 * 1024
"""Characters of the preprocessed text handed to the parser (24 000)."""
MAX_STRING_CHARS = 16 * 1024
"""One string literal, quotes included (83)."""
MAX_NUMBER_CHARS = 64
"""One numeric literal (5)."""
MAX_NAME_CHARS = 256
"""One name (27)."""
MAX_NESTING = 64
"""Brackets (``[ { <``) open at once (6); also constants defined through constants."""
MAX_OPERATORS = 256
"""Operators in one expression (2)."""
MAX_DECLARATIONS = 5_000
"""Declarations: ``struct``, ``union``, ``enum``, ``typedef``, ``const``, ``native``,
``exception``, ``module``, ``component``, ``interface`` and services (75)."""
MAX_RUN_S = 30.0
"""Reading one specification, from its first byte to its checked components (0.3 s)."""

GENOM_SUFFIXES = (".gen", ".idl", ".h")
"""What an ``#include`` may name: GenoM3 and IDL files (and C headers of macros). Anything else
(``/etc/shadow``) is refused unread, so that no error message ever quotes it."""


def genom_named(path: str) -> bool:
    """Whether ``path`` is named as a GenoM3 or IDL file (:data:`GENOM_SUFFIXES`)."""
    return path.lower().endswith(GENOM_SUFFIXES)


def limit_error(file: str, line: int, what: str) -> t.GenError:
    """The error of a limit passed: status 2 at ``file:line`` (just ``file`` when there is no
    line, for the specification itself)."""
    if not line:
        return t.GenError(None, f"{file}: {what}", 2)
    return t.GenError(t.Pos(file, line, 1), what, 2)


class Deadline:
    """:data:`MAX_RUN_S` from now, checked by the loops of preprocessing and parsing."""

    def __init__(self) -> None:
        self.limit_s = MAX_RUN_S
        self.end_s = time.monotonic() + self.limit_s

    def check(self, file: str, line: int) -> None:
        if time.monotonic() > self.end_s:
            raise limit_error(file, line, f"reading the specification took longer than {self.limit_s:g} s (the limit)")


class TotalBytes:
    """The bytes read so far, against :data:`MAX_TOTAL_BYTES`."""

    def __init__(self) -> None:
        self.read_bytes = 0

    def add(self, text: str, file: str, line: int) -> None:
        self.read_bytes += len(text.encode("utf-8", errors="replace"))
        if self.read_bytes > MAX_TOTAL_BYTES:
            raise limit_error(file, line, f"the files read exceed {MAX_TOTAL_BYTES} bytes in all (the limit)")


def read_source(path: str, where: tuple[str, int], included: bool = False) -> str:
    """The text of the regular file ``path``, of at most :data:`MAX_FILE_BYTES`, a UTF-8 BOM
    dropped. ``where`` is what an error points at (the ``#include`` line, or the file itself and
    line 0); ``included``: ``path`` is what an ``#include`` resolved to. An absent file raises
    ``OSError`` (the include search goes on); a FIFO, a device, a directory, a file too large or
    (for an include) not a GenoM3 one is a :class:`GenError`: it is never read."""
    label = f'#include "{path}": ' if included else ""
    if included and not genom_named(os.path.realpath(path)):
        if os.path.lexists(path):
            raise limit_error(*where, f"{label}not a GenoM3 file (an include is a {', '.join(GENOM_SUFFIXES)} file)")
        raise FileNotFoundError(path)
    _regular(os.stat(path).st_mode, where, label)  # a device is not even opened
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO put there since opens without waiting
    try:
        _regular(os.fstat(fd).st_mode, where, label)
        data = _read_at_most(fd, MAX_FILE_BYTES + 1)
    finally:
        os.close(fd)
    if len(data) > MAX_FILE_BYTES:
        raise limit_error(*where, f"{label}larger than {MAX_FILE_BYTES} bytes (the limit on one file)")
    return data.decode("utf-8-sig", errors="replace")


def _regular(mode: int, where: tuple[str, int], label: str) -> None:
    if not stat.S_ISREG(mode):
        raise limit_error(*where, f"{label}not a regular file")


def _read_at_most(fd: int, limit_bytes: int) -> bytes:
    """Up to ``limit_bytes`` of ``fd``: a file that grows as it is read stops there too."""
    parts, count = [], 0
    while count < limit_bytes:
        part = os.read(fd, min(1 << 16, limit_bytes - count))
        if not part:
            break
        parts.append(part)
        count += len(part)
    return b"".join(parts)
