"""Helpers shared by the tests: host components in their own processes, and clean up."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import time
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

import genomz
from genomz.runtime.scheduling import CPU_LATENCY_DEVICE

ROOT = Path(__file__).resolve().parent.parent
PROBE = str(ROOT / "tests" / "fixtures" / "components" / "probe.py")
DEMO = "components/demo.py"


def has_exited(pid: int) -> bool:
    """Whether a process ended: gone, or a zombie. An orphan (its parent killed) stays a zombie
    until init reaps it, which may take seconds, or, on some machines, forever."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] == "Z"
    except OSError:
        return True


def wait_for(predicate: Callable[[], bool], timeout_s: float = 10.0, every_s: float = 0.01) -> bool:
    """Poll ``predicate`` until it holds (True) or ``timeout_s`` passed (its last value)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(every_s)
    return predicate()


def cpu_latency_now_us() -> int:
    """The CPU latency bound Linux applies now: the smallest request held (/dev/cpu_dma_latency)."""
    with open(CPU_LATENCY_DEVICE, "rb") as f:
        return struct.unpack("i", f.read(4))[0]


def unique_ns(prefix: str) -> str:
    """A namespace no other test (or concurrent test run) uses."""
    return f"{prefix}_{os.getpid()}_{uuid.uuid4().hex[:6]}"


def start_host(spec: str, ns: str, *options: str) -> subprocess.Popen:
    """``genomz run spec`` in its own process; ``options`` go on its command line."""
    return subprocess.Popen([sys.executable, "-m", "genomz.cli", "run", spec, "--ns", ns, *options],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop_host(proc: subprocess.Popen, client: genomz.Client | None, name: str) -> None:
    """Ask the component to exit (kill service); then SIGINT, SIGKILL if it still lingers."""
    if proc.poll() is None and client is not None:
        try:
            client.component(name, timeout=0.5).kill()
            proc.wait(5)
        except (genomz.NoAnswer, genomz.RemoteError, subprocess.TimeoutExpired):
            pass
    for sig in (signal.SIGINT, signal.SIGKILL):
        if proc.poll() is None:
            proc.send_signal(sig)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                pass


@contextmanager
def hosted(spec: str, name: str, ns: str,
           *options: str) -> Iterator[tuple[genomz.Client, genomz.ComponentProxy, subprocess.Popen]]:
    """Host ``spec`` in its own process (``options``: more ``genomz run`` options) and yield a
    connected client and proxy."""
    proc = start_host(spec, ns, *options)
    client = genomz.connect(ns=ns)
    try:
        try:
            proxy = client.component(name, timeout=15)
        except genomz.NoAnswer:
            stop_host(proc, None, name)
            raise AssertionError(f"{spec} did not come up: {proc.stdout.read() if proc.stdout else ''}")
        yield client, proxy, proc
    finally:
        stop_host(proc, client, name)
        client.close()
        if proc.stdout:
            proc.stdout.close()


def task_stats(proxy: genomz.ComponentProxy, task: str) -> dict:
    """Task ``task``'s statistics (``cycles``, ``skipped``, ...) from a genom_state sample newer
    than the call."""
    reader = proxy.port("genom_state")
    first = reader.read().seq
    assert wait_for(lambda: reader.read().seq > first, 10)
    return next(t for t in reader.read().value["tasks"] if t["name"] == task)


def skipped_periods(proxy: genomz.ComponentProxy, task: str) -> int:
    """Task ``task``'s skipped periods, from a genom_state sample newer than the call."""
    return task_stats(proxy, task)["skipped"]
