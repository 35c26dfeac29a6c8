"""Reference trajectories of the supervisor's control schemes, sampled by time (pure numpy).

Each trajectory is a frozen value built once when a scheme starts and sampled every control
period: ``sample(t_s)`` gives the reference and its time derivative (the feed-forward of [9] and
[16]). Times are absolute, in the clock of the component (simulated time under lockstep); before
``t0_s`` a trajectory holds its start, after its end it holds its goal at zero speed.

- :class:`PoseTrajectory`: pen pose to pose, minimum-jerk in position and in rotation angle
  about a fixed axis (unconstrained moves, lifts).
- :class:`PathTrajectory`: a polyline at constant speed with an acceleration-limited start and
  stop, one trapezoidal profile over the whole arc length (writing).
- :class:`RampedLine`: a straight line at constant speed after a smooth ramp, with no end
  (guarded moves: the approach ends on an event, not at a point).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

MINIMUM_JERK_PEAK = 1.875
"""Peak over mean speed of the minimum-jerk profile (at mid-course)."""


def minimum_jerk(tau: float) -> tuple[float, float]:
    """``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` and ``ds/dtau`` for ``tau`` clipped to [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2
    return s, ds


@dataclass(frozen=True)
class PoseTrajectory:
    """From ``start`` to ``goal`` (4x4 world poses) in ``duration_s`` from ``t0_s``.

    The position moves along the straight segment, the orientation about the fixed world axis of
    ``log3(R_goal R_start^T)``, both with the same minimum-jerk timing.
    """

    start: np.ndarray
    goal: np.ndarray
    t0_s: float
    duration_s: float

    @property
    def end_s(self) -> float:
        return self.t0_s + self.duration_s

    @property
    def rotation_vector(self) -> np.ndarray:
        """World-axes rotation vector (rad) taking the start orientation onto the goal one."""
        return pin.log3(self.goal[:3, :3] @ self.start[:3, :3].T)

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference pose (4x4) and velocity ``[v; omega]`` (6,, world axes) at ``t_s``."""
        if self.duration_s <= 0.0:
            return self.goal.copy(), np.zeros(6)
        s, ds = minimum_jerk((t_s - self.t0_s) / self.duration_s)
        rate = ds / self.duration_s
        translation = self.goal[:3, 3] - self.start[:3, 3]
        turn = self.rotation_vector
        pose = np.eye(4)
        pose[:3, 3] = self.start[:3, 3] + s * translation
        pose[:3, :3] = pin.exp3(s * turn) @ self.start[:3, :3]
        return pose, np.concatenate((rate * translation, rate * turn))


def pose_trajectory(start: np.ndarray, goal: np.ndarray, t0_s: float, max_speed_mps: float,
                    max_rate_radps: float, min_duration_s: float = 0.5) -> PoseTrajectory:
    """The minimum-jerk move whose peak pen speed and turn rate stay within the limits."""
    distance = float(np.linalg.norm(goal[:3, 3] - start[:3, 3]))
    angle = float(np.linalg.norm(pin.log3(goal[:3, :3] @ start[:3, :3].T)))
    duration = max(MINIMUM_JERK_PEAK * distance / max_speed_mps,
                   MINIMUM_JERK_PEAK * angle / max_rate_radps, min_duration_s)
    return PoseTrajectory(np.array(start, float), np.array(goal, float), t0_s, duration)


def trapezoid(length_m: float, speed_mps: float, accel_mps2: float,
              t_s: float) -> tuple[float, float]:
    """Arc length (m) and speed (m/s) at ``t_s`` from the start of a trapezoidal profile over
    ``length_m`` (triangular when too short to reach ``speed_mps``)."""
    ramp_s = speed_mps / accel_mps2
    if accel_mps2 * ramp_s**2 > length_m:  # no cruise phase: peak speed sqrt(a L)
        speed_mps = float(np.sqrt(accel_mps2 * length_m))
        ramp_s = speed_mps / accel_mps2
    cruise_s = (length_m - accel_mps2 * ramp_s**2) / speed_mps
    total_s = 2.0 * ramp_s + cruise_s
    t = min(max(t_s, 0.0), total_s)
    if t < ramp_s:
        return 0.5 * accel_mps2 * t**2, accel_mps2 * t
    if t < ramp_s + cruise_s:
        return 0.5 * accel_mps2 * ramp_s**2 + speed_mps * (t - ramp_s), speed_mps
    left = total_s - t
    return length_m - 0.5 * accel_mps2 * left**2, accel_mps2 * left


def trapezoid_duration_s(length_m: float, speed_mps: float, accel_mps2: float) -> float:
    """Duration of :func:`trapezoid` over ``length_m``."""
    if length_m <= 0.0:
        return 0.0
    ramp_s = speed_mps / accel_mps2
    if accel_mps2 * ramp_s**2 > length_m:
        return 2.0 * float(np.sqrt(length_m / accel_mps2))
    return 2.0 * ramp_s + (length_m - accel_mps2 * ramp_s**2) / speed_mps


@dataclass(frozen=True)
class PathTrajectory:
    """The polyline ``points`` (n, 3) (m, world) run through from ``t0_s`` at ``speed_mps``,
    starting and stopping at ``accel_mps2``; constant speed through the vertices."""

    points: np.ndarray
    t0_s: float
    speed_mps: float
    accel_mps2: float

    @property
    def arc_m(self) -> np.ndarray:
        """Arc length (m) at each vertex, from 0 to :attr:`length_m`."""
        return np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(self.points, axis=0), axis=1))))

    @property
    def length_m(self) -> float:
        return float(self.arc_m[-1])

    @property
    def duration_s(self) -> float:
        return trapezoid_duration_s(self.length_m, self.speed_mps, self.accel_mps2)

    @property
    def end_s(self) -> float:
        return self.t0_s + self.duration_s

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference point (3,) and velocity (3,) at ``t_s``."""
        arc = self.arc_m
        if arc[-1] <= 0.0:
            return self.points[-1].copy(), np.zeros(3)
        s, speed = trapezoid(arc[-1], self.speed_mps, self.accel_mps2, t_s - self.t0_s)
        i = int(np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(arc) - 2))
        while arc[i + 1] - arc[i] <= 0.0 and i > 0:  # a repeated vertex: use the segment before
            i -= 1
        segment = self.points[i + 1] - self.points[i]
        seg_length = arc[i + 1] - arc[i]
        direction = segment / seg_length if seg_length > 0.0 else np.zeros(3)
        return self.points[i] + (s - arc[i]) * direction, speed * direction


@dataclass(frozen=True)
class RampedLine:
    """From ``start`` (3,) along the unit ``direction`` (3,), reaching ``speed_mps`` after
    ``ramp_s`` of constant acceleration, then on at that speed."""

    start: np.ndarray
    direction: np.ndarray
    t0_s: float
    speed_mps: float
    ramp_s: float

    def distance_m(self, t_s: float) -> float:
        t = max(t_s - self.t0_s, 0.0)
        if t < self.ramp_s:
            return 0.5 * self.speed_mps * t**2 / self.ramp_s
        return self.speed_mps * (t - 0.5 * self.ramp_s)

    def speed_at(self, t_s: float) -> float:
        t = max(t_s - self.t0_s, 0.0)
        return self.speed_mps * min(t / self.ramp_s, 1.0) if self.ramp_s > 0.0 else self.speed_mps

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference point (3,) and velocity (3,) at ``t_s``."""
        return (self.start + self.distance_m(t_s) * self.direction,
                self.speed_at(t_s) * self.direction)


def distance_to_polyline(point: np.ndarray, points: np.ndarray) -> float:
    """Shortest distance (m) from ``point`` to the polyline ``points`` (n, d), any dimension."""
    if len(points) == 1:
        return float(np.linalg.norm(point - points[0]))
    a, b = points[:-1], points[1:]
    ab = b - a
    lengths_sq = np.einsum("ij,ij->i", ab, ab)
    tau = np.where(lengths_sq > 0.0,
                   np.einsum("ij,ij->i", point - a, ab) / np.where(lengths_sq > 0.0, lengths_sq, 1.0),
                   0.0)
    nearest = a + np.clip(tau, 0.0, 1.0)[:, None] * ab
    return float(np.min(np.linalg.norm(nearest - point, axis=1)))
