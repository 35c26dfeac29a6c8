"""Time, determinism and command semantics of the twin."""

import numpy as np
import pytest

from sim.sensors import ForceSensorParams
from sim.twin import Twin, TwinParams
from tests.sim.twin_support import WRITING_Q_ARM, board_behind_pen

J1_SPEED_RAD_S = 0.5  # j1 turns about the vertical: no gravity load, the servo tracks exactly


def j1_steps_taken(twin: Twin, start_rad: float) -> float:
    """How many physics steps j1 has turned for, at J1_SPEED_RAD_S (a physical step counter)."""
    return (twin.true_joint_angles_rad()[0] - start_rad) / (J1_SPEED_RAD_S / twin.params.physics_rate_hz)


def spinning_twin(make_twin) -> tuple[Twin, float]:
    twin = make_twin()
    start = twin.true_joint_angles_rad()[0]
    twin.set_joint_speeds([J1_SPEED_RAD_S, 0, 0, 0, 0, 0])
    return twin, start


@pytest.mark.parametrize("calls, substeps", [(7, 1), (10, 3), (4, 25)])
def test_n_step_calls_advance_exactly_n_groups_of_physics_steps(make_twin, calls, substeps):
    twin, start = spinning_twin(make_twin)
    for call in range(1, calls + 1):
        assert twin.step(substeps) == call * substeps / twin.params.physics_rate_hz
    assert twin.physics_steps == calls * substeps
    assert j1_steps_taken(twin, start) == pytest.approx(calls * substeps, abs=0.05)


def test_tick_is_one_control_period_and_does_nothing_while_paused(make_twin):
    twin, start = spinning_twin(make_twin)
    assert twin.tick() and twin.physics_steps == twin.params.tick_substeps == 5
    twin.pause()
    assert not twin.tick() and twin.physics_steps == 5
    assert j1_steps_taken(twin, start) == pytest.approx(5, abs=0.05)
    twin.step(3)  # single-stepping while paused
    assert twin.physics_steps == 8 and twin.paused
    twin.resume()
    assert twin.tick() and twin.physics_steps == 13
    assert j1_steps_taken(twin, start) == pytest.approx(13, abs=0.05)


def test_speed_commands_are_clamped_to_the_urdf_limits(make_twin):
    twin, start = spinning_twin(make_twin)
    twin.set_joint_speeds([100.0, 0, 0, 0, 0, 0])  # j1 is limited to 1.5 rad/s
    twin.step(100)
    assert (twin.true_joint_angles_rad()[0] - start) / 0.1 == pytest.approx(1.5, rel=0.01)
    with pytest.raises(ValueError):
        twin.set_joint_speeds([0.0] * 5)


def scripted_run(twin: Twin) -> list:
    """Drive, move the arm, press the board; every reading and true state along the way."""
    record = []
    for tick in range(120):
        twin.set_wheel_speeds(2.0, 1.5 if tick < 60 else 2.0)
        twin.set_joint_speeds([0.05, -0.05, 0.1, 0.0, -0.1, 0.2])
        twin.tick()
        record.append((twin.read_wheel_angles(), twin.read_joint_angles(), twin.read_wrench(),
                       twin.true_base_pose().tolist(), twin.true_contact_force_n()))
    twin.set_wheel_speeds(0.0, 0.0)
    twin.set_joint_speeds([0.0] * 6)
    twin.place_board(board_behind_pen(twin, 0.001))
    for _ in range(40):
        twin.tick()
        record.append((twin.read_wrench(), twin.true_contact_force_n()))
    return record


def test_two_runs_with_the_same_seed_are_identical_and_reset_replays(make_twin):
    first = make_twin(seed=11, initial_arm_q_rad=WRITING_Q_ARM)
    second = make_twin(seed=11, initial_arm_q_rad=WRITING_Q_ARM)
    record = scripted_run(first)
    assert record == scripted_run(second)
    assert record[-1][1] > 0  # the run did press the board
    first.place_board(first.params.board)  # reset keeps the board where it was last placed
    first.reset()
    assert first.time_s == 0.0
    assert scripted_run(first) == record


def test_the_seed_changes_the_sensors_not_the_physics(make_twin):
    a = scripted_run(make_twin(seed=1, initial_arm_q_rad=WRITING_Q_ARM))
    b = scripted_run(make_twin(seed=2, initial_arm_q_rad=WRITING_Q_ARM))
    assert [row[3] for row in a[:120]] == [row[3] for row in b[:120]]  # true base poses
    assert [row[0] for row in a[:120]] != [row[0] for row in b[:120]]  # wheel encoder readings
    assert a[-1][0] != b[-1][0]  # F/T samples


def test_reset_puts_the_robot_where_asked(make_twin):
    twin = make_twin()
    twin.set_wheel_speeds(3.0, 3.0)
    twin.step(300)
    twin.reset(base_pose=(1.0, -2.0, 0.5), arm_q_rad=WRITING_Q_ARM)
    np.testing.assert_allclose(twin.true_base_pose(), [1.0, -2.0, 0.5], atol=2e-3)
    np.testing.assert_allclose(twin.true_joint_angles_rad(), WRITING_Q_ARM, atol=2e-3)
    assert twin.physics_steps == 0 and twin.read_wheel_angles().stamp_s == 0.0


def test_the_ft_rate_must_divide_the_physics_rate():
    with pytest.raises(ValueError, match="divide"):
        Twin(TwinParams(force_sensor=ForceSensorParams(sample_rate_hz=300.0)))
