"""The locomotion and arm components on the bridge driver, against the board emulator, in
realtime: the same components, another kind of hardware."""

import time

import numpy as np
import pytest

from genomz.process import ComponentPlan
from sim.board_emulator import BoardEmulator
from tests.h2bis_support import ARM, LOCOMOTION, deployment


def test_locomotion_and_arm_move_the_board_emulator(tmp_path):
    with BoardEmulator() as board:
        link = {"kind": "bridge", "host": "127.0.0.1", "port": board.address[1], "reply_timeout_s": 0.02}
        hosted = {"locomotion": ComponentPlan(LOCOMOTION, drivers={"platform": link}),
                  "arm": ComponentPlan(ARM, drivers={"arm": link})}
        with deployment(tmp_path, "bridge_motion", hosted, clock="realtime") as d:
            goal = [0.2, -0.1, 0.3, 0.0, 0.1, 0.0]
            moving = d["arm"].MoveJoints(q_rad=goal, speed_ratio=0.5, wait=False)
            end = d["locomotion"].Drive(v_mps=0.2, duration_s=0.5).wait(timeout=10)
            reached = moving.wait(timeout=10)
            time.sleep(0.1)
            with board.lock:
                wheels = board.model.wheel_angles_rad.copy()
                joints = board.model.joint_angles_rad.copy()
    # 0.2 m/s for 0.5 s of wall time: 0.1 m, less when a loaded machine starves the cycles (once
    # 0.086 m); never more, and the board's wheels turned what the odometry says (0.1 m wheels)
    assert 0.05 <= end["x_m"] <= 0.11 and abs(end["y_m"]) < 0.005
    assert wheels == pytest.approx([end["x_m"] / 0.1] * 2, rel=0.1)
    assert np.abs(np.array(reached["q_rad"]) - goal).max() <= 2e-3
    assert np.abs(joints - goal).max() <= 3e-3
