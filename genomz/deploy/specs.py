"""The deployment model: plain dataclasses of what a validated deployment file says
(:func:`genomz.deploy.model.load` builds them, :func:`genomz.deploy.resolve.resolve` adds the
components' declarations; see ``docs/deployment.md``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from genomz.deploy.reader import Reader
from genomz.model import Component
from genomz.transport import DEFAULT_MAX_PAYLOAD_BYTES

__all__ = ["Deployment", "ProcessSpec", "ComponentSpec", "ZenohSpec", "MissionSpec", "ProgressSpec", "RecordSpec", "FoxgloveSpec",
           "Cores", "RESTART_POLICIES", "RECORD_MODES"]

RESTART_POLICIES = ("never", "on-failure", "always")


@dataclass
class ComponentSpec:
    name: str
    spec: str
    params: dict[str, Any] = field(default_factory=dict)
    connections: dict[str, str] = field(default_factory=dict)
    drivers: dict[str, Any] = field(default_factory=dict)
    declaration: Component | None = None
    """Its declaration, once resolved (:func:`genomz.deploy.resolve.resolve`)."""
    max_payload_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES
    """The largest request or in-port sample the component decodes."""
    path: Path | None = None
    """The file the spec was found in, once resolved (None: a module name); the deployment's
    processes load that file."""


@dataclass
class ProcessSpec:
    name: str
    components: list[str]
    restart: str = "never"
    max_restarts: int = 3
    after: list[str] = field(default_factory=list)
    host: str = "127.0.0.1"
    """The address this process's zenoh session binds to (127.0.0.x stand in for hosts)."""


@dataclass
class ZenohSpec:
    router: bool = False
    listen: list[str] = field(default_factory=lambda: ["tcp/127.0.0.1:0"])
    connect: list[str] = field(default_factory=list)
    users: dict[str, str] = field(default_factory=dict)
    """user -> password; with users, every session must authenticate to the router."""
    acl: dict[str, list[str]] = field(default_factory=dict)
    """user -> rights among read, call, write; components' own user has all."""
    component_user: str | None = None
    tls: dict[str, str] = field(default_factory=dict)


@dataclass
class MissionSpec:
    call: str
    args: dict[str, Any] = field(default_factory=dict)
    timeout_s: float | None = None
    progress: ProgressSpec | None = None


@dataclass
class ProgressSpec:
    """``[mission] progress``: while the mission runs, the launcher prints a line each time one
    of ``fields`` of out port ``port`` (``COMPONENT/PORT``, a struct) changes."""

    port: str
    fields: list[str]


RECORD_MODES = ("taps", "subscriber")


@dataclass
class RecordSpec:
    enabled: bool = True
    path: str = "session.mcap"
    topics: list[str] = field(default_factory=list)
    mode: str = "taps"
    """``taps``: every process records what it publishes, merged at the end (genomz.record.tap);
    ``subscriber``: a recorder process subscribes to the namespace, as ``genomz record`` does
    (it also records what publishers outside the deployment send)."""

    @property
    def by_subscriber(self) -> bool:
        return self.enabled and self.mode == "subscriber"


@dataclass(frozen=True)
class Cores:
    """Where a pinned process's threads run, as indices among the usable cores: its execution
    tasks' threads on ``tasks``, its other threads (Zenoh's, the main thread, the tap's) on
    ``others``. A plain list in ``[cpus]`` gives both."""

    tasks: tuple[int, ...]
    others: tuple[int, ...]

    @property
    def split(self) -> bool:
        return self.tasks != self.others


@dataclass(frozen=True)
class FoxgloveSpec:
    """``[foxglove]``: ``view`` names the application module that says what the robot looks like
    (:mod:`genomz.foxglove.view`); with a ``port``, the launcher serves the namespace to
    Foxglove on ``host:port`` while the deployment runs. Who may do what there: docs/deployment.md,
    "[foxglove]"."""
    port: int | None = None
    host: str = "127.0.0.1"
    view: str | None = None
    allow_remote: bool = False
    """Whether ``host`` may be an address other hosts reach."""
    origins: tuple[str, ...] = ()
    """Web origins allowed to connect besides the Foxglove app's."""
    allow_services: tuple[str, ...] = ()
    """``SERVICE`` or ``COMPONENT/SERVICE``: of those not served by default (``kill``,
    ``connect_port``), the ones served."""
    deny_services: tuple[str, ...] = ()
    """Services never served."""
    anonymous: tuple[str, ...] = ()
    """Under an ACL, the rights of a client without a token: none, or ``read``."""
    user: str | None = None
    """Under an ACL, the user whose token the launcher puts in the URL it prints."""


@dataclass
class Deployment:
    file: Path
    text: str
    """The file's text with every password replaced by :data:`~genomz.deploy.reader.REDACTED`: what is copied into the
    run folder and recordings (the passwords themselves are in :attr:`zenoh`)."""
    namespace: str
    clock: str
    rate_hz: float | None
    pace: float | None
    zenoh: ZenohSpec
    processes: list[ProcessSpec]
    components: dict[str, ComponentSpec]
    mission: MissionSpec | None
    record: RecordSpec | None
    report: str | None = None
    """A module whose ``report(run_dir, deployment, outcome)`` runs after the deployment stopped."""
    realtime_priority: int | None = None
    """``clock.priority``: SCHED_FIFO priority of every periodic exec task (realtime clock)."""
    cpus: dict[int, dict[str, Cores]] = field(default_factory=dict)
    """``[cpus]``: for a machine with that many usable cores, the cores (indices among the
    usable ones) each named process, the ``launcher`` and the ``recorder`` are pinned to."""
    cpu_latency_us: int | None = None
    """``clock.cpu_latency_us``: the longest wake-up from idle the CPUs may take while the
    deployment runs (Linux's CPU latency QoS, held by the launcher); None: no request."""
    max_payload_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES
    """The deployment-wide bound on requests and in-port samples (a component may set its own)."""
    stuck_after_s: float | None = None
    """``clock.stuck_after_s``: wall seconds a lockstep tick may wait for a report before the
    run ends, naming whom it waited for (None: the clock master's default, filled in when resolved)."""
    foxglove: FoxgloveSpec | None = None
    """``[foxglove]``: the Foxglove server the launcher starts, if any."""
    namespace_from: str | None = None
    """Where :attr:`namespace` came from when not from the file: ``--ns`` or ``$GENOMZ_NS``."""
    project: Path = field(default_factory=Path.cwd)
    """The folder its specs, codels and modules are imported from (:mod:`genomz.deploy.project`)."""
    reader: Reader | None = field(default=None, repr=False, compare=False)
    """Where its keys are in the file, for the refusals of the resolution step."""
    wires: list = field(default_factory=list)
    """Who reads whom, as the file says it (:class:`genomz.deploy.wiring.Wire`: where, for the
    resolution step's checks against the declarations)."""

    def namespace_text(self) -> str:
        """``h2bis``, or ``eco2 (from --ns)`` when the command line gave it."""
        return self.namespace + (f" (from {self.namespace_from})" if self.namespace_from else "")

    @property
    def base(self) -> Path:
        return self.file.parent

    def clock_text(self) -> str:
        """The clock in words: ``lockstep at 200 Hz``, ``realtime``, ``realtime (SCHED_FIFO 20)``."""
        if self.clock == "lockstep":
            return f"lockstep at {self.rate_hz:g} Hz"
        return "realtime" + (f" (SCHED_FIFO {self.realtime_priority})" if self.realtime_priority else "")

    def process_of(self, component: str) -> ProcessSpec:
        return next(p for p in self.processes if component in p.components)

    def start_order(self) -> list[ProcessSpec]:
        """Processes in an order that honours ``after`` (validated acyclic): each time, the first
        in the file of those whose ``after`` have all started."""
        done: set[str] = set()
        order: list[ProcessSpec] = []
        pending = list(self.processes)
        while pending:
            ready = next(p for p in pending if done.issuperset(p.after))
            done.add(ready.name)
            order.append(ready)
            pending.remove(ready)
        return order
