"""A deployment's specs, codels and modules come from its project (the nearest folder at or
above the file holding a pyproject.toml), wherever genomz is started from: the checker, the
launcher, the processes it starts and its report all import them from there."""

import json
import os
import subprocess
import sys
import uuid
from pathlib import Path

from genomz.deploy.model import load
from genomz.deploy.project import project_root
from genomz.deploy.resolve import resolve
from tests.support import ROOT

COMPONENT = '''
from twicer.codels import twice
from genomz.model import Codel, Component, Function

component = Component(name="echo", services=[
    Function("Twice", codel=Codel(twice, reads=["input.x"], writes=["output.y"]),
             inputs={"x": float}, outputs={"y": float})])
'''
CODELS = "def twice(input, output):\n    output.y = 2 * input.x\n"
REPORT = '''
from pathlib import Path

def report(run_dir, deployment, outcome):
    Path(run_dir, "report.txt").write_text(repr(outcome.get("output")))
    return {}
'''


def project(tmp_path: Path) -> Path:
    """A project of its own: its declaration in echoes/, its codels in twicer/, its deployment
    in deploy/, none of them importable from anywhere else (and named unlike the checkout's)."""
    root = tmp_path / "proj"
    for folder, files in {"echoes": {"echo.py": COMPONENT}, "twicer": {"codels.py": CODELS, "report.py": REPORT}}.items():
        (root / folder).mkdir(parents=True)
        (root / folder / "__init__.py").write_text("")
        for name, text in files.items():
            (root / folder / name).write_text(text)
    (root / "pyproject.toml").write_text('[project]\nname = "proj"\nversion = "0"\n')
    (root / "deploy").mkdir()
    (root / "deploy" / "d.toml").write_text(f'''namespace = "proj{uuid.uuid4().hex[:8]}"
[component.echo]
spec = "echoes/echo.py"
[mission]
call = "echo.Twice"
args = {{ x = 2.0 }}
timeout_s = 30
[report]
module = "twicer.report"
''')
    return root


def genomz(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "GENOMZ_PROJECT")}
    env["PYTHONPATH"] = str(ROOT)  # genomz itself, not the project
    return subprocess.run([sys.executable, "-m", "genomz.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120)


def test_the_project_root_is_the_nearest_folder_with_a_pyproject(tmp_path):
    root = project(tmp_path)
    assert project_root(root / "deploy" / "d.toml") == root
    assert load(root / "deploy" / "d.toml").project == root
    assert project_root(ROOT / "tests" / "fixtures" / "deploy" / "demo.toml") == ROOT


def test_check_and_launch_find_the_projects_specs_codels_and_report_from_elsewhere(tmp_path):
    root = project(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    checked = genomz("check", str(root / "deploy" / "d.toml"), cwd=elsewhere)
    assert checked.returncode == 0 and "ok" in checked.stdout, checked.stderr
    run = tmp_path / "run"
    launched = genomz("launch", str(root / "deploy" / "d.toml"), "--run-dir", str(run), "--json", cwd=elsewhere)
    assert launched.returncode == 0, launched.stderr
    assert json.loads(launched.stdout)["mission"]["output"] == {"y": 4.0}
    assert (run / "report.txt").read_text() == "{'y': 4.0}"
    plan = json.loads((run / "main.plan.json").read_text())
    assert plan["components"][0]["spec"] == str(root / "echoes" / "echo.py")


def test_resolving_a_deployment_records_the_file_each_spec_was_found_in(tmp_path, monkeypatch):
    root = project(tmp_path)
    monkeypatch.setattr(sys, "path", list(sys.path))  # resolve puts the project on them: undone after
    for name in ("PYTHONPATH", "GENOMZ_PROJECT"):
        monkeypatch.setenv(name, os.environ.get(name, ""))
    try:
        d = resolve(load(root / "deploy" / "d.toml"))
        assert d.components["echo"].path == root / "echoes" / "echo.py"
        assert d.components["echo"].declaration.name == "echo"
        assert sys.path[0] == str(root) and os.environ["GENOMZ_PROJECT"] == str(root)
    finally:
        for name in [m for m in sys.modules if m.split(".")[0] in ("echoes", "twicer")]:
            del sys.modules[name]
