"""Closed-loop kinematic integrations of the laws [9], [11], [12]-[17] on the H2bis model."""

from functools import partial

import numpy as np
import pinocchio as pin
import pytest

from codels.control import (
    WRITING_SELECTION,
    Gains,
    OperationalController,
    board_distance,
    board_line,
    contact_frame,
    hybrid_control,
    impact_potential,
    integrate,
    kinematic_control,
    kinematics,
    manipulability,
    pen_pose,
    predicted_impulse,
    situation_error,
)

BOARD_NORMAL = np.array([-1.0, 0.0, 0.0])  # a board ahead of the robot (+x), facing it


def run(robot, q, step, duration, dt):
    """Integrate ``u = step(kin, t)`` with the exact kinematics; returns the visited kinematics."""
    visited = []
    for k in range(int(round(duration / dt))):
        kin = kinematics(robot, q)
        visited.append(kin)
        q = integrate(robot, q, step(kin, k * dt), dt)
    return visited


def offset_pose(xi, translation, rotation_vector):
    """``xi`` translated and rotated (rotation vector about world axes)."""
    target = xi.copy()
    target[:3, 3] += translation
    target[:3, :3] = pin.exp3(np.asarray(rotation_vector, float)) @ xi[:3, :3]
    return target


def test_kinematic_control_error_decays_at_the_rates_W_reg_sets(robot, writing_q):
    rates = np.array([1.0, 2.0, 3.0, 2.0, 2.0, 2.0])  # 1/s; one rate for the rotation
    controller = OperationalController(robot, Gains(W_reg=np.diag(rates)))
    target = offset_pose(pen_pose(robot, writing_q), [0.02, -0.03, 0.01], [0.03, -0.05, 0.04])
    dt, duration = 1e-3, 1.0
    def step(kin, t):
        return controller.kinematic_step(kin, target, np.zeros(6))

    visited = run(robot, writing_q, step, duration, dt)
    errors = np.array([situation_error(target, kin.xi) for kin in visited])
    times = dt * np.arange(len(errors))
    magnitudes = np.column_stack((np.abs(errors[:, :3]), np.linalg.norm(errors[:, 3:], axis=1)))
    for column, rate in enumerate(rates[:4]):
        fitted = -np.polyfit(times, np.log(magnitudes[:, column]), 1)[0]
        assert fitted == pytest.approx(rate, rel=5e-3)
        euler = magnitudes[0, column] * (1.0 - rate * dt) ** np.arange(len(times))  # the sampled law
        np.testing.assert_allclose(magnitudes[:, column], euler, rtol=2e-3)
    axes = errors[:, 3:] / magnitudes[:, 3:]
    np.testing.assert_allclose(axes, np.tile(axes[0], (len(axes), 1)), atol=1e-3)  # a fixed axis


def test_kinematic_control_tracks_a_moving_target_with_its_feedforward(robot, writing_q):
    controller = OperationalController(robot)
    start, velocity = pen_pose(robot, writing_q), np.array([0.0, 0.05, -0.03, 0.0, 0.0, 0.1])

    def target(t):
        return offset_pose(start, velocity[:3] * t, velocity[3:] * t)

    def step(kin, t):
        return controller.kinematic_step(kin, target(t), velocity)

    visited = run(robot, writing_q, step, 1.0, 1e-3)
    worst = max(np.linalg.norm(situation_error(target(k * 1e-3), kin.xi)) for k, kin in enumerate(visited))
    assert worst < 1e-4


def potential_climb(robot, q, potential, ascent, duration=2.0, dt=1e-2):
    """Internal motion only (z of [11] through the projector of [7]) at the control period;
    the potential's values and the pen poses visited."""
    controller = OperationalController(robot, Gains(ascent=ascent, platform_cost=1.0))

    def step(kin, t):
        inverse, projector = controller.inverse_and_projector(kin)
        return projector @ controller.internal_motion(kin, potential)

    visited = run(robot, q, step, duration, dt)
    return np.array([potential(kin).value for kin in visited]), np.array([kin.xi for kin in visited])


def distance_to_the_board_ahead(kin):
    return board_distance(kin.q, board_line(np.array([1.2, 0.0]), BOARD_NORMAL[:2]))


POTENTIALS = {  # name: (potential factory, ascent gain in u^2 per unit of potential)
    "manipulability": (lambda robot: partial(manipulability, robot), 100.0),
    "impact": (lambda robot: partial(impact_potential, robot, normal=BOARD_NORMAL), 1.0),
    "board distance": (lambda robot: distance_to_the_board_ahead, 5.0),
}


@pytest.mark.parametrize("name", POTENTIALS)
def test_internal_motion_raises_each_potential_while_the_pen_stays_put(robot, writing_q, name):
    factory, ascent = POTENTIALS[name]
    values, poses = potential_climb(robot, writing_q, factory(robot), ascent)
    assert np.all(np.diff(values) > 0.0)
    assert values[-1] > 1.01 * values[0]
    drift = np.linalg.norm(poses[:, :3, 3] - poses[0, :3, 3], axis=1)
    assert drift.max() < 1e-4
    turn = [np.linalg.norm(situation_error(poses[0], xi)[3:]) for xi in poses]
    assert max(turn) < 1e-3


def test_raising_the_impact_potential_lowers_the_predicted_impulse(robot, writing_q):
    factory, ascent = POTENTIALS["impact"]
    values, _ = potential_climb(robot, writing_q, factory(robot), ascent)
    v_impact = -0.02 * BOARD_NORMAL  # 2 cm/s towards the board
    impulses = [predicted_impulse(value, v_impact, BOARD_NORMAL, restitution=0.2) for value in values]
    assert np.all(np.diff(impulses) < 0.0)
    assert impulses[-1] < 0.98 * impulses[0]


@pytest.mark.parametrize(
    "ke, ke_est, kpf, board_yaw",
    [(1e4, 2e4, 10.0, 0.0), (3e3, 3e3, 5.0, 0.4), (1e4, 1e4, 20.0, -0.3)],
)
def test_hybrid_control_regulates_the_contact_force_and_tracks_the_tangential_speed(
    robot, writing_q, ke, ke_est, kpf, board_yaw
):
    """Against a spring board f = ke * penetration, [12]-[17] drive f to f* with the time constant
    ke_est / (kpf ke), while the pen slides along the board at the desired speed.

    The board faces the robot, turned by ``board_yaw`` about the vertical (the writing base
    heading is 0.4 rad, so only 0.4 puts the pen square to it)."""
    f_desired = np.array([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    controller = OperationalController(robot, Gains(kpf=np.full(6, kpf), ke_est=np.full(6, ke_est)))
    normal = -np.array([np.cos(board_yaw), np.sin(board_yaw), 0.0])
    rotation = contact_frame(normal)
    start = pen_pose(robot, writing_q)  # the pen touches the board at t = 0
    velocity = np.concatenate((rotation @ [0.0, 0.04, 0.02], np.zeros(3)))  # along the board
    line = board_line(start[:2, 3], normal[:2])
    time_constant = ke_est / (kpf * ke)
    forces = []

    def step(kin, t):
        force = np.zeros(6)
        force[0] = ke * max((kin.xi[:3, 3] - start[:3, 3]) @ -normal, 0.0)
        forces.append(force[0])
        target = offset_pose(start, velocity[:3] * t, np.zeros(3))
        return controller.hybrid_step(
            kin, target, velocity, force, f_desired, rotation,
            potential=lambda k: board_distance(k.q, line),
        )

    dt = 1e-3
    visited = run(robot, writing_q, step, 6 * time_constant, dt)
    times = dt * np.arange(len(forces))
    force_error = f_desired[0] - np.array(forces)
    first_order = f_desired[0] * np.exp(-times / time_constant)
    np.testing.assert_allclose(force_error, first_order, atol=0.02 * f_desired[0])
    fitting = (times > 0) & (times < 3 * time_constant)
    fitted = -1.0 / np.polyfit(times[fitting], np.log(force_error[fitting]), 1)[0]
    assert fitted == pytest.approx(time_constant, rel=0.02)
    assert abs(force_error[-1]) < 0.01 * f_desired[0]
    in_plane = np.array([kin.xi[:3, 3] - start[:3, 3] for kin in visited]) @ rotation[:, 1:]
    tangential_speed = np.diff(in_plane, axis=0) / dt
    expected_speed = rotation[:, 1:].T @ velocity[:3]
    np.testing.assert_allclose(tangential_speed - expected_speed, 0.0, atol=1e-4)
    np.testing.assert_allclose(in_plane, np.outer(times, expected_speed), atol=1e-4)
    turn = [np.linalg.norm(situation_error(start, kin.xi)[3:]) for kin in visited]
    assert max(turn) < 1e-4  # orientation held


def test_hybrid_control_with_all_speed_directions_is_the_kinematic_law(robot, writing_q):
    kin = kinematics(robot, writing_q)
    controller = OperationalController(robot)
    inverse, projector = controller.inverse_and_projector(kin)
    rng = np.random.default_rng(5)
    xi_dot, z, xi_dot_f = rng.normal(size=6), rng.normal(size=8), rng.normal(size=6)
    rotation = contact_frame(np.array([-0.8, 0.6, 0.0]))
    expected = kinematic_control(inverse, projector, xi_dot, np.zeros(6), np.eye(6), z)
    u = hybrid_control(inverse, projector, rotation, np.eye(6), xi_dot, xi_dot_f, z)
    np.testing.assert_allclose(u, expected)


def test_hybrid_control_moves_only_the_pen_normal_for_a_force_error(robot, writing_q):
    """With the writing selection, a force error alone moves the pen along -n_c only."""
    kin = kinematics(robot, writing_q)
    controller = OperationalController(robot)
    inverse, projector = controller.inverse_and_projector(kin)
    normal = np.array([-0.8, 0.6, 0.0])
    rotation = contact_frame(normal)
    xi_dot_f = np.array([0.01, 0.3, -0.2, 0.1, 0.1, 0.1])  # only the x (normal) entry may count
    u = hybrid_control(inverse, projector, rotation, WRITING_SELECTION, np.zeros(6), xi_dot_f, np.zeros(8))
    np.testing.assert_allclose(kin.Jbar @ u, np.concatenate((-0.01 * normal, np.zeros(3))), atol=1e-12)


def test_contact_frame_is_right_handed_with_x_into_the_surface():
    normal = np.array([-0.8, 0.6, 0.0])
    rotation = contact_frame(normal)
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(rotation[:, 0], -normal)
    np.testing.assert_allclose(rotation[:, 2], [0.0, 0.0, 1.0])
