"""The believed board and how well it is known: a prior pose, refined by the points where the pen
touched it (pure numpy).

The board is vertical. In the frame of the prior board (origin ``P0``, outward normal ``n0``,
along axis ``y0``), a surface point measured at along-coordinate ``a`` lies at the normal offset
``x = delta + theta * a``: the board is the prior one moved by ``delta`` along its normal and
turned by ``theta`` about the vertical. Contact points (pen tip plus the penetration the force
implies) give a least-squares estimate of ``(delta, theta)`` with a Gaussian prior on ``theta``.
The force's direction is not used for the yaw: under friction (static, or sliding at an angle)
it deviates from the normal by up to ``atan(mu)``, more than the prior's 5 degrees.

Where the board's own coordinates start is set by an anchor: the first contact point keeps the
board coordinates it was touched at (the first stroke's start) whatever the refits, so the
strokes written after a refit stay in place with the first one (a yaw refit about the prior
board's centre would otherwise move them by the offset times the yaw error).

Uncertainties are bounds (3 sigma): before any contact ``offset_bound_m + |a| tan(yaw_bound)``;
after, the point error at the points' mean plus the yaw bound the points' spread allows times the
distance from them. The planner turns them into standoffs and time windows.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from codels.supervisor.schemes import Board

__all__ = ["BoardEstimate"]


@dataclass(frozen=True)
class BoardEstimate:
    """``prior``: the board believed at the start; ``offset_bound_m`` and ``yaw_bound_rad``: how
    far the true one may be from it; ``point_error_m``: a measured contact point's error bound;
    ``sums``: the weighted sums ``(w, w a, w a^2, w x, w a x)`` of the contact points so far."""

    prior: Board
    offset_bound_m: float
    yaw_bound_rad: float
    point_error_m: float
    sums: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    anchor_m: tuple[float, float, float] | None = None
    anchor_ab_m: tuple[float, float] | None = None

    @property
    def contacts(self) -> float:
        """Total weight of the contact points (their number when each weighs 1)."""
        return self.sums[0]

    def _local(self, point_m: np.ndarray) -> tuple[float, float]:
        """``(a, x)``: along-coordinate and outward normal offset of a world point, prior frame."""
        rel = np.asarray(point_m, float) - self.prior.point_m
        return float(rel @ self.prior.rotation[:, 1]), float(rel @ self.prior.normal)

    def along_m(self, point_m: np.ndarray) -> float:
        return self._local(point_m)[0]

    def with_points(self, points_m: np.ndarray, weight: float = 1.0) -> "BoardEstimate":
        """The estimate with more surface points (n, 3) (m, world), each of weight ``weight``."""
        sums = np.array(self.sums)
        for point in np.atleast_2d(points_m):
            a, x = self._local(point)
            sums += weight * np.array([1.0, a, a * a, x, a * x])
        return dataclasses.replace(self, sums=tuple(float(s) for s in sums))

    def anchored(self, point_m: np.ndarray, ab_m: np.ndarray) -> "BoardEstimate":
        """The estimate whose board puts the surface point ``point_m`` at board coordinates
        ``ab_m`` (the first anchor stays: later calls return the estimate unchanged)."""
        if self.anchor_m is not None:
            return self
        return dataclasses.replace(self, anchor_m=tuple(map(float, point_m)), anchor_ab_m=tuple(map(float, ab_m)))

    def fit(self) -> tuple[float, float]:
        """``(delta, theta)``: normal offset (m) and yaw change (rad) from the prior board."""
        w, sa, saa, sx, sax = self.sums
        if w <= 0.0:
            return 0.0, 0.0
        sigma_point = self.point_error_m / 3.0
        sigma_yaw = max(self.yaw_bound_rad / 3.0, 1e-9)
        ratio = (sigma_point / sigma_yaw) ** 2
        A = np.array([[w, sa], [sa, saa + ratio]])
        delta, theta = np.linalg.solve(A, [sx, sax])
        return float(delta), float(theta)

    def board(self) -> Board:
        """The board as now believed (the prior one with no contact yet)."""
        delta, theta = self.fit()
        n0, y0 = self.prior.normal, self.prior.rotation[:, 1]
        normal = n0 - theta * y0
        normal[2] = 0.0
        fitted = Board(self.prior.point_m + delta * n0, normal)
        if self.anchor_m is None:
            return fitted
        origin = np.array(self.anchor_m) - fitted.rotation[:, 1:] @ np.array(self.anchor_ab_m)
        return Board(origin - fitted.signed_distance_m(origin) * fitted.normal, fitted.normal)

    def yaw_bound(self) -> float:
        """How far the believed board's yaw may be from the true one, rad."""
        w, sa, saa, _, _ = self.sums
        spread = saa - sa * sa / w if w > 0.0 else 0.0
        if spread <= 1e-12:
            return self.yaw_bound_rad
        return float(min(self.yaw_bound_rad, np.arctan(self.point_error_m / np.sqrt(spread))))

    def normal_bound_m(self, along_m: float) -> float:
        """How far, along its normal, the true surface may be from the believed one at
        along-coordinate ``along_m`` (prior frame), m."""
        w, sa = self.sums[0], self.sums[1]
        if w <= 0.0:
            return self.offset_bound_m + abs(along_m) * np.tan(self.yaw_bound_rad)
        return float(self.point_error_m + abs(along_m - sa / w) * np.tan(self.yaw_bound()))
