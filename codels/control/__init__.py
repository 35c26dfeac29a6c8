"""H2bis mobile-manipulator kinematics, the paper's control laws and its potentials.

Pure numpy + Pinocchio, no I/O. Modules, one concept each:

- :mod:`~codels.control.model`: the URDF model, configuration ``q``, input ``u``, the map ``T``.
- :mod:`~codels.control.kinematics`: situation ``xi``, its error, ``J``, ``Jbar``, ``dJ/dq``.
- :mod:`~codels.control.inverse`: weighted/damped pseudo-inverses [6], [7], null space, ``M_x``.
- :mod:`~codels.control.laws`: [9], [11], [12]-[17].
- :mod:`~codels.control.potentials`: manipulability, impact [19], [20], board distance [22].
- :mod:`~codels.control.controller`: one composed control step for the supervisor.
"""

from codels.control.controller import Gains, OperationalController, Potential
from codels.control.inverse import (
    NO_DAMPING,
    Damping,
    null_space_projector,
    platform_weighting,
    pseudo_inverse,
    weighted_pseudo_inverse,
)
from codels.control.kinematics import (
    Kinematics,
    frame_pose,
    jacobian_derivative,
    kinematics,
    pen_pose,
    situation_error,
)
from codels.control.laws import (
    WRITING_SELECTION,
    ascent_gain,
    contact_frame,
    force_gain,
    force_reference,
    hybrid_control,
    kinematic_control,
    redundancy_term,
    selection_matrix,
    speed_reference,
)
from codels.control.model import (
    NOMINAL_WRITING_Q_ARM,
    MobileManipulator,
    arm_angles,
    base_pose,
    configuration,
    integrate,
    load_h2bis,
    wheel_rates,
)
from codels.control.potentials import (
    PotentialValue,
    board_distance,
    board_line,
    impact_potential,
    inverse_pseudo_inertia,
    manipulability,
    predicted_impulse,
    reduced_inertia,
)

__all__ = [
    "NOMINAL_WRITING_Q_ARM",
    "NO_DAMPING",
    "WRITING_SELECTION",
    "Damping",
    "Gains",
    "Kinematics",
    "MobileManipulator",
    "OperationalController",
    "Potential",
    "PotentialValue",
    "arm_angles",
    "ascent_gain",
    "base_pose",
    "board_distance",
    "board_line",
    "configuration",
    "contact_frame",
    "force_gain",
    "force_reference",
    "frame_pose",
    "hybrid_control",
    "impact_potential",
    "integrate",
    "inverse_pseudo_inertia",
    "jacobian_derivative",
    "kinematic_control",
    "kinematics",
    "load_h2bis",
    "manipulability",
    "null_space_projector",
    "pen_pose",
    "platform_weighting",
    "predicted_impulse",
    "pseudo_inverse",
    "redundancy_term",
    "reduced_inertia",
    "selection_matrix",
    "situation_error",
    "speed_reference",
    "weighted_pseudo_inverse",
    "wheel_rates",
]
