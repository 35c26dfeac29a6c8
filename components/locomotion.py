"""The locomotion component: H2bis's differential-drive platform (wheel loops and odometry).

Drivers: slot ``platform``, kind ``twin`` (the twin component, through the ``wheel_cmd`` /
``wheel_encoders`` ports; the default) or ``bridge`` (the VxWorks-era board: settings ``host``,
``port``, ``reply_timeout_s``, ``silence_timeout_s``).
"""

from codels.locomotion import codels as c
from codels.drivers import bridge, twin_link
from h2bis.drivers.platform import PlatformDriver
from h2bis.ports import ODOMETRY, SPEED_CMD, WHEEL_CMD, WHEEL_ENCODERS
from genomz.model import (Activity, Attribute, Codel, Component, Driver, ExceptionDecl, Field,
                          Function, Port, Task)
from genomz.types import Bool, Float, Int

WHEEL_RADIUS_M = 0.1  # h2bis/description/h2bis.urdf's; tests/components/test_declarations.py checks it against the model
HALF_AXLE_M = 0.28  # h2bis/description/h2bis.urdf's; tests/components/test_declarations.py checks it against the model
_POSITIVE = Float(minimum=1e-6)
_DRIVE = ("Drive",)
_LIMITS = ["max_v_mps", "max_omega_radps", "max_wheel_rad_s", "max_accel_mps2", "max_alpha_radps2"]

component = Component(
    name="locomotion",
    doc="H2bis's platform: wheel velocity loops at 5 ms, odometry, speed command with a watchdog.",
    ids={
        # geometry and limits
        "wheel_radius_m": Field(_POSITIVE, WHEEL_RADIUS_M, "wheel radius used by odometry, m"),
        "half_axle_m": Field(_POSITIVE, HALF_AXLE_M, "half the wheel track, m"),
        "max_v_mps": Field(_POSITIVE, 1.0, "forward speed limit, m/s"),
        "max_omega_radps": Field(_POSITIVE, 2.0, "turn rate limit, rad/s"),
        "max_wheel_rad_s": Field(_POSITIVE, 15.0, "wheel speed limit, rad/s"),
        "max_accel_mps2": Field(_POSITIVE, 1.0, "forward acceleration limit, m/s^2"),
        "max_alpha_radps2": Field(_POSITIVE, 2.0, "turn acceleration limit, rad/s^2"),
        "wheel_gain_per_s": Field(Float(minimum=0.0), 10.0, "wheel position-correction gain, 1/s"),
        "watchdog_s": Field(_POSITIVE, 0.05, "speed_cmd older than this (no new sample) → stop, s"),
        # odometry
        "x_m": Field(float, 0.0, "odometry x, m"),
        "y_m": Field(float, 0.0, "odometry y, m"),
        "theta_rad": Field(float, 0.0, "odometry heading, rad"),
        "v_mps": Field(float, 0.0, "measured forward speed, m/s"),
        "omega_radps": Field(float, 0.0, "measured turn rate, rad/s"),
        "right_rad": Field(float, 0.0, "last right wheel angle, rad"),
        "left_rad": Field(float, 0.0, "last left wheel angle, rad"),
        "encoders_stamp_s": Field(float, -1.0, "stamp of the last encoder reading (< 0: none yet), s"),
        # loops and commands
        "v_ref_mps": Field(float, 0.0, "forward speed set-point applied (ramped), m/s"),
        "omega_ref_radps": Field(float, 0.0, "turn rate set-point applied (ramped), rad/s"),
        "ref_right_rad": Field(float, 0.0, "right wheel reference angle, rad"),
        "ref_left_rad": Field(float, 0.0, "left wheel reference angle, rad"),
        "speed_cmd_seq": Field(int, -1, "seq of the last speed_cmd sample seen"),
        "speed_cmd_seen_s": Field(float, -1.0e9, "clock time it was first seen, s"),
        "drive_active": Field(Bool(), False, "whether Drive sets the speed"),
        "drive_v_mps": Field(float, 0.0, "Drive's forward speed, m/s"),
        "drive_omega_radps": Field(float, 0.0, "Drive's turn rate, rad/s"),
        "driver_faults": Field(Int(minimum=0), 0, "driver calls that failed"),
    },
    ports=[
        Port.out("wheel_cmd", WHEEL_CMD, doc="wheel speed set-points (written by the twin driver)"),
        Port.in_("wheel_encoders", WHEEL_ENCODERS, doc="read by the twin driver"),
        Port.out("odometry", ODOMETRY, doc="odometry pose (world) and speeds, every 5 ms"),
        Port.in_("speed_cmd", SPEED_CMD,
                 doc="platform speed command; no new sample for watchdog_s, or its writer gone → stop"),
    ],
    drivers={"platform": Driver(PlatformDriver, {"twin": twin_link.platform, "bridge": bridge.platform},
                                default="twin", doc="wheel servos and encoders")},
    tasks=[Task("wheels", period_s=c.PERIOD_S, doc="odometry and wheel velocity loops",
                cycle=Codel(c.wheel_loops,
                            reads=["driver.platform", "port.speed_cmd", "ids.wheel_radius_m",
                                   "ids.half_axle_m", "ids.max_v_mps", "ids.max_omega_radps",
                                   "ids.max_wheel_rad_s", "ids.max_accel_mps2", "ids.max_alpha_radps2",
                                   "ids.wheel_gain_per_s", "ids.watchdog_s",
                                   "ids.drive_active", "ids.drive_v_mps", "ids.drive_omega_radps"],
                            writes=["port.odometry", "ids.x_m", "ids.y_m", "ids.theta_rad", "ids.v_mps",
                                    "ids.omega_radps", "ids.right_rad", "ids.left_rad",
                                    "ids.encoders_stamp_s", "ids.v_ref_mps", "ids.omega_ref_radps", "ids.ref_right_rad", "ids.ref_left_rad",
                                    "ids.speed_cmd_seq", "ids.speed_cmd_seen_s", "ids.driver_faults"]))],
    exceptions=[ExceptionDecl("out_of_limits", doc="a speed beyond the limits", v_mps=float,
                              omega_radps=float, max_v_mps=float, max_omega_radps=float)],
    services=[
        Function("Stop", doc="Halt the wheels now (ends Drive; a newer speed_cmd sample moves the "
                             "robot again).",
                 codel=Codel(c.stop, writes=["ids.drive_active", "ids.speed_cmd_seen_s", "ids.v_ref_mps",
                                             "ids.omega_ref_radps"]),
                 interrupts=_DRIVE),
        Attribute("SetOdometry", sets=["x_m", "y_m", "theta_rad"],
                  doc="Reset the odometry pose (world), m, m, rad."),
        Attribute("SetLimits", sets=_LIMITS,
                  doc="Limits: forward speed m/s, turn rate rad/s, wheel speed rad/s, forward "
                      "acceleration m/s^2, turn acceleration rad/s^2."),
        Attribute("GetLimits", gets=_LIMITS + ["watchdog_s"], doc="The limits and the speed_cmd watchdog period."),
        Activity("Drive", task="wheels",
                 doc="Track (v, omega) for a duration, then brake to a stop (speeds reached and left "
                     "within the acceleration limits).",
                 inputs={"v_mps": Field(float, doc="forward speed, m/s"),
                         "omega_radps": Field(float, 0.0, "turn rate, rad/s"),
                         "duration_s": Field(Float(minimum=0.0, maximum=3600.0), doc="s")},
                 outputs={"x_m": Field(float, doc="odometry at the end, m"),
                          "y_m": Field(float, doc="m"), "theta_rad": Field(float, doc="rad")},
                 locals={"end_s": float},
                 codels=[Codel(c.drive_start, yields=["pause::drive"],
                               reads=["input.v_mps", "input.omega_radps", "input.duration_s",
                                      "ids.max_v_mps", "ids.max_omega_radps"],
                               writes=["ids.drive_v_mps", "ids.drive_omega_radps", "ids.drive_active",
                                       "local.end_s"]),
                         Codel(c.drive, states=["drive"], yields=["pause::drive", "brake"],
                               reads=["local.end_s"], writes=["ids.drive_v_mps", "ids.drive_omega_radps"]),
                         Codel(c.brake, states=["brake"], yields=["pause::brake", "ether"],
                               reads=["ids.v_ref_mps", "ids.omega_ref_radps", "ids.x_m", "ids.y_m",
                                      "ids.theta_rad"],
                               writes=["ids.drive_active", "output.x_m", "output.y_m", "output.theta_rad"]),
                         Codel(c.drive_stop, states=["stop"], writes=["ids.drive_active"])],
                 throws=["out_of_limits"], interrupts=_DRIVE),
    ],
).check()
