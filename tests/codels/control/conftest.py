"""Shared fixtures of the codels.control tests: the H2bis model and random configurations."""

import numpy as np
import pinocchio as pin
import pytest

from codels.control import NOMINAL_WRITING_Q_ARM, configuration, load_h2bis
from codels.control.model import ARM_JOINTS, WHEEL_JOINTS
from h2bis.description import urdf_path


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
    steps = rng.normal(scale=0.5, size=(5, robot.model.nv))
    return [pin.integrate(robot.model, writing_q, step) for step in steps]


class WheeledModel:
    """The full Pinocchio model of the URDF, wheels as joints, in the same world frame as the
    wheel-locked ``robot``: an independent reference for what the locked model and T claim."""

    def __init__(self, robot):
        self.model = pin.buildModelFromXML(urdf_path().read_text(), pin.JointModelPlanar())
        self.model.jointPlacements[1] = robot.model.jointPlacements[1]
        self.data = self.model.createData()
        self.T = robot.T

    def state(self, q, u):
        """Full configuration and velocity for the locked ``q`` (wheel angles 0) and input ``u``."""
        q_full, v_full = pin.neutral(self.model), np.zeros(self.model.nv)
        q_full[:4], v_full[:3] = q[:4], (self.T @ u)[:3]
        for i, name in enumerate(ARM_JOINTS):
            joint = self.model.joints[self.model.getJointId(name)]
            q_full[joint.idx_q], v_full[joint.idx_v] = q[4 + i], u[2 + i]
        for i, name in enumerate(WHEEL_JOINTS):
            v_full[self.model.joints[self.model.getJointId(name)].idx_v] = u[i]
        return q_full, v_full


@pytest.fixture(scope="session")
def wheeled(robot):
    return WheeledModel(robot)
