"""genomz check: every refusal names the file, the line and the key; --set overrides."""

import subprocess
import sys

import pytest

from genomz.deploy.model import DeploymentError, load
from tests.support import ROOT

FIXTURES = ROOT / "tests" / "fixtures" / "deploy"


def line_of(fixture: str, text: str) -> int:
    lines = (FIXTURES / fixture).read_text().splitlines()
    return next(i for i, line in enumerate(lines, 1) if text in line)


CASES = [
    ("unknown_key.toml", "process.0.restrat", "restrat", "unknown key (did you mean 'restart'?)"),
    ("unknown_component.toml", "process.0.components", "dmeo", "unknown component 'dmeo' (did you mean 'demo'?)"),
    ("unknown_spec.toml", "component.demo.spec", "nowhere", "unknown spec"),
    ("duplicate_process.toml", "process.1.name", None, "duplicate process name 'p'"),
    ("duplicate_placement.toml", "process.1.components", None, "component 'demo' is already in process 'p'"),
    ("bad_rate.toml", "clock.rate_hz", "rate_hz", "expected a rate in (0, 100000] Hz, got 0.0"),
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
]


@pytest.mark.parametrize("fixture,key,marker,message", CASES, ids=[c[0] for c in CASES])
def test_each_refusal_names_file_line_and_key(fixture, key, marker, message):
    with pytest.raises(DeploymentError) as e:
        load(FIXTURES / fixture)
    err = e.value
    assert err.file.endswith(fixture) and err.key == key and message in err.message, str(err)
    if marker is not None:
        assert err.line == line_of(fixture, marker), str(err)
    else:
        assert err.line is not None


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
        load(ROOT / "deploy" / "demo.toml", ["component.demo.params.speed=fast"])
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
components = []
after = ["a"]
[[process]]
name = "a"
components = []
[component.demo]
spec = "components/demo.py"
""")
    assert [p.name for p in load(f).start_order()] == ["a", "b", "c"]
