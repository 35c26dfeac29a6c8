"""The supervisor: H2bis's operational control (10 ms), one control scheme at a time.

Reads the platform odometry, the arm joint state and the pen wrench; runs the active scheme
(codels/supervisor/schemes.py, Table I of the paper) and writes the platform speed command
``(v, omega)`` and the arm joint speed command every period while a scheme is active, zeros
when it ends, however it ends. ``GoAndWrite`` runs a whole mission, a hybrid automaton read
from a file (deploy/missions/blackboard.toml), switching between the same schemes. The control
task runs 5 ms after the force component's (phase), so that each period uses the wrench of that
period. Ports: docs/h2bis-ports.md.
"""

from codels.freshness import NEVER_S, NEVER_SEQ
from codels.supervisor import codels as c
from codels.supervisor import go_and_write as mission
from genomz.model import Activity, Attribute, Codel, Component, ExceptionDecl, Field, Function, Port, Task
from genomz.types import Array, Enum, Float, Opaque, Optional, Str, Struct
from h2bis.ports import JOINT_SPEED_CMD, JOINT_STATE, ODOMETRY, SPEED_CMD, STAMP, VEC3, VEC6, WRENCH
from h2bis.services import GO_AND_WRITE_INPUTS

SCHEMES = ("idle", "move_to", "approach", "track", "lift", "hold")
"""The control schemes; ``hold`` (zero speed) is the mission's, for its waits."""
SENSORS = ["port.odometry", "port.joint_state", "port.wrench"]
COMMANDS = ["port.speed_cmd", "port.joint_speed_cmd"]
SCHEME_SERVICES = ("MoveTo", "Approach", "Track", "Lift", "GoAndWrite")
FRESHNESS_IDS = [f"ids.{p}_{k}" for p in c.SENSOR_PORTS for k in ("seq", "seen_s")]
SENSING_IDS = ["ids.sensor_timeout_s", "ids.force_gain_per_s", "ids.stiffness_estimate_n_per_m", *FRESHNESS_IDS]
SENSOR_FAULTS = ["no_data", "stale_data", "writer_lost"]

pose7 = Field(Array(Float(), size=7), doc="pen-tip pose, world: x, y, z (m), quaternion qx, qy, qz, qw")
TELEMETRY = {
    "scheme": Field(Enum(*SCHEMES), doc="the active control scheme"),
    "xi": pose7,
    "xi_des": Field(pose7.type, doc="its reference, same layout"),
    "f": Field(VEC6, doc="measured wrench on the board, contact frame (x into the board: f[0] > 0 pressing), N and N m"),
    "f_des": Field(VEC6, doc="its reference, same frame"),
    "manipulability": Field(float, doc="sqrt(det(Jbar Jbar^T))"),
    "impact": Field(float, doc="n^T C n along the board normal, 1/kg (larger: smaller impact impulse)"),
    "board_distance": Field(float, doc="platform point Op to the board line, m"),
    "stamp_s": STAMP,
}


def _scheme(name, doc, start, inputs, outputs, throws, start_ids=(), main=c.run_scheme, locals_=None,
            start_writes=(), main_reads=(), main_writes=()):
    """A scheme's activity: start (sense, check, plan), main (one step per period), stop (halt).
    Every scheme interrupts every other: one scheme drives the robot at a time."""
    board_and_sensing = ["ids.board_point_m", "ids.board_normal", *SENSING_IDS]
    codels = [
        Codel(start, yields=["main"], reads=[*board_and_sensing, *start_ids, *SENSORS, *(f"input.{n}" for n in inputs)],
              writes=["ids.scheme", "local.plan", "local.t0_s", *start_writes, *COMMANDS]),
        Codel(main, states=["main"], yields=["pause::main", "ether"],
              reads=[*SENSING_IDS, "local.plan", "local.t0_s", *main_reads, *SENSORS],
              writes=["ids.scheme", "local.plan", *main_writes, *COMMANDS, "port.telemetry",
                      *(f"output.{n}" for n in outputs)]),
        Codel(c.halt, states=["stop"], writes=["ids.scheme", *COMMANDS]),
    ]
    return Activity(name, task="control", doc=doc, inputs=inputs, outputs=outputs, locals=locals_ or LOCALS,
                    codels=codels, throws=[*SENSOR_FAULTS, *throws], interrupts=SCHEME_SERVICES)


LOCALS = {"plan": Field(Opaque("scheme plan"), None, "the scheme's plan (codels.supervisor.schemes), runtime-only"),
          "t0_s": Field(float, 0.0, "start time, s")}

MOVE_TO_INPUTS = {
    "position_m": Field(VEC3, doc="goal pen-tip position, world, m"),
    "orientation_xyzw": Field(Optional(Array(Float(), size=4)), None,
                              "goal pen orientation, quaternion xyzw, world (none: keep the current one)"),
    "duration_s": Field(Float(minimum=0.0, maximum=600.0), 0.0, "at least this long, s (0: from the speed limits)"),
    "redundancy": Field(bool, True, "climb the manipulability through the internal motion"),
}
MOVE_OUTPUTS = {
    "position_m": Field(VEC3, doc="pen-tip position reached, world, m"),
    "error_m": Field(float, doc="distance to the goal at the end, m"),
    "duration_s": Field(float, doc="s"),
}
APPROACH_INPUTS = {
    "speed_mps": Field(Float(minimum=1e-4, maximum=0.1), 0.02, "approach speed, m/s"),
    "contact_threshold_n": Field(Float(minimum=0.05, maximum=50.0), 1.0, "contact when the normal force reaches it, N"),
    "max_distance_m": Field(Float(minimum=1e-3, maximum=1.0), 0.1, "no_contact beyond it, m"),
    "redundancy": Field(bool, True, "climb n^T C n through the internal motion"),
    "update_board": Field(bool, True, "move the believed board to the contact point"),
}
APPROACH_OUTPUTS = {
    "contact_position_m": Field(VEC3, doc="pen tip at contact, world, m"),
    "contact_force_n": Field(float, doc="normal force that detected the contact, N"),
    "contact_speed_mps": Field(float, doc="pen speed towards the board at contact, m/s"),
    "travelled_m": Field(float, doc="along the normal, m"),
    "duration_s": Field(float, doc="s"),
}
TRACK_INPUTS = {
    "path_m": Field(Array(Array(Float(), size=2), max_size=10000),
                    doc="points [a, b] in board coordinates (along the board, up), m"),
    "speed_mps": Field(Float(minimum=1e-4, maximum=0.2), 0.02, "writing speed, m/s"),
    "force_n": Field(Float(minimum=0.1, maximum=30.0), 5.0, "f*, N"),
    "redundancy": Field(bool, True, "climb the platform-board distance through the internal motion"),
}
TRACK_OUTPUTS = {
    "length_m": Field(float, doc="path length written, lead-in included, m"),
    "duration_s": Field(float, doc="s"),
    "force_rms_error_n": Field(float, doc="RMS of f* - f over the stroke, N"),
    "path_error_rms_m": Field(float, doc="RMS distance of the pen tip to the path on the board, m"),
    "path_error_max_m": Field(float, doc="its maximum, m"),
    "peak_force_n": Field(float, doc="N"),
}
LIFT_INPUTS = {
    "distance_m": Field(Float(minimum=1e-4, maximum=0.5), 0.02, "m"),
    "speed_mps": Field(Float(minimum=1e-4, maximum=0.2), 0.02, "peak speed, m/s"),
}
LIFT_OUTPUTS = {
    "position_m": Field(VEC3, doc="pen-tip position reached, world, m"),
    "force_n": Field(float, doc="normal force at the end, N"),
    "duration_s": Field(float, doc="s"),
}

MISSION_STATE = {
    "mission": Field(Str(), doc="the mission's name"),
    "mode": Field(Str(), doc="the automaton's current mode"),
    "outcome": Field(Enum("running", "normal_stop", "premature_stop"), doc="how the mission stands"),
    "reason": Field(Str(), doc="why it stopped prematurely (empty otherwise)"),
    "stroke": Field(int, doc="the stroke in hand, from 0"),
    "strokes": Field(int, doc="strokes of the message"),
    "entered_s": Field(float, doc="when the current mode was entered, s"),
    "board": Field(Array(Float(), size=4), doc="the believed board: surface point x, y, z (m, world) and yaw of "
                                               "its inward normal (rad)"),
    "board_bound_m": Field(float, doc="how far along its normal the true board may be at that point, m"),
    "yaw_bound_rad": Field(float, doc="how far its yaw may be, rad"),
    "force_offset_n": Field(VEC3, doc="force offset measured at rest and removed, world, N"),
    "transitions": Field(Array(Struct(
        source=Str(), target=Str(), when=Field(Str(), doc="the events that fired, or 'anomaly'"), stroke=int,
        entered_s=Field(float, doc="when source was entered, s"), t_s=Field(float, doc="when it fired, s"),
        planned_s=Field(float, doc="when the plan expected it, s"),
        earliest_s=Field(float, doc="its planned window, s"), latest_s=float, reason=Str()), max_size=10000),
        doc="every transition taken, with the window the plan gave it when its mode was entered"),
    "plan": Field(Array(Struct(mode=Str(), stroke=int, start_s=float, end_s=float, earliest_s=float,
                               latest_s=float), max_size=10000),
                  doc="the plan from the current mode on: nominal start and end, window of the exit, s"),
    "strokes_ab": Field(Array(Array(Array(Float(), size=2), max_size=10000), max_size=1000),
                        doc="the message's strokes as placed, board coordinates (a along, b up), m"),
    "stamp_s": STAMP,
}
GO_AND_WRITE_OUTPUTS = {
    "outcome": Field(Str(), doc="normal_stop"),
    "strokes_written": Field(int, doc="strokes"),
    "duration_s": Field(float, doc="from the start to the normal stop, s"),
    "transitions": Field(int, doc="transitions taken"),
    "board": Field(Array(Float(), size=4), doc="the board as believed at the end: x, y, z (m), yaw (rad)"),
}


def _go_and_write():
    """GoAndWrite: the mission automaton, one step per control period (codels/supervisor/go_and_write.py)."""
    codels = [
        Codel(mission.go_and_write_start, yields=["main"],
              reads=[*SENSING_IDS, *SENSORS, *(f"input.{n}" for n in GO_AND_WRITE_INPUTS)],
              writes=["ids.scheme", "local.run", *COMMANDS, "port.mission_state"]),
        Codel(mission.go_and_write_main, states=["main"], yields=["pause::main", "ether"],
              reads=[*SENSING_IDS, *SENSORS, "local.run"],
              writes=["ids.scheme", "local.run", *COMMANDS, "port.telemetry", "port.mission_state",
                      *(f"output.{n}" for n in GO_AND_WRITE_OUTPUTS)]),
        Codel(mission.go_and_write_stop, states=["stop"],
              reads=["local.run"], writes=["ids.scheme", "local.run", *COMMANDS, "port.mission_state"]),
    ]
    return Activity(
        "GoAndWrite", task="control", codels=codels, inputs=GO_AND_WRITE_INPUTS, outputs=GO_AND_WRITE_OUTPUTS,
        locals={"run": Field(Opaque("mission run"), None, "the automaton's state (codels.supervisor.mission.execution), runtime-only")},
        doc="Go to the blackboard and write: run a mission file (modes, events, switching pattern) from the "
            "believed board pose; the plan is updated at every transition (the board re-estimated at each "
            "contact); any anomaly stops the robot (every velocity zero) and throws premature_stop.",
        throws=["bad_mission", "premature_stop"], interrupts=SCHEME_SERVICES)


component = Component(
    name="supervisor",
    doc=__doc__.split("\n\n")[0],
    ids={
        "board_point_m": Field(VEC3, [2.0, 0.0, 1.2], "a point of the board's surface, world, m: origin of board coordinates"),
        "board_normal": Field(VEC3, [-1.0, 0.0, 0.0], "the board's unit normal, out of the surface (towards the robot), world"),
        "scheme": Field(Enum(*SCHEMES), "idle", "the active control scheme"),
        "max_pen_speed_mps": Field(float, 0.2, "MoveTo: peak pen speed, m/s"),
        "max_pen_rate_radps": Field(float, 0.5, "MoveTo: peak pen turn rate, rad/s"),
        "position_tolerance_m": Field(float, 1e-3, "MoveTo, Lift: goal reached within, m"),
        "contact_guard_n": Field(float, 15.0, "MoveTo: a force above it is an unexpected contact, N"),
        "max_lead_in_m": Field(float, 0.05, "Track: farthest the pen may start from the path's first point, m"),
        "force_gain_per_s": Field(float, 10.0, "Track: kpf of [17], 1/s"),
        "stiffness_estimate_n_per_m": Field(float, 1e4, "Track: ke_est of [17], N/m (over-estimate: slower, safer)"),
        "sensor_timeout_s": Field(float, 0.1, "an in port without a new sample for this long is stale, s"),
        **{f"{p}_seq": Field(int, NEVER_SEQ, f"seq of the last {p} sample seen") for p in c.SENSOR_PORTS},
        **{f"{p}_seen_s": Field(float, NEVER_S, "clock time it was first seen, s") for p in c.SENSOR_PORTS},
    },
    ports=[
        Port.in_("odometry", ODOMETRY, "platform pose and speed, world frame"),
        Port.in_("joint_state", JOINT_STATE, "arm joint angles and rates"),
        Port.in_("wrench", WRENCH, "at the pen tip, world frame: force the pen exerts on the environment"),
        Port.out("speed_cmd", SPEED_CMD,
                 "platform speed command, every period while a scheme is active"),
        Port.out("joint_speed_cmd", JOINT_SPEED_CMD,
                 "arm joint speed command, every period while a scheme is active"),
        Port.out("telemetry", TELEMETRY, "every period: the pen's pose and force, their references, the potentials"),
        Port.out("mission_state", MISSION_STATE,
                 "GoAndWrite: the mode, the transitions taken and the plan, at every transition"),
    ],
    tasks=[Task("control", period_s=c.PERIOD_S, phase_s=c.PHASE_S, start=Codel(c.load_model),
                cycle=Codel(c.observe_sensors, reads=["ids.scheme", "ids.board_point_m", "ids.board_normal",
                                                      *SENSING_IDS, *SENSORS],
                            writes=[*FRESHNESS_IDS, "port.telemetry"]),
                doc="operational control: one step of the active scheme per period")],
    exceptions=[
        ExceptionDecl("no_data", doc="an in port was never written", port=str),
        ExceptionDecl("stale_data", doc="an in port is older than sensor_timeout_s", port=str, age_s=float),
        ExceptionDecl("writer_lost", doc="the component writing an in port is gone (its liveliness token went away)",
                      port=str),
        ExceptionDecl("bad_goal", doc="a goal that cannot be moved to", reason=str),
        ExceptionDecl("not_reached", doc="the goal was not reached in time", error_m=float, error_rad=float),
        ExceptionDecl("unexpected_contact", doc="force over contact_guard_n while moving in free space", force_n=float),
        ExceptionDecl("no_contact", doc="no contact within max_distance_m", travelled_m=float),
        ExceptionDecl("contact_lost", doc="normal force under 0.2 f* for 0.2 s while writing", force_n=float),
        ExceptionDecl("force_too_high", doc="normal force over 3 f* while writing", force_n=float),
        ExceptionDecl("bad_path", doc="a path that cannot be written", reason=str),
        ExceptionDecl("off_path", doc="the pen is farther than max_lead_in_m from the path's start", distance_m=float),
        ExceptionDecl("still_in_contact", doc="a lift ended with the pen still pressing", force_n=float),
        ExceptionDecl("bad_board", doc="a board normal must be non-zero and not vertical", reason=str),
        ExceptionDecl("bad_gain", doc="gains and limits must be positive", reason=str),
        ExceptionDecl("bad_mission", doc="a mission file refused, or nothing to write", reason=str),
        ExceptionDecl("premature_stop", doc="the mission stopped on an anomaly, the robot at rest",
                      reason=str, mode=str, t_s=float),
    ],
    services=[
        Attribute("SetBoard", sets=["board_point_m", "board_normal"], throws=["bad_board"],
                  validate=Codel(c.check_board, reads=["input.board_point_m", "input.board_normal"]),
                  doc="Where the board is believed to be: a surface point (origin of board coordinates) and its outward normal, world."),
        Attribute("GetBoard", gets=["board_point_m", "board_normal"], doc="The believed board (Approach moves it to the contact)."),
        Attribute("SetForceGains", sets=["force_gain_per_s", "stiffness_estimate_n_per_m"], throws=["bad_gain"],
                  validate=Codel(c.check_force_gains, reads=["input.force_gain_per_s", "input.stiffness_estimate_n_per_m"]),
                  doc="The force law's kpf (1/s) and contact stiffness estimate ke_est (N/m): W_regf = kpf / ke_est.",
                  interrupts=SCHEME_SERVICES),
        Attribute("SetLimits", sets=["max_pen_speed_mps", "max_pen_rate_radps"], throws=["bad_gain"],
                  validate=Codel(c.check_limits, reads=["input.max_pen_speed_mps", "input.max_pen_rate_radps"]),
                  doc="MoveTo's peak pen speed (m/s) and turn rate (rad/s)."),
        Attribute("GetScheme", gets=["scheme"], doc="The active control scheme."),
        _scheme("MoveTo", "Unconstrained operational move of the pen to a pose along a minimum-jerk path; "
                          "redundancy: manipulability. Ends within position_tolerance_m of the goal.",
                c.move_to_start, MOVE_TO_INPUTS, MOVE_OUTPUTS, ["bad_goal", "not_reached", "unexpected_contact"],
                start_ids=["ids.max_pen_speed_mps", "ids.max_pen_rate_radps", "ids.position_tolerance_m",
                           "ids.contact_guard_n"]),
        _scheme("Approach", "Move the pen along the board normal at a set speed until contact (normal force "
                            "over contact_threshold_n); redundancy: impact force reduction (n^T C n). At "
                            "contact the believed board moves along its normal to pass through the pen tip.",
                c.approach_start, APPROACH_INPUTS, APPROACH_OUTPUTS, ["bad_goal", "no_contact"],
                locals_={**LOCALS, "update_board": Field(bool, True, "the input, for the main codel")},
                start_writes=["local.update_board"], main=c.run_approach, main_reads=["local.update_board"],
                main_writes=["ids.board_point_m"]),
        _scheme("Track", "Hybrid speed/force writing along a path on the board at force f*; redundancy: "
                         "platform-board distance, the base weighted to stay still. Starts with a lead-in "
                         "from the pen to the path's first point.",
                c.track_start, TRACK_INPUTS, TRACK_OUTPUTS, ["bad_path", "off_path", "contact_lost", "force_too_high"],
                start_ids=["ids.max_lead_in_m"]),
        _scheme("Lift", "Move the pen away from the board along its normal by a distance, orientation held.",
                c.lift_start, LIFT_INPUTS, LIFT_OUTPUTS, ["bad_goal", "not_reached", "still_in_contact"],
                start_ids=["ids.position_tolerance_m"]),
        _go_and_write(),
        Function("Stop", doc="Interrupt every scheme and the mission; command the platform and the arm to rest.",
                 codel=Codel(c.stop, writes=["ids.scheme", *COMMANDS]), interrupts=SCHEME_SERVICES),
    ],
).check()
