"""Helpers for the twin's tests: the writing pose, a board behind the pen, holding still."""

import math
from dataclasses import replace

import numpy as np

from h2bis.board import BoardParams
from sim.twin import Twin

#: Arm angles with the pen pointing forward (+x of base_link), 1.26 m above the ground.
WRITING_Q_ARM = (0.0, 0.4, 0.8, 0.0, math.pi / 2 - 1.2, 0.0)


def board_behind_pen(twin: Twin, depth_m: float, **board_fields) -> BoardParams:
    """A board facing the robot whose surface is ``depth_m`` behind the pen tip (pen along +x)."""
    tip, _ = twin.true_pen_tip_pose()
    return replace(BoardParams(**board_fields), surface_center_m=(tip[0] - depth_m, tip[1], tip[2]),
                   yaw_rad=0.0)


def hold_still(twin: Twin, ticks: int, gain_per_s: float = 20.0) -> None:
    """Run ``ticks`` control ticks with proportional position loops on the encoders, as the
    locomotion and arm components' actuator loops would, holding the pose of the first tick."""
    q_hold = np.array(twin.read_joint_angles().angles_rad)
    wheels_hold = np.array(_wheel_angles(twin))
    for _ in range(ticks):
        twin.set_joint_speeds(-gain_per_s * (np.array(twin.read_joint_angles().angles_rad) - q_hold))
        twin.set_wheel_speeds(*(-gain_per_s * (np.array(_wheel_angles(twin)) - wheels_hold)))
        twin.tick()


def _wheel_angles(twin: Twin) -> tuple[float, float]:
    reading = twin.read_wheel_angles()
    return reading.right_rad, reading.left_rad
