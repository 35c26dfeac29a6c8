"""Situation, error convention, J against finite differences, Jbar u against integrated motion."""

import numpy as np
import pinocchio as pin

from codels.control import integrate, jacobian_derivative, kinematics, pen_pose, situation_error

STEP = 1e-6


def tangent_difference(robot, q, k, f):
    """Central difference of ``f`` along tangent direction ``k`` of ``q``."""
    e = np.zeros(robot.model.nv)
    e[k] = STEP
    return f(pin.integrate(robot.model, q, e)), f(pin.integrate(robot.model, q, -e))


def test_J_matches_finite_differences_of_the_forward_kinematics(robot, random_qs):
    for q in random_qs:
        J = kinematics(robot, q).J
        for k in range(robot.model.nv):
            plus, minus = tangent_difference(robot, q, k, lambda qq: pen_pose(robot, qq))
            linear = (plus[:3, 3] - minus[:3, 3]) / (2 * STEP)
            angular = pin.log3(plus[:3, :3] @ minus[:3, :3].T) / (2 * STEP)
            np.testing.assert_allclose(J[:, k], np.concatenate((linear, angular)), atol=1e-6)


def test_kinematics_pose_is_the_forward_kinematics(robot, random_qs):
    for q in random_qs:
        np.testing.assert_allclose(kinematics(robot, q).xi, pen_pose(robot, q), atol=1e-15)


def test_Jbar_u_is_the_velocity_of_the_integrated_motion(robot, writing_q):
    """Integrate a constant u (wheels and arm) and differentiate the pen trajectory in time."""
    u = np.array([2.0, -1.0, 0.3, -0.2, 0.25, 0.4, -0.3, 0.5])
    dt, q, poses, predicted = 1e-3, writing_q, [], []
    for _ in range(400):
        kin = kinematics(robot, q)
        poses.append(kin.xi)
        predicted.append(kin.Jbar @ u)
        q = integrate(robot, q, u, dt)
    for k in range(1, len(poses) - 1):
        linear = (poses[k + 1][:3, 3] - poses[k - 1][:3, 3]) / (2 * dt)
        angular = pin.log3(poses[k + 1][:3, :3] @ poses[k - 1][:3, :3].T) / (2 * dt)
        np.testing.assert_allclose(np.concatenate((linear, angular)), predicted[k], atol=1e-5)


def test_situation_error_is_what_the_velocity_must_do_in_unit_time(robot, random_qs):
    """Moving at the constant twist e for 1 s (about world axes) reaches the desired pose."""
    xi, xi_desired = pen_pose(robot, random_qs[0]), pen_pose(robot, random_qs[1])
    e = situation_error(xi_desired, xi)
    np.testing.assert_allclose(xi[:3, 3] + e[:3], xi_desired[:3, 3], atol=1e-12)
    np.testing.assert_allclose(pin.exp3(e[3:]) @ xi[:3, :3], xi_desired[:3, :3], atol=1e-12)
    np.testing.assert_allclose(situation_error(xi, xi), 0.0, atol=1e-12)


def test_jacobian_derivative_matches_finite_differences_of_J(robot, random_qs):
    for q in random_qs:
        dJ = jacobian_derivative(kinematics(robot, q))
        for k in range(robot.model.nv):
            plus, minus = tangent_difference(robot, q, k, lambda qq: kinematics(robot, qq).J)
            np.testing.assert_allclose(dJ[k], (plus - minus) / (2 * STEP), atol=1e-7)
