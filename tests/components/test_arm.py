"""The arm component against the real twin, in lockstep, each in its own process."""

import numpy as np
import pytest

import genomz
from codels.control.model import NOMINAL_WRITING_Q_ARM
from genomz.process import ComponentPlan
from tests.h2bis_support import ARM, TICK_S, TWIN, PortLog, deployment

PILOT = "tests/fixtures/components/pilot.py"
GOAL = [0.3, *NOMINAL_WRITING_Q_ARM[1:].tolist()]


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    hosted = {"twin": ComponentPlan(TWIN),
              "arm": ComponentPlan(ARM, connections={"joint_speed_cmd": "pilot/joint_speed_cmd"}),
              "pilot": ComponentPlan(PILOT)}
    with deployment(tmp_path_factory.mktemp("arm"), "arm", hosted) as d:
        log = PortLog(d.client, ["twin/arm_encoders", "arm/joint_cmd", "pilot/joint_speed_cmd"])
        d.run_ticks(2)
        yield d, log
        log.close()


def encoders(d) -> np.ndarray:
    return np.array(d.client.component("twin").port("arm_encoders").read().value["angles_rad"])


def test_move_joints_reaches_its_goal_and_holds_it(arm):
    d, _ = arm
    rq = d["arm"].MoveJoints(q_rad=GOAL, speed_ratio=0.5, wait=False)
    d.run_ticks(int(3.0 / TICK_S))
    out = rq.wait(timeout=5)
    assert np.abs(np.array(out["q_rad"]) - GOAL).max() <= 2e-3
    assert out["duration_s"] < 3.0
    d.run_ticks(200)  # one more second: no creep under gravity
    error = np.abs(encoders(d) - GOAL).max()
    print(f"MoveJoints: {out['duration_s']:.2f} s, error {error * 1e3:.2f} mrad after 1 s of holding")
    assert error <= 1e-3
    state = d.client.component("arm").port("joint_state").read().value
    assert np.abs(np.array(state["dq_radps"])).max() < 0.05


def test_joint_speed_commands_move_the_arm_and_the_watchdog_stops_it(arm):
    d, log = arm
    start = encoders(d)
    d["pilot"].Command(v_mps=0.0, omega_radps=0.0, dq_radps=[-0.2, 0, 0, 0, 0, 0], sending=True)
    d.run_ticks(200)
    assert encoders(d)[0] - start[0] == pytest.approx(-0.2, abs=0.01)
    d["pilot"].Command(v_mps=0.0, omega_radps=0.0, dq_radps=[-0.2, 0, 0, 0, 0, 0], sending=False)
    d.run_ticks(60)
    last_cmd_s = log.samples("pilot/joint_speed_cmd")[-1][0]
    # the feed-forward drops to zero; what remains is the position correction pulling the joint
    # back onto its reference (it overshot by the 2 ticks of commands in flight: ~2 mrad)
    zero_s = min(t for t, _, v in log.samples("arm/joint_cmd") if t > last_cmd_s and max(map(abs, v["speeds_rad_s"])) < 0.05)
    angles = [(t, v["angles_rad"][0]) for t, _, v in log.samples("twin/arm_encoders") if t >= last_cmd_s]
    moving = [b_t for (_, a), (b_t, b) in zip(angles, angles[1:]) if abs(b - a) / TICK_S > 0.05]
    print(f"arm watchdog: joint command ~0 {(zero_s - last_cmd_s) * 1e3:.0f} ms after the last command, "
          f"j1 under 0.05 rad/s from {(max(moving) - last_cmd_s) * 1e3:.0f} ms")
    assert zero_s - last_cmd_s == pytest.approx(0.055, abs=1e-9)
    assert max(moving) - last_cmd_s <= 0.075
    held = encoders(d)
    d.run_ticks(100)
    assert np.abs(encoders(d) - held).max() < 5e-4


def test_out_of_limit_goals_and_bad_input_are_refused_without_motion(arm):
    d, _ = arm
    before = encoders(d)
    rq = d["arm"].MoveJoints(q_rad=[0, 2.5, 0, 0, 0, 0], wait=False)
    d.run_ticks(2)
    with pytest.raises(genomz.RemoteError) as e:
        rq.wait(timeout=5)
    assert e.value.name == "arm::out_of_limits" and e.value.detail["joint"] == 2
    with pytest.raises(genomz.BadInput):
        d["arm"].MoveJoints(q_rad=[0.0, 0.0])
    with pytest.raises(genomz.RemoteError) as e:
        d["arm"].SetJointLimits(q_min_rad=[0.0] * 6, q_max_rad=[-1.0] * 6)
    assert e.value.name == "arm::bad_limits"
    assert d["arm"].GetJointLimits()["q_max_rad"][1] == 2.0
    d.run_ticks(20)
    assert np.abs(encoders(d) - before).max() < 5e-4
