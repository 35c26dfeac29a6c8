"""One deployment process: host several components on one zenoh session.

    python -m genomz.process PLAN.json

The launcher (:mod:`genomz.deploy`) writes the plan: the namespace, the clock, the zenoh
settings and, per component, its spec, parameters, in-port connections and drivers. The
process runs until SIGINT/SIGTERM or until every component it hosts was killed.

This is where the runtime meets the rest of genomz: it composes the hosts with the recording
(a :class:`~genomz.record.tap.Tap` handed to them as their sink), the signals and the
scheduling of the exec tasks, none of which the runtime itself imports.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from genomz.record.tap import Tap
from genomz.runtime.host import ComponentHost
from genomz.runtime.loader import load_component
from genomz.runtime.scheduling import TaskScheduling
from genomz.signals import forward_signals
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES, ZenohSettings, open_session

__all__ = ["ProcessPlan", "ComponentPlan", "run_plan", "PASSWORD_ENV"]

PASSWORD_ENV = "GENOMZ_ZENOH_PASSWORD"
"""Where the launcher puts the components' password: the plan names the user, never the password."""
PASSWORD_KEY = "transport/auth/usrpwd/password"


@dataclass
class ComponentPlan:
    spec: str
    base: str = "."
    params: dict[str, Any] = field(default_factory=dict)
    connections: dict[str, str] = field(default_factory=dict)
    drivers: dict[str, Any] = field(default_factory=dict)
    max_payload_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES
    """The largest request or in-port sample the component decodes."""


@dataclass
class ProcessPlan:
    name: str
    ns: str
    clock: str = "realtime"
    realtime_priority: int | None = None
    """SCHED_FIFO priority of the periodic exec tasks (realtime clock), None: the normal scheduler."""
    zenoh: dict[str, Any] = field(default_factory=dict)
    components: list[ComponentPlan] = field(default_factory=list)
    clock_link: str | None = None
    """Lockstep: the master's link address on this machine (genomz.runtime.lockstep.link)."""
    tap: dict[str, Any] | None = None
    """``{"path": ..., "key_exprs": [...]}``: record what this process publishes there
    (genomz.record.tap), for the launcher to merge."""
    task_cpus: list[int] | None = None
    """The cores the execution tasks' threads run on; None: the process's own (``[cpus]``)."""

    @classmethod
    def from_json(cls, text: str) -> "ProcessPlan":
        raw = json.loads(text)
        raw["components"] = [ComponentPlan(**c) for c in raw.get("components", [])]
        return cls(**raw)

    def to_json(self) -> str:
        from dataclasses import asdict

        return json.dumps(asdict(self), indent=1)


def _log(process: str, comp: str):
    return lambda msg: print(f"[{process}/{comp}] {msg}", file=sys.stderr, flush=True)


def _zenoh_settings(plan: ProcessPlan) -> ZenohSettings | None:
    """The plan's settings, with the password from the environment when the plan names a user."""
    if not plan.zenoh:
        return None
    settings = ZenohSettings(**plan.zenoh)
    if "transport/auth/usrpwd/user" in settings.extra and PASSWORD_ENV in os.environ:
        settings.extra[PASSWORD_KEY] = json.dumps(os.environ[PASSWORD_ENV])
    return settings


def task_scheduling(plan: ProcessPlan) -> TaskScheduling:
    """How the plan's exec tasks run; ValueError for a bad priority, or one with the lockstep
    clock (its ticks wait for every task: there are no deadlines to keep)."""
    scheduling = TaskScheduling(plan.realtime_priority, plan.task_cpus)
    if scheduling.priority is not None and plan.clock not in (None, "realtime"):
        raise ValueError("realtime_priority is for the realtime clock (lockstep needs no deadlines kept)")
    return scheduling


def run_plan(plan: ProcessPlan) -> int:
    scheduling = task_scheduling(plan)
    session = open_session(_zenoh_settings(plan))
    hosts: list[ComponentHost] = []
    tap = Tap(plan.tap["path"], plan.tap.get("key_exprs", [])) if plan.tap else None
    stop = threading.Event()
    restore_signals = forward_signals([signal.SIGTERM], lambda _: stop.set())
    try:
        for c in plan.components:
            comp = load_component(c.spec, Path(c.base))
            host = ComponentHost(comp, ns=plan.ns, params=c.params, connections=c.connections,
                                 drivers=c.drivers, clock=plan.clock, session=session,
                                 scheduling=scheduling,
                                 clock_link=plan.clock_link,
                                 sink=tap, max_payload_bytes=c.max_payload_bytes,
                                 log=_log(plan.name, comp.name))
            hosts.append(host.start())
            print(f"[{plan.name}] {comp.name} up ({plan.clock})", file=sys.stderr, flush=True)
        while not stop.wait(0.2):
            if all(h.stopped.is_set() for h in hosts):
                break
    except KeyboardInterrupt:
        pass
    finally:
        for h in reversed(hosts):
            h.shutdown()
        if tap is not None:
            tap.close()
        session.close()
        restore_signals()
    return 0


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m genomz.process PLAN.json", file=sys.stderr)
        return 2
    return run_plan(ProcessPlan.from_json(Path(args[0]).read_text()))


if __name__ == "__main__":
    sys.exit(main())
