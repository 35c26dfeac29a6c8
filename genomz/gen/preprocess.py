"""The C preprocessor pass genom3 runs before parsing, done with ``pcpp``.

``#include "..."`` is searched in the including file's folder, then in the ``-I`` folders;
``#define``, ``#if``, ``-D`` are C's; ``__GENOM__`` is predefined. ``#pragma`` lines are
taken out and reported (``require``, ``provides``, ``masquerade``: none is fatal). The text
handed to the parser keeps, for each of its lines, the file and line it comes from, so that
errors point into the user's files.

Everything is bounded (:mod:`genomz.gen.limits`): an include is a regular GenoM3 file of
bounded size, read whole only then; macro expansion counts the tokens it produces; each token
handed on is checked for its size, the brackets it opens, the operators of its expression and
the declarations it starts; a deadline is checked all along.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

from pcpp import Action, OutputDirective, Preprocessor

from genomz.gen import limits
from genomz.gen.limits import Deadline, limit_error

__all__ = ["GENOM_VERSION", "Pragma", "MissingInclude", "Preprocessed", "PreprocessError", "preprocess"]

GENOM_VERSION = "2.99.41"
"""The genom3 version whose language is read; what ``__GENOM__`` expands to."""


@dataclass(frozen=True)
class Pragma:
    file: str
    line: int
    text: str
    """What follows ``#pragma`` (``require "openrobots2-idl >= 2.0"``)."""


@dataclass(frozen=True)
class MissingInclude:
    name: str
    file: str
    line: int
    searched: tuple[str, ...]

    def message(self) -> str:
        folders = ", ".join(self.searched) or "none"
        return f"{self.file}:{self.line}: #include \"{self.name}\": no such file (searched: {folders})"


class PreprocessError(Exception):
    """A preprocessing error: ``file:line: message``."""

    def __init__(self, file: str, line: int, message: str):
        self.file, self.line, self.message = file, line, message
        super().__init__(f"{file}:{line}: {message}")


@dataclass
class Preprocessed:
    text: str
    origins: list[tuple[str, int]]
    """For each line of ``text`` (0-based), the file and line (1-based) it comes from."""
    pragmas: list[Pragma] = field(default_factory=list)
    missing: list[MissingInclude] = field(default_factory=list)

    def origin(self, line: int) -> tuple[str, int]:
        """Where line ``line`` (1-based) of ``text`` comes from."""
        if 1 <= line <= len(self.origins):
            return self.origins[line - 1]
        return self.origins[-1] if self.origins else ("<input>", line)


class _Genom3Preprocessor(Preprocessor):
    """pcpp with genom3's behaviour (pragmas collected, missing includes recorded) and the
    bounds of :mod:`genomz.gen.limits` on what it reads and produces."""

    def __init__(self, include_dirs: list[str], deadline: Deadline):
        super().__init__()
        self.deadline = deadline
        self.total = limits.TotalBytes()
        self.produced_tokens = 0
        self.line_directive = None
        self.include_dirs = include_dirs
        self.pragmas: list[Pragma] = []
        self.missing: list[MissingInclude] = []
        self.errors: list[PreprocessError] = []
        for folder in include_dirs:
            self.add_path(folder)

    def on_error(self, file, line, msg):
        self.errors.append(PreprocessError(file or "<input>", line, msg))
        self.return_code += 1

    def on_file_open(self, is_system_include, includepath):
        """An include candidate: refused (not GenoM3, not a regular file, too large, too deep)
        before it is read; ``OSError`` when absent, so that the search goes on."""
        where = (self.lastdirective.source, self.lastdirective.lineno)
        if self.include_depth > limits.MAX_INCLUDE_DEPTH:
            raise limit_error(*where, "includes nested too deeply (an #include loop?): more than "
                              f"{limits.MAX_INCLUDE_DEPTH} files (the limit)")
        self.deadline.check(*where)
        text = limits.read_source(includepath, where, included=True)
        self.total.add(text, *where)
        return io.StringIO(text)

    def expand_macros(self, tokens, expanding_from=[]):  # noqa: B006 - pcpp's signature
        """pcpp's expansion, its depth bounded and the tokens it produces counted; an error
        points at the line whose macros are expanded."""
        where = (self.source or "<input>", self.linemacro or (tokens[0].lineno if tokens else 0))
        if len(expanding_from) > limits.MAX_MACRO_DEPTH:
            raise limit_error(*where, f"macros nested deeper than {limits.MAX_MACRO_DEPTH} "
                              f"(the limit; expanding {expanding_from[-1]})")
        self.deadline.check(*where)
        expanded = super().expand_macros(tokens, expanding_from)
        self.produced_tokens += len(expanded)
        if self.produced_tokens > limits.MAX_TOKENS:
            raise limit_error(*where, f"preprocessing produced more than {limits.MAX_TOKENS} tokens (the limit)")
        return expanded

    def on_include_not_found(self, is_malformed, is_system_include, curdir, includepath):
        where = self.lastdirective
        if is_malformed:
            self.on_error(where.source, where.lineno, f"malformed #include {includepath}")
        else:
            searched = ([] if is_system_include else [curdir or "."]) + self.include_dirs
            self.missing.append(MissingInclude(includepath, where.source, where.lineno, tuple(searched)))
        raise OutputDirective(Action.IgnoreAndRemove)

    def on_directive_unknown(self, directive, toks, ifpassthru, precedingtoks):
        text = "".join(t.value for t in toks).strip()
        if directive.value == "pragma":
            self.pragmas.append(Pragma(directive.source, directive.lineno, text))
            return True
        if directive.value == "error":
            self.on_error(directive.source, directive.lineno, f"#error {text}")
            return True
        if directive.value == "warning":
            return True
        self.on_error(directive.source, directive.lineno, f"unknown directive #{directive.value}")
        return True


def preprocess(path: Path, include_dirs: list[str] = (), defines: list[str] = (),
               deadline: Deadline | None = None) -> Preprocessed:
    """Preprocess ``path``; raise :class:`PreprocessError` on the first error, a
    :class:`~genomz.gen.tree.GenError` on a limit passed. ``defines`` are ``NAME`` or
    ``NAME=VALUE`` as on cpp's command line."""
    pp = _Genom3Preprocessor([str(d) for d in include_dirs], deadline or Deadline())
    pp.define(f"__GENOM__ {GENOM_VERSION}")
    for d in defines:
        name, _, value = d.partition("=")
        pp.define(f"{name} {value or '1'}")
    source = str(path)
    text = _read(source)
    pp.total.add(text, source, 0)
    pp.parse(text, source)
    lines, origins = _lines_of(pp)
    if pp.errors:
        raise pp.errors[0]
    return Preprocessed("\n".join(lines), origins, pp.pragmas, pp.missing)


def _read(path: str) -> str:
    try:
        return limits.read_source(path, (path, 0))
    except OSError as e:
        raise PreprocessError(path, 0, f"cannot read: {e.strerror or e}") from None


def _lines_of(pp: _Genom3Preprocessor) -> tuple[list[str], list[tuple[str, int]]]:
    """The token stream cut into lines, each line with its origin (file, line): a token from
    another line than the current one starts a new line, so that positions map back. Each
    token is checked (:class:`_TokenChecks`) before it is kept."""
    lines: list[str] = []
    origins: list[tuple[str, int]] = []
    current: list[str] = []
    origin: tuple[str, int] | None = None
    checks = _TokenChecks(pp.deadline)
    while (tok := pp.token()) is not None:
        if "\n" in tok.value and tok.type in pp.t_WS:
            continue
        where = (tok.source or "<input>", tok.lineno)
        checks.check(tok.type, tok.value, where)
        if where != origin:
            if current:
                lines.append("".join(current))
                origins.append(origin)
            current, origin = [], where
        current.append(tok.value.replace("\n", " "))
    if current:
        lines.append("".join(current))
        origins.append(origin)
    return lines, origins


_OPENERS = frozenset("[{<")
"""The brackets whose nesting is bounded: what is inside them nests in the parse tree (a
parenthesis costs nothing: the parser keeps none)."""
_CLOSERS = {"]": "[", "}": "{", ">": "<"}
_OPERATORS = {"+": 1, "-": 1, "*": 1, "/": 1, "%": 1, "|": 1, "^": 1, "&": 1, "~": 1, "<<": 1, ">>": 1,
              "--": 2, "++": 2}
"""The operators of constant expressions, and how many each token is."""
_EXPRESSION_ENDS = frozenset({";", ",", "{", "}", "=", ":"})
_DECLARATION_KEYWORDS = frozenset({"struct", "union", "enum", "typedef", "const", "native", "exception", "module",
                                   "component", "interface", "attribute", "function", "activity"})
_LITERAL_LIMITS = {"CPP_STRING": ("string literal", limits.MAX_STRING_CHARS),
                   "CPP_CHAR": ("character literal", limits.MAX_STRING_CHARS),
                   "CPP_INTEGER": ("numeric literal", limits.MAX_NUMBER_CHARS),
                   "CPP_FLOAT": ("numeric literal", limits.MAX_NUMBER_CHARS),
                   "CPP_ID": ("name", limits.MAX_NAME_CHARS)}
"""The tokens whose size is bounded: what they are, their largest size (characters)."""


class _TokenChecks:
    """The bounds on the tokens handed to the parser: each literal's size, the brackets open,
    the operators of the current expression, the declarations, the text's size, the deadline."""

    def __init__(self, deadline: Deadline):
        self.deadline = deadline
        self.open: list[str] = []
        self.operators = self.declarations = self.chars = self.tokens = 0

    def check(self, kind: str, value: str, where: tuple[str, int]) -> None:
        self.chars += len(value)
        if self.chars > limits.MAX_TEXT_CHARS:
            raise limit_error(*where, f"the preprocessed text exceeds {limits.MAX_TEXT_CHARS} characters (the limit)")
        self.tokens += 1
        if self.tokens % 1024 == 0:
            self.deadline.check(*where)
        bounded = _LITERAL_LIMITS.get(kind)
        if bounded is not None and len(value) > bounded[1]:
            what, limit = bounded
            raise limit_error(*where, f"{what} of {len(value)} characters: longer than {limit} (the limit)")
        if kind == "CPP_ID" and value in _DECLARATION_KEYWORDS:
            self.declarations += 1
            if self.declarations > limits.MAX_DECLARATIONS:
                raise limit_error(*where, f"more than {limits.MAX_DECLARATIONS} declarations (the limit)")
        self._nesting(value, where)

    def _nesting(self, value: str, where: tuple[str, int]) -> None:
        if value == ">>" and self.open[-2:] == ["<", "<"]:
            del self.open[-2:]  # sequence<sequence<long>>
            return
        if value in _EXPRESSION_ENDS:
            self.operators = 0
        elif value in _OPERATORS:
            self.operators += _OPERATORS[value]
            if self.operators > limits.MAX_OPERATORS:
                raise limit_error(*where, f"more than {limits.MAX_OPERATORS} operators in one expression (the limit)")
        if value in _OPENERS:
            self.open.append(value)
            if len(self.open) > limits.MAX_NESTING:
                raise limit_error(*where, f"brackets nested deeper than {limits.MAX_NESTING} (the limit)")
        elif value in _CLOSERS and _CLOSERS[value] in self.open:
            while self.open.pop() != _CLOSERS[value]:
                pass
