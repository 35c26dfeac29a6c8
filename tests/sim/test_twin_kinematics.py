"""One model file, two engines: Pinocchio's and PyBullet's forward kinematics of the pen tip."""

import numpy as np
import pinocchio as pin

from sim.twin import ARM_JOINTS, URDF_PATH, WHEEL_RADIUS_M

CONFIGURATIONS = 20


def pinocchio_pen_tip(model: pin.Model, data: pin.Data, base_pose, arm_q) -> pin.SE3:
    """World pose of pen_tip; Pinocchio's planar joint holds base_link at z = 0, PyBullet's
    world has the ground at z = 0, so base_link is lifted by the wheel radius."""
    q = pin.neutral(model)
    x, y, yaw = base_pose
    q[:4] = [x, y, np.cos(yaw), np.sin(yaw)]
    for name, angle in zip(ARM_JOINTS, arm_q):
        q[model.joints[model.getJointId(name)].idx_q] = angle
    pin.framesForwardKinematics(model, data, q)
    lift = pin.SE3(np.eye(3), np.array([0.0, 0.0, WHEEL_RADIUS_M]))
    return lift * data.oMf[model.getFrameId("pen_tip")]


def random_configuration(rng: np.random.Generator, model: pin.Model):
    base_pose = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi))
    arm_q = [rng.uniform(model.lowerPositionLimit[model.joints[model.getJointId(name)].idx_q],
                         model.upperPositionLimit[model.joints[model.getJointId(name)].idx_q])
             for name in ARM_JOINTS]
    return base_pose, arm_q


def test_pinocchio_and_pybullet_agree_on_the_pen_tip(make_twin):
    twin = make_twin()
    model = pin.buildModelFromXML(URDF_PATH.read_text(), pin.JointModelPlanar())
    data = model.createData()
    rng = np.random.default_rng(2024)
    for _ in range(CONFIGURATIONS):
        base_pose, arm_q = random_configuration(rng, model)
        twin.set_configuration(base_pose, arm_q)
        position, quaternion = twin.true_pen_tip_pose()
        bullet = pin.XYZQUATToSE3(np.concatenate([position, quaternion]))
        expected = pinocchio_pen_tip(model, data, base_pose, arm_q)
        assert np.linalg.norm(bullet.translation - expected.translation) < 1e-3
        assert np.linalg.norm(pin.log3(bullet.rotation.T @ expected.rotation)) < 1e-3
        x, y, yaw = twin.true_base_pose()
        assert np.hypot(x - base_pose[0], y - base_pose[1]) < 1e-6  # PyBullet reports float32 poses
        assert abs(np.angle(np.exp(1j * (yaw - base_pose[2])))) < 1e-6
