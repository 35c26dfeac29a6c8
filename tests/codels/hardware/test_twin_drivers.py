"""The twin implementation of the driver protocols forwards to the twin, on its clock."""

import numpy as np
import pytest

from codels.hardware.arm import ArmDriver
from codels.hardware.force_sensor import ForceSensorDriver
from codels.hardware.platform import PlatformDriver
from codels.hardware.twin import TwinArmDriver, TwinForceSensorDriver, TwinPlatformDriver
from sim.twin import Twin, TwinParams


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
