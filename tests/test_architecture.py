"""The import rules of docs/architecture.md, read from the sources (nothing here imports them).

Each rule is a test; a failure lists every offence as ``module: imports NAME (rule)``, so that
one run says everything there is to fix.
"""

from __future__ import annotations

import ast
import io
import json
import re
import subprocess
import sys
import tokenize
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
APPLICATION = ("components", "codels", "sim")
"""The H2bis application's top-level packages: the middleware never imports them."""
SOURCE_TREES = ("genomz", *APPLICATION)
HEAVY_LIBRARIES = ("mcap", "pybullet", "pinocchio", "matplotlib", "foxglove")
"""What hosting a component must not load: recording, physics, kinematics, plotting, Foxglove."""
MAX_MODULE_LINES = 600
HOSTING_ENTRY_POINTS = ("genomz.runtime.host", "genomz.process")
"""The modules a component's process starts from (the host, and the process entry point)."""
OUTSIDE_POINTER = re.compile(r"DESIGN §|\.\./shared|\b[Ii]ssue\s+#?\d+")
"""What a comment or docstring must not say: the design lives in docs/architecture.md, the
history in commit messages."""


@dataclass(frozen=True)
class Import:
    name: str
    """The module imported, absolute (``from genomz.record import tap`` gives ``genomz.record.tap``)."""
    line: int
    module_level: bool
    """Run when the module is imported (not inside a function)."""


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def modules() -> dict[str, Path]:
    """Every module of the source trees, by dotted name."""
    found = {}
    for tree in SOURCE_TREES:
        for path in sorted((ROOT / tree).rglob("*.py")):
            if ".venv" not in path.parts:
                found[module_name(path)] = path
    return found


def _is_package(name: str) -> bool:
    path = modules().get(name)
    return path is not None and path.name == "__init__.py"


def _absolute(node: ast.ImportFrom, importer: str) -> str:
    if not node.level:
        return node.module or ""
    package = importer if _is_package(importer) else importer.rpartition(".")[0]
    for _ in range(node.level - 1):
        package = package.rpartition(".")[0]
    return f"{package}.{node.module}" if node.module else package


def _function_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            lines.update(range(node.lineno, (node.end_lineno or node.lineno) + 1))
    return lines


@cache
def imports_of(name: str) -> tuple[Import, ...]:
    """What module ``name`` imports, anywhere in it (``if TYPE_CHECKING:`` blocks aside)."""
    tree = ast.parse(modules()[name].read_text(), filename=str(modules()[name]))
    in_functions = _function_lines(tree)
    type_checking = {n for node in ast.walk(tree) if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
                     for child in node.body for n in ast.walk(child)}
    found = []
    for node in ast.walk(tree):
        if node in type_checking:
            continue
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node, name)
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules() else base for a in node.names]
        else:
            continue
        found += [Import(n, node.lineno, node.lineno not in in_functions) for n in names]
    return tuple(found)


def within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def genomz_modules(under: str = "genomz") -> list[str]:
    return [m for m in modules() if within(m, under)]


def offences(importers: list[str], forbidden: tuple[str, ...], rule: str) -> list[str]:
    return [f"{m}:{i.line}: imports {i.name} ({rule})" for m in importers for i in imports_of(m)
            if any(within(i.name, f) for f in forbidden)]


def module_level_closure(start: str) -> dict[str, str]:
    """Every module importing ``start`` loads (with the packages above each), mapped to the
    chain that brings it in: ``{"mcap.writer": "genomz.runtime.host -> genomz.record.tap"}``."""
    chains = {start: start}
    todo = [start]
    while todo:
        current = todo.pop()
        parts = current.split(".")
        brought = [".".join(parts[:k]) for k in range(1, len(parts))]  # its packages run first
        brought += [i.name for i in imports_of(current) if i.module_level] if current in modules() else []
        for name in brought:
            if name not in chains:
                chains[name] = f"{chains[current]} -> {name}"
                if name in modules():
                    todo.append(name)
    return chains


def assert_none(found: list[str]) -> None:
    if found:
        pytest.fail(f"{len(found)} offence(s):\n" + "\n".join(found), pytrace=False)


def test_the_middleware_imports_nothing_of_the_application():
    assert_none(offences(genomz_modules(), APPLICATION, "genomz/ never imports the application"))


def test_the_runtime_imports_neither_recording_nor_deployment_nor_the_cli():
    assert_none(offences(genomz_modules("genomz.runtime"), ("genomz.record", "genomz.deploy", "genomz.cli", "genomz.shell"),
                         "genomz/runtime imports neither genomz.record, genomz.deploy nor the CLI"))


def test_the_client_needs_no_runtime_module():
    chains = module_level_closure("genomz.client")
    assert_none([f"genomz.client: imports {name} via {chain} (the client needs no runtime module)"
                 for name, chain in sorted(chains.items()) if within(name, "genomz.runtime")]
                + offences(["genomz.client"], ("genomz.runtime",), "the client needs no runtime module"))


def test_recording_knows_nothing_of_foxglove_and_foxglove_no_deployment():
    assert_none(offences(genomz_modules("genomz.record"), ("genomz.foxglove", "genomz.deploy", "genomz.cli"),
                         "genomz/record imports neither Foxglove, deployments nor the CLI (foxglove uses record)")
                + offences(genomz_modules("genomz.foxglove"), ("genomz.deploy", "genomz.cli"),
                           "genomz/foxglove imports neither deployments nor the CLI (its callers load them)"))


def test_the_interface_model_imports_only_the_standard_library_and_excerpt():
    found = [f"genomz.interface:{i.line}: imports {i.name} (the interface model is read by the client and "
             f"hosting: the standard library and genomz.excerpt only)"
             for i in imports_of("genomz.interface")
             if i.name.split(".")[0] not in sys.stdlib_module_names and i.name != "genomz.excerpt"]
    assert_none(found)


def test_hosting_imports_no_heavy_library():
    found = []
    for entry in HOSTING_ENTRY_POINTS:
        if entry not in modules():
            found.append(f"{entry}: no such module (the hosting entry points are {', '.join(HOSTING_ENTRY_POINTS)})")
            continue
        found += [f"{entry}: loads {name} via {chain} (hosting loads none of {', '.join(HEAVY_LIBRARIES)})"
                  for name, chain in sorted(module_level_closure(entry).items())
                  if any(within(name, lib) for lib in HEAVY_LIBRARIES)]
    assert_none(found)


def test_no_two_middleware_modules_import_each_other():
    pairs = []
    for a in genomz_modules():
        for i in imports_of(a):
            b = i.name
            if a < b and b in modules() and any(j.name == a for j in imports_of(b)):
                pairs.append(f"{a}:{i.line}: imports {b}, which imports {a} (an import cycle)")
    assert_none(sorted(set(pairs)))


def test_no_middleware_module_is_over_the_line_bound():
    assert_none([f"{m}: {n} lines (a module of genomz/ has at most {MAX_MODULE_LINES})"
                 for m in genomz_modules() if (n := len(modules()[m].read_text().splitlines())) > MAX_MODULE_LINES])


def _docstrings(tree: ast.AST) -> list[tuple[int, str]]:
    """Every string statement: module, class and function docstrings, and attribute docstrings."""
    return [(n.lineno, n.value.value) for n in ast.walk(tree)
            if isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant) and isinstance(n.value.value, str)]


def _comments(text: str) -> list[tuple[int, str]]:
    return [(t.start[0], t.string) for t in tokenize.generate_tokens(io.StringIO(text).readline)
            if t.type == tokenize.COMMENT]


def test_no_comment_points_outside_the_repository():
    found = []
    for name, path in modules().items():
        text = path.read_text()
        for start_line, words in _comments(text) + _docstrings(ast.parse(text)):
            for k, line in enumerate(words.splitlines()):
                if match := OUTSIDE_POINTER.search(line):
                    found.append(f"{path.relative_to(ROOT)}:{start_line + k}: says {match.group(0)!r} "
                                 f"(point to docs/architecture.md, or nowhere)")
    assert_none(found)


DEMO_SPEC = "components/demo.py"
HOSTING_PROBE = """
import json, sys
import genomz.runtime.host
from genomz.runtime.loader import load_component
load_component({spec!r})
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in {heavy!r} and "." not in m)))
"""


def test_hosting_the_demo_loads_no_heavy_library():
    probe = HOSTING_PROBE.format(heavy=set(HEAVY_LIBRARIES), spec=DEMO_SPEC)
    done = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    loaded = json.loads(done.stdout.strip().splitlines()[-1])
    assert_none([f"hosting {DEMO_SPEC}: loaded {name} (hosting loads none of {', '.join(HEAVY_LIBRARIES)})"
                 for name in loaded])


def test_relative_imports_are_read_as_the_absolute_modules_they_name():
    up = ast.parse("from ..record import tap").body[0]
    here = ast.parse("from . import clock").body[0]
    assert _absolute(up, "genomz.runtime.host") == "genomz.record"
    assert _absolute(here, "genomz.runtime.host") == _absolute(here, "genomz.runtime") == "genomz.runtime"
