"""``genomz export`` of a real mission, in clock time: the well-known Foxglove channels read back
with the mcap library and decoded with their own schemas."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from h2bis.description import urdf_path
from genomz.record.reader import RecordingReader
from tests.genomz.foxglove.export_support import export

WELL_KNOWN = {"/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate", "/log": "foxglove.Log"}


@pytest.fixture(scope="module")
def run(nominal_mission):
    assert nominal_mission.returncode == 0, nominal_mission.output[-3000:]
    return nominal_mission.run_dir


@pytest.fixture(scope="module")
def exported(run):
    return export(run / "session.mcap", run / "foxglove.mcap", "--view", "h2bis.views.foxglove")


def _ns(t: dict) -> int:
    return t["seconds"] * 1_000_000_000 + t["nanos"]


def test_the_well_known_schemas_are_protobuf_and_decode(exported):
    for topic, name in WELL_KNOWN.items():
        schema = exported.schemas[topic]
        assert (schema.name, schema.encoding, exported.channels[topic].message_encoding) == (name, "protobuf", "protobuf")
        assert exported.stats["wellknown"][topic] == len(exported.messages[topic]) > 0
    assert all(d["entities"] for d in exported.decoded("/scene"))
    assert all(d["message"] for d in exported.decoded("/log"))
    assert {len(d["transforms"]) for d in exported.decoded("/tf")} == {1, 12}  # the base; the arm's joints


def test_the_urdf_is_attached_and_on_robot_description(exported):
    urdf = urdf_path().read_text()
    attachment, = exported.attachments
    assert (attachment.name, attachment.media_type, attachment.data.decode()) == \
        ("robot_description.urdf", "application/xml", urdf)
    message, = exported.messages["/robot_description"]
    assert json.loads(message.data) == {"data": urdf}
    assert exported.schemas["/robot_description"].name == "std_msgs/String"


def test_ports_are_channels_with_short_field_paths(exported, run):
    truth = json.loads(exported.messages["/twin/truth"][-1].data)
    assert set(truth) == {"base", "pen_position", "pen_quaternion", "contact_force_n", "stamp_s"}
    assert {"/twin/truth", "/arm/joint_state", "/supervisor/mission_state", "/clock"} <= set(exported.messages)
    assert exported.stats["messages"] == sum(1 for _ in RecordingReader(run / "session.mcap").messages())


def test_times_are_the_simulated_clock(exported, run):
    truth = exported.messages["/twin/truth"]
    span_s = (truth[-1].log_time - truth[0].log_time) / 1e9
    assert [m.log_time for m in truth] == [round(json.loads(m.data)["stamp_s"] * 1e9) for m in truth]
    recorded = [m.message.log_time for m in RecordingReader(run / "session.mcap").messages()]
    wall_s = (max(recorded) - min(recorded)) / 1e9
    summary = json.loads((run / "summary.json").read_text())
    assert span_s >= summary["sim_time_s"] - 0.1  # 73.6 s simulated, not the wall's
    assert abs(wall_s - summary["wall_time_s"]) < abs(span_s - summary["wall_time_s"])
    for message, decoded in zip(exported.messages["/tf"], exported.decoded("/tf")):
        assert {_ns(t["timestamp"]) for t in decoded["transforms"]} == {message.log_time}


def test_the_pen_tip_frames_follow_the_twins_pen(exported):
    truth = {m.log_time: json.loads(m.data)["pen_position"] for m in exported.messages["/twin/truth"]}
    at_time: dict[int, list[dict]] = {}  # messages of one time, whatever order the reader gives them in
    for message, decoded in zip(exported.messages["/tf"], exported.decoded("/tf")):
        at_time.setdefault(message.log_time, []).extend(decoded["transforms"])
    frames: dict[str, dict] = {}
    checked = 0
    for time_ns in sorted(at_time):
        frames.update({t["child_frame_id"]: t for t in at_time[time_ns]})
        if len(at_time[time_ns]) > 1 and "base_link" in frames and time_ns in truth:
            pose, frame = pin.SE3.Identity(), "pen_tip"
            while frame != "world":
                t = frames[frame]
                r, p = t["rotation"], t["translation"]
                pose = pin.SE3(pin.Quaternion(r["w"], r["x"], r["y"], r["z"]).matrix(),
                               np.array([p["x"], p["y"], p["z"]])) * pose
                frame = t["parent_frame_id"]
            # the frames hold the base flat at wheel height; the twin's contacts sink it by some 30 um
            assert np.allclose(pose.translation, truth[time_ns], atol=1e-4)
            checked += 1
    assert checked > 1000  # 50 Hz over the mission


def test_the_log_has_every_transition_and_the_process_logs(exported):
    logs = exported.decoded("/log")
    state = json.loads(exported.messages["/supervisor/mission_state"][-1].data)
    lines = [m["message"] for m in logs if m["name"] == "supervisor"]
    expected = [f"{t['source']} -> {t['target']} ({t['when']}), stroke {t['stroke']}" for t in state["transitions"]]
    assert [line for line in lines if " -> " in line] == expected
    assert lines[-1] == "mission blackboard: normal stop"
    last = [m for m in exported.messages["/log"]][-1]
    assert last.log_time == round(state["stamp_s"] * 1e9)
    processes = {m["name"] for m in logs if m["name"] != "supervisor"}
    assert {"twin", "arm", "force", "locomotion", "supervisor"} - {"supervisor"} <= processes
    assert "[twin] twin up (lockstep)" in [m["message"] for m in logs if m["name"] == "twin"]


def test_the_scene_ends_with_the_ink_on_the_board(exported):
    entities = {e["id"]: e for e in exported.decoded("/scene")[-1]["entities"]}
    cube, = entities["board"]["cubes"]
    surface_x = cube["pose"]["position"]["x"] - cube["size"]["x"] / 2
    ink = np.array([[p[k] for k in "xyz"] for line in entities["ink"]["lines"] for p in line["points"]])
    assert len(entities["ink"]["lines"]) >= 8 and len(ink) > 100  # 8 strokes of LAAS
    assert np.all(np.abs(ink[:, 0] - surface_x) < 2e-3)  # on the surface (the pen presses it in)
    assert len(entities["glyphs"]["lines"]) == 8
    sizes = [len(m.data) for m in exported.messages["/scene"]]
    assert max(sizes) < 100_000
