"""Reading a deployment file: its text, bounded, parsed as TOML, and typed access to the values
with every refusal located in the file (``file:line: key: message``).

tomllib gives values, not positions: :class:`Locator` finds the line of a key path in the text.
The text is hostile until checked: at most :data:`MAX_FILE_BYTES`, UTF-8, nested at most
:data:`MAX_NESTING` deep, with no dates or times (the run folder's JSON files cannot hold them).
"""

from __future__ import annotations

import datetime
import math
import re
import stat
import tomllib
from pathlib import Path
from typing import Any, Mapping

from genomz.suggest import closest
from genomz.excerpt import excerpt

__all__ = ["DeploymentError", "Reader", "read_toml", "check_values", "redact", "did_you_mean",
           "REDACTED", "MAX_FILE_BYTES", "MAX_NESTING", "NAME"]

REDACTED = "<redacted>"
"""What the run folder's copy of a deployment file shows in place of each password."""
MAX_FILE_BYTES = 1 << 20
"""The largest deployment file read."""
MAX_NESTING = 32
"""The deepest nesting of arrays and tables a deployment file may have."""
NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_\-]{0,63}")
"""A process or component name: it names files in the run folder and key chunks in Zenoh."""


class DeploymentError(ValueError):
    """A deployment file is refused: ``file:line: key: message``."""

    def __init__(self, file: str, line: int | None, key: str, message: str):
        self.file, self.line, self.key, self.message = file, line, key, message
        where = f"{file}:{line}" if line else file
        shown = excerpt(key)  # a key from the file may hold anything: one short printable line
        super().__init__(f"{where}: {shown}: {message}" if key else f"{where}: {message}")


# -- where keys are in the file -----------------------------------------------------------

_PARTS = r"""(?:"[^"\n]*"|'[^'\n]*'|[A-Za-z0-9_\-]+)(?:\s*\.\s*(?:"[^"\n]*"|'[^'\n]*'|[A-Za-z0-9_\-]+))*"""
"""A dotted key: bare or quoted parts, blanks only around the dots (no two ways to match a
blank: a hostile line of blanks costs linear time)."""
_HEADER = re.compile(rf"^\s*\[\[?\s*({_PARTS})\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(rf"^\s*({_PARTS})\s*=")
_KEY_PART = re.compile(r""""[^"]*"|'[^']*'|[^."'\s]+""")


def _key_parts(dotted: str) -> list[str]:
    """``a."b.c".d`` -> ``["a", "b.c", "d"]``: a key path as the file writes it."""
    return [p[1:-1] if p[0] in "\"'" else p for p in _KEY_PART.findall(dotted)]


class Locator:
    """Finds the line of a key path in TOML text (tomllib gives values, not positions).

    The line whose full key path equals the wanted one, else the one holding its longest
    prefix (a key inside an inline table, a table whose key is missing)."""

    def __init__(self, text: str):
        self.lines = text.splitlines()

    def line(self, path: list[str]) -> int | None:
        table: list[str] = []
        counts: dict[str, int] = {}
        best, best_len = None, 0
        for i, raw in enumerate(self.lines, 1):
            header = _HEADER.match(raw)
            key = None if header else _KEY.match(raw)
            if header:
                table = _key_parts(header.group(1))
                if raw.lstrip().startswith("[["):
                    name = ".".join(table)
                    counts[name] = counts.get(name, -1) + 1
                    table = table + [str(counts[name])]
                full = table
            elif key:
                full = table + _key_parts(key.group(1))
            else:
                continue
            n = _common_prefix(full, path)
            if n == len(full) == len(path):
                return i
            if n == len(full) and n > best_len:
                best, best_len = i, n
        return best


def _common_prefix(a: list[str], b: list[str]) -> int:
    n = 0
    while n < min(len(a), len(b)) and a[n] == b[n]:
        n += 1
    return n


class Reader:
    """Typed access to the raw dict, every refusal located in the file."""

    def __init__(self, file: Path, text: str):
        self.file = file
        self.where = Locator(text)

    def fail(self, path: list[Any], message: str) -> DeploymentError:
        key = ".".join(str(p) for p in path)
        return DeploymentError(str(self.file), self.where.line([str(p) for p in path]), key, message)

    def known(self, table: Mapping[str, Any], path: list[Any], allowed: tuple[str, ...]) -> None:
        for key in table:
            if key not in allowed:
                hint = did_you_mean(key, list(allowed)) or f" (known: {', '.join(allowed)})"
                raise self.fail(path + [key], f"unknown key{hint}")

    def get(self, table: Mapping[str, Any], path: list[Any], key: str, kind: type | tuple[type, ...],
            default: Any = ...) -> Any:
        if key not in table:
            if default is ...:
                raise self.fail(path + [key], "missing")
            return default
        value = table[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (isinstance(value, bool) and kind in (int, float)):
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            raise self.fail(path + [key], f"expected {_toml_kind(names)}, got {excerpt(value)}")
        return value

    def positive(self, table: Mapping[str, Any], path: list[Any], key: str, default: float | None) -> float | None:
        """A number of seconds, a speed-up, a rate: positive and finite (not nan, not inf)."""
        value = self.get(table, path, key, float, default)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise self.fail(path + [key], f"expected a positive finite number, got {value}")
        return value

    def count(self, table: Mapping[str, Any], path: list[Any], key: str, default: int) -> int:
        """A positive integer (a size in bytes)."""
        value = self.get(table, path, key, int, default)
        if value <= 0:
            raise self.fail(path + [key], f"expected a positive integer, got {value}")
        return value

    def text(self, table: Mapping[str, Any], path: list[Any], key: str, default: Any = ...) -> Any:
        """A string without control characters (newline, CR, NUL, any C0 or DEL)."""
        value = self.get(table, path, key, str, default)
        if isinstance(value, str):
            self.printable(value, path + [key])
        return value

    def printable(self, value: str, path: list[Any]) -> None:
        bad = next((ch for ch in value if ch < " " or ch == "\x7f"), None)
        if bad is not None:
            raise self.fail(path, f"control character {bad!r} refused")

    def texts(self, table: Mapping[str, Any], path: list[Any], key: str, default: Any = ...) -> list[str]:
        """An array of strings without control characters."""
        values = self.get(table, path, key, list, default)
        for i, value in enumerate(values):
            if not isinstance(value, str):
                raise self.fail(path + [key, i], f"expected a string, got {excerpt(value)}")
            self.printable(value, path + [key, i])
        return values

    def name(self, value: str, path: list[Any], what: str) -> str:
        """A process or component name: letters, digits, ``_`` and ``-``, at most 64."""
        if not NAME.fullmatch(value):
            raise self.fail(path, f"{what} name {excerpt(value)!r} refused: expected letters, digits, _ and - "
                                  f"(not first), at most 64 (it names files in the run folder)")
        return value


def did_you_mean(name: str, choices: list[str]) -> str:
    """' (did you mean 'x'?)' for the closest of ``choices`` (:func:`genomz.suggest.closest`),
    or nothing."""
    close = closest(name, choices)
    return f" (did you mean {close!r}?)" if close else ""


def _toml_kind(python_names: str) -> str:
    return (python_names.replace("str", "a string").replace("list", "an array")
            .replace("dict", "a table").replace("bool", "true/false").replace("float", "a number")
            .replace("int", "an integer"))



def read_toml(file: Path) -> tuple[str, dict]:
    """The file's text and its values, or a :class:`DeploymentError` saying why not."""
    text = _read(file)
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        line = re.search(r"line (\d+)", str(e))
        raise DeploymentError(str(file), int(line.group(1)) if line else None, "", f"not TOML: {e}") from e
    except RecursionError:
        line, key = _deepest_line(text)
        raise DeploymentError(str(file), line, key, f"nested deeper than {MAX_NESTING} levels") from None
    except ValueError as e:  # tomllib's own int() refusing a 5000-digit integer
        line, key = _line_and_key(text, _LONG_NUMBER.search(text))
        raise DeploymentError(str(file), line, key, f"not TOML: {excerpt(str(e))}") from None


def _read(file: Path) -> str:
    """The file's text: a regular file (a FIFO would block the read for ever), at most
    :data:`MAX_FILE_BYTES`, UTF-8."""
    try:
        if not stat.S_ISREG(file.stat().st_mode):
            raise DeploymentError(str(file), None, "", "not a regular file")
        with open(file, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise DeploymentError(str(file), None, "", f"cannot read: {e.strerror}") from e
    if len(data) > MAX_FILE_BYTES:
        raise DeploymentError(str(file), None, "", f"larger than {MAX_FILE_BYTES} bytes: not a deployment file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise DeploymentError(str(file), line, "", f"not UTF-8 text (byte {e.start})") from None


_LONG_NUMBER = re.compile(r"(?<![0-9_])[0-9_]{4000,}")


def _line_and_key(text: str, found: re.Match | None) -> tuple[int | None, str]:
    """The line of ``found`` in ``text`` and the key set on it, when known."""
    if found is None:
        return None, ""
    start = text.rfind("\n", 0, found.start()) + 1
    key = _KEY.match(text[start:found.start()])
    return text.count("\n", 0, found.start()) + 1, ".".join(_key_parts(key.group(1))) if key else ""


def _deepest_line(text: str) -> tuple[int | None, str]:
    """Where the nesting of ``[`` and ``{`` first goes beyond :data:`MAX_NESTING` (strings and
    comments skipped), and the key set on that line or last before it: for a file too deep for
    tomllib itself."""
    depth, key, line = 0, "", 1
    for token in _TOKEN.finditer(text):
        t = token.group()
        if t == "\n":
            line += 1
        elif t in "[{":
            depth += 1
            if depth > MAX_NESTING:
                return line, key
        elif t in "]}":
            depth = max(0, depth - 1)
        elif t[0] not in "\"'#":
            key = t.rstrip("= \t").strip()
        line += t.count("\n") if t != "\n" else 0
    return None, key


_TOKEN = re.compile(r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*|\n|[\[\]{}]|(?<![A-Za-z0-9_.\-])[A-Za-z0-9_.\-]+\s*=')
"""TOML strings, comments, newlines, brackets and ``key =``: enough to follow nesting and keys."""


def check_values(raw: dict, r: Reader) -> None:
    """Refuse arrays and tables nested deeper than :data:`MAX_NESTING` (without recursion), and
    TOML's dates and times, which nothing takes and the run folder's JSON files cannot hold."""
    stack: list[tuple[Any, list[Any]]] = [(raw, [])]
    while stack:
        value, path = stack.pop()
        if isinstance(value, (datetime.date, datetime.time)):
            raise r.fail(path, f"a date or time ({value.isoformat()}) is not a value genomz takes")
        if len(path) > MAX_NESTING:
            named = max(i for i, k in enumerate(path) if isinstance(k, str)) + 1
            raise r.fail(path[:named], f"nested deeper than {MAX_NESTING} levels")
        items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
        stack.extend((v, path + [k]) for k, v in items)


def redact(text: str, passwords: list[str]) -> str:
    """``text`` with every TOML string whose value is one of ``passwords`` replaced by
    :data:`REDACTED`; when a password still shows anywhere (in a comment, a key, an odd
    quoting), nothing of the file but a note saying so."""
    if not passwords:
        return text
    secrets = set(passwords)

    def hide(token: re.Match) -> str:
        t = token.group()
        return f'"{REDACTED}"' if t[0] in "\"'" and _string_value(t) in secrets else t
    out = _TOKEN.sub(hide, text)
    if any(p and p in out for p in secrets):
        return "# the deployment file is not copied: its passwords could not be told apart from the rest\n"
    return out


def _string_value(token: str) -> str | None:
    try:
        return tomllib.loads(f"v = {token}")["v"]
    except (tomllib.TOMLDecodeError, ValueError):
        return None

