"""genomz launch and check in the namespace the command line gives (--ns, $GENOMZ_NS), not the file's."""

import json
import os
import subprocess
import sys
import tomllib

from mcap.reader import make_reader

import genomz
from genomz.deploy.model import with_namespace
from tests.genomz.deploy.test_launch import FIXTURES, assert_all_gone, start_launch, stop_launch, summary
from tests.support import ROOT, unique_ns, wait_for

DEMO = ROOT / "deploy" / "demo.toml"


def demo_copy(tmp_path) -> tuple[str, str]:
    """deploy/demo.toml in a namespace of its own (no other run uses it): the file, its namespace."""
    file_ns = unique_ns("file_ns")
    path = tmp_path / "demo.toml"
    path.write_text(DEMO.read_text().replace('namespace = "demo"', f'namespace = "{file_ns}"'))
    return str(path), file_ns


def genomz_cli(*args: str, env: dict | None = None, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "genomz.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env=env)


def start(run_dir, *args: str, env: dict | None = None) -> subprocess.Popen:
    """The demo deployment without its mission: it runs until Ctrl-C."""
    return subprocess.Popen([sys.executable, "-m", "genomz.cli", *args, "--run-dir", str(run_dir),
                             "--set", "mission=null"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)


def assert_runs_in(ns: str, file_ns: str, proc: subprocess.Popen, run_dir) -> str:
    """The demo component is alive in ``ns`` and not in the file's namespace; the launch's output."""
    try:
        with genomz.connect(ns=ns) as g, genomz.connect(ns=file_ns) as in_file_ns:
            assert wait_for((run_dir / "status.json").exists, 60)  # all up
            assert wait_for(lambda: "demo" in g.components(timeout_s=0.5), 10)
            assert g.component("demo", timeout=5).call("GetSpeed")["speed"] == 0.5  # its own params
            assert "demo" not in in_file_ns.components(timeout_s=1.0)
    finally:
        out = stop_launch(proc)
    s = summary(run_dir)
    assert s["namespace"] == ns
    assert tomllib.loads((run_dir / "deployment.toml").read_text())["namespace"] == ns  # what genomz merge reads
    assert_all_gone(s)
    return out


def test_launch_runs_every_process_in_the_namespace_given_after_the_verb(tmp_path):
    ns = unique_ns("launch_ns_after")
    demo, file_ns = demo_copy(tmp_path)
    out = assert_runs_in(ns, file_ns, start(tmp_path / "run", "launch", demo, "--ns", ns), tmp_path / "run")
    assert f"namespace {ns} (from --ns)" in out
    plan = json.loads((tmp_path / "run" / "motion.plan.json").read_text())
    assert plan["ns"] == ns


def test_launch_runs_in_the_namespace_given_before_the_verb(tmp_path):
    ns = unique_ns("launch_ns_before")
    demo, file_ns = demo_copy(tmp_path)
    out = assert_runs_in(ns, file_ns, start(tmp_path / "run", "--ns", ns, "launch", demo), tmp_path / "run")
    assert f"namespace {ns} (from --ns)" in out


def test_launch_runs_in_genomz_ns_from_the_environment(tmp_path):
    ns = unique_ns("launch_ns_env")
    demo, file_ns = demo_copy(tmp_path)
    proc = start(tmp_path / "run", "launch", demo, env=dict(os.environ, GENOMZ_NS=ns))
    out = assert_runs_in(ns, file_ns, proc, tmp_path / "run")
    assert f"namespace {ns} (from $GENOMZ_NS)" in out


def test_the_recording_and_the_acl_follow_the_namespace_given(tmp_path):
    """A router with users and an ACL, in the namespace given: its rules name that namespace
    (the operator calls there, the viewer does not), and the recorder records there."""
    ns = unique_ns("launch_ns_acl")
    proc = start_launch(FIXTURES / "secured.toml", tmp_path / "run", "--ns", ns,
                        "--set", 'record={"path": "s.mcap", "mode": "subscriber"}')
    try:
        assert wait_for(lambda: (tmp_path / "run" / "zenoh.json").exists(), 60)
        endpoint = json.loads((tmp_path / "run" / "zenoh.json").read_text())["router"]

        def as_user(user: str, password: str, *args: str) -> subprocess.CompletedProcess:
            env = dict(os.environ, GENOMZ_ZENOH_CONNECT=endpoint, GENOMZ_ZENOH_USER=user,
                       GENOMZ_ZENOH_PASSWORD=password)
            return genomz_cli(*args, env=env)

        assert wait_for(lambda: as_user("operator", "operator-secret", "--ns", ns, "list").returncode == 0, 60)
        ok = as_user("operator", "operator-secret", "--ns", ns, "call", "demo.GetSpeed")
        assert ok.returncode == 0 and "speed: 0.1" in ok.stdout, ok.stdout + ok.stderr
        denied = as_user("viewer", "viewer-secret", "--ns", ns, "call", "demo.GetSpeed")
        assert denied.returncode == 3 and "access denied?" in denied.stderr
        in_file_ns = as_user("operator", "operator-secret", "--ns", "secured", "list")
        assert in_file_ns.returncode != 0
    finally:
        stop_launch(proc)
    assert summary(tmp_path / "run")["namespace"] == ns
    with open(tmp_path / "run" / "s.mcap", "rb") as f:
        topics = {channel.topic for _, channel, _ in make_reader(f).iter_messages()}
    assert f"{ns}/demo/port/Mobile" in topics and all(t.startswith(f"{ns}/") for t in topics), topics


def test_check_says_the_namespace_it_would_use():
    ns = unique_ns("check_ns")
    given = genomz_cli("check", str(DEMO), "--ns", ns)
    assert given.returncode == 0 and f"namespace {ns} (from --ns)," in given.stdout, given.stdout + given.stderr
    from_env = genomz_cli("check", str(DEMO), env=dict(os.environ, GENOMZ_NS=ns))
    assert f"namespace {ns} (from $GENOMZ_NS)," in from_env.stdout
    plain = genomz_cli("check", str(DEMO), env={k: v for k, v in os.environ.items() if k != "GENOMZ_NS"})
    assert "namespace demo, clock" in plain.stdout
    as_json = json.loads(genomz_cli("check", str(DEMO), "--ns", ns, "--json").stdout)
    assert (as_json["namespace"], as_json["namespace_from"]) == (ns, "--ns")


def test_a_namespace_that_is_not_a_name_is_refused_in_one_line():
    out = genomz_cli("launch", str(DEMO), "--ns", "a/b")
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.strip() == "genomz launch: --ns: namespace 'a/b' refused: expected letters, digits, - and _ only"


def test_the_namespace_given_replaces_the_file_s_own_line_or_comes_first_and_nothing_else_changes():
    text = 'namespace = "demo"  # the file\'s\n[mission]\nargs = { namespace = "keep" }\n'
    given = tomllib.loads(with_namespace(text, "elsewhere"))
    assert given == {**tomllib.loads(text), "namespace": "elsewhere"}
    no_line = '[record]\npath = "s.mcap"\n'
    assert tomllib.loads(with_namespace(no_line, "elsewhere")) == {"namespace": "elsewhere", "record": {"path": "s.mcap"}}
