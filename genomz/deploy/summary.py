"""What a launch tells: the table of its processes, ``<run>/status.json`` while it runs,
``<run>/launch.json`` once it stopped, and the deployment's own report."""

from __future__ import annotations

import contextlib
import inspect
import io
import json
import signal
import threading
from pathlib import Path
from typing import Callable, Collection, TextIO

from genomz.deploy.cpu import CpuPlacement
from genomz.deploy.phase import Phase
from genomz.deploy.spawn import Running
from genomz.deploy.specs import Deployment, ProcessSpec
from genomz.record.stop_notice import disk_error_text
from genomz.runtime.scheduling import CpuLatencyRequest
from genomz.table import table

__all__ = ["print_table", "print_outcome", "process_outcomes", "write_status", "write_summary", "run_report",
           "import_report_early", "report_takes_recorded"]


def print_table(say: Callable[[str], None], d: Deployment, run_dir: Path, running: dict[str, Running],
                cpus: CpuPlacement, cpu_latency: CpuLatencyRequest | None) -> None:
    """The deployment in a line, then a row per process, its CPU placement and latency request."""
    rows = [("process", "pid", "host", "components", "restart")]
    for r in running.values():
        rows.append((r.spec.name, str(r.proc.pid if r.proc else "-"), r.spec.host,
                     ", ".join(r.spec.components), _policy_text(r.spec)))
    say(f"deployment {d.file.name}: namespace {d.namespace_text()}, clock {d.clock_text()}, "
        f"{'router' if d.zenoh.router else 'peers on loopback'}; logs in {run_dir}")
    for line in table(rows):
        say(line)
    placement = cpus.text()
    if placement:
        say("  " + placement)
    if cpu_latency:
        say("  cpu latency: " + cpu_latency.text)


def _policy_text(spec: ProcessSpec) -> str:
    """``never``, ``on-failure, at most 3``, ``always, at most 3``."""
    return spec.restart if spec.restart == "never" else f"{spec.restart}, at most {spec.max_restarts}"


def _restarts_text(r: Running) -> str:
    """``none (policy never)``, ``0 of at most 3 (on-failure)``."""
    if r.spec.restart == "never":
        return f"{r.restarts or 'none'} (policy never)"
    return f"{r.restarts} of at most {r.spec.max_restarts} ({r.spec.restart})"


def _exit_text(code: int | None) -> str:
    """``0``, ``1``, ``killed by SIGKILL``; ``-`` for a process never started or not reaped."""
    if code is None:
        return "-"
    if code < 0:
        with contextlib.suppress(ValueError):
            return f"killed by {signal.Signals(-code).name}"
    return str(code)


def process_outcomes(running: dict[str, Running]) -> dict[str, dict]:
    """How each process ended, for ``launch --json``: its pids, last exit status, restarts."""
    return {n: {"pids": r.pids, "exit": r.proc.returncode if r.proc else None, "restarts": r.restarts,
                "restart": r.spec.restart, "max_restarts": r.spec.max_restarts, "history": r.history}
            for n, r in running.items()}


def print_outcome(say: Callable[[str], None], running: dict[str, Running], ending: str) -> None:
    """The end of a run: a row per process (its exit status, its restarts), then ``ending``
    (the exit code, the times of each phase, the run folder)."""
    rows = [("process", "pids", "exit", "restarts")]
    for n, r in running.items():
        rows.append((n, " ".join(map(str, r.pids)) or "-", _exit_text(r.proc.returncode if r.proc else None),
                     _restarts_text(r)))
    if len(rows) > 1:
        for line in table(rows):
            say(line)
    say(ending)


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
                  cpus: CpuPlacement, cpu_latency: CpuLatencyRequest | None, foxglove: dict | None = None) -> None:
    """``<run>/launch.json``: how the run ended, each process's life, the clock's ticks, the
    CPU used, the Foxglove server's address, pid and exit status."""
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
        "foxglove": foxglove,
    }
    path = run_dir / "launch.json"
    try:
        path.write_text(json.dumps(summary, indent=1, default=str))
    except OSError as e:
        say(f"{path} not written: {disk_error_text(e)}")


def import_report_early(d: Deployment) -> None:
    """The report's module imported in a thread while the processes start, not after the
    mission (the blackboard's, matplotlib and all: 1.1 s of CPU). One that fails to import
    fails again, and is said, when the report runs."""
    if d.report:
        threading.Thread(target=_import_quietly, args=(d.report,), name="report-import", daemon=True).start()


def _import_quietly(module: str) -> None:
    import importlib

    with contextlib.suppress(Exception):
        importlib.import_module(module)


def report_takes_recorded(d: Deployment) -> bool:
    """Whether the deployment's report function takes ``recorded`` (the run's samples from its
    taps, while they merge); a report that does not reads the recording once merged."""
    import importlib

    try:
        return _takes(importlib.import_module(d.report).report, "recorded") if d.report else False
    except Exception:  # said when the report runs
        return False


def run_report(say: Callable[[str], None], d: Deployment, run_dir: Path, mission: dict | None,
               live: TextIO | None = None, recorded: object | None = None,
               alongside: Callable[[], str] | None = None, not_its: Collection[str] = ()) -> float | None:
    """The deployment's own post-processing (pictures, figures), once everything stopped: its
    progress redrawn on ``live`` (a terminal) while it runs, with what goes on ``alongside`` (the
    merge), then how long it took and what it wrote (not the files ``not_its``, nor hidden
    ones: the merge's), then what it printed. ``recorded`` (the run's samples, read from its
    taps: docs/deployment.md) is given to a report that takes it (:func:`report_takes_recorded`);
    one that raises, or a Ctrl-C, ends the report there, said in a line.
    Returns how long it took (None: no report)."""
    if not d.report:
        return None
    import importlib

    before = _files(run_dir)

    def written() -> list[str]:
        return [name for name, stamp in _files(run_dir).items()
                if before.get(name) != stamp and name not in not_its and not name.startswith(".")]

    def so_far() -> str:
        new = written()
        doing = [f"wrote {', '.join(new)}" if new else "", alongside() if alongside else ""]
        return "; ".join(x for x in doing if x)

    printed = io.StringIO()  # said after the progress line, not across it
    failed = None
    with Phase(f"report: {d.report}", live, so_far) as phase, contextlib.redirect_stdout(printed):
        try:
            report = importlib.import_module(d.report).report
            extra = {"recorded": recorded} if recorded is not None and _takes(report, "recorded") else {}
            report(run_dir, d, mission, **extra)
        except Exception as e:  # a broken report must not hide the run's outcome
            failed = f"{type(e).__name__}: {e}"
        except KeyboardInterrupt:
            failed = "interrupted (Ctrl-C)"
    if failed:
        say(f"report {d.report} failed after {phase.elapsed_s:.1f} s: {failed}")
    else:
        say(f"report in {phase.elapsed_s:.1f} s: wrote {', '.join(written()) or 'nothing'}")
    for line in printed.getvalue().splitlines():
        say(line)
    return phase.elapsed_s


def _takes(function: Callable, name: str) -> bool:
    """Whether ``function`` has a parameter ``name`` (or takes any keyword)."""
    try:
        parameters = inspect.signature(function).parameters
    except (TypeError, ValueError):
        return False
    return name in parameters or any(p.kind is p.VAR_KEYWORD for p in parameters.values())


def _files(folder: Path) -> dict[str, int]:
    """The files of ``folder`` and when each was last modified (ns)."""
    with contextlib.suppress(OSError):
        return {p.name: p.stat().st_mtime_ns for p in sorted(folder.iterdir()) if p.is_file()}
    return {}
