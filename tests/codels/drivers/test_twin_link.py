"""The twin-link drivers (through the component's ports) and the bridge driver factories."""

import pytest

from codels.drivers import bridge, twin_link
from h2bis.drivers.arm import ArmDriver
from h2bis.drivers.faults import DriverFault, NoMeasurement
from h2bis.drivers.force_sensor import ForceSensorDriver
from h2bis.drivers.platform import PlatformDriver, WheelAngles
from genomz.runtime.drivers import DriverContext
from genomz.transport import Sample
from sim.board_emulator import BoardEmulator


class FakePort:
    """An out port that keeps what is written, or an in port holding one sample."""

    def __init__(self, value=None):
        self.written = []
        self.sample = None if value is None else Sample(value, 1.0, 1)

    def write(self, value):
        self.written.append(value)

    def read(self):
        return self.sample


def context(ports=None, **settings) -> DriverContext:
    return DriverContext("comp", "slot", settings, ports or {}, clock=None, log=lambda msg: None)


def test_twin_link_drivers_write_their_command_port_and_read_their_measurement_ports():
    ports = {"wheel_cmd": FakePort(), "joint_cmd": FakePort(),
             "wheel_encoders": FakePort({"right_rad": 1.0, "left_rad": 2.0, "stamp_s": 0.5}),
             "arm_encoders": FakePort({"angles_rad": [0.1] * 6, "stamp_s": 0.5}),
             "ft_raw": FakePort({"force_n": [1.0, 2.0, 3.0], "torque_nm": [0.0] * 3, "stamp_s": 0.4})}
    platform, arm, force = (twin_link.platform(context(ports)), twin_link.arm(context(ports)),
                            twin_link.force_sensor(context(ports)))
    assert isinstance(platform, PlatformDriver) and isinstance(arm, ArmDriver)
    assert isinstance(force, ForceSensorDriver) and not isinstance(force, PlatformDriver)
    platform.set_wheel_speeds(1.5, -1.5)
    arm.set_joint_speeds([0.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    assert ports["wheel_cmd"].written == [{"right_rad_s": 1.5, "left_rad_s": -1.5}]
    assert ports["joint_cmd"].written == [{"speeds_rad_s": [0.0, 0.1, 0.0, 0.0, 0.0, 0.0]}]
    assert platform.read_wheel_angles() == WheelAngles(1.0, 2.0, 0.5)
    assert arm.read_joint_angles().angles_rad == (0.1,) * 6
    assert force.read_wrench().force_n == (1.0, 2.0, 3.0) and force.read_wrench().stamp_s == 0.4
    with pytest.raises(ValueError, match="expected 6"):
        arm.set_joint_speeds([0.0])


def test_a_twin_link_read_before_the_twin_published_is_a_driver_fault():
    platform = twin_link.platform(context({"wheel_cmd": FakePort(), "wheel_encoders": FakePort()}))
    with pytest.raises(NoMeasurement) as e:
        platform.read_wheel_angles()
    assert isinstance(e.value, DriverFault) and "wheel_encoders" in str(e.value)


def test_twin_link_drivers_take_no_settings():
    with pytest.raises(ValueError, match="takes no settings"):
        twin_link.arm(context({}, host="x"))


def test_bridge_factories_build_the_driver_from_the_settings():
    with BoardEmulator() as board:
        driver = bridge.platform(context(host="127.0.0.1", port=board.address[1], reply_timeout_s=0.5))
        try:
            assert driver.config.board_port == board.address[1] and driver.config.reply_timeout_s == 0.5
            assert isinstance(driver, PlatformDriver) and isinstance(driver, ArmDriver)
            driver.set_wheel_speeds(1.0, 1.0)
            assert driver.read_wheel_angles().stamp_s >= 0.0
        finally:
            driver.close()
    with pytest.raises(ValueError, match="unknown setting 'hots'"):
        bridge.arm(context(hots="10.0.0.2"))
    assert issubclass(bridge.BridgeFault, DriverFault)
