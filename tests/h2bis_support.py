"""Helpers for the H2bis tests: the twin and the components, each in its own process, in lockstep
with a clock master in the test (or in realtime), and everything stopped afterwards."""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import genomz
from genomz.deploy.wiring import file_wiring
from genomz.runtime.lockstep import ClockMaster
from genomz.process import ComponentPlan, ProcessPlan
from tests.support import ROOT, unique_ns, wait_for  # noqa: F401 (wait_for: for the H2bis tests)

TWIN = "components/twin.py"
LOCOMOTION = "components/locomotion.py"
ARM = "components/arm.py"
FORCE = "components/force.py"
TICK_HZ = 200.0
"""The lockstep rate: one tick = one twin tick = 5 ms."""
TICK_S = 1.0 / TICK_HZ
STARTUP_S = 30.0
SUBSCRIPTION_SETTLE_S = 0.3
"""Time for a new subscription to reach the publishers of other processes."""
ROBOT_WIRING = file_wiring(ROOT / "deploy" / "components.toml")
"""Who reads whom in the robot: what a hosted component reads unless its plan says otherwise."""


@dataclass
class Deployment:
    ns: str
    client: genomz.Client
    proxies: dict[str, genomz.ComponentProxy]
    procs: dict[str, subprocess.Popen]
    master: ClockMaster | None
    logs: Path

    def __getitem__(self, name: str) -> genomz.ComponentProxy:
        return self.proxies[name]

    def log_text(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}" for p in sorted(self.logs.glob("*.log")))

    def run_ticks(self, ticks: int, timeout_s: float = 60.0) -> None:
        """Lockstep: let the master publish ``ticks`` more ticks and wait until all are done."""
        assert self.master is not None
        target = self.master.tick + ticks
        self.master.resume(ticks)
        assert self.master.wait_tick(target - 1, timeout_s), f"tick {target - 1} not reached\n{self.log_text()}"

    def sim_time_s(self) -> float:
        assert self.master is not None
        return self.master.tick * TICK_S


def plan_file(folder: Path, ns: str, clock: str, name: str, component: ComponentPlan) -> Path:
    """The plan hosting ``component`` as ``name``, wired as in the robot (:data:`ROBOT_WIRING`) but
    for the connections it gives."""
    wired = {**ROBOT_WIRING.get(name, {}), **component.connections}
    plan = ProcessPlan(name=f"p_{name}", ns=ns, clock=clock,
                       components=[dataclasses.replace(component, base=str(ROOT), connections=wired)])
    path = folder / f"{name}.json"
    path.write_text(plan.to_json())
    return path


@contextmanager
def deployment(tmp_path: Path, prefix: str, hosted: dict[str, ComponentPlan], clock: str = "lockstep",
               paused: bool = True) -> Iterator[Deployment]:
    """Host each component (name: plan) in its own process; under lockstep a clock master
    (200 Hz, as fast as the CPUs allow) is created, paused unless ``paused=False``
    (``run_ticks`` steps it)."""
    ns = unique_ns(prefix)
    logs = tmp_path / f"logs_{ns}"
    logs.mkdir()
    procs: dict[str, subprocess.Popen] = {}
    for name, component in hosted.items():
        with open(logs / f"{name}.log", "w") as out:
            procs[name] = subprocess.Popen(
                [sys.executable, "-m", "genomz.process", str(plan_file(logs, ns, clock, name, component))],
                cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
    client = genomz.connect(ns=ns)
    master = None
    proxies: dict[str, genomz.ComponentProxy] = {}
    try:
        for name in hosted:
            try:
                proxies[name] = client.component(name, timeout=STARTUP_S)
            except genomz.NoAnswer:
                raise AssertionError(f"{name} did not come up\n" + Deployment(
                    ns, client, proxies, procs, None, logs).log_text()) from None
        if clock == "lockstep":
            master = ClockMaster(client.session, ns, list(hosted), rate_hz=TICK_HZ)
            master.start(ticks=0 if paused else None)
        yield Deployment(ns, client, proxies, procs, master, logs)
    finally:
        if master is not None:
            master.stop()
        stop_all(client, proxies, procs)
        client.close()


def stop_all(client: genomz.Client, proxies: dict[str, genomz.ComponentProxy],
             procs: dict[str, subprocess.Popen]) -> None:
    """The kill service first, then SIGINT and SIGKILL by pid for what still runs."""
    for name, proxy in proxies.items():
        if procs[name].poll() is None:
            try:
                proxy.kill()
            except (genomz.NoAnswer, genomz.RemoteError):
                pass
    for proc in procs.values():
        for sig in (None, signal.SIGINT, signal.SIGKILL):
            if proc.poll() is not None:
                break
            if sig is not None:
                proc.send_signal(sig)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                pass


class PortLog:
    """Every sample of some remote out ports, as raw bytes and decoded, in arrival order."""

    def __init__(self, client: genomz.Client, ports: list[str]):
        from genomz.transport import port_key, unpack_sample

        self._unpack = unpack_sample
        self._lock = threading.Lock()
        self.raw: dict[str, list[bytes]] = {p: [] for p in ports}
        self._subs = [client.session.declare_subscriber(port_key(client.ns, *p.split("/")), self._on(p))
                      for p in ports]
        time.sleep(SUBSCRIPTION_SETTLE_S)

    def _on(self, name: str) -> Callable:
        def on_sample(sample) -> None:
            with self._lock:
                self.raw[name].append(sample.payload.to_bytes())
        return on_sample

    def samples(self, name: str) -> list[tuple[float, int, Any]]:
        with self._lock:
            return [self._unpack(b) for b in self.raw[name]]

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
