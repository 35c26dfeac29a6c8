"""Finding a declaration from a spec, and refusing bad specs with one line that says why."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from genomz.model import Component, DeclarationError
from genomz.runtime.loader import describe_load_error, load_component, probe_components
from genomz.excerpt import EXCERPT_CHARS

ROOT = Path(__file__).resolve().parents[3]
GOOD = """
from genomz.model import Component
component = Component(name="tiny")
"""


def spec_file(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_a_file_spec_gives_its_checked_component(tmp_path):
    comp = load_component(str(spec_file(tmp_path, "tiny.py", GOOD)))
    assert isinstance(comp, Component) and comp.name == "tiny"


def test_a_relative_path_is_looked_up_under_base_first(tmp_path):
    spec_file(tmp_path, "tiny.py", GOOD)
    assert load_component("tiny.py", base=tmp_path).name == "tiny"


def test_a_file_of_an_installed_package_imports_as_that_package_module():
    import components.demo
    assert load_component(str(ROOT / "components" / "demo.py")) is components.demo.component
    assert load_component("components.demo") is components.demo.component


def test_a_module_without_component_is_refused(tmp_path):
    with pytest.raises(DeclarationError, match=r"defines no 'component' \(a genomz.model.Component\)"):
        load_component(str(spec_file(tmp_path, "empty.py", "x = 1\n")))


def test_a_declaration_that_fails_its_checks_is_refused(tmp_path):
    bad = GOOD.replace('Component(name="tiny")', 'Component(name="tiny", tasks=[Task("t", period_s=-1.0)])')
    with pytest.raises(DeclarationError):
        load_component(str(spec_file(tmp_path, "bad.py", bad.replace("import Component", "import Component, Task"))))


@pytest.mark.parametrize("spec,message", [
    ("nowhere/ghost.py", "nowhere/ghost.py: no such file, and no module nowhere.ghost"),
    ("no_such_module_for_genomz", "no_such_module_for_genomz: no such module"),
])
def test_a_spec_that_names_nothing_is_refused_naming_it(spec, message, tmp_path):
    with pytest.raises(DeclarationError) as e:
        load_component(spec, base=tmp_path)
    assert str(e.value).startswith(message)


def test_load_errors_are_one_short_line():
    assert describe_load_error("x.py", SystemExit(3)) == "x.py called sys.exit(3) while loading"
    assert describe_load_error("x.py", DeclarationError("x.py: defines no 'component'")).startswith("unknown spec: ")
    line = describe_load_error("x.py", ValueError("v" * 10_000))
    assert line.startswith("cannot load x.py: ValueError: v") and len(line) < 60 + EXCERPT_CHARS
    assert "\n" not in describe_load_error("x.py", RuntimeError("two\nlines"))


def test_probing_reports_the_first_spec_that_cannot_load_and_nothing_when_all_load(tmp_path):
    good = str(spec_file(tmp_path, "tiny.py", GOOD))
    exits = str(spec_file(tmp_path, "exits.py", "import sys\nsys.exit(4)\n"))
    assert probe_components([good], tmp_path) == {}
    assert probe_components([good, exits], tmp_path) == {exits: f"{exits} called sys.exit(4) while loading"}


def test_probing_survives_a_spec_that_ends_its_process(tmp_path):
    spec = str(spec_file(tmp_path, "gone.py", "import os\nos._exit(7)\n"))
    assert probe_components([spec], tmp_path) == {
        spec: f"{spec} ended the process loading it (exit code 7) before it was loaded"}


def test_probing_gives_up_on_a_spec_that_hangs_at_import(tmp_path):
    spec = str(spec_file(tmp_path, "hangs.py", "import time\nwhile True:\n    time.sleep(1)\n"))
    started = time.monotonic()
    refused = probe_components([spec], tmp_path, timeout_s=3.0)
    assert refused == {spec: f"{spec} did not finish loading within 3 s (does it hang at import?)"}
    assert time.monotonic() - started < 60.0


def test_relative_paths_are_looked_up_under_each_base_in_order(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    first.mkdir(), second.mkdir()
    spec_file(second, "tiny.py", GOOD)
    assert load_component("tiny.py", base=[first, second]).name == "tiny"
    assert probe_components(["tiny.py"], [first, second]) == {}
    assert "no such file" in probe_components(["tiny.py"], [first])["tiny.py"]


def test_a_package_file_finds_its_sibling_packages_from_any_folder(tmp_path):
    """``components/demo.py`` imports ``codels.demo``: the folder above its outermost package is
    put on the import path, so that it loads wherever the loader runs and whatever is installed."""
    project = tmp_path / "project"
    for package, module, text in (("decls", "tiny.py", "from tinycodels.codels import NAME\n"
                                    "from genomz.model import Component\ncomponent = Component(name=NAME)\n"),
                                   ("tinycodels", "codels.py", 'NAME = "tiny"\n')):
        (project / package).mkdir(parents=True)
        (project / package / "__init__.py").write_text("")
        (project / package / module).write_text(text)
    script = "import sys; from genomz.runtime.loader import load_component; print(load_component(sys.argv[1]).name)"
    out = subprocess.run([sys.executable, "-c", script, str(project / "decls" / "tiny.py")], cwd=tmp_path,
                         capture_output=True, text=True, timeout=60,
                         env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"PYTHONPATH": str(ROOT)})
    assert (out.returncode, out.stdout.strip()) == (0, "tiny"), out.stderr
