"""``genomz new``, followed as docs/architecture.md's "Add a component" says, in a project folder of
its own: scaffold, host it with ``genomz run``, call its service, read its port, run the test it
wrote, check a deployment made of the lines it printed. The commands are the installed
``genomz`` script, run from the project folder, as a user types them."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import genomz
from tests.support import ROOT, stop_host, unique_ns

GENOMZ = str(Path(sys.executable).with_name("genomz"))
"""The console script, as typed: it does not put the current folder on ``sys.path``."""
NAME = "thing"
WRITTEN = ["codels/__init__.py", "codels/thing/__init__.py", "codels/thing/codels.py", "components/__init__.py",
           "components/thing.py", "tests/components/test_thing.py"]
GENERATED_TEST_TIMEOUT_S = 240.0


def genomz_in(project: Path, *args: str, timeout_s: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([GENOMZ, *args], cwd=project, capture_output=True, text=True, timeout=timeout_s)


def files_under(folder: Path) -> dict[str, str]:
    return {p.relative_to(folder).as_posix(): p.read_text() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    """A project folder after `genomz new thing --json`, and what it printed."""
    folder = tmp_path_factory.mktemp("project")
    done = genomz_in(folder, "new", NAME, "--json")
    assert done.returncode == 0, done.stderr
    folder.joinpath("new.json").write_text(done.stdout)
    return folder


def printed(project: Path) -> dict:
    return json.loads(project.joinpath("new.json").read_text())


def test_new_writes_the_declaration_its_codels_and_a_test(project):
    assert sorted(printed(project)["wrote"]) == WRITTEN
    assert all((project / p).is_file() for p in WRITTEN)
    declaration = (project / "components/thing.py").read_text()
    assert "from codels.thing import codels as c" in declaration and 'name="thing"' in declaration


def test_the_scaffold_is_hosted_called_and_read_as_the_doc_says(project):
    ns = unique_ns("new")
    host = subprocess.Popen([GENOMZ, "run", "components/thing.py", "--ns", ns], cwd=project,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client = genomz.connect(ns=ns)
    try:
        try:
            client.component(NAME, timeout=30)
        except genomz.NoAnswer:
            stop_host(host, None, NAME)
            pytest.fail(f"genomz run components/thing.py did not come up: {host.stdout.read()}")
        called = genomz_in(project, "call", "thing.GotoPosition", "position=1.0", "--ns", ns)
        assert (called.returncode, called.stdout.strip()) == (0, "position: 1.0"), called.stderr
        echoed = genomz_in(project, "echo", "thing/state", "--once", "--json", "--ns", ns)
        assert echoed.returncode == 0, echoed.stderr
        assert json.loads(echoed.stdout) == {"position": 1.0}
    finally:
        stop_host(host, client, NAME)
        client.close()
        host.stdout.close()


def test_the_test_it_wrote_passes(project):
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "tests/components/test_thing.py"],
                          cwd=project, capture_output=True, text=True, timeout=GENERATED_TEST_TIMEOUT_S)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "2 passed" in done.stdout


@pytest.fixture(scope="module")
def deployment(project) -> str:
    """``deploy/mine.toml``: the lines `genomz new` printed, as they are."""
    (project / "deploy").mkdir()
    (project / "deploy/mine.toml").write_text(printed(project)["deployment"])
    return "deploy/mine.toml"


def test_a_deployment_made_of_the_printed_lines_checks(project, deployment):
    lines = printed(project)["deployment"]
    assert '[component.thing]\nspec = "components/thing.py"' in lines and 'components = ["thing"]' in lines
    done = genomz_in(project, "check", deployment)
    assert done.returncode == 0, done.stderr
    assert "processes thing[thing]" in done.stdout


def test_the_deployment_launches_the_component(project, deployment):
    ns = unique_ns("new")
    launch = subprocess.Popen([GENOMZ, "launch", deployment, "--ns", ns, "--run-dir", str(project / "run")],
                              cwd=project, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client = genomz.connect(ns=ns)
    try:
        assert client.component(NAME, timeout=60).GetPosition() == {"position": 0.0}
    finally:
        client.close()
        launch.send_signal(signal.SIGINT)  # how a user stops it: Ctrl-C
        output = launch.communicate(timeout=60)[0]
    assert launch.returncode == 130, output


def test_the_text_output_ends_with_the_deployment_lines(tmp_path):
    done = genomz_in(tmp_path, "new", "other")
    assert done.returncode == 0, done.stderr
    assert done.stdout.endswith(json.loads(genomz_in(tmp_path, "new", "other2", "--json").stdout)["deployment"]
                                .replace("other2", "other"))
    assert "genomz run components/other.py" in done.stdout


def test_an_existing_name_is_refused_and_nothing_is_written(project):
    before = files_under(project)
    done = genomz_in(project, "new", NAME)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "genomz new: components/thing.py exists: choose another name (nothing was written)"]
    assert files_under(project) == before


def test_a_file_in_the_way_refuses_the_whole_scaffold(tmp_path):
    (tmp_path / "tests/components").mkdir(parents=True)
    (tmp_path / "tests/components/test_mine.py").write_text("# mine\n")
    done = genomz_in(tmp_path, "new", "mine", "--json")
    assert done.returncode == 2
    assert json.loads(done.stderr) == {"verb": "new", "error": "tests/components/test_mine.py exists: choose another "
                                                               "name (nothing was written)"}
    assert files_under(tmp_path) == {"tests/components/test_mine.py": "# mine\n"}


@pytest.mark.parametrize("name", ["9lives", "my-comp", "a.b", "class", "x" * 65, ""])
def test_a_name_that_is_not_an_identifier_is_refused(tmp_path, name):
    done = genomz_in(tmp_path, "new", name, "--dir", str(tmp_path))
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and "is not a component name" in done.stderr
    assert not any(tmp_path.iterdir())


def test_dir_names_the_project_folder(tmp_path):
    done = subprocess.run([GENOMZ, "new", "elsewhere", "--dir", str(tmp_path)], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "components/elsewhere.py").is_file() and not (ROOT / "components/elsewhere.py").exists()
    missing = genomz_in(tmp_path, "new", "x", "--dir", str(tmp_path / "nope"))
    assert (missing.returncode, missing.stderr.strip()) == (2, f"genomz new: --dir {tmp_path / 'nope'}: no such folder")
