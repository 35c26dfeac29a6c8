"""The port types of docs/h2bis-ports.md, declared once for the twin and the four components.

Units are SI and in the field names; frames are named in the docs. ``stamp_s`` is the writer's
genomz clock time (simulated time under lockstep). A component declaring a port of the contract
takes its type from here, so that writer and reader cannot drift apart.
"""

from genomz.types import Array, Field, Float, Struct

ARM_JOINT_COUNT = 6

VEC3 = Array(Float(), size=3)
VEC6 = Array(Float(), size=ARM_JOINT_COUNT)
QUATERNION = Array(Float(), size=4)
STAMP = Field(Float(), doc="writer's clock time, s (simulated time under lockstep)")

WHEEL_CMD = Struct(
    right_rad_s=Field(Float(), doc="right wheel speed set-point, rad/s (positive: forward)"),
    left_rad_s=Field(Float(), doc="left wheel speed set-point, rad/s (positive: forward)"),
)
JOINT_CMD = Struct(speeds_rad_s=Field(VEC6, doc="joint speed set-points j1..j6, rad/s"))

WHEEL_ENCODERS = Struct(
    right_rad=Field(Float(), doc="right wheel angle, rad, cumulative"),
    left_rad=Field(Float(), doc="left wheel angle, rad, cumulative"),
    stamp_s=STAMP,
)
ARM_ENCODERS = Struct(angles_rad=Field(VEC6, doc="joint angles j1..j6, rad"), stamp_s=STAMP)
FT_RAW = Struct(
    force_n=Field(VEC3, doc="force, N, sensor frame, raw (bias, noise, tool weight)"),
    torque_nm=Field(VEC3, doc="torque about the sensor origin, N·m, sensor frame, raw"),
    stamp_s=STAMP,
)
TRUTH = Struct(
    base=Field(VEC3, doc="base_link pose in the world: x m, y m, yaw rad"),
    pen_position=Field(VEC3, doc="pen_tip position in the world, m"),
    pen_quaternion=Field(QUATERNION, doc="pen_tip orientation in the world, quaternion x y z w"),
    contact_force_n=Field(VEC3, doc="force the robot exerts on the board, world frame, N"),
    stamp_s=STAMP,
)

ODOMETRY = Struct(
    x_m=Field(Float(), doc="base_link x in the world, m"),
    y_m=Field(Float(), doc="base_link y in the world, m"),
    theta_rad=Field(Float(), doc="heading in the world, rad, in (-pi, pi]"),
    v_mps=Field(Float(), doc="forward speed, m/s"),
    omega_radps=Field(Float(), doc="turn rate, rad/s"),
    stamp_s=STAMP,
)
SPEED_CMD = Struct(
    v_mps=Field(Float(), doc="forward speed set-point, m/s"),
    omega_radps=Field(Float(), doc="turn rate set-point, rad/s"),
    stamp_s=STAMP,
)
JOINT_STATE = Struct(
    q_rad=Field(VEC6, doc="joint angles j1..j6, rad"),
    dq_radps=Field(VEC6, doc="joint speeds j1..j6, rad/s (from the encoders)"),
    stamp_s=STAMP,
)
JOINT_SPEED_CMD = Struct(dq_radps=Field(VEC6, doc="joint speed set-points j1..j6, rad/s"),
                         stamp_s=STAMP)
WRENCH = Struct(
    force_n=Field(VEC3, doc="force the pen exerts on the environment, world frame, N"),
    torque_nm=Field(VEC3, doc="torque about the pen tip, world frame, N·m"),
    stamp_s=STAMP,
)
