"""Codels of the supervisor: the operational control task (10 ms) running one control scheme.

Every activity has the same shape: a ``start`` codel reads the sensors, checks the request and
builds the scheme's plan (:mod:`codels.supervisor.schemes`) into ``local.plan``; the ``main``
codel runs one step per period, writes the platform and arm speed commands and the telemetry,
and ends the activity when the step says its goal is reached; ``stop`` (interrupted) writes zero
commands. Whatever ends a scheme (goal, exception, interruption, a codel error) writes zero
commands first: every scheme ends into the safe state.

The robot model and controllers (:class:`~codels.supervisor.schemes.Schemes`) are built once per
force-gain setting, from the URDF: constant data, not state.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any

import numpy as np

from codels.freshness import NEVER_S, NEVER_SEQ, is_fresh, observe

if TYPE_CHECKING:
    from codels.supervisor.schemes import Board, Schemes, Sense

# The schemes (Pinocchio) are imported in the codels that use them: components/supervisor.py
# imports this module, and a declaration loads no heavy library.

PERIOD_S = 0.01
"""The control task's period (the paper's operational level runs at 10 ms)."""
PHASE_S = 0.005
"""It runs 5 ms after the force component's 10 ms task: each period sees that period's wrench."""


@functools.cache
def _robot():
    from codels.control import load_h2bis
    return load_h2bis()


@functools.lru_cache(maxsize=8)
def schemes_for(force_gain_per_s: float, stiffness_estimate_n_per_m: float) -> Schemes:
    """The schemes with the writing law's ``kpf`` and ``ke_est`` (one model for all)."""
    from codels.control import Gains
    from codels.supervisor.schemes import SchemeGains, Schemes
    defaults = SchemeGains()
    writing = Gains(W_regs=defaults.writing.W_regs, kpf=np.full(6, force_gain_per_s),
                    ke_est=np.full(6, stiffness_estimate_n_per_m), ascent=defaults.writing.ascent,
                    platform_cost=defaults.writing.platform_cost, damping=defaults.writing.damping)
    return Schemes(_robot(), SchemeGains(defaults.free, defaults.approach, writing))


def load_model() -> None:
    """Task start: build the model and controllers before the first request needs them."""
    schemes_for(10.0, 1e4)


def _schemes(ids) -> Schemes:
    return schemes_for(ids.force_gain_per_s, ids.stiffness_estimate_n_per_m)


def board_of(ids) -> Board:
    from codels.supervisor.schemes import Board
    return Board(np.array(ids.board_point_m), np.array(ids.board_normal))


# -- sensing ------------------------------------------------------------------------------------
SENSOR_PORTS = ("odometry", "joint_state", "wrench")
"""The in ports; each has ids fields ``<port>_seq`` and ``<port>_seen_s`` (codels/freshness.py)."""


def observe_sensors(ids, port, clock) -> None:
    """The control task's cycle, every period before the scheme: note which in port samples are
    new (freshness by arrival on our clock), and while no scheme runs publish the telemetry of
    where the pen is (nothing is commanded then, so other clients may drive the actuators)."""
    from codels.supervisor.schemes import SchemeFault, telemetry
    now = clock.now_s()
    for name in SENSOR_PORTS:
        seq, seen_s = observe(getattr(port, name).read(), getattr(ids, f"{name}_seq"),
                              getattr(ids, f"{name}_seen_s"), now)
        setattr(ids, f"{name}_seq", seq)
        setattr(ids, f"{name}_seen_s", seen_s)
    if ids.scheme != "idle":
        return
    try:
        sense = read_sense(ids, port, clock, need_wrench=False)
    except SchemeFault:
        return  # silent until the sensors speak
    port.telemetry.write(telemetry(_schemes(ids), "idle", sense, board_of(ids), sense.kin.xi, np.zeros(6)))


def _fresh(ids, port, name: str, now_s: float) -> dict:
    """The latest value of in port ``name``; ``no_data`` when none ever came, ``writer_lost``
    when the component writing it is gone (known at once, from its liveliness), ``stale_data``
    when no new sample came for ``sensor_timeout_s`` (age -1: only one sample ever seen)."""
    from codels.supervisor.schemes import SchemeFault
    if getattr(ids, f"{name}_seq") == NEVER_SEQ:
        raise SchemeFault("no_data", port=name)
    if not getattr(port, name).writer_alive():
        raise SchemeFault("writer_lost", port=name)
    seen_s = getattr(ids, f"{name}_seen_s")
    if not is_fresh(seen_s, now_s, ids.sensor_timeout_s):
        raise SchemeFault("stale_data", port=name, age_s=now_s - seen_s if seen_s > NEVER_S else -1.0)
    return getattr(port, name).read().value


def read_sense(ids, port, clock, need_wrench: bool) -> Sense:
    """A :class:`Sense` from the odometry, joint state and wrench ports. Without
    ``need_wrench`` a missing or stale wrench is left out (moves in free space do without)."""
    from codels.supervisor.schemes import SchemeFault
    now = clock.now_s()
    odometry = _fresh(ids, port, "odometry", now)
    joints = _fresh(ids, port, "joint_state", now)
    try:
        wrench_value = _fresh(ids, port, "wrench", now)
        wrench = np.concatenate((wrench_value["force_n"], wrench_value["torque_nm"]))
    except SchemeFault:
        if need_wrench:
            raise
        wrench = None
    base = (odometry["x_m"], odometry["y_m"], odometry["theta_rad"])
    return _schemes(ids).sense(now, base, np.asarray(joints["q_rad"], float), wrench)


# -- commands -----------------------------------------------------------------------------------
def write_commands(port, schemes: Schemes, u: np.ndarray, now_s: float) -> None:
    """``speed_cmd`` ``(v, omega)`` from the wheel rates and ``joint_speed_cmd`` from the rest."""
    v, omega = schemes.platform_speeds(u)
    port.speed_cmd.write({"v_mps": v, "omega_radps": omega, "stamp_s": now_s})
    port.joint_speed_cmd.write({"dq_radps": [float(x) for x in u[2:]], "stamp_s": now_s})


def write_zero_commands(port, now_s: float) -> None:
    """The safe state: platform and arm commanded to rest."""
    port.speed_cmd.write({"v_mps": 0.0, "omega_radps": 0.0, "stamp_s": now_s})
    port.joint_speed_cmd.write({"dq_radps": [0.0] * 6, "stamp_s": now_s})


# -- the shared main and stop codels ------------------------------------------------------------
def run_scheme(ids, port, local, output, clock) -> str:
    """One period of the active scheme: sense, step, command, telemetry; ends at the goal with
    zero commands and the scheme's outputs. Any exception also leaves zero commands."""
    from codels.supervisor.schemes import STEPS, telemetry
    schemes = _schemes(ids)
    plan = local.plan
    try:
        sense = read_sense(ids, port, clock, need_wrench=plan.scheme in ("approach", "track"))
        step = STEPS[plan.scheme](schemes, plan, sense)
    except BaseException:
        write_zero_commands(port, clock.now_s())
        ids.scheme = "idle"
        raise
    local.plan = step.plan
    write_commands(port, schemes, step.u, sense.t_s)
    port.telemetry.write(telemetry(schemes, step.scheme, sense, plan.board, step.xi_desired, step.f_desired))
    if not step.done:
        return "pause::main"
    for name, value in OUTPUTS[plan.scheme](step.plan, sense, sense.t_s - local.t0_s).items():
        setattr(output, name, value)
    ids.scheme = "idle"
    return "ether"


def run_approach(ids, port, local, output, clock) -> str:
    """:func:`run_scheme` for Approach; at contact, the believed board moves along its normal
    to pass through the pen tip (unless ``update_board`` is off): the plan update at contact."""
    state = run_scheme(ids, port, local, output, clock)
    if state == "ether" and local.update_board:
        board = local.plan.board.through(local.plan.contact.position_m)
        ids.board_point_m = [float(x) for x in board.point_m]
    return state


def halt(ids, port, clock) -> str:
    """Where an interrupted scheme goes: zero commands, idle."""
    write_zero_commands(port, clock.now_s())
    ids.scheme = "idle"
    return "ether"


def stop(ids, port, clock) -> None:
    """Stop: the interrupted schemes already halted; command rest once more (also when idle)."""
    write_zero_commands(port, clock.now_s())
    ids.scheme = "idle"


def _begin(ids, port, local, clock, plan: Any) -> str:
    local.plan, local.t0_s = plan, clock.now_s()
    ids.scheme = plan.scheme
    return "main"


def _started(ids, port, clock, make_plan) -> Any:
    """Run ``make_plan()``; a fault before the first step still leaves the actuators at rest."""
    try:
        return make_plan()
    except BaseException:
        write_zero_commands(port, clock.now_s())
        raise


# -- the start codels ---------------------------------------------------------------------------
def move_to_start(ids, input, port, local, clock) -> str:
    """MoveTo: plan a minimum-jerk move from the pen's pose to the goal."""
    from codels.supervisor.schemes import SchemeFault, plan_move_to, pose_from_vector
    def make_plan():
        sense = read_sense(ids, port, clock, need_wrench=False)
        if input.orientation_xyzw is None:
            rotation = sense.kin.xi[:3, :3]
        else:
            if np.linalg.norm(input.orientation_xyzw) < 1e-6:
                raise SchemeFault("bad_goal", reason="orientation_xyzw is not a rotation (zero norm)")
            rotation = pose_from_vector(input.position_m, input.orientation_xyzw)[:3, :3]
        goal = np.eye(4)
        goal[:3, :3], goal[:3, 3] = rotation, input.position_m
        return plan_move_to(sense, goal, board_of(ids), max_speed_mps=ids.max_pen_speed_mps,
                            max_rate_radps=ids.max_pen_rate_radps, duration_s=input.duration_s,
                            tolerance_m=ids.position_tolerance_m, redundancy=input.redundancy,
                            contact_guard_n=ids.contact_guard_n)
    return _begin(ids, port, local, clock, _started(ids, port, clock, make_plan))


def approach_start(ids, input, port, local, clock) -> str:
    """Approach: a guarded move along the board normal."""
    from codels.supervisor.schemes import plan_approach
    def make_plan():
        sense = read_sense(ids, port, clock, need_wrench=True)
        return plan_approach(sense, board_of(ids), speed_mps=input.speed_mps,
                             contact_threshold_n=input.contact_threshold_n,
                             max_distance_m=input.max_distance_m, redundancy=input.redundancy)
    local.update_board = input.update_board
    return _begin(ids, port, local, clock, _started(ids, port, clock, make_plan))


def track_start(ids, input, port, local, clock) -> str:
    """Track: hybrid writing of a path given in board coordinates."""
    from codels.supervisor.schemes import plan_track
    def make_plan():
        sense = read_sense(ids, port, clock, need_wrench=True)
        return plan_track(sense, board_of(ids), np.array(input.path_m, float).reshape(-1, 2),
                          speed_mps=input.speed_mps, force_n=input.force_n,
                          max_lead_in_m=ids.max_lead_in_m, redundancy=input.redundancy)
    return _begin(ids, port, local, clock, _started(ids, port, clock, make_plan))


def lift_start(ids, input, port, local, clock) -> str:
    """Lift: away from the board along its normal."""
    from codels.supervisor.schemes import plan_lift
    def make_plan():
        sense = read_sense(ids, port, clock, need_wrench=False)
        return plan_lift(sense, board_of(ids), distance_m=input.distance_m, speed_mps=input.speed_mps,
                         tolerance_m=ids.position_tolerance_m)
    return _begin(ids, port, local, clock, _started(ids, port, clock, make_plan))


# -- outputs ------------------------------------------------------------------------------------
def _vector(x) -> list[float]:
    return [float(v) for v in x]


def _move_outputs(plan, sense: Sense, duration_s: float) -> dict:
    error = np.linalg.norm(plan.trajectory.goal[:3, 3] - sense.kin.xi[:3, 3])
    return {"position_m": _vector(sense.kin.xi[:3, 3]), "error_m": float(error), "duration_s": duration_s}


def _lift_outputs(plan, sense: Sense, duration_s: float) -> dict:
    force = plan.board.contact_wrench(sense.wrench)[0] if sense.wrench is not None else 0.0
    return {"position_m": _vector(sense.kin.xi[:3, 3]), "force_n": float(force), "duration_s": duration_s}


def _approach_outputs(plan, sense: Sense, duration_s: float) -> dict:
    c = plan.contact
    return {"contact_position_m": _vector(c.position_m), "contact_force_n": c.force_n,
            "contact_speed_mps": c.speed_mps, "travelled_m": c.travelled_m, "duration_s": duration_s}


def _track_outputs(plan, sense: Sense, duration_s: float) -> dict:
    s = plan.stats
    return {"length_m": plan.path.length_m, "duration_s": duration_s,
            "force_rms_error_n": s.force_rms_error_n, "path_error_rms_m": s.path_error_rms_m,
            "path_error_max_m": s.path_error_max_m, "peak_force_n": s.peak_force_n}


OUTPUTS = {"move_to": _move_outputs, "lift": _lift_outputs, "approach": _approach_outputs,
           "track": _track_outputs}


# -- attributes ---------------------------------------------------------------------------------
def check_board(input) -> None:
    """SetBoard: the normal must be non-zero and not vertical."""
    from codels.supervisor.schemes import Board, SchemeFault
    try:
        Board(np.array(input.board_point_m), np.array(input.board_normal))
    except ValueError as e:
        raise SchemeFault("bad_board", reason=str(e)) from None


def check_force_gains(input) -> None:
    from codels.supervisor.schemes import SchemeFault
    if input.force_gain_per_s <= 0.0 or input.stiffness_estimate_n_per_m <= 0.0:
        raise SchemeFault("bad_gain", reason="kpf and ke_est must be positive")


def check_limits(input) -> None:
    from codels.supervisor.schemes import SchemeFault
    if input.max_pen_speed_mps <= 0.0 or input.max_pen_rate_radps <= 0.0:
        raise SchemeFault("bad_gain", reason="speed limits must be positive")


__all__ = ["PERIOD_S", "schemes_for", "read_sense", "write_commands", "write_zero_commands"]
