"""Wiring in deployments: a declaration names no peer, the deployment says who reads whom
(``[connect]`` or a component's ``connections``), the launcher applies it, and an in port
connected to nothing is said (by ``genomz check``, in the component's log, on ``genom_state``)."""

import signal
import subprocess
import sys
from pathlib import Path

import pytest

import genomz
from genomz.deploy.model import load
from genomz.deploy.wiring import file_wiring, unconnected
from genomz.procs import stop_processes
from genomz.runtime.host import ComponentHost
from tests.fixtures.components.probe import component as probe
from tests.support import ROOT, unique_ns, wait_for

FIXTURES = ROOT / "tests" / "fixtures"
WRITER = """\
from genomz.model import Codel, Component, Field, Port, Task


def write(ids, port) -> None:
    port.Out.write(ids.value)


component = Component(name={name!r}, ids={{"value": Field(float, {value!r})}}, ports=[Port.out("Out", float)],
                      tasks=[Task("write", period_s=0.01, cycle=Codel(write, reads=["ids.value"], writes=["port.Out"]))])
"""
"""A component writing its constant ``value`` on ``Out`` every 10 ms."""
WRITERS = {"left": 1.0, "right": 2.0}
DEPLOYMENT = """\
namespace = "{ns}"
[component.probe]
spec = "{fixtures}/components/probe.py"
[component.left]
spec = "left.py"
[component.right]
spec = "right.py"
"""
"""The probe and both writers in one process, wired by what follows."""
WIRED_IN_CONNECT = '[connect]\n"probe/In" = "left/Out"\n'
WIRED_PER_COMPONENT = '[component.probe.connections]\nIn = "right/Out"\n'


def deployment(folder: Path, ns: str, wiring: str) -> Path:
    for name, value in WRITERS.items():
        (folder / f"{name}.py").write_text(WRITER.format(name=name, value=value))
    path = folder / "d.toml"
    path.write_text(DEPLOYMENT.format(ns=ns, fixtures=FIXTURES) + wiring)
    return path


def launched_probe_reads(tmp_path: Path, wiring: str) -> tuple[float | None, str | None]:
    """Launch the deployment wired by ``wiring``: what the probe's in port reads, and from whom
    (its ``genom_state``)."""
    ns = unique_ns("connect")
    path = deployment(tmp_path, ns, wiring)
    proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "launch", str(path), "--run-dir", str(tmp_path / "run")],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with genomz.connect(ns=ns) as g:
            p = g.component("probe", timeout=60)
            assert wait_for(lambda: p.Read()["written"], 30), "the probe's in port read nothing"
            state = p.port("genom_state").read(timeout=10).value
            return p.Read()["x"], next(s["remote"] for s in state["ports"] if s["name"] == "In")
    finally:
        stop_processes([proc], [(signal.SIGINT, 30.0), (signal.SIGKILL, 0.0)])
        proc.stdout.close()


def test_two_deployments_wire_the_same_components_differently_and_the_in_port_follows(tmp_path):
    """The same three specs; deployment A connects probe/In to left/Out in [connect], B to
    right/Out in the probe's connections: the launched probe reads left's value, then right's."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    assert launched_probe_reads(tmp_path / "a", WIRED_IN_CONNECT) == (1.0, "left/Out")
    assert launched_probe_reads(tmp_path / "b", WIRED_PER_COMPONENT) == (2.0, "right/Out")


def test_both_ways_of_wiring_give_the_same_connections(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    in_connect = load(deployment(a, "t", '[connect]\n"probe/In" = "right/Out"\n'))
    per_component = load(deployment(b, "t", WIRED_PER_COMPONENT))
    assert in_connect.components["probe"].connections == per_component.components["probe"].connections \
        == {"In": "right/Out"}
    assert unconnected(in_connect.components) == []


def test_check_warns_of_an_in_port_connected_to_nothing_and_still_accepts_the_file(tmp_path):
    path = deployment(tmp_path, "t", "")
    out = subprocess.run([sys.executable, "-m", "genomz.cli", "check", str(path)], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    line = next(i for i, text in enumerate(path.read_text().splitlines(), 1) if text == "[component.probe]")
    assert out.stderr == (f"genomz check: warning: {path}:{line}: component.probe: in port In is connected to "
                          f"nothing (it reads what connect_port or genomz pub gives it)\n")
    assert out.stdout.startswith(f"{path}: ok")


def test_a_host_logs_each_in_port_it_leaves_unconnected_and_states_what_each_reads():
    ns = unique_ns("unconnected")
    said: list[str] = []
    host = ComponentHost(probe, ns=ns, log=said.append).start()
    try:
        assert said == ["in port In is connected to nothing: it reads nothing until connect_port"]
        with genomz.connect(ns=ns) as g:
            p = g.component("probe", timeout=10)
            assert [s["remote"] for s in p.port("genom_state").read(timeout=10).value["ports"]] == [None]
            p.connect_port(local="In", remote="elsewhere/Out")
            assert wait_for(lambda: [s["remote"] for s in p.port("genom_state").read(timeout=10).value["ports"]]
                            == ["elsewhere/Out"], 10)
    finally:
        host.shutdown()


def test_a_host_refuses_a_connection_for_a_port_it_has_not():
    with pytest.raises(ValueError, match="^probe has no in port 'Out' to connect$"):
        ComponentHost(probe, ns=unique_ns("refused"), connections={"Out": "left/Out"})


def test_the_robots_deployments_wire_it_the_same_and_leave_no_in_port_unconnected():
    """TOML has no include: deploy/blackboard.toml and deploy/components.toml each say the wiring."""
    files = [ROOT / "deploy" / "blackboard.toml", ROOT / "deploy" / "components.toml"]
    assert file_wiring(files[0]) == file_wiring(files[1])
    assert unconnected(load(files[1]).components) == []
