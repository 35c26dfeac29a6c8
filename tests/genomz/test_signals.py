"""forward_signals: a signal's callback runs on a thread of its own, so that it may take a lock
the main thread holds when the signal lands (a handler calling Event.set() hung a component
process that way), and a SIGTERM stops a process whose main thread waits on an Event."""

import os
import signal
import subprocess
import sys
import threading
import time

from genomz.signals import forward_signals
from tests.support import ROOT

WAITER = """
import signal, threading
from genomz.signals import forward_signals
stop = threading.Event()
forward_signals([signal.SIGTERM], lambda _: stop.set())
print("ready", flush=True)
while not stop.wait(0.0005):
    pass
print("stopped", flush=True)
"""


def test_the_callback_takes_a_lock_the_main_thread_held_when_the_signal_came():
    lock, done, ran_on = threading.Lock(), threading.Event(), []

    def callback(signum: int) -> None:
        with lock:  # in a plain handler this would wait for the main thread: for ever
            ran_on.append((signum, threading.current_thread()))
        done.set()
    restore = forward_signals([signal.SIGUSR1], callback)
    try:
        with lock:
            os.kill(os.getpid(), signal.SIGUSR1)
            time.sleep(0.1)  # the signal is handled meanwhile, the lock held
            assert not done.is_set()
        assert done.wait(5)
    finally:
        restore()
    assert ran_on[0][0] == signal.SIGUSR1 and ran_on[0][1] is not threading.main_thread()
    assert signal.getsignal(signal.SIGUSR1) == signal.SIG_DFL  # put back


def test_a_sigterm_stops_a_process_whose_main_thread_waits_on_an_event():
    for _ in range(3):
        child = subprocess.Popen([sys.executable, "-c", WAITER], cwd=ROOT, stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout.readline().strip() == "ready"
            child.send_signal(signal.SIGTERM)
            assert child.wait(10) == 0 and child.stdout.read().strip() == "stopped"
        finally:
            child.kill()
            child.wait()
            child.stdout.close()
