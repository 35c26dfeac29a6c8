"""``genomz launch``: bring a deployment up, supervise it, run its mission, bring it down.

Processes start in ``after`` order, each once those it comes after are alive; a timeout names
who did not come up, with its last log lines. Each process logs to ``<run>/<process>.log``.
A process that exits is restarted per its policy, with backoff, at most ``max_restarts``
times. On Ctrl-C, SIGTERM or the mission's end: the clock master stops, every component gets
``kill``, stragglers get SIGTERM after a grace period and SIGKILL after another; children
also die with the launcher (PR_SET_PDEATHSIG), so no process is ever left behind.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import json
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, TextIO

import zenoh

import genomz
from genomz.client import Client, NoAnswer, RemoteError
from genomz.deploy.model import Cores, Deployment, ProcessSpec, ProgressSpec
from genomz.deploy.network import free_port, member_settings, open_router, write_owner_only
from genomz.deploy.progress import ProgressPrinter
from genomz.record.layout import META_DEPLOYMENT
from genomz.record.stop_notice import RecordingStopped, StopNoticeListener, disk_error_text
from genomz.record.tap import TAP_SUFFIX, Tap, merge_taps
from genomz.runtime.clock_link import new_link_address
from genomz.runtime.lockstep import ClockMaster
from genomz.process import PASSWORD_ENV, ComponentPlan, ProcessPlan
from genomz.runtime.scheduling import CpuLatencyRequest
from genomz.signals import forward_signals, ignore
from genomz.transport import ZenohSettings

__all__ = ["Launcher", "LaunchError", "EXIT_OK", "EXIT_MISSION_FAILED", "EXIT_LAUNCH_FAILED"]

EXIT_OK = 0
EXIT_MISSION_FAILED = 1
EXIT_LAUNCH_FAILED = 3
EXIT_INTERRUPTED = 130
NAMESPACE_CHECK_S = 0.5
"""How long the launcher looks for components of its own already alive in its namespace."""
ALIVE_TIMEOUT_S = 30.0
GRACE_S = 3.0
BACKOFF_S = (0.5, 1.0, 2.0, 4.0)
RECORDER_DRAIN_S = 0.3
"""Time given to the recorder for the messages still travelling to it when the run ends."""
LAUNCHER_HOST = "127.0.0.1"
"""A process of this ``host`` runs beside the launcher; 127.0.0.x others stand in for other hosts."""


class LaunchError(RuntimeError):
    pass


def make_private_dir(path: Path) -> None:
    """The run folder, 0700: only its owner may list or read it. One that already holds files
    keeps its mode (``--run-dir .`` must not lock the user's own folder)."""
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    if not any(path.iterdir()):
        path.chmod(0o700)


class ClockStuck(RuntimeError):
    """The lockstep clock gave up on a tick (the reason names the tick and whom it waited for)."""


def cpu_time_s(pid: int) -> float | None:
    """User + system CPU time a live process has used so far, all its threads, s (Linux
    ``/proc``; None elsewhere, or once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def _since(started_s: float) -> float:
    """Seconds since ``started_s`` (``time.monotonic``), to the millisecond."""
    return round(time.monotonic() - started_s, 3)


def _die_with_parent() -> None:
    """In the child, before exec: receive SIGTERM when the launcher dies (Linux)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class CpuPlacement:
    """Which cores each process, the launcher and the recorder run on (``[cpus]``).

    The placement is the one the deployment gives for the number of cores this launcher may use
    (``sched_getaffinity``), its core numbers being indices among those; with none for that
    number, nothing is pinned. A process the placement does not name may use every core, even
    when the launcher, whose mask children inherit, is pinned. A process whose placement splits
    its threads starts on its ``others`` cores; its execution tasks move to their ``tasks``
    cores as they start (:class:`~genomz.runtime.task.ExecTask`)."""

    def __init__(self, d: Deployment, usable: list[int] | None = None):
        self.usable = sorted(os.sched_getaffinity(0)) if usable is None else usable
        self.counts = sorted(d.cpus)
        self.cores = {name: Cores(tuple(self.usable[i] for i in c.tasks), tuple(self.usable[i] for i in c.others))
                      for name, c in d.cpus.get(len(self.usable), {}).items()}

    def of(self, name: str) -> set[int]:
        """The cores ``name`` (a process, ``launcher`` or ``recorder``) starts on: all its
        threads, or those that are not execution tasks."""
        c = self.cores.get(name)
        return set(c.others) if c else set(self.usable)

    def tasks_of(self, name: str) -> list[int] | None:
        """The cores the execution tasks of process ``name`` move to; None: they stay where
        the process runs."""
        c = self.cores.get(name)
        return list(c.tasks) if c and c.split else None

    def preexec(self, name: str) -> Callable[[], None]:
        """The child's set-up before exec: die with the launcher, run on its cores."""
        cores = self.of(name)

        def set_up() -> None:
            _die_with_parent()
            os.sched_setaffinity(0, cores)
        return set_up

    def pin_launcher(self) -> None:
        """Pin the calling thread, before it starts any other (they inherit its mask)."""
        if "launcher" in self.cores:
            os.sched_setaffinity(0, self.of("launcher"))

    def text(self) -> str | None:
        """The placement in words, or None when the deployment has none."""
        if not self.counts:
            return None
        if not self.cores:
            counts = ", ".join(map(str, self.counts))
            return f"cpus: nothing pinned ({len(self.usable)} usable cores; placements for {counts})"
        pins = ", ".join(f"{n} {_cores_text(c)}" for n, c in self.cores.items())
        return f"cpus (the placement for {len(self.usable)} cores): {pins}"

    def pinned(self) -> dict[str, list[int] | dict[str, list[int]]]:
        """The placement as ``launch.json`` keeps it: cores per name, or its tasks' and others'."""
        return {n: {"tasks": list(c.tasks), "others": list(c.others)} if c.split else list(c.tasks)
                for n, c in self.cores.items()}


def _cores_text(c: Cores) -> str:
    join = lambda cores: ",".join(map(str, cores))
    return f"{join(c.tasks)} (tasks; others {join(c.others)})" if c.split else join(c.tasks)


@dataclass
class Running:
    spec: ProcessSpec
    plan_file: Path
    log_file: Path
    proc: subprocess.Popen | None = None
    restarts: int = 0
    status: str = "starting"
    stopping: bool = False
    log: TextIO | None = None
    history: list[str] = field(default_factory=list)
    started: list[float] = field(default_factory=list)
    """Wall-clock times (s) the process was started, first start and restarts."""
    alive_at: float | None = None
    pids: list[int] = field(default_factory=list)


class Launcher:
    def __init__(self, d: Deployment, run_dir: Path | None = None, out: TextIO = sys.stdout,
                 alive_timeout_s: float = ALIVE_TIMEOUT_S):
        self.d = d
        self.out = out
        self.alive_timeout_s = alive_timeout_s
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.run_dir = run_dir or Path("runs") / f"{stamp}-{d.file.stem}"
        self.running: dict[str, Running] = {}
        self._stop = threading.Event()
        self._shutting_down = False
        self._ran = False
        """Whether the deployment came up and its mission (or its wait for Ctrl-C) began."""
        self._ctrl_c = 0
        self._interrupted = False
        """Whether a Ctrl-C interrupted the run (the main thread's KeyboardInterrupt)."""
        self._lock = threading.Lock()
        self.router: zenoh.Session | None = None
        self.client: Client | None = None
        self.master: ClockMaster | None = None
        self.recorder: subprocess.Popen | None = None
        self.tap: Tap | None = None
        """The launcher's own tap (the clock's ticks), when the processes record through taps."""
        self._stop_notices: StopNoticeListener | None = None
        self.recording_stopped: dict[str, RecordingStopped] = {}
        """The taps (or the recorder) a disk error stopped, by file, as they last said."""
        self.router_port: int | None = None
        self.mission_outcome: dict | None = None
        self.cpus = CpuPlacement(d)
        self.cpu_latency: CpuLatencyRequest | None = None
        self.clock_link = new_link_address() if d.clock == "lockstep" else None
        """Where the clock master and the processes of the launcher's host exchange ticks."""
        self._cpu_marks: list[tuple[float, dict[str, tuple[int, float | None]]]] = []
        """(wall time, each process's (pid, CPU time)) when the clock started and when the run stopped."""

    # -- the whole run ------------------------------------------------------------------
    def run(self) -> int:
        if not self._run_dir_is_usable():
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
            self._start_recorder()  # first: components that come up later learn its subscriptions as they join
            self._start_processes()
            self._print_table()
            self._write_status()
            watcher = threading.Thread(target=self._supervise, name="supervisor", daemon=True)
            watcher.start()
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
            self._run_report()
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

    def _run_report(self) -> None:
        """The deployment's own post-processing (pictures, figures), once everything stopped."""
        if not self.d.report:
            return
        import importlib

        try:
            importlib.import_module(self.d.report).report(self.run_dir, self.d, self.mission_outcome)
        except Exception as e:  # a broken report must not hide the run's outcome
            self._say(f"report {self.d.report} failed: {type(e).__name__}: {e}")

    def _say(self, text: str) -> None:
        print(text, file=self.out, flush=True)

    # -- network -------------------------------------------------------------------------
    def _start_network(self) -> None:
        z = self.d.zenoh
        if z.router:
            self.router_port = free_port()
            self.router = open_router(self.d, self.router_port, self.run_dir)
            endpoint = f"{'tls' if z.tls else 'tcp'}/127.0.0.1:{self.router_port}"
            (self.run_dir / "zenoh.json").write_text(json.dumps({"router": endpoint}))
            self._say(f"zenoh router on {endpoint} (clients: GENOMZ_ZENOH_CONNECT={endpoint})")
        password = z.users.get(z.component_user or "") if z.users else None
        settings = member_settings(self.d, self.router_port, "127.0.0.1", z.component_user, password)
        self.client = genomz.connect(self.d.namespace, settings)

    def _settings_for(self, spec: ProcessSpec) -> ZenohSettings:
        """A process's settings, as its plan file keeps them: its user, never its password
        (:meth:`_spawn` hands that over in the environment)."""
        return member_settings(self.d, self.router_port, spec.host, self.d.zenoh.component_user)

    # -- processes -------------------------------------------------------------------------
    def _start_processes(self) -> None:
        self._refuse_a_namespace_in_use()
        for spec in self.d.start_order():
            self.running[spec.name] = self._prepare(spec)
            self._spawn(self.running[spec.name])
            self._wait_alive(spec)

    def _refuse_a_namespace_in_use(self) -> None:
        """Components of ours already alive in our namespace belong to another run: the two would
        read each other's ports and answer each other's requests, and each one's shutdown
        would kill the other's components."""
        assert self.client is not None
        ours = set(self.d.components)
        alive: set[str] = set()
        until = time.monotonic() + NAMESPACE_CHECK_S
        while time.monotonic() < until:  # a fresh session hears of the others' tokens over a while
            alive |= set(self.client.components(timeout_s=NAMESPACE_CHECK_S))
            time.sleep(0.1)
        taken = sorted(ours & alive)
        if taken:
            raise LaunchError(f"namespace {self.d.namespace} is in use: {', '.join(taken)} already "
                              f"alive there (another deployment running?); stop it, or launch "
                              f"with --set namespace=OTHER")

    def _prepare(self, spec: ProcessSpec) -> Running:
        plan = ProcessPlan(
            name=spec.name, ns=self.d.namespace, clock=self.d.clock, realtime_priority=self.d.realtime_priority,
            clock_link=self.clock_link if spec.host == LAUNCHER_HOST else None,  # others stand in for hosts
            task_cpus=self.cpus.tasks_of(spec.name),
            tap={"path": str(self._tap_path(spec.name)), "key_exprs": self.d.record.topics} if self.tap else None,
            zenoh=dataclasses.asdict(self._settings_for(spec)),
            components=[ComponentPlan(spec=c.spec, base=str(self.d.base.resolve()), params=c.params,
                                      connections=c.connections, drivers=c.drivers,
                                      max_payload_bytes=c.max_payload_bytes)
                        for c in (self.d.components[n] for n in spec.components)])
        plan_file = self.run_dir / f"{spec.name}.plan.json"
        write_owner_only(plan_file, plan.to_json())
        return Running(spec, plan_file, self.run_dir / f"{spec.name}.log")

    def _spawn(self, r: Running) -> None:
        r.started.append(time.time())
        r.log = open(r.log_file, "a", buffering=1)
        r.proc = subprocess.Popen([sys.executable, "-m", "genomz.process", str(r.plan_file)],
                                  stdout=r.log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                  env=self._process_env(), preexec_fn=self.cpus.preexec(r.spec.name))
        r.pids.append(r.proc.pid)
        r.status = "running"

    def _process_env(self) -> dict[str, str]:
        """A process's environment: the launcher's, with the components' password when the
        router demands one (read by genomz.runtime.process, never written in the run folder)."""
        env = {k: v for k, v in os.environ.items() if k != PASSWORD_ENV}
        z = self.d.zenoh
        if z.users and z.component_user:
            env[PASSWORD_ENV] = z.users[z.component_user]
        return env

    def _wait_alive(self, spec: ProcessSpec) -> None:
        assert self.client is not None
        deadline = time.monotonic() + self.alive_timeout_s
        missing = list(spec.components)
        while missing:
            r = self.running[spec.name]
            if r.proc is not None and r.proc.poll() is not None:
                raise LaunchError(f"process {spec.name} exited with {r.proc.returncode} before "
                                  f"{', '.join(missing)} came up\n{self._tail(r)}")
            if time.monotonic() > deadline:
                raise LaunchError(f"{', '.join(missing)} (process {spec.name}) did not come up "
                                  f"within {self.alive_timeout_s:.0f} s\n{self._tail(r)}")
            alive = set(self.client.components(timeout_s=0.5))
            missing = [c for c in missing if c not in alive]
            if missing:
                time.sleep(0.1)
        self.running[spec.name].alive_at = time.time()

    def _tail(self, r: Running, lines: int = 10) -> str:
        try:
            text = r.log_file.read_text().splitlines()[-lines:]
        except OSError:
            return "  (no log)"
        return "\n".join(f"  | {line}" for line in text) or "  (empty log)"

    def _supervise(self) -> None:
        """Restart processes that exit, per policy, with backoff."""
        while not self._stop.wait(0.1):
            for r in list(self.running.values()):
                if r.stopping or r.proc is None or r.proc.poll() is None or r.status == "gone":
                    continue
                code = r.proc.returncode
                wanted = r.spec.restart == "always" or (r.spec.restart == "on-failure" and code != 0)
                if not wanted or r.restarts >= r.spec.max_restarts:
                    r.history.append(f"exited {code}, not restarted")
                    self._say(f"process {r.spec.name} exited with {code}; not restarted "
                              f"({r.restarts}/{r.spec.max_restarts} restarts, policy {r.spec.restart})")
                    r.status = "gone"
                    self._write_status()
                    continue
                delay = BACKOFF_S[min(r.restarts, len(BACKOFF_S) - 1)]
                self._say(f"process {r.spec.name} exited with {code}; restart {r.restarts + 1}/"
                          f"{r.spec.max_restarts} in {delay:.1f} s")
                if self._stop.wait(delay):
                    return
                r.restarts += 1
                r.history.append(f"exited {code}, restarted")
                self._spawn(r)
                self._write_status()

    def _write_status(self) -> None:
        """``<run>/status.json``: what runs now (written once all is up, and at each restart)."""
        status = {n: {"pid": r.proc.pid if r.proc else None, "host": r.spec.host,
                      "components": r.spec.components, "restarts": r.restarts, "status": r.status}
                  for n, r in self.running.items()}
        tmp = self.run_dir / "status.json.tmp"
        with contextlib.suppress(OSError):  # a full run folder: the run goes on without it
            tmp.write_text(json.dumps(status, indent=1))
            tmp.replace(self.run_dir / "status.json")

    def _print_table(self) -> None:
        rows = [("process", "pid", "host", "components", "restart")]
        for r in self.running.values():
            rows.append((r.spec.name, str(r.proc.pid if r.proc else "-"), r.spec.host,
                         ", ".join(r.spec.components), f"{r.spec.restart} (max {r.spec.max_restarts})"))
        widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
        self._say(f"deployment {self.d.file.name}: namespace {self.d.namespace}, clock {self.d.clock_text()}, "
                  f"{'router' if self.d.zenoh.router else 'peers on loopback'}; logs in {self.run_dir}")
        for row in rows:
            self._say("  " + "  ".join(c.ljust(w) for c, w in zip(row, widths)))
        placement = self.cpus.text()
        if placement:
            self._say("  " + placement)
        if self.cpu_latency:
            self._say("  cpu latency: " + self.cpu_latency.text)

    # -- recording, clock, mission --------------------------------------------------------
    def _run_dir_is_usable(self) -> bool:
        """Before anything starts: a run folder that cannot be written, or that holds an earlier
        run's recording or taps (they would be mixed into this one's), is refused in one line."""
        rec = self.d.record
        recording = rec is not None and rec.enabled
        try:
            make_private_dir(self.run_dir)
            probe = self.run_dir / f".genomz-write-test-{os.getpid()}"
            try:
                with open(probe, "wb") as f:
                    f.write(b"\0")
            finally:
                probe.unlink(missing_ok=True)
        except OSError as e:
            self._say(f"launch failed: the run folder {self.run_dir} cannot be written: {disk_error_text(e)}")
            return False
        earlier = [p.name for p in sorted(self.run_dir.glob(f"*{TAP_SUFFIX}"))]
        if recording and (self.run_dir / rec.path).exists():
            earlier.insert(0, rec.path)
        if recording and earlier:
            self._say(f"launch failed: the run folder {self.run_dir} holds an earlier run's recording "
                      f"({', '.join(earlier[:3])}): give another --run-dir, or move them away")
            return False
        return True

    def _start_recorder(self) -> None:
        """Through taps, merged at the end; or in a process of its own that subscribes (in the
        launcher it would take the GIL from the clock master at every message: measured, the
        mission ran 35 % slower). A disk error stops the recording, not the run: the taps and
        the recorder tell the launcher (:meth:`_on_recording_stopped`)."""
        rec = self.d.record
        if rec is None or not rec.enabled:
            return
        path = self.run_dir / rec.path
        self._stop_notices = StopNoticeListener(self.run_dir, self._on_recording_stopped)
        if not rec.by_subscriber:
            self.tap = Tap(self._tap_path("launcher"), rec.topics)
            self._say(f"recording to {path} (each process taps what it publishes; merged at the end)")
            return
        log_file = self.run_dir / "recorder.log"
        self.recorder_log = open(log_file, "w", buffering=1)
        self.recorder = subprocess.Popen(
            [sys.executable, "-m", "genomz.cli", "record", "-o", str(path), "--ns", self.d.namespace,
             "--deployment", str(self.run_dir / "deployment.toml"), "--notice-dir", str(self.run_dir),
             *rec.topics],
            stdout=self.recorder_log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=self._client_env(), preexec_fn=self.cpus.preexec("recorder"))
        deadline = time.monotonic() + self.alive_timeout_s
        while "recording " not in log_file.read_text():
            if self.recorder.poll() is not None or time.monotonic() > deadline:
                raise LaunchError(f"the recorder did not start\n{log_file.read_text()}")
            time.sleep(0.05)
        self._say(f"recording to {path}")

    def _client_env(self) -> dict[str, str]:
        """The environment that lets a genomz client process join this deployment's network."""
        env = dict(os.environ)
        z = self.d.zenoh
        if self.router_port is not None:
            env["GENOMZ_ZENOH_CONNECT"] = f"{'tls' if z.tls else 'tcp'}/127.0.0.1:{self.router_port}"
            if z.component_user:
                env["GENOMZ_ZENOH_USER"] = z.component_user
                env["GENOMZ_ZENOH_PASSWORD"] = z.users.get(z.component_user, "")
            if "root_ca_certificate" in z.tls:
                env["GENOMZ_ZENOH_TLS_ROOT_CA"] = str(self.d.base / z.tls["root_ca_certificate"])
        return env

    def _on_recording_stopped(self, stopped: RecordingStopped) -> None:
        """From the notices' thread: the first disk error is said once, plainly; the mission goes on."""
        with self._lock:
            first = not self.recording_stopped
            self.recording_stopped[stopped.file] = stopped
        if first:
            rec = self.d.record
            assert rec is not None
            first_of = f"; {stopped.file} stopped first" if stopped.file != Path(rec.path).name else ""
            self._say(f"{stopped.line(rec.path)}{first_of}, the mission goes on")

    def _close_stop_notices(self) -> None:
        """Once every writer has stopped: how much the disk error cost."""
        if self._stop_notices is None:
            return
        self._stop_notices.close()
        self._stop_notices = None
        dropped = {f: s.dropped for f, s in self.recording_stopped.items() if s.dropped}
        if dropped:
            self._say(f"recording: {sum(dropped.values())} messages dropped after the disk error ("
                      + ", ".join(f"{f} {n}" for f, n in dropped.items()) + ")")

    def _stop_recorder(self) -> None:
        if self.recorder is None:
            return
        if self.recorder.poll() is None:
            time.sleep(RECORDER_DRAIN_S)
            self.recorder.send_signal(signal.SIGINT)
            try:
                self.recorder.wait(30)
            except subprocess.TimeoutExpired:
                self.recorder.kill()
                self.recorder.wait()
        with contextlib.suppress(OSError):
            self.recorder_log.close()
        self._close_stop_notices()

    def _tap_path(self, name: str) -> Path:
        return self.run_dir / f"{name}{TAP_SUFFIX}"

    def _merge_taps(self) -> None:
        """Every process has stopped (its tap closed or cut short): one MCAP file of them all."""
        if self.tap is None:
            return
        self.tap.close()
        self._close_stop_notices()
        rec = self.d.record
        assert rec is not None
        taps = [t for t in [self.tap.path, *(self._tap_path(n) for n in self.running)] if t.exists()]
        path = self.run_dir / rec.path
        try:
            stats = merge_taps(taps, path, self.d.namespace, rec.topics,
                               metadata={META_DEPLOYMENT: {"path": str(self.run_dir / "deployment.toml"),
                                                           "text": self.d.text}},
                               command=shlex.join(["genomz", *sys.argv[1:]]))
        except (OSError, ValueError) as e:
            reason = disk_error_text(e) if isinstance(e, OSError) else str(e)
            self._say(f"recording: merging the taps into {path} failed ({reason}); they stay in "
                      f"{self.run_dir} (genomz merge {self.run_dir} once there is room)")
            return
        for t in taps:
            with contextlib.suppress(OSError):
                t.unlink()
        self._say(f"recorded {stats.total} messages on {len(stats.messages)} channels into {path}")
        for damage in stats.damage:
            self._say(f"recording: {damage}: merged what came before")

    def _mark_cpu(self) -> None:
        pids = {n: r.proc.pid for n, r in self.running.items() if r.proc is not None}
        if self.recorder is not None:
            pids["recorder"] = self.recorder.pid
        pids["launcher"] = os.getpid()  # the router and the clock master
        self._cpu_marks.append((time.monotonic(), {n: (pid, cpu_time_s(pid)) for n, pid in pids.items()}))

    def _cpu_while_running(self) -> dict | None:
        """CPU seconds each process used between the clock's start and the run's stop (None for
        a process restarted in between), and the wall time between the two."""
        if len(self._cpu_marks) != 2:
            return None
        (t0, start), (t1, end) = self._cpu_marks

        def used(name: str) -> float | None:
            (pid0, cpu0), (pid1, cpu1) = start.get(name, (None, None)), end[name]
            return round(cpu1 - cpu0, 3) if pid0 == pid1 and None not in (cpu0, cpu1) else None

        return {"wall_s": round(t1 - t0, 3), "cpu_s": {n: used(n) for n in end}}

    def _start_clock(self) -> None:
        self._mark_cpu()
        if self.d.clock != "lockstep":
            return
        assert self.client is not None and self.d.rate_hz
        self.master = ClockMaster(self.client.session, self.d.namespace, list(self.d.components),
                                  self.d.rate_hz, pace=self.d.pace, log=self._say, link=self.clock_link,
                                  tap=self.tap, stuck_after_s=self.d.stuck_after_s).start()

    def _raise_if_clock_stuck(self) -> None:
        if self.master is not None and self.master.stuck is not None:
            raise ClockStuck(self.master.stuck)

    def _run_mission(self) -> int:
        m = self.d.mission
        assert m is not None and self.client is not None
        comp, _, service = m.call.partition(".")
        self._ran = True
        proxy = self.client.component(comp, timeout=5)
        self._say(f"mission: {m.call}({', '.join(f'{k}={v!r}' for k, v in m.args.items())})")
        started = time.monotonic()
        try:
            reply = proxy.call(service, wait=False, **m.args)
            with self._progress_printer(m.progress):
                self._start_clock()  # in lockstep, the mission is queued before tick 0: same run every time
                outcome = (reply.wait(timeout=m.timeout_s, on_progress=self._raise_if_stopped)
                           if isinstance(reply, genomz.Request) else reply)
        except RemoteError as e:
            wall_s = _since(started)
            self.mission_outcome = {"status": "error", "exception": e.name, "detail": e.detail, "wall_s": wall_s}
            self._say(f"mission failed after {wall_s:.1f} s: {e}")
            return EXIT_MISSION_FAILED
        except (NoAnswer, TimeoutError) as e:
            self.mission_outcome = {"status": "error", "exception": type(e).__name__, "detail": str(e),
                                    "wall_s": _since(started)}
            self._say(f"mission failed: {e}")
            return EXIT_MISSION_FAILED
        wall_s = _since(started)
        self.mission_outcome = {"status": "done", "output": outcome, "wall_s": wall_s}
        self._say(f"mission done in {wall_s:.1f} s: {outcome}")
        return EXIT_OK

    def _progress_printer(self, progress: ProgressSpec | None) -> contextlib.AbstractContextManager:
        """Progress lines while the mission runs (``[mission] progress``), or nothing."""
        if progress is None:
            return contextlib.nullcontext()
        assert self.client is not None
        return ProgressPrinter(self.client, progress, self._say, simulated=self.d.clock == "lockstep")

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
            if self.running and all(r.status == "gone" for r in self.running.values()):
                self._say("every process has exited")
                return EXIT_LAUNCH_FAILED
        return EXIT_OK

    # -- shutdown --------------------------------------------------------------------------
    def _shutdown(self) -> None:
        if len(self._cpu_marks) == 1:
            self._mark_cpu()
        self._stop.set()
        if self.master is not None:
            self.master.stop()
        for r in self.running.values():
            r.stopping = True
        self._kill_components()
        self._terminate_stragglers()
        self._stop_recorder()  # last: what the components sent before they went is still in flight to it
        self._merge_taps()
        if self.client is not None:
            self.client.close()
        if self.router is not None:
            self.router.close()

    def _kill_components(self) -> None:
        """Ask the components of the processes we started to stop (only those: one of the same
        name elsewhere is someone else's)."""
        ours = {c for r in self.running.values() if r.proc is not None for c in r.spec.components}
        if self.client is None or not ours:
            return
        alive = set(self.client.components(timeout_s=0.5))
        for name in sorted(ours):
            if name in alive:
                try:
                    self.client.component(name, timeout=0.5).kill()
                except (NoAnswer, RemoteError, ValueError):
                    pass

    def _terminate_stragglers(self) -> None:
        procs = [r for r in self.running.values() if r.proc is not None]
        for sig, grace in ((None, GRACE_S), (signal.SIGTERM, GRACE_S), (signal.SIGKILL, GRACE_S)):
            live = [r for r in procs if r.proc.poll() is None]
            if not live:
                break
            for r in live:
                if sig is not None:
                    r.proc.send_signal(sig)
            end = time.monotonic() + grace
            while time.monotonic() < end and any(r.proc.poll() is None for r in live):
                time.sleep(0.05)
        for r in procs:
            r.proc.wait()
            if r.log:
                r.log.close()

    def _write_summary(self, code: int) -> None:
        summary = {
            "deployment": str(self.d.file), "namespace": self.d.namespace, "exit_code": code,
            "mission": self.mission_outcome,
            "processes": {n: {"restarts": r.restarts, "history": r.history, "pids": r.pids,
                              "started": r.started, "alive_at": r.alive_at,
                              "last_exit": r.proc.returncode if r.proc else None}
                          for n, r in self.running.items()},
            "ticks": self.master.tick if self.master else None,
            "cpu_while_running": self._cpu_while_running(),
            "cpus": {"usable": self.cpus.usable, "pinned": self.cpus.pinned()},
            "cpu_latency": self.cpu_latency.text if self.cpu_latency else None,
        }
        path = self.run_dir / "launch.json"
        try:
            path.write_text(json.dumps(summary, indent=1, default=str))
        except OSError as e:
            self._say(f"{path} not written: {disk_error_text(e)}")
        restarts = {n: r.restarts for n, r in self.running.items() if r.restarts}
        if restarts:
            self._say("restarts: " + ", ".join(f"{n} {k}" for n, k in restarts.items()))
