"""The paper's operational control laws: kinematic control [9], redundancy [11], hybrid
speed/force control [12]-[17].

Every law returns the input ``u = [w_right, w_left, dq1..dq6]`` (rad/s) for the actuator-level
velocity loops. Operational vectors are 6-vectors ``[linear; angular]``: velocities in m/s and
rad/s, errors in m and rad (:func:`codels.control.kinematics.situation_error`), forces in N and
torques in N m. Gains ``W`` are 6x6 matrices (1/s, except ``W_regf``: m/s per N).
"""

from __future__ import annotations

import numpy as np


def kinematic_control(
    Jbar_inverse: np.ndarray,
    projector: np.ndarray,
    xi_dot_desired: np.ndarray,
    error: np.ndarray,
    W_reg: np.ndarray,
    z: np.ndarray,
) -> np.ndarray:
    """[9]: ``u = Jbar# (xi_dot* + W_reg e) + (I - Jbar# Jbar) z``.

    ``xi_dot_desired`` (6,) world axes, ``error`` = ``xi* - xi`` (6,), ``W_reg`` 6x6 positive
    definite, ``projector`` = ``I - Jbar# Jbar`` (8x8), ``z`` (8,). Undamped (``Jbar Jbar# = I``),
    the error then obeys ``de/dt = -W_reg e`` while ``xi*`` moves at ``xi_dot*``.
    """
    return Jbar_inverse @ (xi_dot_desired + W_reg @ error) + projector @ z


def redundancy_term(T_pinv: np.ndarray, cost_gradient: np.ndarray, W_grad: np.ndarray) -> np.ndarray:
    """[11]: ``z = -T+ W_grad grad P`` (8,), steepest descent on the cost ``P``.

    ``cost_gradient`` (9,) is ``grad P`` in the tangent space; to climb a potential ``w`` (Table
    I: all are maximized) pass ``-grad w``. ``W_grad`` 9x9; see :func:`ascent_gain`.
    """
    return -T_pinv @ (W_grad @ cost_gradient)


def ascent_gain(T: np.ndarray, mx_inverse: np.ndarray, gain: float) -> np.ndarray:
    """``W_grad = gain T M_x^-1 T^T`` (9x9): the gain of [11] that matches the inverse [7].

    Then ``z = -gain M_x^-1 T^T grad P`` and, with the projector of the ``M_x``-weighted inverse,
    ``dP/dt = -gain g^T (I - Jbar* Jbar) M_x^-1 g <= 0`` for ``g = T^T grad P``: the internal
    motion descends the cost (climbs the potential) monotonically. ``W_grad`` is only
    semi-definite: the lateral base direction, which the wheels cannot produce, gets no gain.
    ``gain`` in units of u^2 per unit of the potential.
    """
    return gain * (T @ mx_inverse @ T.T)


def speed_reference(
    xi_dot_desired: np.ndarray, error: np.ndarray, W_regs: np.ndarray
) -> np.ndarray:
    """[16]: ``xi_dot_s = xi_dot* + W_regs (xi* - xi)`` (6,), world axes."""
    return xi_dot_desired + W_regs @ error


def force_gain(kpf: np.ndarray, ke_est: np.ndarray) -> np.ndarray:
    """``W_regf = diag(kpf / ke_est)`` (6x6, m/s per N): ``kpf`` (1/s) and the estimated contact
    stiffness ``ke_est`` (N/m) per contact direction (6,). Against a true stiffness ``ke`` the
    force then settles with the time constant ``ke_est / (kpf ke)``."""
    return np.diag(np.asarray(kpf, float) / np.asarray(ke_est, float))


def force_reference(f_desired: np.ndarray, f: np.ndarray, W_regf: np.ndarray) -> np.ndarray:
    """[17]: ``xi_dot_f = W_regf (f* - f)`` (6,), contact-frame axes.

    ``f`` is the wrench the pen exerts on the board, ``[force; torque]`` in the contact frame
    (``f_x > 0`` when pressing on the board).
    """
    return W_regf @ (f_desired - f)


def selection_matrix(speed_controlled: np.ndarray) -> np.ndarray:
    """``S = diag(speed_controlled)`` (6x6): 1 = speed controlled, 0 = force controlled, per
    contact-frame direction ``[x, y, z, rx, ry, rz]``."""
    return np.diag(np.asarray(speed_controlled, float))


#: The experiment's selection: force along the contact x axis (into the board), speed elsewhere.
WRITING_SELECTION = selection_matrix([0, 1, 1, 1, 1, 1])


def contact_frame(normal: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """Rotation (3x3, columns = contact axes in world axes) with ``x = -n_c``.

    ``normal`` is the surface's unit normal at the contact point, pointing out of the surface
    (towards the robot); ``z`` is the projection of ``up`` on the surface, ``y = z x x``.
    """
    x = -np.asarray(normal, float) / np.linalg.norm(normal)
    z = up - np.dot(up, x) * x
    z /= np.linalg.norm(z)
    return np.column_stack((x, np.cross(z, x), z))


def hybrid_control(
    Jbar_inverse: np.ndarray,
    projector: np.ndarray,
    contact_rotation: np.ndarray,
    S: np.ndarray,
    xi_dot_s: np.ndarray,
    xi_dot_f: np.ndarray,
    z: np.ndarray,
) -> np.ndarray:
    """[12]-[15]: ``u = Jbar# R (S R^T xi_dot_s + (I - S) xi_dot_f) + (I - Jbar# Jbar) z``.

    ``contact_rotation`` (3x3, :func:`contact_frame`) gives ``R = diag(Rc, Rc)``; ``S`` (6x6)
    selects in the contact frame; ``xi_dot_s`` (6,) from [16] in world axes, ``xi_dot_f`` (6,)
    from [17] in contact axes; ``z`` (8,) from [11].
    """
    speed_contact = (xi_dot_s.reshape(2, 3) @ contact_rotation).ravel()  # R^T xi_dot_s
    selected = xi_dot_f + S @ (speed_contact - xi_dot_f)  # S R^T xi_dot_s + (I - S) xi_dot_f
    xi_dot = (selected.reshape(2, 3) @ contact_rotation.T).ravel()  # back to world axes
    return Jbar_inverse @ xi_dot + projector @ z
