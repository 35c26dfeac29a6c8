"""The realtime clock: the machine's monotonic time, absolute deadlines, and a stop that wakes."""

from __future__ import annotations

import threading
import time

from genomz.runtime.clock import RealtimeClock

LONG_S = 60.0
"""A deadline no test reaches: only a stop can end such a wait."""


def test_now_is_the_machines_monotonic_clock():
    clock = RealtimeClock()
    before = time.monotonic()
    now = clock.now_s()
    assert before <= now <= time.monotonic()


def test_a_wait_never_returns_before_its_deadline():
    clock = RealtimeClock()
    for k in range(1, 6):
        deadline = clock.now_s() + 0.002 * k
        assert clock.wait_until("t", deadline) is True
        assert clock.now_s() >= deadline


def test_deadlines_are_absolute_a_late_cycle_does_not_shift_the_next_ones():
    clock = RealtimeClock()
    period_s = 0.01
    t0 = clock.now_s()
    clock.wait_until("t", t0 + period_s)
    time.sleep(5 * period_s)  # a cycle that overran: the deadlines that followed have passed
    started = time.monotonic()
    assert all(clock.wait_until("t", t0 + k * period_s) for k in range(2, 6))
    assert time.monotonic() - started < 1.0  # past deadlines: no wait at all (a relative sleep would take 40 ms+)
    assert clock.wait_until("t", t0 + 7 * period_s) and clock.now_s() >= t0 + 7 * period_s


def test_stop_wakes_a_waiter_which_returns_false():
    clock = RealtimeClock()
    result: list[bool] = []
    waiter = threading.Thread(target=lambda: result.append(clock.wait_until("t", clock.now_s() + LONG_S)))
    waiter.start()
    time.sleep(0.05)
    clock.stop()
    waiter.join(10.0)
    assert not waiter.is_alive() and result == [False]


def test_after_stop_every_wait_returns_false_even_for_a_past_deadline():
    clock = RealtimeClock()
    clock.stop()
    assert clock.wait_until("t", clock.now_s() - 1.0) is False
    assert clock.wait_until("t", clock.now_s() + LONG_S) is False
