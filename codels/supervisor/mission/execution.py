"""Running a mission: one control period of the hybrid automaton (pure: state and sense in,
commands and the next state out; no I/O, no clock).

:func:`start` makes a :class:`MissionRun` in the file's initial mode; :func:`step` runs one
period from a :class:`~codels.supervisor.schemes.Sense`, :func:`sensing_failed` one where the
sensors could not be read. A period:

1. removes the force offset measured in the modes that ``measure_force_offset``;
2. steps the mode's control scheme (:data:`codels.supervisor.schemes.STEPS`, or a hold);
3. measures the signals (:data:`codels.supervisor.mission.automaton.SIGNALS`) against the plan;
4. checks the monitor's rules, then the mode's transitions in the file's order; a windowed one
   firing before its window is an anomaly;
5. on a transition: re-estimates the board from the contacts when the transition says
   ``update_board``, replans the rest of the mission from here (:func:`codels.supervisor.mission.planner.plan`)
   and starts the next mode's scheme in the same period, so the commands do not pause.

Anything wrong, a scheme's exception included, ends in the premature-stop mode: zero commands
from then on, the reason kept. ``speed_scale`` multiplies the approach speed that is executed
but not the plan's: a fault injected for tests and benchmarks (an approach made too fast).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from codels.supervisor.mission import monitor
from codels.supervisor.mission.automaton import Mission, Mode, Transition, first_enabled
from codels.supervisor.mission.board_estimate import BoardEstimate
from codels.supervisor.mission.planner import (
    APPROACH_RAMP_S, MAX_RATE_RADPS, TRACE_POINTS_PER_STROKE, Instance, MissionPlan, decimated, plan,
    setpoint,
)
from codels.supervisor.schemes import (
    STEPS, ZERO_U, Board, SchemeFault, Schemes, Sense, Step, plan_approach, plan_lift, plan_move_to, plan_track,
)
from codels.supervisor.trajectories import RampedLine

__all__ = ["MissionRun", "Output", "Record", "start", "step", "sensing_failed", "interrupted", "unbiased",
           "SPEED_WINDOW_S"]

SPEED_WINDOW_S = 0.05
"""Speeds are position differences over this long (encoder quantization: about 1 mm/s)."""
TRACE_PERIOD_S = 0.1
"""While writing, a surface point is kept this often (for the board estimate)."""
MAX_LEAD_IN_M = 0.02
CONTROLLERS = {"free": "free", "still": "near"}
"""A mode's platform use -> the controller of :class:`~codels.supervisor.schemes.Schemes`."""
POSITION_TOLERANCE_M = 1e-3


@dataclass(frozen=True)
class Record:
    """A transition the mission took: from ``source`` (entered at ``entered_s``) to ``target``
    at ``t_s`` (mission clock, s), on ``when``; the window ``window_s`` (absolute) and the
    nominal time ``planned_s`` the plan gave it when ``source`` was entered."""

    source: str
    target: str
    when: str
    stroke: int
    entered_s: float
    t_s: float
    planned_s: float
    window_s: tuple[float, float]
    reason: str = ""


@dataclass(frozen=True)
class Output:
    """One period's commands (``u`` (8,), rad/s), references for the telemetry, the scheme
    that ran, and whether the mode changed (the mission state is then worth publishing)."""

    u: np.ndarray
    xi_desired: np.ndarray
    f_desired: np.ndarray
    scheme: str
    changed: bool


@dataclass(frozen=True)
class MissionRun:
    """Everything the mission carries from one period to the next."""

    mission: Mission
    plan: MissionPlan
    mode: str
    stroke: int
    entered_s: float
    ke_est_n_per_m: float
    speed_scale: float = 1.0
    scheme_plan: Any = None
    reference: Any = None
    """The plan's own trajectory of the pen in this mode (speeds unscaled), for the monitor."""
    offset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    offset_sum: np.ndarray = field(default_factory=lambda: np.zeros(6))
    offset_count: int = 0
    sensed_since_s: float | None = None
    recent: tuple[tuple[float, np.ndarray], ...] = ()
    points: tuple[np.ndarray, ...] = ()
    """Surface points touched in this mode, for the board estimate at its exit."""
    last_point_s: float = -1e9
    history: tuple[Record, ...] = ()
    outcome: str = "running"
    reason: str = ""
    strokes_written: int = 0

    @property
    def mode_decl(self) -> Mode:
        return self.mission.modes[self.mode]

    @property
    def board(self) -> Board:
        return self.plan.board

    @property
    def finished(self) -> bool:
        return self.outcome != "running"


# -- starting ---------------------------------------------------------------------------------------
def start(mission: Mission, estimate: BoardEstimate, strokes: tuple[np.ndarray, ...], t_s: float,
          ke_est_n_per_m: float, speed_scale: float = 1.0) -> MissionRun:
    """A run in the mission's initial mode (a hold: the rest is planned once the sensors are up)."""
    if mission.modes[mission.initial].scheme != "hold":
        raise ValueError(f"{mission.file}: the initial mode {mission.initial} must be a hold")
    first = plan(mission, estimate, strokes, mission.initial, 0, t_s, None)
    return MissionRun(mission, first, mission.initial, 0, t_s, ke_est_n_per_m, speed_scale)


# -- one period -------------------------------------------------------------------------------------
def step(schemes: Schemes, run: MissionRun, sense: Sense) -> tuple[MissionRun, Output]:
    """One control period of the mission."""
    if run.finished:
        return run, _rest(sense, run.board)
    sense = unbiased(run, sense)
    changed = False
    if run.sensed_since_s is None:
        run = dataclasses.replace(run, sensed_since_s=sense.t_s)
        if len(run.plan.schedule) == 1:  # the sensors are up: plan the rest
            run = _replanned(run, sense, run.mode, run.stroke, run.entered_s)
            changed = True
    run = _remember_position(run, sense)
    try:
        scheme_step = _scheme_step(schemes, run, sense)
    except SchemeFault as fault:
        return _premature(run, sense, monitor.scheme_fault_reason(fault.name, fault.detail))
    signals = _signals(run, sense, scheme_step)
    run = dataclasses.replace(run, scheme_plan=scheme_step.plan)  # the scheme's memory
    quantities = run.plan.values()
    anomaly = monitor.rule_fired(run.mission, run.mode, signals, quantities)
    if anomaly:
        return _premature(run, sense, anomaly)
    transition = first_enabled(run.mission, run.mode, signals, quantities)
    if transition is None:
        run = _observe(run, sense, signals)
        return run, Output(scheme_step.u, scheme_step.xi_desired, scheme_step.f_desired, _scheme_name(run), changed)
    early = monitor.early_transition(transition, signals["time_in_mode_s"], quantities)
    if early:
        return _premature(run, sense, early)
    if run.mission.modes[transition.target].final == "premature_stop":
        return _premature(run, sense, monitor.transition_reason(run.mission, transition, signals, quantities),
                          transition)
    return _take(schemes, run, sense, transition)


def sensing_failed(run: MissionRun, t_s: float, port: str, age_s: float | None,
                   gone: bool = False) -> tuple[MissionRun, bool]:
    """A period whose sensors could not be read (``port`` never written: ``age_s`` None, or
    stale, or its writer ``gone``). A mode that waits for its sensors waits, within its window;
    any other stops the mission: a component is lost. Returns the run and whether it changed mode."""
    if run.finished:
        return run, False
    if not run.mode_decl.wait_for_sensors:
        return _stopped(run, t_s, monitor.component_lost_reason(port, age_s, gone)), True
    run = dataclasses.replace(run, sensed_since_s=None, offset_sum=np.zeros(6), offset_count=0)
    signals = {"time_in_mode_s": t_s - run.entered_s}
    transition = first_enabled(run.mission, run.mode, signals, run.plan.values())
    if transition is None:
        return run, False
    reason = monitor.transition_reason(run.mission, transition, signals, run.plan.values())
    return _stopped(run, t_s, f"{reason}: {monitor.component_lost_reason(port, age_s, gone)}", transition), True


def interrupted(run: MissionRun, t_s: float) -> MissionRun:
    """The run stopped from outside (the activity interrupted): the safe state."""
    return run if run.finished else _stopped(run, t_s, "interrupted")


# -- what a period measures -------------------------------------------------------------------------
def unbiased(run: MissionRun, sense: Sense) -> Sense:
    """``sense`` with the force offset measured so far removed from its wrench."""
    if sense.wrench is None or not run.offset.any():
        return sense
    return dataclasses.replace(sense, wrench=sense.wrench - run.offset)


def _remember_position(run: MissionRun, sense: Sense) -> MissionRun:
    recent = run.recent + ((sense.t_s, sense.kin.xi[:3, 3].copy()),)
    while len(recent) > 2 and sense.t_s - recent[1][0] >= SPEED_WINDOW_S - 1e-9:
        recent = recent[1:]
    return dataclasses.replace(run, recent=recent)


def _velocity(run: MissionRun) -> np.ndarray:
    (t0, p0), (t1, p1) = run.recent[0], run.recent[-1]
    return (p1 - p0) / (t1 - t0) if t1 > t0 else np.zeros(3)


def _planned_velocity(run: MissionRun) -> np.ndarray:
    t0, t1 = run.recent[0][0], run.recent[-1][0]
    if run.reference is None or t1 <= t0:
        return np.zeros(3)
    return (_reference_point(run.reference, t1) - _reference_point(run.reference, t0)) / (t1 - t0)


def _reference_point(reference: Any, t_s: float) -> np.ndarray:
    if isinstance(reference, np.ndarray):
        return reference
    point = reference.sample(t_s)[0]
    return point[:3, 3] if point.shape == (4, 4) else point


def _signals(run: MissionRun, sense: Sense, scheme_step) -> dict[str, float]:
    board = run.board
    f = board.contact_wrench(sense.wrench) if sense.wrench is not None else None
    velocity = _velocity(run)
    signals = {
        "time_in_mode_s": sense.t_s - run.entered_s,
        "sensed_s": sense.t_s - run.sensed_since_s,
        "normal_speed_mps": float(velocity @ -board.normal),
        "speed_error_mps": float(np.linalg.norm(velocity - _planned_velocity(run))),
        "position_error_m": float(np.linalg.norm(sense.kin.xi[:3, 3] - scheme_step.xi_desired[:3, 3])),
        "strokes_left": float(len(run.plan.strokes) - run.stroke - 1),
        "force_error_n": 0.0,
    }
    if f is not None:
        signals["normal_force_n"] = float(f[0])
        signals["force_n"] = float(np.linalg.norm(f[:3]))
        if run.mode_decl.scheme == "track":
            signals["force_error_n"] = abs(float(scheme_step.f_desired[0]) - float(f[0]))
    return signals


def _observe(run: MissionRun, sense: Sense, signals: dict[str, float]) -> MissionRun:
    """What a mode gathers while it lasts: the force offset, the points the pen touched while
    writing (an approach's contact point is taken when it ends)."""
    mode = run.mode_decl
    if mode.measure_force_offset and sense.wrench is not None:
        return dataclasses.replace(run, offset_sum=run.offset_sum + sense.wrench, offset_count=run.offset_count + 1)
    force = signals.get("normal_force_n", 0.0)
    if (mode.scheme == "track" and force > 0.5 * run.plan.quantities.get("force_n", 0.0)
            and sense.t_s - run.last_point_s >= TRACE_PERIOD_S - 1e-9):
        return dataclasses.replace(run, points=run.points + (_surface_point(run, sense, force),),
                                   last_point_s=sense.t_s)
    return run


def _surface_point(run: MissionRun, sense: Sense, normal_force_n: float) -> np.ndarray:
    """The board's surface where the pen presses: the pen tip moved out by the penetration the
    force implies with the stiffness estimate."""
    return sense.kin.xi[:3, 3] + max(normal_force_n, 0.0) / run.ke_est_n_per_m * run.board.normal


# -- schemes ----------------------------------------------------------------------------------------
def _scheme_name(run: MissionRun) -> str:
    return run.mode_decl.scheme or "idle"


def _scheme_step(schemes: Schemes, run: MissionRun, sense: Sense):
    if run.scheme_plan is None:  # a hold
        return Step("hold", ZERO_U.copy(), sense.kin.xi if run.reference is None else _hold_pose(run, sense),
                    np.zeros(6), False, None)
    return STEPS[run.scheme_plan.scheme](schemes, run.scheme_plan, sense)


def _hold_pose(run: MissionRun, sense: Sense) -> np.ndarray:
    pose = sense.kin.xi.copy()
    pose[:3, 3] = run.reference
    return pose


def _scheme_plan(run: MissionRun, inst: Instance, sense: Sense) -> tuple[Any, Any]:
    """The scheme plan that carries out ``inst`` from where the pen is, and the plan's own
    reference (unscaled) for the monitor."""
    mode, board, q = run.mission.modes[inst.mode], run.board, run.plan.values()
    redundancy = mode.potential is not None
    if mode.scheme == "hold":
        return None, sense.kin.xi[:3, 3].copy()
    if mode.scheme == "move_to":
        p = plan_move_to(sense, inst.goal, board, max_speed_mps=setpoint(mode, "speed", q),
                         max_rate_radps=MAX_RATE_RADPS, tolerance_m=POSITION_TOLERANCE_M,
                         redundancy=redundancy, contact_guard_n=None)
        p = dataclasses.replace(p, controller=CONTROLLERS[mode.platform])
        return p, p.trajectory
    if mode.scheme == "approach":
        speed = setpoint(mode, "speed", q)
        reach = (q["window_end_s"] + 1.0) * speed * max(run.speed_scale, 1.0)
        p = plan_approach(sense, board, speed_mps=speed * run.speed_scale,
                          contact_threshold_n=q["contact_threshold_n"], max_distance_m=reach,
                          ramp_s=APPROACH_RAMP_S, redundancy=redundancy)
        return p, RampedLine(p.line.start, p.line.direction, p.line.t0_s, speed, APPROACH_RAMP_S)
    if mode.scheme == "track":
        return _track_plan(mode, inst, sense, board, q, redundancy)
    p = plan_lift(sense, board, distance_m=setpoint(mode, "distance", q), speed_mps=setpoint(mode, "speed", q),
                  release_threshold_n=None, tolerance_m=POSITION_TOLERANCE_M)
    p = dataclasses.replace(p, controller=CONTROLLERS[mode.platform])
    return p, p.trajectory


def _track_plan(mode: Mode, inst: Instance, sense: Sense, board: Board, q, redundancy: bool):
    force = setpoint(mode, "force", q)
    if mode.setpoints["target"] == "here":
        p = plan_track(sense, board, board.coordinates(sense.kin.xi[:3, 3])[None], force_n=force,
                       redundancy=redundancy)
        p = dataclasses.replace(p, path=dataclasses.replace(p.path, t0_s=p.path.t0_s + setpoint(mode, "duration", q)))
        return p, p.path
    integral = setpoint(mode, "force_integral", q) if "force_integral" in mode.setpoints else 0.0
    p = plan_track(sense, board, inst.path[1:], speed_mps=setpoint(mode, "speed", q), force_n=force,
                   accel_mps2=q["writing_accel_mps2"], max_lead_in_m=MAX_LEAD_IN_M, redundancy=redundancy,
                   integral_gain_per_s=integral)
    return p, p.path


# -- transitions ------------------------------------------------------------------------------------
def _replanned(run: MissionRun, sense: Sense, mode: str, stroke: int, t_s: float,
               estimate: BoardEstimate | None = None) -> MissionRun:
    estimate = estimate if estimate is not None else run.plan.estimate
    new_plan = plan(run.mission, estimate, run.plan.strokes, mode, stroke, t_s, sense.kin.xi)
    return dataclasses.replace(run, plan=new_plan, mode=mode, stroke=stroke, entered_s=t_s)


def _record(run: MissionRun, t_s: float, target: str, when: str, reason: str = "") -> Record:
    inst = run.plan.current
    return Record(run.mode, target, when, run.stroke, run.entered_s, t_s, inst.end_s, inst.window_s, reason)


def _take(schemes: Schemes, run: MissionRun, sense: Sense, t: Transition) -> tuple[MissionRun, Output]:
    """Leave the mode through ``t``: update the board and the plan, enter the next mode."""
    leaving = run.mode_decl
    history = run.history + (_record(run, sense.t_s, t.target, " & ".join(t.when)),)
    estimate = run.plan.estimate
    points = run.points
    if leaving.scheme == "approach" and sense.wrench is not None:
        points = (_surface_point(run, sense, float(run.board.contact_wrench(sense.wrench)[0])),)
        if t.update_board:  # the first contact anchors the board's coordinates where it touched
            estimate = estimate.anchored(points[0], run.board.coordinates(points[0]))
    if t.update_board and points:
        points = np.array(points)
        estimate = estimate.with_points(decimated(points, TRACE_POINTS_PER_STROKE) if len(points) > 1 else points)
    offset = run.offset
    if leaving.measure_force_offset and run.offset_count:
        offset = run.offset_sum / run.offset_count
    stroke = run.stroke + (1 if leaving.advance_stroke else 0)
    run = dataclasses.replace(run, history=history, offset=offset, points=(), last_point_s=-1e9,
                              strokes_written=run.strokes_written + (1 if leaving.advance_stroke else 0))
    if leaving.measure_force_offset and sense.wrench is not None:
        sense = dataclasses.replace(sense, wrench=sense.wrench - offset)
    run = _replanned(run, sense, t.target, stroke, sense.t_s, estimate)
    if run.mode_decl.final:
        return dataclasses.replace(run, outcome=run.mode_decl.final, scheme_plan=None), _rest(sense, run.board, True)
    try:
        scheme_plan, reference = _scheme_plan(run, run.plan.current, sense)
        run = dataclasses.replace(run, scheme_plan=scheme_plan, reference=reference)
        first = _scheme_step(schemes, run, sense)
    except SchemeFault as fault:
        return _premature(run, sense, monitor.scheme_fault_reason(fault.name, fault.detail))
    run = dataclasses.replace(run, scheme_plan=first.plan if first.plan is not None else run.scheme_plan)
    return run, Output(first.u, first.xi_desired, first.f_desired, _scheme_name(run), True)


def _stopped(run: MissionRun, t_s: float, reason: str, t: Transition | None = None) -> MissionRun:
    safe = run.mission.safe_mode
    when = " & ".join(t.when) if t is not None else "anomaly"
    history = run.history + (_record(run, t_s, safe, when, reason),)
    return dataclasses.replace(run, history=history, mode=safe, entered_s=t_s, scheme_plan=None,
                               reference=None, outcome="premature_stop", reason=reason)


def _premature(run: MissionRun, sense: Sense, reason: str, t: Transition | None = None) -> tuple[MissionRun, Output]:
    run = _stopped(run, sense.t_s, reason, t)
    return run, _rest(sense, run.board, True)


def _rest(sense: Sense, board: Board, changed: bool = False) -> Output:
    return Output(ZERO_U.copy(), sense.kin.xi, np.zeros(6), "idle", changed)
