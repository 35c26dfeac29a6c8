"""The supervisor's schemes as pure step functions, in closed loop against a kinematic robot and
a spring board (codels/supervisor/kinematic_world.py); ``lag`` delays every command by that many
control periods, as the actuator loops and the force pipeline do on the twin."""

import numpy as np
import pytest

from codels.control import NOMINAL_WRITING_Q_ARM, configuration, kinematics
from codels.supervisor.schemes import (
    Board,
    SchemeFault,
    Schemes,
    Sense,
    approach_step,
    lift_step,
    move_to_step,
    pen_facing_board,
    plan_approach,
    plan_lift,
    plan_move_to,
    plan_track,
    pose_from_vector,
    pose_vector,
    potential_values,
    telemetry,
    track_step,
)
from codels.supervisor.trajectories import (
    PathTrajectory,
    PoseTrajectory,
    distance_to_polyline,
    minimum_jerk,
    pose_trajectory,
    trapezoid,
    trapezoid_duration_s,
)
from codels.supervisor.kinematic_world import PERIOD_S, KinematicWorld, Trace

KE = 1e4  # N/m, the stiff end of DESIGN §5's range
F_STAR = 5.0
Q0 = configuration(0.0, 0.0, 0.0, NOMINAL_WRITING_Q_ARM)  # pen at (1.0, 0, 1.26), facing +x


@pytest.fixture(scope="module")
def schemes():
    return Schemes()


def board_at(x_m: float) -> Board:
    """A board facing the robot (normal -x) whose surface is the plane x = x_m."""
    return Board(np.array([x_m, 0.0, 1.2]), np.array([-1.0, 0.0, 0.0]))


def pressed_world(schemes, lag=0, force_n=F_STAR):
    """The pen at the nominal pose pressing a board at ``force_n``."""
    pen_x = kinematics(schemes.robot, Q0).xi[0, 3]
    return KinematicWorld(schemes, Q0, board_at(pen_x - force_n / KE), KE, lag)


# -- board and trajectories -------------------------------------------------------------------
def test_board_from_pose_matches_the_twins_board_and_its_contact_frame():
    from h2bis.board import BoardParams

    params = BoardParams(surface_center_m=(2.0, 0.5, 1.2), yaw_rad=0.3)
    board = Board.from_pose(2.0, 0.5, 0.3)
    np.testing.assert_allclose(board.point_m, params.surface_center_m)
    np.testing.assert_allclose(board.normal, -params.normal_into_board())
    np.testing.assert_allclose(board.rotation[:, 0], params.normal_into_board())  # x into the board
    np.testing.assert_allclose(board.rotation[:, 2], [0, 0, 1])
    point = np.array([1.9, 0.7, 1.3])
    assert board.signed_distance_m(point) == pytest.approx(params.signed_distance_m(point))
    ab = np.array([[0.1, -0.2], [0.0, 0.3]])
    np.testing.assert_allclose([board.coordinates(p) for p in board.to_world(ab)], ab, atol=1e-12)
    pressing = np.concatenate((3.0 * params.normal_into_board(), np.zeros(3)))
    assert board.contact_wrench(pressing)[0] == pytest.approx(3.0)
    moved = board.through(point)
    assert moved.signed_distance_m(point) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(moved.coordinates(point), board.coordinates(point))


def test_a_vertical_board_normal_is_refused():
    with pytest.raises(ValueError):
        Board(np.zeros(3), np.array([0.0, 0.0, 1.0]))


def test_pen_facing_board_points_the_pen_into_the_board():
    board = Board.from_pose(1.5, 0.2, -0.4)
    pose = pen_facing_board(board, [0.1, 0.05], 0.03)
    np.testing.assert_allclose(pose[:3, 2], -board.normal, atol=1e-12)
    assert board.signed_distance_m(pose[:3, 3]) == pytest.approx(0.03)
    np.testing.assert_allclose(board.coordinates(pose[:3, 3]), [0.1, 0.05], atol=1e-12)
    assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
    np.testing.assert_allclose(pose_from_vector(pose_vector(pose)[:3], pose_vector(pose)[3:]), pose, atol=1e-12)


def test_minimum_jerk_starts_and_stops_at_rest():
    assert minimum_jerk(0.0) == (0.0, 0.0) and minimum_jerk(1.0) == (1.0, 0.0)
    assert minimum_jerk(0.5) == (0.5, 1.875) and minimum_jerk(2.0) == (1.0, 0.0)


def test_pose_trajectory_velocity_is_the_derivative_of_its_pose(schemes):
    start = kinematics(schemes.robot, Q0).xi
    goal = pen_facing_board(Board.from_pose(1.5, 0.0, 0.4), [0.0, 0.0], 0.1)
    traj = pose_trajectory(start, goal, 1.0, max_speed_mps=0.2, max_rate_radps=0.5)
    speeds = []
    for t in np.linspace(1.0, traj.end_s, 50):
        pose, velocity = traj.sample(t)
        later, _ = traj.sample(t + 1e-6)
        np.testing.assert_allclose((later[:3, 3] - pose[:3, 3]) / 1e-6, velocity[:3], atol=1e-5)
        turn = np.linalg.norm(velocity[3:])
        speeds.append((np.linalg.norm(velocity[:3]), turn))
    assert max(s for s, _ in speeds) <= 0.2 + 1e-9 and max(w for _, w in speeds) <= 0.5 + 1e-9
    np.testing.assert_allclose(traj.sample(traj.end_s + 1)[0], goal, atol=1e-12)
    np.testing.assert_allclose(traj.sample(0.0)[0], start, atol=1e-12)


def test_trapezoid_reaches_its_length_in_its_duration_with_continuous_speed():
    for length in (0.1, 0.002):  # cruise, and too short to reach the speed
        duration = trapezoid_duration_s(length, 0.02, 0.05)
        times = np.linspace(0.0, duration, 2001)
        s, v = np.array([trapezoid(length, 0.02, 0.05, t) for t in times]).T
        assert s[-1] == pytest.approx(length) and v[-1] == pytest.approx(0.0, abs=1e-12)
        assert np.all(np.diff(s) >= 0.0) and v.max() <= 0.02 + 1e-12
        assert np.max(np.abs(np.diff(v))) <= 0.05 * (times[1] - times[0]) + 1e-12
        np.testing.assert_allclose(np.gradient(s, times), v, atol=2e-4)


def test_path_trajectory_runs_through_the_vertices_at_constant_speed():
    points = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.05, 0.05, 0.0]])
    path = PathTrajectory(points, 0.0, 0.02, 0.05)
    assert path.length_m == pytest.approx(0.1)
    ramp_s = 0.02 / 0.05
    corner_s = path.t0_s + ramp_s + (0.05 - 0.5 * 0.05 * ramp_s**2) / 0.02
    point, velocity = path.sample(corner_s - 1e-6)
    np.testing.assert_allclose(point, points[1], atol=1e-7)
    np.testing.assert_allclose(velocity, [0.02, 0.0, 0.0])
    np.testing.assert_allclose(path.sample(corner_s + 1e-6)[1], [0.0, 0.02, 0.0])
    np.testing.assert_allclose(path.sample(path.end_s + 1.0)[0], points[-1])
    assert distance_to_polyline(np.array([0.06, 0.02, 0.0]), points) == pytest.approx(0.01)


# -- move_to ----------------------------------------------------------------------------------
@pytest.mark.parametrize("lag", [0, 2])
def test_move_to_converges_to_the_pose_along_a_smooth_path(schemes, lag):
    board = board_at(1.2)
    world = KinematicWorld(schemes, Q0, board, KE, lag)
    goal = pen_facing_board(board, [0.15, 0.1], 0.08)
    plan = plan_move_to(world.sense(), goal, board, max_speed_mps=0.2)
    step, trace = world.run(move_to_step, plan, 10.0)
    assert step.done and not step.u.any()
    pen = kinematics(schemes.robot, world.q).xi
    assert np.linalg.norm(pen[:3, 3] - goal[:3, 3]) < 1e-3
    speeds = np.linalg.norm(np.diff(trace.pen_m, axis=0), axis=1) / PERIOD_S
    assert speeds.max() < 0.2 * 1.1
    assert trace.t_s[-1] < plan.trajectory.end_s + 1.0


def test_move_to_climbs_the_manipulability_on_the_way(schemes):
    board = board_at(1.25)
    goal = pen_facing_board(board, [0.2, 0.2], 0.05)
    reached = {}
    for redundancy in (True, False):
        world = KinematicWorld(schemes, Q0, board, KE)
        world.run(move_to_step, plan_move_to(world.sense(), goal, board, redundancy=redundancy), 10.0)
        reached[redundancy] = potential_values(schemes, world.sense().kin, board)[0]
    assert reached[True] > 1.3 * reached[False]


def test_move_to_a_far_goal_drives_the_platform(schemes):
    board = board_at(3.0)
    world = KinematicWorld(schemes, Q0, board, KE)
    goal = world.sense().kin.xi.copy()
    goal[:3, 3] += [0.6, 0.2, 0.0]
    world.run(move_to_step, plan_move_to(world.sense(), goal, board), 15.0)
    assert world.q[0] > 0.4
    assert np.linalg.norm(kinematics(schemes.robot, world.q).xi[:3, 3] - goal[:3, 3]) < 1e-3


def test_move_to_into_the_board_throws_unexpected_contact(schemes):
    board = board_at(1.1)
    world = KinematicWorld(schemes, Q0, board, KE)
    goal = pen_facing_board(board, [0.0, 0.06], -0.05)  # 5 cm behind the surface
    with pytest.raises(SchemeFault) as fault:
        world.run(move_to_step, plan_move_to(world.sense(), goal, board, contact_guard_n=15.0), 10.0)
    assert fault.value.name == "unexpected_contact" and fault.value.detail["force_n"] > 15.0


def test_move_to_that_cannot_follow_throws_not_reached(schemes):
    board = board_at(3.0)
    world = KinematicWorld(schemes, Q0, board, KE)
    goal = world.sense().kin.xi.copy()
    goal[2, 3] += 1.0  # 2.26 m high: out of reach
    with pytest.raises(SchemeFault) as fault:
        world.run(move_to_step, plan_move_to(world.sense(), goal, board, settle_s=1.0), 20.0)
    assert fault.value.name == "not_reached" and fault.value.detail["error_m"] > 0.1


# -- approach ---------------------------------------------------------------------------------
@pytest.mark.parametrize("lag", [0, 2])
def test_approach_stops_on_contact_with_a_bounded_impact(schemes, lag):
    speed, threshold = 0.02, 1.0
    board = board_at(1.03)  # 3 cm ahead of the pen
    world = KinematicWorld(schemes, Q0, board, KE, lag)
    trace = Trace()
    step, _ = world.run(approach_step, plan_approach(world.sense(), board, speed_mps=speed,
                                                     contact_threshold_n=threshold), 10.0, trace)
    contact = step.plan.contact
    assert step.done and not step.u.any()
    gap_m = board.signed_distance_m(trace.pen_m[0])
    assert gap_m < contact.travelled_m <= gap_m + speed * PERIOD_S * 1.01 + threshold / KE
    assert contact.speed_mps == pytest.approx(speed, rel=0.05)  # the planned contact speed
    for _ in range(lag + 5):  # the commands still in flight land, then all is still
        world.apply(step.u)
    peak_n = world.normal_force_n(kinematics(schemes.robot, world.q).xi[:3, 3])
    assert peak_n <= threshold + KE * speed * PERIOD_S * (1 + lag) + 1e-9  # one period late, plus the lag
    normal_speeds = -np.diff(np.array(trace.pen_m) @ board.normal) / PERIOD_S
    assert normal_speeds.max() < (1.02 if lag == 0 else 1.1) * speed  # late commands overshoot a little
    assert np.all(np.abs(np.array(trace.pen_m)[:, 1:] - trace.pen_m[0][1:]) < 2e-4)  # along the normal only


def test_approach_raises_the_impact_potential(schemes):
    """From the poor pose a MoveTo without redundancy leaves, the approach with the impact
    potential ends with a larger n^T C n, and the law stays away from its damped region."""
    board = board_at(1.05)
    world = KinematicWorld(schemes, Q0, board, KE)
    above = pen_facing_board(board, [0.2, 0.2], 0.05)
    world.run(move_to_step, plan_move_to(world.sense(), above, board, redundancy=False), 10.0)
    start_q = world.q
    impact, deviation = {}, {}
    for redundancy in (True, False):
        world = KinematicWorld(schemes, start_q, board, KE)
        start = potential_values(schemes, world.sense().kin, board)[1]
        trace = Trace()
        world.run(approach_step, plan_approach(world.sense(), board, redundancy=redundancy), 10.0, trace)
        impact[redundancy] = potential_values(schemes, world.sense().kin, board)[1] / start
        deviation[redundancy] = np.abs(np.array(trace.pen_m)[:, 1:] - trace.pen_m[0][1:]).max()
    assert impact[True] > 1.03 and impact[True] > impact[False] + 0.05
    assert deviation[True] < 1e-3 < deviation[False]


def test_approach_without_a_board_throws_no_contact(schemes):
    board = board_at(1.5)
    world = KinematicWorld(schemes, Q0, board, KE)
    with pytest.raises(SchemeFault) as fault:
        world.run(approach_step, plan_approach(world.sense(), board, max_distance_m=0.05), 10.0)
    assert fault.value.name == "no_contact"
    assert fault.value.detail["travelled_m"] == pytest.approx(0.05, abs=1e-3)


def test_approach_needs_a_force_reading(schemes):
    sense = KinematicWorld(schemes, Q0, board_at(1.1)).sense()
    with pytest.raises(SchemeFault) as fault:
        plan_approach(Sense(sense.t_s, sense.kin, None), board_at(1.1))
    assert fault.value.name == "no_data"


# -- track ------------------------------------------------------------------------------------
@pytest.mark.parametrize("lag", [0, 2])
def test_track_writes_a_stroke_at_f_star_with_the_base_still(schemes, lag):
    world = pressed_world(schemes, lag, force_n=3.0)  # the approach left 3 N
    board = world.board
    here = board.coordinates(world.sense().kin.xi[:3, 3])
    stroke = np.array([here, here + [-0.10, 0.0]])  # 10 cm to the robot's right
    plan = plan_track(world.sense(), board, stroke, speed_mps=0.02, force_n=F_STAR)
    step, trace = world.run(track_step, plan, 10.0)
    assert step.done and not step.u.any()
    stats = step.plan.stats
    assert stats.path_error_rms_m < 2e-4 and stats.path_error_max_m < 1e-3
    force = np.array(trace.force_n)
    settled = np.array(trace.t_s) > trace.t_s[0] + 0.5  # five force time constants
    assert np.sqrt(np.mean((force[settled] - F_STAR) ** 2)) < 0.05
    assert stats.force_rms_error_n < 0.3  # the whole stroke, the 2 N initial error included
    base = trace.base_xy()
    assert np.linalg.norm(base[-1] - base[0]) < 2e-3  # 10 cm of pen, under 2 mm of base
    distances = [potential_values(schemes, kinematics(schemes.robot, q), board)[2] for q in trace.q]
    assert distances[-1] > distances[0]  # the distance climb, slow as the base is weighted
    np.testing.assert_allclose(board.coordinates(trace.pen_m[-1]), stroke[-1], atol=5e-4)


def test_track_follows_a_polyline_with_corners_and_a_lead_in(schemes):
    world = pressed_world(schemes)
    board = world.board
    here = board.coordinates(world.sense().kin.xi[:3, 3])
    square = here + np.array([[0.01, 0.0], [0.04, 0.0], [0.04, 0.03], [0.01, 0.03], [0.01, 0.0]])
    step, _ = world.run(track_step, plan_track(world.sense(), board, square), 20.0)
    assert len(step.plan.path_ab) == 6  # the lead-in from the pen to the first corner
    assert step.plan.stats.path_error_max_m < 1.5e-3 and step.plan.stats.path_error_rms_m < 5e-4


def test_track_refuses_a_path_it_cannot_write(schemes):
    world = pressed_world(schemes)
    here = world.board.coordinates(world.sense().kin.xi[:3, 3])
    for path, name in (([], "bad_path"), ([[0.0, 0.0, 0.0]], "bad_path"), ([here + [0.1, 0.0]], "off_path")):
        with pytest.raises(SchemeFault) as fault:
            plan_track(world.sense(), world.board, np.array(path, float))
        assert fault.value.name == name


def test_track_throws_contact_lost_when_the_board_recedes(schemes):
    world = pressed_world(schemes)
    board = world.board
    here = board.coordinates(world.sense().kin.xi[:3, 3])
    plan = plan_track(world.sense(), board, np.array([here, here + [-0.1, 0.0]]))
    for _ in range(50):  # half a second of writing
        step = track_step(schemes, plan, world.sense())
        world.apply(step.u)
        plan = step.plan
    world.board = Board(board.point_m - 0.02 * board.normal, board.normal)  # 2 cm farther
    with pytest.raises(SchemeFault) as fault:
        world.run(track_step, plan, 2.0)
    assert fault.value.name == "contact_lost"


def test_track_throws_force_too_high_when_the_board_comes_closer(schemes):
    world = pressed_world(schemes)
    board = world.board
    here = board.coordinates(world.sense().kin.xi[:3, 3])
    plan = plan_track(world.sense(), board, np.array([here, here + [-0.1, 0.0]]))
    world.board = Board(board.point_m + 0.002 * board.normal, board.normal)  # 2 mm closer: 25 N
    with pytest.raises(SchemeFault) as fault:
        world.run(track_step, plan, 1.0)
    assert fault.value.name == "force_too_high" and fault.value.detail["force_n"] > 3 * F_STAR


# -- lift -------------------------------------------------------------------------------------
@pytest.mark.parametrize("lag", [0, 2])
def test_lift_leaves_contact(schemes, lag):
    world = pressed_world(schemes, lag)
    step, trace = world.run(lift_step, plan_lift(world.sense(), world.board, distance_m=0.02), 5.0)
    assert step.done and not step.u.any()
    assert trace.force_n[0] == pytest.approx(F_STAR) and world.sense().wrench[0] == 0.0
    assert world.board.signed_distance_m(kinematics(schemes.robot, world.q).xi[:3, 3]) > 0.019
    off = next(i for i, f in enumerate(trace.force_n) if f == 0.0)
    assert trace.t_s[off] - trace.t_s[0] < 0.5


def test_lift_still_pressed_at_its_end_throws_still_in_contact(schemes):
    world = pressed_world(schemes)
    plan = plan_lift(world.sense(), world.board, distance_m=0.02)
    sense = world.sense()
    goal_kin = kinematics(schemes.robot, sense.kin.q)  # pretend the pen reached its goal...
    at_goal = Sense(plan.trajectory.end_s, goal_kin, sense.wrench)  # ...still pressing
    plan = plan_lift(at_goal, world.board, distance_m=1e-9)
    with pytest.raises(SchemeFault) as fault:
        lift_step(schemes, plan, Sense(plan.trajectory.end_s, goal_kin, sense.wrench))
    assert fault.value.name == "still_in_contact"


# -- the schemes chained, as the mission will ---------------------------------------------------
def test_move_approach_track_lift_chain_from_one_end_to_the_next(schemes):
    board = Board.from_pose(1.2, 0.1, 0.15)
    world = KinematicWorld(schemes, Q0, board, KE, lag_periods=2)
    above = pen_facing_board(board, [0.05, 0.05], 0.03)
    world.run(move_to_step, plan_move_to(world.sense(), above, board), 10.0)
    step, _ = world.run(approach_step, plan_approach(world.sense(), board), 5.0)
    board = board.through(step.plan.contact.position_m)  # the plan update at contact
    stroke = np.array([[0.05, 0.05], [0.0, 0.05], [0.0, 0.0]])
    step, _ = world.run(track_step, plan_track(world.sense(), board, stroke), 15.0)
    assert step.plan.stats.path_error_rms_m < 5e-4
    step, _ = world.run(lift_step, plan_lift(world.sense(), board), 5.0)
    assert step.done and world.sense().wrench[0] == 0.0


def test_telemetry_carries_the_references_and_the_potentials(schemes):
    world = pressed_world(schemes)
    board = world.board
    sense = world.sense()
    here = board.coordinates(sense.kin.xi[:3, 3])
    plan = plan_track(sense, board, np.array([here, here + [-0.1, 0.0]]))
    step = track_step(schemes, plan, sense)
    value = telemetry(schemes, step.scheme, sense, board, step.xi_desired, step.f_desired)
    assert value["scheme"] == "track" and value["f"][0] == pytest.approx(F_STAR)
    assert value["f_des"] == [F_STAR, 0, 0, 0, 0, 0]
    np.testing.assert_allclose(value["xi"][:3], sense.kin.xi[:3, 3])
    assert value["manipulability"] > 0 and value["impact"] > 0
    assert value["board_distance"] == pytest.approx(board.point_m[0], abs=1e-3)


def test_saturation_keeps_the_direction_and_the_limits(schemes):
    u = np.array([30.0, -30.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    saturated = schemes.saturate(u)
    assert np.all(np.abs(saturated) <= schemes.u_limits + 1e-12)
    np.testing.assert_allclose(saturated / np.linalg.norm(saturated), u / np.linalg.norm(u))
    v, omega = schemes.platform_speeds(np.array([10.0, 10.0, 0, 0, 0, 0, 0, 0]))
    assert (v, omega) == pytest.approx((1.0, 0.0))
    v, omega = schemes.platform_speeds(np.array([2.8, -2.8, 0, 0, 0, 0, 0, 0]))
    assert (v, omega) == pytest.approx((0.0, 1.0))
