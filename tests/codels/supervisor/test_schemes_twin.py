"""The supervisor's schemes on the PyBullet twin's physics (servos, compliant and damped board,
friction), sensing the ground truth: what the control laws achieve before the components'
sensor pipeline adds its noise and latency (tests/components/test_supervisor_twin.py has that)."""

import numpy as np
import pytest

from codels.control import NOMINAL_WRITING_Q_ARM
from codels.supervisor.schemes import (
    ZERO_U,
    Board,
    SchemeFault,
    Schemes,
    approach_step,
    lift_step,
    move_to_step,
    pen_facing_board,
    plan_approach,
    plan_lift,
    plan_move_to,
    plan_track,
    track_step,
)
from h2bis.board import BoardParams
from sim.twin import Twin, TwinParams

F_STAR = 5.0
BOARD = Board.from_pose(1.03, 0.0, 0.0)  # 3 cm ahead of the pen at the nominal pose


class TwinLoop:
    """Schemes stepped every 10 ms (two twin ticks) on the twin, sensing its ground truth."""

    def __init__(self, schemes: Schemes):
        self.schemes = schemes
        self.twin = Twin(TwinParams(initial_arm_q_rad=tuple(NOMINAL_WRITING_Q_ARM),
                                    board=BoardParams(surface_center_m=tuple(BOARD.point_m))))
        self.force_n: list[float] = []  # true normal force, every physics tick (1 kHz)
        self.base: list[np.ndarray] = []

    def sense(self):
        t = self.twin
        wrench = np.concatenate((t.true_contact_force_vector_n(), np.zeros(3)))
        return self.schemes.sense(t.time_s, tuple(t.true_base_pose()), t.true_joint_angles_rad(), wrench)

    def apply(self, u):
        self.twin.set_wheel_speeds(u[0], u[1])
        self.twin.set_joint_speeds(u[2:])
        for _ in range(10):
            self.twin.step(1)
            self.force_n.append(self.twin.true_contact_force_n())
        self.base.append(self.twin.true_base_pose())

    def run(self, step_fn, plan, max_s: float):
        for _ in range(int(max_s / 0.01)):
            try:
                step = step_fn(self.schemes, plan, self.sense())
            except SchemeFault:
                self.apply(ZERO_U)
                raise
            self.apply(step.u)
            plan = step.plan
            if step.done:
                return step
        raise AssertionError(f"not done after {max_s} s")


@pytest.fixture(scope="module")
def written():
    """Move above the board, approach, write a 10 cm stroke, lift: the figures of each phase."""
    loop = TwinLoop(Schemes())
    try:
        above = pen_facing_board(BOARD, [0.05, 0.05], 0.02)
        loop.run(move_to_step, plan_move_to(loop.sense(), above, BOARD), 10.0)
        figures = {"move_error_m": np.linalg.norm(loop.twin.true_pen_tip_pose()[0] - above[:3, 3])}
        start = len(loop.force_n)
        step = loop.run(approach_step, plan_approach(loop.sense(), BOARD, speed_mps=0.02), 10.0)
        loop.apply(ZERO_U)
        figures["impact_peak_n"] = max(loop.force_n[start:])
        figures["contact"] = step.plan.contact
        board = BOARD.through(step.plan.contact.position_m)
        here = board.coordinates(loop.sense().kin.xi[:3, 3])
        stroke = np.array([here, here + [-0.10, 0.0]])
        start, base_start = len(loop.force_n), len(loop.base)
        step = loop.run(track_step, plan_track(loop.sense(), board, stroke, force_n=F_STAR), 15.0)
        figures["track"] = step.plan.stats
        settled = np.array(loop.force_n[start + 500:])  # after 0.5 s: five force time constants
        figures["settled_force_rms_error_n"] = float(np.sqrt(np.mean((settled - F_STAR) ** 2)))
        base = np.array(loop.base[base_start:])
        figures["base_motion_m"] = float(np.linalg.norm(base[-1, :2] - base[0, :2]))
        figures["base_turn_rad"] = float(np.ptp(base[:, 2]))
        loop.run(lift_step, plan_lift(loop.sense(), board, distance_m=0.02), 5.0)
        figures["lift_force_n"] = loop.twin.true_contact_force_n()
        return figures
    finally:
        loop.twin.close()


def test_move_to_reaches_the_pose_on_the_twin(written):
    assert written["move_error_m"] < 2e-3


def test_approach_on_the_twin_stops_with_a_peak_under_one_and_a_half_f_star(written):
    """Without sensor latency the peak is the board's damping times the speed plus a period of
    spring: about 1.2 f* at 2 cm/s."""
    assert written["contact"].speed_mps == pytest.approx(0.02, rel=0.05)
    assert written["impact_peak_n"] < 1.5 * F_STAR


def test_track_on_the_twin_holds_f_star_and_the_path_with_the_base_still(written):
    stats = written["track"]
    assert stats.force_rms_error_n < 0.5  # the whole stroke, the contact transient included
    assert written["settled_force_rms_error_n"] < 0.1
    assert stats.path_error_rms_m < 2e-3 and stats.path_error_max_m < 2e-3
    assert written["base_motion_m"] < 3e-3 and written["base_turn_rad"] < 2e-3


def test_lift_on_the_twin_leaves_the_board(written):
    assert written["lift_force_n"] == 0.0
