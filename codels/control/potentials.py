"""Potentials that the internal motion climbs (Table I), each with its tangent-space gradient.

Every potential returns a :class:`PotentialValue`: its value and its gradient with respect to
the tangent vector ``v`` (9,) of the configuration, ``dP/dv_k = d/deps P(q (+) eps e_k)`` at
eps = 0 (Pinocchio's ``integrate``: the configuration has nq = 10 != nv = 9). All three are to
be *maximized*:

- manipulability ``w = sqrt(det(Jbar Jbar^T))`` (Bayle et al.'s extension to mobile
  manipulators), away from singular configurations;
- impact ``n^T C n`` [19], [20]: the inverse of the effective mass the pen presents along the
  board normal ``n``; the larger it is, the smaller the impulse at contact;
- platform-board distance ``d`` [22], for collision avoidance while writing.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from codels.control.kinematics import Kinematics, jacobian_derivative
from codels.control.model import MobileManipulator, base_pose


class PotentialValue(NamedTuple):
    """A potential's value and its gradient (9,) in the tangent space of the configuration."""

    value: float
    gradient: np.ndarray


def manipulability(robot: MobileManipulator, kin: Kinematics) -> PotentialValue:
    """``w = sqrt(det(Jbar Jbar^T))`` (mixed units: rows m/s and rad/s) and its gradient.

    ``dw/dq_k = w tr((Jbar Jbar^T)^-1 Jbar dJbar_k^T)`` with ``dJbar_k = dJ_k T``.
    """
    Jbar = kin.Jbar
    normal = Jbar @ Jbar.T
    w = float(np.sqrt(max(np.linalg.det(normal), 0.0)))
    weights = np.linalg.solve(normal, Jbar) @ robot.T.T  # (Jbar Jbar^T)^-1 Jbar T^T, 6x9
    dJ = jacobian_derivative(kin)
    gradient = w * (dJ.reshape(dJ.shape[0], -1) @ weights.ravel())
    return PotentialValue(w, gradient)


def reduced_inertia(robot: MobileManipulator, q: np.ndarray) -> np.ndarray:
    """``A`` (8x8, SI) of [8]: the kinetic energy is ``u^T A u / 2`` for ``u = [w_r, w_l, dq]``.

    ``A = T^T M(q) T`` with ``M`` from ``crba`` on the wheel-locked model, plus each wheel's
    spin inertia on its own rate (the locked model carries the wheels' mass, not their spin).
    """
    M = pin.crba(robot.model, robot.data, q)
    A = robot.T.T @ M @ robot.T
    A[0, 0] += robot.wheel_spin_inertia
    A[1, 1] += robot.wheel_spin_inertia
    return A


def inverse_pseudo_inertia(robot: MobileManipulator, kin: Kinematics) -> np.ndarray:
    """``Lambda^-1 = Jbar A^-1 Jbar^T`` (6x6) of [20], rows/columns ``[linear; angular]`` in
    world axes at the pen tip. Its top-left 3x3 block is ``C`` of [19] (m/s^2 per N)."""
    return kin.Jbar @ np.linalg.solve(reduced_inertia(robot, kin.q), kin.Jbar.T)


def impact_potential(
    robot: MobileManipulator, kin: Kinematics, normal: np.ndarray
) -> PotentialValue:
    """``n^T C n`` (1/kg) for the unit board normal ``n`` (3,) in world axes, and its gradient.

    With ``y = Jbar_lin^T n`` and ``x = A^-1 y`` the potential is ``y^T x`` and
    ``d/dq_k = 2 x^T dJbar_lin,k^T n - (T x)^T (dM/dq_k) (T x)``, the last term from the
    derivatives of the gravity-free inverse dynamics ``M(q) a`` at ``a = T x``.
    """
    n = np.asarray(normal, float)
    A = reduced_inertia(robot, kin.q)
    y = kin.Jbar[:3].T @ n
    x = np.linalg.solve(A, y)
    a = robot.T @ x
    dtau_dq = pin.computeRNEADerivatives(
        robot.inertial_model, robot.inertial_data, kin.q, np.zeros_like(a), a
    )[0]
    dJ_normal = n @ jacobian_derivative(kin)[:, :3]  # [k, i]: d(J_lin^T n)_i / dq_k
    gradient = 2.0 * (dJ_normal @ a) - a @ dtau_dq
    return PotentialValue(float(y @ x), gradient)


def predicted_impulse(
    normal_inverse_mass: float, v_impact: np.ndarray, normal: np.ndarray, restitution: float
) -> float:
    """Impulse magnitude (N s) of [19]: ``-(1 + e) v^T n / (n^T C n)``.

    ``normal_inverse_mass`` is ``n^T C n`` (1/kg, see :func:`impact_potential`), ``v_impact``
    the pen-tip linear velocity (m/s, world), ``normal`` the board's unit normal pointing out of
    the board (towards the robot), ``restitution`` e in [0, 1]. Positive when approaching.
    """
    return -(1.0 + restitution) * float(np.dot(v_impact, normal)) / normal_inverse_mass


def board_line(point: np.ndarray, normal: np.ndarray) -> tuple[float, float, float]:
    """Coefficients ``(a, b, c)`` of the board line ``c y = a x + b`` [21] in the floor plane.

    ``point`` (2,) any point of the board's trace on the floor (m, world), ``normal`` (2,) the
    horizontal normal of the board (any length, either sign).
    """
    nx, ny = np.asarray(normal, float)
    px, py = np.asarray(point, float)
    return -nx, nx * px + ny * py, ny


def board_distance(q: np.ndarray, line: tuple[float, float, float]) -> PotentialValue:
    """Distance ``d`` (m) of [22] from the platform point ``Op`` (the axle centre) to the line
    ``c y = a x + b``, and its gradient (m per m of base motion in the base frame)."""
    a, b, c = line
    x, y, theta = base_pose(q)
    norm = np.hypot(a, c)
    signed = a * x - c * y + b
    gx, gy = np.sign(signed) * np.array([a, -c]) / norm
    gradient = np.zeros(q.shape[0] - 1)  # planar base (cos, sin): nv = nq - 1
    gradient[0] = gx * np.cos(theta) + gy * np.sin(theta)
    gradient[1] = -gx * np.sin(theta) + gy * np.cos(theta)
    return PotentialValue(abs(signed) / norm, gradient)
