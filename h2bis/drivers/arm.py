"""The arm driver interface: joint velocity servos and joint encoders of the 6R arm.

Every implementation satisfies :class:`ArmDriver`. Joints are ordered j1 … j6 (h2bis/description/h2bis.urdf);
angles in radians, speeds in rad/s, time stamps in seconds on the producer's clock.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

ARM_JOINT_COUNT = 6


@dataclass(frozen=True)
class JointAngles:
    """Measured joint angles j1 … j6, rad, and when they were measured, s."""

    angles_rad: tuple[float, ...]
    stamp_s: float


@runtime_checkable
class ArmDriver(Protocol):
    """The joint actuators and encoders of the arm."""

    def set_joint_speeds(self, speeds_rad_s: Sequence[float]) -> None:
        """Command the six joint velocity servos, rad/s (each saturates at its limit)."""
        ...

    def read_joint_angles(self) -> JointAngles:
        """The latest encoder reading of the six joints."""
        ...
