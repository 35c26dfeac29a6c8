"""The sensor models report what their parameters say: resolution, errors, bias, noise."""

import numpy as np
import pytest

from sim.sensors import (ForceSensorParams, ForceTorqueSensor, OdometryErrorParams,
                         WheelEncoderParams, WheelOdometrySensor, quantized, wrench_transform)
from tests.sim.twin_support import WRITING_Q_ARM

SAMPLES = 4000


def test_quantization_error_is_uniform_within_half_a_count():
    resolution = 1e-3
    angles = np.random.default_rng(1).uniform(-10, 10, SAMPLES)
    error = quantized(angles, resolution) - angles
    assert np.max(np.abs(error)) <= resolution / 2 + 1e-12
    assert np.std(error) == pytest.approx(resolution / np.sqrt(12), rel=0.05)
    assert np.allclose(np.round(quantized(angles, resolution) / resolution),
                       quantized(angles, resolution) / resolution)


def odometry(seed: int, **errors) -> WheelOdometrySensor:
    return WheelOdometrySensor(WheelEncoderParams(ticks_per_turn=2**30), OdometryErrorParams(**errors),
                               np.random.default_rng(seed), np.zeros(2))


def test_wheel_radius_errors_scale_the_counted_rotation_with_the_given_spread():
    errors = []
    for seed in range(SAMPLES // 2):
        sensor = odometry(seed, wheel_radius_error_std=0.01, slip_noise_rad_per_sqrt_rad=0.0)
        sensor.update(np.array([10.0, -10.0]))
        errors.extend(sensor.reading_rad() / [10.0, -10.0] - 1.0)
    assert np.std(errors) == pytest.approx(0.01, rel=0.05)
    assert abs(np.mean(errors)) < 4 * 0.01 / np.sqrt(len(errors))


def test_slip_is_a_random_walk_growing_with_the_square_root_of_rotation():
    sigma, turns_rad, steps = 0.01, 16.0, 64
    final_errors = []
    for seed in range(1000):
        sensor = odometry(seed, wheel_radius_error_std=0.0, slip_noise_rad_per_sqrt_rad=sigma)
        for k in range(1, steps + 1):
            sensor.update(np.array([turns_rad, turns_rad]) * k / steps)
        final_errors.extend(sensor.reading_rad() - turns_rad)
    assert np.std(final_errors) == pytest.approx(sigma * np.sqrt(turns_rad), rel=0.07)
    assert abs(np.mean(final_errors)) < 4 * sigma * np.sqrt(turns_rad / len(final_errors))


def test_ft_noise_and_bias_match_their_parameters():
    params = ForceSensorParams(force_noise_std_n=0.1, torque_noise_std_nm=0.004,
                               force_bias_n=(0.5, -1.0, 2.0), torque_bias_nm=(0.01, 0.0, -0.02))
    sensor = ForceTorqueSensor(params, np.random.default_rng(3))
    truth = np.array([1.0, 2.0, -3.0, 0.1, -0.2, 0.3])
    samples = [sensor.sample(truth, 0.0) for _ in range(SAMPLES)]
    raw = np.array([sample.force_n + sample.torque_nm for sample in samples])
    error = raw - truth
    std = np.repeat([0.1, 0.004], 3)
    np.testing.assert_allclose(np.std(error, axis=0), std, rtol=0.05)
    np.testing.assert_allclose(np.mean(error, axis=0), params.force_bias_n + params.torque_bias_nm,
                               atol=4 * np.max(std) / np.sqrt(SAMPLES))


def test_wrench_transform_moves_the_moment_and_rotates():
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # B = A turned 90° about z
    origin = np.array([0.0, 0.0, 0.5])
    force_down = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
    sideways = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(wrench_transform(rotation, origin) @ force_down, [0, 0, -10, 0, 0, 0])
    # 1 N along A's x, applied at A's origin, seen from 0.5 m above: moment -0.5 about A's y
    np.testing.assert_allclose(wrench_transform(np.eye(3), origin) @ sideways, [1, 0, 0, 0, -0.5, 0])
    np.testing.assert_allclose(wrench_transform(rotation, np.zeros(3)) @ sideways, [0, -1, 0, 0, 0, 0], atol=1e-15)


def test_twin_ft_samples_are_truth_plus_bias_plus_noise_at_100_hz(make_twin):
    params = ForceSensorParams(force_noise_std_n=0.2, torque_noise_std_nm=0.01)
    twin = make_twin(initial_arm_q_rad=WRITING_Q_ARM, force_sensor=params)
    errors, stamps = [], []
    for _ in range(400):
        twin.step(twin.params.ft_period_steps)
        sample = twin.read_wrench()
        errors.append(np.array(sample.force_n + sample.torque_nm) - twin.true_wrench())
        stamps.append(sample.stamp_s)
    std = np.repeat([0.2, 0.01], 3)
    np.testing.assert_allclose(np.std(errors, axis=0), std, rtol=0.12)
    np.testing.assert_allclose(np.mean(errors, axis=0), params.force_bias_n + params.torque_bias_nm,
                               atol=4 * np.max(std) / np.sqrt(len(errors)))
    np.testing.assert_allclose(np.diff(stamps), 0.01, atol=1e-12)


def test_the_ft_sample_is_held_between_sampling_instants(make_twin):
    twin = make_twin(initial_arm_q_rad=WRITING_Q_ARM)
    twin.step(10)
    sample = twin.read_wrench()
    twin.step(9)
    assert twin.read_wrench() == sample and sample.stamp_s == 0.01
    twin.step(1)
    assert twin.read_wrench().stamp_s == 0.02 and twin.read_wrench() != sample


def test_twin_encoders_report_truth_at_their_resolution(make_twin):
    twin = make_twin(initial_arm_q_rad=WRITING_Q_ARM)
    twin.set_joint_speeds([0.3, -0.2, 0.1, 0.5, -0.4, 0.6])
    twin.step(137)
    resolution = twin.params.arm_encoders.resolution_rad
    reading = np.array(twin.read_joint_angles().angles_rad)
    assert np.max(np.abs(reading - twin.true_joint_angles_rad())) <= resolution / 2 + 1e-12
    assert np.allclose(np.round(reading / resolution) * resolution, reading, atol=1e-15)
    wheels = twin.read_wheel_angles()
    ticks = np.array([wheels.right_rad, wheels.left_rad]) / twin.params.wheel_encoders.resolution_rad
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-6)
