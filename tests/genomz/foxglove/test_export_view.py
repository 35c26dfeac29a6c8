"""``genomz export`` of small recordings made by the project's writer: the view the recorded
deployment names, other namespaces, requests' times, log folders, refusals."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from genomz.record.layout import META_DEPLOYMENT
from genomz.record.writer import SessionWriter
from genomz.transport import pack_sample
from tests.genomz.cli.pty_terminal import Terminal
from tests.genomz.foxglove.export_support import export, genomz, read_export
from tests.support import ROOT

NS = "fx"
TICK_S = 0.005
TICKS = 100
WALL_START_NS = 1_700_000_000_000_000_000
Q_ARM = [0.0, 0.4, 0.8, 0.0, 0.3708, 0.0]


def _truth(t: float) -> dict:
    return {"base": [0.01 * t, 0.0, 0.0], "pen_position": [1.0, 0.0, 1.26], "pen_quaternion": [0.0, 0.0, 0.0, 1.0],
            "contact_force_n": [0.0, 0.0, 0.0], "stamp_s": t}


def make_recording(path: Path, deployment_text: str) -> Path:
    """A second of twin ticks (truth, encoders) arriving 3 ms late, a request between two ticks,
    and the same truth from another namespace."""
    writer = SessionWriter(path, NS, [f"{NS}/**"], metadata={META_DEPLOYMENT: {"path": "d.toml", "text": deployment_text}})
    for i in range(TICKS):
        t = 10.0 + i * TICK_S
        arrival_ns = WALL_START_NS + round((i * TICK_S + 0.003) * 1e9)
        writer.write(f"{NS}/twin/port/truth", pack_sample(t, i + 1, _truth(t)), arrival_ns)
        writer.write(f"{NS}/twin/port/arm_encoders", pack_sample(t, i + 1, {"angles_rad": Q_ARM, "stamp_s": t}),
                     arrival_ns + 1000)
        if i == TICKS // 2:
            writer.write(f"{NS}/demo/rq/GetSpeed", b"\x80", arrival_ns + 2000)
            writer.write(f"other/twin/port/truth", pack_sample(t, 1, _truth(t)), arrival_ns + 3000)
    writer.finish()
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("fox_view")
    return make_recording(folder / "s.mcap", (ROOT / "deploy/blackboard.toml").read_text())


@pytest.fixture(scope="module")
def exported(recording):
    return export(recording, recording.with_name("clock.mcap"), "--time", "clock")


def test_the_view_is_the_recorded_deployments(exported):
    assert exported.stats["view"] == "h2bis.views.foxglove"
    assert len(exported.messages["/tf"]) == 2 * 25  # 50 Hz of base and arm frames over half a second
    assert exported.messages["/robot_description"] and exported.messages["/scene"]


def test_a_lockstep_less_recording_is_in_wall_time_by_default(recording, tmp_path):
    default = export(recording, tmp_path / "wall.mcap")
    assert default.stats["time"] == "wall"
    assert default.messages["/twin/truth"][0].log_time == WALL_START_NS + 3_000_000


def test_a_request_is_at_the_clock_time_of_the_sample_before_it(exported):
    request, = exported.messages["/demo/rq/GetSpeed"]
    assert request.log_time == round((10.0 + TICKS // 2 * TICK_S) * 1e9)
    assert json.loads(request.data) == {"value": {}}


def test_another_namespace_keeps_its_name_and_feeds_no_view(exported):
    other, = exported.messages["/other/twin/truth"]
    assert json.loads(other.data)["data"]["stamp_s"] == pytest.approx(10.25)
    base_moves = [t for d in exported.decoded("/tf") for t in d["transforms"] if t["child_frame_id"] == "base_link"]
    assert len(base_moves) == 25


def test_the_log_folder_given_is_on_log(recording, tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "worker.log").write_text("worker up\nTraceback (most recent call last):\n\xff\n")
    out = export(recording, tmp_path / "logs.mcap", "--log-dir", str(logs))
    lines = [(m["name"], m["message"], m["level"]) for m in out.decoded("/log")]
    assert lines == [("worker", "worker up", 2), ("worker", "Traceback (most recent call last):", 4),
                     ("worker", "\xff", 2)]
    assert {m.log_time for m in out.messages["/log"]} == {out.messages["/twin/truth"][0].log_time}


def test_a_view_that_does_not_load_is_refused(recording, tmp_path):
    output = tmp_path / "none.mcap"
    done = genomz("export", str(recording), "-o", str(output), "--view", "no_such_view_module")
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        "genomz export: view 'no_such_view_module': cannot import it: ModuleNotFoundError: "
        "No module named 'no_such_view_module'"]
    assert not output.exists()


def test_a_recorded_deployment_is_not_trusted_to_name_files_to_import(tmp_path):
    marker = tmp_path / "imported"
    evil = tmp_path / "evil.py"
    evil.write_text(f"open({str(marker)!r}, 'w').close()\n")
    text = (ROOT / "deploy/blackboard.toml").read_text().replace('spec = "components/arm.py"', f'spec = "{evil}"')
    source = make_recording(tmp_path / "evil.mcap", text)
    out = export(source, tmp_path / "evil.json.mcap")
    assert not marker.exists()
    assert "/tf" not in out.messages and out.stats["view"] is None
    assert any("outside the current folder" in note for note in out.stats["notes"])
    assert read_export(out.path).messages["/twin/truth"]


def test_progress_shows_on_a_terminal_only(recording, tmp_path):
    term = Terminal([sys.executable, "-m", "genomz.cli", "export", str(recording), "-o", str(tmp_path / "p.mcap")],
                    dict(os.environ), str(ROOT))
    try:
        term.expect(r"export: +\d+%", timeout=60)
        term.expect(r"exported \d+ messages", timeout=60)
        assert term.wait(timeout=60) == 0
    finally:
        term.close()
    piped = genomz("export", str(recording), "-o", str(tmp_path / "q.mcap"))
    assert piped.returncode == 0 and "%" not in piped.stderr


def test_a_log_folder_that_is_not_one_is_refused(recording, tmp_path):
    output = tmp_path / "l.mcap"
    done = genomz("export", str(recording), "-o", str(output), "--log-dir", str(tmp_path / "nowhere"))
    assert done.returncode == 2
    assert done.stderr.splitlines() == [f"genomz export: --log-dir {tmp_path / 'nowhere'}: not a folder"]
    assert not output.exists()
