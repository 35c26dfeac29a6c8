"""The perfect plan: the modes the mission goes through, set-points, windows that cover what the
board's uncertainty allows and no more, and the board estimate from contact points."""

from pathlib import Path

import numpy as np
import pytest

from codels.control import NOMINAL_WRITING_Q_ARM, configuration, kinematics, load_h2bis
from codels.supervisor.mission.automaton import load
from codels.supervisor.mission.board_estimate import BoardEstimate
from codels.supervisor.mission.font import message_strokes
from codels.supervisor.mission.planner import APPROACH_RAMP_S, place_message, plan
from codels.supervisor.schemes import Board

FILE = Path(__file__).resolve().parents[4] / "deploy" / "missions" / "blackboard.toml"
BOARD = Board.from_pose(2.0, 0.0, 0.0)
OFFSET_BOUND_M, YAW_BOUND_RAD, POINT_ERROR_M = 0.06, 0.0873, 0.001


@pytest.fixture(scope="module")
def mission():
    return load(FILE)


@pytest.fixture(scope="module")
def pen():
    return kinematics(load_h2bis(), configuration(0.0, 0.0, 0.0, NOMINAL_WRITING_Q_ARM)).xi


def estimate(board=BOARD) -> BoardEstimate:
    return BoardEstimate(board, OFFSET_BOUND_M, YAW_BOUND_RAD, POINT_ERROR_M)


def strokes(message="LA"):
    return place_message(message_strokes(message, 0.05), 0.05)


def test_the_plan_writes_every_stroke_with_a_put_down_between_them(mission, pen):
    p = plan(mission, estimate(), strokes("LA"), "INIT", 0, 0.0, pen)
    modes = [i.mode for i in p.schedule]
    n = len(strokes("LA"))
    assert modes == (["INIT", "MOVE", "PREPARE", "PRESS", "WRITE"] + ["LIFT", "TRAVEL", "PUT_DOWN", "PRESS", "WRITE"] * (n - 1)
                     + ["RELEASE", "NORMAL_STOP"])
    writes = [i for i in p.schedule if i.mode == "WRITE"]
    assert [i.stroke for i in writes] == list(range(n))
    starts = [i.start_s for i in p.schedule]
    assert starts == sorted(starts) and all(i.end_s == pytest.approx(j.start_s) for i, j in zip(p.schedule, p.schedule[1:]))


def test_the_move_stops_beyond_the_boards_uncertainty_and_the_contact_window_covers_it(mission, pen):
    p = plan(mission, estimate(), strokes(), "INIT", 0, 0.0, pen)
    move, prepare = p.schedule[1], p.schedule[2]
    first = BOARD.to_world(strokes()[0][:1])[0]
    bound = OFFSET_BOUND_M + abs(BOARD.coordinates(first)[0]) * np.tan(YAW_BOUND_RAD)
    standoff = BOARD.signed_distance_m(move.goal[:3, 3])
    assert standoff == pytest.approx(bound + mission.parameters["clearance_m"])
    v = mission.parameters["contact_speed_mps"]
    def contact_after_s(farther_m):  # the pen meets a board farther_m beyond the believed one
        return (standoff + farther_m) / v + APPROACH_RAMP_S / 2
    earliest, latest = prepare.quantities["window_start_s"], prepare.quantities["window_end_s"]
    for farther in (-0.05, 0.0, 0.05):
        assert earliest <= contact_after_s(farther) <= latest
    assert contact_after_s(0.30) > latest  # 30 cm farther: no contact inside the window
    assert prepare.duration_s == pytest.approx(contact_after_s(0.0))


def test_windows_shrink_once_the_board_has_been_touched(mission, pen):
    p = plan(mission, estimate(), strokes(), "INIT", 0, 0.0, pen)
    prepare = next(i for i in p.schedule if i.mode == "PREPARE")
    put_down = next(i for i in p.schedule if i.mode == "PUT_DOWN")
    width = lambda i: i.quantities["window_end_s"] - i.quantities["window_start_s"]  # noqa: E731
    assert width(put_down) < 0.2 * width(prepare)
    lift = next(i for i in p.schedule if i.mode == "LIFT")
    assert mission.parameters["min_standoff_m"] <= lift.quantities["standoff_m"] < 0.02


def test_timed_modes_last_their_set_points(mission, pen):
    p = plan(mission, estimate(), strokes(), "INIT", 0, 0.0, pen)
    init, press = p.schedule[0], next(i for i in p.schedule if i.mode == "PRESS")
    assert init.duration_s == mission.parameters["init_s"]
    assert init.quantities["window_end_s"] == pytest.approx(init.duration_s + mission.parameters["sensor_startup_s"])
    assert press.duration_s == mission.parameters["press_s"]


def test_without_a_pen_pose_only_the_hold_is_planned(mission):
    p = plan(mission, estimate(), strokes(), "INIT", 0, 0.0, None)
    assert [i.mode for i in p.schedule] == ["INIT"]
    with pytest.raises(ValueError, match="only a hold"):
        plan(mission, estimate(), strokes(), "MOVE", 0, 0.0, None)


def test_the_message_reads_left_to_right_for_someone_facing_the_board():
    placed = strokes("LA")
    # board coordinate a points to the robot's left, i.e. the reader's left: reading goes to -a
    assert placed[0][:, 0].min() > placed[-1][:, 0].max() - 0.01
    all_points = np.vstack(placed)
    assert all_points[:, 0].max() == pytest.approx(-all_points[:, 0].min(), abs=1e-9)  # centred
    assert all_points[:, 1].max() == pytest.approx(0.025)


def test_the_board_estimate_finds_a_turned_and_moved_board_from_its_contact_points():
    true = Board.from_pose(2.03, 0.0, np.radians(3.0))
    points = true.to_world(np.array([[a, b] for a in np.linspace(-0.08, 0.08, 9) for b in (-0.02, 0.02)]))
    e = estimate().with_points(points)
    found = e.board()
    assert found.normal @ true.normal == pytest.approx(1.0, abs=1e-5)  # within 0.3 degree
    assert found.signed_distance_m(true.point_m) == pytest.approx(0.0, abs=5e-4)
    assert e.yaw_bound() < np.radians(0.5) and e.normal_bound_m(0.0) < 2 * POINT_ERROR_M


def test_one_contact_point_fixes_the_offset_not_the_yaw():
    true = Board.from_pose(1.96, 0.0, 0.0)
    e = estimate().with_points(true.to_world(np.array([[0.05, 0.0]])))
    assert e.board().signed_distance_m(true.point_m) == pytest.approx(0.0, abs=1e-6)
    assert e.yaw_bound() == YAW_BOUND_RAD
    assert e.normal_bound_m(0.05) == pytest.approx(POINT_ERROR_M)
    assert e.normal_bound_m(0.15) == pytest.approx(POINT_ERROR_M + 0.10 * np.tan(YAW_BOUND_RAD))
    assert estimate().normal_bound_m(0.0) == OFFSET_BOUND_M


def test_the_first_contact_keeps_its_board_coordinates_through_the_refits():
    true = Board.from_pose(2.04, 0.0, np.radians(4.0))
    first = true.to_world(np.array([[0.08, 0.02]]))[0]
    touched_at = BOARD.coordinates(first)  # where the believed board put it when touched
    e = estimate().anchored(first, touched_at).with_points(first[None])
    e = e.with_points(true.to_world(np.array([[a, 0.0] for a in np.linspace(-0.08, 0.08, 9)])))
    assert e.board().normal @ true.normal == pytest.approx(1.0, abs=1e-5)
    np.testing.assert_allclose(e.board().coordinates(first), touched_at, atol=1e-9)
    assert e.anchored(true.point_m, np.zeros(2)).anchor_m == e.anchor_m  # the first anchor stays
