"""The mission "Go to the blackboard and write" end to end: ``genomz launch deploy/blackboard.toml``
as a subprocess (the twin in lockstep, four components in their own processes, recording, the
report), its ``summary.json`` checked against the mission's goals. The nominal run is the
suite's one (``nominal_mission``, tests/conftest.py); the anomalies write a shorter message. Every
launch runs in its own namespace and folder, and is stopped by pid (SIGINT, SIGTERM: the
launcher stops its children) if a test gives up on it."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from h2bis.report.session import read_session
from tests.support import ROOT, unique_ns

DEPLOYMENT = ROOT / "deploy" / "blackboard.toml"
LAUNCH_TIMEOUT_S = 240.0
F_STAR = 5.0


class Launch:
    """One ``genomz launch`` of the blackboard deployment with ``--set`` overrides."""

    def __init__(self, folder: Path, *overrides: str):
        self.run_dir = folder / "run"
        self.ns = unique_ns("e2e_blackboard")
        command = [sys.executable, "-m", "genomz.cli", "launch", str(DEPLOYMENT), "--run-dir", str(self.run_dir),
                   "--set", f"namespace={self.ns}", *[a for o in overrides for a in ("--set", o)]]
        self.out = open(folder / "launch.out", "w+")
        self.proc = subprocess.Popen(command, cwd=ROOT, stdout=self.out, stderr=subprocess.STDOUT)
        self.started = time.monotonic()

    def output(self) -> str:
        if not self.out.closed:  # closed once the launch was waited for or stopped
            self.out.flush()
        return (self.run_dir.parent / "launch.out").read_text()

    def wait(self, timeout_s: float = LAUNCH_TIMEOUT_S) -> int:
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.stop()
            raise AssertionError(f"the launch did not end in {timeout_s} s\n{self.output()[-3000:]}") from None

    def stop(self) -> None:
        """SIGINT, then SIGTERM (the launcher stops everything it started), then SIGKILL (its
        children then get SIGTERM from the kernel: PR_SET_PDEATHSIG)."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.proc.poll() is not None:
                break
            self.proc.send_signal(sig)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                pass
        self.out.close()

    def summary(self) -> dict:
        path = self.run_dir / "summary.json"
        assert path.exists(), f"no summary.json\n{self.output()[-3000:]}"
        return json.loads(path.read_text())

    def pid_of(self, process: str, timeout_s: float = 60.0) -> int:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                return json.loads((self.run_dir / "status.json").read_text())[process]["pid"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.2)
        raise AssertionError(f"no pid for {process}\n{self.output()}")


def run(tmp_path: Path, *overrides: str) -> tuple[Launch, int, dict]:
    launch = Launch(tmp_path, *overrides)
    try:
        code = launch.wait()
        return launch, code, launch.summary()
    finally:
        launch.stop()


def _show(summary: dict) -> None:
    keys = ("outcome", "reason", "sim_time_s", "wall_time_s", "peak_force_over_fstar", "force_rms_error_n",
            "path_error_rms_mm", "path_error_max_mm", "min_manipulability", "min_board_distance_m")
    print({k: summary.get(k) for k in keys})


def test_the_nominal_mission_writes_its_message_within_its_goals(nominal_mission):
    """The suite's one nominal mission (tests/conftest.py), which the export tests read too."""
    run_dir, said = nominal_mission.run_dir, nominal_mission.output
    s = json.loads((run_dir / "summary.json").read_text())
    _show(s)
    assert nominal_mission.returncode == 0 and s["outcome"] == "normal_stop", said[-3000:]
    assert s["strokes_written"] == s["strokes"] == 8  # LAAS
    assert all(t["in_window"] for t in s["transitions"]), [t for t in s["transitions"] if not t["in_window"]]
    assert len(s["contacts"]) == s["strokes"]  # one contact transition per put-down
    assert s["peak_force_over_fstar"] <= 1.3
    assert s["force_rms_error_n"] <= 0.1 * F_STAR
    assert s["path_error_rms_mm"] <= 2.0
    assert s["min_board_distance_m"] > 0.5 and s["min_manipulability"] > 0.0
    assert s["sim_time_s"] > 20.0 and s["wall_time_s"] > 0.0
    mission = json.loads((run_dir / "launch.json").read_text())["mission"]
    assert s["wall_time_s"] == mission["wall_s"]  # the launcher's monotonic clock, not the log times
    for picture in ("mission.png", "written.png", "session.mcap"):
        assert (run_dir / picture).stat().st_size > 10_000
    progress = re.findall(r"^ +[0-9.]+ s simulated, +[0-9.]+ s wall: mode (\w+), stroke (\d+)$", said, re.M)
    assert [(t["from"], t["stroke"]) for t in s["transitions"]] == [(m, int(k)) for m, k in progress[:-1]]
    assert progress[-1][0] == "NORMAL_STOP"  # a line at each transition, as it happened
    assert re.search(rf"^mission: normal_stop after {s['sim_time_s']:.1f} s simulated \([0-9.]+ s wall\), "
                     r"8 strokes written, \d+ transitions, board \(", said, re.M), said[-3000:]
    assert re.search(r"^merged 6 taps in [0-9.]+ s: recorded \d+ messages on \d+ channels into ", said, re.M)
    assert re.search(r"^report in [0-9.]+ s: wrote mission.png, summary.json, written.png$", said, re.M)
    for process in ("twin", "locomotion", "arm", "force", "supervisor"):
        assert re.search(rf"^  {process} +\d+ +0 +none \(policy never\)$", said, re.M), said[-3000:]
    assert re.search(r"^exit 0 \(done\) after [0-9.]+ s \(start [0-9.]+ s, mission [0-9.]+ s, stop [0-9.]+ s, "
                     r"merge [0-9.]+ s, report [0-9.]+ s\); results in ", said.splitlines()[-1])


def test_the_launcher_s_report_from_the_taps_equals_a_redraw_from_session_mcap(nominal_mission, tmp_path):
    """The launcher reports from the taps while they merge; ``python -m ... report RUN_DIR`` reads
    ``session.mcap``: the same summary, field for field, and the same pictures, pixel for pixel."""
    from PIL import Image

    run_dir = nominal_mission.run_dir
    assert re.search(r"^report in [0-9.]+ s: wrote mission\.png, summary\.json, written\.png$", nominal_mission.output,
                     re.M), nominal_mission.output[-3000:]
    assert re.search(r"^after the mission: [0-9.]+ s = [0-9.]+ % of its [0-9.]+ s \(stop [0-9.]+ s; merge [0-9.]+ s "
                     r"and report [0-9.]+ s side by side\), [0-9.]+ s of CPU$", nominal_mission.output, re.M), nominal_mission.output[-3000:]
    again = tmp_path / "again"
    again.mkdir()
    for name in ("deployment.toml", "launch.json", "session.mcap"):
        shutil.copy(run_dir / name, again / name)
    done = subprocess.run([sys.executable, "-m", "h2bis.report.report", str(again)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads((again / "summary.json").read_text()) == json.loads((run_dir / "summary.json").read_text())
    for picture in ("mission.png", "written.png"):
        assert np.array_equal(np.asarray(Image.open(again / picture)), np.asarray(Image.open(run_dir / picture))), picture


def test_a_board_30_cm_farther_than_believed_stops_with_no_contact_in_the_window(tmp_path):
    launch, code, s = run(tmp_path, "mission.args.message=L", "component.twin.params.board_pose=[2.3,0.0,0.0]")
    _show(s)
    assert code == 1 and s["outcome"] == "premature_stop"
    assert s["reason"].startswith("no contact inside the predicted window"), s["reason"]
    stop = s["transitions"][-1]
    assert stop["from"] == "PREPARE" and stop["to"] == "PREMATURE_STOP"
    assert stop["actual_s"] == pytest.approx(stop["planned_window_s"][1], abs=0.02)
    assert s["peak_force_over_fstar"] == 0.0


def test_an_approach_5x_too_fast_stops_for_speed(tmp_path):
    launch, code, s = run(tmp_path, "mission.args.message=L", "mission.args.approach_speed_scale=5.0")
    _show(s)
    assert code == 1 and s["outcome"] == "premature_stop"
    assert "speed" in s["reason"], s["reason"]
    assert s["transitions"][-1]["from"] == "PREPARE"
    assert s["peak_force_over_fstar"] <= 3.0


def test_a_component_killed_mid_mission_stops_the_robot_and_is_named(tmp_path):
    launch = Launch(tmp_path, "mission.args.message=L")
    try:
        arm = launch.pid_of("arm")
        end = time.monotonic() + 120
        while "mission: supervisor.GoAndWrite" not in launch.output():
            assert time.monotonic() < end and launch.proc.poll() is None, launch.output()
            time.sleep(0.2)
        time.sleep(3.0)  # well into the move toward the board
        os.kill(arm, signal.SIGKILL)
        code = launch.wait()
        s = launch.summary()
    finally:
        launch.stop()
    _show(s)
    assert code == 1 and s["outcome"] == "premature_stop"
    assert s["reason"].startswith("component lost: arm"), s["reason"]
    session = read_session(launch.run_dir / "session.mcap")
    last = session.truth_t >= session.truth_t[-1] - 0.1  # the end of the safe hold (1 s)
    t = session.truth_t[last]
    base_speed = np.linalg.norm(np.diff(session.truth_base[last, :2], axis=0), axis=1) / np.diff(t)
    pen_speed = np.linalg.norm(np.diff(session.truth_pen[last], axis=0), axis=1) / np.diff(t)
    print(f"at the end: base {base_speed.max() * 1e3:.3f} mm/s, pen {pen_speed.max() * 1e3:.3f} mm/s")
    assert base_speed.max() < 1e-3 and pen_speed.max() < 1e-3
