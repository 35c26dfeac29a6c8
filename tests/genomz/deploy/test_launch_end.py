"""The end of a launch: progress while the taps merge and the report runs, each phase timed,
the mission's reply in words, the outcome as a table, ``launch --json`` and ``check --json``."""

import dataclasses
import io
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from genomz.deploy.mission import outcome_text
from genomz.deploy.model import load
from genomz.deploy.phase import ERASE_LINE, Phase
from genomz.deploy.summary import run_report
from genomz.procs import stop_processes
from genomz.record.merge import PROGRESS_EVERY, merge_taps
from genomz.record.reader import RecordingReader
from genomz.record.tap import Tap
from genomz.transport import pack_sample
from tests.genomz.deploy.test_launch import TWO_PROCESSES, launch, summary, write
from tests.support import ROOT, unique_ns, wait_for

DEMO = ROOT / "deploy" / "demo.toml"


class Terminal(io.StringIO):
    """What a terminal was sent."""

    def isatty(self) -> bool:
        return True


def test_a_phase_redraws_one_line_on_a_terminal_with_its_time_and_erases_it_at_the_end():
    screen = Terminal()
    with Phase("merging 3 taps into session.mcap", screen) as phase:
        time.sleep(0.7)
        phase.update("40 %")
        time.sleep(0.7)
    drawn = screen.getvalue()
    assert drawn.startswith(ERASE_LINE + "merging 3 taps into session.mcap … 0 s")
    assert ERASE_LINE + "merging 3 taps into session.mcap … 40 % 1 s" in drawn
    assert drawn.endswith(ERASE_LINE) and "\n" not in drawn  # one line, redrawn, gone at the end
    assert phase.elapsed_s >= 1.4


def test_a_phase_off_a_terminal_draws_nothing_and_only_times():
    with Phase("report: x", None) as phase:
        time.sleep(0.2)
    assert 0.2 <= phase.elapsed_s < 5.0


def test_merging_taps_says_how_far_it_is(tmp_path):
    taps = []
    for name, offset in (("a", 0.0), ("b", 0.005)):
        tap = Tap(tmp_path / f"{name}.tap")
        for seq in range(1, PROGRESS_EVERY + 1):
            tap.sample(f"t/{name}/port/Mobile", pack_sample(offset + seq * 0.01, seq, {"x": 0.0}))
        tap.close()
        taps.append(tmp_path / f"{name}.tap")
    calls = []
    stats = merge_taps(taps, tmp_path / "session.mcap", "t", progress=lambda done, total: calls.append((done, total)))
    assert stats.total == 2 * PROGRESS_EVERY
    assert calls == [(PROGRESS_EVERY, 2 * PROGRESS_EVERY), (2 * PROGRESS_EVERY, 2 * PROGRESS_EVERY)]


def test_the_mission_s_reply_is_said_in_words():
    reply = {"outcome": "normal_stop", "strokes_written": 8, "duration_s": 73.63000000000001, "transitions": 41,
             "board": [2.0013610717372754, 7.454966763049975e-08, 1.2, -0.0013379181741823545]}
    assert outcome_text(reply, 31.24, simulated=True) == (
        "mission: normal_stop after 73.6 s simulated (31.2 s wall), 8 strokes written, 41 transitions, "
        "board (2.001, 7.455e-08, 1.2, -0.001338)")
    assert outcome_text({"position": 0.2}, 1.27, simulated=False) == "mission: done in 1.3 s, position 0.2"
    assert outcome_text(None, 1.0, simulated=False) == "mission: done in 1.0 s"
    nested: list = [1]
    for _ in range(500):
        nested = [nested]
    hostile = outcome_text({"ok": True, "deep": nested, "text": "a\nb" * 1000, "many": list(range(1000))}, 1.0, False)
    assert "\n" not in hostile and len(hostile) <= 400 and hostile.startswith("mission: done in 1.0 s, ok yes, deep (")


def test_the_report_is_timed_and_says_what_it_wrote_after_its_progress_line(tmp_path, monkeypatch):
    (tmp_path / "slow_report.py").write_text(
        "import time\n"
        "def report(run_dir, deployment, outcome):\n"
        "    (run_dir / 'figures.json').write_text('{}')\n"
        "    time.sleep(1.2)\n"
        "    print('  the report table')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "launch.json").write_text("{}")
    d = dataclasses.replace(load(DEMO), report="slow_report")
    said: list[str] = []
    screen = Terminal()
    took_s = run_report(said.append, d, run_dir, None, live=screen)
    assert took_s >= 1.2
    assert re.fullmatch(r"report in 1\.[2-9] s: wrote figures\.json|report in [2-9]\.\d s: wrote figures\.json", said[0])
    assert said[1:] == ["  the report table"]  # what it printed, after the progress line, not across it
    assert ERASE_LINE + "report: slow_report … wrote figures.json 1 s" in screen.getvalue()  # as it goes


def test_a_failing_report_is_said_with_its_time_and_the_run_goes_on(tmp_path, monkeypatch):
    (tmp_path / "broken_report.py").write_text("def report(run_dir, deployment, outcome):\n    raise KeyError('x')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    said: list[str] = []
    run_report(said.append, dataclasses.replace(load(DEMO), report="broken_report"), tmp_path, None)
    assert re.fullmatch(r"report broken_report failed after \d+\.\d s: KeyError: 'x'", said[0])


def test_launch_ends_with_a_table_of_the_processes_and_the_time_of_each_phase(tmp_path):
    path = write(tmp_path, "d.toml", TWO_PROCESSES.format(ns=unique_ns("launch_end")) + '[record]\npath = "s.mcap"\n')
    out = launch(path, tmp_path / "run")
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.splitlines()
    assert "mission: done in " in out.stdout and ", position 0.2" in out.stdout
    assert "  process  pid" in out.stdout and "never" in out.stdout and "never (max" not in out.stdout
    assert re.search(r"^merged 3 taps in \d+\.\d s: recorded \d+ messages on \d+ channels into ", out.stdout, re.M)
    table = lines[lines.index(next(x for x in lines if x.startswith("  process  pids"))):]
    assert re.fullmatch(r"  first +\d+ +0 +none \(policy never\)", table[1]), table
    assert re.fullmatch(r"  second +\d+ +0 +none \(policy never\)", table[2]), table
    assert re.fullmatch(r"exit 0 \(done\) after \d+\.\d s \(start \d+\.\d s, mission \d+\.\d s, stop \d+\.\d s, "
                        rf"merge \d+\.\d s\); results in {re.escape(str(tmp_path / 'run'))}", table[3]), table
    assert out.stdout.index("merged 3 taps") < out.stdout.index("  process  pids")


def test_launch_json_prints_one_object_on_stdout_and_says_the_rest_on_stderr(tmp_path):
    path = write(tmp_path, "d.toml", TWO_PROCESSES.format(ns=unique_ns("launch_json")))
    out = launch(path, tmp_path / "run", "--json")
    assert out.returncode == 0, out.stdout + out.stderr
    result = json.loads(out.stdout)  # one object, nothing else
    assert result["exit_code"] == 0 and result["outcome"] == "done" and result["error"] is None and result["run_dir"] == str(tmp_path / "run")
    assert result["mission"]["status"] == "done" and result["mission"]["output"] == {"position": 0.2}
    assert set(result["timings_s"]) == {"start", "mission", "stop", "all"}
    assert result["processes"]["second"]["exit"] == 0 and result["processes"]["second"]["restarts"] == 0
    assert result["processes"]["first"]["pids"] == summary(tmp_path / "run")["processes"]["first"]["pids"]
    assert "mission: done in" in out.stderr and "exit 0 (done)" in out.stderr


def test_a_foxglove_port_in_use_fails_the_launch_naming_it_before_anything_starts(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        text = TWO_PROCESSES.format(ns=unique_ns("launch_fox_taken")) + f"[foxglove]\nport = {port}\n"
        out = launch(write(tmp_path, "d.toml", text), tmp_path / "run", "--json")
    assert out.returncode == 3, out.stdout + out.stderr
    said = f"cannot serve Foxglove on 127.0.0.1:{port}: the port is in use (choose another with --set foxglove.port=N)"
    assert json.loads(out.stdout)["error"] == f"launch failed: {said}"
    assert said in out.stderr and len(out.stderr.strip().splitlines()) == 1  # through the console, in one line
    assert not list((tmp_path / "run").glob("*.log")) and not (tmp_path / "run" / "first.plan.json").exists()


def test_check_json_prints_the_validated_model():
    out = subprocess.run([sys.executable, "-m", "genomz.cli", "check", str(ROOT / "deploy" / "blackboard.toml"),
                          "--json", "--set", "foxglove.port=8765"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    model = json.loads(out.stdout)
    assert model["clock"] == {"mode": "lockstep", "rate_hz": 200.0, "pace": None, "priority": None,
                              "text": "lockstep at 200 Hz"}
    assert [p["name"] for p in model["processes"]] == ["twin", "locomotion", "arm", "force", "supervisor"]
    assert set(model["components"]) == {"twin", "locomotion", "arm", "force", "supervisor"}
    assert model["mission"]["call"] == "supervisor.GoAndWrite" and model["record"]["mode"] == "taps"
    assert model["foxglove"]["port"] == 8765 and model["foxglove"]["host"] == "127.0.0.1"


RECORDED_REPORT = """
import json, pathlib, time
def report(run_dir, deployment, outcome, recorded=None):
    key = deployment.namespace + "/demo/port/Mobile"
    got = recorded.of([key])[key] if recorded is not None else None
    (run_dir / "figures.json").write_text(json.dumps(None if got is None else [[t, d.hex()] for t, d in got]))
    if (run_dir.parent / "stay").exists():
        (run_dir.parent / "reporting").write_text("")
        time.sleep(60)
    print("  the report table")
"""


THREE_ARGUMENT_REPORT = """
import json
from genomz.record.reader import RecordingReader
def report(run_dir, deployment, outcome):
    key = deployment.namespace + "/demo/port/Mobile"
    got = [[m.message.log_time, bytes(m.message.data).hex()] for m in RecordingReader(run_dir / "s.mcap").messages()
           if m.topic == key]
    (run_dir / "figures.json").write_text(json.dumps(got))
    print("  the report table")
"""


def launch_with_report(tmp_path, name: str, source: str = RECORDED_REPORT) -> subprocess.Popen:
    """A recorded two-process deployment whose report (``source``: by default one that takes
    ``recorded``), its launcher in a process group of its own (a terminal's Ctrl-C reaches the
    whole group)."""
    (tmp_path / "recorded_report.py").write_text(source)
    text = (TWO_PROCESSES.format(ns=unique_ns(name)) + '[record]\npath = "s.mcap"\n'
            + '[report]\nmodule = "recorded_report"\n')
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, "-m", "genomz.cli", "launch", str(write(tmp_path, "d.toml", text)),
               "--run-dir", str(tmp_path / "run")]
    return subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def run_with_report(tmp_path, name: str, source: str = RECORDED_REPORT) -> tuple[str, Path]:
    """:func:`launch_with_report` to its end: what it said, and its run folder (the run done)."""
    proc = launch_with_report(tmp_path, name, source)
    try:
        out, _ = proc.communicate(timeout=120)
    finally:
        stop_launch_group(proc)
    assert proc.returncode == 0, out
    return out, tmp_path / "run"


def mcap_samples(path, key: str) -> list[list]:
    return [[m.message.log_time, bytes(m.message.data).hex()] for m in RecordingReader(path).messages()
            if m.topic == key]


def test_the_report_reads_the_taps_while_they_merge_and_the_time_after_the_mission_is_said(tmp_path):
    out, run = run_with_report(tmp_path, "launch_post")
    ns = summary(run)["namespace"]
    given = json.loads((run / "figures.json").read_text())
    assert given is not None and len(given) > 10  # the report was given the samples, as the merged file holds them
    assert given == mcap_samples(run / "s.mcap", f"{ns}/demo/port/Mobile")
    lines = out.splitlines()
    report = next(i for i, x in enumerate(lines) if x.startswith("report in "))
    assert re.fullmatch(r"report in \d+\.\d s: wrote figures\.json", lines[report])  # not the merge's file
    assert lines[report + 1] == "  the report table"
    assert re.fullmatch(r"merged 3 taps in \d+\.\d s: recorded \d+ messages on \d+ channels into .*s\.mcap",
                        lines[report + 2])
    assert re.fullmatch(r"after the mission: \d+\.\d s = \d+\.\d % of its \d+\.\d s \(stop \d+\.\d s; "
                        r"merge \d+\.\d s and report \d+\.\d s side by side\), \d+\.\d s of CPU", lines[report + 3]), out
    assert not list(run.glob("*.tap")) and not list(run.glob(".*.part"))


def test_a_report_without_recorded_runs_once_the_merge_is_done_and_reads_the_whole_file(tmp_path):
    out, run = run_with_report(tmp_path, "launch_post_three", THREE_ARGUMENT_REPORT)
    read = json.loads((run / "figures.json").read_text())
    assert len(read) > 10 and read == mcap_samples(run / "s.mcap", f"{summary(run)['namespace']}/demo/port/Mobile")
    assert out.index("merged 3 taps in ") < out.index("report in ")
    assert re.search(r"^after the mission: \d+\.\d s = \d+\.\d % of its \d+\.\d s \(stop \d+\.\d s; "
                     r"merge \d+\.\d s, then report \d+\.\d s\), \d+\.\d s of CPU$", out, re.M), out


def test_ctrl_c_during_the_report_ends_it_the_merge_finishes_and_the_outcome_is_said(tmp_path):
    (tmp_path / "stay").write_text("")  # the report waits, to be interrupted
    proc = launch_with_report(tmp_path, "launch_post_int")
    try:
        assert wait_for((tmp_path / "reporting").exists, 120), "the report never started"
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the launcher and the merging child
        out, _ = proc.communicate(timeout=120)
    finally:
        stop_launch_group(proc)
    run = tmp_path / "run"
    assert proc.returncode == 0, out  # the mission's outcome, which the report does not hide
    assert "Traceback" not in out
    assert re.search(r"^report recorded_report failed after \d+\.\d s: interrupted \(Ctrl-C\)$", out, re.M), out
    assert re.search(r"^merged 3 taps in \d+\.\d s: recorded \d+ messages", out, re.M), out
    assert "  process  pids" in out and "exit 0 (done)" in out
    ns = summary(run)["namespace"]
    assert len(mcap_samples(run / "s.mcap", f"{ns}/demo/port/Mobile")) > 10  # whole, readable
    assert not list(run.glob("*.tap"))  # merged, then removed


def stop_launch_group(proc: subprocess.Popen) -> None:
    """If a test gave up on it: its group stopped (SIGINT, then SIGKILL), by its pid."""
    if proc.poll() is None:
        stop_processes([proc], [(signal.SIGINT, 30.0), (signal.SIGKILL, 0.0)])
    if proc.stdout is not None:
        proc.stdout.close()


def test_the_report_s_progress_line_says_what_goes_on_alongside_and_an_old_report_still_runs(tmp_path, monkeypatch):
    (tmp_path / "three_argument_report.py").write_text(
        "import time\n"
        "def report(run_dir, deployment, outcome):\n"  # no ``recorded``: it is not given one
        "    time.sleep(1.2)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    said: list[str] = []
    screen = Terminal()
    d = dataclasses.replace(load(DEMO), report="three_argument_report")
    run_report(said.append, d, tmp_path, None, live=screen, recorded=object(), alongside=lambda: "merging 6 taps 40 %")
    assert re.fullmatch(r"report in \d\.\d s: wrote nothing", said[0]), said
    assert ERASE_LINE + "report: three_argument_report … merging 6 taps 40 % 1 s" in screen.getvalue()
