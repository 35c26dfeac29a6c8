"""Generalized inverses of ``Jbar`` [6], [7], their damping near singularities, the null space.

The weighted pseudo-inverse [7] ``Jbar* = M_x^-1 Jbar^T (Jbar M_x^-1 Jbar^T)^-1`` is computed
from one small solve of the m x m (6x6) normal equations, not from an SVD.

Damping (damped least squares, Maciejewski & Klein's rule): with ``sigma`` the smallest singular
value of the weighted Jacobian ``Jbar M_x^-1/2`` (``sigma^2`` the smallest eigenvalue of
``Jbar M_x^-1 Jbar^T``),

    Jbar* = M_x^-1 Jbar^T (Jbar M_x^-1 Jbar^T + lambda^2 I)^-1,
    lambda^2 = 0                                      if sigma >= threshold,
    lambda^2 = (1 - (sigma / threshold)^2) max^2      otherwise.

Away from singularities the inverse is exact (``Jbar Jbar* = I``); near one, ``lambda`` bounds
the joint speeds at the price of a tracking error in the singular direction, and the projector
``I - Jbar* Jbar`` then lets a little internal motion leak onto the end effector.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Damping:
    """Singularity damping: ``threshold`` on the smallest weighted singular value (units of
    ``Jbar``'s rows: m/s or rad/s per unit of u) below which damping starts, ``max_damping``
    the damping factor ``lambda`` reached at the singularity itself."""

    threshold: float = 0.02
    max_damping: float = 0.05


NO_DAMPING = Damping(threshold=0.0, max_damping=0.0)


def platform_weighting(platform_cost: float = 100.0, n_arm: int = 6) -> np.ndarray:
    """``M_x`` (8x8, diagonal): the wheel rates cost ``platform_cost`` times the arm rates.

    Minimizing ``u^T M_x u`` under [7] then leaves the base (almost) still whenever the arm
    alone can realize the end-effector velocity.
    """
    return np.diag(np.concatenate((np.full(2, platform_cost), np.ones(n_arm))))


def damping_factor(normal_matrix: np.ndarray, damping: Damping) -> float:
    """``lambda^2`` of the damping rule for the normal matrix ``Jbar M_x^-1 Jbar^T``."""
    if damping.threshold <= 0.0:
        return 0.0
    sigma_sq = max(float(np.linalg.eigvalsh(normal_matrix)[0]), 0.0)
    ratio_sq = sigma_sq / damping.threshold**2
    return 0.0 if ratio_sq >= 1.0 else (1.0 - ratio_sq) * damping.max_damping**2


def weighted_pseudo_inverse(
    Jbar: np.ndarray, mx_inverse: np.ndarray, damping: Damping = Damping()
) -> np.ndarray:
    """``Jbar*`` (n x m) of [7], damped, for ``Jbar`` (m x n) and ``M_x^-1`` (n x n, SPD).

    Minimizes ``(u - z)^T M_x (u - z)`` among the solutions of ``Jbar u = xi_dot`` (full rank).
    """
    weighted_T = mx_inverse @ Jbar.T  # n x m
    normal = Jbar @ weighted_T
    lam_sq = damping_factor(normal, damping)
    if lam_sq > 0.0:
        normal = normal + lam_sq * np.eye(normal.shape[0])
    # normal is symmetric: Jbar* = weighted_T normal^-1 = (normal^-1 weighted_T^T)^T
    return np.linalg.solve(normal, weighted_T.T).T


def pseudo_inverse(Jbar: np.ndarray, damping: Damping = Damping()) -> np.ndarray:
    """Damped Moore-Penrose inverse ``Jbar+`` [6]: [7] with ``M_x = I``."""
    return weighted_pseudo_inverse(Jbar, np.eye(Jbar.shape[1]), damping)


def null_space_projector(Jbar: np.ndarray, Jbar_inverse: np.ndarray) -> np.ndarray:
    """``N = I - Jbar# Jbar`` (n x n): ``Jbar N z = 0`` for any z when ``Jbar#`` is undamped."""
    return np.eye(Jbar.shape[1]) - Jbar_inverse @ Jbar
