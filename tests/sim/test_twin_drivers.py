"""The twin's sensor and command API fits the driver protocols: thin adapters over a
:class:`sim.twin.Twin`, one per protocol, forward to the twin on its clock (they do not step it)."""

from collections.abc import Sequence

import numpy as np
import pytest

from h2bis.drivers.arm import ArmDriver, JointAngles
from h2bis.drivers.force_sensor import ForceSensorDriver, WrenchSample
from h2bis.drivers.platform import PlatformDriver, WheelAngles
from sim.twin import Twin, TwinParams


class TwinPlatformDriver:
    """:class:`~h2bis.drivers.platform.PlatformDriver` on the twin's wheels."""

    def __init__(self, twin: Twin) -> None:
        self._twin = twin

    def set_wheel_speeds(self, right_rad_s: float, left_rad_s: float) -> None:
        self._twin.set_wheel_speeds(right_rad_s, left_rad_s)

    def read_wheel_angles(self) -> WheelAngles:
        return self._twin.read_wheel_angles()


class TwinArmDriver:
    """:class:`~h2bis.drivers.arm.ArmDriver` on the twin's arm."""

    def __init__(self, twin: Twin) -> None:
        self._twin = twin

    def set_joint_speeds(self, speeds_rad_s: Sequence[float]) -> None:
        self._twin.set_joint_speeds(speeds_rad_s)

    def read_joint_angles(self) -> JointAngles:
        return self._twin.read_joint_angles()


class TwinForceSensorDriver:
    """:class:`~h2bis.drivers.force_sensor.ForceSensorDriver` on the twin's F/T sensor."""

    def __init__(self, twin: Twin) -> None:
        self._twin = twin

    def read_wrench(self) -> WrenchSample:
        return self._twin.read_wrench()


@pytest.fixture
def twin():
    twin = Twin(TwinParams())
    yield twin
    twin.close()


def test_each_adapter_satisfies_its_protocol_only(twin):
    platform, arm, force = TwinPlatformDriver(twin), TwinArmDriver(twin), TwinForceSensorDriver(twin)
    assert isinstance(platform, PlatformDriver) and not isinstance(platform, ArmDriver)
    assert isinstance(arm, ArmDriver) and not isinstance(arm, ForceSensorDriver)
    assert isinstance(force, ForceSensorDriver) and not isinstance(force, PlatformDriver)


def test_commands_move_the_twin_and_readings_come_from_its_sensors(twin):
    platform, arm, force = TwinPlatformDriver(twin), TwinArmDriver(twin), TwinForceSensorDriver(twin)
    platform.set_wheel_speeds(2.0, 1.0)
    arm.set_joint_speeds([0.2, 0.0, 0.0, 0.0, 0.0, -0.2])
    twin.step(100)
    wheels, joints = platform.read_wheel_angles(), arm.read_joint_angles()
    assert wheels == twin.read_wheel_angles() and joints == twin.read_joint_angles()
    assert wheels.stamp_s == joints.stamp_s == twin.time_s == 0.1
    np.testing.assert_allclose([wheels.right_rad, wheels.left_rad], twin.true_wheel_angles_rad(), rtol=0.01)
    assert wheels.right_rad > wheels.left_rad > 0.05
    np.testing.assert_allclose(np.array(joints.angles_rad)[[0, 5]], [0.02, -0.02], atol=1e-3)
    assert force.read_wrench() == twin.read_wrench() and force.read_wrench().stamp_s == 0.1
