"""The platform driver interface: two differential-drive wheel velocity servos.

Every implementation (the PyBullet twin, the bridge to the VxWorks-era board) satisfies
:class:`PlatformDriver`. Conventions: SI units, angles in radians, speeds in rad/s, wheel
angles cumulative (they do not wrap), positive = the robot moves forward; time stamps in
seconds on the clock of whatever produced the measurement (simulated time for the twin, board
time for the bridge).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@dataclass(frozen=True)
class WheelAngles:
    """Measured wheel angles, rad (cumulative), and when they were measured, s."""

    right_rad: float
    left_rad: float
    stamp_s: float


@runtime_checkable
class PlatformDriver(Protocol):
    """The wheel actuators and encoders of a differential-drive platform."""

    def set_wheel_speeds(self, right_rad_s: float, left_rad_s: float) -> None:
        """Command the wheel velocity servos, rad/s (the servo saturates at its limit)."""
        ...

    def read_wheel_angles(self) -> WheelAngles:
        """The latest encoder reading of both wheels."""
        ...
