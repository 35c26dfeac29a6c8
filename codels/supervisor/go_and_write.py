"""Codels of the supervisor's GoAndWrite activity: the mission file run as a hybrid automaton.

``start`` reads the mission file (:mod:`codels.supervisor.mission.automaton`), places the message on the
believed board and makes the run (:func:`codels.supervisor.mission.execution.start`); ``main`` runs one
period of the automaton (:func:`codels.supervisor.mission.execution.step`), writes the commands, the
telemetry and, whenever the mode changes, the ``mission_state``; the activity ends with the
normal stop, or, in the premature stop, keeps commanding zero for :data:`SAFE_HOLD_S` (the robot
comes to rest under the supervisor's eyes, its actuator loops braking) and then throws
``premature_stop{reason}``; ``stop`` (interrupted) commands zero too.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from codels.supervisor.mission.automaton import MissionError, load
from codels.supervisor.mission.font import message_strokes
from codels.supervisor.codels import read_sense, schemes_for, write_commands, write_zero_commands
from genomz.model import Throw

if TYPE_CHECKING:
    from codels.supervisor.mission.board_estimate import BoardEstimate
    from codels.supervisor.mission.execution import MissionRun
    from codels.supervisor.schemes import Board

# The mission's execution and the schemes (Pinocchio) are imported in the codels that use them:
# components/supervisor.py imports this module, and a declaration loads no heavy library.

__all__ = ["go_and_write_start", "go_and_write_main", "go_and_write_stop", "mission_state", "mission_path"]

PROJECT_ENV = "GENOMZ_PROJECT"
"""The deployment's project root, which the launcher hands the processes it starts (docs/deployment.md)."""
SAFE_HOLD_S = 1.0
"""How long the premature stop keeps commanding zero before the activity throws, s."""
INPUT_PARAMETERS = ("force_n", "writing_speed_mps", "contact_speed_mps", "board_uncertainty_m",
                    "board_uncertainty_rad")
"""GoAndWrite inputs that override the mission file's parameters of the same name (when it has them)."""


def mission_path(name: str) -> Path:
    """A mission file: as given (absolute, or relative to the current folder), else relative to
    the root of the deployment's project (``deploy/missions/blackboard.toml``)."""
    path = Path(name)
    project = os.environ.get(PROJECT_ENV)
    return path if path.is_absolute() or path.exists() or not project else Path(project) / path


def _mission(input):
    try:
        mission = load(mission_path(input.mission_file))
        return mission.with_parameters({k: getattr(input, k) for k in INPUT_PARAMETERS if k in mission.parameters})
    except MissionError as e:
        raise Throw("bad_mission", reason=str(e)) from None


def _estimate(input, mission, pen_distance_m: float) -> BoardEstimate:
    """The believed board and its bounds: the pose's, plus odometry's error over the drive."""
    from codels.supervisor.mission.board_estimate import BoardEstimate
    from codels.supervisor.schemes import Board
    x, y, yaw = input.board
    q = mission.parameters
    offset = q["board_uncertainty_m"] + q["odometry_error"] * max(pen_distance_m, 0.0)
    return BoardEstimate(Board.from_pose(x, y, yaw, input.board_height_m), offset,
                         q["board_uncertainty_rad"], q["contact_point_error_m"])


def go_and_write_start(ids, input, port, local, clock) -> str:
    """Read the mission, place the message, start in the mission's initial mode (zero commands)."""
    from codels.supervisor.mission import execution
    from codels.supervisor.mission.planner import place_message
    from codels.supervisor.schemes import SchemeFault
    mission = _mission(input)
    strokes = place_message(message_strokes(input.message, input.letter_height_m), input.letter_height_m)
    if not strokes:
        raise Throw("bad_mission", reason=f"nothing to write in {input.message!r}")
    x, y, _ = input.board
    try:  # odometry's error grows with the distance to drive: from where the pen is, if known
        pen = read_sense(ids, port, clock, need_wrench=False).kin.xi[:3, 3]
        distance = float(np.hypot(pen[0] - x, pen[1] - y))
    except SchemeFault:
        distance = float(np.hypot(x, y))
    now = clock.now_s()
    local.run = execution.start(mission, _estimate(input, mission, distance), strokes, now,
                                ids.stiffness_estimate_n_per_m, input.approach_speed_scale)
    write_zero_commands(port, now)
    ids.scheme = "hold"
    port.mission_state.write(mission_state(local.run, now))
    return "main"


def go_and_write_main(ids, port, local, output, clock) -> str:
    """One period of the mission: sense, automaton step, commands, telemetry, state."""
    from codels.supervisor.mission import execution
    from codels.supervisor.schemes import SchemeFault, telemetry
    run: MissionRun = local.run
    now = clock.now_s()
    schemes = schemes_for(ids.force_gain_per_s, ids.stiffness_estimate_n_per_m)
    try:
        sense = read_sense(ids, port, clock, need_wrench=True)
    except SchemeFault as fault:
        run, changed = execution.sensing_failed(run, now, fault.detail.get("port", "?"), fault.detail.get("age_s"),
                                                gone=fault.name == "writer_lost")
        write_zero_commands(port, now)
        return _after(ids, port, local, output, run, changed, now)
    try:
        run, out = execution.step(schemes, run, sense)
    except BaseException:
        write_zero_commands(port, now)
        ids.scheme = "idle"
        raise
    if run.finished:
        write_zero_commands(port, now)
    else:
        write_commands(port, schemes, out.u, now)
    port.telemetry.write(telemetry(schemes, out.scheme, execution.unbiased(run, sense), run.board,
                                   out.xi_desired, out.f_desired))
    return _after(ids, port, local, output, run, out.changed, now)


def _after(ids, port, local, output, run: MissionRun, changed: bool, now: float) -> str:
    local.run = run
    ids.scheme = "idle" if run.finished else (run.mode_decl.scheme or "idle")
    if changed:
        port.mission_state.write(mission_state(run, now))
    if not run.finished:
        return "pause::main"
    if run.outcome == "premature_stop":
        if now - run.entered_s < SAFE_HOLD_S - 1e-9:
            return "pause::main"  # the safe state: zero commands, every period
        raise Throw("premature_stop", reason=run.reason, mode=run.history[-1].source if run.history else run.mode,
                    t_s=run.entered_s)
    output.outcome = run.outcome
    output.strokes_written = run.strokes_written
    output.duration_s = now - (run.history[0].entered_s if run.history else now)
    output.transitions = len(run.history)
    output.board = _pose(run.board)
    return "ether"


def go_and_write_stop(ids, port, local, clock) -> str:
    """Interrupted: zero commands; the mission state says so."""
    from codels.supervisor.mission import execution
    now = clock.now_s()
    write_zero_commands(port, now)
    ids.scheme = "idle"
    if local.run is not None and not local.run.finished:
        local.run = execution.interrupted(local.run, now)
        port.mission_state.write(mission_state(local.run, now))
    return "ether"


# -- the mission_state port -------------------------------------------------------------------------
def _pose(board: Board) -> list[float]:
    """``[x, y, z, yaw]``: the board's surface point and the yaw of its inward normal."""
    inward = -board.normal
    return [*map(float, board.point_m), float(np.arctan2(inward[1], inward[0]))]


def mission_state(run: MissionRun, now_s: float) -> dict:
    """The ``mission_state`` port value (components/supervisor.py declares its type)."""
    estimate = run.plan.estimate
    board = run.board
    return {
        "mission": run.mission.name, "mode": run.mode, "outcome": run.outcome, "reason": run.reason,
        "stroke": run.stroke, "strokes": len(run.plan.strokes), "entered_s": float(run.entered_s),
        "board": _pose(board),
        "board_bound_m": float(estimate.normal_bound_m(estimate.along_m(board.point_m))),
        "yaw_bound_rad": float(estimate.yaw_bound()),
        "force_offset_n": [float(x) for x in run.offset[:3]],
        "transitions": [{"source": r.source, "target": r.target, "when": r.when, "stroke": r.stroke,
                         "entered_s": r.entered_s, "t_s": r.t_s, "planned_s": r.planned_s,
                         "earliest_s": r.window_s[0], "latest_s": r.window_s[1], "reason": r.reason}
                        for r in run.history],
        "plan": [{"mode": i.mode, "stroke": i.stroke, "start_s": i.start_s, "end_s": i.end_s,
                  "earliest_s": i.window_s[0], "latest_s": i.window_s[1]} for i in run.plan.schedule],
        "strokes_ab": [[[float(a), float(b)] for a, b in s] for s in run.plan.strokes],
        "stamp_s": float(now_s),
    }
