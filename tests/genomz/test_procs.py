"""genomz.procs: child processes brought down by escalating signals, then reaped; children that
die with their parent."""

import os
import signal
import subprocess
import sys

from genomz.procs import stop_processes
from tests.support import ROOT, has_exited, wait_for

IGNORING_SIGTERM = ("import signal, time\nsignal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
                    "print('ready', flush=True)\ntime.sleep(60)\n")


def ready_child(script: str) -> subprocess.Popen:
    """A python child running ``script``, once it has printed its first line."""
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() != ""
    return proc


def test_a_child_deaf_to_sigterm_gets_sigkill_at_the_next_step_and_is_reaped():
    deaf = ready_child(IGNORING_SIGTERM)
    try:
        stop_processes([deaf], [(signal.SIGTERM, 0.5), (signal.SIGKILL, 10.0)])
        assert deaf.returncode == -signal.SIGKILL
    finally:
        if deaf.poll() is None:
            deaf.kill()
            deaf.wait()
        deaf.stdout.close()


def test_a_child_that_exits_at_the_first_signal_gets_no_other():
    child = ready_child("import signal, sys, time\nsignal.signal(signal.SIGINT, lambda *_: sys.exit(5))\n"
                        "print('ready', flush=True)\ntime.sleep(60)\n")
    try:
        stop_processes([child], [(signal.SIGINT, 10.0), (signal.SIGKILL, 10.0)])
        assert child.returncode == 5  # its own exit on SIGINT, not -9: no SIGKILL came
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        child.stdout.close()


def test_a_step_without_a_signal_only_waits_and_an_exited_child_is_reaped_as_it_is():
    quick = subprocess.Popen([sys.executable, "-c", "import time\ntime.sleep(0.2)\nraise SystemExit(7)"])
    gone = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    gone.wait()
    try:
        stop_processes([quick, gone], [(None, 30.0), (signal.SIGKILL, 10.0)])
        assert (quick.returncode, gone.returncode) == (7, 3)
    finally:
        if quick.poll() is None:
            quick.kill()
            quick.wait()


def test_a_grandchild_set_to_die_with_its_parent_goes_when_the_parent_is_killed():
    script = ("import signal, subprocess, sys, time\nfrom genomz.procs import die_with_parent\n"
              "g = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'],"
              " preexec_fn=lambda: die_with_parent(signal.SIGTERM))\n"
              "print(g.pid, flush=True)\ntime.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    grandchild = int(parent.stdout.readline())
    try:
        parent.kill()
        parent.wait()
        assert wait_for(lambda: has_exited(grandchild), timeout_s=20)
    finally:
        if not has_exited(grandchild):
            os.kill(grandchild, signal.SIGKILL)
        parent.stdout.close()
