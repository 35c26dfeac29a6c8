"""The H2bis kinematic and inertial model, loaded with Pinocchio from ``h2bis/description/h2bis.urdf``.

Configuration and velocity conventions (EQUATIONS [1], [2], [5]):

- World frame: on the ground, z up. ``base_link`` (the wheel-axle centre) moves in the plane
  z = r (the wheel radius) through a Pinocchio planar root joint.
- ``q`` (nq = 10) is Pinocchio's configuration: ``[x, y, cos(theta), sin(theta), q1..q6]``,
  base position in m in the world, heading theta in rad, arm angles in rad. The wheel angles are
  not part of it: the wheels are locked in the Pinocchio model, since nothing kinematic depends
  on them (odometry integrates them elsewhere).
- ``v`` (nv = 9) is Pinocchio's tangent vector: ``[vx, vy, omega, dq1..dq6]``, the base twist in
  the *base* frame (m/s, rad/s) and the arm joint rates (rad/s).
- ``u`` (nbar = 8) is the control input: ``[w_right, w_left, dq1..dq6]``, wheel rates (rad/s,
  positive rolls forward, both wheel axes are base +y) and arm joint rates.
- ``v = T u`` with the constant 9x8 map ``T`` of [2], [5]:
  ``vx = r (w_r + w_l) / 2``, ``vy = 0``, ``omega = r (w_r - w_l) / (2 b)``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from h2bis.description import urdf_path

ARM_JOINTS = ("j1", "j2", "j3", "j4", "j5", "j6")
WHEEL_JOINTS = ("wheel_right_joint", "wheel_left_joint")
PEN_FRAME = "pen_tip"
SENSOR_FRAME = "ft_sensor"

#: Arm angles (rad) of the nominal writing configuration: j2 + j3 + j5 = pi/2 so the pen's z axis
#: points along base +x; the pen tip is then 1.00 m ahead of the axle centre, 1.26 m above the
#: ground (see the comment at the top of h2bis/description/h2bis.urdf).
NOMINAL_WRITING_Q_ARM = np.array([0.0, 0.4, 0.8, 0.0, np.pi / 2 - 1.2, 0.0])


@dataclass(frozen=True)
class MobileManipulator:
    """Pinocchio model of H2bis with its nonholonomic map.

    ``model``/``data``: the wheel-locked Pinocchio model (nq = 10, nv = 9) and its workspace
    (``data`` is scratch memory: one instance per thread). ``T`` (9x8) maps ``u`` to ``v``;
    ``T_pinv`` (8x9) is its Moore-Penrose inverse. ``wheel_radius``, ``half_axle`` in m;
    ``wheel_spin_inertia`` (kg m^2) is each wheel's inertia about its axle, which the locked
    model cannot see and the reduced inertia adds back. ``inertial_model``/``inertial_data``:
    the same model without gravity, whose inverse dynamics is ``M(q) a`` exactly (for inertia
    derivatives).
    """

    model: pin.Model
    data: pin.Data
    inertial_model: pin.Model
    inertial_data: pin.Data
    pen_frame: int
    sensor_frame: int
    wheel_radius: float
    half_axle: float
    wheel_spin_inertia: float
    T: np.ndarray
    T_pinv: np.ndarray

    @property
    def nu(self) -> int:
        """Dimension of the control input ``u`` (8)."""
        return self.T.shape[1]


def wheel_map(wheel_radius: float, half_axle: float, n_arm: int = 6) -> np.ndarray:
    """The constant map ``T`` (3 + n_arm) x (2 + n_arm) of [2], [5]: ``v = T u``."""
    r, b = wheel_radius, half_axle
    T = np.zeros((3 + n_arm, 2 + n_arm))
    T[0, :2] = r / 2.0
    T[2, 0] = r / (2.0 * b)
    T[2, 1] = -r / (2.0 * b)
    T[3:, 2:] = np.eye(n_arm)
    return T


def _wheel_geometry(xml: str) -> tuple[float, float]:
    """Wheel radius and half axle (m) read from the URDF; checks the wheel-axis convention."""
    root = ET.fromstring(xml)
    joints = {j.get("name"): j for j in root.iter("joint")}
    links = {link.get("name"): link for link in root.iter("link")}
    ys, radii = [], []
    for name in WHEEL_JOINTS:
        joint = joints[name]
        axis = np.array(joint.find("axis").get("xyz").split(), dtype=float)
        if not np.allclose(axis, [0.0, 1.0, 0.0]):
            raise ValueError(f"{name}: axis {axis} is not base +y, T of [5] assumes it is")
        ys.append(float(joint.find("origin").get("xyz").split()[1]))
        child = links[joint.find("child").get("link")]
        radii.append(float(child.find("collision/geometry/cylinder").get("radius")))
    if not np.isclose(radii[0], radii[1]) or not np.isclose(ys[0], -ys[1]):
        raise ValueError(f"wheels are not symmetric: radii {radii}, y {ys}")
    return radii[0], abs(ys[0])


def load_h2bis(urdf: str | Path | None = None) -> MobileManipulator:
    """Build the H2bis model from ``urdf`` (a path; default: ``h2bis/description/h2bis.urdf``)."""
    xml = Path(urdf if urdf is not None else urdf_path()).read_text()
    full = pin.buildModelFromXML(xml, pin.JointModelPlanar())
    wheel_ids = [full.getJointId(name) for name in WHEEL_JOINTS]
    spin_inertia = float(full.inertias[wheel_ids[0]].inertia[1, 1])
    model = pin.buildReducedModel(full, wheel_ids, pin.neutral(full))
    radius, half_axle = _wheel_geometry(xml)
    model.jointPlacements[1] = pin.SE3(np.eye(3), np.array([0.0, 0.0, radius]))
    T = wheel_map(radius, half_axle, len(ARM_JOINTS))
    inertial_model = model.copy()
    inertial_model.gravity = pin.Motion.Zero()
    return MobileManipulator(
        model=model,
        data=model.createData(),
        inertial_model=inertial_model,
        inertial_data=inertial_model.createData(),
        pen_frame=model.getFrameId(PEN_FRAME),
        sensor_frame=model.getFrameId(SENSOR_FRAME),
        wheel_radius=radius,
        half_axle=half_axle,
        wheel_spin_inertia=spin_inertia,
        T=T,
        T_pinv=np.linalg.pinv(T),
    )


def configuration(x: float, y: float, theta: float, q_arm: np.ndarray) -> np.ndarray:
    """Pinocchio configuration (10,) from the base pose (m, m, rad) and arm angles (6,) in rad."""
    return np.concatenate(([x, y, np.cos(theta), np.sin(theta)], np.asarray(q_arm, float)))


def base_pose(q: np.ndarray) -> tuple[float, float, float]:
    """Base pose ``(x, y, theta)`` (m, m, rad in (-pi, pi]) of configuration ``q``."""
    return float(q[0]), float(q[1]), float(np.arctan2(q[3], q[2]))


def arm_angles(q: np.ndarray) -> np.ndarray:
    """Arm joint angles (6,) in rad of configuration ``q``."""
    return np.array(q[4:], dtype=float)


def integrate(robot: MobileManipulator, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """Configuration reached from ``q`` after applying the constant input ``u`` for ``dt`` s.

    Exact for the base (SE(2) exponential of the constant body twist ``T u``).
    """
    return pin.integrate(robot.model, q, robot.T @ (np.asarray(u, float) * dt))


def wheel_rates(robot: MobileManipulator, v: float, omega: float) -> np.ndarray:
    """Wheel rates ``[w_right, w_left]`` (rad/s) for platform speeds v (m/s), omega (rad/s) [5]."""
    r, b = robot.wheel_radius, robot.half_axle
    return np.array([(v + b * omega) / r, (v - b * omega) / r])
