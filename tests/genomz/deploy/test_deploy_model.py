"""genomz check: every refusal names the file, the line and the key; --set overrides; the file is
read alone (no spec loaded, no runtime imported), its specs resolved in a step of their own."""

import dataclasses
import json
import os
import subprocess
import sys

import pytest

from genomz.deploy.model import DeploymentError, load
from genomz.deploy.resolve import resolve
from genomz.deploy.specs import ProcessSpec
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES
from tests.support import ROOT

FIXTURES = ROOT / "tests" / "fixtures" / "deploy"


def checked(path, overrides: list[str] | None = None):
    """As ``genomz check`` does: the file read, then its specs resolved."""
    return resolve(load(path, overrides))


def line_of(fixture: str, text: str) -> int:
    lines = (FIXTURES / fixture).read_text().splitlines()
    return next(i for i, line in enumerate(lines, 1) if text in line)


CASES = [
    ("unknown_key.toml", "process.0.restrat", "restrat", "unknown key (did you mean 'restart'?)"),
    ("unknown_component.toml", "process.0.components", "dmeo", "unknown component 'dmeo' (did you mean 'demo'?)"),
    ("unknown_spec.toml", "component.demo.spec", "nowhere", "unknown spec"),
    ("duplicate_process.toml", "process.1.name", None, "duplicate process name 'p'"),
    ("duplicate_placement.toml", "process.1.components", None, "component 'demo' is already in process 'p'"),
    ("bad_rate.toml", "clock.rate_hz", "rate_hz", "expected a rate in [1, 100000] Hz, got 0.0"),
    ("bad_priority.toml", "clock.priority", "priority", "expected a SCHED_FIFO priority in [1, 99], got 100"),
    ("bad_cpu_latency.toml", "clock.cpu_latency_us", "cpu_latency_us", "expected a wake-up latency in [0, 2000000000] µs, got -1"),
    ("bad_record_mode.toml", "record.mode", "mode", "expected taps or subscriber, got 'tap'"),
    ("lockstep_priority.toml", "clock.priority", "priority", 'a SCHED_FIFO priority is for mode = "realtime"'),
    ("bad_period.toml", "component.bad_period.spec", "spec", "period_s must be > 0"),
    ("unknown_driver.toml", "component.driven.drivers.motor", "drivers", "unknown driver 'warp' for motor (one of fake, noisy, stuck)"),
    ("cycle.toml", "process.0.after", 'after = ["b"]', "cycle in after: a -> b -> a"),
    ("unknown_after.toml", "process.0.after", "nobody", "unknown process 'nobody'"),
    ("bad_param.toml", "component.demo.params.speed", "params", "expected a number"),
    ("bad_mission.toml", "mission.call", "GotoPositon", "demo has no service 'GotoPositon' (did you mean 'GotoPosition'?)"),
    ("bad_progress_port.toml", "mission.progress.port", "progress", "demo has no out port 'Mobil' (did you mean 'Mobile'?)"),
    ("bad_cpus_core.toml", "cpus.2.p", "p = [2]", "expected cores among 0..1 (a 2-core machine), got [2]"),
    ("bad_cpus_name.toml", "cpus.2.motoin", "motoin", "unknown process 'motoin' (did you mean 'motion'?)"),
    ("bad_cpus_count.toml", "cpus.two", "two", "expected a number of cores (1, 2, ...), got 'two'"),
    ("bad_cpus_split.toml", "cpus.2.p.other", "other = [1]", "unknown key (did you mean 'others'?)"),
    ("bad_cpus_launcher_split.toml", "cpus.2.launcher", "launcher", "expected a list of cores: only a process splits into tasks and others"),
    ("bad_progress_field.toml", "mission.progress.fields.0", "progress", "demo/Mobile has no field 'postion' (did you mean 'position'?)"),
    ("foxglove_port_zero.toml", "foxglove.port", "port", "expected a TCP port in 1..65535, got 0"),
    ("foxglove_port_high.toml", "foxglove.port", "port", "expected a TCP port in 1..65535, got 70000"),
    ("foxglove_port_text.toml", "foxglove.port", "port", "expected an integer, got abc"),
    ("foxglove_host_space.toml", "foxglove.host", "host", "expected a host name or address, got 'my host'"),
    ("foxglove_unknown_key.toml", "foxglove.prot", "prot", "unknown key (did you mean 'port'?)"),
    ("foxglove_view_missing.toml", "foxglove.view", "view", "no module 'codels.no_such_view'"),
    ("foxglove_process_name.toml", "process.0.name", 'name = "foxglove"', "'foxglove' is the launcher's own"),
    ("foxglove_cpus_without_port.toml", "cpus.2.foxglove", "foxglove = [0]", "unknown process 'foxglove'"),
    ("connect_unknown_port.toml", "connect.sink/X", '"sink/X"', "source has no out port 'Q' (its out ports: X, genom_state)"),
    ("connect_unknown_component.toml", "connect.sink/X", '"sink/X"', "unknown component 'nobody' (one of source, sink)"),
    ("connect_did_you_mean.toml", "connect.sink/X", '"sink/X"', "unknown component 'sorce' (did you mean 'source'?)"),
    ("connect_did_you_mean_port.toml", "connect.sink/x", '"sink/x"', "sink has no in port 'x' (did you mean 'X'?)"),
    ("connect_type_mismatch.toml", "connect.sink/X", '"sink/X"',
     "type mismatch: sink/X reads float, demo/Mobile writes {position: float, speed: float}"),
    ("connect_two_writers.toml", "connect.sink/X", '"sink/X"',
     "sink/X already reads source/X (component.sink.connections): an in port has one writer"),
    ("connect_in_to_in.toml", "connect.sink/X", '"sink/X"', "sink/X is an in port: an in port reads an out port"),
    ("connect_bad_key.toml", "connect.sink", "sink =", 'expected "COMPONENT/IN_PORT" = "COMPONENT/OUT_PORT"'),
    ("connect_not_an_in_port.toml", "component.sink.connections.Z", "connections", "sink has no in port 'Z' (its in ports: X)"),
]


@pytest.mark.parametrize("fixture,key,marker,message", CASES, ids=[c[0] for c in CASES])
def test_each_refusal_names_file_line_and_key(fixture, key, marker, message):
    with pytest.raises(DeploymentError) as e:
        checked(FIXTURES / fixture)
    err = e.value
    assert err.file.endswith(fixture) and err.key == key and message in err.message, str(err)
    if marker is not None:
        assert err.line == line_of(fixture, marker), str(err)
    else:
        assert err.line is not None


def test_the_foxglove_server_may_be_pinned_when_the_launcher_starts_one():
    d = load(FIXTURES / "foxglove_cpus_without_port.toml", ["foxglove.port=8765"])
    assert d.cpus[2]["foxglove"].others == (0,) and d.foxglove.port == 8765


def test_second_process_line_is_its_own():
    with pytest.raises(DeploymentError) as e:
        load(FIXTURES / "duplicate_process.toml")
    assert e.value.line == 6  # the second [[process]]'s name, not the first's


def test_not_toml_names_the_line():
    with pytest.raises(DeploymentError) as e:
        load(FIXTURES / "not_toml.toml")
    assert e.value.line == 2 and "not TOML" in e.value.message


def test_check_verb_exit_codes_and_message():
    bad = subprocess.run([sys.executable, "-m", "genomz.cli", "check", str(FIXTURES / "unknown_key.toml")],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2
    assert f"unknown_key.toml:{line_of('unknown_key.toml', 'restrat')}: process.0.restrat: unknown key" in bad.stderr
    good = subprocess.run([sys.executable, "-m", "genomz.cli", "check", "deploy/demo.toml"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert good.returncode == 0 and "ok" in good.stdout
    pinned = subprocess.run([sys.executable, "-m", "genomz.cli", "check", "deploy/blackboard.toml"],
                            cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert pinned.returncode == 0 and pinned.stdout.rstrip().endswith(", cpu placements for 2 cores")


def test_the_blackboard_placement_puts_the_twin_apart_and_set_removes_it():
    d = load(ROOT / "deploy" / "blackboard.toml")
    together = {core: sorted(n for n, cores in d.cpus[2].items() if core in cores.tasks) for core in (0, 1)}
    assert together == {0: ["launcher", "twin"], 1: ["arm", "force", "locomotion", "supervisor"]}
    assert load(ROOT / "deploy" / "blackboard.toml", ["cpus={}"]).cpus == {}


def test_set_null_removes_a_key_and_its_default_applies():
    assert load(ROOT / "deploy" / "blackboard.toml").cpu_latency_us == 0
    d = load(ROOT / "deploy" / "blackboard.toml", ["clock.cpu_latency_us=null", "mission.progress=null"])
    assert d.cpu_latency_us is None and d.rate_hz == 200.0 and d.clock == "lockstep" and d.mission.progress is None


def test_set_overrides_any_key_with_json_values():
    d = load(ROOT / "deploy" / "demo.toml", ["component.demo.params.speed=0.25", "namespace=other",
                                            'clock={"mode": "lockstep", "rate_hz": 50}',
                                            "process.motion.restart=always", "mission.args.position=-2"])
    assert d.components["demo"].params == {"speed": 0.25}
    assert d.namespace == "other" and d.clock == "lockstep" and d.rate_hz == 50.0
    assert d.processes[0].restart == "always" and d.mission.args == {"position": -2}
    with pytest.raises(DeploymentError, match="expected a number"):
        checked(ROOT / "deploy" / "demo.toml", ["component.demo.params.speed=fast"])
    with pytest.raises(DeploymentError, match="no process named 'nope'"):
        load(ROOT / "deploy" / "demo.toml", ["process.nope.restart=always"])


def test_processes_start_in_after_order(tmp_path):
    f = tmp_path / "d.toml"
    f.write_text("""
[[process]]
name = "c"
components = ["demo"]
after = ["a", "b"]
[[process]]
name = "b"
components = ["arm"]
after = ["a"]
[[process]]
name = "a"
components = ["locomotion"]
[component.demo]
spec = "components/demo.py"
[component.arm]
spec = "components/arm.py"
[component.locomotion]
spec = "components/locomotion.py"
""")
    assert [p.name for p in load(f).start_order()] == ["a", "b", "c"]


HOSTILE = [
    ("deep_nesting.toml", "speed", "speed", "nested deeper than 32 levels"),
    ("deep_params.toml", "component.demo.params.speed", "speed", "nested deeper than 32 levels"),
    ("long_after_chain.toml", "process.0.after", 'after = ["p1499"]', "cycle in after: p0 -> p1499 -> p1498 -> p1497 -> … -> p2 -> p1 -> p0"),
    ("huge_integer.toml", "max_restarts", "max_restarts", "not TOML: Exceeds the limit (4300 digits)"),
    ("not_utf8.toml", "", "caf", "not UTF-8 text (byte 21)"),
    ("acl_not_array.toml", "zenoh.acl.op", "acl", "expected an array, got 5"),
    ("components_nested.toml", "process.0.components.0", "components", "expected a string, got ['demo']"),
    ("after_nested.toml", "process.1.after.0", "after", "expected a string, got ['p']"),
    ("component_string.toml", "component.demo", "demo", "expected a table, got components/demo.py"),
    ("driver_array.toml", "component.driven.drivers.motor", "drivers", "expected a driver kind or { kind = ..., settings }"),
    ("process_name_path.toml", "process.0.name", 'name = "../../x"', "process name '../../x' refused"),
    ("process_name_reserved.toml", "process.0.name", 'name = "recorder"', "'recorder' is the launcher's own"),
    ("component_name_path.toml", "component.../x", "[component", "component name '../x' refused"),
    ("record_path_outside.toml", "record.path", "path", "expected a file name ending in .mcap, written in the run folder"),
    ("record_topic_number.toml", "record.topics.1", "topics", "expected a string, got 5"),
    ("mission_timeout_negative.toml", "mission.timeout_s", "timeout_s", "expected a positive finite number, got -1.0"),
    ("mission_timeout_inf.toml", "mission.timeout_s", "timeout_s", "expected a positive finite number, got inf"),
    ("pace_nan.toml", "clock.pace", "pace = nan", "expected a positive finite number, got nan"),
    ("stuck_after_zero.toml", "clock.stuck_after_s", "stuck_after_s = 0", "expected a positive finite number, got 0.0"),
    ("rate_inf.toml", "clock.rate_hz", "rate_hz", "expected a rate in [1, 100000] Hz, got inf"),
    ("rate_tiny.toml", "clock.rate_hz", "rate_hz", "expected a rate in [1, 100000] Hz, got 1e-300"),
    ("record_topic_empty_chunk.toml", "record.topics.1", "topics",
     "a//b: not a filter (give comp/port, comp/*, */port, or a key expression)"),
    ("process_hosts_nothing.toml", "process.1.components", "components = []", "process 'idle' hosts no component"),
    ("password_newline.toml", "zenoh.users.operator", "operator", "control character '\\n' refused"),
    ("password_cr.toml", "zenoh.users.operator", "operator", "control character '\\r' refused"),
    ("password_nul.toml", "zenoh.users.operator", "operator", "control character '\\x00' refused"),
    ("user_colon.toml", "zenoh.users.op:erator", "op:erator", "user name 'op:erator' refused: expected a non-empty name without ':'"),
    ("user_del.toml", "zenoh.users.op\x7ferator", "[zenoh.users]", "control character '\\x7f' refused"),
    ("user_empty.toml", "zenoh.users.", '"" =', "user name '' refused"),
    ("max_payload_zero.toml", "max_payload_bytes", "max_payload_bytes", "expected a positive integer, got 0"),
    ("max_payload_string.toml", "component.demo.max_payload_bytes", "max_payload_bytes", "expected an integer, got 1MB"),
    ("endpoint_space.toml", "zenoh.listen.0", "listen", "expected endpoints like tcp/127.0.0.1:7447"),
    ("date_value.toml", "component.driven.drivers.motor.since", "since", "a date or time (1979-05-27) is not a value"),
    ("host_out_of_range.toml", "process.0.host", "host", "expected a loopback address 127.x.y.z, got '127.0.0.256'"),
    ("infinite_period.toml", "component.infinite_period.spec", "spec", "period_s must be > 0 and finite, got inf"),
    ("spec_exits.toml", "component.exits.spec", "spec", "../components/exits_at_import.py called sys.exit(0) while loading"),
    ("spec_interrupts.toml", "component.interrupts.spec", "spec", "cannot load ../components/interrupts_at_import.py: KeyboardInterrupt"),
    ("spec_os_exits.toml", "component.osexits.spec", "spec", "os_exits_at_import.py ended the process loading it (exit code 0)"),
]


def marked_line(fixture: str, marker: str) -> int:
    lines = (FIXTURES / fixture).read_bytes().decode("utf-8", "replace").splitlines()
    return next(i for i, line in enumerate(lines, 1) if marker in line)


@pytest.mark.parametrize("fixture,key,marker,message", HOSTILE, ids=[c[0] for c in HOSTILE])
def test_each_hostile_file_is_refused_with_file_line_and_key(fixture, key, marker, message):
    with pytest.raises(DeploymentError) as e:
        checked(FIXTURES / fixture)
    err = e.value
    assert (err.file, err.line, err.key) == (str(FIXTURES / fixture), marked_line(fixture, marker), key), str(err)
    assert message in err.message, str(err)
    assert "\n" not in str(err) and len(str(err)) < 400


def check(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "genomz.cli", "check", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.parametrize("fixture,key,marker", [
    ("deep_nesting.toml", "speed", "speed"),
    ("long_after_chain.toml", "process.0.after", 'after = ["p1499"]'),
    ("password_newline.toml", "zenoh.users.operator", "operator"),
    ("acl_not_array.toml", "zenoh.acl.op", "acl"),
    ("components_nested.toml", "process.0.components.0", "components"),
    ("spec_exits.toml", "component.exits.spec", "spec"),
    ("spec_os_exits.toml", "component.osexits.spec", "spec"),
    ("long_blank_line.toml", "record.mode", "mode ="),
    ("rate_tiny.toml", "clock.rate_hz", "rate_hz"),
    ("record_topic_empty_chunk.toml", "record.topics.1", "topics"),
    ("process_hosts_nothing.toml", "process.1.components", "components = []"),
])
def test_check_refuses_a_hostile_file_in_one_line_with_exit_code_2(fixture, key, marker):
    out = check(str(FIXTURES / fixture))
    assert out.returncode == 2 and out.stdout == "", out.stdout + out.stderr
    assert out.stderr.startswith(f"genomz check: {FIXTURES / fixture}:{marked_line(fixture, marker)}: {key}: ")
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr


def test_a_spec_that_hangs_at_import_is_refused_after_the_load_timeout():
    out = check(str(FIXTURES / "spec_hangs.toml"), "--load-timeout", "2", timeout=60)
    assert out.returncode == 2
    assert out.stderr == (f"genomz check: {FIXTURES / 'spec_hangs.toml'}:{marked_line('spec_hangs.toml', 'spec')}: "
                          "component.hangs.spec: ../components/hangs_at_import.py did not finish loading within "
                          "2 s (does it hang at import?)\n")


def test_a_spec_that_sleeps_at_import_only_outside_the_probe_is_refused_within_the_bound():
    """The checker loads the declaration again itself, bounded as the child was."""
    out = check(str(FIXTURES / "spec_sleeps.toml"), "--load-timeout", "3", timeout=90)
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr == (f"genomz check: {FIXTURES / 'spec_sleeps.toml'}:{marked_line('spec_sleeps.toml', 'spec')}: "
                          "component.demo.spec: ../components/sleeps_outside_the_probe.py did not finish loading "
                          "within 3 s (does it hang at import?)\n")


def test_launch_refuses_a_spec_that_exits_at_import_and_starts_nothing(tmp_path):
    out = subprocess.run([sys.executable, "-m", "genomz.cli", "launch", str(FIXTURES / "spec_exits.toml"),
                          "--run-dir", str(tmp_path / "run")], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "called sys.exit(0) while loading" in out.stderr
    assert not (tmp_path / "run").exists()


def test_a_long_after_chain_without_its_cycle_starts_in_order():
    with pytest.raises(DeploymentError, match="process 'p1' hosts no component"):  # read whole, no cycle
        load(FIXTURES / "long_after_chain.toml", ["process.p0.after=[]"])
    chain = [ProcessSpec(f"p{i}", ["demo"], after=[f"p{i - 1}"] if i else []) for i in reversed(range(1500))]
    d = dataclasses.replace(load(ROOT / "deploy" / "demo.toml"), processes=chain)
    assert [p.name for p in d.start_order()] == [f"p{i}" for i in range(1500)]


def test_max_payload_bytes_is_deployment_wide_and_per_component(tmp_path):
    f = tmp_path / "d.toml"
    f.write_text(f'max_payload_bytes = 4096\n[component.demo]\nspec = "{ROOT}/components/demo.py"\n')
    assert load(f).components["demo"].max_payload_bytes == 4096
    assert load(f, ["component.demo.max_payload_bytes=512"]).components["demo"].max_payload_bytes == 512
    assert load(f, ["max_payload_bytes=null"]).components["demo"].max_payload_bytes == DEFAULT_MAX_PAYLOAD_BYTES


@pytest.mark.parametrize("override,key,message", [
    ("process.main=1", "process.main", "process is an array: name an element"),
    ("namespace.x=1", "namespace.x", "namespace is not a table"),
    ("component.demo.params.speed=" + "[" * 5000 + "]" * 5000, "component.demo.params.speed", "nested deeper than 32 levels"),
])
def test_a_hostile_override_is_refused_naming_it(override, key, message):
    with pytest.raises(DeploymentError) as e:
        load(ROOT / "deploy" / "demo.toml", [override])
    assert (e.value.file, e.value.key) == ("--set", key) and message in e.value.message, str(e.value)


def test_a_fifo_or_a_folder_is_refused_without_reading_it(tmp_path):
    fifo = tmp_path / "d.toml"
    os.mkfifo(fifo)
    out = check(str(fifo), timeout=30)  # reading it would block until a writer came
    assert (out.returncode, out.stderr) == (2, f"genomz check: {fifo}: not a regular file\n")
    assert check(str(tmp_path)).stderr == f"genomz check: {tmp_path}: not a regular file\n"


def test_a_file_over_one_mebibyte_is_refused_unparsed(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text('namespace = "t"\n' + "# padding\n" * 110_000)
    with pytest.raises(DeploymentError) as e:
        load(big)
    assert str(e.value) == f"{big}: larger than 1048576 bytes: not a deployment file"


def test_a_deployment_that_names_no_namespace_is_in_the_middleware_s_own(tmp_path):
    f = tmp_path / "d.toml"
    f.write_text(f'[component.demo]\nspec = "{ROOT}/components/demo.py"\n')
    assert load(f).namespace == "genomz"
    assert load(ROOT / "deploy" / "blackboard.toml").namespace == load(ROOT / "deploy" / "components.toml").namespace == "h2bis"


READ_ALONE = """
import json, sys
from genomz.deploy.model import load
d = load(sys.argv[1])
print(json.dumps({"declared": [n for n, c in d.components.items() if c.declaration is not None],
                  "imported": sorted(m for m in sys.modules if m.startswith("genomz.runtime")
                                     or m.split(".")[0] in ("components", "codels", "sim", "numpy", "pybullet"))}))
"""


def test_reading_a_file_loads_no_spec_and_imports_no_runtime():
    """In a fresh interpreter: the mission's file is read whole, and nothing of the runtime or
    the application was imported; a spec that exits at import is not even run."""
    for file in (ROOT / "deploy" / "blackboard.toml", FIXTURES / "spec_exits.toml"):
        out = subprocess.run([sys.executable, "-c", READ_ALONE, str(file)], cwd=ROOT, capture_output=True,
                             text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        assert json.loads(out.stdout) == {"declared": [], "imported": []}
    with pytest.raises(DeploymentError, match="called sys.exit"):
        resolve(load(FIXTURES / "spec_exits.toml"))
    assert resolve(load(ROOT / "deploy" / "demo.toml")).components["demo"].declaration.name == "demo"
