"""The ``genomz`` command as a package: how verbs are declared, and how its modules depend on
each other."""

from __future__ import annotations

import ast
import subprocess
import sys
import types
from pathlib import Path

from genomz import cli
from tests.support import ROOT

PACKAGE = ROOT / "genomz" / "cli"
MAX_LINES = 600


def imported_modules(path: Path) -> set[str]:
    """Every module ``path`` imports, at the top or inside a function; ``from genomz.cli import
    shell`` imports the module genomz.cli.shell, ``from genomz.cli import main`` the package."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            for alias in node.names:
                submodule = f"{node.module}.{alias.name}"
                is_module = node.module == "genomz.cli" and (PACKAGE / f"{alias.name}.py").exists()
                found.add(submodule if is_module else node.module)
    return found


def cli_graph() -> dict[str, set[str]]:
    """genomz.cli.X -> the genomz.cli modules it imports (the package itself is ``genomz.cli``)."""
    graph = {}
    for path in PACKAGE.glob("*.py"):
        name = "genomz.cli" if path.stem == "__init__" else f"genomz.cli.{path.stem}"
        graph[name] = {m for m in imported_modules(path) if m == "genomz.cli" or m.startswith("genomz.cli.")}
    return graph


def test_no_module_of_the_command_imports_another_that_imports_it_back():
    graph = cli_graph()

    def reaches(start: str, target: str, seen: set[str]) -> bool:
        for nxt in graph.get(start, ()):
            if nxt == target or (nxt not in seen and reaches(nxt, target, seen | {nxt})):
                return True
        return False

    assert [m for m in graph if reaches(m, m, {m})] == []
    assert [name for name, deps in graph.items() if "genomz.cli" in deps] == ["genomz.cli.__main__"], \
        "only the entry point imports the package that assembles the verbs"


def test_every_module_of_the_command_is_under_the_size_limit():
    sizes = {p.name: len(p.read_text().splitlines()) for p in PACKAGE.glob("*.py")}
    assert sizes and max(sizes.values()) <= MAX_LINES, sizes


def test_every_verb_comes_from_the_add_verbs_of_one_family_module():
    declared = {}
    for module in cli.VERB_MODULES:
        sub = cli.argparse.ArgumentParser().add_subparsers()
        module.add_verbs(sub)
        for verb, parser in sub.choices.items():
            assert verb not in declared, f"{verb} declared by {declared.get(verb)} and {module.__name__}"
            declared[verb] = module.__name__
            assert callable(parser.get_default("func")), verb
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, cli.argparse._SubParsersAction))
    assert list(sub.choices) == list(declared)
    assert declared["shell"] == "genomz.cli.shell" and declared["launch"] == "genomz.cli.deploy"
    assert declared["replay"] == "genomz.cli.record" and declared["call"] == "genomz.cli.components"


def test_a_verb_module_given_to_the_command_adds_its_verbs(monkeypatch):
    extra = types.ModuleType("extra_verbs_for_test")
    exec("def add_verbs(sub):\n"
         "    p = sub.add_parser('extra')\n"
         "    p.set_defaults(func=lambda args: 42)\n", extra.__dict__)
    monkeypatch.setattr(cli, "VERB_MODULES", [extra])
    args = cli.parse_command(cli.build_parser(), ["extra", "--ns", "elsewhere"])
    assert args.func(args) == 42 and args.ns == "elsewhere"


def test_the_command_starts_without_the_prompt_library_nor_mcap_for_its_own_verbs():
    code = ("import sys; from genomz.cli import build_parser; build_parser(); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'prompt_toolkit', 'genomz'}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "['genomz']"
