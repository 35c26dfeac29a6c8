"""``genomz launch``: bring a deployment up, supervise it, run its mission, bring it down.

Processes start in ``after`` order, each once those it comes after are alive; a timeout names
who did not come up, with its last log lines. Each process logs to ``<run>/<process>.log``.
A process that exits is restarted per its policy, with backoff, at most ``max_restarts``
times. On Ctrl-C, SIGTERM or the mission's end: the clock master stops, every component gets
``kill``, stragglers get SIGTERM after a grace period and SIGKILL after another; children
also die with the launcher (PR_SET_PDEATHSIG), so no process is ever left behind. With
``[foxglove] port``, a Foxglove server serves the namespace from the components' start to the
end (stopped last). Once all is down: the taps merged in a child process while the report runs
(from the taps), each timed (on a terminal, a line redrawn while they work), then how each
process ended, in a table.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Callable, TextIO

import zenoh

import genomz
from genomz.client import Client
from genomz.deploy.cpu import CpuAccount, CpuPlacement
from genomz.deploy.foxglove_process import FoxgloveServer
from genomz.deploy.mission import EXIT_MISSION_FAILED, EXIT_OK, ClockStuck, run_mission
from genomz.deploy.network import client_env, free_port, member_settings, open_router, router_endpoint, write_owner_only
from genomz.deploy.recording import Recording
from genomz.deploy.run_folder import why_unusable
from genomz.deploy.spawn import LaunchError, Processes, Supervisor, child_set_up
from genomz.deploy.specs import Deployment
from genomz.deploy.summary import (import_report_early, print_outcome, print_table, process_outcomes,
                                   report_takes_recorded, run_report, write_status, write_summary)
from genomz.record.stop_notice import disk_error_text
from genomz.runtime.lockstep.auth import new_key
from genomz.runtime.lockstep.link import new_link_address
from genomz.runtime.lockstep import ClockMaster
from genomz.runtime.scheduling import CpuLatencyRequest
from genomz.signals import forward_signals, ignore

__all__ = ["Launcher", "LaunchError", "EXIT_OK", "EXIT_MISSION_FAILED", "EXIT_RECORDING_FAILED", "EXIT_LAUNCH_FAILED"]

EXIT_RECORDING_FAILED = 1
"""A run that went well but whose recording is not whole (as a failed mission: damage)."""
EXIT_LAUNCH_FAILED = 3
EXIT_INTERRUPTED = 130
ALIVE_TIMEOUT_S = 30.0
PHASES = ("start", "mission", "running", "stop", "merge", "report")
"""The phases the run's last line times, in this order (the merge and the report side by side)."""
EXIT_MEANINGS = {EXIT_OK: "done", EXIT_MISSION_FAILED: "the mission failed", EXIT_LAUNCH_FAILED: "the launch failed",
                 EXIT_INTERRUPTED: "interrupted"}


class Launcher:
    """One run of a deployment: the network, the recording, the processes and their supervisor,
    the clock master, the mission; then the shutdown, the summary and the report."""

    def __init__(self, d: Deployment, run_dir: Path | None = None, out: TextIO | None = None,
                 alive_timeout_s: float = ALIVE_TIMEOUT_S, error: Callable[[str], None] | None = None):
        """``out``: where it says what happens (default stdout); ``error``: where it says why the
        launch failed (default: ``out``)."""
        self.d = d
        self.out = out or sys.stdout
        self._error = error or self._say
        self.live = self.out if self.out.isatty() else None
        """The terminal progress lines are redrawn on, if ``out`` is one."""
        self.timings_s: dict[str, float] = {}
        """How long each phase took: start, mission (or running), stop, merge, report (side by
        side), after_mission (stop to the end of both), all."""
        self._post_started = self._post_cpu_s = 0.0
        self.after_mission_cpu_s: float | None = None
        """The CPU the launcher and its merging child burnt once everything stopped, until the
        end of the merge and the report (s)."""
        self.failure: str | None = None
        self.alive_timeout_s = alive_timeout_s
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.run_dir = run_dir or Path("runs") / f"{stamp}-{d.file.stem}"
        self._stop = threading.Event()
        self._shutting_down = False
        self._ran = False
        """Whether the deployment came up and its mission (or its wait for Ctrl-C) began."""
        self._recording_failed = False
        """Whether the run went well but for its recording (exit 1, said in the last line)."""
        self._ctrl_c = 0
        self._interrupted = False
        """Whether a Ctrl-C interrupted the run (the main thread's KeyboardInterrupt)."""
        self.router: zenoh.Session | None = None
        self.client: Client | None = None
        self.master: ClockMaster | None = None
        self.router_port: int | None = None
        self.mission_outcome: dict | None = None
        self.cpus = CpuPlacement(d)
        self.cpu_latency: CpuLatencyRequest | None = None
        self.cpu_account = CpuAccount()
        self.recording = Recording(d, self.run_dir, self._say)
        self.foxglove = FoxgloveServer.of(d, self.run_dir)
        clock_link = new_link_address() if d.clock == "lockstep" else None
        self.clock_key = new_key() if d.clock == "lockstep" else None
        """The run's lockstep key: only its own processes can report ticks (genomz.runtime.lockstep.auth)."""
        self.processes = Processes(d, self.run_dir, self.cpus, clock_link, alive_timeout_s, self.clock_key)
        self.running = self.processes.running

    # -- the whole run ------------------------------------------------------------------
    def run(self) -> int:
        started = time.monotonic()
        code = self._run()
        if code == EXIT_OK and self.recording.failure:
            code, self._recording_failed = EXIT_RECORDING_FAILED, True
            self._write_summary(code)  # launch.json said 0 before the merge ended
        self.timings_s["all"] = time.monotonic() - started
        if self._ran:
            print_outcome(self._say, self.running, self._ending(code))
        return code

    def _run(self) -> int:
        refused = why_unusable(self.run_dir, self.d.record)
        if refused:
            self._fail(refused)
            return EXIT_LAUNCH_FAILED
        try:
            write_owner_only(self.run_dir / "deployment.toml", self.d.text)  # its passwords redacted
            if self.foxglove:
                self.foxglove.refuse_a_port_in_use()
        except OSError as e:
            self._fail(f"launch failed: {self.run_dir / 'deployment.toml'}: {disk_error_text(e)}")
            return EXIT_LAUNCH_FAILED
        except LaunchError as e:
            self._fail(f"launch failed: {e}")
            return EXIT_LAUNCH_FAILED
        code = EXIT_OK
        self.cpus.pin_launcher()  # first: the threads started from now on inherit its cores
        restore_signals = forward_signals([signal.SIGTERM, signal.SIGINT], self._on_signal)
        signal.signal(signal.SIGINT, self._interrupt_once)
        if self.d.cpu_latency_us is not None:
            self.cpu_latency = CpuLatencyRequest(self.d.cpu_latency_us)
        up_since = time.monotonic()
        try:
            self._start_network()
            # first: components that come up later learn its subscriptions as they join
            self.recording.start(client_env(self.d, self.router_port), child_set_up(self.cpus.of("recorder")),
                                 self.alive_timeout_s)
            assert self.client is not None
            import_report_early(self.d)  # while the processes start, which the launcher mostly waits for
            self.processes.start(self.client, self.router_port, self.recording.tap_plan)
            print_table(self._say, self.d, self.run_dir, self.running, self.cpus, self.cpu_latency)
            self._start_foxglove()
            self._write_status()
            self.timings_s["start"] = time.monotonic() - up_since
            supervisor = Supervisor(self.processes, self._stop, self._say, self._write_status)
            threading.Thread(target=supervisor.run, name="supervisor", daemon=True).start()
            code = self._run_mission() if self.d.mission else self._wait_for_stop()
        except LaunchError as e:
            self._fail(f"launch failed: {e}")
            code = EXIT_LAUNCH_FAILED
        except ClockStuck as e:  # the master said why, once
            self.mission_outcome = {"status": "error", "exception": "clock_stuck", "detail": str(e)}
            code = EXIT_MISSION_FAILED
        except KeyboardInterrupt:
            self._say("interrupted: stopping")
            code = EXIT_INTERRUPTED
        finally:
            # a Ctrl-C now (a second one, or the first one racing the run's own end) must not
            # cut the shutdown short nor lose the summary: the shutdown escalates by itself
            signal.signal(signal.SIGINT, ignore)  # first: no KeyboardInterrupt from here on
            self._shutting_down = True
            if "start" in self.timings_s:
                self.timings_s["mission" if self.d.mission else "running"] = (
                    time.monotonic() - up_since - self.timings_s["start"])
            try:
                self._shutdown()
                self._write_summary(code)
            finally:
                if self.cpu_latency:
                    self.cpu_latency.close()
                restore_signals()
        self._after_mission()
        return code

    def _fail(self, text: str) -> None:
        self.failure = text
        self._error(text)

    def _ending(self, code: int) -> str:
        """The run's last line: its exit code, the time of each phase, the run folder."""
        phases = ", ".join(f"{name} {self.timings_s[name]:.1f} s" for name in PHASES if name in self.timings_s)
        meaning = self._meaning(code) or ""
        return (f"exit {code}{f' ({meaning})' if meaning else ''} after {self.timings_s['all']:.1f} s "
                f"({phases}); results in {self.run_dir}")

    def _meaning(self, code: int) -> str | None:
        """What exit ``code`` says of this run; a run that went well but for its recording says why."""
        if self._recording_failed:
            return f"the recording failed: {self.recording.failure}"
        return EXIT_MEANINGS.get(code)

    def result(self, code: int) -> dict:
        """The run in one object, for ``launch --json``."""
        stats = self.recording.stats
        return {
            "deployment": str(self.d.file), "namespace": self.d.namespace, "run_dir": str(self.run_dir),
            "exit_code": code, "outcome": self._meaning(code), "error": self.failure,
            "recording_failure": self.recording.failure,
            "mission": self.mission_outcome,
            "timings_s": {name: round(s, 3) for name, s in self.timings_s.items()},
            "after_mission_cpu_s": None if self.after_mission_cpu_s is None else round(self.after_mission_cpu_s, 3),
            "processes": process_outcomes(self.running),
            "recording": None if stats is None else {
                "path": str(self.run_dir / self.d.record.path) if self.d.record else None,
                "messages": stats.total, "channels": len(stats.messages)},
            "foxglove": self.foxglove.outcome() if self.foxglove else None,
        }

    def _interrupt_once(self, *_: object) -> None:
        """SIGINT's handler: the first Ctrl-C interrupts the run; a second one, even while the
        first is being handled, must not cut the shutdown short (the signals thread says so)."""
        signal.signal(signal.SIGINT, ignore)
        self._interrupted = True
        raise KeyboardInterrupt

    def _on_signal(self, signum: int) -> None:
        """From the signals thread: SIGTERM stops the run (the first Ctrl-C is the main thread's
        KeyboardInterrupt, :meth:`_interrupt_once`); any later one only says so."""
        if signum == signal.SIGINT:
            self._ctrl_c += 1
            again = self._ctrl_c > 1 or (self._shutting_down and not self._interrupted)
        else:
            again = self._shutting_down or self._stop.is_set()
        if again:
            self._say("stopping already")
        elif signum == signal.SIGTERM:
            self._stop.set()

    def _say(self, text: str) -> None:
        print(text, file=self.out, flush=True)

    def _start_network(self) -> None:
        z = self.d.zenoh
        if z.router:
            self.router_port = free_port()
            self.router = open_router(self.d, self.router_port, self.run_dir,
                                      self.foxglove.accounts() if self.foxglove else ())
            endpoint = router_endpoint(self.d, self.router_port)
            (self.run_dir / "zenoh.json").write_text(json.dumps({"router": endpoint}))
            self._say(f"zenoh router on {endpoint} (clients: GENOMZ_ZENOH_CONNECT={endpoint})")
        password = z.users.get(z.component_user or "") if z.users else None
        settings = member_settings(self.d, self.router_port, "127.0.0.1", z.component_user, password)
        self.client = genomz.connect(self.d.namespace, settings)

    def _start_foxglove(self) -> None:
        """Once the components are up, so that it serves them from its first moment."""
        if self.foxglove is None:
            return
        address = self.foxglove.start(client_env(self.d, self.router_port), child_set_up(self.cpus.of("foxglove")),
                                      self.alive_timeout_s)
        self._say(f"foxglove: {address} (open it in Foxglove: Open connection, Foxglove WebSocket)")

    def _write_status(self) -> None:
        write_status(self.run_dir, self.running)

    def _pids(self) -> dict[str, int]:
        """What the CPU account follows: the processes, the recorder, the launcher (the router
        and the clock master)."""
        pids = self.processes.pids()
        if self.recording.recorder is not None:
            pids["recorder"] = self.recording.recorder.pid
        pids["launcher"] = os.getpid()
        return pids

    # -- clock, mission ---------------------------------------------------------------------
    def _start_clock(self) -> None:
        self.cpu_account.mark_start(self._pids())
        if self.d.clock != "lockstep":
            return
        assert self.client is not None and self.d.rate_hz
        self.master = ClockMaster(self.client.session, self.d.namespace, list(self.d.components),
                                  self.d.rate_hz, pace=self.d.pace, log=self._say, link=self.processes.clock_link,
                                  tap=self.recording.tap, stuck_after_s=self.d.stuck_after_s,
                                  key=self.clock_key).start()

    def _raise_if_clock_stuck(self) -> None:
        if self.master is not None and self.master.stuck is not None:
            raise ClockStuck(self.master.stuck)

    def _run_mission(self) -> int:
        assert self.client is not None
        self._ran = True
        code, self.mission_outcome = run_mission(self.d, self.client, self._say, self._start_clock,
                                                 self._raise_if_stopped)
        return code

    def _raise_if_stopped(self, _status: dict) -> None:
        """While the mission runs: a SIGTERM stops the run as Ctrl-C does (a launcher in the
        background of a shell has SIGINT ignored: SIGTERM is how it is stopped)."""
        if self._stop.is_set():
            raise KeyboardInterrupt
        self._raise_if_clock_stuck()

    def _wait_for_stop(self) -> int:
        self._ran = True
        self._start_clock()
        self._say("running; Ctrl-C stops")
        while not self._stop.wait(0.2):
            self._raise_if_clock_stuck()
            if self.processes.all_gone():
                self._say("every process has exited")
                return EXIT_LAUNCH_FAILED
        return EXIT_OK

    # -- shutdown, summary -----------------------------------------------------------------
    def _shutdown(self) -> None:
        self.cpu_account.mark_stop(self._pids())
        self._stop.set()
        if self.master is not None:
            self.master.stop()
        stopping = time.monotonic()
        self.processes.stop(self.client)
        self.recording.stop_recorder()  # after them: what the components sent before they went is still in flight to it
        if self.foxglove is not None:
            self.foxglove.stop()  # last: it showed the deployment to its end
        if self._ran:
            self.timings_s["stop"] = time.monotonic() - stopping
        self._post_started, self._post_cpu_s = time.monotonic(), _cpu_with_children_s()
        self.recording.start_merge(list(self.running), child_set_up(self.cpus.of("merge")))
        if self.client is not None:
            self.client.close()
        if self.router is not None:
            self.router.close()

    def _after_mission(self) -> None:
        """The report on this core while the taps merge in a child process on the other (a
        report that takes ``recorded`` reads the samples from the taps; one that does not, once
        the merge is done), then the merge's end; how long each took, and all of it against the
        mission's wall time. A Ctrl-C ends the report, never the merge (the taps stay until the
        file is whole)."""
        os.sched_setaffinity(0, self.cpus.of("report"))  # off the core it shared with the clock master
        alongside = self._ran and report_takes_recorded(self.d)
        if not alongside:
            self._finish_merge()
        if self._ran:  # else the launch failed before anything ran: a report would describe nothing
            report_s = run_report(self._say, self.d, self.run_dir, self.mission_outcome, self.live,
                                  self.recording.recorded() if alongside else None, self.recording.merge_progress,
                                  [Path(self.d.record.path).name] if self.d.record else [])
            if report_s is not None:
                self.timings_s["report"] = report_s
        self._finish_merge()
        if {"merge", "report"} & set(self.timings_s) and "stop" in self.timings_s:
            self.after_mission_cpu_s = _cpu_with_children_s() - self._post_cpu_s
            self._say_after_mission(time.monotonic() - self._post_started, alongside)

    def _finish_merge(self) -> None:
        """The merge's end, which a Ctrl-C does not cut short."""
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            self.recording.finish_merge(self.live)
        finally:
            signal.signal(signal.SIGINT, previous)
        if self.recording.merge_s is not None:
            self.timings_s["merge"] = self.recording.merge_s

    def _say_after_mission(self, post_s: float, side_by_side: bool) -> None:
        """``after the mission: 5.1 s = 6.7 % of its 76.3 s (stop 0.5 s; merge 4.4 s and report 3.9 s
        side by side), 8.7 s of CPU`` (or ``merge 4.4 s, then report 5.2 s``); kept in
        :attr:`timings_s` as ``after_mission``."""
        t = self.timings_s
        after_s = t["stop"] + post_s
        t["after_mission"] = after_s
        mission_s = t.get("mission", t.get("running", 0.0))
        share = f" = {100 * after_s / mission_s:.1f} % of its {mission_s:.1f} s" if mission_s > 0 else ""
        steps = [f"{name} {t[name]:.1f} s" for name in ("merge", "report") if name in t]
        both = " and ".join(steps) + " side by side" if side_by_side else ", then ".join(steps)
        self._say(f"after the mission: {after_s:.1f} s{share} (stop {t['stop']:.1f} s; "
                  f"{both if len(steps) == 2 else steps[0]}), {self.after_mission_cpu_s:.1f} s of CPU")

    def _write_summary(self, code: int) -> None:
        write_summary(self._say, self.d, self.run_dir, code, self.mission_outcome, self.running,
                      self.master.tick if self.master else None, self.cpu_account.while_running(),
                      self.cpus, self.cpu_latency, self.foxglove.outcome() if self.foxglove else None)


def _cpu_with_children_s() -> float:
    """The CPU this process and its reaped children have burnt (s)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime
