"""genomz launch: processes up and down, restarts, ordering, failures, lockstep, router, ACL."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import msgpack
import pytest
from mcap.reader import make_reader

import genomz
from genomz.procs import stop_processes
from genomz.runtime.scheduling import CPU_LATENCY_DEVICE
from tests.support import ROOT, cpu_latency_now_us, has_exited, wait_for
from tests.tmpfs_support import CAN_MOUNT, fill, tmpfs

FIXTURES = ROOT / "tests" / "fixtures" / "deploy"


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text.replace("@FIX@", str(ROOT / "tests" / "fixtures" / "components")))
    return path


def launch(path: Path, run_dir: Path, *extra: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "genomz.cli", "launch", str(path), "--run-dir", str(run_dir),
                           *extra], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def start_launch(path: Path, run_dir: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "genomz.cli", "launch", str(path), "--run-dir", str(run_dir),
                             *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop_launch(proc: subprocess.Popen) -> str:
    stop_processes([proc], [(signal.SIGINT, 30.0), (signal.SIGKILL, 0.0)])
    return proc.stdout.read()


def summary(run_dir: Path) -> dict:
    return json.loads((run_dir / "launch.json").read_text())


def assert_all_gone(s: dict) -> None:
    for name, p in s["processes"].items():
        for pid in p["pids"]:
            with pytest.raises(ProcessLookupError):
                os.kill(pid, 0)



TWO_PROCESSES = """
namespace = "{ns}"
[[process]]
name = "first"
components = ["probe"]
[[process]]
name = "second"
components = ["demo"]
after = ["first"]
[component.probe]
spec = "@FIX@/probe.py"
[component.demo]
spec = "components/demo.py"
params = {{ speed = 1.0 }}
[mission]
call = "demo.GotoPosition"
args = {{ position = 0.2 }}
"""


def test_up_mission_down_in_after_order_with_nothing_left(tmp_path):
    path = write(tmp_path, "d.toml", TWO_PROCESSES.format(ns=f"launch_up_{os.getpid()}"))
    out = launch(path, tmp_path / "run")
    assert out.returncode == 0, out.stdout + out.stderr
    assert re.search(r"^mission: done in [0-9.]+ s, position 0.2$", out.stdout, re.M), out.stdout
    s = summary(tmp_path / "run")
    wall_s = s["mission"].pop("wall_s")
    assert s["mission"] == {"status": "done", "output": {"position": 0.2}} and 0.0 < wall_s < 60.0
    assert s["processes"]["second"]["started"][0] >= s["processes"]["first"]["alive_at"]
    assert_all_gone(s)
    assert (tmp_path / "run" / "first.log").read_text().strip()
    cpu = s["cpu_while_running"]
    assert set(cpu["cpu_s"]) == {"first", "second", "launcher"} and cpu["wall_s"] > 0.0
    assert all(0.0 <= used <= 2 * cpu["wall_s"] + 0.1 for used in cpu["cpu_s"].values())


def test_mission_progress_prints_a_line_each_time_a_chosen_field_changes(tmp_path):
    path = write(tmp_path, "d.toml", TWO_PROCESSES.format(ns=f"launch_progress_{os.getpid()}"))
    out = launch(path, tmp_path / "run", "--set", "component.demo.params.speed=0.5",
                 "--set", 'mission.progress={"port": "demo/Mobile", "fields": ["position"]}')
    assert out.returncode == 0, out.stdout + out.stderr
    lines = re.findall(r"^ +([0-9.]+) s: position ([0-9.e-]+)$", out.stdout, re.MULTILINE)
    positions = [float(p) for _, p in lines]
    assert len(positions) >= 5, out.stdout  # 0.2 m at 0.5 m/s, a sample every 10 ms
    assert positions == sorted(positions) and len(set(positions)) == len(positions)  # changes only
    assert 0.0 <= positions[0] < positions[-1] <= 0.2
    assert out.stdout.index(lines[0][1]) < out.stdout.index("mission: done")


def test_cpu_time_counts_what_a_process_burnt_and_nothing_once_it_is_gone():
    from genomz.deploy.cpu import cpu_time_s

    busy = subprocess.Popen([sys.executable, "-c", "import time\nend = time.process_time() + 0.5\n"
                             "while time.process_time() < end: pass\nprint('asleep', flush=True)\ntime.sleep(30)"],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert busy.stdout.readline() == "asleep\n"  # not before: the CPU is read once it stopped growing
        burnt = cpu_time_s(busy.pid)
        assert burnt >= 0.5
        time.sleep(0.3)
        assert cpu_time_s(busy.pid) - burnt < 0.05  # asleep now: no more CPU
    finally:
        busy.kill()
        busy.wait()
        busy.stdout.close()
    assert cpu_time_s(busy.pid) is None


def test_mission_exception_becomes_the_exit_code(tmp_path):
    path = write(tmp_path, "d.toml", TWO_PROCESSES.format(ns=f"launch_fail_{os.getpid()}"))
    out = launch(path, tmp_path / "run", "--set", "mission.args.position=42")
    assert out.returncode == 1
    assert "demo::out_of_range" in out.stdout
    assert_all_gone(summary(tmp_path / "run"))


def test_sigterm_during_a_mission_stops_the_run_at_once_and_keeps_the_summary(tmp_path):
    """A launcher in a shell's background has SIGINT ignored: SIGTERM is how it is stopped."""
    path = write(tmp_path, "d.toml", TWO_PROCESSES.format(ns=f"launch_term_{os.getpid()}"))
    proc = start_launch(path, tmp_path / "run", "--set", "component.demo.params.speed=0.01")  # a 20 s mission
    assert wait_for((tmp_path / "run" / "status.json").exists, 30)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(10)  # the mission alone would take 20 s more
    except subprocess.TimeoutExpired:
        pass
    stopped = proc.poll() is not None
    out = stop_launch(proc)
    assert stopped and proc.returncode == 130, out
    assert "interrupted: stopping" in out and "mission: done" not in out
    s = summary(tmp_path / "run")
    assert s["exit_code"] == 130 and s["mission"] is None
    assert_all_gone(s)


def test_ctrl_c_during_the_shutdown_only_says_so_and_the_shutdown_finishes(tmp_path):
    path = write(tmp_path, "d.toml", TWO_PROCESSES.format(ns=f"launch_int_{os.getpid()}"))
    proc = start_launch(path, tmp_path / "run", "--set", "component.demo.params.speed=0.01")  # a 20 s mission
    lines: list[str] = []
    try:
        assert wait_for((tmp_path / "run" / "status.json").exists, 30)
        proc.send_signal(signal.SIGINT)
        while not lines or "interrupted: stopping" not in lines[-1]:
            lines.append(proc.stdout.readline())
            assert lines[-1], "".join(lines)
        for _ in range(5):  # while it stops its processes
            proc.send_signal(signal.SIGINT)
            time.sleep(0.02)
        proc.wait(30)
    finally:
        out = "".join(lines) + stop_launch(proc)
    assert proc.returncode == 130, out
    assert "stopping already" in out and "Traceback" not in out
    s = summary(tmp_path / "run")
    assert s["exit_code"] == 130
    assert_all_gone(s)


def cores_of(pid: int) -> set[frozenset[int]]:
    """The CPU masks of every thread of process ``pid`` (Linux)."""
    return {frozenset(os.sched_getaffinity(int(task.name))) for task in Path(f"/proc/{pid}/task").iterdir()}


def test_cpus_pins_the_named_processes_and_the_launcher_and_leaves_the_others_every_core(tmp_path):
    usable = sorted(os.sched_getaffinity(0))
    n = len(usable)
    text = TWO_PROCESSES.format(ns=f"launch_cpus_{os.getpid()}").split("[mission]")[0]
    path = write(tmp_path, "d.toml", text + f"[cpus]\n{n} = {{ first = [{n - 1}], launcher = [0] }}\n"
                                           f"{n + 1} = {{ second = [{n}] }}\n")
    proc = start_launch(path, tmp_path / "run")
    try:
        assert wait_for((tmp_path / "run" / "status.json").exists, 30)
        pids = {name: p["pid"] for name, p in json.loads((tmp_path / "run" / "status.json").read_text()).items()}
        assert cores_of(pids["first"]) == {frozenset({usable[-1]})}
        assert cores_of(pids["second"]) == {frozenset(usable)}  # not named: every core, though the launcher is pinned
        assert cores_of(proc.pid) == {frozenset({usable[0]})}
    finally:
        out = stop_launch(proc)
    assert f"cpus (the placement for {n} cores): first {usable[-1]}, launcher {usable[0]}" in out
    assert summary(tmp_path / "run")["cpus"] == {"usable": usable, "pinned": {"first": [usable[-1]],
                                                                            "launcher": [usable[0]]}}


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="splitting a process's threads needs two cores")
def test_cpus_can_put_a_process_s_execution_tasks_apart_from_its_other_threads(tmp_path):
    usable = sorted(os.sched_getaffinity(0))
    n = len(usable)
    text = TWO_PROCESSES.format(ns=f"launch_split_{os.getpid()}").split("[mission]")[0]
    path = write(tmp_path, "d.toml", text + f"[cpus]\n{n} = {{ first = {{ tasks = [{n - 1}], others = [0] }} }}\n")
    proc = start_launch(path, tmp_path / "run")
    try:
        assert wait_for((tmp_path / "run" / "status.json").exists, 30)
        pid = json.loads((tmp_path / "run" / "status.json").read_text())["first"]["pid"]
        masks = Counter(frozenset(os.sched_getaffinity(int(t.name))) for t in Path(f"/proc/{pid}/task").iterdir())
        assert masks[frozenset({usable[-1]})] == 1  # the probe's one exec task, "fast"
        assert set(masks) == {frozenset({usable[-1]}), frozenset({usable[0]})}  # Zenoh's, the main thread...
        assert masks[frozenset({usable[0]})] > 3
    finally:
        out = stop_launch(proc)
    assert f"cpus (the placement for {n} cores): first {usable[-1]} (tasks; others {usable[0]})" in out
    assert summary(tmp_path / "run")["cpus"]["pinned"] == {"first": {"tasks": [usable[-1]], "others": [usable[0]]}}


@pytest.mark.skipif(not os.access(CPU_LATENCY_DEVICE, os.W_OK), reason=f"{CPU_LATENCY_DEVICE} needs root")
def test_the_launcher_holds_the_cpu_latency_asked_for_while_it_runs_and_gives_it_back(tmp_path):
    text = TWO_PROCESSES.format(ns=f"launch_latency_{os.getpid()}").split("[mission]")[0]
    path = write(tmp_path, "d.toml", 'clock = { mode = "lockstep", cpu_latency_us = 0 }\n' + text)
    before = cpu_latency_now_us()
    proc = start_launch(path, tmp_path / "run")
    try:
        assert wait_for((tmp_path / "run" / "status.json").exists, 30)
        assert cpu_latency_now_us() == 0
    finally:
        out = stop_launch(proc)
    assert cpu_latency_now_us() == before
    assert f"cpu latency: held at 0 µs ({CPU_LATENCY_DEVICE})" in out
    assert summary(tmp_path / "run")["cpu_latency"] == f"held at 0 µs ({CPU_LATENCY_DEVICE})"


def test_a_component_that_never_comes_up_fails_the_launch_with_its_name(tmp_path):
    path = write(tmp_path, "d.toml", f"""
namespace = "launch_never_{os.getpid()}"
[[process]]
name = "stuck"
components = ["driven"]
[component.driven]
spec = "@FIX@/driven.py"
drivers = {{ motor = "stuck" }}
""")
    out = launch(path, tmp_path / "run", "--alive-timeout", "3")
    assert out.returncode == 3, out.stdout + out.stderr
    assert "driven (process stuck) did not come up within 3 s" in out.stdout
    assert "stuck motor: waiting for the board to answer" in out.stdout  # its last log lines
    assert_all_gone(summary(tmp_path / "run"))


def test_a_second_launch_in_the_namespace_of_a_running_one_is_refused_and_the_first_goes_on(tmp_path):
    ns = f"launch_twice_{os.getpid()}"
    with_report = TWO_PROCESSES.format(ns=ns).split("[mission]")[0] + '[report]\nmodule = "h2bis.report.report"\n'
    path = write(tmp_path, "d.toml", with_report)
    first = start_launch(path, tmp_path / "first")
    try:
        with genomz.connect(ns=ns) as g:
            assert wait_for(lambda: set(g.components(timeout_s=0.5)) == {"probe", "demo"}, 60)
            try:
                out = launch(path, tmp_path / "second", timeout=40)
            except subprocess.TimeoutExpired as e:
                raise AssertionError(f"the second launch ran: {e.stdout}") from None
            assert out.returncode == 3, out.stdout + out.stderr
            assert re.search(f"namespace {ns} is in use: (demo|probe|demo, probe) already alive there", out.stdout)
            assert not (tmp_path / "second" / "first.log").exists()  # it started nothing
            assert out.stdout.startswith("launch failed:") and "report" not in out.stdout  # nor reported on nothing
            assert set(g.components(timeout_s=0.5)) == {"probe", "demo"}  # and killed nothing
            assert first.poll() is None
    finally:
        stop_launch(first)
    assert first.returncode == 130  # stopped by its Ctrl-C, as it would have been alone
    assert_all_gone(summary(tmp_path / "first"))


def test_a_killed_process_is_restarted_per_policy_and_counted(tmp_path):
    ns = f"launch_restart_{os.getpid()}"
    path = write(tmp_path, "d.toml", f"""
namespace = "{ns}"
[[process]]
name = "motion"
components = ["demo"]
restart = "on-failure"
max_restarts = 1
[component.demo]
spec = "components/demo.py"
""")
    proc = start_launch(path, tmp_path / "run")
    status_file = tmp_path / "run" / "status.json"
    try:
        with genomz.connect(ns=ns) as g:
            assert wait_for(status_file.exists, 30)  # all up
            for restarts in range(2):  # the first SIGKILL is restarted, the second is not (max 1)
                assert wait_for(lambda: json.loads(status_file.read_text())["motion"]["restarts"] == restarts, 10)
                assert wait_for(lambda: "demo" in g.components(), 30)
                os.kill(json.loads(status_file.read_text())["motion"]["pid"], signal.SIGKILL)
                assert wait_for(lambda: "demo" not in g.components(), 10)
            assert wait_for(lambda: json.loads(status_file.read_text())["motion"]["status"] == "gone", 10)
            assert "demo" not in g.components()
    finally:
        out = stop_launch(proc)
    assert "restart 1/1" in out and "not restarted (1/1 restarts" in out
    assert re.search(r"^  motion +\d+ +127.0.0.1 +demo +on-failure, at most 1$", out, re.M), out  # the policy, when it starts
    assert re.search(r"^  motion +\d+ \d+ +killed by SIGKILL +1 of at most 1 \(on-failure\)$", out, re.M), out
    s = summary(tmp_path / "run")
    assert s["processes"]["motion"]["restarts"] == 1 and len(s["processes"]["motion"]["pids"]) == 2
    assert_all_gone(s)


LOCKSTEP = """
namespace = "{ns}"
clock = {{ mode = "lockstep", rate_hz = 200 }}
[[process]]
name = "a"
components = ["source"]
[[process]]
name = "b"
components = ["sink"]
[component.source]
spec = "@FIX@/chain_source.py"
[component.sink]
spec = "@FIX@/chain_sink.py"
[connect]
"sink/X" = "source/X"
[mission]
call = "sink.Run"
args = {{ n = 200 }}
[record]
path = "session.mcap"
"""


def port_values(mcap_path: Path) -> dict[str, list]:
    values: dict[str, list] = {}
    with open(mcap_path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if "/port/" in channel.topic and not channel.topic.endswith("genom_state"):
                topic = channel.topic.split("/", 1)[1]  # without the namespace
                values.setdefault(topic, []).append(msgpack.unpackb(message.data))
    return values


def test_two_lockstep_runs_of_a_deployment_give_identical_port_data(tmp_path):
    runs = []
    for k in range(2):
        path = write(tmp_path, f"d{k}.toml", LOCKSTEP.format(ns=f"launch_ls{k}_{os.getpid()}"))
        out = launch(path, tmp_path / f"run{k}")
        assert out.returncode == 0, out.stdout + out.stderr
        runs.append(port_values(tmp_path / f"run{k}" / "session.mcap"))
        assert_all_gone(summary(tmp_path / f"run{k}"))
    assert set(runs[0]) == {"sink/port/Y"} and len(runs[0]["sink/port/Y"]) == 200
    assert runs[0] == runs[1]  # value by value, timestamps and sequence numbers included
    plans = [json.loads((tmp_path / "run0" / f"{name}.plan.json").read_text()) for name in ("a", "b")]
    assert plans[0]["clock_link"] and plans[0]["clock_link"] == plans[1]["clock_link"]  # ticks over the link


def recorded(mcap_path: Path) -> tuple[dict[str, list[bytes]], dict[str, str]]:
    """Every message of every channel (bytes), and each channel's schema name."""
    messages: dict[str, list[bytes]] = {}
    schemas: dict[str, str] = {}
    with open(mcap_path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            messages.setdefault(channel.topic, []).append(message.data)
            schemas[channel.topic] = schema.name
    return messages, schemas


def test_taps_record_what_a_subscribing_recorder_records(tmp_path):
    runs, said = {}, {}
    for mode in ("taps", "subscriber"):
        text = LOCKSTEP.format(ns=f"launch_rec_{mode}_{os.getpid()}") + f'mode = "{mode}"\n'
        out = launch(write(tmp_path, f"{mode}.toml", text), tmp_path / mode)
        assert out.returncode == 0, out.stdout + out.stderr
        runs[mode], said[mode] = recorded(tmp_path / mode / "session.mcap"), out.stdout
    (taps, tap_schemas), (subscribed, sub_schemas) = runs["taps"], runs["subscriber"]
    assert not list((tmp_path / "taps").glob("*.tap"))  # merged, then removed
    total = sum(len(v) for v in taps.values())
    assert f"recorded {total} messages on {len(taps)} channels into {tmp_path / 'taps' / 'session.mcap'}" in said["taps"]
    strip = lambda topic: topic.split("/", 1)[1]  # without the namespace
    assert {strip(t): s for t, s in tap_schemas.items()} == {strip(t): s for t, s in sub_schemas.items()}
    for topic, data in taps.items():
        other = subscribed[topic.replace("launch_rec_taps", "launch_rec_subscriber")]
        if "genom_state" in topic or "@clock" in topic or "trace/kill" in topic:  # wall-clock rate,
            continue  # ticks until shutdown, the kill when it comes
        assert data == other, topic  # bit for bit: lockstep, and the bytes as published
    assert len(taps[f"launch_rec_taps_{os.getpid()}/@clock"]) >= 200


@pytest.mark.parametrize("mode", ["taps", "subscriber"])
def test_record_topics_name_ports_as_the_command_line_does(tmp_path, mode):
    ns = f"launch_rtop_{mode}_{os.getpid()}"
    text = LOCKSTEP.format(ns=ns) + f'mode = "{mode}"\ntopics = ["sink/*"]\n'
    out = launch(write(tmp_path, "d.toml", text), tmp_path / "run")
    assert out.returncode == 0, out.stdout + out.stderr
    messages, _ = recorded(tmp_path / "run" / "session.mcap")
    assert {t for t in messages} == {f"{ns}/sink/port/Y", f"{ns}/sink/port/genom_state"}
    assert len(messages[f"{ns}/sink/port/Y"]) == 200


def test_the_taps_of_a_killed_launcher_merge_afterwards_with_genomz_merge(tmp_path):
    text = LOCKSTEP.format(ns=f"launch_merge_{os.getpid()}").replace("n = 200", "n = 1000000")
    proc = start_launch(write(tmp_path, "d.toml", text), tmp_path / "run")
    try:
        sink_tap = tmp_path / "run" / "b.tap"
        assert wait_for(lambda: sink_tap.exists() and sink_tap.stat().st_size > 20_000, 60)  # ticking
    finally:
        proc.kill()  # no shutdown, no merge; its children die with it
        proc.wait()
        proc.stdout.close()
    pids = [p["pid"] for p in json.loads((tmp_path / "run" / "status.json").read_text()).values()]
    assert wait_for(lambda: all(has_exited(pid) for pid in pids), 20)  # taps closed
    assert not (tmp_path / "run" / "session.mcap").exists()
    done = subprocess.run([sys.executable, "-m", "genomz.cli", "merge", str(tmp_path / "run")], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    messages, schemas = recorded(tmp_path / "run" / "session.mcap")
    y = messages[f"launch_merge_{os.getpid()}/sink/port/Y"]
    assert len(y) > 100 and schemas[f"launch_merge_{os.getpid()}/sink/port/Y"] == "sink.Y"  # the interface came too
    seqs = [msgpack.unpackb(m)[1] for m in y]
    assert seqs == list(range(1, len(seqs) + 1))  # all of it, in order, up to the kill
    assert f"from 3 taps into {tmp_path / 'run' / 'session.mcap'}" in done.stderr
    again = subprocess.run([sys.executable, "-m", "genomz.cli", "merge", str(tmp_path / "run")], cwd=ROOT,
                           capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "exists" in again.stderr  # never overwrites a recording


def test_processes_standing_in_for_other_hosts_take_their_ticks_through_zenoh(tmp_path):
    text = LOCKSTEP.format(ns=f"launch_lshost_{os.getpid()}").replace('name = "b"\n', 'name = "b"\nhost = "127.0.0.2"\n')
    out = launch(write(tmp_path, "d.toml", text), tmp_path / "run")
    assert out.returncode == 0, out.stdout + out.stderr
    plans = {n: json.loads((tmp_path / "run" / f"{n}.plan.json").read_text()) for n in ("a", "b")}
    assert plans["a"]["clock_link"] and plans["b"]["clock_link"] is None
    assert len(port_values(tmp_path / "run" / "session.mcap")["sink/port/Y"]) == 200


FLAKY = """
namespace = "{ns}"
clock = {{ mode = "lockstep", rate_hz = 200, pace = {pace}, stuck_after_s = {stuck_after_s} }}
[[process]]
name = "a"
components = ["flaky"]
restart = "on-failure"
max_restarts = 1
[[process]]
name = "b"
components = ["sink"]
[component.flaky]
spec = "@FIX@/flaky.py"
params = {{ {flaky} }}
[component.sink]
spec = "@FIX@/chain_sink.py"
connections = {{ X = "flaky/X" }}
[mission]
call = "sink.Run"
args = {{ n = {n} }}
"""


def test_a_participant_restarted_by_the_launcher_rejoins_the_ticks_and_its_reader_follows_it(tmp_path):
    """flaky exits at its 50th cycle; restarted, its seqs begin again at 1: the master waits for
    it again, and the sink reads its new samples tick by tick, as before the crash."""
    marker = tmp_path / "crashed"
    text = FLAKY.format(ns=f"launch_rejoin_{os.getpid()}", n=2400, pace=2.0, stuck_after_s=30,  # 6 s: time for a restart
                        flaky=f'crash_at = 50, crash_marker = "{marker}"')
    out = launch(write(tmp_path, "d.toml", text), tmp_path / "run")
    assert out.returncode == 0, out.stdout + out.stderr
    assert marker.exists() and "restart 1/1" in out.stdout
    assert "flaky is gone" in out.stdout and "flaky is back" in out.stdout and "rejoins the ticks" in out.stdout
    seen = summary(tmp_path / "run")["mission"]["output"]["seen"]
    assert seen[:90] == [(k + 1) // 2 for k in range(90)]  # flaky writes every other tick
    restart = next(k for k in range(1, len(seen)) if seen[k] < seen[k - 1])  # its new epoch
    after = seen[restart + 4:]
    assert len(after) > 400, f"flaky rejoined only {len(after)} ticks before the end"
    # in lockstep again: the sink sees at each tick what flaky wrote by the end of the last one
    assert all(after[k] == after[k - 2] + 1 for k in range(2, len(after))), after[:40]
    assert_all_gone(summary(tmp_path / "run"))


def test_a_tick_stuck_past_the_bound_ends_the_run_saying_who_it_waited_for(tmp_path):
    text = FLAKY.format(ns=f"launch_stuck_{os.getpid()}", n=4000, pace=1.0, stuck_after_s=2, flaky="hang_at = 30")
    started = time.monotonic()
    out = subprocess.run([sys.executable, "-m", "genomz.cli", "launch", str(write(tmp_path, "d.toml", text)),
                          "--run-dir", str(tmp_path / "run")], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 1, out.stdout + out.stderr
    assert re.search(r"lockstep: tick \d+ stuck 2 s waiting for flaky; stopping", out.stdout), out.stdout
    assert "Traceback" not in out.stdout + out.stderr
    s = summary(tmp_path / "run")
    assert s["exit_code"] == 1 and s["mission"]["exception"] == "clock_stuck" and "flaky" in s["mission"]["detail"]
    assert time.monotonic() - started < 90
    assert_all_gone(s)


def test_multi_host_through_the_router_on_three_loopback_addresses(tmp_path):
    proc = start_launch(FIXTURES / "multihost.toml", tmp_path / "run")
    try:
        assert wait_for(lambda: (tmp_path / "run" / "zenoh.json").exists(), 30)
        endpoint = json.loads((tmp_path / "run" / "zenoh.json").read_text())["router"]
        env = dict(os.environ, GENOMZ_ZENOH_CONNECT=f"{endpoint}#bind=127.0.0.5:0")
        # Each component waited for, then the one-shot liveliness query repeated until it sees all
        # three: through a router, a query made as the last token arrives can still miss it.
        script = ("import time\nimport genomz\nwith genomz.connect(ns='multihost') as g:\n"
                  "    for name in ('source', 'probe', 'demo'):\n"
                  "        g.component(name, timeout=30)\n"
                  "    end = time.monotonic() + 30\n"
                  "    while sorted(g.components()) != ['demo', 'probe', 'source'] and time.monotonic() < end:\n"
                  "        time.sleep(0.2)\n"
                  "    print(sorted(g.components()), g.component('demo').GotoPosition(position=0.05).wait(10))\n")
        out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
        assert out.stdout.strip() == "['demo', 'probe', 'source'] {'position': 0.05}", out.stderr
        port = endpoint.rsplit(":", 1)[1]
        peers = subprocess.run(["ss", "-tnH", "state", "established", f"( sport = :{port} )"],
                               capture_output=True, text=True).stdout
        assert {"127.0.0.2", "127.0.0.3", "127.0.0.4"} <= {line.split()[-1].rsplit(":", 1)[0] for line in peers.splitlines()}
    finally:
        stop_launch(proc)
    assert_all_gone(summary(tmp_path / "run"))


def test_secured_operator_calls_viewer_and_anonymous_are_refused(tmp_path):
    proc = start_launch(FIXTURES / "secured.toml", tmp_path / "run")
    try:
        assert wait_for(lambda: (tmp_path / "run" / "zenoh.json").exists(), 30)
        endpoint = json.loads((tmp_path / "run" / "zenoh.json").read_text())["router"]

        def as_user(user: str | None, password: str = "", *args: str) -> subprocess.CompletedProcess:
            env = dict(os.environ, GENOMZ_ZENOH_CONNECT=endpoint, GENOMZ_NS="secured")
            if user:
                env.update(GENOMZ_ZENOH_USER=user, GENOMZ_ZENOH_PASSWORD=password)
            return subprocess.run([sys.executable, "-m", "genomz.cli", *args], cwd=ROOT, env=env,
                                  capture_output=True, text=True, timeout=60)

        assert wait_for(lambda: as_user("operator", "operator-secret", "list").returncode == 0, 30)
        ok = as_user("operator", "operator-secret", "call", "demo.GetSpeed")
        assert ok.returncode == 0 and "speed: 0.1" in ok.stdout
        viewer_read = as_user("viewer", "viewer-secret", "echo", "demo/Mobile", "--once")
        assert viewer_read.returncode == 0 and "position" in viewer_read.stdout
        viewer_call = as_user("viewer", "viewer-secret", "call", "demo.GetSpeed")
        assert viewer_call.returncode == 3  # the router drops a denied query: silence, from a live component
        assert "component 'demo' in namespace 'secured' is alive but did not answer GetSpeed (access denied?)" \
            in viewer_call.stderr
        viewer_write = as_user("viewer", "viewer-secret", "call", "demo.SetSpeed", "speed=0.9")
        assert viewer_write.returncode == 3 and "alive but did not answer SetSpeed" in viewer_write.stderr
        anonymous = as_user(None, "", "call", "demo.GetSpeed")
        assert anonymous.returncode == 3 and "not running, or access denied" in anonymous.stderr
        wrong = as_user("operator", "guess", "call", "demo.GetSpeed")
        assert wrong.returncode == 3
        assert as_user("operator", "operator-secret", "call", "demo.GetSpeed").stdout.strip() == "speed: 0.1"
    finally:
        stop_launch(proc)
    assert_all_gone(summary(tmp_path / "run"))


def make_certificates(folder: Path) -> None:
    """A throw-away CA and a router certificate for 127.0.0.1, made with openssl."""
    def run(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)
    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "1",
        "-subj", "/CN=genomz test CA")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "router.key", "-out", "router.csr", "-subj", "/CN=localhost")
    (folder / "san.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    run("x509", "-req", "-in", "router.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
        "-out", "router.pem", "-days", "1", "-extfile", "san.cnf")


@pytest.mark.skipif(not shutil.which("openssl"), reason="needs the openssl command to make certificates")
def test_tls_router_serves_clients_that_trust_its_ca_only(tmp_path):
    make_certificates(tmp_path)
    path = write(tmp_path, "tls.toml", f"""
namespace = "launch_tls_{os.getpid()}"
[zenoh]
router = true
[zenoh.tls]
listen_certificate = "router.pem"
listen_private_key = "router.key"
root_ca_certificate = "ca.pem"
[component.demo]
spec = "components/demo.py"
""")
    proc = start_launch(path, tmp_path / "run")
    try:
        assert wait_for((tmp_path / "run" / "status.json").exists, 30)
        endpoint = json.loads((tmp_path / "run" / "zenoh.json").read_text())["router"]
        assert endpoint.startswith("tls/")

        def call(**env: str) -> subprocess.CompletedProcess:
            return subprocess.run([sys.executable, "-m", "genomz.cli", "call", "demo.GetSpeed"], cwd=ROOT,
                                  env=dict(os.environ, GENOMZ_NS=f"launch_tls_{os.getpid()}", **env),
                                  capture_output=True, text=True, timeout=60)
        trusted = call(GENOMZ_ZENOH_CONNECT=endpoint, GENOMZ_ZENOH_TLS_ROOT_CA=str(tmp_path / "ca.pem"))
        assert trusted.returncode == 0 and "speed: 0.1" in trusted.stdout, trusted.stderr
        plain = call(GENOMZ_ZENOH_CONNECT=endpoint.replace("tls/", "tcp/"))
        assert plain.returncode == 3 and "not running, or access denied" in plain.stderr
    finally:
        stop_launch(proc)
    assert_all_gone(summary(tmp_path / "run"))


# -- disk errors: recording never harms the run ------------------------------------------------
RECORDED_DEMO = """
namespace = "{ns}"
[[process]]
name = "motion"
components = ["demo"]
[component.demo]
spec = "components/demo.py"
params = {{ speed = 0.25 }}
[mission]
call = "demo.GotoPosition"
args = {{ position = 1.0 }}
timeout_s = 60
[record]
path = "session.mcap"
"""


def mobile_seqs(mcap_path: Path) -> list[int]:
    from genomz.record.reader import RecordingReader

    return [msgpack.unpackb(m.message.data)[1] for m in RecordingReader(mcap_path).messages()
            if m.topic.endswith("/demo/port/Mobile")]


@pytest.mark.skipif(not CAN_MOUNT, reason="needs a tmpfs mount (root)")
@pytest.mark.parametrize("mode, room_again", [("taps", True), ("taps", False), ("subscriber", False)],
                         ids=["taps-room-again-before-the-end", "taps-full-to-the-end", "subscriber-full-to-the-end"])
def test_a_full_run_folder_stops_the_recording_once_and_plainly_never_the_mission(tmp_path, mode, room_again):
    text = RECORDED_DEMO.format(ns=f"launch_full_{mode}_{int(room_again)}_{os.getpid()}") + f'mode = "{mode}"\n'
    path = write(tmp_path, "d.toml", text)
    with tmpfs(tmp_path / "run", "256k") as run:
        proc = start_launch(path, run)
        lines: list[str] = []
        try:
            for line in proc.stdout:  # until the launcher ends
                lines.append(line)
                if line.startswith("mission: demo.GotoPosition("):  # the call, not its reply
                    time.sleep(1.0)  # a second recorded, then the disk is full
                    filler = fill(run)
                elif line.startswith("recording stopped:") and room_again:
                    filler.unlink()
            proc.wait(60)
        finally:
            lines.append(stop_launch(proc))
        said = "".join(lines)
        logs = "".join(p.read_text(errors="replace") for p in run.glob("*.log"))
        assert proc.returncode == 1 and "mission: done" in said, said  # the mission went well, its recording not
        last = said.strip().splitlines()[-1]
        assert re.match(r"exit 1 \(the recording failed: [^()]*no space left on device[^()]*\) after ", last), last
        if room_again:  # else launch.json could not be written either
            assert summary(run)["exit_code"] == 1
        assert "Traceback" not in said + logs, said + logs
        stopped = [line for line in said.splitlines() if line.startswith("recording stopped:")]
        assert len(stopped) == 1, said
        assert stopped[0].startswith("recording stopped: no space left on device (session.mcap, ")
        assert said.index(stopped[0]) < said.index("mission: done")  # the mission went on after it
        if mode == "taps" and not room_again:
            assert f"merging the taps into {run / 'session.mcap'} failed (no space left on device)" in said
            assert not (run / "session.mcap").exists() and (run / "motion.tap").exists()
            filler.unlink()
            merged = subprocess.run([sys.executable, "-m", "genomz.cli", "merge", str(run)], cwd=ROOT,
                                    capture_output=True, text=True, timeout=60)
            assert merged.returncode == 0, merged.stderr
        seqs = mobile_seqs(run / "session.mcap")  # what was recorded before the disk filled
    assert len(seqs) > 10 and seqs == list(range(seqs[0], seqs[0] + len(seqs)))


@pytest.mark.skipif(not CAN_MOUNT, reason="needs a tmpfs mount (root)")
def test_a_read_only_run_folder_is_refused_in_one_line_before_anything_starts(tmp_path):
    path = write(tmp_path, "d.toml", RECORDED_DEMO.format(ns=f"launch_ro_{os.getpid()}"))
    with tmpfs(tmp_path / "run", "64k", read_only=True) as run:
        out = launch(path, run)
        assert out.returncode == 3, out.stdout + out.stderr
        assert out.stdout.splitlines() == [f"launch failed: the run folder {run} cannot be written: "
                                           f"read-only file system"]
        assert out.stderr == "" and list(run.iterdir()) == []


def test_a_run_folder_holding_an_earlier_recording_is_refused_and_left_alone(tmp_path):
    path = write(tmp_path, "d.toml", RECORDED_DEMO.format(ns=f"launch_again_{os.getpid()}"))
    run = tmp_path / "run"
    run.mkdir()
    (run / "session.mcap").write_bytes(b"an earlier recording")
    out = launch(path, run)
    assert out.returncode == 3 and "holds an earlier run's recording (session.mcap)" in out.stdout, out.stdout
    assert (run / "session.mcap").read_bytes() == b"an earlier recording"
    assert sorted(p.name for p in run.iterdir()) == ["session.mcap"]
