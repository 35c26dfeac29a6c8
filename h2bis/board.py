"""The blackboard: a vertical, compliant box whose pose, stiffness, damping and friction are
parameters.

Board frame: origin at the centre of the writing surface; x normal to the surface, pointing
into the board (the direction the robot faces when it writes); y horizontal, along the
surface; z up. The board stands vertical, so its pose is the surface centre (world, m) and a
yaw (rad) about the world z axis.

The contact is PyBullet's compliant contact: ``changeDynamics(contactStiffness=k,
contactDamping=c)`` (both must be given, or neither is used) turns the contact constraint into
a spring-damper, so that a pen pressed ``d`` metres into the surface feels ``k * d`` newtons at
rest. The friction given here is the pen-on-board coefficient (the twin gives the pen a
coefficient of 1, and PyBullet multiplies the two).

The default damping, 50 N·s/m, is near-critical for the mass that actually moves against this
spring, the pen tip (0.1 kg; the arm behind it is velocity-servoed): 2 sqrt(k m) = 63 N·s/m at
1e4 N/m (damping ratio 0.8), 35 at 3e3 (1.4). The contact is a linear spring-damper
(Kelvin-Voigt), which puts a step of ``c * v`` on the force at the instant of contact where a
real surface starts from zero (Hunt-Crossley); an over-damped board (200 N·s/m, this twin's
first default) adds 4 N of that step to every 2 cm/s impact, 0.8 f*, whatever the controller
does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pybullet_utils.bullet_client import BulletClient


@dataclass(frozen=True)
class BoardParams:
    """Where the board is and what its surface is like (defaults: the twin's board)."""

    surface_center_m: tuple[float, float, float] = (2.0, 0.0, 1.2)
    yaw_rad: float = 0.0
    width_m: float = 2.0
    height_m: float = 1.0
    thickness_m: float = 0.05
    stiffness_n_per_m: float = 1e4
    damping_n_s_per_m: float = 50.0
    friction: float = 0.3

    def normal_into_board(self) -> np.ndarray:
        """The board frame's x axis in the world: unit normal pointing into the board."""
        return np.array([math.cos(self.yaw_rad), math.sin(self.yaw_rad), 0.0])

    def signed_distance_m(self, point_m: np.ndarray) -> float:
        """Distance of a world point in front of the surface, m (negative: inside the board)."""
        return float(-(np.asarray(point_m) - self.surface_center_m) @ self.normal_into_board())

    def box_center_m(self) -> np.ndarray:
        """The centre of the board's box (half a thickness behind the surface), world, m."""
        return np.asarray(self.surface_center_m) + self.normal_into_board() * self.thickness_m / 2


def create_board(client: BulletClient, board: BoardParams) -> int:
    """Add the board to the world as a static compliant box; returns its body id."""
    import pybullet  # here: BoardParams alone (the twin's declaration uses it) needs no physics
    half_extents = [board.thickness_m / 2, board.width_m / 2, board.height_m / 2]
    shape = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half_extents)
    body = client.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=shape,
        basePosition=board.box_center_m().tolist(),
        baseOrientation=client.getQuaternionFromEuler([0.0, 0.0, board.yaw_rad]),
    )
    client.changeDynamics(body, -1, contactStiffness=board.stiffness_n_per_m,
                          contactDamping=board.damping_n_s_per_m, lateralFriction=board.friction)
    return body
