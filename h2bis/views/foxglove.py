"""H2bis as Foxglove shows it: the robot view of :mod:`genomz.foxglove.view` (a deployment's
``[foxglove] view = "h2bis.views.foxglove"``).

- ``/robot_description``: ``h2bis/description/h2bis.urdf`` (it names no mesh file: every shape is a primitive).
- ``/tf``: ``world -> base_link`` from the twin's truth (``twin/truth`` base), else from the
  odometry; every other joint of the URDF (parent link -> child link) from the arm's angles
  (``twin/arm_encoders``, else ``arm/joint_state``) through the Pinocchio model of
  :mod:`codels.control.model`. Once a twin sample was seen the twin's ports are the only
  source. The wheels are drawn at angle 0 (the model locks them; their shapes are round).
- ``/scene``: the board (the twin's), the glyphs to write (the message placed on the believed
  board: the mission's arguments at start, then each ``supervisor/mission_state``), the ink (the
  twin's pen tip while its contact force is non-zero; without a twin, the frames' pen tip while
  the measured force is :data:`CONTACT_N` or more) and the force the pen exerts (the
  ``force/wrench`` measurement, else the twin's contact force) as an arrow at the pen tip. Each
  update holds the whole scene, so the last one before any instant shows it all (a Foxglove
  seek), and is sent at most every :data:`SCENE_PERIOD_S` of clock time, when it changed.
- ``/log``: the mission's start, each of its transitions and its end.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Any

import foxglove.messages as fm
import numpy as np
import pinocchio as pin

from codels.control.kinematics import pen_pose
from codels.control.model import configuration, load_h2bis
from codels.supervisor.mission.font import message_strokes
from codels.supervisor.mission.planner import place_message
from codels.supervisor.schemes import Board
from genomz.foxglove.view import LOG, SCENE, TF, Emitted
from h2bis.board import BoardParams, twin_board
from h2bis.description import urdf_path
from h2bis.services import GO_AND_WRITE_INPUTS

__all__ = ["make_view", "H2bisView", "TRUTH", "ARM_ENCODERS", "ODOMETRY", "JOINT_STATE", "WRENCH", "MISSION_STATE",
           "WORLD_FRAME", "TF_PERIOD_S", "SCENE_PERIOD_S", "INK_STEP_M"]

TRUTH, ARM_ENCODERS = "twin/truth", "twin/arm_encoders"
ODOMETRY, JOINT_STATE = "locomotion/odometry", "arm/joint_state"
WRENCH, MISSION_STATE = "force/wrench", "supervisor/mission_state"
WORLD_FRAME = "world"
TF_PERIOD_S = 0.02
"""Frames are sent at most this often (clock time, s), per source: 50 Hz of a 200 Hz twin."""
SCENE_PERIOD_S = 0.1
"""The scene is sent at most this often (clock time, s)."""
INK_STEP_M = 1e-3
"""The ink keeps a point when the pen moved this far from the last one kept, m."""
ARROW_M_PER_N = 0.02
"""Force arrow length per newton, m/N (the nominal 5 N is 10 cm)."""
CONTACT_N = 1.0
"""Without a twin, the pen writes while the measured force is this or more, N (the approach's
contact threshold)."""
MIN_ARROW_N = 0.1
"""Smaller forces draw no arrow, N."""
GLYPH_LIFT_M = 1e-3
"""The glyphs float this far in front of the board surface, so that they never hide in it, m."""

BOARD_COLOR = fm.Color(r=0.93, g=0.93, b=0.88, a=1.0)
GLYPH_COLOR = fm.Color(r=0.55, g=0.7, b=0.95, a=0.7)
INK_COLOR = fm.Color(r=0.05, g=0.1, b=0.45, a=1.0)
FORCE_COLOR = fm.Color(r=0.9, g=0.15, b=0.1, a=1.0)


def make_view(deployment: Any | None) -> "H2bisView":
    """The H2bis view of ``deployment`` (None: the defaults of the twin and of GoAndWrite)."""
    return H2bisView(twin_board(deployment), planned_glyphs(deployment))


# -- what the deployment says -------------------------------------------------------------------------
def _writes(deployment: Any) -> bool:
    return deployment.mission is not None and deployment.mission.call == "supervisor.GoAndWrite"


def _mission_input(deployment: Any | None, name: str) -> Any:
    """A GoAndWrite input as the deployment's mission gives it, else its declared default."""
    args = deployment.mission.args if deployment is not None else {}
    return args.get(name, GO_AND_WRITE_INPUTS[name].default)


def planned_glyphs(deployment: Any | None) -> list[np.ndarray]:
    """The message's strokes (world points, (n, 3) each) placed on the board GoAndWrite believes
    in; none for a deployment whose mission is not GoAndWrite (a mission state brings them)."""
    if deployment is not None and not _writes(deployment):
        return []
    height_m = float(_mission_input(deployment, "letter_height_m"))
    strokes_ab = place_message(message_strokes(str(_mission_input(deployment, "message")), height_m), height_m)
    x, y, yaw = _mission_input(deployment, "board")
    return glyphs_on(Board.from_pose(x, y, yaw, float(_mission_input(deployment, "board_height_m"))), strokes_ab)


def glyphs_on(board: Board, strokes_ab) -> list[np.ndarray]:
    """Strokes in board coordinates as world points, just in front of ``board``."""
    return [board.to_world(np.asarray(s, float)) + GLYPH_LIFT_M * board.normal for s in strokes_ab if len(s)]


# -- frames -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class UrdfJoint:
    parent: str
    child: str


def urdf_joints(urdf: str) -> list[UrdfJoint]:
    """The URDF's tree: one (parent link, child link) per joint, in file order."""
    return [UrdfJoint(j.find("parent").get("link"), j.find("child").get("link"))
            for j in ET.fromstring(urdf).iter("joint")]


class RobotFrames:
    """Every joint's transform (parent link -> child link) at given arm angles, from Pinocchio."""

    def __init__(self, urdf: str):
        self.robot = load_h2bis()
        self.data = self.robot.model.createData()
        self.joints = urdf_joints(urdf)
        self.root = self.joints[0].parent
        self.frame_ids = {name: self.robot.model.getFrameId(name)
                          for j in self.joints for name in (j.parent, j.child)}

    def transforms(self, q_arm: np.ndarray) -> list[tuple[str, str, pin.SE3]]:
        model, data = self.robot.model, self.data
        pin.forwardKinematics(model, data, configuration(0.0, 0.0, 0.0, q_arm))
        pin.updateFramePlacements(model, data)
        placement = {name: data.oMf[i] for name, i in self.frame_ids.items()}
        return [(j.parent, j.child, placement[j.parent].actInv(placement[j.child])) for j in self.joints]

    def base_in_world(self, x_m: float, y_m: float, yaw_rad: float) -> pin.SE3:
        """``world -> base_link``: the axle centre, a wheel radius above the ground."""
        return pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, yaw_rad), np.array([x_m, y_m, self.robot.wheel_radius]))


def timestamp(time_s: float) -> fm.Timestamp:
    ns = max(0, round(time_s * 1e9))
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _vector_and_quaternion(position: np.ndarray, rotation: np.ndarray) -> tuple[fm.Vector3, fm.Quaternion]:
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    return (fm.Vector3(x=float(position[0]), y=float(position[1]), z=float(position[2])),
            fm.Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)))


def _pose(position: np.ndarray, rotation: np.ndarray) -> fm.Pose:
    translation, orientation = _vector_and_quaternion(position, rotation)
    return fm.Pose(position=translation, orientation=orientation)


def _frame_transform(time_s: float, parent: str, child: str, placement: pin.SE3) -> fm.FrameTransform:
    translation, rotation = _vector_and_quaternion(placement.translation, placement.rotation)
    return fm.FrameTransform(timestamp=timestamp(time_s), parent_frame_id=parent, child_frame_id=child,
                             translation=translation, rotation=rotation)


class NotASample(ValueError):
    """A value that is not of its port's type (a recording is hostile input)."""


def _numbers(value: Any, key: str, n: int | None) -> np.ndarray:
    """``value[key]``: ``n`` finite numbers (None: one number)."""
    try:
        out = np.asarray(value[key], float)
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise NotASample(key) from e
    if out.shape != ((n,) if n is not None else ()) or not np.all(np.isfinite(out)):
        raise NotASample(key)
    return out


def _texts(value: Any, *keys: str) -> dict[str, str]:
    try:
        return {k: str(value[k]) for k in keys}
    except (KeyError, TypeError, IndexError) as e:
        raise NotASample(str(keys)) from e


# -- the view ---------------------------------------------------------------------------------------
@dataclass
class _Scene:
    """What the scene shows now."""

    glyphs: list[np.ndarray]
    ink: list[list[np.ndarray]] = field(default_factory=list)
    in_contact: bool = False
    pen_m: np.ndarray | None = None
    """The twin's pen tip, world, m."""
    last_contact_m: np.ndarray | None = None
    """The pen tip at the latest twin sample in contact."""
    force_n: np.ndarray | None = None
    changed: bool = True


class H2bisView:
    """The H2bis robot view (module docstring); one instance per bridge."""

    inputs = (TRUTH, ARM_ENCODERS, ODOMETRY, JOINT_STATE, WRENCH, MISSION_STATE)

    def __init__(self, board: BoardParams, glyphs: list[np.ndarray]):
        self.urdf = urdf_path().read_text()
        self.frames = RobotFrames(self.urdf)
        self.board = board
        self.scene = _Scene(glyphs)
        self.twin_seen = False
        self.measured_force = False
        self.base_pose: np.ndarray | None = None
        """Without a twin: the odometry's x, y (m), yaw (rad)."""
        self.q_arm: np.ndarray | None = None
        """Without a twin: the arm's angles, rad."""
        self.start_logged = False
        self.logged_transitions = 0
        self.outcome = "running"
        self._last_sent_s: dict[str, float] = {}

    def robot_description(self) -> str:
        return self.urdf

    def asset(self, uri: str) -> bytes | None:
        return None  # h2bis/description/h2bis.urdf names no file

    def start(self, time_s: float) -> list[Emitted]:
        self._last_sent_s[SCENE] = time_s
        self.scene.changed = False
        return [(SCENE, self.scene_update(time_s))]

    def on_sample(self, comp: str, port: str, time_s: float, value: Any) -> list[Emitted]:
        """The frames, scene and logs of one sample; a value not of the port's type gives nothing."""
        try:
            return self._on_sample(f"{comp}/{port}", time_s, value)
        except NotASample:
            return []

    def _on_sample(self, name: str, time_s: float, value: Any) -> list[Emitted]:
        out: list[Emitted] = []
        if name in (TRUTH, ARM_ENCODERS):
            self.twin_seen = True
        if name == TRUTH:
            self._truth(value)
            if self._due(name, time_s, TF_PERIOD_S):
                out += self._base_frame(time_s, _numbers(value, "base", 3))
        elif name == ODOMETRY and not self.twin_seen:
            self.base_pose = np.array([_numbers(value, k, None) for k in ("x_m", "y_m", "theta_rad")])
            if self._due(name, time_s, TF_PERIOD_S):
                out += self._base_frame(time_s, self.base_pose)
        elif name == JOINT_STATE and not self.twin_seen:
            self.q_arm = _numbers(value, "q_rad", 6)
            if self._due(name, time_s, TF_PERIOD_S):
                out += self._arm_frames(time_s, self.q_arm)
        elif name == ARM_ENCODERS:
            if self._due(name, time_s, TF_PERIOD_S):
                out += self._arm_frames(time_s, _numbers(value, "angles_rad", 6))
        elif name == WRENCH:
            self.measured_force = True
            force = _numbers(value, "force_n", 3)
            self._force(force)
            if not self.twin_seen:
                self._measured_contact(force)
        elif name == MISSION_STATE:
            out += self._mission_state(time_s, value)
        if self.scene.changed and self._due(SCENE, time_s, SCENE_PERIOD_S):
            self.scene.changed = False
            out.append((SCENE, self.scene_update(time_s)))
        return out

    def _due(self, key: str, time_s: float, period_s: float) -> bool:
        """True (and noted) when ``key`` was last sent ``period_s`` ago or more, or never, or
        in the future (a replay looped)."""
        last = self._last_sent_s.get(key)
        if last is not None and last <= time_s < last + period_s - 1e-9:
            return False
        self._last_sent_s[key] = time_s
        return True

    def _base_frame(self, time_s: float, pose: np.ndarray) -> list[Emitted]:
        """``world -> base_link`` from ``pose``: x, y (m), yaw (rad)."""
        placement = self.frames.base_in_world(*map(float, pose))
        transform = _frame_transform(time_s, WORLD_FRAME, self.frames.root, placement)
        return [(TF, fm.FrameTransforms(transforms=[transform]))]

    def _arm_frames(self, time_s: float, q_rad: np.ndarray) -> list[Emitted]:
        transforms = [_frame_transform(time_s, *t) for t in self.frames.transforms(q_rad)]
        return [(TF, fm.FrameTransforms(transforms=transforms))]

    # -- scene ------------------------------------------------------------------------------------
    def _truth(self, value: dict) -> None:
        pen, force = _numbers(value, "pen_position", 3), _numbers(value, "contact_force_n", 3)
        self.scene.pen_m = pen
        self._contact(pen, bool(np.any(force != 0.0)))
        if not self.measured_force:
            self._force(force)

    def _measured_contact(self, force: np.ndarray) -> None:
        """Without a twin: the pen tip from the frames, in contact while the measured force is
        :data:`CONTACT_N` or more."""
        if self.base_pose is None or self.q_arm is None:
            return
        pen = pen_pose(self.frames.robot, configuration(*self.base_pose, self.q_arm))[:3, 3].copy()
        self.scene.pen_m = pen
        self._contact(pen, float(np.linalg.norm(force)) >= CONTACT_N)

    def _contact(self, pen: np.ndarray, contact: bool) -> None:
        """The ink: a stroke per contact, a point every :data:`INK_STEP_M`, and the last one."""
        if contact:
            self._ink(pen, new_stroke=not self.scene.in_contact)
            self.scene.last_contact_m = pen
        elif self.scene.in_contact:
            self._ink(self.scene.last_contact_m, new_stroke=False, always=True)
        self.scene.in_contact = contact

    def _ink(self, pen: np.ndarray, new_stroke: bool, always: bool = False) -> None:
        ink = self.scene.ink
        if new_stroke:
            ink.append([pen])
        elif always or np.linalg.norm(pen - ink[-1][-1]) >= INK_STEP_M:
            if not np.array_equal(pen, ink[-1][-1]):
                ink[-1].append(pen)
        else:
            return
        self.scene.changed = True

    def _force(self, force: np.ndarray) -> None:
        shown = force if np.linalg.norm(force) >= MIN_ARROW_N else None
        if shown is not None or self.scene.force_n is not None:
            self.scene.changed = True
        self.scene.force_n = shown

    def scene_update(self, time_s: float) -> fm.SceneUpdate:
        """The whole scene now: board, glyphs, ink and force."""
        stamp = timestamp(time_s)

        def entity(id_: str, **primitives) -> fm.SceneEntity:
            return fm.SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id=id_, **primitives)

        return fm.SceneUpdate(entities=[
            entity("board", cubes=[self._board_cube()]),
            entity("glyphs", lines=[_line(g, 0.004, GLYPH_COLOR) for g in self.scene.glyphs]),
            entity("ink", lines=[_line(np.array(s), 0.002, INK_COLOR) for s in self.scene.ink if len(s) > 1]),
            entity("force", arrows=self._force_arrows()),
        ])

    def _board_cube(self) -> fm.CubePrimitive:
        b = self.board
        rotation = pin.utils.rpyToMatrix(0.0, 0.0, b.yaw_rad)
        return fm.CubePrimitive(pose=_pose(b.box_center_m(), rotation), color=BOARD_COLOR,
                                size=fm.Vector3(x=b.thickness_m, y=b.width_m, z=b.height_m))

    def _force_arrows(self) -> list[fm.ArrowPrimitive]:
        force, pen = self.scene.force_n, self.scene.pen_m
        if force is None or pen is None:
            return []
        magnitude = float(np.linalg.norm(force))
        return [fm.ArrowPrimitive(pose=_pose(pen, _x_onto(force / magnitude)), shaft_length=ARROW_M_PER_N * magnitude,
                                  shaft_diameter=0.006, head_length=0.02, head_diameter=0.015, color=FORCE_COLOR)]

    # -- mission ----------------------------------------------------------------------------------
    def _mission_state(self, time_s: float, state: dict) -> list[Emitted]:
        x, y, z, yaw = _numbers(state, "board", 4)
        glyphs = glyphs_on(_believed_board(x, y, yaw, z), _strokes(state))
        if len(glyphs) != len(self.scene.glyphs) or any(
                g.shape != h.shape or not np.allclose(g, h) for g, h in zip(glyphs, self.scene.glyphs)):
            self.scene.glyphs, self.scene.changed = glyphs, True
        return [(LOG, _log(time_s, level, text)) for level, text in self._mission_news(state)]

    def _mission_news(self, state: dict) -> list[tuple[fm.LogLevel, str]]:
        """What the mission did since its last state: started, transitions, ended."""
        s = _texts(state, "mission", "mode", "outcome", "reason")
        transitions = _transitions(state)
        news = []
        if not self.start_logged:
            self.start_logged = True
            news.append((fm.LogLevel.Info, f"mission {s['mission']}: starts in {s['mode']}"))
        if len(transitions) < self.logged_transitions:  # a new mission (or a replay looped)
            self.logged_transitions = 0
        for t in transitions[self.logged_transitions:]:
            level = fm.LogLevel.Warning if t["when"] == "anomaly" else fm.LogLevel.Info
            text = f"{t['source']} -> {t['target']} ({t['when']}), stroke {t['stroke']}"
            news.append((level, text + (f": {t['reason']}" if t["reason"] else "")))
        self.logged_transitions = len(transitions)
        if s["outcome"] != self.outcome:
            self.outcome = s["outcome"]
            if self.outcome != "running":
                level = fm.LogLevel.Info if self.outcome == "normal_stop" else fm.LogLevel.Error
                reason = f": {s['reason']}" if s["reason"] else ""
                news.append((level, f"mission {s['mission']}: {self.outcome.replace('_', ' ')}{reason}"))
        return news


def _believed_board(x_m: float, y_m: float, yaw_rad: float, height_m: float) -> Board:
    try:
        return Board.from_pose(x_m, y_m, yaw_rad, height_m)
    except ValueError as e:
        raise NotASample("board") from e


def _strokes(state: dict) -> list[np.ndarray]:
    """The mission state's strokes, board coordinates (n, 2) each."""
    try:
        strokes = [np.asarray(s, float) for s in state["strokes_ab"]]
    except (KeyError, TypeError, ValueError) as e:
        raise NotASample("strokes_ab") from e
    if any(s.ndim != 2 or s.shape[1] != 2 or not np.all(np.isfinite(s)) for s in strokes):
        raise NotASample("strokes_ab")
    return strokes


def _transitions(state: dict) -> list[dict[str, str]]:
    try:
        return [_texts(t, "source", "target", "when", "stroke", "reason") for t in state["transitions"]]
    except (KeyError, TypeError) as e:
        raise NotASample("transitions") from e


def _log(time_s: float, level: fm.LogLevel, message: str) -> fm.Log:
    return fm.Log(timestamp=timestamp(time_s), level=level, message=message, name="supervisor")


def _line(points_m: np.ndarray, thickness_m: float, color: fm.Color) -> fm.LinePrimitive:
    return fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=thickness_m, color=color,
                            points=[fm.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points_m])


def _x_onto(direction: np.ndarray) -> np.ndarray:
    """A rotation (3x3) taking +x onto the unit vector ``direction`` (an arrow's axis)."""
    return pin.Quaternion.FromTwoVectors(np.array([1.0, 0.0, 0.0]), direction).matrix()
