"""The supervisor's control schemes as pure step functions: state in, commands out.

A scheme is a *plan* (a frozen value built once by ``plan_<scheme>`` from what is sensed when it
starts) and a *step* (``<scheme>_step(schemes, plan, sense) -> Step``) run every control period.
A step returns the input ``u`` (8,) for the actuator loops, the references it tracks (for
telemetry), whether the scheme reached its goal, and the plan to use next period (plans that
monitor something over time carry that memory). A step that cannot go on raises
:class:`SchemeFault`, a :class:`genomz.model.Throw` with the exception's name and detail, so a
codel may let it end its activity; whoever calls a step must then command zero (:data:`ZERO_U`).
Nothing here does I/O or reads a clock: the supervisor's codels and the mission automaton
call the same functions.

Schemes (Table I of the paper):

==========  ======================  ===============================  ===========================
scheme      law                     reference                        redundancy (potential)
==========  ======================  ===============================  ===========================
move_to     kinematic [9]           minimum-jerk pose to pose        manipulability
approach    kinematic [9]           along ``-n`` at a set speed      impact ``n^T C n`` [19]
track       hybrid [12]-[17]        polyline on the board at ``f*``  platform-board distance [22]
lift        kinematic [9]           minimum-jerk along ``+n``        none
==========  ======================  ===============================  ===========================

Conventions: ``u = [w_right, w_left, dq1..dq6]`` (rad/s); poses 4x4 in the world; the wrench
``[force; torque]`` (N, N m) is the one the pen exerts on its environment at the pen tip in world
axes (the ``force`` component's ``wrench`` port) and ``f`` the same in the board's contact frame
(``f[0] > 0`` pressing). Board coordinates ``(a, b)`` (m) of a point of the surface are along the
contact frame's y (horizontal, along the surface) and z (up) axes from :attr:`Board.point_m`.
"""

from __future__ import annotations

import dataclasses
import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar

import numpy as np
import pinocchio as pin

from codels.control import (
    WRITING_SELECTION,
    Gains,
    Kinematics,
    MobileManipulator,
    OperationalController,
    board_distance,
    board_line,
    configuration,
    contact_frame,
    impact_potential,
    inverse_pseudo_inertia,
    kinematics,
    load_h2bis,
    manipulability,
    situation_error,
)
from codels.control.model import WHEEL_JOINTS
from h2bis.description import urdf_path
from codels.supervisor.trajectories import (
    PathTrajectory,
    PoseTrajectory,
    RampedLine,
    distance_to_polyline,
    pose_trajectory,
)
from genomz.model import Throw

ZERO_U = np.zeros(8)
"""The safe state: every wheel and joint rate zero."""


class SchemeFault(Throw):
    """A scheme cannot go on: ``name`` is the supervisor's exception, ``detail`` its fields."""


# -- the board ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Board:
    """The writing plane: ``point_m`` (3,) a point of the surface, the origin of board coordinates,
    and ``normal`` (3,) its unit normal pointing out of the board (towards the robot), world."""

    point_m: np.ndarray
    normal: np.ndarray

    def __post_init__(self) -> None:
        normal = np.asarray(self.normal, float)
        norm = float(np.linalg.norm(normal))
        if norm < 1e-9 or abs(normal[2]) > 0.99 * norm:
            raise ValueError(f"a board normal must be non-zero and not vertical, got {normal}")
        object.__setattr__(self, "point_m", np.asarray(self.point_m, float).copy())
        object.__setattr__(self, "normal", normal / norm)

    @classmethod
    def from_pose(cls, x_m: float, y_m: float, yaw_rad: float, height_m: float = 1.2) -> "Board":
        """The vertical board of ``h2bis.board.BoardParams``: surface centre ``(x, y, height)``,
        ``yaw`` the heading of the direction into the board."""
        return cls(np.array([x_m, y_m, height_m]), -np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0]))

    @functools.cached_property
    def rotation(self) -> np.ndarray:
        """The contact frame (3x3, columns in world axes): x into the board, y along, z up."""
        return contact_frame(self.normal)

    @functools.cached_property
    def line(self) -> tuple[float, float, float]:
        """The board's trace on the floor ``c y = a x + b`` [21]."""
        return board_line(self.point_m[:2], self.normal[:2])

    def signed_distance_m(self, point_m: np.ndarray) -> float:
        """Distance of ``point_m`` in front of the surface (negative: pressed into it), m."""
        return float((np.asarray(point_m) - self.point_m) @ self.normal)

    def coordinates(self, point_m: np.ndarray) -> np.ndarray:
        """Board coordinates ``(a, b)`` (m) of a world point projected on the surface."""
        return self.rotation[:, 1:].T @ (np.asarray(point_m) - self.point_m)

    def to_world(self, ab_m: np.ndarray) -> np.ndarray:
        """World points (n, 3) of board coordinates ``ab_m`` (n, 2), on the surface."""
        return self.point_m + np.asarray(ab_m, float) @ self.rotation[:, 1:].T

    def contact_wrench(self, wrench: np.ndarray) -> np.ndarray:
        """``f`` (6,): a world wrench ``[force; torque]`` in the contact frame."""
        return (np.asarray(wrench, float).reshape(2, 3) @ self.rotation).ravel()

    def through(self, point_m: np.ndarray) -> "Board":
        """The same board moved along its normal to pass through ``point_m`` (in-plane origin
        kept): the plan update at contact, when the pen tip is known to be on the surface."""
        return Board(self.point_m + self.signed_distance_m(point_m) * self.normal, self.normal)


def pen_facing_board(board: Board, ab_m: np.ndarray, standoff_m: float) -> np.ndarray:
    """Pen pose (4x4) at board coordinates ``ab_m``, ``standoff_m`` in front of the surface, the
    pen's z axis into the board and its x axis down (the nominal writing orientation)."""
    R = board.rotation
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack((-R[:, 2], R[:, 1], R[:, 0]))
    pose[:3, 3] = board.to_world(np.asarray(ab_m, float)[None])[0] + standoff_m * board.normal
    return pose


# -- what a step reads, what it returns ---------------------------------------------------------
@dataclass(frozen=True)
class Sense:
    """What the supervisor knows at ``t_s``: the pen kinematics from odometry and encoders, and
    the wrench ``[force; torque]`` (6,, world, at the pen tip) when a sensor reading exists."""

    t_s: float
    kin: Kinematics
    wrench: np.ndarray | None = None


@dataclass(frozen=True)
class Step:
    """One control period's outcome. ``u`` (8,) rad/s; ``xi_desired`` (4x4) and ``f_desired``
    (6,, contact frame) the references; ``done``: the goal is reached (``u`` is then zero);
    ``plan``: what to pass to the next step."""

    scheme: str
    u: np.ndarray
    xi_desired: np.ndarray
    f_desired: np.ndarray
    done: bool
    plan: Any


@dataclass(frozen=True)
class SchemeGains:
    """Gains of each scheme's law (see :class:`codels.control.Gains`). Free moves let the
    platform move as cheaply as the arm; the approach weights it 10x (the pen's normal speed then
    depends little on wheel slip); writing weights it 100x, so the base stays (almost) still. The
    ascent gains follow ``Gains``' guidance scaled by the platform cost for the manipulability and
    the impact potential (about 1 % a second); the board-distance climb while writing is kept to
    a slow drift of the base away from the board (about 0.3 mm/s at 1 m), since every base motion
    while in contact costs force error on the twin (wheel slip)."""

    free: Gains = field(default_factory=lambda: Gains(W_reg=4.0 * np.eye(6), ascent=100.0, platform_cost=1.0))
    approach: Gains = field(default_factory=lambda: Gains(W_reg=4.0 * np.eye(6), ascent=10.0, platform_cost=10.0))
    writing: Gains = field(default_factory=lambda: Gains(W_regs=4.0 * np.eye(6), ascent=5.0, platform_cost=100.0))
    near: Gains = field(default_factory=lambda: Gains(W_reg=4.0 * np.eye(6), ascent=1.0, platform_cost=100.0))
    """Free moves with the base weighted as while writing (short moves near the board: between
    strokes, every base motion is odometry drift that misplaces the next stroke)."""


def _wheel_rate_limit_radps(urdf_path) -> float:
    """The wheels' velocity limit (rad/s) of the URDF."""
    root = ET.fromstring(open(urdf_path).read())
    limits = [float(j.find("limit").get("velocity")) for j in root.iter("joint") if j.get("name") in WHEEL_JOINTS]
    return min(limits)


class Schemes:
    """The robot model and one controller per scheme, built once (the model is the URDF's).
    ``u_limits`` (8,) are the actuators' rate limits; every step scales ``u`` into them."""

    def __init__(self, robot: MobileManipulator | None = None, gains: SchemeGains | None = None):
        self.robot = robot if robot is not None else load_h2bis()
        self.gains = gains if gains is not None else SchemeGains()
        self.free = OperationalController(self.robot, self.gains.free)
        self.approach = OperationalController(self.robot, self.gains.approach)
        self.writing = OperationalController(self.robot, self.gains.writing)
        self.near = OperationalController(self.robot, self.gains.near)
        wheel = _wheel_rate_limit_radps(urdf_path())
        self.u_limits = np.concatenate(([wheel, wheel], self.robot.model.velocityLimit[3:]))

    def sense(self, t_s: float, base_pose: tuple[float, float, float], q_arm_rad: np.ndarray,
              wrench: np.ndarray | None = None) -> Sense:
        """A :class:`Sense` from odometry ``(x, y, theta)``, the arm angles and the wrench."""
        q = configuration(*base_pose, q_arm_rad)
        return Sense(t_s, kinematics(self.robot, q), None if wrench is None else np.asarray(wrench, float))

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """``u`` scaled down as a whole (its direction kept) to respect :attr:`u_limits`."""
        excess = float(np.max(np.abs(u) / self.u_limits))
        return u / excess if excess > 1.0 else u

    def platform_speeds(self, u: np.ndarray) -> tuple[float, float]:
        """``(v, omega)`` (m/s, rad/s) of the wheel rates ``u[:2]`` [5]."""
        r, b = self.robot.wheel_radius, self.robot.half_axle
        return float(r * (u[0] + u[1]) / 2.0), float(r * (u[0] - u[1]) / (2.0 * b))


def pose_of(rotation: np.ndarray, position_m: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, position_m
    return pose


def _done(scheme: str, xi_desired: np.ndarray, f_desired: np.ndarray, plan: Any) -> Step:
    return Step(scheme, ZERO_U.copy(), xi_desired, f_desired, True, plan)


def _require_wrench(sense: Sense) -> np.ndarray:
    if sense.wrench is None:
        raise SchemeFault("no_data", port="wrench")
    return sense.wrench


NO_FORCE = np.zeros(6)


# -- move_to and lift ---------------------------------------------------------------------------
@dataclass(frozen=True)
class MoveToPlan:
    """An unconstrained move along ``trajectory``; reached within ``tolerance_m`` and
    ``tolerance_rad`` of its goal, else ``not_reached`` once ``settle_s`` past its end.
    ``contact_guard_n``: a force above it is an ``unexpected_contact`` (None: no guard);
    ``release_threshold_n``: at the goal, a normal force above it is ``still_in_contact``;
    ``controller``: which of :class:`Schemes`' controllers runs it (``free``, or ``near``: the
    base weighted to stay still)."""

    scheme: str
    board: Board
    trajectory: PoseTrajectory
    tolerance_m: float
    tolerance_rad: float
    settle_s: float
    redundancy: bool
    contact_guard_n: float | None = None
    release_threshold_n: float | None = None
    controller: str = "free"


def plan_move_to(sense: Sense, goal: np.ndarray, board: Board, *, max_speed_mps: float = 0.2,
                 max_rate_radps: float = 0.5, duration_s: float = 0.0, tolerance_m: float = 1e-3,
                 tolerance_rad: float = 5e-3, settle_s: float = 2.0, redundancy: bool = True,
                 contact_guard_n: float | None = 15.0) -> MoveToPlan:
    """Move the pen from where it is to ``goal`` (4x4); ``duration_s`` 0: from the limits."""
    if max_speed_mps <= 0.0 or max_rate_radps <= 0.0 or duration_s < 0.0:
        raise SchemeFault("bad_goal", reason="speeds must be positive and the duration not negative")
    trajectory = pose_trajectory(sense.kin.xi, goal, sense.t_s, max_speed_mps, max_rate_radps)
    if duration_s > 0.0:
        trajectory = dataclasses.replace(trajectory, duration_s=max(duration_s, trajectory.duration_s))
    return MoveToPlan("move_to", board, trajectory, tolerance_m, tolerance_rad, settle_s, redundancy,
                      contact_guard_n)


def plan_lift(sense: Sense, board: Board, *, distance_m: float = 0.02, speed_mps: float = 0.02,
              release_threshold_n: float = 1.0, tolerance_m: float = 1e-3, settle_s: float = 2.0) -> MoveToPlan:
    """Move the pen ``distance_m`` away from the board along its normal, orientation held."""
    if distance_m <= 0.0 or speed_mps <= 0.0:
        raise SchemeFault("bad_goal", reason="distance and speed must be positive")
    goal = sense.kin.xi.copy()
    goal[:3, 3] += distance_m * board.normal
    trajectory = pose_trajectory(sense.kin.xi, goal, sense.t_s, speed_mps, 1.0, min_duration_s=0.2)
    return MoveToPlan("lift", board, trajectory, tolerance_m, 5e-3, settle_s, False, None,
                      release_threshold_n)


def move_to_step(schemes: Schemes, plan: MoveToPlan, sense: Sense) -> Step:
    """[9] along the plan's trajectory (Lift's plan too), climbing the manipulability."""
    xi_desired, xi_dot_desired = plan.trajectory.sample(sense.t_s)
    if plan.contact_guard_n is not None and sense.wrench is not None:
        force = float(np.linalg.norm(sense.wrench[:3]))
        if force > plan.contact_guard_n:
            raise SchemeFault("unexpected_contact", force_n=force)
    error = situation_error(plan.trajectory.goal, sense.kin.xi)
    reached = (np.linalg.norm(error[:3]) <= plan.tolerance_m
               and np.linalg.norm(error[3:]) <= plan.tolerance_rad)
    if sense.t_s >= plan.trajectory.end_s and reached:
        if plan.release_threshold_n is not None and sense.wrench is not None:
            normal_force = float(plan.board.contact_wrench(sense.wrench)[0])
            if normal_force > plan.release_threshold_n:
                raise SchemeFault("still_in_contact", force_n=normal_force)
        return _done(plan.scheme, xi_desired, NO_FORCE, plan)
    if sense.t_s > plan.trajectory.end_s + plan.settle_s:
        raise SchemeFault("not_reached", error_m=float(np.linalg.norm(error[:3])),
                          error_rad=float(np.linalg.norm(error[3:])))
    potential = functools.partial(manipulability, schemes.robot) if plan.redundancy else None
    u = getattr(schemes, plan.controller).kinematic_step(sense.kin, xi_desired, xi_dot_desired, potential)
    return Step(plan.scheme, schemes.saturate(u), xi_desired, NO_FORCE, False, plan)


lift_step = move_to_step
"""Lift is a move along the normal with a release check at its end (see :func:`plan_lift`)."""


# -- approach -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Contact:
    """Where and how the pen met the board: time, pen position, normal force, normal speed
    (m/s towards the board, from the last two positions) and distance travelled."""

    t_s: float
    position_m: np.ndarray
    force_n: float
    speed_mps: float
    travelled_m: float


@dataclass(frozen=True)
class ApproachPlan:
    """A guarded move along ``-n`` on ``line``, the orientation held; ends when the normal
    force reaches ``contact_threshold_n`` (``contact`` is then set), ``no_contact`` past
    ``max_distance_m``. ``last``: the previous (t_s, pen position), for the contact speed."""

    board: Board
    line: RampedLine
    orientation: np.ndarray
    contact_threshold_n: float
    max_distance_m: float
    redundancy: bool
    last: tuple[float, np.ndarray] | None = None
    contact: Contact | None = None
    scheme: ClassVar[str] = "approach"


def plan_approach(sense: Sense, board: Board, *, speed_mps: float = 0.02,
                  contact_threshold_n: float = 1.0, max_distance_m: float = 0.1,
                  ramp_s: float = 0.2, redundancy: bool = True) -> ApproachPlan:
    """Approach the board from where the pen is, at ``speed_mps`` after a ``ramp_s`` ramp."""
    if speed_mps <= 0.0 or contact_threshold_n <= 0.0 or max_distance_m <= 0.0:
        raise SchemeFault("bad_goal", reason="speed, threshold and distance must be positive")
    _require_wrench(sense)
    line = RampedLine(sense.kin.xi[:3, 3].copy(), -board.normal, sense.t_s, speed_mps, ramp_s)
    return ApproachPlan(board, line, sense.kin.xi[:3, :3].copy(), contact_threshold_n,
                        max_distance_m, redundancy)


def approach_step(schemes: Schemes, plan: ApproachPlan, sense: Sense) -> Step:
    """[9] along the approach line, climbing ``n^T C n``; done at the first force sample over
    the threshold, with :attr:`ApproachPlan.contact` filled in."""
    f = plan.board.contact_wrench(_require_wrench(sense))
    position = sense.kin.xi[:3, 3]
    travelled = float((position - plan.line.start) @ plan.line.direction)
    point, velocity = plan.line.sample(sense.t_s)
    xi_desired = pose_of(plan.orientation, point)
    if f[0] >= plan.contact_threshold_n:
        speed = 0.0
        if plan.last is not None and sense.t_s > plan.last[0]:
            speed = float((position - plan.last[1]) @ plan.line.direction / (sense.t_s - plan.last[0]))
        contact = Contact(sense.t_s, position.copy(), float(f[0]), speed, travelled)
        return _done("approach", xi_desired, NO_FORCE, dataclasses.replace(plan, contact=contact))
    if plan.line.distance_m(sense.t_s) > plan.max_distance_m:
        raise SchemeFault("no_contact", travelled_m=travelled)
    normal = plan.board.normal
    potential = (lambda kin: impact_potential(schemes.robot, kin, normal)) if plan.redundancy else None
    u = schemes.approach.kinematic_step(sense.kin, xi_desired, np.concatenate((velocity, np.zeros(3))), potential)
    return Step("approach", schemes.saturate(u), xi_desired, NO_FORCE, False,
                dataclasses.replace(plan, last=(sense.t_s, position.copy())))


# -- track --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrackStats:
    """Running figures of a stroke: samples, sums of squared force error (N^2) and path error
    (m^2, pen tip to the polyline on the board), maxima."""

    samples: int = 0
    force_error_sq_sum: float = 0.0
    path_error_sq_sum: float = 0.0
    path_error_max_m: float = 0.0
    peak_force_n: float = 0.0

    def add(self, force_error_n: float, path_error_m: float, force_n: float) -> "TrackStats":
        return TrackStats(self.samples + 1, self.force_error_sq_sum + force_error_n**2,
                          self.path_error_sq_sum + path_error_m**2,
                          max(self.path_error_max_m, path_error_m), max(self.peak_force_n, force_n))

    @property
    def force_rms_error_n(self) -> float:
        return float(np.sqrt(self.force_error_sq_sum / self.samples)) if self.samples else 0.0

    @property
    def path_error_rms_m(self) -> float:
        return float(np.sqrt(self.path_error_sq_sum / self.samples)) if self.samples else 0.0


@dataclass(frozen=True)
class TrackPlan:
    """Hybrid writing along ``path`` (world points on the surface; ``path_ab`` the same in board
    coordinates) at the normal force ``f_desired[0]``, orientation held. ``contact_lost`` when the
    force stays under ``lost_threshold_n`` for ``lost_time_s``; ``force_too_high`` over
    ``max_force_n``. ``integral_gain_per_s`` > 0 adds integral action to [17]: the force
    reference becomes ``f* + ki * integral(f* - f)`` (bounded by ``0.5 f*``), which removes the
    steady error a board turned from the believed one leaves while the pen moves along it.
    ``lost_since_s``, ``stats``, ``force_integral_n`` and ``last_t_s`` are the step's memory."""

    board: Board
    path: PathTrajectory
    path_ab: np.ndarray
    orientation: np.ndarray
    f_desired: np.ndarray
    lost_threshold_n: float
    lost_time_s: float
    max_force_n: float
    redundancy: bool
    lost_since_s: float | None = None
    stats: TrackStats = TrackStats()
    integral_gain_per_s: float = 0.0
    force_integral_n: float = 0.0
    last_t_s: float | None = None
    scheme: ClassVar[str] = "track"


def plan_track(sense: Sense, board: Board, path_ab_m: np.ndarray, *, speed_mps: float = 0.02,
               force_n: float = 5.0, accel_mps2: float = 0.05, lost_threshold_n: float | None = None,
               lost_time_s: float = 0.2, max_force_n: float | None = None, max_lead_in_m: float = 0.05,
               lead_in_tolerance_m: float = 1e-3, redundancy: bool = True,
               integral_gain_per_s: float = 0.0) -> TrackPlan:
    """Write the polyline ``path_ab_m`` (n, 2), board coordinates, from where the pen is.

    When the pen is more than ``lead_in_tolerance_m`` from the first point, the stroke starts
    with a straight lead-in from the pen's own board coordinates (``off_path`` beyond
    ``max_lead_in_m``). Thresholds default to ``0.2 f*`` (lost) and ``3 f*`` (too high)."""
    path_ab = np.asarray(path_ab_m, float)
    if path_ab.ndim != 2 or path_ab.shape[1] != 2 or len(path_ab) < 1:
        raise SchemeFault("bad_path", reason="a path is a list of one or more [a, b] points")
    if speed_mps <= 0.0 or accel_mps2 <= 0.0 or force_n <= 0.0:
        raise SchemeFault("bad_path", reason="speed, acceleration and force must be positive")
    _require_wrench(sense)
    here = board.coordinates(sense.kin.xi[:3, 3])
    lead_in = float(np.linalg.norm(path_ab[0] - here))
    if lead_in > max_lead_in_m:
        raise SchemeFault("off_path", distance_m=lead_in)
    if lead_in > lead_in_tolerance_m:
        path_ab = np.vstack((here, path_ab))
    path = PathTrajectory(board.to_world(path_ab), sense.t_s, speed_mps, accel_mps2)
    f_desired = np.zeros(6)
    f_desired[0] = force_n
    return TrackPlan(board, path, path_ab, sense.kin.xi[:3, :3].copy(), f_desired,
                     0.2 * force_n if lost_threshold_n is None else lost_threshold_n, lost_time_s,
                     3.0 * force_n if max_force_n is None else max_force_n, redundancy,
                     integral_gain_per_s=integral_gain_per_s)


def track_step(schemes: Schemes, plan: TrackPlan, sense: Sense) -> Step:
    """[12]-[17]: speed along the board, force ``f*`` into it, climbing the board distance with
    the base weighted to stay still; done at the end of the path."""
    f = plan.board.contact_wrench(_require_wrench(sense))
    normal_force = float(f[0])
    if normal_force > plan.max_force_n:
        raise SchemeFault("force_too_high", force_n=normal_force)
    lost_since = None
    if normal_force < plan.lost_threshold_n:
        lost_since = sense.t_s if plan.lost_since_s is None else plan.lost_since_s
        if sense.t_s - lost_since >= plan.lost_time_s:
            raise SchemeFault("contact_lost", force_n=normal_force)
    point, velocity = plan.path.sample(sense.t_s)
    xi_desired = pose_of(plan.orientation, point)
    path_error = distance_to_polyline(plan.board.coordinates(sense.kin.xi[:3, 3]), plan.path_ab)
    plan = dataclasses.replace(plan, lost_since_s=lost_since, force_integral_n=_force_integral(plan, sense.t_s, normal_force),
                               last_t_s=sense.t_s,
                               stats=plan.stats.add(plan.f_desired[0] - normal_force, path_error, normal_force))
    if sense.t_s >= plan.path.end_s:
        return _done("track", xi_desired, plan.f_desired, plan)
    line = plan.board.line
    potential = (lambda kin: board_distance(kin.q, line)) if plan.redundancy else None
    f_reference = plan.f_desired.copy()
    f_reference[0] += plan.force_integral_n
    u = schemes.writing.hybrid_step(sense.kin, xi_desired, np.concatenate((velocity, np.zeros(3))), f,
                                    f_reference, plan.board.rotation, WRITING_SELECTION, potential)
    return Step("track", schemes.saturate(u), xi_desired, plan.f_desired, False, plan)


def _force_integral(plan: TrackPlan, t_s: float, normal_force_n: float) -> float:
    """``ki * integral(f* - f)`` up to ``t_s``, bounded by ``0.5 f*`` (0 without integral action)."""
    if plan.integral_gain_per_s <= 0.0 or plan.last_t_s is None:
        return plan.force_integral_n
    bound = 0.5 * plan.f_desired[0]
    grown = plan.force_integral_n + plan.integral_gain_per_s * (plan.f_desired[0] - normal_force_n) * (t_s - plan.last_t_s)
    return float(np.clip(grown, -bound, bound))


STEPS: dict[str, Callable[[Schemes, Any, Sense], Step]] = {
    "move_to": move_to_step, "approach": approach_step, "track": track_step, "lift": lift_step,
}
"""Each scheme's step function, by scheme name."""


# -- telemetry ----------------------------------------------------------------------------------
def potential_values(schemes: Schemes, kin: Kinematics, board: Board) -> tuple[float, float, float]:
    """Manipulability ``sqrt(det(Jbar Jbar^T))``, ``n^T C n`` (1/kg) for the board normal, and
    the platform-board distance (m): the values of Table I's three potentials at ``kin``."""
    w = float(np.sqrt(max(np.linalg.det(kin.Jbar @ kin.Jbar.T), 0.0)))
    C = inverse_pseudo_inertia(schemes.robot, kin)[:3, :3]
    impact = float(board.normal @ C @ board.normal)
    return w, impact, float(board_distance(kin.q, board.line).value)


def pose_vector(xi: np.ndarray) -> list[float]:
    """A 4x4 pose as ``[x, y, z, qx, qy, qz, qw]`` (m; unit quaternion, xyzw)."""
    q = pin.Quaternion(xi[:3, :3]).coeffs()  # x, y, z, w
    return [*map(float, xi[:3, 3]), *map(float, q)]


def pose_from_vector(position_m, quaternion_xyzw) -> np.ndarray:
    """4x4 pose from a position (3,) and a quaternion (4,, xyzw; normalized here)."""
    q = np.asarray(quaternion_xyzw, float)
    q = q / np.linalg.norm(q)
    return pose_of(pin.Quaternion(q[3], q[0], q[1], q[2]).toRotationMatrix(), np.asarray(position_m, float))


def telemetry(schemes: Schemes, scheme: str, sense: Sense, board: Board,
              xi_desired: np.ndarray, f_desired: np.ndarray) -> dict:
    """The ``telemetry`` port value (docs/h2bis-ports.md) for one period."""
    w, impact, distance = potential_values(schemes, sense.kin, board)
    f = board.contact_wrench(sense.wrench) if sense.wrench is not None else np.zeros(6)
    return {"scheme": scheme, "xi": pose_vector(sense.kin.xi), "xi_des": pose_vector(xi_desired),
            "f": [float(x) for x in f], "f_des": [float(x) for x in f_desired],
            "manipulability": w, "impact": impact, "board_distance": distance, "stamp_s": float(sense.t_s)}
