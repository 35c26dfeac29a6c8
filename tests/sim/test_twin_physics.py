"""Physics sanity of the twin: driving, the F/T sensor at rest, pressing the board."""

import xml.etree.ElementTree as ET

import numpy as np
import pybullet
import pytest

from sim.sensors import ForceSensorParams
from sim.twin import GRAVITY_M_S2, URDF_PATH, WHEEL_RADIUS_M
from tests.sim.twin_support import WRITING_Q_ARM, board_behind_pen, hold_still

NO_FT_NOISE = dict(force_noise_std_n=0.0, torque_noise_std_nm=0.0)


def trapezoid_speeds_m_s(distance_m: float, top_m_s: float, accel_m_s2: float, tick_s: float):
    """Per-tick forward speeds of a trapezoidal profile and the distance they add up to."""
    speeds, covered_m, speed = [], 0.0, 0.0
    while (remaining := distance_m - covered_m) > 1e-6:
        speed = min(top_m_s, speed + accel_m_s2 * tick_s, np.sqrt(2 * accel_m_s2 * remaining))
        speeds.append(speed)
        covered_m += speed * tick_s
    return speeds, covered_m


def test_a_straight_drive_covers_its_distance_within_one_percent(make_twin):
    twin = make_twin()
    tick_s = twin.params.tick_substeps / twin.params.physics_rate_hz
    speeds, commanded_m = trapezoid_speeds_m_s(1.0, top_m_s=0.3, accel_m_s2=0.5, tick_s=tick_s)
    for speed in speeds:
        twin.set_wheel_speeds(speed / WHEEL_RADIUS_M, speed / WHEEL_RADIUS_M)
        twin.tick()
    twin.set_wheel_speeds(0.0, 0.0)
    twin.step(200)
    x, y, yaw = twin.true_base_pose()
    assert x == pytest.approx(commanded_m, rel=0.01)
    assert abs(y) < 0.005 and abs(yaw) < 0.005


def tool_inertials() -> list[tuple[float, float]]:
    """(mass kg, COM height above the sensor frame along its z, m) of the tool's links, from
    the URDF text (ft_sensor, then pen_tip whose frame is pen_tip_joint's offset further)."""
    robot = ET.parse(URDF_PATH).getroot()
    pen_offset_m = float(robot.find("joint[@name='pen_tip_joint']/origin").get("xyz").split()[2])
    inertials = []
    for link, offset_m in (("ft_sensor", 0.0), ("pen_tip", pen_offset_m)):
        inertial = robot.find(f"link[@name='{link}']/inertial")
        com_z = float(inertial.find("origin").get("xyz").split()[2])
        inertials.append((float(inertial.find("mass").get("value")), offset_m + com_z))
    return inertials


@pytest.mark.parametrize("arm_q", [WRITING_Q_ARM, (0.0,) * 6], ids=["pen-forward", "arm-up"])
def test_the_ft_sensor_at_rest_reads_the_tool_weight(make_twin, arm_q):
    twin = make_twin(initial_arm_q_rad=arm_q)
    inertials = tool_inertials()
    _, pen_orientation = twin.true_pen_tip_pose()  # the pen_tip frame is parallel to the sensor's
    sensor_rotation = np.array(pybullet.getMatrixFromQuaternion(pen_orientation)).reshape(3, 3)
    gravity_in_sensor = sensor_rotation.T @ [0.0, 0.0, -GRAVITY_M_S2]
    mass_kg = sum(mass for mass, _ in inertials)
    first_moment = sum(mass * com_z for mass, com_z in inertials) * np.array([0.0, 0.0, 1.0])
    samples = []
    for _ in range(50):
        twin.step(twin.params.ft_period_steps)
        samples.append(np.array(twin.read_wrench().force_n + twin.read_wrench().torque_nm))
    bias = np.array(twin.params.force_sensor.force_bias_n + twin.params.force_sensor.torque_bias_nm)
    mean = np.mean(samples, axis=0) - bias
    np.testing.assert_allclose(mean[:3], mass_kg * gravity_in_sensor, atol=0.02 * mass_kg * GRAVITY_M_S2)
    np.testing.assert_allclose(mean[3:], np.cross(first_moment, gravity_in_sensor), atol=0.005)


def test_the_ft_reading_is_in_the_sensor_s_own_frame(make_twin):
    """A sensor mounted turned by 90° about z reads the same load with x, y rotated."""
    straight = make_twin(initial_arm_q_rad=WRITING_Q_ARM, force_sensor=ForceSensorParams(**NO_FT_NOISE))
    turned = make_twin(initial_arm_q_rad=WRITING_Q_ARM,
                       force_sensor=ForceSensorParams(**NO_FT_NOISE, frame_rpy_rad=(0.0, 0.0, np.pi / 2)))
    a, b = straight.true_wrench(), turned.true_wrench()
    np.testing.assert_allclose(b, [a[1], -a[0], a[2], a[4], -a[3], a[5]], atol=1e-9)
    assert abs(a[0]) > 3.0


@pytest.mark.parametrize("stiffness_n_per_m", [3e3, 1e4])
def test_pressing_the_board_by_a_known_depth_reads_stiffness_times_depth(make_twin, stiffness_n_per_m):
    twin = make_twin(initial_arm_q_rad=WRITING_Q_ARM)
    depth_m = 5.0 / stiffness_n_per_m  # about the 5 N set-point of DESIGN §5
    twin.place_board(board_behind_pen(twin, depth_m, stiffness_n_per_m=stiffness_n_per_m))
    hold_still(twin, ticks=200)
    pushes_n = []
    for _ in range(20):
        hold_still(twin, ticks=2)
        pushes_n.append(-twin.read_wrench().force_n[2] + twin.params.force_sensor.force_bias_n[2])
    expected_n = stiffness_n_per_m * depth_m
    assert np.mean(pushes_n) == pytest.approx(expected_n, rel=0.10)
    assert twin.true_contact_force_n() == pytest.approx(expected_n, rel=0.10)


def test_no_contact_no_force_and_the_board_can_be_moved_away(make_twin):
    twin = make_twin(initial_arm_q_rad=WRITING_Q_ARM)
    assert twin.true_contact_force_n() == 0.0
    pressed = board_behind_pen(twin, 0.001)
    twin.place_board(pressed)
    hold_still(twin, ticks=40)
    assert twin.true_contact_force_n() > 5.0
    far = board_behind_pen(twin, -0.10)
    twin.place_board(far)
    hold_still(twin, ticks=40)
    assert twin.true_contact_force_n() == 0.0
    assert twin.board == far
