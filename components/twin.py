"""The twin component: the H2bis PyBullet twin hosted as a genomz component.

Ports are those of docs/h2bis-ports.md. The world is the driver slot ``world`` (kind
``pybullet``), built from the deployment's driver settings, for instance::

    drivers = { world = { kind = "pybullet", seed = 3,
                          initial_arm_q_rad = [0.0, 0.4, 0.8, 0.0, 0.3708, 0.0],
                          board = { surface_center_m = [1.5, 0.0, 1.2], stiffness_n_per_m = 5e3 } } }

(any :class:`sim.twin.TwinParams` field; nested tables for its parameter sets). Under lockstep the
clock master must tick at 200 Hz: one tick of the genomz clock is one twin tick (5 ms).

A convenience: ``params = { board_pose = [x, y, yaw] }`` moves the board's surface centre to
``(x, y)`` (m, world; its height and surface as the settings make them) facing ``yaw`` (rad: the
heading of the direction into the board) when the physics task starts, before the first tick.
"""

from h2bis.ports import (ARM_ENCODERS, FT_RAW, JOINT_CMD, TRUTH, WHEEL_CMD,
                                    WHEEL_ENCODERS)
from genomz.model import Codel, Component, Driver, ExceptionDecl, Field, Function, Port, Task
from genomz.types import Array, Bool, Float, Int, Optional
from codels.twin import codels as c

_BOARD = c.board_defaults()
_WORLD = ["driver.world"]

component = Component(
    name="twin",
    doc="The H2bis twin: PyBullet physics at 1 kHz stepped 5 ms per tick, sensors, ground truth.",
    ids={
        "cmd_timeout_s": Field(Float(minimum=0.0), 0.05,
                               "commands not renewed for this long are replaced by zero, s"),
        "wheel_cmd_seq": Field(int, -1, "seq of the last wheel_cmd sample seen"),
        "wheel_cmd_seen_s": Field(float, -1.0e9, "clock time it was first seen, s"),
        "joint_cmd_seq": Field(int, -1, "seq of the last joint_cmd sample seen"),
        "joint_cmd_seen_s": Field(float, -1.0e9, "clock time it was first seen, s"),
        "ft_stamp_s": Field(float, c.NO_FT_STAMP, "twin time of the last F/T sample published, s"),
        "board_pose": Field(Optional(Array(Float(), size=3)), None,
                            "board surface centre x, y (m, world) and yaw (rad), set before the first tick "
                            "(none: as the driver settings place it)"),
    },
    ports=[
        Port.in_("wheel_cmd", WHEEL_CMD, doc="wheel speed set-points"),
        Port.in_("joint_cmd", JOINT_CMD, doc="joint speed set-points j1..j6"),
        Port.out("wheel_encoders", WHEEL_ENCODERS, lossy=True, doc="every tick"),
        Port.out("arm_encoders", ARM_ENCODERS, lossy=True, doc="every tick"),
        Port.out("ft_raw", FT_RAW, lossy=True,
                 doc="each new F/T sample (100 Hz), sensor frame, raw: bias, noise, tool weight"),
        Port.out("truth", TRUTH, lossy=True, doc="ground truth, for evaluation only"),
    ],
    drivers={"world": Driver(c.World, {"pybullet": c.world}, default="pybullet",
                             doc="the PyBullet world; settings: sim.twin.TwinParams fields")},
    tasks=[Task("physics", period_s=c.PHYSICS_PERIOD_S,
                doc="apply commands, step one tick, publish sensors and truth",
                start=Codel(c.place_board_at_pose, reads=["ids.board_pose", *_WORLD]),
                cycle=Codel(c.physics_cycle,
                            reads=["port.wheel_cmd", "port.joint_cmd", "ids.cmd_timeout_s", *_WORLD],
                            writes=["ids.wheel_cmd_seq", "ids.wheel_cmd_seen_s", "ids.joint_cmd_seq",
                                    "ids.joint_cmd_seen_s", "ids.ft_stamp_s", "port.wheel_encoders",
                                    "port.arm_encoders", "port.ft_raw", "port.truth"]))],
    exceptions=[ExceptionDecl("not_paused", doc="Step needs a paused twin (Pause first)")],
    services=[
        Function("Reset", doc="Rebuild the world as its settings made it (twin time 0, robot at its "
                              "initial pose); the board stays where it is.",
                 codel=Codel(c.reset, reads=_WORLD, writes=["ids.ft_stamp_s"])),
        Function("PlaceBoard", doc="Replace the board: surface centre and yaw (world), size, surface.",
                 inputs={
                     "x_m": Field(float, _BOARD.surface_center_m[0], "surface centre x, m"),
                     "y_m": Field(float, _BOARD.surface_center_m[1], "surface centre y, m"),
                     "z_m": Field(float, _BOARD.surface_center_m[2], "surface centre z, m"),
                     "yaw_rad": Field(float, _BOARD.yaw_rad, "yaw of the inward normal, rad"),
                     "stiffness_n_per_m": Field(Float(minimum=1.0), _BOARD.stiffness_n_per_m,
                                                "contact stiffness, N/m"),
                     "damping_n_s_per_m": Field(Float(minimum=0.0), _BOARD.damping_n_s_per_m,
                                                "contact damping, N·s/m"),
                     "friction": Field(Float(minimum=0.0), _BOARD.friction, "pen-on-board friction"),
                     "width_m": Field(Float(minimum=0.01), _BOARD.width_m, "width, m"),
                     "height_m": Field(Float(minimum=0.01), _BOARD.height_m, "height, m"),
                     "thickness_m": Field(Float(minimum=0.001), _BOARD.thickness_m, "thickness, m"),
                 },
                 codel=Codel(c.place_board, reads=["input.x_m", "input.y_m", "input.z_m",
                                                   "input.yaw_rad", "input.stiffness_n_per_m",
                                                   "input.damping_n_s_per_m", "input.friction",
                                                   "input.width_m", "input.height_m",
                                                   "input.thickness_m", *_WORLD])),
        Function("Pause", doc="Freeze the world: ticks no longer step it (sensors keep publishing).",
                 codel=Codel(c.pause, reads=_WORLD)),
        Function("Resume", doc="Let ticks step the world again.", codel=Codel(c.resume, reads=_WORLD)),
        Function("Step", doc="Advance a paused world by a number of ticks, now.",
                 inputs={"ticks": Field(Int(minimum=1, maximum=100_000), 1, "5 ms ticks")},
                 outputs={"time_s": Field(float, doc="twin time reached, s")},
                 codel=Codel(c.step, reads=["input.ticks", *_WORLD], writes=["output.time_s"]),
                 throws=["not_paused"]),
        Function("GetTime", doc="The twin's simulated time and the genomz clock's.",
                 outputs={"time_s": Field(float, doc="twin time, s"),
                          "physics_steps": Field(int, doc="physics steps since construction or reset"),
                          "paused": Field(Bool(), doc="whether ticks are ignored"),
                          "clock_s": Field(float, doc="the component's genomz clock, s")},
                 codel=Codel(c.get_time, reads=_WORLD,
                             writes=["output.time_s", "output.physics_steps", "output.paused",
                                     "output.clock_s"])),
    ],
).check()
