"""The supervisor on the real twin with the locomotion, arm and force components, one process
each, in lockstep: move above the board, approach, write a 10 cm stroke at f* = 5 N, lift; every
figure measured on the twin's ground-truth port (issue 8)."""

import os
import signal
import threading
import time

import numpy as np
import pytest

import genomz
from codels.control.model import NOMINAL_WRITING_Q_ARM
from codels.supervisor.schemes import Board, pen_facing_board
from codels.supervisor.trajectories import distance_to_polyline
from genomz.process import ComponentPlan
from tests.h2bis_support import ARM, FORCE, LOCOMOTION, TICK_S, TWIN, PortLog, deployment, wait_for

SUPERVISOR = "components/supervisor.py"
F_STAR = 5.0
BOARD_CENTER = [1.03, 0.0, 1.2]  # 3 cm ahead of the pen at the nominal writing pose
BOARD = Board(np.array(BOARD_CENTER), np.array([-1.0, 0.0, 0.0]))


def run_to_end(d, rq, max_s: float, chunk_ticks: int = 20):
    """Step the lockstep world until the activity ``rq`` ends; its outputs (or its exception)."""
    for _ in range(int(max_s / (chunk_ticks * TICK_S))):
        d.run_ticks(chunk_ticks)
        if rq.poll()["status"] in ("done", "error"):
            return rq.wait(timeout=5)
    raise AssertionError(f"{rq.service} still running after {max_s} s of simulated time\n{d.log_text()}")


def truth_since(log: PortLog, t0_s: float) -> list[dict]:
    return [v for t, _, v in log.samples("twin/truth") if t >= t0_s]


def normal_force_n(truth: dict) -> float:
    """The true force of the pen on the board along the inward normal, N."""
    return float(np.array(truth["contact_force_n"]) @ -BOARD.normal)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """The whole scenario once; each test checks one phase's figures."""
    world = {"seed": 8, "initial_arm_q_rad": NOMINAL_WRITING_Q_ARM.tolist(),
             "board": {"surface_center_m": BOARD_CENTER, "stiffness_n_per_m": 1e4}}
    hosted = {"twin": ComponentPlan(TWIN, drivers={"world": world}), "locomotion": ComponentPlan(LOCOMOTION),
              "arm": ComponentPlan(ARM), "force": ComponentPlan(FORCE),
              "supervisor": ComponentPlan(SUPERVISOR, params={"board_point_m": BOARD_CENTER})}
    with deployment(tmp_path_factory.mktemp("supervisor"), "supervisor_twin", hosted) as d:
        log = PortLog(d.client, ["twin/truth", "supervisor/telemetry", "supervisor/speed_cmd"])
        try:
            d.run_ticks(20)
            run_to_end(d, d["force"].Calibrate(duration_s=0.5, wait=False), 2.0)
            figures = {}
            above = pen_facing_board(BOARD, [0.05, 0.05], 0.02)
            t0 = d.sim_time_s()
            figures["move"] = run_to_end(d, d["supervisor"].MoveTo(
                position_m=above[:3, 3].tolist(), orientation_xyzw=_quaternion(above), wait=False), 10.0)
            figures["move_truth_error_m"] = float(np.linalg.norm(
                np.array(truth_since(log, t0)[-1]["pen_position"]) - above[:3, 3]))
            for speed in (0.02, 0.01):
                t0 = d.sim_time_s()
                figures["contact"] = run_to_end(d, d["supervisor"].Approach(speed_mps=speed, wait=False), 5.0)
                d.run_ticks(10)  # what the commands in flight still do
                figures[f"impact_peak_n_at_{speed}"] = max(normal_force_n(v) for v in truth_since(log, t0))
                if speed == 0.02:
                    figures["fast_contact"] = figures["contact"]
                    run_to_end(d, d["supervisor"].Lift(distance_m=0.01, wait=False), 3.0)
            board = Board(np.array(d["supervisor"].GetBoard()["board_point_m"]), BOARD.normal)
            here = board.coordinates(np.array(figures["contact"]["contact_position_m"]))
            stroke = np.array([here, here + [-0.10, 0.0]])
            t0 = d.sim_time_s()
            figures["track"] = run_to_end(d, d["supervisor"].Track(path_m=stroke.tolist(), force_n=F_STAR,
                                                                   wait=False), 10.0)
            during = truth_since(log, t0)
            normal_n = np.array([normal_force_n(v) for v in during])
            settled = np.array([v["stamp_s"] for v in during]) > t0 + 0.5
            figures["truth_force_rms_error_n"] = float(np.sqrt(np.mean((normal_n - F_STAR) ** 2)))
            figures["truth_settled_force_rms_error_n"] = float(np.sqrt(np.mean((normal_n[settled] - F_STAR) ** 2)))
            path = [distance_to_polyline(board.coordinates(np.array(v["pen_position"])), stroke) for v in during]
            figures["truth_path_error_rms_m"] = float(np.sqrt(np.mean(np.square(path))))
            figures["truth_path_error_max_m"] = float(np.max(path))
            base = np.array([v["base"] for v in during])
            figures["base_motion_m"] = float(np.linalg.norm(base[-1, :2] - base[0, :2]))
            figures["lift"] = run_to_end(d, d["supervisor"].Lift(distance_m=0.02, wait=False), 5.0)
            d.run_ticks(10)
            figures["lift_truth_force_n"] = float(np.linalg.norm(truth_since(log, 0.0)[-1]["contact_force_n"]))
            figures["last_speed_cmd"] = log.samples("supervisor/speed_cmd")[-1][2]
            yield d, figures
        finally:
            log.close()


def _quaternion(pose) -> list[float]:
    from codels.supervisor.schemes import pose_vector

    return pose_vector(pose)[3:]


def test_move_to_reaches_its_pose_within_2_mm(session):
    _, f = session
    print(f"MoveTo: error {f['move']['error_m'] * 1e3:.2f} mm (odometry), {f['move_truth_error_m'] * 1e3:.2f} mm "
          f"(truth), {f['move']['duration_s']:.2f} s")
    assert f["move"]["error_m"] < 2e-3 and f["move_truth_error_m"] < 2e-3


def test_approach_stops_on_contact_with_a_bounded_peak(session):
    """The true peak is about c v + ke v T: the board's damping (50 N s/m) times the contact
    speed, plus its stiffness times the distance travelled while the contact goes through the
    sensor pipeline (F/T sampling, force, supervisor, arm, twin: a lockstep tick each, T = 20 ms).
    At 2 cm/s that is 1 N + 4 N, 1.1 f*; at 1 cm/s 0.6 f*."""
    _, f = session
    fast, slow = f["impact_peak_n_at_0.02"], f["impact_peak_n_at_0.01"]
    c = f["fast_contact"]
    print(f"Approach: at 2 cm/s contact at {c['contact_speed_mps'] * 1e3:.1f} mm/s, detected at "
          f"{c['contact_force_n']:.2f} N, true peak {fast:.2f} N = {fast / F_STAR:.2f} f*; "
          f"at 1 cm/s peak {slow:.2f} N = {slow / F_STAR:.2f} f*")
    assert c["contact_speed_mps"] == pytest.approx(0.02, rel=0.25)  # the last period: contact already slows it
    assert fast < 1.5 * F_STAR and slow < fast


def test_track_writes_the_stroke_at_f_star(session):
    _, f = session
    t = f["track"]
    print(f"Track: force RMS error {f['truth_force_rms_error_n']:.3f} N (settled {f['truth_settled_force_rms_error_n']:.3f} N; "
          f"supervisor's own {t['force_rms_error_n']:.3f} N), path error RMS {f['truth_path_error_rms_m'] * 1e3:.3f} mm "
          f"max {f['truth_path_error_max_m'] * 1e3:.3f} mm, base moved {f['base_motion_m'] * 1e3:.2f} mm, "
          f"{t['length_m'] * 100:.1f} cm in {t['duration_s']:.2f} s")
    assert f["truth_force_rms_error_n"] < 0.5
    assert f["truth_path_error_rms_m"] < 2e-3
    assert f["base_motion_m"] < 3e-3


def test_lift_leaves_the_board_and_everything_ends_at_rest(session):
    _, f = session
    assert f["lift"]["force_n"] < 0.5 and f["lift_truth_force_n"] == 0.0
    assert f["last_speed_cmd"]["v_mps"] == 0.0 and f["last_speed_cmd"]["omega_radps"] == 0.0


def test_bad_input_on_the_twin_is_refused_without_motion(session):
    d, _ = session
    before = d.client.component("twin").port("truth").read().value["base"]
    with pytest.raises(genomz.BadInput):
        d["supervisor"].MoveTo(position_m=[1.0, 0.0])
    d.run_ticks(20)
    after = d.client.component("twin").port("truth").read().value["base"]
    np.testing.assert_allclose(after, before, atol=1e-5)


class ArrivalLog:
    """Samples of remote out ports with their arrival time on this process's monotonic clock:
    in realtime, each process's genomz clock has its own origin, so stamps do not compare."""

    def __init__(self, client: genomz.Client, ports: list[str]):
        from genomz.transport import port_key, unpack_sample

        self._unpack = unpack_sample
        self._lock = threading.Lock()
        self.got: dict[str, list[tuple[float, dict]]] = {p: [] for p in ports}
        self._subs = [client.session.declare_subscriber(port_key(client.ns, *p.split("/")), self._on(p))
                      for p in ports]

    def _on(self, name: str):
        def on_sample(sample) -> None:
            value = self._unpack(sample.payload.to_bytes())[2]
            with self._lock:
                self.got[name].append((time.monotonic(), value))
        return on_sample

    def samples(self, name: str) -> list[tuple[float, dict]]:
        with self._lock:
            return list(self.got[name])

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


def speeds_after(samples: list[tuple[float, dict]], key: str, t0: float) -> list[tuple[float, float]]:
    """(arrival, speed m/s) of a truth position field from consecutive samples after ``t0``."""
    out = []
    for (_, a), (t_b, b) in zip(samples, samples[1:]):
        if t_b >= t0:
            step_s = b["stamp_s"] - a["stamp_s"]
            if step_s > 0:
                out.append((t_b, float(np.linalg.norm(np.subtract(b[key][:2 if key == "base" else 3],
                                                                   a[key][:2 if key == "base" else 3]))) / step_s))
    return out


def start_once_sensing(proxy: genomz.ComponentProxy, service: str, timeout_s: float = 10.0,
                       **inputs) -> genomz.Request:
    """Start an activity of a realtime supervisor, again while it throws ``no_data`` or
    ``stale_data``: right after start-up its first sensor samples may still be on their way."""
    end = time.monotonic() + timeout_s
    while True:
        request = getattr(proxy, service)(**inputs, wait=False)
        try:
            request.wait(timeout=0.3)
        except TimeoutError:
            return request  # running
        except genomz.RemoteError as e:
            if e.name not in ("supervisor::no_data", "supervisor::stale_data") or time.monotonic() > end:
                raise
            time.sleep(0.1)
            continue
        return request


def test_sigkill_of_the_supervisor_while_moving_stops_wheels_and_joints(tmp_path):
    """Realtime (a dead participant would stall lockstep): locomotion and arm halt their
    actuators once the killed supervisor's liveliness token is gone (before their 50 ms
    watchdogs would); measured on the truth."""
    world = {"seed": 9, "initial_arm_q_rad": NOMINAL_WRITING_Q_ARM.tolist()}
    hosted = {"twin": ComponentPlan(TWIN, drivers={"world": world}), "locomotion": ComponentPlan(LOCOMOTION),
              "arm": ComponentPlan(ARM), "supervisor": ComponentPlan(SUPERVISOR),
              "force": ComponentPlan(FORCE)}
    with deployment(tmp_path, "supervisor_kill", hosted, clock="realtime") as d:
        log = ArrivalLog(d.client, ["twin/truth", "supervisor/speed_cmd", "locomotion/wheel_cmd", "arm/joint_cmd"])
        try:
            assert wait_for(lambda: len(log.samples("twin/truth")) > 10, 10.0)
            pen = np.array(log.samples("twin/truth")[-1][1]["pen_position"])
            move = start_once_sensing(d["supervisor"], "MoveTo", position_m=(pen + [0.4, 0.2, -0.1]).tolist())
            moving = lambda: any(v > 0.02 for _, v in speeds_after(log.samples("twin/truth"), "base", 0.0)[-3:])
            assert wait_for(moving, 30.0), f"MoveTo {move.poll()}\n{d.log_text()}"
            time.sleep(0.5)
            os.kill(d.procs["supervisor"].pid, signal.SIGKILL)
            d.procs["supervisor"].wait(5)
            time.sleep(2.0)  # the watchdogs act after 50 ms; give a busy machine time to deliver what followed
            last_cmd = log.samples("supervisor/speed_cmd")[-1][0]
            halts = {}  # first command under a fifth of its last value before the kill
            for port, key in (("locomotion/wheel_cmd", ("right_rad_s", "left_rad_s")), ("arm/joint_cmd", ("speeds_rad_s",))):
                size = [(t, np.abs(np.hstack([v[k] for k in key])).max()) for t, v in log.samples(port)]
                before = [m for t, m in size if t <= last_cmd][-1]
                halts[port] = min((t for t, m in size if t > last_cmd and m < 0.2 * before), default=np.inf) - last_cmd
            truth = log.samples("twin/truth")
            slowed = {}  # truth speed under a fifth of its speed at the last command
            for key in ("base", "pen_position"):
                speeds = speeds_after(truth, key, last_cmd - 0.05)
                before = max(v for t, v in speeds if t <= last_cmd)
                slowed[key] = max(t for t, v in speeds if v > 0.2 * before) - last_cmd
            creep_s = max(t for t, v in speeds_after(truth, "pen_position", last_cmd) if v > 0.002) - last_cmd
            print(f"SIGKILL: wheels halted {halts['locomotion/wheel_cmd'] * 1e3:.0f} ms and joints "
                  f"{halts['arm/joint_cmd'] * 1e3:.0f} ms after the last command arrived; truth: base slowed "
                  f"{slowed['base'] * 1e3:.0f} ms, pen {slowed['pen_position'] * 1e3:.0f} ms after it (the arm's "
                  f"hold loop then creeps the pen over 2 mm/s until {creep_s * 1e3:.0f} ms)")
            # behaviour, not timing (the figures are printed): without the liveliness halt and the
            # watchdogs the commands never halt and the robot never slows within the 2 s watched,
            # so the bound is half that window. Measured on a quiet machine: halts 15-25 ms, slowed
            # 35-51 ms; both cores loaded: 36-48 and 61-65 ms, and in CI once 301 ms (a starved
            # process: arrival times here are wall clock). The watchdogs alone: halts 50 ms and a
            # loop. test_commander_lost.py shows the liveliness halt without timing.
            assert all(h <= 1.0 for h in halts.values()), halts
            assert slowed["base"] <= 1.0 and slowed["pen_position"] <= 1.0, slowed
        finally:
            log.close()
