"""The bridge driver against the board emulator, over real UDP sockets on 127.0.0.1."""

import heapq
import itertools
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np
import pytest

from h2bis.drivers.arm import ArmDriver
from codels.drivers.bridge import (BoardRejected, BoardSilent, BridgeConfig, BridgeDriver,
                                    BridgeFault, FrameCorrupt, FrameDuplicated, FrameLate,
                                    FrameLost)
from h2bis.drivers.bridge_protocol import MsgId, Status
from h2bis.drivers.force_sensor import ForceSensorDriver
from h2bis.drivers.platform import PlatformDriver
from sim.board_emulator import BoardEmulator, BoardLimits, FaultConfig, KinematicBoardModel

CALLS = 200
GENEROUS_TIMEOUT_S = 0.5  # for tests where a timeout would be a spurious failure


@pytest.fixture
def make_link():
    """make_link(faults, model, **BridgeConfig fields) -> (running emulator, driver); both closed after."""
    opened = []

    def make(faults=FaultConfig(), model=None, **config):
        board = BoardEmulator(model=model, faults=faults).start()
        opened.append(board)
        driver = BridgeDriver(BridgeConfig(board_port=board.address[1], **config))
        opened.append(driver)
        return board, driver

    yield make
    for resource in reversed(opened):
        resource.close() if isinstance(resource, BridgeDriver) else resource.stop()


def attempt(call: Callable[[], object]) -> object:
    """The call's result, or the BridgeFault it raised."""
    try:
        return call()
    except BridgeFault as fault:
        return fault


def faults_in(outcomes: list[object]) -> list[BridgeFault]:
    return [outcome for outcome in outcomes if isinstance(outcome, BridgeFault)]


def board_log(board: BoardEmulator, driver: BridgeDriver) -> list:
    """The requests the board received, once it has received all that the driver sent."""
    deadline = time.monotonic() + 2.0
    while len(board.requests) < driver.stats.requests and time.monotonic() < deadline:
        time.sleep(0.001)
    with board.lock:
        return list(board.requests)


def zero_command_pairs(requests: list) -> int:
    """How many times the wheels then the joints were commanded to zero, back to back."""
    def is_zero(frame, msg_id):
        return frame.msg_id == msg_id and not any(frame.payload)
    return sum(is_zero(a, MsgId.SET_WHEEL_SPEEDS) and is_zero(b, MsgId.SET_JOINT_SPEEDS)
               for a, b in zip(requests, requests[1:]))


RECOVERY_CALLS = 200


def recover(board: BoardEmulator, driver: BridgeDriver) -> list[object]:
    """Stop injecting faults, let stragglers arrive, and call until a call succeeds (a board
    that never answers again fails the test rather than hanging it)."""
    board.fault_config = FaultConfig()
    time.sleep(0.05)
    outcomes = [attempt(driver.heartbeat)]
    while isinstance(outcomes[-1], BridgeFault):
        assert len(outcomes) < RECOVERY_CALLS, f"no answer after {len(outcomes)} calls: {outcomes[-3:]}"
        outcomes.append(attempt(driver.heartbeat))
    return outcomes


def assert_stamps_strictly_increase(readings: list) -> None:
    stamps = [reading.stamp_s for reading in readings]
    assert all(later > earlier for earlier, later in zip(stamps, stamps[1:]))


def test_the_driver_satisfies_the_three_driver_protocols(make_link):
    _, driver = make_link()
    assert isinstance(driver, PlatformDriver)
    assert isinstance(driver, ArmDriver)
    assert isinstance(driver, ForceSensorDriver)


def test_command_measure_loop_integrates_the_commanded_speeds(make_link):
    model = KinematicBoardModel(limits=BoardLimits(watchdog_s=10.0))
    board, driver = make_link(model=model, reply_timeout_s=GENEROUS_TIMEOUT_S)
    wheel_speeds, joint_speeds = np.array([1.0, -0.5]), np.array([0.1, -0.2, 0.3, -0.4, 0.5, -0.6])
    readings = []
    for _ in range(30):
        driver.set_wheel_speeds(*wheel_speeds)
        driver.set_joint_speeds(joint_speeds)
        readings.append((driver.read_wheel_angles(), driver.read_joint_angles()))
        time.sleep(0.002)
    (wheels0, joints0), (wheels1, joints1) = readings[0], readings[-1]
    wheel_dt_s, joint_dt_s = wheels1.stamp_s - wheels0.stamp_s, joints1.stamp_s - joints0.stamp_s
    assert wheel_dt_s > 0.05 and joint_dt_s > 0.05
    measured_wheel_speeds = (np.array([wheels1.right_rad, wheels1.left_rad])
                             - [wheels0.right_rad, wheels0.left_rad]) / wheel_dt_s
    measured_joint_speeds = (np.array(joints1.angles_rad) - joints0.angles_rad) / joint_dt_s
    np.testing.assert_allclose(measured_wheel_speeds, wheel_speeds, rtol=1e-3)
    np.testing.assert_allclose(measured_joint_speeds, joint_speeds, rtol=1e-3)
    assert driver.stats.lost == driver.stats.corrupt == 0
    assert driver.stats.replies == driver.stats.requests == 120


def test_wrench_reading_is_the_board_sample_with_its_100hz_stamp(make_link):
    wrench = (1.0, -2.0, 3.5, 0.1, -0.2, 0.3)
    _, driver = make_link(model=KinematicBoardModel(wrench=wrench), reply_timeout_s=GENEROUS_TIMEOUT_S)
    time.sleep(0.02)
    sample = driver.read_wrench()
    assert sample.force_n + sample.torque_nm == wrench
    assert sample.stamp_s > 0 and round(sample.stamp_s * 100) == pytest.approx(sample.stamp_s * 100)


def test_speeds_beyond_the_limit_are_clamped_and_flagged(make_link):
    board, driver = make_link(reply_timeout_s=GENEROUS_TIMEOUT_S)
    driver.set_wheel_speeds(100.0, -3.0)
    assert driver.board_status & Status.SATURATED
    with board.lock:
        np.testing.assert_array_equal(board.model.wheel_speeds_rad_s, [10.0, -3.0])
    driver.set_wheel_speeds(1.0, 1.0)
    assert not driver.board_status & Status.SATURATED


def test_a_non_finite_command_is_rejected_and_zero_commanded(make_link):
    board, driver = make_link(reply_timeout_s=GENEROUS_TIMEOUT_S)
    driver.set_wheel_speeds(1.0, 1.0)
    with pytest.raises(BoardRejected, match="BAD_VALUE"):
        driver.set_wheel_speeds(float("nan"), 0.0)
    assert zero_command_pairs(board_log(board, driver)) == 1
    with board.lock:
        np.testing.assert_array_equal(board.model.wheel_speeds_rad_s, [0.0, 0.0])


def test_the_board_watchdog_stops_uncommanded_wheels(make_link):
    board, driver = make_link(reply_timeout_s=GENEROUS_TIMEOUT_S)
    driver.set_wheel_speeds(2.0, 2.0)
    time.sleep(BoardLimits().watchdog_s * 2)
    assert driver.heartbeat() & Status.WATCHDOG_TRIPPED
    first = driver.read_wheel_angles()
    time.sleep(0.02)
    second = driver.read_wheel_angles()
    assert second.stamp_s > first.stamp_s and second.right_rad == first.right_rad
    assert 0 < first.right_rad <= 2.0 * (BoardLimits().watchdog_s + 1e-6)


def test_lost_replies_raise_frame_lost_and_command_zero(make_link):
    board, driver = make_link(FaultConfig(loss_rate=0.1, seed=7), reply_timeout_s=0.05,
                              silence_timeout_s=10.0)
    outcomes = [attempt(driver.read_wheel_angles) for _ in range(CALLS)]
    faults = faults_in(outcomes)
    requests = board_log(board, driver)
    awaited = {request.seq for request in requests if request.msg_id == MsgId.READ_WHEELS}
    lost_awaited = [ack for ack, kind in board.fault_log if kind == "lost" and ack in awaited]
    assert {type(fault) for fault in faults} == {FrameLost}
    assert len(faults) == len(lost_awaited) == driver.stats.lost
    assert 0.05 * CALLS < len(faults) < 0.16 * CALLS
    assert zero_command_pairs(requests) == len(faults)
    assert_stamps_strictly_increase([o for o in outcomes if not isinstance(o, BridgeFault)])


def test_corrupt_replies_raise_frame_corrupt_and_are_never_used(make_link):
    wrench = (0.5, 1.5, -9.81, 0.01, 0.02, 0.03)
    board, driver = make_link(FaultConfig(corruption_rate=0.1, seed=11),
                              KinematicBoardModel(wrench=wrench), reply_timeout_s=GENEROUS_TIMEOUT_S)
    outcomes = [attempt(driver.read_wrench) for _ in range(CALLS)]
    outcomes += recover(board, driver)
    faults = faults_in(outcomes)
    samples = [o for o in outcomes[:CALLS] if not isinstance(o, BridgeFault)]
    assert {type(fault) for fault in faults} == {FrameCorrupt}
    assert all(sample.force_n + sample.torque_nm == wrench for sample in samples)
    corrupted = sum(kind == "corrupted" for _, kind in board.fault_log)
    assert 0.05 * CALLS < corrupted == driver.stats.corrupt
    assert zero_command_pairs(board_log(board, driver)) == len(faults)


def test_duplicated_replies_raise_frame_duplicated_and_are_used_once(make_link):
    board, driver = make_link(FaultConfig(duplication_rate=0.1, seed=5),
                              reply_timeout_s=GENEROUS_TIMEOUT_S)
    outcomes = [attempt(driver.read_wheel_angles) for _ in range(CALLS)]
    outcomes += recover(board, driver)
    faults = faults_in(outcomes)
    assert {type(fault) for fault in faults} == {FrameDuplicated}
    duplicated = sum(kind == "duplicated" for _, kind in board.fault_log)
    assert 0.05 * CALLS < duplicated == driver.stats.duplicated
    assert zero_command_pairs(board_log(board, driver)) == len(faults)
    assert_stamps_strictly_increase([o for o in outcomes[:CALLS] if not isinstance(o, BridgeFault)])


def test_late_replies_raise_lost_then_late_and_are_never_used(make_link):
    board, driver = make_link(FaultConfig(delay_rate=0.1, delay_s=0.03, seed=3),
                              reply_timeout_s=0.01, silence_timeout_s=10.0)
    outcomes = [attempt(driver.read_wheel_angles) for _ in range(CALLS // 2)]
    outcomes += recover(board, driver)
    faults = faults_in(outcomes)
    requests = board_log(board, driver)
    awaited = {request.seq for request in requests if request.msg_id == MsgId.READ_WHEELS}
    delayed_awaited = [ack for ack, kind in board.fault_log if kind == "delayed" and ack in awaited]
    assert {type(fault) for fault in faults} == {FrameLost, FrameLate}
    # every request that timed out had its reply come late; a delayed reply to a call that had
    # already failed (on another late frame) is ignored, so it is not counted twice
    assert 0 < driver.stats.late == driver.stats.lost <= len(delayed_awaited)
    assert zero_command_pairs(requests) == len(faults)
    assert_stamps_strictly_increase([o for o in outcomes[:CALLS // 2] if not isinstance(o, BridgeFault)])


def test_a_silent_board_raises_board_silent_then_the_link_recovers(make_link):
    board, driver = make_link(reply_timeout_s=0.01, silence_timeout_s=0.05)
    driver.set_wheel_speeds(1.0, 1.0)
    last_reply_s = time.monotonic()
    board.silent = True
    outcomes = [attempt(driver.read_wheel_angles) for _ in range(12)]
    silent_at_s = time.monotonic()
    board.silent = False
    faults = faults_in(outcomes)
    assert len(faults) == len(outcomes)
    kinds = [type(fault) for fault in faults]
    first_silent = kinds.index(BoardSilent)
    # frames lost until the silence bound, then silence (on a loaded machine the first read may
    # already end past the bound)
    assert set(kinds[:first_silent]) <= {FrameLost} and set(kinds[first_silent:]) == {BoardSilent}
    assert silent_at_s - last_reply_s >= 0.05
    assert zero_command_pairs(board_log(board, driver)) == len(faults)
    assert not isinstance(attempt(driver.read_wheel_angles), BridgeFault)


def test_the_emulator_runs_as_a_standalone_process():
    process = subprocess.Popen([sys.executable, "-m", "sim.board_emulator", "--port", "0"],
                               stdout=subprocess.PIPE, text=True)
    try:
        port = int(re.search(r"127\.0\.0\.1:(\d+)", process.stdout.readline()).group(1))
        with BridgeDriver(BridgeConfig(board_port=port, reply_timeout_s=GENEROUS_TIMEOUT_S)) as driver:
            driver.set_joint_speeds([0.5] * 6)
            assert driver.read_joint_angles().stamp_s > 0
    finally:
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 0
        process.stdout.close()


def test_the_board_keeps_serving_when_a_delayed_reply_is_already_due_as_it_waits(make_link):
    """A reply due by the time the serving loop computes its wait makes that wait 0, a
    non-blocking read that finds nothing: the loop must go on (it died there, and every later
    call timed out)."""
    board, driver = make_link(reply_timeout_s=GENEROUS_TIMEOUT_S)
    ticks = itertools.count()
    board._clock = lambda: next(ticks) * 1e-3  # 1 ms per reading: not due when the loop sends,
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:  # due when it next waits
        peer.bind(("127.0.0.1", 0))
        peer.settimeout(2.0)
        with board.lock:
            heapq.heappush(board._pending, (board._clock() + 1.5e-3, 0, b"held back", peer.getsockname()))
        assert peer.recv(64) == b"held back"
    time.sleep(0.05)
    assert board._thread.is_alive() and not isinstance(attempt(driver.heartbeat), BridgeFault)
