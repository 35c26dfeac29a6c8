"""The supervisor hosted (ports, services, exceptions, safe state), in lockstep with a kinematic
plant standing in for locomotion, arm and force (tests/fixtures/components/kinematic_plant.py)."""

import time

import numpy as np
import pytest

import genomz
from components.supervisor import component as supervisor
from genomz.runtime.host import ComponentHost
from genomz.runtime.lockstep import ClockMaster
from tests.fixtures.components.kinematic_plant import component as plant
from tests.support import unique_ns

PLANT_PORTS = {"odometry": "plant", "joint_state": "plant", "wrench": "plant"}
BOARD_X_M = 1.03  # 3 cm ahead of the pen at the nominal pose
NORMAL = [-1.0, 0.0, 0.0]


class Deployment:
    """Plant and supervisor hosted in this process, one clock master at 200 Hz."""

    def __init__(self, with_plant: bool = True):
        self.ns = unique_ns("supervisor")
        self.hosts = []
        if with_plant:
            self.hosts.append(ComponentHost(plant, ns=self.ns, clock="lockstep",
                                            params={"board_point_m": [BOARD_X_M, 0.0, 1.2]},
                                            connections={"speed_cmd": "supervisor",
                                                         "joint_speed_cmd": "supervisor"}).start())
        self.hosts.append(ComponentHost(supervisor, ns=self.ns, clock="lockstep",
                                        connections=PLANT_PORTS if with_plant else {}).start())
        self.client = genomz.connect(ns=self.ns)
        self.master = ClockMaster(self.client.session, self.ns, [h.component.name for h in self.hosts],
                                  rate_hz=200).start()
        self.sup = self.client.component("supervisor", timeout=10)
        assert self.master.wait_tick(5, timeout_s=20)

    def port(self, comp: str, name: str):
        return self.client.component(comp).port(name).read()

    def close(self) -> None:
        self.master.stop()
        for h in reversed(self.hosts):
            h.shutdown()
        self.client.close()


@pytest.fixture
def deployment():
    d = Deployment()
    try:
        yield d
    finally:
        d.close()


def activity(d: Deployment, service: str, timeout_s: float = 60.0, **inputs):
    """Run an activity of the supervisor to its end: its outputs (or its exception raised)."""
    return d.sup.call(service, wait=False, **inputs).wait(timeout_s)


def assert_at_rest(d: Deployment) -> None:
    speed, joints = d.port("supervisor", "speed_cmd"), d.port("supervisor", "joint_speed_cmd")
    assert speed.value["v_mps"] == 0.0 and speed.value["omega_radps"] == 0.0
    assert joints.value["dq_radps"] == [0.0] * 6


def pen_position(d: Deployment) -> np.ndarray:
    return np.array(d.port("supervisor", "telemetry").value["xi"][:3])


def test_move_to_reaches_its_pose_and_ends_at_rest(deployment):
    d = deployment
    start = pen_position(d)
    goal = start + [-0.05, 0.08, -0.05]
    out = activity(d, "MoveTo", position_m=goal.tolist())
    assert out["error_m"] < 2e-3
    np.testing.assert_allclose(out["position_m"], goal, atol=2e-3)
    assert_at_rest(d)
    telemetry = d.port("supervisor", "telemetry").value
    assert telemetry["scheme"] == "idle" and telemetry["manipulability"] > 0


def test_approach_track_lift_on_the_spring_board(deployment):
    d = deployment
    contact = activity(d, "Approach", speed_mps=0.02)
    assert contact["contact_force_n"] >= 1.0
    assert contact["contact_position_m"][0] == pytest.approx(BOARD_X_M, abs=5e-4)
    assert contact["contact_speed_mps"] == pytest.approx(0.02, rel=0.1)
    board = d.sup.GetBoard()
    assert board["board_point_m"][0] == pytest.approx(contact["contact_position_m"][0])  # updated at contact
    assert_at_rest(d)
    here = contact["contact_position_m"]  # board coordinates: a = y, b = z - 1.2 on this board
    stroke = [[here[1], here[2] - 1.2], [here[1] - 0.05, here[2] - 1.2]]
    d.sup.SetBoard(board_point_m=[BOARD_X_M, 0.0, 1.2], board_normal=NORMAL)  # the true plane
    written = activity(d, "Track", path_m=stroke, force_n=5.0)
    assert written["path_error_rms_m"] < 5e-4 and written["peak_force_n"] < 7.5
    assert written["force_rms_error_n"] < 0.5
    assert d.port("supervisor", "telemetry").value["f"][0] == pytest.approx(5.0, abs=0.2)
    lifted = activity(d, "Lift", distance_m=0.02)
    assert lifted["force_n"] == 0.0
    assert_at_rest(d)


def test_bad_input_is_a_typed_error_and_moves_nothing(deployment):
    d = deployment
    before = d.port("plant", "joint_state").value["q_rad"]
    with pytest.raises(genomz.BadInput) as e:
        d.sup.Track(path_m=[[0.0, 0.0, 0.0]])
    assert e.value.detail["field"].startswith("path_m")
    with pytest.raises(genomz.BadInput):
        d.sup.Approach(speed_mps=-0.02)
    with pytest.raises(genomz.RemoteError) as e:
        activity(d, "Track", path_m=[[0.5, 0.5]])  # 50 cm from the pen: off the path
    assert e.value.name == "supervisor::off_path"
    with pytest.raises(genomz.RemoteError) as e:
        d.sup.SetBoard(board_point_m=[1, 0, 1], board_normal=[0, 0, 1])
    assert e.value.name == "supervisor::bad_board"
    assert d.sup.GetBoard()["board_normal"] == [-1.0, 0.0, 0.0]
    assert_at_rest(d)  # the refused Track commanded rest, and nothing else was ever commanded
    assert d.port("supervisor", "speed_cmd").seq == 1
    np.testing.assert_allclose(d.port("plant", "joint_state").value["q_rad"], before)


def test_stop_interrupts_a_move_into_the_safe_state(deployment):
    d = deployment
    rq = d.sup.MoveTo(position_m=(pen_position(d) + [0.3, 0.0, -0.2]).tolist(), wait=False)
    deadline = time.monotonic() + 20
    while d.port("supervisor", "telemetry").value["scheme"] != "move_to":
        assert time.monotonic() < deadline
        time.sleep(0.02)
    d.sup.Stop()
    with pytest.raises(genomz.Interrupted):
        rq.wait(10)
    assert_at_rest(d)
    assert d.sup.GetScheme()["scheme"] == "idle"


def test_a_scheme_that_throws_ends_at_rest(deployment):
    d = deployment
    with pytest.raises(genomz.RemoteError) as e:
        activity(d, "Approach", max_distance_m=0.01)  # the board is 3 cm away
    assert e.value.name == "supervisor::no_contact"
    assert_at_rest(d)


def test_without_sensors_a_scheme_throws_no_data():
    d = Deployment(with_plant=False)
    try:
        with pytest.raises(genomz.RemoteError) as e:
            activity(d, "MoveTo", position_m=[1.0, 0.0, 1.2])
        assert e.value.name == "supervisor::no_data" and e.value.detail == {"port": "odometry"}
        assert_at_rest(d)
    finally:
        d.close()
