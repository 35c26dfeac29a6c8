"""The blackboard: a vertical, compliant box whose pose, stiffness, damping and friction are
parameters, and where the twin of a deployment put it (:func:`twin_board`).

Board frame: origin at the centre of the writing surface; x normal to the surface, pointing
into the board (the direction the robot faces when it writes); y horizontal, along the
surface; z up. The board stands vertical, so its pose is the surface centre (world, m) and a
yaw (rad) about the world z axis.

The twin (``sim/board.py``) makes it PyBullet's compliant contact: ``changeDynamics(contactStiffness=k,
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

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["BoardParams", "at_pose", "twin_board"]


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


def at_pose(board: BoardParams, pose: Sequence[float]) -> BoardParams:
    """``board`` moved to ``pose`` ``[x, y, yaw]`` (m, m, rad): its height and surface kept."""
    x_m, y_m, yaw_rad = pose
    return dataclasses.replace(board, surface_center_m=(x_m, y_m, board.surface_center_m[2]), yaw_rad=yaw_rad)


def twin_board(deployment: Any | None) -> BoardParams:
    """Where the twin of ``deployment`` put the board: its ``world`` driver's ``board`` settings,
    moved to its ``board_pose`` parameter if set (no deployment, or no twin: the defaults)."""
    twin = deployment.components.get("twin") if deployment is not None else None
    if twin is None:
        return BoardParams()
    world = twin.drivers.get("world", {})
    settings = world.get("board", {}) if isinstance(world, Mapping) else {}
    known = {k: v for k, v in settings.items() if k in BoardParams.__dataclass_fields__} \
        if isinstance(settings, Mapping) else {}
    board = BoardParams(**known)
    pose = twin.params.get("board_pose")
    return at_pose(board, pose) if pose is not None else board
