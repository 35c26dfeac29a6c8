"""Potentials: values, tangent-space gradients, inertia [8], pseudo-inertia [20], impulse [19]."""

import numpy as np
import pinocchio as pin
import pytest

from codels.control import (
    board_distance,
    board_line,
    configuration,
    impact_potential,
    inverse_pseudo_inertia,
    kinematics,
    manipulability,
    predicted_impulse,
    reduced_inertia,
    wheel_rates,
)

BOARD_NORMAL = np.array([-1.0, 0.0, 0.0])  # a board ahead of the robot, facing it
SLANTED_NORMAL = np.array([-0.9, 0.3, 0.3]) / np.linalg.norm([-0.9, 0.3, 0.3])
LINE = board_line(np.array([2.0, 0.5]), np.array([-1.0, 0.3]))

POTENTIALS = {
    "manipulability": lambda robot, q: manipulability(robot, kinematics(robot, q)),
    "impact": lambda robot, q: impact_potential(robot, kinematics(robot, q), SLANTED_NORMAL),
    "board distance": lambda robot, q: board_distance(q, LINE),
}


@pytest.mark.parametrize("name", POTENTIALS)
def test_gradient_matches_tangent_finite_differences(robot, random_qs, name):
    potential, h = POTENTIALS[name], 1e-6
    for q in random_qs:
        gradient = potential(robot, q).gradient
        for k, e in enumerate(np.eye(robot.model.nv)):
            plus = potential(robot, pin.integrate(robot.model, q, h * e)).value
            minus = potential(robot, pin.integrate(robot.model, q, -h * e)).value
            assert gradient[k] == pytest.approx((plus - minus) / (2 * h), abs=1e-7)


def test_manipulability_is_the_volume_of_the_velocity_ellipsoid(robot, random_qs):
    for q in random_qs:
        Jbar = kinematics(robot, q).Jbar
        volume = np.prod(np.linalg.svd(Jbar, compute_uv=False))
        assert manipulability(robot, kinematics(robot, q)).value == pytest.approx(volume, rel=1e-9)


def test_reduced_inertia_gives_the_kinetic_energy_of_the_wheeled_model(robot, wheeled, random_qs):
    """u^T A u / 2 equals the kinetic energy of the full model, spinning wheels included."""
    rng = np.random.default_rng(3)
    for q in random_qs:
        u = rng.normal(size=robot.nu)
        energy = pin.computeKineticEnergy(wheeled.model, wheeled.data, *wheeled.state(q, u))
        assert 0.5 * u @ reduced_inertia(robot, q) @ u == pytest.approx(energy, rel=1e-10)


def test_impact_potential_is_the_normal_block_of_the_inverse_pseudo_inertia(robot, random_qs):
    for q in random_qs:
        kin = kinematics(robot, q)
        C = inverse_pseudo_inertia(robot, kin)[:3, :3]
        value = impact_potential(robot, kin, SLANTED_NORMAL).value
        assert value == pytest.approx(SLANTED_NORMAL @ C @ SLANTED_NORMAL)


def test_predicted_impulse_matches_an_elastic_spring_impact(robot, writing_q):
    """[19] with e = 1 against the reduced dynamics A du/dt = Jbar_lin^T n f, f = ke * penetration.

    The configuration is frozen over the few milliseconds of the impact, as [19] assumes.
    """
    kin = kinematics(robot, writing_q)
    J_normal = BOARD_NORMAL @ kin.Jbar[:3]
    response = np.linalg.solve(reduced_inertia(robot, writing_q), J_normal)  # du per N s
    u = np.concatenate((wheel_rates(robot, 0.02, 0.0), np.zeros(6)))  # platform at 2 cm/s
    v_impact = kin.Jbar[:3] @ u
    ke, dt, penetration, impulse = 1e6, 2e-6, 0.0, 0.0
    while True:
        penetration -= (J_normal @ u) * dt
        if penetration <= 0.0 and impulse > 0.0:
            break
        force = ke * max(penetration, 0.0)
        u = u + response * force * dt
        impulse += force * dt
    potential = impact_potential(robot, kin, BOARD_NORMAL).value
    expected = predicted_impulse(potential, v_impact, BOARD_NORMAL, restitution=1.0)
    assert impulse == pytest.approx(expected, rel=1e-3)
    assert J_normal @ u == pytest.approx(-(BOARD_NORMAL @ v_impact), rel=1e-3)  # elastic rebound


@pytest.mark.parametrize("theta", [0.0, 0.8, -2.0])
def test_board_distance_is_the_distance_to_the_board_trace(theta):
    point, normal = np.array([1.5, -0.5]), np.array([-np.cos(0.3), -np.sin(0.3)])
    line = board_line(point, normal)
    for x, y in [(0.0, 0.0), (1.0, 1.0), (-2.0, 0.5)]:
        expected = abs((np.array([x, y]) - point) @ normal) / np.linalg.norm(normal)
        value = board_distance(configuration(x, y, theta, np.zeros(6)), line).value
        assert value == pytest.approx(expected)
