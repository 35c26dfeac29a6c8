"""The mission run closed-loop against the kinematic robot and spring board of
codels/supervisor/kinematic_world.py: the nominal mission, a board where it was not believed, anomalies, and
the force offset and the board re-estimated on the way."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from codels.control import NOMINAL_WRITING_Q_ARM, configuration
from codels.supervisor.mission import execution
from codels.supervisor.mission.automaton import load
from codels.supervisor.mission.board_estimate import BoardEstimate
from codels.supervisor.mission.font import message_strokes
from codels.supervisor.mission.planner import place_message
from codels.supervisor.schemes import Board, Schemes
from codels.supervisor.kinematic_world import KinematicWorld

FILE = Path(__file__).resolve().parents[4] / "deploy" / "missions" / "blackboard.toml"
BELIEVED = Board.from_pose(2.0, 0.0, 0.0)
F_STAR = 5.0


@pytest.fixture(scope="module")
def schemes():
    return Schemes()


@pytest.fixture(scope="module")
def mission():
    return load(FILE)


@dataclasses.dataclass
class Result:
    run: execution.MissionRun
    world: KinematicWorld
    modes: list[str]
    forces_n: list[float]
    changes: int


def fly(schemes, mission, true_board=BELIEVED, message="L", speed_scale=1.0, bias=None, lose=None, max_s=120.0):
    """Run the mission until it ends; ``bias`` (6,) is added to every wrench, ``lose`` =
    (t_s, port) makes the sensors fail from then on."""
    world = KinematicWorld(schemes, configuration(0.0, 0.0, 0.0, NOMINAL_WRITING_Q_ARM), true_board,
                           ke_n_per_m=1e4, lag_periods=2)
    estimate = BoardEstimate(BELIEVED, 0.06, np.radians(5.0), 0.001)
    run = execution.start(mission, estimate, place_message(message_strokes(message, 0.05), 0.05), 0.0, 1e4,
                          speed_scale)
    modes, forces, changes = [], [], 0
    while not run.finished and world.t_s < max_s:
        sense = world.sense()
        if bias is not None:
            sense = dataclasses.replace(sense, wrench=sense.wrench + bias)
        if lose is not None and sense.t_s >= lose[0]:
            run, changed = execution.sensing_failed(run, sense.t_s, lose[1], 0.11)
            u = np.zeros(8)
        else:
            run, out = execution.step(schemes, run, sense)
            changed, u = out.changed, out.u
        changes += changed
        modes.append(run.mode)
        forces.append(world.normal_force_n(world.sense().kin.xi[:3, 3]))
        world.apply(u)
    return Result(run, world, modes, forces, changes)


def writing_force_rms_n(r: Result) -> float:
    f = np.array([f for m, f in zip(r.modes, r.forces_n) if m == "WRITE"])
    return float(np.sqrt(np.mean((f - F_STAR) ** 2)))


def test_the_nominal_mission_writes_every_stroke_and_stops_normally(schemes, mission):
    r = fly(schemes, mission, message="LA")
    assert r.run.outcome == "normal_stop" and r.run.reason == ""
    assert r.run.strokes_written == len(message_strokes("LA", 0.05))
    history = r.run.history
    assert [h.source for h in history[:5]] == ["INIT", "MOVE", "PREPARE", "PRESS", "WRITE"]
    assert history[-1].target == "NORMAL_STOP"
    late = [h for h in history if not h.window_s[0] - 1e-9 <= h.t_s <= h.window_s[1] + 0.011]
    assert not late, late
    assert writing_force_rms_n(r) < 0.1 * F_STAR
    assert max(r.forces_n) < 1.3 * F_STAR
    assert r.changes == len(history) + 1  # every transition, and the plan once the sensors were up


def test_a_board_turned_and_moved_is_found_at_the_contacts_and_written_on(schemes, mission):
    true = Board.from_pose(2.04, 0.0, np.radians(4.0))
    r = fly(schemes, mission, true, message="LA")
    assert r.run.outcome == "normal_stop", r.run.reason
    found = r.run.board
    assert np.degrees(np.arccos(min(found.normal @ true.normal, 1.0))) < 0.5
    assert abs(found.signed_distance_m(true.point_m)) < 1e-3
    assert writing_force_rms_n(r) < 0.1 * F_STAR


def test_a_board_30_cm_farther_than_believed_stops_at_the_end_of_the_contact_window(schemes, mission):
    r = fly(schemes, mission, Board.from_pose(2.3, 0.0, 0.0))
    assert r.run.outcome == "premature_stop"
    assert r.run.reason.startswith("no contact inside the predicted window")
    last = r.run.history[-1]
    assert last.source == "PREPARE" and last.t_s == pytest.approx(last.window_s[1], abs=0.011)
    assert max(r.forces_n) == 0.0


def test_a_board_closer_than_its_uncertainty_is_an_unexpected_contact_while_moving(schemes, mission):
    r = fly(schemes, mission, Board.from_pose(1.9, 0.0, 0.0))
    assert r.run.history[-1].source == "MOVE"
    assert r.run.reason.startswith("contact while moving fast")


def test_an_approach_5x_too_fast_stops_before_the_contact(schemes, mission):
    r = fly(schemes, mission, speed_scale=5.0)
    assert r.run.history[-1].source == "PREPARE"
    assert r.run.reason.startswith("the approach speed is far from the plan's")
    assert max(r.forces_n) == 0.0


def test_a_contact_at_too_high_a_speed_stops_the_mission(schemes, mission):
    r = fly(schemes, mission, speed_scale=2.0)  # within the speed monitor's tolerance, over the contact's
    assert r.run.history[-1].when == "contact & speed_too_high"
    assert r.run.reason.startswith("contact at too high a speed")


def test_a_lost_component_stops_the_robot_naming_it(schemes, mission):
    r = fly(schemes, mission, lose=(5.0, "joint_state"))
    assert r.run.outcome == "premature_stop" and r.run.history[-1].source == "MOVE"
    assert r.run.reason == "component lost: arm (joint_state stale for 0.11 s)"
    assert execution.step(schemes, r.run, r.world.sense())[1].u.tolist() == [0.0] * 8  # and it stays stopped


def test_init_waits_for_the_sensors_within_its_window(schemes, mission):
    r = fly(schemes, mission, lose=(0.0, "wrench"))
    assert r.run.history[-1].source == "INIT"
    assert r.run.reason.startswith("the sensors did not come up")
    assert r.world.t_s == pytest.approx(mission.parameters["init_s"] + mission.parameters["sensor_startup_s"], abs=0.03)


def test_the_force_offset_measured_at_rest_is_removed(schemes, mission):
    bias = np.array([0.3, -0.2, 0.4, 0.0, 0.0, 0.0])
    r = fly(schemes, mission, bias=bias)
    assert r.run.outcome == "normal_stop"
    np.testing.assert_allclose(r.run.offset, bias, atol=1e-9)
    assert writing_force_rms_n(r) < 0.1 * F_STAR


def test_integral_action_removes_most_of_the_force_error_a_turned_board_leaves(schemes, mission):
    turned = Board.from_pose(2.0, 0.0, np.radians(5.0))
    with_integral = fly(schemes, mission, turned)
    without = fly(schemes, mission.with_parameters({"force_integral_per_s": 0.0}), turned)
    assert with_integral.run.outcome == without.run.outcome == "normal_stop"
    assert writing_force_rms_n(with_integral) < 0.6 * writing_force_rms_n(without)


def test_a_different_mission_is_a_different_file(schemes):
    touch = load(FILE.with_name("touch.toml"))
    r = fly(schemes, touch, Board.from_pose(2.03, 0.0, 0.0))
    assert r.run.outcome == "normal_stop"
    assert [h.source for h in r.run.history] == ["INIT", "MOVE", "PREPARE", "PRESS", "RELEASE"]
    assert r.run.board.signed_distance_m(np.array([2.03, 0.0, 1.2])) == pytest.approx(0.0, abs=1e-3)  # found
    assert r.run.strokes_written == 0 and max(r.forces_n) < 1.3 * F_STAR
