"""One deployment process: host several components on one zenoh session.

    python -m genomz.process PLAN.json

The launcher (:mod:`genomz.deploy`) writes the plan: the namespace, the clock, the zenoh
settings and, per component, its spec, parameters, in-port connections and drivers. The
process runs until SIGINT/SIGTERM or until every component it hosts was killed.

This is where the runtime meets the rest of genomz, the one composition root: it composes the
hosts with the session, their clock, the recording (a :class:`~genomz.record.tap.Tap` handed to
them as their sink), the signals and the scheduling of the exec tasks, none of which the runtime
itself imports. ``genomz run`` hosts its one component through :func:`run_plan` too, with a
:class:`Front` of its own (its lines, and its refusal of a name already alive).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

import zenoh

from genomz.model import Component
from genomz.record.tap import Tap
from genomz.runtime.host import ComponentHost
from genomz.runtime.loader import load_component
from genomz.runtime.scheduling import TaskScheduling
from genomz.signals import forward_signals
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES, ZenohSettings, open_session

__all__ = ["ProcessPlan", "ComponentPlan", "Front", "DeploymentFront", "run_plan", "task_scheduling", "PASSWORD_ENV"]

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


class Front(Protocol):
    """What a process tells whoever started it, and what it asks them: the launcher's processes
    (:class:`DeploymentFront`) and ``genomz run`` each have their own."""

    def admit(self, session: zenoh.Session, ns: str, comp: Component) -> bool:
        """Whether ``comp`` may be hosted (False: the process hosts nothing and exits 1)."""

    def log(self, comp: str) -> Callable[[str], None]:
        """Where the host of ``comp`` writes its lines."""

    def up(self, host: ComponentHost) -> None:
        """``host`` started."""

    def down(self, hosts: list[ComponentHost]) -> None:
        """Every host was shut down."""


class DeploymentFront:
    """A deployment process's lines on stderr, ``[PROCESS/COMP] ...``; it hosts what it is given
    (the launcher checked the namespace)."""

    def __init__(self, plan: ProcessPlan):
        self._plan = plan

    def admit(self, session: zenoh.Session, ns: str, comp: Component) -> bool:
        return True

    def log(self, comp: str) -> Callable[[str], None]:
        return lambda msg: print(f"[{self._plan.name}/{comp}] {msg}", file=sys.stderr, flush=True)

    def up(self, host: ComponentHost) -> None:
        print(f"[{self._plan.name}] {host.component.name} up ({self._plan.clock})", file=sys.stderr, flush=True)

    def down(self, hosts: list[ComponentHost]) -> None:
        pass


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


def run_plan(plan: ProcessPlan, components: list[Component] | None = None, front: Front | None = None) -> int:
    """Host the plan's components (``components``: already loaded, one per :attr:`ProcessPlan.components`;
    None: loaded from their specs) on one session, until SIGINT/SIGTERM or until every one was
    killed; 0, or 1 when ``front`` refused one."""
    front = front or DeploymentFront(plan)
    scheduling = task_scheduling(plan)
    loaded = components if components is not None else [load_component(c.spec, Path(c.base)) for c in plan.components]
    session = open_session(_zenoh_settings(plan))
    hosts: list[ComponentHost] = []
    tap = Tap(plan.tap["path"], plan.tap.get("key_exprs", [])) if plan.tap else None
    stop = threading.Event()
    restore_signals = forward_signals([signal.SIGTERM], lambda _: stop.set())
    try:
        for c, comp in zip(plan.components, loaded):
            if not front.admit(session, plan.ns, comp):
                return 1
            host = ComponentHost(comp, ns=plan.ns, params=c.params, connections=c.connections,
                                 drivers=c.drivers, clock=plan.clock, session=session,
                                 scheduling=scheduling,
                                 clock_link=plan.clock_link,
                                 sink=tap, max_payload_bytes=c.max_payload_bytes,
                                 log=front.log(comp.name))
            hosts.append(host.start())
            front.up(host)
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
    front.down(hosts)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m genomz.process PLAN.json", file=sys.stderr)
        return 2
    return run_plan(ProcessPlan.from_json(Path(args[0]).read_text()))


if __name__ == "__main__":
    sys.exit(main())
