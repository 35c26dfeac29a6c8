"""A deployment's processes: planned, started in ``after`` order each once those it comes after
are alive, restarted per their policy, and brought down.

Each process logs to ``<run>/<process>.log``; a timeout names who did not come up, with its
last log lines. A process that exits is restarted per its policy, with backoff, at most
``max_restarts`` times. Children die with the launcher (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, TextIO

from genomz.client import Client, NoAnswer, RemoteError
from genomz.deploy.cpu import CpuPlacement
from genomz.deploy.network import member_settings, process_env, write_owner_only
from genomz.deploy.specs import Deployment, ProcessSpec
from genomz.procs import die_with_parent, stop_processes
from genomz.process import ComponentPlan, ProcessPlan
from genomz.runtime.lockstep.auth import CLOCK_KEY_ENV

__all__ = ["LaunchError", "Running", "log_tail", "Processes", "Supervisor", "child_set_up", "refuse_a_namespace_in_use"]

NAMESPACE_CHECK_S = 0.5
"""How long the launcher looks for components of its own already alive in its namespace."""
GRACE_S = 3.0
BACKOFF_S = (0.5, 1.0, 2.0, 4.0)
LAUNCHER_HOST = "127.0.0.1"
"""A process of this ``host`` runs beside the launcher; 127.0.0.x others stand in for other hosts."""


class LaunchError(RuntimeError):
    pass


def child_set_up(cores: set[int]) -> Callable[[], None]:
    """The child's set-up before exec: die with the launcher, run on ``cores``."""
    def set_up() -> None:
        die_with_parent(signal.SIGTERM)
        os.sched_setaffinity(0, cores)
    return set_up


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

    def tail(self, lines: int = 10) -> str:
        """The last lines of its log, indented, for an error message."""
        return log_tail(self.log_file, lines)


def log_tail(log_file: Path, lines: int = 10) -> str:
    """The last lines of a log, indented, for an error message."""
    try:
        text = log_file.read_text(errors="replace").splitlines()[-lines:]
    except OSError:
        return "  (no log)"
    return "\n".join(f"  | {line}" for line in text) or "  (empty log)"


def refuse_a_namespace_in_use(client: Client, d: Deployment) -> None:
    """Components of ours already alive in our namespace belong to another run: the two would
    read each other's ports and answer each other's requests, and each one's shutdown
    would kill the other's components."""
    ours = set(d.components)
    alive: set[str] = set()
    until = time.monotonic() + NAMESPACE_CHECK_S
    while time.monotonic() < until:  # a fresh session hears of the others' tokens over a while
        alive |= set(client.components(timeout_s=NAMESPACE_CHECK_S))
        time.sleep(0.1)
    taken = sorted(ours & alive)
    if taken:
        raise LaunchError(f"namespace {d.namespace} is in use: {', '.join(taken)} already "
                          f"alive there (another deployment running?); stop it, or launch "
                          f"with --ns OTHER")


class Processes:
    """The deployment's processes, by name, from their plan files to their reaping."""

    def __init__(self, d: Deployment, run_dir: Path, cpus: CpuPlacement, clock_link: str | None,
                 alive_timeout_s: float, clock_key: bytes | None = None):
        self.d = d
        self.run_dir = run_dir
        self.cpus = cpus
        self.clock_link = clock_link
        """Where the clock master and the processes of the launcher's host exchange ticks."""
        self.clock_key = clock_key
        """The run's lockstep key, handed to each process in its environment, never in a file."""
        self.alive_timeout_s = alive_timeout_s
        self.running: dict[str, Running] = {}

    def start(self, client: Client, router_port: int | None, tap_plan: Callable[[str], dict | None]) -> None:
        """Each process in ``after`` order, once those it comes after are alive."""
        refuse_a_namespace_in_use(client, self.d)
        for spec in self.d.start_order():
            self.running[spec.name] = self._prepare(spec, router_port, tap_plan(spec.name))
            self.spawn(self.running[spec.name])
            self._wait_alive(spec, client)

    def _prepare(self, spec: ProcessSpec, router_port: int | None, tap: dict | None) -> Running:
        """Its plan file: its settings keep its user, never its password (:meth:`spawn` hands
        that over in the environment)."""
        settings = member_settings(self.d, router_port, spec.host, self.d.zenoh.component_user)
        plan = ProcessPlan(
            name=spec.name, ns=self.d.namespace, clock=self.d.clock, realtime_priority=self.d.realtime_priority,
            clock_link=self.clock_link if spec.host == LAUNCHER_HOST else None,  # others stand in for hosts
            task_cpus=self.cpus.tasks_of(spec.name),
            tap=tap,
            zenoh=dataclasses.asdict(settings),
            components=[ComponentPlan(spec=str(c.path or c.spec), base=str(self.d.base.resolve()), params=c.params,
                                      connections=c.connections, drivers=c.drivers,
                                      max_payload_bytes=c.max_payload_bytes)
                        for c in (self.d.components[n] for n in spec.components)])
        plan_file = self.run_dir / f"{spec.name}.plan.json"
        write_owner_only(plan_file, plan.to_json())
        return Running(spec, plan_file, self.run_dir / f"{spec.name}.log")

    def spawn(self, r: Running) -> None:
        r.started.append(time.time())
        r.log = open(r.log_file, "a", buffering=1)
        r.proc = subprocess.Popen([sys.executable, "-m", "genomz.process", str(r.plan_file)],
                                  stdout=r.log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                  env=self._env(), preexec_fn=child_set_up(self.cpus.of(r.spec.name)))
        r.pids.append(r.proc.pid)
        r.status = "running"

    def _env(self) -> dict[str, str]:
        env = {k: v for k, v in process_env(self.d).items() if k != CLOCK_KEY_ENV}
        if self.clock_key is not None:
            env[CLOCK_KEY_ENV] = self.clock_key.hex()
        return env

    def _wait_alive(self, spec: ProcessSpec, client: Client) -> None:
        deadline = time.monotonic() + self.alive_timeout_s
        missing = list(spec.components)
        while missing:
            r = self.running[spec.name]
            if r.proc is not None and r.proc.poll() is not None:
                raise LaunchError(f"process {spec.name} exited with {r.proc.returncode} before "
                                  f"{', '.join(missing)} came up\n{r.tail()}")
            if time.monotonic() > deadline:
                raise LaunchError(f"{', '.join(missing)} (process {spec.name}) did not come up "
                                  f"within {self.alive_timeout_s:.0f} s\n{r.tail()}")
            alive = set(client.components(timeout_s=0.5))
            missing = [c for c in missing if c not in alive]
            if missing:
                time.sleep(0.1)
        self.running[spec.name].alive_at = time.time()

    def pids(self) -> dict[str, int]:
        """The pid of each process started, by name."""
        return {n: r.proc.pid for n, r in self.running.items() if r.proc is not None}

    def all_gone(self) -> bool:
        """Whether every process has exited for good (none was started: False)."""
        return bool(self.running) and all(r.status == "gone" for r in self.running.values())

    def stop(self, client: Client | None) -> None:
        """Every component gets ``kill``; stragglers get SIGTERM after a grace period and
        SIGKILL after another; all are reaped."""
        for r in self.running.values():
            r.stopping = True
        self._kill_components(client)
        self._terminate_stragglers()

    def _kill_components(self, client: Client | None) -> None:
        """Ask the components of the processes we started to stop (only those: one of the same
        name elsewhere is someone else's)."""
        ours = {c for r in self.running.values() if r.proc is not None for c in r.spec.components}
        if client is None or not ours:
            return
        alive = set(client.components(timeout_s=0.5))
        for name in sorted(ours):
            if name in alive:
                try:
                    client.component(name, timeout=0.5).kill()
                except (NoAnswer, RemoteError, ValueError):
                    pass

    def _terminate_stragglers(self) -> None:
        procs = [r for r in self.running.values() if r.proc is not None]
        stop_processes([r.proc for r in procs],
                       [(None, GRACE_S), (signal.SIGTERM, GRACE_S), (signal.SIGKILL, GRACE_S)])
        for r in procs:
            if r.log:
                r.log.close()


class Supervisor:
    """Restarts processes that exit, per policy, with backoff, until ``stop`` is set;
    ``on_change`` is called after each change of a process's status."""

    def __init__(self, processes: Processes, stop: threading.Event, say: Callable[[str], None],
                 on_change: Callable[[], None]):
        self.processes = processes
        self._stop = stop
        self._say = say
        self._on_change = on_change

    def run(self) -> None:
        while not self._stop.wait(0.1):
            for r in list(self.processes.running.values()):
                if r.stopping or r.proc is None or r.proc.poll() is None or r.status == "gone":
                    continue
                if not self._restart(r, r.proc.returncode):
                    return

    def _restart(self, r: Running, code: int) -> bool:
        """Restart ``r`` after its backoff, per its policy, or give it up; False: the run stopped
        during the backoff."""
        wanted = r.spec.restart == "always" or (r.spec.restart == "on-failure" and code != 0)
        if not wanted or r.restarts >= r.spec.max_restarts:
            r.history.append(f"exited {code}, not restarted")
            self._say(f"process {r.spec.name} exited with {code}; not restarted "
                      f"({r.restarts}/{r.spec.max_restarts} restarts, policy {r.spec.restart})")
            r.status = "gone"
            self._on_change()
            return True
        delay = BACKOFF_S[min(r.restarts, len(BACKOFF_S) - 1)]
        self._say(f"process {r.spec.name} exited with {code}; restart {r.restarts + 1}/"
                  f"{r.spec.max_restarts} in {delay:.1f} s")
        if self._stop.wait(delay):
            return False
        r.restarts += 1
        r.history.append(f"exited {code}, restarted")
        self.processes.spawn(r)
        self._on_change()
        return True
