"""The twin hosted as a genomz component: lockstep stepping is exact and deterministic across
processes, its services, its command watchdog, and realtime mode."""

import time

import numpy as np
import pytest

import genomz
from genomz.transport import RELIABLE, pack_sample, port_key, unpack_sample
from genomz.process import ComponentPlan
from tests.h2bis_support import TICK_S, TWIN, PortLog, deployment

COMMANDER = "tests/fixtures/components/twin_commander.py"
TWIN_PORTS = ["twin/wheel_encoders", "twin/arm_encoders", "twin/ft_raw", "twin/truth"]
TICKS = 120


@pytest.fixture(scope="module")
def twin_alone(tmp_path_factory):
    with deployment(tmp_path_factory.mktemp("twin"), "twin_alone", {"twin": ComponentPlan(TWIN)}) as d:
        yield d


def test_n_lockstep_ticks_step_the_world_exactly_n_ticks(twin_alone):
    d, twin = twin_alone, twin_alone["twin"]
    before = twin.GetTime()
    encoders = d.client.component("twin").port("wheel_encoders").subscribe()
    seq0 = encoders.read().seq if before["physics_steps"] else 0
    d.run_ticks(TICKS)
    after = twin.GetTime()
    assert after["physics_steps"] - before["physics_steps"] == 5 * TICKS
    assert after["time_s"] == pytest.approx(before["time_s"] + TICKS * TICK_S, abs=1e-12)
    assert after["clock_s"] == pytest.approx(d.sim_time_s() - TICK_S, abs=1e-12)
    last = encoders.read()
    assert last.seq - seq0 == TICKS and last.value["stamp_s"] == pytest.approx(after["clock_s"])


def test_pause_step_resume_and_reset(twin_alone):
    d, twin = twin_alone, twin_alone["twin"]
    with pytest.raises(genomz.RemoteError) as e:
        twin.Step(ticks=2)
    assert e.value.name == "twin::not_paused"
    twin.Pause()
    frozen = twin.GetTime()
    d.run_ticks(10)
    assert twin.GetTime()["time_s"] == frozen["time_s"] and twin.GetTime()["paused"]
    assert twin.Step(ticks=3)["time_s"] == pytest.approx(frozen["time_s"] + 3 * TICK_S)
    twin.Resume()
    d.run_ticks(2)
    assert twin.GetTime()["time_s"] == pytest.approx(frozen["time_s"] + 5 * TICK_S)
    twin.Reset()
    assert twin.GetTime()["physics_steps"] == 0


def test_place_board_moves_the_board_and_refuses_bad_surfaces(twin_alone):
    d, twin = twin_alone, twin_alone["twin"]
    with pytest.raises(genomz.BadInput):
        twin.PlaceBoard(stiffness_n_per_m=0.0)
    twin.Reset()
    d.run_ticks(1)
    pen = np.array(d.client.component("twin").port("truth").read().value["pen_position"])
    twin.PlaceBoard(x_m=pen[0] - 0.001, y_m=pen[1], z_m=pen[2], stiffness_n_per_m=5e3)  # pen 1 mm in
    d.run_ticks(20)
    force = d.client.component("twin").port("truth").read().value["contact_force_n"]
    assert force[0] > 1.0 and abs(force[2]) < force[0]  # the pen pushes the board along +x
    twin.PlaceBoard()  # back to the default, far away
    d.run_ticks(2)
    assert d.client.component("twin").port("truth").read().value["contact_force_n"] == [0.0, 0.0, 0.0]


def commanded_run(tmp_path, prefix: str) -> tuple[dict[str, list[bytes]], dict]:
    """Twin + commander in lockstep: TICKS ticks of commands, then 20 ticks without."""
    hosted = {"twin": ComponentPlan(TWIN, drivers={"world": {"kind": "pybullet", "seed": 7}},
                                    connections={"wheel_cmd": "commander/wheel_cmd",
                                                 "joint_cmd": "commander/joint_cmd"}),
              "commander": ComponentPlan(COMMANDER)}
    with deployment(tmp_path, prefix, hosted) as d:
        log = PortLog(d.client, TWIN_PORTS)
        d.run_ticks(TICKS)
        d["commander"].SetActive(active=False)
        d.run_ticks(20)
        time.sleep(0.2)  # the last samples are on their way to the test's subscribers
        log.close()
        return log.raw, d["twin"].GetTime()


@pytest.fixture(scope="module")
def two_commanded_runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("twin_runs")
    return commanded_run(folder, "twin_det_a"), commanded_run(folder, "twin_det_b")


def test_two_runs_with_the_same_seed_give_the_same_port_bytes(two_commanded_runs):
    (first, time_a), (second, time_b) = two_commanded_runs
    assert time_a["physics_steps"] == time_b["physics_steps"] == 5 * (TICKS + 20)
    assert [len(first[p]) for p in TWIN_PORTS] == [TICKS + 20, TICKS + 20, (TICKS + 20) // 2 + 1, TICKS + 20]  # F/T: t = 0, then 100 Hz
    assert first == second


def test_commands_move_the_robot_and_stop_50_ms_after_they_stop(two_commanded_runs):
    (raw, _), _ = two_commanded_runs
    encoders = [unpack_sample(b)[2] for b in raw["twin/wheel_encoders"]]
    right = np.array([e["right_rad"] for e in encoders])
    speed = np.diff(right) / TICK_S
    assert speed[TICKS - 20:TICKS].mean() == pytest.approx(2.0, rel=0.05)  # commanded 2 rad/s
    # the last command is written at tick TICKS-1, seen at tick TICKS: obeyed for 50 ms (10
    # ticks), replaced by zero from tick TICKS + 10 on: the wheel servo stops within that tick
    # (speed[i] is the rotation during tick i + 1)
    assert speed[TICKS + 8] > 1.5
    assert np.abs(speed[TICKS + 9:]).max() < 0.1  # one encoder count per tick: 0.063 rad/s


def test_realtime_mode_advances_with_the_wall_clock_and_obeys_commands(tmp_path):
    hosted = {"twin": ComponentPlan(TWIN, connections={"wheel_cmd": "tester/wheel_cmd"})}
    with deployment(tmp_path, "twin_rt", hosted, clock="realtime") as d:
        twin = d["twin"]
        t0, wall0 = twin.GetTime()["time_s"], time.monotonic()
        pub = d.client.session.declare_publisher(port_key(d.ns, "tester", "wheel_cmd"),
                                                 congestion_control=RELIABLE)
        encoders = d.client.component("twin").port("wheel_encoders")
        start = encoders.read().value["right_rad"]
        for seq in range(1, 51):
            pub.put(pack_sample(0.0, seq, {"right_rad_s": 3.0, "left_rad_s": 3.0}))
            time.sleep(0.01)
        pub.undeclare()
        turned = encoders.read().value["right_rad"] - start
        elapsed_sim, elapsed_wall = twin.GetTime()["time_s"] - t0, time.monotonic() - wall0
        assert 1.0 < turned < 3.0 * elapsed_wall
        assert elapsed_sim == pytest.approx(elapsed_wall, rel=0.2)
        time.sleep(0.1)  # commands stopped: the twin's watchdog zeroes them after 50 ms
        still = encoders.read().value["right_rad"]
        time.sleep(0.05)
        assert encoders.read().value["right_rad"] == pytest.approx(still, abs=1e-3)
