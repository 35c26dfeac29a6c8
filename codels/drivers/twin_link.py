"""Drivers for the H2bis components running against the twin component, through their ports.

Each factory gets the component's :class:`~genomz.runtime.drivers.DriverContext` and returns an
object that satisfies a driver Protocol by writing the component's own command out port and
reading its measurement in ports (docs/h2bis-ports.md): the twin reads the commands and writes
the measurements, so that lockstep pins what a driver reads like any other port.

| factory | protocol | writes | reads |
|---|---|---|---|
| :func:`platform` | PlatformDriver | ``wheel_cmd`` | ``wheel_encoders`` |
| :func:`arm` | ArmDriver | ``joint_cmd`` | ``arm_encoders`` |
| :func:`force_sensor` | ForceSensorDriver | | ``ft_raw`` |

A read before the twin published anything raises :class:`~h2bis.drivers.faults.NoMeasurement`.
These drivers take no settings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from h2bis.drivers.arm import ARM_JOINT_COUNT, JointAngles
from h2bis.drivers.faults import NoMeasurement
from h2bis.drivers.force_sensor import WrenchSample
from h2bis.drivers.platform import WheelAngles


def _latest(ports: Mapping[str, Any], name: str) -> dict:
    sample = ports[name].read()
    if sample is None:
        raise NoMeasurement(f"port {name} was never written (is the twin running and connected?)")
    return sample.value


def _no_settings(ctx) -> None:
    if ctx.settings:
        raise ValueError(f"{ctx.component}: driver {ctx.slot} (twin) takes no settings, "
                         f"got {', '.join(sorted(ctx.settings))}")


class PortPlatform:
    """:class:`~h2bis.drivers.platform.PlatformDriver` over ``wheel_cmd`` / ``wheel_encoders``."""

    def __init__(self, ports: Mapping[str, Any]) -> None:
        self._ports = ports

    def set_wheel_speeds(self, right_rad_s: float, left_rad_s: float) -> None:
        self._ports["wheel_cmd"].write({"right_rad_s": right_rad_s, "left_rad_s": left_rad_s})

    def read_wheel_angles(self) -> WheelAngles:
        v = _latest(self._ports, "wheel_encoders")
        return WheelAngles(v["right_rad"], v["left_rad"], v["stamp_s"])


class PortArm:
    """:class:`~h2bis.drivers.arm.ArmDriver` over ``joint_cmd`` / ``arm_encoders``."""

    def __init__(self, ports: Mapping[str, Any]) -> None:
        self._ports = ports

    def set_joint_speeds(self, speeds_rad_s: Sequence[float]) -> None:
        if len(speeds_rad_s) != ARM_JOINT_COUNT:
            raise ValueError(f"expected {ARM_JOINT_COUNT} joint speeds, got {len(speeds_rad_s)}")
        self._ports["joint_cmd"].write({"speeds_rad_s": [float(s) for s in speeds_rad_s]})

    def read_joint_angles(self) -> JointAngles:
        v = _latest(self._ports, "arm_encoders")
        return JointAngles(tuple(v["angles_rad"]), v["stamp_s"])


class PortForceSensor:
    """:class:`~h2bis.drivers.force_sensor.ForceSensorDriver` over ``ft_raw``."""

    def __init__(self, ports: Mapping[str, Any]) -> None:
        self._ports = ports

    def read_wrench(self) -> WrenchSample:
        v = _latest(self._ports, "ft_raw")
        return WrenchSample(tuple(v["force_n"]), tuple(v["torque_nm"]), v["stamp_s"])


def platform(ctx) -> PortPlatform:
    _no_settings(ctx)
    return PortPlatform(ctx.ports)


def arm(ctx) -> PortArm:
    _no_settings(ctx)
    return PortArm(ctx.ports)


def force_sensor(ctx) -> PortForceSensor:
    _no_settings(ctx)
    return PortForceSensor(ctx.ports)
