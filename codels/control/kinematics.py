"""End-effector situation ``xi``, its error, and the Jacobians ``J`` and ``Jbar = J T`` [1]-[4].

Conventions:

- The situation ``xi`` of a frame is its pose in the world, a 4x4 homogeneous matrix
  ``[[R, p], [0, 1]]`` (p in m).
- Velocities of ``xi`` are 6-vectors ``[v; omega]``: the linear velocity of the frame's origin
  and the angular velocity, both in world axes (Pinocchio's LOCAL_WORLD_ALIGNED).
- The situation error (see :func:`situation_error`) is
  ``e = [p* - p; log3(R* R^T)]``: the position error and the rotation vector, in world axes,
  of the rotation that takes the current orientation onto the desired one. With the velocity
  ``omega = W e_o`` the rotation error decays as ``exp(-W t)`` about a fixed axis, so the law
  [9] drives ``e`` exponentially at the rates ``W_reg`` sets.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from codels.control.model import MobileManipulator


@dataclass(frozen=True)
class Kinematics:
    """One evaluation of the pen-tip kinematics at configuration ``q``.

    ``xi`` (4x4) the pen-tip pose in the world; ``J`` (6x9) maps the tangent velocity ``v`` to
    the pen-tip velocity ``[v; omega]`` (world axes) [1]; ``Jbar = J T`` (6x8) maps ``u`` [3].
    """

    q: np.ndarray
    xi: np.ndarray
    J: np.ndarray
    Jbar: np.ndarray


def kinematics(robot: MobileManipulator, q: np.ndarray) -> Kinematics:
    """Forward kinematics and Jacobians of the pen tip at ``q`` (one joint-Jacobian pass)."""
    model, data, frame = robot.model, robot.data, robot.pen_frame
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacement(model, data, frame)
    J = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    return Kinematics(
        q=np.array(q, dtype=float),
        xi=data.oMf[frame].homogeneous,
        J=J,
        Jbar=J @ robot.T,
    )


def frame_pose(robot: MobileManipulator, q: np.ndarray, frame: int) -> np.ndarray:
    """World pose (4x4) of the model frame with index ``frame`` at ``q``."""
    pin.forwardKinematics(robot.model, robot.data, q)
    return pin.updateFramePlacement(robot.model, robot.data, frame).homogeneous


def pen_pose(robot: MobileManipulator, q: np.ndarray) -> np.ndarray:
    """The situation ``xi = f(q)``: pen-tip pose (4x4) in the world at ``q``."""
    return frame_pose(robot, q, robot.pen_frame)


def situation_error(xi_desired: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """``e = [p* - p; log3(R* R^T)]`` (6,), m and rad, world axes (module docstring)."""
    position_error = xi_desired[:3, 3] - xi[:3, 3]
    rotation_error = pin.log3(xi_desired[:3, :3] @ xi[:3, :3].T)
    return np.concatenate((position_error, rotation_error))


def jacobian_derivative(kin: Kinematics) -> np.ndarray:
    """``dJ[k] = dJ / dq_k`` (9x6x9): the derivative of ``J`` along each tangent direction ``k``.

    With ``w_i``, ``V_i`` the angular and linear parts of column ``i``: when joint ``k`` carries
    column ``i`` (k at or before i along the chain; the base's three directions carry each
    other), its motion turns both the axis and the lever arm of ``i``, so
    ``dV_i = w_k x V_i`` and ``dw_i = w_k x w_i``; otherwise only the pen tip moves, by
    ``V_k``, so ``dV_i = w_i x V_k`` and ``dw_i = 0``.
    """
    J = kin.J
    nv = J.shape[1]
    V, W = J[:3], J[3:]  # 3 x nv
    skew_W, skew_V = _skew(W.T), _skew(V.T)
    carried, not_carried = _carried_masks(nv)
    dJ = np.empty((nv, 6, nv))
    dJ[:, :3] = carried * (skew_W @ V) - not_carried * (skew_V @ W)
    dJ[:, 3:] = carried * (skew_W @ W)
    return dJ


def _skew_basis() -> np.ndarray:
    """``G`` (3x9) such that ``a @ G`` is the row-major flattening of ``[a]x``."""
    G = np.zeros((3, 9))
    # [a]x = [[0, -a_z, a_y], [a_z, 0, -a_x], [-a_y, a_x, 0]]
    for component, slot, sign in ((2, 1, -1), (1, 2, 1), (2, 3, 1), (0, 5, -1), (1, 6, -1), (0, 7, 1)):
        G[component, slot] = sign
    return G


_SKEW_BASIS = _skew_basis()


def _skew(vectors: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[a]x`` (n, 3, 3) of the rows of ``vectors`` (n, 3)."""
    return (vectors @ _SKEW_BASIS).reshape(-1, 3, 3)


@functools.cache
def _carried_masks(nv: int, n_base: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """``mask[k, 0, i]`` = 1 when tangent direction ``k`` carries column ``i`` (tangent indices
    in chain order: a serial arm on a base with ``n_base`` directions), and its complement."""
    k, i = np.meshgrid(np.arange(nv), np.arange(nv), indexing="ij")
    carried = ((k <= i) | ((k < n_base) & (i < n_base))).astype(float)[:, None, :]
    return carried, 1.0 - carried
