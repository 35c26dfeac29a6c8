"""``genomz pub``: a temporary writer the in port is connected to while pub runs, and the in
port connected back to its source when pub stops; against real components in other processes
(the probe, and H2bis's locomotion on the real twin for the watchdog)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

import genomz
from genomz.procs import stop_processes
from tests.genomz.cli.cli_support import genomz_cmd
from tests.support import PROBE, ROOT, hosted, unique_ns, wait_for

NS = unique_ns("test_pub")


@pytest.fixture(scope="module")
def probe():
    """The probe, its in port In reading its own out port Out (a source to come back to)."""
    with hosted(PROBE, "probe", NS) as (client, proxy, proc):
        proxy.connect_port(local="In", remote="probe/Out")
        proxy.Write(x=1.0)
        assert wait_for(lambda: proxy.Read()["x"] == 1.0)
        yield proxy


def start_pub(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "genomz.cli", "pub", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def end(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout_s: float = 30) -> tuple[int, str, str]:
    """Send ``sig`` to a pub started here; its exit code and outputs."""
    proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    finally:
        stop_processes([proc], [(signal.SIGINT, 5.0), (signal.SIGKILL, 5.0)])
    return proc.returncode, out, err


def source_of(proxy: genomz.ComponentProxy, port: str, remote: str) -> str | None:
    """Where ``port`` read, learnt by connecting it to ``remote`` (connect_port says the previous one)."""
    return proxy.connect_port(local=port, remote=remote)["previous"]


def test_pub_feeds_the_in_port_while_it_runs_then_connects_it_back_to_its_source(probe):
    pub = start_pub("probe/In", "7.5", "--rate", "20", "--ns", NS)
    try:
        assert wait_for(lambda: probe.Read()["x"] == 7.5, 20), pub.stderr.read() if pub.poll() is not None else ""
        probe.Write(x=2.0)  # its source writes: nobody listens to it now
        with genomz.connect(NS) as g:
            assert wait_for(lambda: f"pub-{pub.pid}" in g.components(), 10)  # a writer of its own, alive
            iface = g.interface(f"pub-{pub.pid}")
            assert [(p["name"], p["direction"], p["type"]) for p in iface.raw["ports"]] == [("In", "out", "float")]
        assert probe.Read()["x"] == 7.5
    finally:
        code, out, err = end(pub)
    assert code == 0, err
    assert out.startswith("published ") and out.strip().endswith("on probe/In; connected back to probe/Out")
    probe.Write(x=3.0)
    assert wait_for(lambda: probe.Read()["x"] == 3.0)  # it follows its source again
    assert source_of(probe, "In", "probe/Out") == "probe/Out"


def test_pub_ends_on_sigterm_and_count_and_says_it_in_json(probe):
    pub = start_pub("probe/In", "4.25", "--ns", NS)
    try:
        assert wait_for(lambda: probe.Read()["x"] == 4.25, 20)
    finally:
        code, _, err = end(pub, signal.SIGTERM)
    assert code == 0, err
    assert source_of(probe, "In", "probe/Out") == "probe/Out"
    r = genomz_cmd("pub", "probe/In", "5.5", "--count", "3", "--rate", "50", "--json", "--ns", NS)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["published"] == 3 and report["source"] == "probe/Out" and report["reconnected"] is True
    assert report["port"] == "probe/In" and report["writer"].startswith("pub-") and r.stderr == ""
    assert source_of(probe, "In", "probe/Out") == "probe/Out"


def test_a_killed_pub_gives_the_in_port_back_to_its_source(probe):
    """SIGKILL leaves pub no time to connect the port back: the host sees pub's writer token go
    and connects the port back itself."""
    pub = start_pub("probe/In", "8.5", "--rate", "20", "--ns", NS)
    try:
        assert wait_for(lambda: probe.Read()["x"] == 8.5, 20), pub.stderr.read() if pub.poll() is not None else ""
    finally:
        end(pub, signal.SIGKILL)
    assert pub.returncode == -signal.SIGKILL
    probe.Write(x=9.0)
    assert wait_for(lambda: probe.Read()["x"] == 9.0, 15)  # it follows its source again
    assert source_of(probe, "In", "probe/Out") == "probe/Out"


def test_a_killed_pub_leaves_a_port_without_source_reading_nowhere_with_the_last_value():
    with hosted(PROBE, "probe", unique_ns("test_pub_nowhere")) as (client, proxy, proc):
        pub = start_pub("probe/In", "2.5", "--rate", "20", "--ns", client.ns)
        try:
            assert wait_for(lambda: proxy.Read()["x"] == 2.5, 20)
        finally:
            end(pub, signal.SIGKILL)
        said = line_with(proc, "went away", 15)  # the component says it
        assert said.strip() == f"[probe] in port In: its writer pub-{pub.pid}/In went away; reading nowhere again"
        assert proxy.Read()["x"] == 2.5  # what it read last
        assert source_of(proxy, "In", "probe/Out") is None  # no longer the dead writer


def line_with(proc: subprocess.Popen, text: str, timeout_s: float) -> str:
    """The first line of ``proc``'s output holding ``text`` (empty if none within ``timeout_s``)."""
    found: list[str] = []

    def read() -> None:
        for line in proc.stdout:
            if text in line:
                found.append(line)
                return
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout_s)
    return found[0] if found else ""


@pytest.mark.parametrize("args, message", [
    (["probe/In", "fast"], "value: expected a number, got a string ('fast')"),
    (["probe/Out", "1.0"], "probe/Out is an out port: pub writes in ports (in ports of probe: In)"),
    (["probe/Inn", "1.0"], "probe has no port 'Inn'; did you mean In?"),
    (["probe/In", "1.0", "--rate", "0"], "expected a positive rate in Hz, got '0'"),
])
def test_a_bad_value_or_port_is_refused_before_anything_is_sent(probe, args, message):
    probe.Write(x=6.0)
    assert wait_for(lambda: probe.Read()["x"] == 6.0)
    r = genomz_cmd("pub", *args, "--ns", NS)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert r.stdout == ""
    assert source_of(probe, "In", "probe/Out") == "probe/Out" and probe.Read()["x"] == 6.0
    j = genomz_cmd("pub", *args, "--ns", NS, "--json")
    assert j.returncode == 2 and j.stdout == ""
    assert message in json.loads(j.stderr)["error"] and json.loads(j.stderr)["verb"] == "pub"


def test_a_struct_value_is_checked_field_by_field_against_the_port_schema(tmp_path: Path):
    """name=value pairs or JSON for a struct port; the field at fault is named (echo's In: {x, n})."""
    ns = unique_ns("test_pub_struct")
    with hosted("tests/fixtures/components/port_echo.py", "echo", ns) as (_, echo, _proc):
        bad = genomz_cmd("pub", "echo/In", "x=1.5", "n=two", "--ns", ns)
        assert bad.returncode == 2 and "field 'n': expected an integer, got a string ('two')" in bad.stderr
        unknown = genomz_cmd("pub", "echo/In", '{"x": 1.5, "m": 2}', "--ns", ns)
        assert unknown.returncode == 2 and "field 'm': unknown field (known: x, n)" in unknown.stderr
        assert echo.GetCounts() == {"echoed": 0, "bad": 0}
        ok = genomz_cmd("pub", "echo/In", "x=1.5", "n=2", "--count", "2", "--rate", "20", "--ns", ns)
        assert ok.returncode == 0, ok.stderr
        assert "published 2 samples on echo/In; no source before: it keeps the last value" in ok.stdout
        assert wait_for(lambda: echo.GetCounts()["echoed"] == 2) and echo.GetCounts()["bad"] == 0
        assert echo.port("Out").read().value == {"x": 1.5, "n": 2}


@pytest.fixture(scope="module")
def h2bis(tmp_path_factory):
    """deploy/components.toml launched (the twin, locomotion, arm, force, supervisor), in lockstep
    paced at real time: pub is no lockstep participant, and 50 Hz of wall time must stay fresher
    than locomotion's 50 ms watchdog in simulated time, which an unpaced clock running over 2.5
    times real time (an idle machine) would not be."""
    ns = unique_ns("test_pub_h2bis")
    launcher = subprocess.Popen([sys.executable, "-m", "genomz.cli", "launch", "deploy/components.toml",
                                 "--run-dir", str(tmp_path_factory.mktemp("h2bis") / "run"),
                                 "--set", f"namespace={ns}", "--set", "clock.pace=1"],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client = genomz.connect(ns)
    try:
        try:
            locomotion = client.component("locomotion", timeout=120)
        except genomz.NoAnswer:
            stop_processes([launcher], [(signal.SIGINT, 30.0), (signal.SIGKILL, 5.0)])
            raise AssertionError(f"the deployment did not come up:\n{launcher.stdout.read()}") from None
        yield ns, client, locomotion
    finally:
        client.close()
        stop_processes([launcher], [(signal.SIGINT, 60.0), (signal.SIGKILL, 5.0)])
        launcher.stdout.close()


def test_pub_on_speed_cmd_moves_the_platform_and_the_watchdog_stops_it_when_pub_ends(h2bis):
    ns, client, locomotion = h2bis
    truth = client.component("twin").port("truth")
    odometry = locomotion.port("odometry")
    assert wait_for(lambda: truth.read() is not None and odometry.read() is not None, 30)
    start_x_m = truth.read().value["base"][0]
    pub = start_pub("locomotion/speed_cmd", '{"v_mps": 0.2, "omega_radps": 0, "stamp_s": 0}', "--rate", "50",
                    "--ns", ns)
    try:
        assert wait_for(lambda: odometry.read().value["v_mps"] > 0.15, 60), "the platform did not start"
        assert wait_for(lambda: truth.read().value["base"][0] - start_x_m > 0.2, 60), "the base did not move"
    finally:
        code, out, err = end(pub)
    assert code == 0, err
    assert out.strip().endswith("on locomotion/speed_cmd; connected back to supervisor/speed_cmd"), out
    assert wait_for(lambda: odometry.read().value["v_mps"] == 0.0, 10), "the watchdog did not stop it"
    stopped_x_m = truth.read().value["base"][0]
    seq = truth.read().seq
    assert wait_for(lambda: truth.read().seq > seq + 100, 30)  # half a second of simulated time later
    assert abs(truth.read().value["base"][0] - stopped_x_m) < 0.005
    assert source_of(locomotion, "speed_cmd", "supervisor/speed_cmd") == "supervisor/speed_cmd"


SECURED = """
namespace = "{ns}"
[zenoh]
router = true
component_user = "robot"
[zenoh.users]
robot = "robot-secret"
operator = "operator-secret"
viewer = "viewer-secret"
[zenoh.acl]
operator = ["read", "call", "write"]
viewer = ["read"]
[component.probe]
spec = "{probe}"
"""


def test_under_an_acl_pub_needs_the_call_right_and_says_so(tmp_path):
    ns = unique_ns("test_pub_acl")
    (tmp_path / "secured.toml").write_text(SECURED.format(ns=ns, probe=PROBE))
    run_dir = tmp_path / "run"
    launcher = subprocess.Popen([sys.executable, "-m", "genomz.cli", "launch", str(tmp_path / "secured.toml"),
                                 "--run-dir", str(run_dir)], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
    try:
        assert wait_for(lambda: (run_dir / "zenoh.json").exists(), 60)
        endpoint = json.loads((run_dir / "zenoh.json").read_text())["router"]

        def env(user: str) -> dict:
            return dict(os.environ, GENOMZ_ZENOH_CONNECT=endpoint, GENOMZ_NS=ns, GENOMZ_ZENOH_USER=user,
                        GENOMZ_ZENOH_PASSWORD=f"{user}-secret")

        def as_user(user: str, *args: str) -> subprocess.CompletedProcess:
            return subprocess.run([sys.executable, "-m", "genomz.cli", *args], cwd=ROOT, env=env(user),
                                  capture_output=True, text=True, timeout=60)

        assert wait_for(lambda: as_user("operator", "list").returncode == 0, 60)
        denied = as_user("viewer", "pub", "probe/In", "1.5", "--count", "3")
        assert denied.returncode == 3, denied.stderr
        assert (f"genomz pub: connect probe/In to pub's writer: component 'probe' in namespace '{ns}' is alive "
                f"but did not answer connect_port (access denied?)") in denied.stderr
        assert "Traceback" not in denied.stderr
        denied_json = as_user("viewer", "pub", "probe/In", "1.5", "--json")
        assert denied_json.returncode == 3 and "access denied?" in json.loads(denied_json.stderr)["error"]
        pub = subprocess.Popen([sys.executable, "-m", "genomz.cli", "pub", "probe/In", "2.5", "--rate", "20"],
                               cwd=ROOT, env=env("operator"), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert wait_for(lambda: "x: 2.5" in as_user("operator", "call", "probe.Read").stdout, 30)
        finally:
            code, _, err = end(pub)
        assert code == 0, err
    finally:
        stop_processes([launcher], [(signal.SIGINT, 30.0), (signal.SIGKILL, 5.0)])
        launcher.stdout.close()
