"""What a launch tells: the table of its processes, ``<run>/status.json`` while it runs,
``<run>/launch.json`` once it stopped, and the deployment's own report."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Callable

from genomz.deploy.cpu import CpuPlacement
from genomz.deploy.spawn import Running
from genomz.deploy.specs import Deployment
from genomz.record.stop_notice import disk_error_text
from genomz.runtime.scheduling import CpuLatencyRequest
from genomz.table import table

__all__ = ["print_table", "write_status", "write_summary", "run_report"]


def print_table(say: Callable[[str], None], d: Deployment, run_dir: Path, running: dict[str, Running],
                cpus: CpuPlacement, cpu_latency: CpuLatencyRequest | None) -> None:
    """The deployment in a line, then a row per process, its CPU placement and latency request."""
    rows = [("process", "pid", "host", "components", "restart")]
    for r in running.values():
        rows.append((r.spec.name, str(r.proc.pid if r.proc else "-"), r.spec.host,
                     ", ".join(r.spec.components), f"{r.spec.restart} (max {r.spec.max_restarts})"))
    say(f"deployment {d.file.name}: namespace {d.namespace}, clock {d.clock_text()}, "
        f"{'router' if d.zenoh.router else 'peers on loopback'}; logs in {run_dir}")
    for line in table(rows):
        say(line)
    placement = cpus.text()
    if placement:
        say("  " + placement)
    if cpu_latency:
        say("  cpu latency: " + cpu_latency.text)


def write_status(run_dir: Path, running: dict[str, Running]) -> None:
    """``<run>/status.json``: what runs now (written once all is up, and at each restart)."""
    status = {n: {"pid": r.proc.pid if r.proc else None, "host": r.spec.host,
                  "components": r.spec.components, "restarts": r.restarts, "status": r.status}
              for n, r in running.items()}
    tmp = run_dir / "status.json.tmp"
    with contextlib.suppress(OSError):  # a full run folder: the run goes on without it
        tmp.write_text(json.dumps(status, indent=1))
        tmp.replace(run_dir / "status.json")


def write_summary(say: Callable[[str], None], d: Deployment, run_dir: Path, code: int, mission: dict | None,
                  running: dict[str, Running], ticks: int | None, cpu_while_running: dict | None,
                  cpus: CpuPlacement, cpu_latency: CpuLatencyRequest | None) -> None:
    """``<run>/launch.json``: how the run ended, each process's life, the clock's ticks, the
    CPU used; then the restarts, if any, in a line."""
    summary = {
        "deployment": str(d.file), "namespace": d.namespace, "exit_code": code,
        "mission": mission,
        "processes": {n: {"restarts": r.restarts, "history": r.history, "pids": r.pids,
                          "started": r.started, "alive_at": r.alive_at,
                          "last_exit": r.proc.returncode if r.proc else None}
                      for n, r in running.items()},
        "ticks": ticks,
        "cpu_while_running": cpu_while_running,
        "cpus": {"usable": cpus.usable, "pinned": cpus.pinned()},
        "cpu_latency": cpu_latency.text if cpu_latency else None,
    }
    path = run_dir / "launch.json"
    try:
        path.write_text(json.dumps(summary, indent=1, default=str))
    except OSError as e:
        say(f"{path} not written: {disk_error_text(e)}")
    restarts = {n: r.restarts for n, r in running.items() if r.restarts}
    if restarts:
        say("restarts: " + ", ".join(f"{n} {k}" for n, k in restarts.items()))


def run_report(say: Callable[[str], None], d: Deployment, run_dir: Path, mission: dict | None) -> None:
    """The deployment's own post-processing (pictures, figures), once everything stopped."""
    if not d.report:
        return
    import importlib

    try:
        importlib.import_module(d.report).report(run_dir, d, mission)
    except Exception as e:  # a broken report must not hide the run's outcome
        say(f"report {d.report} failed: {type(e).__name__}: {e}")
