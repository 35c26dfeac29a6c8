"""h2bis.views.foxglove: the H2bis robot as Foxglove messages, decoded with their own schemas."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import foxglove.messages as fm
import numpy as np
import pinocchio as pin
import pytest

from h2bis.views.foxglove import INK_STEP_M, SCENE_PERIOD_S, WORLD_FRAME, make_view
from codels.supervisor.mission.font import message_strokes
from genomz.deploy import load
from genomz.foxglove.view import LOG, SCENE, TF, load_view
from sim.twin import Twin, TwinParams
from tests.protobuf_wire import decode

Q_ARM = [0.3, 0.5, 0.7, -0.4, 0.35, 0.9]
BASE = [0.4, -0.3, 0.6]


def _decoded(emitted, topic):
    return [decode(type(m).get_schema(), m.encode()) for t, m in emitted if t == topic]


def _latest_transforms(emitted) -> dict[str, dict]:
    """child frame -> its latest decoded transform."""
    out = {}
    for message in _decoded(emitted, TF):
        for t in message["transforms"]:
            out[t["child_frame_id"]] = t
    return out


def _world_pose(transforms: dict[str, dict], frame: str) -> pin.SE3:
    """The frame's pose in the world, composing the chain of transforms."""
    pose = pin.SE3.Identity()
    while frame != WORLD_FRAME:
        t = transforms[frame]
        r, p = t["rotation"], t["translation"]
        q = pin.Quaternion(r["w"], r["x"], r["y"], r["z"])
        pose = pin.SE3(q.matrix(), np.array([p["x"], p["y"], p["z"]])) * pose
        frame = t["parent_frame_id"]
    return pose


def _truth(base, pen, force=(0.0, 0.0, 0.0)) -> dict:
    return {"base": list(base), "pen_position": list(pen), "pen_quaternion": [0.0, 0.0, 0.0, 1.0],
            "contact_force_n": list(force), "stamp_s": 0.0}


@pytest.fixture(scope="module")
def twin_pen():
    """The real twin's base and pen tip at BASE, Q_ARM."""
    with Twin(TwinParams()) as twin:
        twin.set_configuration(BASE, Q_ARM)
        position, quaternion = twin.true_pen_tip_pose()
        yield twin.true_base_pose(), position, quaternion


def test_the_pen_tip_frames_put_the_pen_where_the_twin_has_it(twin_pen):
    base, position, quaternion = twin_pen
    view = make_view(None)
    out = view.on_sample("twin", "truth", 1.0, _truth(base, position))
    out += view.on_sample("twin", "arm_encoders", 1.0, {"angles_rad": Q_ARM, "stamp_s": 1.0})
    pose = _world_pose(_latest_transforms(out), "pen_tip")
    assert np.allclose(pose.translation, position, atol=1e-6)
    x, y, z, w = quaternion
    assert np.allclose(pose.rotation, pin.Quaternion(w, x, y, z).matrix(), atol=1e-6)
    stamps = {(t["timestamp"]["seconds"], t["timestamp"]["nanos"]) for t in _latest_transforms(out).values()}
    assert stamps == {(1, 0)}


def test_without_a_twin_the_frames_come_from_odometry_and_joint_state(twin_pen):
    base, position, _ = twin_pen
    view = make_view(None)
    out = view.on_sample("locomotion", "odometry", 2.0, {"x_m": base[0], "y_m": base[1], "theta_rad": base[2],
                                                        "v_mps": 0.0, "omega_radps": 0.0, "stamp_s": 2.0})
    out += view.on_sample("arm", "joint_state", 2.0, {"q_rad": Q_ARM, "dq_radps": [0.0] * 6, "stamp_s": 2.0})
    assert np.allclose(_world_pose(_latest_transforms(out), "pen_tip").translation, position, atol=1e-6)


def test_once_the_twin_speaks_odometry_moves_no_frame(twin_pen):
    base, position, _ = twin_pen
    view = make_view(None)
    view.on_sample("twin", "truth", 1.0, _truth(base, position))
    later = view.on_sample("locomotion", "odometry", 2.0, {"x_m": 9.0, "y_m": 9.0, "theta_rad": 0.0, "v_mps": 0.0,
                                                          "omega_radps": 0.0, "stamp_s": 2.0})
    later += view.on_sample("arm", "joint_state", 2.0, {"q_rad": [0.0] * 6, "dq_radps": [0.0] * 6, "stamp_s": 2.0})
    assert _decoded(later, TF) == []


def test_every_joint_of_the_urdf_is_a_frame_from_its_parent_link():
    view = make_view(None)
    joints = {(j.find("parent").get("link"), j.find("child").get("link"))
              for j in ET.fromstring(view.robot_description()).iter("joint")}
    out = view.on_sample("twin", "truth", 0.0, _truth(BASE, [0.0, 0.0, 0.0]))
    out += view.on_sample("twin", "arm_encoders", 0.0, {"angles_rad": Q_ARM, "stamp_s": 0.0})
    frames = {(t["parent_frame_id"], child) for child, t in _latest_transforms(out).items()}
    assert frames == joints | {(WORLD_FRAME, "base_link")}
    assert len(joints) == 12


def test_frames_are_sent_at_a_bounded_rate():
    view = make_view(None)
    times = np.arange(0.0, 1.0, 0.005)  # one second of 200 Hz encoders
    sent = [t for t in times if view.on_sample("twin", "arm_encoders", t, {"angles_rad": Q_ARM, "stamp_s": t})]
    assert 45 <= len(sent) <= 51  # 50 Hz
    assert sent[0] == 0.0


def test_the_scene_shows_the_twins_board_and_the_message_placed_on_the_believed_one():
    deployment = load("deploy/blackboard.toml", ["component.twin.params.board_pose=[2.5, 0.5, 0.3]",
                                                 "mission.args.message=HI", "mission.args.board=[2.2, 0.4, 0.3]"])
    view = load_view(deployment.foxglove.view, deployment)
    (topic, update), = view.start(0.0)
    assert topic == SCENE
    entities = {e["id"]: e for e in decode(type(update).get_schema(), update.encode())["entities"]}
    assert set(entities) == {"board", "glyphs", "ink", "force"}
    cube, = entities["board"]["cubes"]
    into = np.array([np.cos(0.3), np.sin(0.3), 0.0])
    centre = np.array([2.5, 0.5, 1.2]) + 0.05 / 2 * into  # half a thickness behind the surface
    assert np.allclose([cube["pose"]["position"][k] for k in "xyz"], centre)
    assert cube["pose"]["orientation"]["z"] == pytest.approx(np.sin(0.15))
    assert (cube["size"]["x"], cube["size"]["y"], cube["size"]["z"]) == (0.05, 2.0, 1.0)
    glyphs = entities["glyphs"]["lines"]
    assert len(glyphs) == len(message_strokes("HI", 0.05))
    believed = np.array([2.2, 0.4, 1.2])
    for line in glyphs:
        points = np.array([[p[k] for k in "xyz"] for p in line["points"]])
        depth = (points - believed) @ into  # on the believed board (just in front of it)
        assert np.all(np.abs(depth + 1e-3) < 1e-9)
        assert np.all(np.abs(points[:, 2] - 1.2) <= 0.05 / 2 + 1e-9)
    assert entities["ink"]["lines"] == [] and entities["force"]["arrows"] == []


def _scenes(emitted):
    return [{e["id"]: e for e in m["entities"]} for m in _decoded(emitted, SCENE)]


def test_ink_grows_only_in_contact_and_at_a_bounded_rate():
    view = make_view(None)
    out, t = [], 0.0
    pressing = [(0.0, 0.0, 4.0)]
    for i in range(400):  # 2 s: 0.5 s free, 1 s in contact, 0.5 s free, 5 mm of travel per 0.1 s
        t = i * 0.005
        in_contact = 100 <= i < 300
        pen = [1.99, 0.01 * t * 5, 1.2 + (0.0 if in_contact else 0.02)]
        out += view.on_sample("twin", "truth", t, _truth([0.0, 0.0, 0.0], pen, pressing[0] if in_contact else (0, 0, 0)))
    scenes = _scenes(out)
    assert len(scenes) <= 2.0 / SCENE_PERIOD_S + 1
    ink = [np.array([[p[k] for k in "xyz"] for p in line["points"]]) for line in scenes[-1]["ink"]["lines"]]
    assert len(ink) == 1
    assert np.allclose(ink[0][:, 2], 1.2)  # the pen's height in contact only
    assert ink[0][0, 1] == pytest.approx(0.05 * 100 * 0.005) and ink[0][-1, 1] == pytest.approx(0.05 * 299 * 0.005)
    assert np.all(np.diff(ink[0][:-1, 1]) >= INK_STEP_M - 1e-12)
    before = [s for s in scenes if s["ink"]["lines"] == []]
    assert before, "no scene before the contact"


def test_the_force_is_an_arrow_at_the_pen():
    view = make_view(None)
    pen = [1.99, 0.1, 1.2]
    view.on_sample("twin", "truth", 0.0, _truth([0.0, 0.0, 0.0], pen))
    out = view.on_sample("force", "wrench", 0.2, {"force_n": [5.0, 0.0, 0.0], "torque_nm": [0.0] * 3, "stamp_s": 0.2})
    arrow, = _scenes(out)[-1]["force"]["arrows"]
    assert [arrow["pose"]["position"][k] for k in "xyz"] == pytest.approx(pen)
    assert arrow["shaft_length"] == pytest.approx(0.1)
    o = arrow["pose"]["orientation"]
    assert pin.Quaternion(o["w"], o["x"], o["y"], o["z"]).matrix() @ [1, 0, 0] == pytest.approx([1, 0, 0])
    released = view.on_sample("force", "wrench", 0.4, {"force_n": [0.0] * 3, "torque_nm": [0.0] * 3, "stamp_s": 0.4})
    assert _scenes(released)[-1]["force"]["arrows"] == []


def _state(transitions, outcome="running", mode="INIT") -> dict:
    return {"mission": "blackboard", "mode": mode, "outcome": outcome, "reason": "", "stroke": 0, "strokes": 1,
            "entered_s": 0.0, "board": [2.0, 0.0, 1.2, 0.0], "board_bound_m": 0.05, "yaw_bound_rad": 0.1,
            "force_offset_n": [0.0] * 3, "transitions": transitions, "plan": [],
            "strokes_ab": [[[0.0, 0.0], [0.01, 0.0]]], "stamp_s": 0.0}


def _transition(source, target, when="start") -> dict:
    return {"source": source, "target": target, "when": when, "stroke": 0, "entered_s": 0.0, "t_s": 0.0,
            "planned_s": 0.0, "earliest_s": 0.0, "latest_s": 0.0, "reason": ""}


def test_a_log_line_for_each_transition_of_the_mission():
    view = make_view(None)
    first = [_transition("INIT", "MOVE")]
    both = first + [_transition("MOVE", "NORMAL_STOP", "arrived")]
    logs = []
    for t, state in ((0.0, _state([])), (1.0, _state(first, mode="MOVE")), (1.5, _state(first, mode="MOVE")),
                     (2.0, _state(both, "normal_stop", "NORMAL_STOP"))):
        logs += [(t, m) for m in _decoded(view.on_sample("supervisor", "mission_state", t, state), LOG)]
    assert [(t, m["message"]) for t, m in logs] == [
        (0.0, "mission blackboard: starts in INIT"), (1.0, "INIT -> MOVE (start), stroke 0"),
        (2.0, "MOVE -> NORMAL_STOP (arrived), stroke 0"), (2.0, "mission blackboard: normal stop")]
    assert {m["timestamp"]["seconds"] for t, m in logs} == {0, 1, 2}
    assert logs[-1][1]["level"] == fm.LogLevel.Info.value


def test_the_glyphs_follow_the_mission_state():
    view = make_view(None)
    moved = _state([])
    moved["board"] = [2.1, 0.0, 1.2, 0.0]
    glyphs = _scenes(view.on_sample("supervisor", "mission_state", 5.0, moved))[-1]["glyphs"]["lines"]
    assert len(glyphs) == 1 and glyphs[0]["points"][0]["x"] == pytest.approx(2.1 - 1e-3)


@pytest.mark.parametrize("port, value", [
    ("truth", {"base": [0.0, 0.0]}), ("truth", None), ("arm_encoders", {"angles_rad": ["a"] * 6}),
    ("truth", {"base": [0.0, 0.0, float("nan")], "pen_position": [0, 0, 0], "contact_force_n": [0, 0, 0]}),
])
def test_a_value_not_of_the_ports_type_shows_nothing(port, value):
    assert make_view(None).on_sample("twin", port, 0.0, value) == []


def test_a_mission_state_not_of_its_type_shows_nothing():
    state = _state([{"source": "INIT"}])
    assert make_view(None).on_sample("supervisor", "mission_state", 0.0, state) == []


def test_the_urdf_names_no_file():
    view = make_view(None)
    assert "<mesh" not in view.robot_description()
    assert view.asset("package://h2bis/description/h2bis.urdf") is None


def test_without_a_twin_the_ink_and_the_arrow_come_from_the_frames_and_the_measured_force(twin_pen):
    base, position, _ = twin_pen
    view = make_view(None)
    view.on_sample("locomotion", "odometry", 0.0, {"x_m": base[0], "y_m": base[1], "theta_rad": base[2],
                                                  "v_mps": 0.0, "omega_radps": 0.0, "stamp_s": 0.0})
    out = []
    for i, (q2, force) in enumerate([(0.45, 0.3), (0.5, 4.0), (0.51, 4.0), (0.52, 4.0), (0.53, 0.3)]):
        t = 0.2 * i
        q = [Q_ARM[0], q2, *Q_ARM[2:]]
        out += view.on_sample("arm", "joint_state", t, {"q_rad": q, "dq_radps": [0.0] * 6, "stamp_s": t})
        out += view.on_sample("force", "wrench", t, {"force_n": [0.0, 0.0, force], "torque_nm": [0.0] * 3, "stamp_s": t})
    first = _scenes(out)[1]  # after the first contact, the arm as the twin had it: the arrow at its pen tip
    assert first["force"]["arrows"][0]["shaft_length"] == pytest.approx(4.0 * 0.02)
    arrow, = first["force"]["arrows"]
    assert [arrow["pose"]["position"][k] for k in "xyz"] == pytest.approx(list(position), abs=1e-6)
    ink, = _scenes(out)[-1]["ink"]["lines"]
    assert len(ink["points"]) == 3  # the three samples at 4 N, none at 0.3 N
