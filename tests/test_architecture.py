"""The import rules of docs/architecture.md, read from the sources (nothing here imports them).

Each rule is a test; a failure lists every offence as ``module: imports NAME (rule)``, so that
one run says everything there is to fix. The layer order is read from the doc's Layers table
itself, so that the doc and the check cannot drift apart; the doc's import picture is drawn from
the code by ``python tests/test_architecture.py --picture`` (``--write`` puts it in the doc).
"""

from __future__ import annotations

import argparse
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
ARCHITECTURE = ROOT / "docs" / "architecture.md"
LAYERS_HEADING = "## Layers"
APPLICATION_LAYER = "application"
"""The Layers table's row of the H2bis application: the middleware never imports its packages."""
PICTURE_BEGIN = "<!-- import picture: drawn from the code by `python tests/test_architecture.py --picture` -->"
PICTURE_END = "<!-- end of the import picture -->"
ALLOWED_AGAINST_THE_ORDER: dict[tuple[str, str], str] = {}
"""The imports known to go against the layer order: ``(importer, imported package or module)``
and why. An entry the code no longer needs fails too (remove it)."""
ROBOT_TOOLS = ("h2bis.report", "h2bis.views")
"""The parts of ``h2bis`` above the codels (they draw what the codels compute); the rest of it
is the robot's contract, below everything else of the application."""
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


@dataclass(frozen=True)
class Layer:
    name: str
    paths: tuple[str, ...]
    """Where its modules are, relative to the repository: folders (``genomz/gen/``) and files."""


def _section(text: str, heading: str) -> list[str]:
    """The lines of the ``## `` section titled ``heading``, up to the next such title."""
    lines = text.splitlines()
    if heading not in lines:
        pytest.fail(f"{ARCHITECTURE.relative_to(ROOT)}: no {heading!r} section (the layer order is read from it)",
                    pytrace=False)
    start = lines.index(heading) + 1
    end = next((k for k in range(start, len(lines)) if lines[k].startswith("## ")), len(lines))
    return lines[start:end]


def _cells(row: str) -> list[str]:
    return [cell.strip() for cell in row.strip().strip("|").split("|")]


@cache
def layers() -> tuple[Layer, ...]:
    """The rows of docs/architecture.md's Layers table, in its order: each layer uses only the
    ones before it."""
    return parse_layers(ARCHITECTURE.read_text())


def parse_layers(text: str) -> tuple[Layer, ...]:
    """The Layers table of ``text``. A row's paths are the backquoted folders (``.../``) and
    ``.py`` files of its ``where`` cell (``deploy/*.toml``, not Python, is left out)."""
    rows = [line for line in _section(text, LAYERS_HEADING) if line.startswith("|")]
    header = _cells(rows[0]) if rows else []
    if "layer" not in header or "where" not in header:
        pytest.fail(f"{ARCHITECTURE.relative_to(ROOT)}: the {LAYERS_HEADING!r} section has no table with "
                    f"'layer' and 'where' columns", pytrace=False)
    found = []
    for row in rows[2:]:  # after the header and its |---| line
        cells = _cells(row)
        where = re.findall(r"`([^`]+)`", cells[header.index("where")])
        found.append(Layer(cells[header.index("layer")], tuple(w for w in where if w.endswith(("/", ".py")))))
    return tuple(found)


@cache
def source_trees() -> tuple[str, ...]:
    """The top-level folders the Layers table places modules in (``genomz``, the application's)."""
    return tuple(dict.fromkeys(path.split("/")[0] for layer in layers() for path in layer.paths))


@cache
def application_packages() -> tuple[str, ...]:
    rows = [layer for layer in layers() if layer.name == APPLICATION_LAYER]
    if not rows:
        pytest.fail(f"{ARCHITECTURE.relative_to(ROOT)}: the Layers table has no {APPLICATION_LAYER!r} row",
                    pytrace=False)
    return tuple(dict.fromkeys(path.split("/")[0] for path in rows[0].paths))


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def modules() -> dict[str, Path]:
    """Every module of the source trees, by dotted name."""
    found = {}
    for tree in source_trees():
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
    assert_none(offences(genomz_modules(), application_packages(), "genomz/ never imports the application"))


def test_the_simulated_world_imports_neither_codels_nor_declarations():
    assert_none(offences(genomz_modules("sim"), ("codels", "components"), "sim/ imports nothing of codels/ or components/"))


def test_no_codel_imports_a_declaration():
    assert_none(offences(genomz_modules("codels"), ("components",), "codels/ never imports a declaration"))


def test_the_robot_contract_imports_nothing_else_of_the_application():
    contract = [m for m in genomz_modules("h2bis") if not any(within(m, t) for t in ROBOT_TOOLS)]
    assert_none(offences(contract, ("components", "codels", "sim", *ROBOT_TOOLS),
                         "h2bis/'s contract imports nothing of components/, codels/, sim/, h2bis.report, h2bis.views")
                + offences([m for t in ROBOT_TOOLS for m in genomz_modules(t)], ("components",),
                           "h2bis.report and h2bis.views import no declaration"))


def test_the_runtime_imports_neither_recording_nor_deployment_nor_the_cli():
    assert_none(offences(genomz_modules("genomz.runtime"), ("genomz.record", "genomz.deploy", "genomz.cli", "genomz.shell"),
                         "genomz/runtime imports neither genomz.record, genomz.deploy nor the CLI"))


def test_the_client_needs_no_runtime_module():
    chains = module_level_closure("genomz.client")
    assert_none([f"genomz.client: imports {name} via {chain} (the client needs no runtime module)"
                 for name, chain in sorted(chains.items()) if within(name, "genomz.runtime")]
                + offences(["genomz.client"], ("genomz.runtime",), "the client needs no runtime module"))


def test_the_lockstep_master_and_participant_import_neither_each_other():
    master, participant = "genomz.runtime.lockstep.master", "genomz.runtime.lockstep.participant"
    assert_none(offences([master], (participant,), "the master takes what both share from lockstep.wire")
                + offences([participant], (master,), "a participant takes what both share from lockstep.wire"))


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


def layer_of(module: str) -> int | None:
    """The index in :func:`layers` of the row whose path is the longest prefix of ``module``'s file."""
    path = modules()[module].relative_to(ROOT).as_posix()
    matches = [(len(where), k) for k, layer in enumerate(layers()) for where in layer.paths
               if path == where or (where.endswith("/") and path.startswith(where))]
    return max(matches)[1] if matches else None


def imported_module(name: str) -> str | None:
    """The module of the source trees an import names (``genomz.client`` for ``genomz.client.Client``)."""
    while name and name not in modules():
        name = name.rpartition(".")[0]
    return name or None


@dataclass(frozen=True)
class LayerImport:
    importer: str
    line: int
    imported: str
    importer_layer: int
    imported_layer: int

    @property
    def against_the_order(self) -> bool:
        return self.imported_layer > self.importer_layer

    @property
    def allowance(self) -> tuple[str, str] | None:
        """The entry of :data:`ALLOWED_AGAINST_THE_ORDER` that covers this import, if any."""
        return next((key for key in ALLOWED_AGAINST_THE_ORDER
                     if key[0] == self.importer and within(self.imported, key[1])), None)


@cache
def layer_imports() -> tuple[LayerImport, ...]:
    """Every import from a module of one layer to a module of another, once per line."""
    found = {}
    for module in modules():
        for i in imports_of(module):
            target = imported_module(i.name)
            if target is None:
                continue
            a, b = layer_of(module), layer_of(target)
            if a is not None and b is not None and a != b:
                found[(module, i.line, target)] = LayerImport(module, i.line, target, a, b)
    return tuple(found.values())


def test_every_package_and_module_is_in_a_layer():
    packages = sorted(p.parent.name for p in ROOT.glob("*/__init__.py"))
    found = [f"{name}/: a package in no layer of {ARCHITECTURE.relative_to(ROOT)}'s Layers table "
             f"(add it to a row's where)" for name in packages if name not in source_trees()]
    found += [f"{modules()[m].relative_to(ROOT)}: in no layer of {ARCHITECTURE.relative_to(ROOT)}'s Layers table "
              f"(add it, or its folder, to a row's where)" for m in modules() if layer_of(m) is None]
    assert_none(found)


def test_each_layer_imports_only_the_layers_above_it():
    names = [layer.name for layer in layers()]
    assert_none([f"{i.importer}:{i.line}: imports {i.imported}: layer {names[i.importer_layer]} imports layer "
                 f"{names[i.imported_layer]}, which is below it ({ARCHITECTURE.relative_to(ROOT)}, Layers: each "
                 f"layer uses only the ones above it)"
                 for i in layer_imports() if i.against_the_order and i.allowance is None])


def test_every_allowed_import_against_the_order_still_happens():
    used = {i.allowance for i in layer_imports() if i.against_the_order}
    assert_none([f"{importer}: no longer imports {imported} against the layer order: remove it from "
                 f"ALLOWED_AGAINST_THE_ORDER ({why})"
                 for (importer, imported), why in ALLOWED_AGAINST_THE_ORDER.items()
                 if (importer, imported) not in used])


def _node(name: str) -> str:
    return re.sub(r"\W", "_", name)


def import_picture() -> str:
    """The layer-to-layer import graph the code has, as a mermaid block: ``A --> B``, A imports
    B; a dotted arrow goes against the layer order."""
    names = [layer.name for layer in layers()]
    edges = sorted({(i.importer_layer, i.imported_layer) for i in layer_imports()})
    lines = ["```mermaid", "flowchart TD"]
    lines += [f"    {_node(name)}[{name}]" for name in names]
    lines += [f"    {_node(names[a])} {'-. against the order .->' if b > a else '-->'} {_node(names[b])}"
              for a, b in edges]
    return "\n".join([*lines, "```"])


def documented_picture(text: str) -> str | None:
    """What the doc holds between the picture's markers (None without them)."""
    if PICTURE_BEGIN not in text or PICTURE_END not in text:
        return None
    return text.split(PICTURE_BEGIN, 1)[1].split(PICTURE_END, 1)[0].strip("\n")


def test_the_import_picture_of_the_doc_is_the_codes():
    documented = documented_picture(ARCHITECTURE.read_text())
    regenerate = "python tests/test_architecture.py --picture --write"
    if documented is None:
        pytest.fail(f"{ARCHITECTURE.relative_to(ROOT)}: no import picture between {PICTURE_BEGIN!r} and "
                    f"{PICTURE_END!r}; add the markers and run `{regenerate}`", pytrace=False)
    if documented != import_picture():
        pytest.fail(f"{ARCHITECTURE.relative_to(ROOT)}: the import picture differs from the code's imports; "
                    f"regenerate it: `{regenerate}`", pytrace=False)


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


def test_the_layer_table_is_read_in_the_docs_order_with_its_paths():
    doc = ("# X\n\n## Layers\n\nintro\n\n| layer | where | what |\n|---|---|---|\n"
           "| low | `genomz/model.py`, `genomz/gen/` | a |\n| app | `codels/`, `deploy/*.toml` | b |\n\n## Next\n| no | `x/` | c |\n")
    assert parse_layers(doc) == (Layer("low", ("genomz/model.py", "genomz/gen/")), Layer("app", ("codels/",)))
    names = [layer.name for layer in layers()]
    assert names[0] == "basics" and names[-1] == APPLICATION_LAYER
    assert layer_of("genomz.runtime.host") == names.index("runtime")  # by its folder's prefix
    assert layer_of("genomz.process") == names.index("process")


def test_relative_imports_are_read_as_the_absolute_modules_they_name():
    up = ast.parse("from ..record import tap").body[0]
    here = ast.parse("from . import clock").body[0]
    assert _absolute(up, "genomz.runtime.host") == "genomz.record"
    assert _absolute(here, "genomz.runtime.host") == _absolute(here, "genomz.runtime") == "genomz.runtime"


def write_picture() -> None:
    """Put :func:`import_picture` between the doc's markers."""
    text = ARCHITECTURE.read_text()
    if documented_picture(text) is None:
        raise SystemExit(f"{ARCHITECTURE.relative_to(ROOT)}: no {PICTURE_BEGIN!r} ... {PICTURE_END!r} markers")
    head, rest = text.split(PICTURE_BEGIN, 1)
    tail = rest.split(PICTURE_END, 1)[1]
    ARCHITECTURE.write_text(f"{head}{PICTURE_BEGIN}\n{import_picture()}\n{PICTURE_END}{tail}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="The layer-to-layer import picture of docs/architecture.md.")
    parser.add_argument("--picture", action="store_true", required=True, help="print the picture the code gives")
    parser.add_argument("--write", action="store_true", help="and put it in docs/architecture.md, between its markers")
    if parser.parse_args().write:
        write_picture()
    print(import_picture())
