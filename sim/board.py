"""The board in the twin's PyBullet world: a static compliant box (what it is, and its
defaults' reasons: ``h2bis/board.py``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from h2bis.board import BoardParams

if TYPE_CHECKING:
    from pybullet_utils.bullet_client import BulletClient


def create_board(client: BulletClient, board: BoardParams) -> int:
    """Add the board to the world as a static compliant box; returns its body id."""
    import pybullet  # here: importing sim.board needs no physics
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
