"""The URDF and the Pinocchio model: structure, the nonholonomic map T [2], [5], integration."""

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from codels.control import (
    NOMINAL_WRITING_Q_ARM,
    arm_angles,
    base_pose,
    configuration,
    frame_pose,
    integrate,
    pen_pose,
    wheel_rates,
)
from codels.control.model import WHEEL_JOINTS
from h2bis.description import urdf_path


@pytest.fixture(scope="module")
def urdf():
    return ET.parse(urdf_path()).getroot()


def test_every_link_has_inertia_and_collision_geometry(urdf):
    for link in urdf.iter("link"):
        name = link.get("name")
        assert float(link.find("inertial/mass").get("value")) > 0.0, name
        inertia = link.find("inertial/inertia")
        assert all(float(inertia.get(k)) > 0.0 for k in ("ixx", "iyy", "izz")), name
        assert link.find("collision/geometry") is not None, name


def test_named_frames_and_joint_types(urdf):
    links = {link.get("name") for link in urdf.iter("link")}
    joints = {j.get("name"): j.get("type") for j in urdf.iter("joint")}
    assert {"base_link", "ft_sensor", "pen_tip"} <= links
    assert all(joints[name] == "continuous" for name in WHEEL_JOINTS)
    assert all(joints[f"j{i}"] == "revolute" for i in range(1, 7))
    assert joints["ft_sensor_joint"] == joints["pen_tip_joint"] == "fixed"
    for joint in urdf.iter("joint"):
        if joint.get("type") in ("revolute", "continuous"):
            limit = joint.find("limit")
            assert float(limit.get("effort")) > 0 and float(limit.get("velocity")) > 0


def test_locked_model_keeps_the_mass_and_drops_the_wheel_joints(robot, wheeled):
    full = wheeled.model
    assert (robot.model.nq, robot.model.nv, robot.nu) == (10, 9, 8)
    assert "wheel_right_joint" not in robot.model.names
    assert sum(i.mass for i in robot.model.inertias) == pytest.approx(sum(i.mass for i in full.inertias))


def test_T_turns_platform_speeds_into_the_body_twist(robot):
    v, omega = 0.3, -0.7
    u = np.concatenate((wheel_rates(robot, v, omega), np.zeros(6)))
    np.testing.assert_allclose((robot.T @ u)[:3], [v, 0.0, omega], atol=1e-12)


def test_T_rolls_the_wheels_without_slipping(robot, wheeled, random_qs):
    """For v = T u the wheels' ground-contact points have zero velocity, in the full model."""
    full, data = wheeled.model, wheeled.data
    rng = np.random.default_rng(0)
    for q in random_qs:
        pin.forwardKinematics(full, data, *wheeled.state(q, rng.normal(size=robot.nu)))
        for name in WHEEL_JOINTS:
            frame = full.getFrameId(name.replace("joint", "link"))
            twist = pin.getFrameVelocity(full, data, frame, pin.LOCAL_WORLD_ALIGNED)
            to_ground = np.array([0.0, 0.0, -robot.wheel_radius])
            np.testing.assert_allclose(twist.linear + np.cross(twist.angular, to_ground), 0, atol=1e-12)


def test_integrate_follows_the_unicycle_arc(robot):
    v, omega, duration = 0.4, 0.5, 2.0
    u = np.concatenate((wheel_rates(robot, v, omega), np.zeros(6)))
    q = configuration(0.0, 0.0, 0.0, NOMINAL_WRITING_Q_ARM)
    for _ in range(10):
        q = integrate(robot, q, u, duration / 10)
    radius = v / omega
    expected = (radius * np.sin(omega * duration), radius * (1 - np.cos(omega * duration)), omega * duration)
    np.testing.assert_allclose(base_pose(q), expected, atol=1e-12)


def test_configuration_round_trip():
    q = configuration(1.0, -2.0, 3.0, NOMINAL_WRITING_Q_ARM)
    np.testing.assert_allclose(base_pose(q), (1.0, -2.0, 3.0))
    np.testing.assert_allclose(arm_angles(q), NOMINAL_WRITING_Q_ARM)


@pytest.mark.parametrize("theta", [0.0, 1.0, -2.5])
def test_nominal_writing_pose_points_the_pen_forward_beyond_the_platform(robot, urdf, theta):
    q = configuration(0.5, 0.2, theta, NOMINAL_WRITING_Q_ARM)
    xi = pen_pose(robot, q)
    heading = np.array([np.cos(theta), np.sin(theta), 0.0])
    np.testing.assert_allclose(xi[:3, 2], heading, atol=1e-12)
    half_length = float(urdf.find("link/collision/geometry/box").get("size").split()[0]) / 2
    reach = (xi[:3, 3] - [0.5, 0.2, 0.0]) @ heading
    assert reach > half_length + 0.1
    assert 0.8 < xi[2, 3] < 1.6


def test_sensor_frame_is_behind_the_pen_tip_along_the_pen(robot, urdf, random_qs):
    pen_offset = float(urdf.find("joint[@name='pen_tip_joint']/origin").get("xyz").split()[2])
    for q in random_qs:
        sensor, pen = frame_pose(robot, q, robot.sensor_frame), pen_pose(robot, q)
        np.testing.assert_allclose(sensor[:3, :3], pen[:3, :3], atol=1e-12)
        np.testing.assert_allclose(sensor[:3, 3] + pen_offset * pen[:3, 2], pen[:3, 3], atol=1e-12)
