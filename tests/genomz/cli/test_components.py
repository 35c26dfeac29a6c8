"""The genomz verbs, each run as a subprocess against a demo component hosted in another
process (``genomz run``): output and exit code, every error case included."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time

import pytest

import genomz
from genomz.cli.console import EXIT_STOPPED
from tests.genomz.cli.cli_support import genomz_cmd
from tests.genomz.cli.pty_terminal import Terminal
from tests.support import ROOT, unique_ns

NS = unique_ns("test_cli")
NOBODY = unique_ns("test_cli_nobody")


def run(*args: str) -> subprocess.CompletedProcess:
    """``genomz VERB ... --ns NS``."""
    return genomz_cmd(*args, "--ns", NS)


# -- list -----------------------------------------------------------------------------------

def test_list_shows_services_with_kind_and_inputs_and_ports(demo):
    r = run("list")
    assert r.returncode == 0, r.stderr
    lines = [" ".join(line.split()) for line in r.stdout.splitlines()]
    assert lines[0].startswith("demo A point moving on a line")
    assert "SetSpeed attribute speed: float" in lines
    assert "GotoPosition activity position: float" in lines
    assert "Stop function" in lines
    assert "connect_port function local: str, remote: str" in lines
    assert "Mobile out {position: float, speed: float}" in lines
    assert any(line.startswith("genom_state out {digest: str") for line in lines)


def test_list_json_is_the_interfaces(demo):
    r = run("list", "--json")
    assert r.returncode == 0
    (iface,) = json.loads(r.stdout)
    assert iface["name"] == "demo" and iface["digest"] == demo.interface.digest


def test_ns_is_read_anywhere_on_the_line_and_from_the_environment(demo):
    assert genomz_cmd("--ns", NS, "list").returncode == 0
    assert genomz_cmd("call", "--ns", NS, "demo.GetSpeed").returncode == 0
    env = dict(os.environ, GENOMZ_NS=NS)
    assert "GotoPosition" in genomz_cmd("list", env=env).stdout


def test_list_of_an_empty_namespace_says_nothing_answered():
    r = genomz_cmd("list", "--ns", NOBODY, "--timeout", "0.3")
    assert r.returncode == 3 and r.stdout == ""
    assert "no live component in namespace" in r.stderr and "not running, or access denied" in r.stderr


# -- doc ------------------------------------------------------------------------------------

def test_doc_of_an_activity_has_inputs_outputs_throws_interrupts_and_task(demo):
    r = run("doc", "demo.GotoPosition")
    assert r.returncode == 0, r.stderr
    out = " ".join(r.stdout.split())
    assert out.startswith("demo.GotoPosition activity in task motion (period 0.01 s) Move to an absolute position.")
    assert "usage: demo.GotoPosition position=<float>" in out
    assert "inputs: position: float (required) goal, m" in out
    assert "outputs: position: float position reached, m" in out
    assert "throws: demo::out_of_range {position: float} positions are limited to [-10, 10] m" in out
    assert "interrupts: GotoPosition, MoveDistance" in out


def test_doc_of_an_attribute(demo):
    out = " ".join(run("doc", "demo.SetSpeed").stdout.split())
    assert out.startswith("demo.SetSpeed attribute Set the speed of motions, in (0, 1] m/s.")
    assert "usage: demo.SetSpeed speed=<float>" in out
    assert "inputs: speed: float (required) speed of motions, m/s" in out
    assert "outputs: none" in out and "demo::bad_speed {speed: float} speed must be in (0, 1] m/s" in out


def test_doc_of_a_component_lists_tasks_services_ports_exceptions(demo):
    r = run("doc", "demo")
    assert r.returncode == 0
    out = " ".join(r.stdout.split())
    for part in ("demo 0.1.0 A point moving", "tasks: motion period 0.01 s moves the point",
                 "GotoPosition activity Move to an absolute position.",
                 "Mobile out {position: float, speed: float} the point's position and signed speed",
                 "demo::out_of_range {position: float} positions are limited"):
        assert part in out


def test_doc_of_an_unknown_service_is_a_usage_error(demo):
    r = run("doc", "demo.GotoPositon")
    assert r.returncode == 2 and r.stdout == ""
    assert "demo has no service 'GotoPositon'; did you mean GotoPosition?" in r.stderr


# -- call -----------------------------------------------------------------------------------

def test_call_attributes_set_then_get(still):
    r = run("call", "demo.SetSpeed", "speed=0.5")
    assert (r.returncode, r.stdout, r.stderr) == (0, "done\n", "")
    r = run("call", "demo.GetSpeed")
    assert (r.returncode, r.stdout) == (0, "speed: 0.5\n")
    assert json.loads(run("call", "demo.GetSpeed", "--json").stdout) == {"speed": 0.5}


def test_call_activity_with_a_negative_number_named_or_positional(still):
    r = run("call", "demo.GotoPosition", "position=-0.2")
    assert (r.returncode, r.stdout, r.stderr) == (0, "position: -0.2\n", "")  # piped: no live line
    r = run("call", "demo.GotoPosition", "-0.1", "--json")
    assert r.returncode == 0 and json.loads(r.stdout) == {"position": -0.1}
    assert still.port("Mobile").read().value["position"] == -0.1


def test_call_with_input_json(still):
    r = run("call", "--input", '{"distance": 0.1}', "demo.MoveDistance", "--json")
    assert r.returncode == 0 and json.loads(r.stdout) == {"position": pytest.approx(still.port("Mobile").read().value["position"])}


def test_call_takes_string_values_as_they_are(demo):
    r = run("call", "demo.connect_port", "local=123", "remote=demo/Mobile")
    assert r.returncode == 2 and "demo.connect_port: input 'local': '123' is not an in port" in r.stderr


@pytest.mark.parametrize("args, message", [
    (["demo.GotoPositon", "position=1"], "demo has no service 'GotoPositon'; did you mean GotoPosition?"),
    (["demo.GotoPosition", "pos=1"], "demo.GotoPosition: no input 'pos'; did you mean position? (inputs: position)"),
    (["demo.GotoPosition"], "demo.GotoPosition: missing input 'position' (float: goal, m); "
                            "usage: demo.GotoPosition position=<float>"),
    (["demo.GotoPosition", "position=abc"], "demo.GotoPosition: input 'position': expected a number, got a string ('abc')"),
    (["demo.GotoPosition", "1", "2"], "demo.GotoPosition: takes 1 input, got an extra argument '2'"),
    (["demo.GotoPosition", "1", "position=2"], "demo.GotoPosition: input 'position' given twice"),
    (["demo.GotoPosition", "--bogus"], "demo.GotoPosition: unknown option --bogus"),
    (["demo.GotoPosition", "--input", "{"], "--input is not JSON"),
    (["demo.GotoPosition", "--input", "[1]"], "--input must be a JSON object"),
    (["demo.GotoPosition", "--input", '{"where": 1}'], "demo.GotoPosition: no input 'where'"),
    (["demo"], "expected COMPONENT.SERVICE, got 'demo'"),
])
def test_call_usage_and_input_errors_exit_2_naming_the_culprit(demo, args, message):
    r = run("call", *args)
    assert r.returncode == 2 and r.stdout == ""
    assert message in r.stderr


def test_call_of_a_service_that_throws_exits_1_with_name_and_detail(still):
    r = run("call", "demo.GotoPosition", "position=20")
    assert r.returncode == 1 and r.stdout == ""
    assert r.stderr.strip() == ("genomz call: demo.GotoPosition threw demo::out_of_range {position=20.0}: "
                                "positions are limited to [-10, 10] m")
    r = run("call", "demo.SetSpeed", "speed=2")
    assert r.returncode == 1 and "demo::bad_speed {speed=2.0}" in r.stderr


def test_call_when_nothing_answers_exits_3():
    r = genomz_cmd("call", "demo.GetSpeed", "--ns", NOBODY, "--timeout", "0.3")
    assert r.returncode == 3 and r.stdout == ""
    assert r.stderr.strip() == f"genomz call: no component 'demo' in namespace '{NOBODY}' (not running, or access denied)"


def test_no_wait_prints_the_id_and_abort_ends_the_activity(still):
    still.SetSpeed(speed=0.1)
    r = run("call", "demo.GotoPosition", "position=9", "--no-wait")
    assert r.returncode == 0 and r.stderr == ""
    rq_id = int(r.stdout)
    assert still.request(rq_id).status == "running"
    r = run("abort", "demo", str(rq_id))
    assert (r.returncode, r.stdout) == (0, f"demo #{rq_id} aborted (it was running in state main)\n")
    with pytest.raises(genomz.Interrupted) as e:
        still.request(rq_id).wait(timeout=5)
    assert e.value.detail == {"by": "abort_activity"}
    r = run("abort", "demo", str(rq_id))
    assert r.returncode == 0 and "already ended (genomz::interrupted {by='abort_activity'})" in r.stdout


def test_abort_of_an_unknown_activity_exits_2(demo):
    r = run("abort", "demo", "987654")
    assert r.returncode == 2 and "demo has no activity 987654" in r.stderr
    assert run("abort", "demo", "x").returncode == 2  # argparse: ID is an integer


def test_a_terminal_shows_a_live_line_and_ctrl_c_says_how_to_abort(still):
    still.SetSpeed(speed=0.1)
    term = Terminal([sys.executable, "-m", "genomz.cli", "call", "demo.GotoPosition", "position=-9", "--ns", NS],
                    dict(os.environ), str(ROOT))
    try:
        term.expect(r"demo\.GotoPosition #\d+ running main \d+\.\d s")
        term.send("\x03")
        m = term.expect(r"stopped waiting: demo\.GotoPosition #(\d+) keeps running; "
                        r"abort it with: genomz abort demo (\d+)")
        assert m.group(1) == m.group(2)
        assert term.wait() == EXIT_STOPPED
    finally:
        term.close()
    assert still.request(int(m.group(1))).status == "running"


# -- echo and hz ----------------------------------------------------------------------------

def test_echo_once_readable_json_and_field(still):
    still.GotoPosition(position=0.25)
    assert run("echo", "demo/Mobile", "--once").stdout == "position: 0.25\nspeed: 0.0\n---\n"
    assert json.loads(run("echo", "demo/Mobile", "--once", "--json").stdout) == {"position": 0.25, "speed": 0.0}
    assert run("echo", "demo/Mobile", "--once", "--field", "position").stdout == "0.25\n"
    assert run("echo", "demo/genom_state", "--once", "--field", "tasks.0.name").stdout == "motion\n"


def test_echo_streams_values_as_they_come(still):
    still.SetSpeed(speed=0.1)
    still.GotoPosition(position=5.0, wait=False)
    r = run("echo", "demo/Mobile", "--count", "5", "--field", "position", "--json")
    positions = [json.loads(line) for line in r.stdout.splitlines()]
    assert r.returncode == 0 and len(positions) == 5
    assert positions == sorted(positions) and positions[-1] > positions[0]


@pytest.mark.parametrize("args, code, message", [
    (["demo/Mobil", "--once"], 2, "demo has no port 'Mobil'; did you mean Mobile?"),
    (["demo.Mobile", "--once"], 2, "expected COMPONENT/PORT, got 'demo.Mobile'"),
    (["demo/Mobile", "--once", "--field", "where"], 2, "no field 'where' in 'where' (there: fields position, speed)"),
    (["demo/Mobile", "--once", "--timeout", "0.3", "--ns", NOBODY], 3, "not running, or access denied"),
])
def test_echo_errors(demo, args, code, message):
    r = genomz_cmd("echo", *args) if NOBODY in args else run("echo", *args)
    assert r.returncode == code and message in r.stderr


def test_hz_measures_the_rate_of_a_moving_point(still):
    still.SetSpeed(speed=0.1)
    still.MoveDistance(distance=5.0, wait=False)
    r = run("hz", "demo/Mobile", "--duration", "1.6", "--window", "50")
    assert r.returncode == 0, r.stderr
    m = re.search(r"demo/Mobile: ([\d.]+) Hz  interval min ([\d.]+) ms, max ([\d.]+) ms, "
                  r"jitter ([\d.]+) ms  \(window 50, dropped 0\)", r.stdout.splitlines()[-1])
    assert m, r.stdout
    assert 80 < float(m.group(1)) < 120  # the motion task's period is 10 ms
    assert float(m.group(2)) <= 10.05 and float(m.group(3)) >= 9.95


def test_hz_of_an_idle_port_says_no_new_samples(still):
    r = run("hz", "demo/Mobile", "--duration", "0.5")
    assert (r.returncode, r.stdout) == (0, "demo/Mobile: no new samples\n")
