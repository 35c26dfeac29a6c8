"""Generalized inverses [6], [7], their damping, the null-space projector, the weighting M_x."""

import numpy as np
import pytest

from codels.control import (
    NO_DAMPING,
    Damping,
    configuration,
    kinematics,
    null_space_projector,
    platform_weighting,
    pseudo_inverse,
    weighted_pseudo_inverse,
)
from codels.control.inverse import damping_factor

SINGULAR_Q_ARM = np.zeros(6)  # arm straight up: j1, j4, j6 aligned


@pytest.fixture(scope="module")
def jacobians(robot, random_qs):
    return [kinematics(robot, q).Jbar for q in random_qs]


@pytest.fixture(scope="module")
def mx_inverse():
    return np.linalg.inv(platform_weighting(50.0))


def test_undamped_pseudo_inverse_is_moore_penrose(jacobians):
    for Jbar in jacobians:
        np.testing.assert_allclose(pseudo_inverse(Jbar, NO_DAMPING), np.linalg.pinv(Jbar), atol=1e-9)


def test_undamped_weighted_inverse_is_a_right_inverse(jacobians, mx_inverse):
    for Jbar in jacobians:
        inverse = weighted_pseudo_inverse(Jbar, mx_inverse, NO_DAMPING)
        np.testing.assert_allclose(Jbar @ inverse, np.eye(6), atol=1e-10)


def test_internal_motion_does_not_move_the_end_effector(jacobians, mx_inverse):
    rng = np.random.default_rng(1)
    for Jbar in jacobians:
        inverses = (pseudo_inverse(Jbar, NO_DAMPING), weighted_pseudo_inverse(Jbar, mx_inverse, NO_DAMPING))
        for inverse in inverses:
            z = rng.normal(size=Jbar.shape[1])
            np.testing.assert_allclose(Jbar @ null_space_projector(Jbar, inverse) @ z, 0.0, atol=1e-10)


def test_weighted_inverse_minimises_the_weighted_norm(jacobians, mx_inverse):
    """[6] with Jbar* equals the KKT solution of min (u - z)^T M_x (u - z) s.t. Jbar u = xi_dot."""
    Mx = np.linalg.inv(mx_inverse)
    rng = np.random.default_rng(2)
    for Jbar in jacobians:
        xi_dot, z = rng.normal(size=6), rng.normal(size=8)
        inverse = weighted_pseudo_inverse(Jbar, mx_inverse, NO_DAMPING)
        u = inverse @ xi_dot + null_space_projector(Jbar, inverse) @ z
        kkt = np.block([[Mx, Jbar.T], [Jbar, np.zeros((6, 6))]])
        u_kkt = np.linalg.solve(kkt, np.concatenate((Mx @ z, xi_dot)))[:8]
        np.testing.assert_allclose(u, u_kkt, atol=1e-9)


def test_platform_cost_keeps_the_wheels_still(robot, writing_q):
    Jbar = kinematics(robot, writing_q).Jbar
    xi_dot = np.array([0.0, 0.05, 0.02, 0.0, 0.0, 0.0])
    inputs = [
        weighted_pseudo_inverse(Jbar, np.linalg.inv(platform_weighting(cost))) @ xi_dot
        for cost in (1.0, 10.0, 100.0, 1000.0)
    ]
    wheels = [np.linalg.norm(u[:2]) for u in inputs]
    assert all(np.diff(wheels) < 0)
    assert wheels[-1] < 1e-2 * wheels[0] and wheels[-1] < 1e-2 * np.linalg.norm(inputs[-1])


def test_no_damping_at_the_writing_configuration(robot, writing_q, mx_inverse):
    Jbar = kinematics(robot, writing_q).Jbar
    assert damping_factor(Jbar @ mx_inverse @ Jbar.T, Damping()) == 0.0
    np.testing.assert_allclose(
        weighted_pseudo_inverse(Jbar, mx_inverse), weighted_pseudo_inverse(Jbar, mx_inverse, NO_DAMPING)
    )


def test_damping_bounds_the_inverse_at_a_singularity(robot):
    damping = Damping(threshold=0.02, max_damping=0.05)
    Jbar = kinematics(robot, configuration(0.0, 0.0, 0.0, SINGULAR_Q_ARM)).Jbar
    assert np.linalg.svd(Jbar, compute_uv=False)[-1] < 1e-9
    # damped least squares: every singular value sigma / (sigma^2 + lambda^2) <= 1 / (2 lambda)
    assert np.linalg.norm(pseudo_inverse(Jbar, damping), 2) <= 1.0 / (2 * damping.max_damping) + 1e-9


def test_damping_grows_continuously_towards_the_wrist_singularity(robot):
    """q5 -> 0 aligns j4 and j6; with the base nearly frozen nothing else makes up for it."""
    damping = Damping(threshold=0.02, max_damping=0.05)
    frozen_base = np.linalg.inv(platform_weighting(1e4))
    factors = []
    for q5 in (0.3, 0.05, 0.02, 0.005, 0.0):
        q_arm = np.array([0.0, 0.4, 0.8, 0.0, q5, 0.0])
        Jbar = kinematics(robot, configuration(0.0, 0.0, 0.0, q_arm)).Jbar
        factors.append(damping_factor(Jbar @ frozen_base @ Jbar.T, damping))
    assert factors[0] == 0.0
    assert all(np.diff(factors) >= 0.0) and 0.0 < factors[-1] <= damping.max_damping**2
