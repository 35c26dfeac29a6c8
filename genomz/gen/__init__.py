"""Reading GenoM3 specifications (``.gen`` files and their IDL): preprocessing (pcpp),
parsing (lark), genom3's checks, and the mapping onto :mod:`genomz.model`.

:func:`load` reads a file as ``genom3 -n`` does and returns its resolved components; a
:class:`GenError` says why it is refused, with genom3's exit status (1 semantic, 2 syntax).
docs/genom3.md describes the language subset and the mapping.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from genomz.gen.build import RComponent
from genomz.gen.build import build as build_components
from genomz.gen.check import check as check_component
from genomz.gen.limits import Deadline
from genomz.gen.parse import parse as parse_text
from genomz.gen.preprocess import MissingInclude, Pragma, PreprocessError
from genomz.gen.preprocess import preprocess as preprocess_file
from genomz.gen.scope import Scope
from genomz.gen.tree import GenError, Pos

__all__ = ["GenError", "Pos", "Loaded", "load"]


@dataclass
class Loaded:
    components: list[RComponent]
    pragmas: list[Pragma] = field(default_factory=list)
    missing: list[MissingInclude] = field(default_factory=list)
    unresolved: list[str] = field(default_factory=list)

    def main(self) -> RComponent | None:
        """The component of the file (the first one), else its first interface."""
        for kind in ("component", "interface"):
            found = [c for c in self.components if c.kind == kind]
            if found:
                return found[0]
        return None


def load(path: Path | str, include_dirs: Sequence[str] = (), defines: Sequence[str] = (),
         opaque_missing: bool = False) -> Loaded:
    """Read ``path`` as genom3 does; :class:`GenError` when it is refused.

    A missing include is an error naming it, where it is included and the folders searched,
    unless ``opaque_missing``: then what it would have declared becomes opaque. Reading is
    bounded (:mod:`genomz.gen.limits`): a limit passed is a status 2 error naming it."""
    path = Path(path)
    deadline = Deadline()
    try:
        pre = preprocess_file(path, list(include_dirs), list(defines), deadline)
    except RecursionError:
        raise GenError(None, f"{path}: includes nested too deeply (an #include loop?)", 2) from None
    except PreprocessError as e:
        if not e.line:
            raise GenError(None, f"{e.file}: {e.message}", 2) from None
        raise GenError(Pos(e.file, e.line, 1), e.message, 2) from None
    if pre.missing and not opaque_missing:
        m = pre.missing[0]
        raise GenError(Pos(m.file, m.line, 1), f"#include \"{m.name}\": no such file "
                       f"(searched: {', '.join(m.searched) or 'none'}; --opaque-missing makes what it "
                       f"declares opaque)", 2)
    try:
        spec = parse_text(pre, deadline)
        scope = Scope(opaque_missing)
        components = build_components(spec, scope)
        for c in components:
            deadline.check(c.pos.file, c.pos.line)
            check_component(c)
    except RecursionError:
        raise GenError(None, f"{path}: nested too deeply to be read", 2) from None
    return Loaded(components, pre.pragmas, pre.missing, scope.unresolved)
