"""One operational control step (the supervisor's 10 ms task), composed from the laws.

Each step takes a :class:`~codels.control.kinematics.Kinematics` (computed once per period from
the measured configuration, and reusable for events and logging) and returns ``u`` (8,) in
rad/s: ``[w_right, w_left, dq1..dq6]``.

A potential is any callable ``kin -> PotentialValue`` to climb through the internal motion,
for instance ``functools.partial(manipulability, robot)``,
``lambda kin: impact_potential(robot, kin, n)`` or ``lambda kin: board_distance(kin.q, line)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from codels.control.inverse import (
    Damping,
    null_space_projector,
    platform_weighting,
    weighted_pseudo_inverse,
)
from codels.control.kinematics import Kinematics, situation_error
from codels.control.laws import (
    WRITING_SELECTION,
    ascent_gain,
    force_gain,
    force_reference,
    hybrid_control,
    kinematic_control,
    redundancy_term,
    speed_reference,
)
from codels.control.model import MobileManipulator
from codels.control.potentials import PotentialValue

Potential = Callable[[Kinematics], PotentialValue]


@dataclass(frozen=True)
class Gains:
    """Operational gains. ``W_reg`` [9] and ``W_regs`` [16]: 6x6, 1/s. ``kpf`` (1/s) and
    ``ke_est`` (N/m): per contact direction (6,), ``W_regf = kpf / ke_est`` [17] (directions not
    force-controlled are ignored). ``ascent``: gain of the redundancy term (u^2 per unit of
    potential, :func:`~codels.control.laws.ascent_gain`); with ``platform_cost = 1`` at a 10 ms
    period, about 100 for the manipulability, 1 for the impact potential and 5 for the board
    distance raise them by about one percent a second, the pen staying within 0.1 mm. The internal
    motion needs the platform (the arm alone has no redundancy), so it slows down as
    ``1 / platform_cost``. ``platform_cost``: weight of the wheel rates in ``M_x`` relative to
    the arm rates. ``damping``: singularity damping."""

    W_reg: np.ndarray = field(default_factory=lambda: 2.0 * np.eye(6))
    W_regs: np.ndarray = field(default_factory=lambda: 2.0 * np.eye(6))
    kpf: np.ndarray = field(default_factory=lambda: np.full(6, 10.0))
    ke_est: np.ndarray = field(default_factory=lambda: np.full(6, 1.0e4))
    ascent: float = 1.0
    platform_cost: float = 100.0
    damping: Damping = field(default_factory=Damping)


class OperationalController:
    """The laws [9] and [12]-[17] with the redundancy term [11], for one robot and gain set."""

    def __init__(self, robot: MobileManipulator, gains: Gains | None = None) -> None:
        self.robot = robot
        self.gains = gains if gains is not None else Gains()
        self.mx_inverse = np.linalg.inv(platform_weighting(self.gains.platform_cost))
        self.W_grad = ascent_gain(robot.T, self.mx_inverse, self.gains.ascent)
        self.W_regf = force_gain(self.gains.kpf, self.gains.ke_est)

    def inverse_and_projector(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """``Jbar*`` (8x6) of [7] with this controller's ``M_x`` and damping, and ``I - Jbar* Jbar``."""
        Jbar_inverse = weighted_pseudo_inverse(kin.Jbar, self.mx_inverse, self.gains.damping)
        return Jbar_inverse, null_space_projector(kin.Jbar, Jbar_inverse)

    def internal_motion(self, kin: Kinematics, potential: Potential | None) -> np.ndarray:
        """``z`` (8,) of [11] climbing ``potential`` (zero without one)."""
        if potential is None:
            return np.zeros(self.robot.nu)
        return redundancy_term(self.robot.T_pinv, -potential(kin).gradient, self.W_grad)

    def kinematic_step(
        self,
        kin: Kinematics,
        xi_desired: np.ndarray,
        xi_dot_desired: np.ndarray,
        potential: Potential | None = None,
    ) -> np.ndarray:
        """[9] towards the pen pose ``xi_desired`` (4x4) moving at ``xi_dot_desired`` (6,)."""
        Jbar_inverse, projector = self.inverse_and_projector(kin)
        error = situation_error(xi_desired, kin.xi)
        z = self.internal_motion(kin, potential)
        return kinematic_control(Jbar_inverse, projector, xi_dot_desired, error, self.gains.W_reg, z)

    def hybrid_step(
        self,
        kin: Kinematics,
        xi_desired: np.ndarray,
        xi_dot_desired: np.ndarray,
        f: np.ndarray,
        f_desired: np.ndarray,
        contact_rotation: np.ndarray,
        S: np.ndarray = WRITING_SELECTION,
        potential: Potential | None = None,
    ) -> np.ndarray:
        """[12]-[17]: speed along the directions ``S`` selects, force ``f_desired`` elsewhere.

        ``f``, ``f_desired`` (6,): the wrench on the board in the contact frame
        ``contact_rotation`` (3x3); ``xi_desired``/``xi_dot_desired`` as for [9].
        """
        Jbar_inverse, projector = self.inverse_and_projector(kin)
        error = situation_error(xi_desired, kin.xi)
        xi_dot_s = speed_reference(xi_dot_desired, error, self.gains.W_regs)
        xi_dot_f = force_reference(f_desired, f, self.W_regf)
        z = self.internal_motion(kin, potential)
        return hybrid_control(Jbar_inverse, projector, contact_rotation, S, xi_dot_s, xi_dot_f, z)
