"""Pure functions of the locomotion, arm and force codels, and command freshness."""

import math

import numpy as np
import pytest

from codels.arm import codels as arm
from codels.force import codels as force
from codels.locomotion import codels as locomotion
from codels.freshness import NEVER_S, NEVER_SEQ, is_fresh, observe
from codels.control.model import NOMINAL_WRITING_Q_ARM
from genomz.transport import Sample


def test_odometry_integrates_exact_arcs():
    x, y, theta = 0.0, 0.0, 0.0
    r, b = 0.1, 0.28
    for _ in range(100):  # a quarter circle of radius 1 m: wheels at (1 ± b) * pi/2 / 100 each step
        step = math.pi / 2 / 100
        x, y, theta, _, _ = locomotion.odometry_step(x, y, theta, (1 + b) * step / r, (1 - b) * step / r, r, b)
    assert (x, y, theta) == pytest.approx((1.0, 1.0, math.pi / 2), abs=1e-12)


def test_wheel_rates_keep_the_curvature_at_the_wheel_limit():
    right, left = locomotion.wheel_rates(2.0, 1.0, 0.1, 0.28, 15.0)
    assert max(abs(right), abs(left)) == pytest.approx(15.0)
    assert (right - left) / (right + left) == pytest.approx(0.28 * 1.0 / 2.0)


def test_ramps_and_references():
    assert locomotion.ramp(0.0, 1.0, 0.005) == 0.005 and locomotion.ramp(0.003, 0.0, 0.005) == 0.0
    assert locomotion.follow(0.0, 0.0, 100.0, 0.005) == locomotion.MAX_WHEEL_LAG_RAD


def test_quintic_profile_and_move_duration():
    assert arm.quintic(0.0) == (0.0, 0.0) and arm.quintic(1.0) == (1.0, 0.0) and arm.quintic(2.0) == (1.0, 0.0)
    assert arm.quintic(0.5) == (0.5, arm.QUINTIC_PEAK_SPEED)
    limits = np.array([1.0, 2.0])
    duration = arm.move_duration_s(np.zeros(2), np.array([0.5, 2.0]), limits, 0.5)
    assert duration == pytest.approx(2.0 * arm.QUINTIC_PEAK_SPEED)  # joint 2: 2 rad at 1 rad/s peak


def test_joint_speeds_stop_at_the_joint_limits():
    dq = arm.limited(np.array([-1.0, 1.0, 5.0]), np.array([-1.0, 1.0, 0.0]), -np.ones(3), np.ones(3),
                     np.full(3, 2.0))
    assert dq.tolist() == [0.0, 0.0, 2.0]


def test_the_tool_weight_at_rest_is_what_the_sensor_reads_in_the_writing_pose():
    mass, com = force.tool_inertia(force.robot())
    assert mass == pytest.approx(0.4) and com == pytest.approx([0.0, 0.0, 0.03375])
    rotation = force.sensor_rotation(NOMINAL_WRITING_Q_ARM.tolist(), 0.0)
    weight = force.weight_wrench(rotation, mass, com)
    # the pen points along world +x: gravity is along the sensor's +x
    assert weight[:3] == pytest.approx([mass * 9.81, 0.0, 0.0], abs=1e-9)
    assert weight[3:] == pytest.approx(np.cross(com, weight[:3]))


def test_the_pen_wrench_is_the_opposite_of_the_contact_load_moved_to_the_tip():
    rotation = np.eye(3)
    contact = np.array([0.0, 0.0, -5.0, 0.0, 0.0, 0.0])  # the board pushes the pen back along its z
    f, t = force.pen_wrench_world(rotation, contact, [0.0, 0.0, 0.15])
    assert f.tolist() == [0.0, 0.0, 5.0] and np.allclose(t, 0.0)
    sideways = np.array([1.0, 0.0, 0.0, 0.0, 0.15, 0.0])  # a force at the tip: moment p x f
    f, t = force.pen_wrench_world(rotation, sideways, [0.0, 0.0, 0.15])
    assert np.allclose(t, 0.0)


def test_the_low_pass_filter_reaches_63_percent_in_one_time_constant():
    y, dt, fc = np.zeros(1), 0.01, 5.0
    steps = int(round(1 / (2 * math.pi * fc * dt)))
    for _ in range(steps):
        y = force.lowpass(y, np.ones(1), fc, dt)
    assert y[0] == pytest.approx(1 - math.exp(-2 * math.pi * fc * dt * steps))


def test_freshness_by_arrival_on_the_reader_clock():
    seq, seen = observe(Sample({}, 0.0, 7), NEVER_SEQ, NEVER_S, 1.0)
    assert (seq, seen) == (7, NEVER_S) and not is_fresh(seen, 1.0, 0.05)  # first sight: unknown age
    seq, seen = observe(Sample({}, 0.0, 8), seq, seen, 1.01)
    assert is_fresh(seen, 1.055, 0.05) and not is_fresh(seen, 1.06, 0.05)
    assert observe(Sample({}, 0.0, 8), seq, seen, 1.2) == (8, 1.01)  # the same sample again
    assert observe(None, seq, seen, 1.2) == (8, 1.01)
