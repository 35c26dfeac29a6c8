"""SCHED_FIFO exec tasks: asked for by ``realtime_priority``, checked against the kernel; the CPU
latency request, read back from the kernel."""

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from genomz.process import ComponentPlan, ProcessPlan, run_plan, task_scheduling
from genomz.runtime.scheduling import CPU_LATENCY_DEVICE, CpuLatencyRequest, TaskScheduling, check_priority, use_fifo
from tests.support import DEMO, ROOT, cpu_latency_now_us, hosted, unique_ns


def fifo_allowed_here(priority: int) -> bool:
    """Whether this machine lets a thread of ours on SCHED_FIFO (tried in a thread, undone)."""
    allowed = []

    def attempt() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError:
            allowed.append(False)
            return
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        allowed.append(True)
    t = threading.Thread(target=attempt)
    t.start()
    t.join()
    return allowed[0]


def kernel_fifo_threads(pid: int) -> list[int]:
    """rt_priority of each thread of ``pid`` that the kernel runs on SCHED_FIFO (policy 1)."""
    out = []
    for stat in Path(f"/proc/{pid}/task").glob("*/stat"):
        fields = stat.read_text().rsplit(")", 1)[1].split()  # after "pid (comm)"
        rt_priority, policy = int(fields[37]), int(fields[38])  # stat fields 40 and 41
        if policy == os.SCHED_FIFO:
            out.append(rt_priority)
    return out


def test_the_periodic_task_of_a_hosted_component_runs_on_sched_fifo():
    with hosted(DEMO, "demo", unique_ns("fifo"), "--priority", "7") as (_, demo, proc):
        task = demo.port("genom_state").read(timeout=5).value["tasks"][0]
        if fifo_allowed_here(7):
            assert task["scheduling"] == "fifo:7"
            assert kernel_fifo_threads(proc.pid) == [7]  # the one periodic task, nothing else
        else:
            assert task["scheduling"].startswith("other (fifo:7 refused:")
            assert kernel_fifo_threads(proc.pid) == []


def test_without_a_priority_tasks_stay_on_the_normal_scheduler():
    with hosted(DEMO, "demo", unique_ns("nofifo")) as (_, demo, proc):
        assert demo.port("genom_state").read(timeout=5).value["tasks"][0]["scheduling"] == "other"
        assert kernel_fifo_threads(proc.pid) == []


def test_a_refused_priority_leaves_the_thread_on_the_normal_scheduler_and_says_why(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    assert use_fifo(20) == "other (fifo:20 refused: Operation not permitted)"
    assert use_fifo(None) == "other"


@pytest.mark.parametrize("bad", [0, 100, -3, 2.5, True, "20"])
def test_priorities_outside_1_to_99_are_refused(bad):
    with pytest.raises(ValueError, match=r"SCHED_FIFO priority in \[1, 99\]"):
        check_priority(bad)


def test_a_priority_is_refused_with_the_lockstep_clock():
    plan = ProcessPlan(name="p", ns=unique_ns("fifo_ls"), clock="lockstep", realtime_priority=10,
                       components=[ComponentPlan(DEMO, base=str(ROOT))])
    with pytest.raises(ValueError, match="realtime_priority is for the realtime clock"):
        run_plan(plan)


def test_a_bad_priority_is_refused_before_the_clock_is_looked_at():
    with pytest.raises(ValueError, match=r"SCHED_FIFO priority in \[1, 99\], got 0"):
        task_scheduling(ProcessPlan(name="p", ns="n", clock="lockstep", realtime_priority=0))


def test_a_task_scheduling_puts_only_periodic_threads_on_fifo_and_says_what_the_kernel_refused(monkeypatch):
    asked = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: asked.append(a[1]))
    monkeypatch.setattr(os, "sched_setaffinity", lambda *a: (_ for _ in ()).throw(OSError(22, "Invalid argument")))
    scheduling = TaskScheduling(priority=7, cpus=[5])
    assert scheduling.apply(periodic=True) == ("fifo:7", ["cores 5 refused: Invalid argument"])
    assert scheduling.apply(periodic=False) == ("other", ["cores 5 refused: Invalid argument"])
    assert asked == [os.SCHED_FIFO]


def test_genomz_run_refuses_a_bad_priority_before_hosting():
    r = subprocess.run([sys.executable, "-m", "genomz.cli", "run", DEMO, "--ns", unique_ns("fifo_bad"),
                        "--priority", "0"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--priority: expected a SCHED_FIFO priority in [1, 99], got 0" in r.stderr


@pytest.mark.skipif(not os.access(CPU_LATENCY_DEVICE, os.W_OK), reason=f"{CPU_LATENCY_DEVICE} needs root")
def test_a_cpu_latency_request_binds_the_kernel_while_held_and_not_after():
    before = cpu_latency_now_us()
    with CpuLatencyRequest(0) as request:
        assert request.held and request.text == f"held at 0 µs ({CPU_LATENCY_DEVICE})"
        assert cpu_latency_now_us() == 0
    assert not request.held
    assert cpu_latency_now_us() == before


def test_a_cpu_latency_request_without_the_device_holds_nothing_and_says_why(tmp_path):
    request = CpuLatencyRequest(0, device=str(tmp_path / "cpu_dma_latency"))
    assert not request.held
    assert request.text == f"not held ({tmp_path / 'cpu_dma_latency'}: No such file or directory)"
    request.close()  # nothing to give back: no error
