"""The perfect plan: from the mission file, its parameters and the believed board, the modes the
mission should go through, each with its set-points, its nominal duration and the time window of
its exit (pure numpy; no sensing).

:func:`plan` walks the automaton from a mode along its planned exits
(:func:`codels.supervisor.mission.automaton.planned_exit`) until a final mode, predicting the pen's pose at
each step, and gives every mode instance its planned quantities (:data:`automaton.PLANNED`):

==========  =======================================================================================
scheme      duration, and the window of the exit (both in time since the mode's entry)
==========  =======================================================================================
hold        ``duration``; exit in ``[d, d + sensor_startup_s]`` (waiting for sensors) or
            ``[d, d + settle_s]``
move_to     the minimum-jerk move from the predicted pose to the target at the set peak speed;
            ``[d, d + settle_s]``. The target is the pen facing the board at the stroke's first
            point, ``standoff_m`` in front of it: the board's normal uncertainty there
            (:meth:`BoardEstimate.normal_bound_m`) plus ``clearance_m``, at least ``min_standoff_m``
approach    contact after ``d / v + ramp / 2`` (distance ``d`` to the believed surface at speed
            ``v``), window ``[(d - u) / v + ramp / 2, (d + u) / v + ramp / 2 + detection_delay_s]``
            with ``u`` the normal uncertainty at the pen's point
track       a dwell (``duration``) or the stroke's trapezoidal profile (speed,
            ``writing_accel_mps2``) from the pen's point; ``[d, d + settle_s]``
lift        the minimum-jerk lift of ``distance`` at the set peak speed; ``[d, d + settle_s]``
==========  =======================================================================================

Thresholds are the mission file's (:meth:`Mission.quantities`). Every transition the mission
takes is a plan update: the rest of the plan is recomputed from where the pen is, when, and on
the board as then believed (re-estimated from the contacts), so windows shrink as the board
becomes better known. The message is placed centred on the believed board point, reading from
the viewer's left to right (along ``-a``: board coordinate ``a`` points to the robot's left).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from codels.supervisor.mission.automaton import Mission, Mode, Transition, planned_exit
from codels.supervisor.mission.board_estimate import BoardEstimate
from codels.supervisor.schemes import Board, pen_facing_board
from codels.supervisor.trajectories import pose_trajectory, trapezoid_duration_s

__all__ = ["Instance", "MissionPlan", "plan", "place_message", "planned_contacts", "decimated", "setpoint", "APPROACH_RAMP_S", "MAX_RATE_RADPS",
           "MIN_MOVE_S", "MIN_LIFT_S"]

APPROACH_RAMP_S = 0.2
"""The approach scheme's speed ramp (``plan_approach``'s default)."""
MAX_RATE_RADPS = 0.5
"""Peak pen turn rate of the free moves."""
MIN_MOVE_S = 0.5
MIN_LIFT_S = 0.2


@dataclass(frozen=True)
class Instance:
    """One mode of the plan: ``mode`` for stroke ``stroke``, planned to start at ``start_s``
    (mission clock, s) from the pen pose ``start_pose`` and to end at ``end_pose`` (4x4, world)
    through ``exit``; ``quantities``: its planned ones (duration_s, window_start_s,
    window_end_s, standoff_m); ``goal``: the pose a move aims at, ``path``: the stroke a track
    follows (board coordinates)."""

    mode: str
    stroke: int
    start_s: float
    start_pose: np.ndarray
    end_pose: np.ndarray
    quantities: Mapping[str, float]
    exit: Transition | None
    goal: np.ndarray | None = None
    path: np.ndarray | None = None

    @property
    def duration_s(self) -> float:
        return self.quantities["duration_s"]

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    @property
    def window_s(self) -> tuple[float, float]:
        """The exit's window, mission clock (s)."""
        return (self.start_s + self.quantities["window_start_s"], self.start_s + self.quantities["window_end_s"])


@dataclass(frozen=True)
class MissionPlan:
    """The plan from now on: ``schedule[0]`` is the mode the mission is in (or enters)."""

    mission: Mission
    estimate: BoardEstimate
    strokes: tuple[np.ndarray, ...]
    quantities: Mapping[str, float]
    schedule: tuple[Instance, ...] = field(default_factory=tuple)

    @functools.cached_property
    def board(self) -> Board:
        """The board as believed by this plan (computed once: its frame is used every period)."""
        return self.estimate.board()

    @property
    def current(self) -> Instance:
        return self.schedule[0]

    def values(self) -> dict[str, float]:
        """Every quantity of the current mode: the mission's and its planned ones."""
        return {**self.quantities, **self.current.quantities}


def place_message(strokes_uv: list[np.ndarray], letter_height_m: float) -> tuple[np.ndarray, ...]:
    """Font strokes ``(u, v)`` (u to the reader's right, v up, from the baseline's left end) as
    board coordinates ``(a, b)`` centred on the board point: ``a = -(u - width / 2)``,
    ``b = v - height / 2``."""
    if not strokes_uv:
        return ()
    width = max(float(s[:, 0].max()) for s in strokes_uv)
    return tuple(np.column_stack((-(s[:, 0] - width / 2.0), s[:, 1] - letter_height_m / 2.0)) for s in strokes_uv)


def plan(mission: Mission, estimate: BoardEstimate, strokes: tuple[np.ndarray, ...], mode: str, stroke: int,
         t_s: float, pen_pose: np.ndarray | None) -> MissionPlan:
    """The plan from ``mode`` (working on stroke ``stroke``) entered at ``t_s`` with the pen at
    ``pen_pose``, to a final mode. Without a pen pose (the sensors are not up yet) the plan
    holds only the current mode, which must be a ``hold``: the rest waits for the sensors."""
    quantities = mission.quantities()
    if pen_pose is None:
        if mission.modes[mode].scheme != "hold":
            raise ValueError(f"mode {mode}: only a hold can be planned before the pen's pose is known")
        p = MissionPlan(mission, estimate, strokes, quantities)
        inst = _instance(mission.modes[mode], stroke, t_s, np.eye(4), p.board, estimate, strokes, quantities,
                         planned_exit(mission, mode, {"strokes_left": float(len(strokes) - stroke - 1)}, quantities))
        return dataclasses.replace(p, schedule=(inst,))
    board = estimate.board()
    schedule: list[Instance] = []
    pose = np.array(pen_pose, float)
    known = estimate
    limit = 8 * (len(strokes) + 2) + len(mission.modes)
    while not mission.modes[mode].final:
        if len(schedule) > limit:
            raise ValueError(f"{mission.file}: the plan does not reach a final mode (a cycle through {mode}?)")
        strokes_left = {"strokes_left": float(len(strokes) - stroke - 1)}
        exit_ = planned_exit(mission, mode, strokes_left, quantities)
        inst = _instance(mission.modes[mode], stroke, t_s, pose, board, known, strokes, quantities, exit_)
        schedule.append(inst)
        t_s, pose = inst.end_s, inst.end_pose
        if exit_.update_board:  # the board will be better known from here on: the plan expects it
            known = known.with_points(planned_contacts(inst, board))
        if mission.modes[mode].advance_stroke:
            stroke += 1
        mode = exit_.target
    schedule.append(Instance(mode, stroke, t_s, pose, pose, {"duration_s": 0.0, "window_start_s": 0.0,
                                                             "window_end_s": 0.0}, None))
    return MissionPlan(mission, estimate, strokes, quantities, tuple(schedule))


TRACE_POINTS_PER_STROKE = 10
"""Points of a written stroke the board estimate takes (they are not independent)."""


def planned_contacts(inst: Instance, board: Board) -> np.ndarray:
    """Where the plan expects the pen to have touched the board during ``inst``: the surface
    point of a contact, or points along a written stroke (n, 3), world."""
    if inst.path is not None and len(inst.path) > 1:
        return board.to_world(decimated(inst.path, TRACE_POINTS_PER_STROKE))
    return board.to_world(board.coordinates(inst.end_pose[:3, 3])[None])


def decimated(points: np.ndarray, count: int) -> np.ndarray:
    """``count`` points spread evenly by arc length along the polyline ``points`` (n, d)."""
    arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))))
    if arc[-1] <= 0.0:
        return points[:1]
    at = np.linspace(0.0, arc[-1], count)
    return np.column_stack([np.interp(at, arc, points[:, k]) for k in range(points.shape[1])])


# -- one mode instance ------------------------------------------------------------------------------
def setpoint(mode: Mode, key: str, q: Mapping[str, float]) -> float:
    """The value of set-point ``key`` of ``mode`` given the quantities ``q``."""
    setpoint = mode.setpoints[key]
    return float(q[setpoint]) if isinstance(setpoint, str) else float(setpoint)


def _standoff_m(estimate: BoardEstimate, board: Board, ab_m: np.ndarray, q: Mapping[str, float]) -> float:
    point = board.to_world(np.asarray(ab_m)[None])[0]
    bound = estimate.normal_bound_m(estimate.along_m(point))
    return max(q["min_standoff_m"], bound + q["clearance_m"])


def _stroke_start(strokes: tuple[np.ndarray, ...], stroke: int) -> np.ndarray:
    return strokes[min(stroke, len(strokes) - 1)][0] if strokes else np.zeros(2)


def _instance(mode: Mode, stroke: int, t_s: float, pose: np.ndarray, board: Board, estimate: BoardEstimate,
              strokes: tuple[np.ndarray, ...], q: Mapping[str, float], exit_: Transition) -> Instance:
    settle = q["settle_s"]
    planned = {"standoff_m": _standoff_m(estimate, board, _stroke_start(strokes, stroke), q)}
    goal = path = None
    end = pose
    if mode.scheme == "hold":
        d = setpoint(mode, "duration", q)
        window = (d, d + (q["sensor_startup_s"] if mode.wait_for_sensors else settle))
    elif mode.scheme == "move_to":
        goal = pen_facing_board(board, _stroke_start(strokes, stroke), setpoint(mode, "standoff", {**q, **planned}))
        d = pose_trajectory(pose, goal, 0.0, setpoint(mode, "speed", q), MAX_RATE_RADPS, MIN_MOVE_S).duration_s
        window, end = (d, d + settle), goal
    elif mode.scheme == "approach":
        d, window, end = _approach(mode, pose, board, estimate, q)
    elif mode.scheme == "track":
        d, path, end = _track(mode, stroke, pose, board, strokes, q)
        window = (d, d + settle)
    else:  # lift
        distance = setpoint(mode, "distance", {**q, **planned})
        d = pose_trajectory(pose, _lifted(pose, board, distance), 0.0, setpoint(mode, "speed", q), 1.0,
                            MIN_LIFT_S).duration_s
        window, end = (d, d + settle), _lifted(pose, board, distance)
    planned.update(duration_s=d, window_start_s=window[0], window_end_s=window[1])
    return Instance(mode.name, stroke, t_s, pose, end, planned, exit_, goal, path)


def _lifted(pose: np.ndarray, board: Board, distance_m: float) -> np.ndarray:
    out = pose.copy()
    out[:3, 3] += distance_m * board.normal
    return out


def _approach(mode: Mode, pose: np.ndarray, board: Board, estimate: BoardEstimate,
              q: Mapping[str, float]) -> tuple[float, tuple[float, float], np.ndarray]:
    speed = setpoint(mode, "speed", q)
    distance = max(board.signed_distance_m(pose[:3, 3]), 0.0)
    uncertainty = estimate.normal_bound_m(estimate.along_m(pose[:3, 3]))
    ramp = APPROACH_RAMP_S / 2.0
    window = (max((distance - uncertainty) / speed + ramp, 0.0),
              (distance + uncertainty) / speed + ramp + q["detection_delay_s"])
    end = pose.copy()
    end[:3, 3] -= distance * board.normal
    return distance / speed + ramp, window, end


def _track(mode: Mode, stroke: int, pose: np.ndarray, board: Board, strokes: tuple[np.ndarray, ...],
           q: Mapping[str, float]) -> tuple[float, np.ndarray, np.ndarray]:
    here = board.coordinates(pose[:3, 3])
    if mode.setpoints["target"] == "here":
        return setpoint(mode, "duration", q), here[None], pose
    path = np.vstack((here, strokes[stroke])) if strokes else here[None]
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    d = trapezoid_duration_s(length, setpoint(mode, "speed", q), q["writing_accel_mps2"])
    end = pose.copy()
    end[:3, 3] = board.to_world(path[-1:])[0]
    return d, path, end
