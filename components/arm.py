"""The arm component: H2bis's 6R arm (joint velocity loops and encoders).

Drivers: slot ``arm``, kind ``twin`` (the twin component, through the ``joint_cmd`` /
``arm_encoders`` ports; the default) or ``bridge`` (the VxWorks-era board: settings ``host``,
``port``, ``reply_timeout_s``, ``silence_timeout_s``). Joint and speed limits default to the
URDF's.
"""

from codels.arm import codels as c
from codels.drivers import bridge, twin_link
from h2bis.drivers.arm import ArmDriver
from h2bis.ports import ARM_ENCODERS, JOINT_CMD, JOINT_SPEED_CMD, JOINT_STATE, VEC6
from genomz.model import (Activity, Attribute, Codel, Component, Driver, ExceptionDecl, Field,
                          Function, Port, Task)
from genomz.types import Array, Bool, Float, Int

# The URDF's joint limits (h2bis/description/h2bis.urdf); tests/components/test_declarations.py checks them
# against the model.
Q_MIN_RAD = [-2.9, -2.0, -2.6, -2.9, -2.0, -2.9]
Q_MAX_RAD = [2.9, 2.0, 2.6, 2.9, 2.0, 2.9]
DQ_MAX_RADPS = [1.5, 1.5, 2.0, 3.0, 3.0, 3.0]
_POSITIVE6 = Array(Float(minimum=1e-6), size=6)
_MOVES = ("MoveJoints",)
_LIMITS = ["q_min_rad", "q_max_rad"]

component = Component(
    name="arm",
    doc="H2bis's 6R arm: joint velocity loops at 5 ms with position correction, joint state, "
        "joint speed command with a watchdog, joint-space motions.",
    ids={
        "q_min_rad": Field(VEC6, Q_MIN_RAD, "lower joint limits j1..j6, rad"),
        "q_max_rad": Field(VEC6, Q_MAX_RAD, "upper joint limits j1..j6, rad"),
        "dq_max_radps": Field(_POSITIVE6, DQ_MAX_RADPS, "joint speed limits j1..j6, rad/s"),
        "kp_per_s": Field(Float(minimum=0.0), 20.0, "position-correction gain, 1/s"),
        "max_lag_rad": Field(Float(minimum=0.0), 0.05, "how far q_ref may lead q, rad"),
        "watchdog_s": Field(Float(minimum=1e-6), 0.05,
                            "joint_speed_cmd without a new sample for this long → stop, s"),
        "q_rad": Field(VEC6, [0.0] * 6, "measured joint angles, rad"),
        "dq_radps": Field(VEC6, [0.0] * 6, "measured joint speeds, rad/s"),
        "encoders_stamp_s": Field(float, -1.0, "stamp of the last encoder reading (< 0: none yet), s"),
        "q_ref_rad": Field(VEC6, [0.0] * 6, "reference of the position correction, rad"),
        "joint_speed_cmd_seq": Field(int, -1, "seq of the last joint_speed_cmd sample seen"),
        "joint_speed_cmd_seen_s": Field(float, -1.0e9, "clock time it was first seen, s"),
        "move_active": Field(Bool(), False, "whether MoveJoints sets the references"),
        "move_from_rad": Field(VEC6, [0.0] * 6, "MoveJoints start, rad"),
        "move_to_rad": Field(VEC6, [0.0] * 6, "MoveJoints goal, rad"),
        "move_t0_s": Field(float, 0.0, "MoveJoints start time, s"),
        "move_duration_s": Field(Float(minimum=1e-3), 1.0, "MoveJoints profile duration, s"),
        "driver_faults": Field(Int(minimum=0), 0, "driver calls that failed"),
    },
    ports=[
        Port.out("joint_cmd", JOINT_CMD, doc="joint speed set-points (written by the twin driver)"),
        Port.in_("arm_encoders", ARM_ENCODERS, doc="read by the twin driver"),
        Port.out("joint_state", JOINT_STATE, doc="joint angles and speeds, every 5 ms"),
        Port.in_("joint_speed_cmd", JOINT_SPEED_CMD,
                 doc="joint speed command; no new sample for watchdog_s, or its writer gone → stop"),
    ],
    drivers={"arm": Driver(ArmDriver, {"twin": twin_link.arm, "bridge": bridge.arm}, default="twin",
                           doc="joint servos and encoders")},
    tasks=[Task("joints", period_s=c.PERIOD_S, doc="joint state and joint velocity loops",
                cycle=Codel(c.joint_loops,
                            reads=["driver.arm", "port.joint_speed_cmd", "ids.q_min_rad", "ids.q_max_rad",
                                   "ids.dq_max_radps", "ids.kp_per_s", "ids.max_lag_rad", "ids.watchdog_s",
                                   "ids.move_active", "ids.move_from_rad", "ids.move_to_rad",
                                   "ids.move_t0_s", "ids.move_duration_s"],
                            writes=["port.joint_state", "ids.q_rad", "ids.dq_radps", "ids.encoders_stamp_s",
                                    "ids.q_ref_rad", "ids.joint_speed_cmd_seq",
                                    "ids.joint_speed_cmd_seen_s", "ids.driver_faults"]))],
    exceptions=[
        ExceptionDecl("out_of_limits", doc="a goal beyond the joint limits", joint=int, q_rad=float,
                      q_min_rad=float, q_max_rad=float),
        ExceptionDecl("bad_limits", doc="a lower limit not below its upper limit", joint=int,
                      q_min_rad=float, q_max_rad=float),
        ExceptionDecl("no_encoders", doc="no joint reading yet: the arm's position is unknown"),
        ExceptionDecl("not_reached", doc="the goal was not reached in time", error_rad=float),
    ],
    services=[
        Function("Stop", doc="Stop where the arm is and hold it (ends MoveJoints; a newer "
                             "joint_speed_cmd sample moves the arm again).",
                 codel=Codel(c.stop, reads=["ids.q_rad"],
                             writes=["ids.move_active", "ids.joint_speed_cmd_seen_s", "ids.q_ref_rad"]),
                 interrupts=_MOVES),
        Activity("MoveJoints", task="joints",
                 doc="Joint-space motion to a configuration: a quintic profile, every joint at most "
                     "speed_ratio of its speed limit; ends when all joints are within tolerance.",
                 inputs={"q_rad": Field(VEC6, doc="goal j1..j6, rad"),
                         "speed_ratio": Field(Float(minimum=0.01, maximum=1.0), 0.5,
                                              "fraction of the speed limits"),
                         "tolerance_rad": Field(Float(minimum=1e-5), 2e-3, "end when every joint is this close, rad"),
                         "settle_timeout_s": Field(Float(minimum=0.0), 1.0,
                                                   "after the profile, how long to wait for the tolerance, s")},
                 outputs={"q_rad": Field(VEC6, doc="joint angles at the end, rad"),
                          "duration_s": Field(float, doc="how long it took, s")},
                 codels=[Codel(c.move_start, yields=["pause::track"],
                               reads=["input.q_rad", "input.speed_ratio", "ids.q_min_rad", "ids.q_max_rad",
                                      "ids.encoders_stamp_s", "ids.q_ref_rad", "ids.dq_max_radps"],
                               writes=["ids.move_from_rad", "ids.move_to_rad", "ids.move_duration_s",
                                       "ids.move_t0_s", "ids.move_active"]),
                         Codel(c.move_track, states=["track"], yields=["pause::track", "ether"],
                               reads=["input.tolerance_rad", "input.settle_timeout_s", "ids.move_t0_s",
                                      "ids.move_duration_s", "ids.q_rad", "ids.move_to_rad"],
                               writes=["ids.move_active", "ids.q_ref_rad", "output.q_rad",
                                       "output.duration_s"]),
                         Codel(c.move_stop, states=["stop"], writes=["ids.move_active"])],
                 throws=["out_of_limits", "no_encoders", "not_reached"], interrupts=_MOVES),
        Attribute("SetJointLimits", sets=_LIMITS, validate=Codel(c.check_joint_limits, reads=[
            "input.q_min_rad", "input.q_max_rad"]), throws=["bad_limits"], doc="Joint limits j1..j6, rad."),
        Attribute("GetJointLimits", gets=_LIMITS, doc="Joint limits j1..j6, rad."),
        Attribute("SetSpeedLimits", sets=["dq_max_radps"], doc="Joint speed limits j1..j6, rad/s."),
        Attribute("GetSpeedLimits", gets=["dq_max_radps"], doc="Joint speed limits j1..j6, rad/s."),
    ],
).check()
