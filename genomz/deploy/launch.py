"""``genomz launch``: bring a deployment up, supervise it, run its mission, bring it down.

Processes start in ``after`` order, each once those it comes after are alive; a timeout names
who did not come up, with its last log lines. Each process logs to ``<run>/<process>.log``.
A process that exits is restarted per its policy, with backoff, at most ``max_restarts``
times. On Ctrl-C, SIGTERM or the mission's end: the clock master stops, every component gets
``kill``, stragglers get SIGTERM after a grace period and SIGKILL after another; children
also die with the launcher (PR_SET_PDEATHSIG), so no process is ever left behind.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TextIO

import zenoh

import genomz
from genomz.client import Client
from genomz.deploy.cpu import CpuAccount, CpuPlacement
from genomz.deploy.mission import EXIT_MISSION_FAILED, EXIT_OK, ClockStuck, run_mission
from genomz.deploy.network import client_env, free_port, member_settings, open_router, router_endpoint, write_owner_only
from genomz.deploy.recording import Recording
from genomz.deploy.run_folder import why_unusable
from genomz.deploy.spawn import LaunchError, Processes, Supervisor, child_set_up
from genomz.deploy.specs import Deployment
from genomz.deploy.summary import print_table, run_report, write_status, write_summary
from genomz.record.stop_notice import disk_error_text
from genomz.runtime.clock_link import new_link_address
from genomz.runtime.lockstep import ClockMaster
from genomz.runtime.scheduling import CpuLatencyRequest
from genomz.signals import forward_signals, ignore

__all__ = ["Launcher", "LaunchError", "EXIT_OK", "EXIT_MISSION_FAILED", "EXIT_LAUNCH_FAILED"]

EXIT_LAUNCH_FAILED = 3
EXIT_INTERRUPTED = 130
ALIVE_TIMEOUT_S = 30.0


class Launcher:
    """One run of a deployment: the network, the recording, the processes and their supervisor,
    the clock master, the mission; then the shutdown, the summary and the report."""

    def __init__(self, d: Deployment, run_dir: Path | None = None, out: TextIO = sys.stdout,
                 alive_timeout_s: float = ALIVE_TIMEOUT_S):
        self.d = d
        self.out = out
        self.alive_timeout_s = alive_timeout_s
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.run_dir = run_dir or Path("runs") / f"{stamp}-{d.file.stem}"
        self._stop = threading.Event()
        self._shutting_down = False
        self._ran = False
        """Whether the deployment came up and its mission (or its wait for Ctrl-C) began."""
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
        clock_link = new_link_address() if d.clock == "lockstep" else None
        self.processes = Processes(d, self.run_dir, self.cpus, clock_link, alive_timeout_s)
        self.running = self.processes.running

    # -- the whole run ------------------------------------------------------------------
    def run(self) -> int:
        refused = why_unusable(self.run_dir, self.d.record)
        if refused:
            self._say(refused)
            return EXIT_LAUNCH_FAILED
        try:
            write_owner_only(self.run_dir / "deployment.toml", self.d.text)  # its passwords redacted
        except OSError as e:
            self._say(f"launch failed: {self.run_dir / 'deployment.toml'}: {disk_error_text(e)}")
            return EXIT_LAUNCH_FAILED
        code = EXIT_OK
        self.cpus.pin_launcher()  # first: the threads started from now on inherit its cores
        restore_signals = forward_signals([signal.SIGTERM, signal.SIGINT], self._on_signal)
        signal.signal(signal.SIGINT, self._interrupt_once)
        if self.d.cpu_latency_us is not None:
            self.cpu_latency = CpuLatencyRequest(self.d.cpu_latency_us)
        try:
            self._start_network()
            # first: components that come up later learn its subscriptions as they join
            self.recording.start(client_env(self.d, self.router_port), child_set_up(self.cpus.of("recorder")),
                                 self.alive_timeout_s)
            assert self.client is not None
            self.processes.start(self.client, self.router_port, self.recording.tap_plan)
            print_table(self._say, self.d, self.run_dir, self.running, self.cpus, self.cpu_latency)
            self._write_status()
            supervisor = Supervisor(self.processes, self._stop, self._say, self._write_status)
            threading.Thread(target=supervisor.run, name="supervisor", daemon=True).start()
            code = self._run_mission() if self.d.mission else self._wait_for_stop()
        except LaunchError as e:
            self._say(f"launch failed: {e}")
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
            try:
                self._shutdown()
                self._write_summary(code)
            finally:
                if self.cpu_latency:
                    self.cpu_latency.close()
                restore_signals()
        if self._ran:  # else the launch failed before anything ran: a report would describe nothing
            run_report(self._say, self.d, self.run_dir, self.mission_outcome)
        return code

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
            self.router = open_router(self.d, self.router_port, self.run_dir)
            endpoint = router_endpoint(self.d, self.router_port)
            (self.run_dir / "zenoh.json").write_text(json.dumps({"router": endpoint}))
            self._say(f"zenoh router on {endpoint} (clients: GENOMZ_ZENOH_CONNECT={endpoint})")
        password = z.users.get(z.component_user or "") if z.users else None
        settings = member_settings(self.d, self.router_port, "127.0.0.1", z.component_user, password)
        self.client = genomz.connect(self.d.namespace, settings)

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
                                  tap=self.recording.tap, stuck_after_s=self.d.stuck_after_s).start()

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
        self.processes.stop(self.client)
        self.recording.stop_recorder()  # last: what the components sent before they went is still in flight to it
        self.recording.merge_taps(list(self.running))
        if self.client is not None:
            self.client.close()
        if self.router is not None:
            self.router.close()

    def _write_summary(self, code: int) -> None:
        write_summary(self._say, self.d, self.run_dir, code, self.mission_outcome, self.running,
                      self.master.tick if self.master else None, self.cpu_account.while_running(),
                      self.cpus, self.cpu_latency)
