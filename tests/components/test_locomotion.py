"""The locomotion component against the real twin, in lockstep, each in its own process."""

import math
import threading

import numpy as np
import pytest

import genomz
from genomz.process import ComponentPlan
from tests.h2bis_support import LOCOMOTION, TICK_S, TWIN, PortLog, deployment

PILOT = "tests/fixtures/components/pilot.py"


@pytest.fixture(scope="module")
def platform(tmp_path_factory):
    hosted = {"twin": ComponentPlan(TWIN, drivers={"world": {"seed": 11}}),
              "locomotion": ComponentPlan(LOCOMOTION, connections={"speed_cmd": "pilot/speed_cmd"}),
              "pilot": ComponentPlan(PILOT)}
    with deployment(tmp_path_factory.mktemp("locomotion"), "locomotion", hosted) as d:
        log = PortLog(d.client, ["twin/truth", "locomotion/wheel_cmd", "pilot/speed_cmd"])
        d.run_ticks(2)
        yield d, log
        log.close()


def latest(d, comp: str, port: str) -> dict:
    return d.client.component(comp).port(port).read().value


def test_drive_moves_the_robot_and_odometry_tracks_ground_truth(platform):
    d, _ = platform
    start = np.array(latest(d, "twin", "truth")["base"])
    d["locomotion"].SetOdometry(x_m=start[0], y_m=start[1], theta_rad=start[2])
    rq = d["locomotion"].Drive(v_mps=0.4, omega_radps=0.3, duration_s=3.0, wait=False)
    d.run_ticks(int(3.0 / TICK_S) + 120)  # 3 s, then 0.4 s of braking at 1 m/s^2
    end = rq.wait(timeout=5)
    truth = np.array(latest(d, "twin", "truth")["base"])
    odometry = latest(d, "locomotion", "odometry")
    # an arc of radius v / omega through 0.9 rad
    chord = 2 * (0.4 / 0.3) * math.sin(0.9 / 2)
    assert np.hypot(*(truth[:2] - start[:2])) == pytest.approx(chord, rel=0.02)
    assert truth[2] - start[2] == pytest.approx(0.9, abs=0.02)
    error_m = np.hypot(odometry["x_m"] - truth[0], odometry["y_m"] - truth[1])
    print(f"odometry error after a 1.2 m arc: {error_m * 1e3:.1f} mm, "
          f"{abs(odometry['theta_rad'] - truth[2]) * 1e3:.2f} mrad")
    # the twin's wheels creep sideways when the platform turns (about 7 mm per rad, a PyBullet
    # contact effect that no odometry sees): 2 % of the 1.2 m path
    assert error_m < 0.024 and abs(odometry["theta_rad"] - truth[2]) < 0.01
    assert np.hypot(end["x_m"] - odometry["x_m"], end["y_m"] - odometry["y_m"]) < 1e-3
    assert abs(odometry["v_mps"]) < 1e-3 and abs(odometry["omega_radps"]) < 1e-3


def test_speed_commands_move_the_robot_and_the_watchdog_stops_it_50_ms_after_they_stop(platform):
    d, log = platform
    d["pilot"].Command(v_mps=0.3, omega_radps=0.0, dq_radps=[0.0] * 6, sending=True)
    d.run_ticks(200)
    assert latest(d, "locomotion", "odometry")["v_mps"] == pytest.approx(0.3, abs=0.01)
    d["pilot"].Command(v_mps=0.3, omega_radps=0.0, dq_radps=[0.0] * 6, sending=False)
    d.run_ticks(60)
    last_cmd_s = log.samples("pilot/speed_cmd")[-1][0]
    halt_s = min(t for t, _, v in log.samples("locomotion/wheel_cmd")
                 if t > last_cmd_s and v == {"right_rad_s": 0.0, "left_rad_s": 0.0})
    truth = [(t, np.array(v["base"][:2])) for t, _, v in log.samples("twin/truth") if t >= last_cmd_s]
    speeds = [(b_t, np.hypot(*(b - a)) / TICK_S) for (_, a), (b_t, b) in zip(truth, truth[1:])]
    braking_s = min(t for t, v in speeds if v < 0.29) - last_cmd_s
    stopped_s = max(t for t, v in speeds if v > 0.005) - last_cmd_s
    print(f"watchdog: halt commanded {(halt_s - last_cmd_s) * 1e3:.0f} ms after the last speed command "
          f"(written at tick k, seen at k + 1), braking from {braking_s * 1e3:.0f} ms, "
          f"base still from {stopped_s * 1e3:.0f} ms")
    assert halt_s - last_cmd_s == pytest.approx(0.055, abs=1e-9)  # 50 ms after it arrived
    assert braking_s <= 0.075 and stopped_s <= 0.16  # 0.3 m/s, the servos' torque limit: ~5 m/s^2
    assert max(v for t, v in speeds if t > last_cmd_s + 0.2) < 0.002


def test_bad_speeds_are_refused_and_nothing_moves(platform):
    d, _ = platform
    before = latest(d, "twin", "truth")["base"]
    with pytest.raises(genomz.RemoteError) as e:
        _drive_and_run(d, v_mps=5.0, duration_s=1.0)
    assert e.value.name == "locomotion::out_of_limits" and e.value.detail["max_v_mps"] == 1.0
    with pytest.raises(genomz.BadInput):
        d["locomotion"].Drive(v_mps=0.1, duration_s=-1.0)
    d.run_ticks(20)
    assert np.allclose(latest(d, "twin", "truth")["base"], before, atol=1e-4)


def _drive_and_run(d, **inputs):
    rq = d["locomotion"].Drive(**inputs, wait=False)
    d.run_ticks(2)
    return rq.wait(timeout=5)


def test_stop_interrupts_drive_and_holds_the_wheels(platform):
    d, _ = platform
    rq = d["locomotion"].Drive(v_mps=0.3, duration_s=5.0, wait=False)
    d.run_ticks(100)
    stopping = threading.Thread(target=d["locomotion"].Stop)  # returns once Drive ended: ticks needed
    stopping.start()
    for _ in range(400):  # tick until Stop returned, however late its request arrives on a busy machine
        d.run_ticks(1)
        if not stopping.is_alive():
            break
    stopping.join(5)
    with pytest.raises(genomz.Interrupted):
        rq.wait(timeout=5)
    d.run_ticks(40)  # 200 ms: braking from 0.3 m/s takes about 110 ms
    before = np.array(latest(d, "twin", "truth")["base"])
    d.run_ticks(40)
    assert np.allclose(latest(d, "twin", "truth")["base"], before, atol=1e-4)
    assert d["locomotion"].GetLimits() == {"max_v_mps": 1.0, "max_omega_radps": 2.0, "max_wheel_rad_s": 15.0,
                                           "max_accel_mps2": 1.0, "max_alpha_radps2": 2.0, "watchdog_s": 0.05}
