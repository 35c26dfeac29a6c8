"""The runtime stands alone: hosting a component loads no recording, deployment or CLI code, and
none of the heavy libraries of the application."""

import ast
import json
import subprocess
import sys

from tests.support import PROBE, ROOT, unique_ns

HOST_AND_LIST_MODULES = """
import json, sys
from pathlib import Path
from genomz.runtime.host import ComponentHost
from genomz.runtime.loader import load_component

host = ComponentHost(load_component(sys.argv[1], Path(sys.argv[2])), ns=sys.argv[3]).start()
host.shutdown()
print(json.dumps(sorted(sys.modules)))
"""

NOT_LOADED_BY_HOSTING = ("genomz.record", "genomz.deploy", "genomz.cli", "genomz.shell", "genomz.process",
                         "mcap", "pybullet", "pinocchio", "matplotlib")


def test_hosting_a_component_loads_neither_recording_deployment_cli_nor_heavy_libraries():
    r = subprocess.run([sys.executable, "-c", HOST_AND_LIST_MODULES, PROBE, str(ROOT), unique_ns("alone")],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    loaded = json.loads(r.stdout.splitlines()[-1])
    assert "genomz.runtime.host" in loaded
    assert [m for m in loaded if m.split(".")[0] in NOT_LOADED_BY_HOSTING
            or any(m == p or m.startswith(p + ".") for p in NOT_LOADED_BY_HOSTING)] == []


RUNTIME = ROOT / "genomz" / "runtime"
OUTSIDE_THE_RUNTIME = ("genomz.record", "genomz.deploy", "genomz.cli", "genomz.shell", "genomz.process")


def imported_modules(path) -> set[str]:
    """Every module ``path`` imports, at the top or inside a function, by absolute name."""
    tree = ast.parse(path.read_text(), str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_no_runtime_module_imports_recording_deployment_the_cli_or_the_process_entry_point():
    reaching_out = {path.name: sorted(m for m in imported_modules(path)
                                      if any(m == o or m.startswith(o + ".") for o in OUTSIDE_THE_RUNTIME))
                    for path in RUNTIME.glob("*.py")}
    assert {name: mods for name, mods in reaching_out.items() if mods} == {}


def test_no_runtime_module_is_over_600_lines():
    sizes = {path.name: len(path.read_text().splitlines()) for path in RUNTIME.glob("*.py")}
    assert {name: n for name, n in sizes.items() if n > 600} == {}


def test_the_client_loads_no_runtime_module():
    r = subprocess.run([sys.executable, "-c", "import json, sys, genomz.client; print(json.dumps(sorted(sys.modules)))"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert [m for m in json.loads(r.stdout) if m.startswith("genomz.runtime")] == []
