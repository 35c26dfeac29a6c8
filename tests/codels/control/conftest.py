"""Shared fixtures of the codels.control tests: the H2bis model and random configurations."""

import numpy as np
import pinocchio as pin
import pytest

from codels.control import NOMINAL_WRITING_Q_ARM, configuration, load_h2bis


@pytest.fixture(scope="session")
def robot():
    return load_h2bis()


@pytest.fixture(scope="session")
def writing_q():
    """Nominal writing configuration, the base at (0.3, -0.2) heading 0.4 rad."""
    return configuration(0.3, -0.2, 0.4, NOMINAL_WRITING_Q_ARM)


@pytest.fixture(scope="session")
def random_qs(robot, writing_q):
    """Configurations scattered around the writing one (within ~0.5 rad per joint)."""
    rng = np.random.default_rng(4)
    return [pin.integrate(robot.model, writing_q, rng.normal(scale=0.5, size=robot.model.nv)) for _ in range(5)]
