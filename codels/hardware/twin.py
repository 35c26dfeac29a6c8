"""The twin implementation of the driver protocols: thin adapters over a :class:`sim.twin.Twin`.

Each adapter gives a component exactly its own part of the robot (locomotion: the platform;
arm: the arm; force: the F/T sensor), on the twin's simulated clock. They do not step the twin:
whoever owns the twin (the lockstep or realtime clock of the runtime) does.
"""

from __future__ import annotations

from collections.abc import Sequence

from codels.hardware.arm import JointAngles
from codels.hardware.force_sensor import WrenchSample
from codels.hardware.platform import WheelAngles
from sim.twin import Twin


class TwinPlatformDriver:
    """:class:`~codels.hardware.platform.PlatformDriver` on the twin's wheels."""

    def __init__(self, twin: Twin) -> None:
        self._twin = twin

    def set_wheel_speeds(self, right_rad_s: float, left_rad_s: float) -> None:
        self._twin.set_wheel_speeds(right_rad_s, left_rad_s)

    def read_wheel_angles(self) -> WheelAngles:
        return self._twin.read_wheel_angles()


class TwinArmDriver:
    """:class:`~codels.hardware.arm.ArmDriver` on the twin's arm."""

    def __init__(self, twin: Twin) -> None:
        self._twin = twin

    def set_joint_speeds(self, speeds_rad_s: Sequence[float]) -> None:
        self._twin.set_joint_speeds(speeds_rad_s)

    def read_joint_angles(self) -> JointAngles:
        return self._twin.read_joint_angles()


class TwinForceSensorDriver:
    """:class:`~codels.hardware.force_sensor.ForceSensorDriver` on the twin's F/T sensor."""

    def __init__(self, twin: Twin) -> None:
        self._twin = twin

    def read_wrench(self) -> WrenchSample:
        return self._twin.read_wrench()
