"""The nominal mission with no middleware at all, against the same mission as deployed. Not a test.

    .venv/bin/python benchmarks/monolith.py [--pairs 3] [--out DIR] [--profile] [--deployment FILE]

The monolith runs ``deploy/blackboard.toml``'s components (or ``--deployment``'s: the same
components hosted otherwise, say several to a process) (twin, locomotion, arm, force,
supervisor) in one process, one thread: their declarations, ids, drivers and codels as genomz
calls them (:class:`~genomz.runtime.codels.CodelCaller`,
:meth:`~genomz.runtime.task.ExecTask.run_cycle`, :class:`~genomz.runtime.activity.ActivityInstance`),
with in-memory ports instead of Zenoh, and a loop instead of the lockstep clock master: no session, no host process, no
serialization. It keeps lockstep's semantics (docs/architecture.md, "Time and the clock
protocol"): tick ``k`` is at ``k / rate_hz``; each component runs its periodic tasks due at the
tick in declaration order; every in port reads what its writer had at the end of tick ``k - 1``
(out ports are committed once all components ran the tick); GoAndWrite is queued before tick 0,
as the launcher's ``[mission]`` queues it. The run is then the deployed run, bit for bit: the
same ``summary.json`` figures.

What it records (every port sample, kept in memory while the mission runs) is written as a
``session.mcap`` after the mission, and the deployment's report module reads it as it reads a
deployed run's. Log times are the samples' simulated stamps (from the mission's start).

Figures, both of the mission phase only: the deployed run's are its ``launch.json`` (the
mission's ``wall_s``, from the mission call to its reply, and the CPU of every process while
the clock ran); the monolith's, from queuing GoAndWrite to its reply, wall and CPU of its
process (a child of this one). ``--pairs`` runs that many deployed/monolith pairs, interleaved;
one table, then one JSON line. Before it, where the time goes (medians over the pairs), per
deployed process: its CPU, the CPU the monolith spent in that component's cycles (the same
codels on the same data: the difference is what the deployment adds), of that the share of its
port samples (:func:`sample_path_cpu_s`: packing, publishing, tapping and decoding them, done
again here on the run's recorded samples), the codels' time its ``genom_state`` recorded (wall
time), and its threads' CPU from /proc (Zenoh's; Python's in
user space and in the kernel; threads that ended). ``--profile`` adds a cProfile of one more
monolith run; benchmarks/deployed_profile.py samples the deployed processes with py-spy.
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import io
import json
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from genomz.deploy import Deployment, load  # noqa: E402
from genomz.deploy.cpu import cpu_time_s  # noqa: E402
from genomz.deploy.resolve import resolve  # noqa: E402
from genomz.deploy.specs import ComponentSpec  # noqa: E402
from genomz.model import STATE_PORT, Activity, Codel, Component, Port, Throw  # noqa: E402
from genomz.runtime.activity import ActivityInstance, exception_reply  # noqa: E402
from genomz.runtime.codels import CodelCaller, IdsStore  # noqa: E402
from genomz.runtime.drivers import build_drivers, close_drivers  # noqa: E402
from genomz.runtime.lockstep.participant import EPS_S  # noqa: E402
from genomz.runtime.ports import InPort, OutPort  # noqa: E402
from genomz.runtime.task import ExecTask, first_deadline  # noqa: E402
from genomz.transport import Sample, interface_key, pack_sample, port_key  # noqa: E402

__all__ = ["run_monolith", "run_deployed", "summary_hash", "Monolith"]

DEPLOYMENT = ROOT / "deploy" / "blackboard.toml"
UNTIMED_SUMMARY_KEYS = ("wall_time_s", "wall_over_sim")
"""The figures that are the machine's, not the run's: left out of :func:`summary_hash`."""
RUN_TIMEOUT_S = 1800.0
PROFILE_LINES = 25


def summary_hash(summary: dict) -> str:
    """sha256 of the summary's figures (all but the wall times), keys sorted."""
    figures = {k: v for k, v in summary.items() if k not in UNTIMED_SUMMARY_KEYS}
    return hashlib.sha256(json.dumps(figures, sort_keys=True).encode()).hexdigest()


# -- the monolith: in-memory ports, one loop ---------------------------------------------------
class TickClock:
    """The clock the codels and drivers are handed: the loop sets the tick's time."""

    may_drop_samples = False

    def __init__(self) -> None:
        self.t_s = 0.0

    def now_s(self) -> float:
        return self.t_s


class MemoryOutPort(OutPort):
    """An out port without a session: ``write`` validates and stamps as :class:`OutPort` does;
    readers see :attr:`committed`, the last sample as of the end of the previous tick."""

    def __init__(self, decl: Port, now_s: Callable[[], float]):
        self.decl = decl
        self._now_s = now_s
        self._seq = 0
        self._last_sample: Sample | None = None
        self.committed: Sample | None = None
        self.kept: list[Sample] = []
        """Every sample written, for the recording."""

    def write(self, value: Any) -> int:
        value = self.decl.type.validate(value, f"port.{self.decl.name}")
        self._seq += 1
        self._last_sample = sample = Sample(value, self._now_s(), self._seq)
        self.kept.append(sample)
        return self._seq

    def commit(self) -> None:
        """The tick ended: what readers see during the next one."""
        self.committed = self._last_sample

    def close(self) -> None:
        pass


class MemoryInPort(InPort):
    """An in port reading its writer's :attr:`MemoryOutPort.committed` sample (lockstep's pin);
    the writer, in this very process, is always alive."""

    def __init__(self, decl: Port):
        self.decl = decl
        self.source: MemoryOutPort | None = None
        self.remote: str | None = None

    def read(self) -> Sample | None:
        return self.source.committed if self.source is not None else None

    def writer_alive(self) -> bool:
        return True

    def close(self) -> None:
        pass


@dataclass
class Scheduled:
    """A periodic task and its next deadline on the tick grid."""

    task: ExecTask
    deadline_s: float


@dataclass
class InProcess:
    """One component brought up with no host: its ids, ports, drivers and tasks."""

    component: Component
    spec: ComponentSpec
    ids: IdsStore
    ports: dict[str, MemoryOutPort | MemoryInPort]
    drivers: dict[str, Any] = field(default_factory=dict)
    schedule: list[Scheduled] = field(default_factory=list)
    finished: list[ActivityInstance] = field(default_factory=list)

    def caller(self, codel: Codel | None, label: str, clock: TickClock) -> CodelCaller | None:
        if codel is None:
            return None
        return CodelCaller(codel, self.ids, self.ports, clock, f"{self.component.name}: {label}", self.drivers)

    def out_ports(self) -> list[MemoryOutPort]:
        return [p for p in self.ports.values() if isinstance(p, MemoryOutPort)]


def bring_up(spec: ComponentSpec, clock: TickClock, log: Callable[[str], None]) -> InProcess:
    """Ids, ports and drivers as :class:`~genomz.runtime.host.ComponentHost` builds them, tasks
    not started (the loop runs their cycles)."""
    c = spec.declaration
    assert c is not None
    ports: dict[str, MemoryOutPort | MemoryInPort] = {
        p.name: MemoryOutPort(p, clock.now_s) if p.direction == "out" else MemoryInPort(p) for p in c.ports}
    comp = InProcess(c, spec, IdsStore(c, spec.params), ports)
    comp.drivers = build_drivers(c, spec.drivers, ports, clock, log)
    for t in c.tasks:
        if t.period_s is None:
            raise ValueError(f"{c.name}: task {t.name} has no period (the monolith runs periodic tasks only)")
        task = ExecTask(t, clock, None, None, comp.finished.append, log,
                        comp.caller(t.cycle, f"task {t.name} cycle", clock))
        comp.schedule.append(Scheduled(task, first_deadline(clock.now_s(), t.period_s, t.phase_s)))
    return comp


def connect(comps: dict[str, InProcess]) -> None:
    """Each in port to the ``COMP/PORT`` (or ``COMP``) the deployment connects it to."""
    for comp in comps.values():
        for name, port in comp.ports.items():
            source = comp.spec.connections.get(name)
            if isinstance(port, MemoryInPort) and source:
                writer, _, remote = source.partition("/")
                port.source = comps[writer].ports[remote or name]
                port.remote = f"{writer}/{remote or name}"


class Monolith:
    """A deployment's components in this process and thread, stepped tick by tick.

    Built in the deployment's start order, each task's start codel run (an error there is
    raised: the mission needs every task). :meth:`tick` runs one tick as lockstep does: each
    component's due tasks in declaration order (the order of the components does not matter:
    no reader sees this tick's writes), then every out port committed."""

    def __init__(self, d: Deployment, log: Callable[[str], None]):
        assert d.rate_hz
        self.d = d
        self.period_s = 1.0 / d.rate_hz
        self.clock = TickClock()
        self.ticks = 0
        order = [name for p in d.processes for name in p.components]
        self.comps = {name: bring_up(d.components[name], self.clock, log) for name in order}
        connect(self.comps)
        for comp in self.comps.values():
            for t in comp.component.tasks:
                start = comp.caller(t.start, f"task {t.name} start", self.clock)
                if start is not None:
                    start.call()
        self._outs = [p for comp in self.comps.values() for p in comp.out_ports()]
        self._schedules = [(name, comp.schedule) for name, comp in self.comps.items()]
        self.cpu_s = dict.fromkeys(self.comps, 0.0)
        """Per component, the CPU its tasks' cycles took (codels and the task's own bookkeeping)."""

    def queue_mission(self) -> ActivityInstance:
        """The deployment's ``[mission]`` activity, sent before tick 0 as the launcher sends it."""
        m = self.d.mission
        assert m is not None
        comp_name, _, service_name = m.call.partition(".")
        comp = self.comps[comp_name]
        c = comp.component
        s = c.service(service_name)
        assert isinstance(s, Activity)
        states = {st: comp.caller(cd, s.name, self.clock) for cd in s.codels() for st in cd.states}

        def qualify(t: Throw) -> dict:
            return exception_reply(t.name if "::" in t.name else f"{c.name}::{t.name}", **t.detail)

        inst = ActivityInstance(1, s, c.inputs_of(s).validate(dict(m.args), ""), states, qualify,
                                self.clock.now_s(), c.outputs_of(s))
        next(x.task for x in comp.schedule if x.task.name == s.task).submit(inst)
        return inst

    def tick(self) -> None:
        t_s = self.clock.t_s = self.ticks * self.period_s
        for name, schedule in self._schedules:
            cpu0 = time.thread_time()
            for entry in schedule:
                if entry.deadline_s <= t_s + EPS_S:
                    entry.task.run_cycle(t_s)
                    entry.deadline_s += entry.task.decl.period_s
            self.cpu_s[name] += time.thread_time() - cpu0
        for port in self._outs:
            port.commit()
        self.ticks += 1

    def run_until(self, done: ActivityInstance, max_ticks: int) -> None:
        """Tick until ``done`` ended (``RuntimeError`` past ``max_ticks``)."""
        while not done.finished.is_set():
            if self.ticks >= max_ticks:
                raise RuntimeError(f"the mission did not end within {max_ticks} ticks")
            self.tick()

    def samples(self, comp: str, port: str) -> list[Sample]:
        """Every sample out port ``comp/port`` was written."""
        out = self.comps[comp].ports[port]
        assert isinstance(out, MemoryOutPort)
        return out.kept

    def close(self) -> None:
        for comp in self.comps.values():
            close_drivers(comp.drivers)

    def write_session(self, path: Path, started_ns: int) -> int:
        """Every sample the out ports kept, into an MCAP file as the recorder writes one (the
        report reads it), logged at ``started_ns`` plus its simulated stamp: the messages written."""
        from genomz.record.writer import SessionWriter, default_key_exprs

        ns = self.d.namespace
        rows = sorted(((s.timestamp, name, p.decl.name, s) for name, comp in self.comps.items()
                       for p in comp.out_ports() if p.decl.name != STATE_PORT.name for s in p.kept),
                      key=lambda row: row[0])
        writer = SessionWriter(path, ns, default_key_exprs(ns), command="benchmarks/monolith.py")
        for name, comp in self.comps.items():
            writer.add_interface(interface_key(ns, name), comp.component.interface())
        for t_s, comp_name, port_name, s in rows:
            writer.write(port_key(ns, comp_name, port_name), pack_sample(s.timestamp, s.seq, s.value),
                         started_ns + round(t_s * 1e9))
        return writer.finish().total


def mission_in_process(out_dir: Path, profile: bool = False, deployment: Path = DEPLOYMENT) -> dict:
    """The monolith, here: the mission phase timed (and profiled, with ``profile``), then the
    session written and the report run on it."""
    out_dir.mkdir(parents=True, exist_ok=True)
    d = resolve(load(deployment))
    assert d.rate_hz and d.mission is not None
    with open(out_dir / "monolith.log", "w") as logs:
        monolith = Monolith(d, lambda text: print(text, file=logs, flush=True))
        profiler = cProfile.Profile() if profile else None
        started_ns = time.time_ns()
        wall0, cpu0, kernel0 = time.perf_counter(), time.process_time(), os.times().system
        if profiler:
            profiler.enable()
        mission = monolith.queue_mission()
        monolith.run_until(mission, max_ticks=int((d.mission.timeout_s or RUN_TIMEOUT_S) * d.rate_hz))
        if profiler:
            profiler.disable()
        wall_s, cpu_s, kernel_s = time.perf_counter() - wall0, time.process_time() - cpu0, os.times().system - kernel0
        monolith.close()
    outcome = dict(mission.reply or {}, wall_s=round(wall_s, 3))
    messages = monolith.write_session(out_dir / "session.mcap", started_ns)
    result = {"wall_s": round(wall_s, 3), "cpu_s": round(cpu_s, 3), "kernel_s": round(kernel_s, 3), "ticks": monolith.ticks,
              "codel_s": {name: round(spent_s, 3) for name, spent_s in monolith.cpu_s.items()},
              "messages": messages, "outcome": outcome, "summary": run_report(out_dir, d, outcome)}
    if profiler:
        result["profile"] = profile_text(profiler)
    return result


def run_report(out_dir: Path, d: Deployment, outcome: dict) -> dict:
    """The deployment's report module on the run folder, its console table kept out of ours."""
    import contextlib
    import importlib

    assert d.report
    with contextlib.redirect_stdout(io.StringIO()):
        return importlib.import_module(d.report).report(out_dir, d, outcome)


def profile_text(profiler: cProfile.Profile) -> str:
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(PROFILE_LINES)
    return out.getvalue()


# -- the two runs, each a child process -----------------------------------------------------------
def run_monolith(out_dir: Path, profile: bool = False, deployment: Path = DEPLOYMENT) -> dict:
    """The monolith in a child process of its own (a fresh interpreter, as each deployed
    process is): ``{"wall_s", "cpu_s", "summary", ...}`` of its mission phase."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    command = ([sys.executable, str(Path(__file__).resolve()), "--one", str(out_dir), "--deployment", str(deployment)]
               + (["--profile"] if profile else []))
    with open(out_dir / "monolith.out", "w") as out:
        code = subprocess.run(command, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, timeout=RUN_TIMEOUT_S).returncode
    if code != 0:
        raise RuntimeError(f"the monolith exited {code}: {(out_dir / 'monolith.out').read_text()[-500:]}")
    return json.loads((out_dir / "monolith.json").read_text())


def deployed_command(run_dir: Path, deployment: Path = DEPLOYMENT) -> list[str]:
    """``genomz launch`` of the nominal deployment into ``run_dir``, in a namespace of its own."""
    return [sys.executable, "-m", "genomz.cli", "launch", str(deployment), "--run-dir", str(run_dir),
            "--set", f"namespace=monolith_{os.getpid()}_{time.monotonic_ns()}"]


def run_deployed(out_dir: Path, deployment: Path = DEPLOYMENT) -> dict:
    """``genomz launch deploy/blackboard.toml --run-dir out_dir`` (its own namespace):
    ``{"wall_s", "cpu_s", "summary", ...}`` of its mission phase, from launch.json (``wall_s``:
    the mission call to its reply; ``cpu_s``: every process's CPU while the clock ran)."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    command = deployed_command(out_dir, deployment)
    started = time.monotonic()
    log = out_dir.parent / f"{out_dir.name}.out"
    with open(log, "w") as out:
        proc = subprocess.Popen(command, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
        try:
            threads = ThreadCpu(out_dir, log).follow(proc)
            code = proc.wait(RUN_TIMEOUT_S)
        finally:
            if proc.poll() is None:
                proc.terminate()  # the launcher stops everything it started
                proc.wait(60)
    launch_wall_s = time.monotonic() - started
    if code != 0:
        raise RuntimeError(f"the deployed run exited {code}: {log.read_text()[-500:]}")
    launch = json.loads((out_dir / "launch.json").read_text())
    cpu = launch["cpu_while_running"]
    return {"wall_s": launch["mission"]["wall_s"], "cpu_s": round(sum(cpu["cpu_s"].values()), 3),
            "cpu_by_process_s": cpu["cpu_s"], "clock_wall_s": cpu["wall_s"], "ticks": launch["ticks"],
            "launch_wall_s": round(launch_wall_s, 1), "codel_s": recorded_codel_s(out_dir / "session.mcap"),
            "sample_path_s": sample_path_cpu_s(out_dir / "session.mcap", deployment),
            "thread_cpu_s": threads,
            "summary": json.loads((out_dir / "summary.json").read_text())}


ZENOH_THREADS = ("acc-", "app-", "net-", "rx-", "tx-")
"""Name prefixes of the Zenoh runtime's own threads (Rust); every Python thread is ``python``."""
THREAD_POLL_S = 0.25


def mission_ended(launcher_output: str) -> bool:
    """Whether the launcher said how its mission ended: a second ``mission: `` line (the first
    names the call, the second its outcome) or a ``mission failed`` one."""
    lines = [line for line in launcher_output.splitlines() if line.startswith(("mission: ", "mission failed"))]
    return len(lines) >= 2 or any(line.startswith("mission failed") for line in lines)


class ThreadCpu:
    """The CPU of the deployed processes' threads over the mission (from the launcher's first
    ``mission:`` line to the one with its outcome), read in /proc every :data:`THREAD_POLL_S`:
    per process, the Zenoh runtime's threads, and the Python ones (the interpreter: codels,
    lockstep clock, decoding, taps; and native libraries' threads) in user space and in the
    kernel (system calls: datagrams, futexes, the scheduler)."""

    def __init__(self, run_dir: Path, log: Path):
        self._status = run_dir / "status.json"
        self._log = log
        self._tick_s = os.sysconf("SC_CLK_TCK")

    def follow(self, proc: subprocess.Popen) -> dict[str, dict[str, float]]:
        start: dict | None = None
        last: dict = {}
        while proc.poll() is None:
            text = self._log.read_text(errors="replace")
            if "mission: " in text and self._status.exists():
                reading = self._read(dict(json.loads(self._status.read_text()), launcher={"pid": proc.pid}))
                start = start or reading
                if mission_ended(text):
                    break
                last = reading
            time.sleep(THREAD_POLL_S)
        if start is None:
            return {}
        used = {name: {k: v - start.get(name, {}).get(k, 0.0) for k, v in groups.items()} for name, groups in last.items()}
        for groups in used.values():  # what the threads that ended meanwhile had used
            groups["ended_threads"] = groups.pop("process") - sum(groups.values())
        return {name: {k: round(v, 2) for k, v in groups.items()} for name, groups in used.items()}

    def _read(self, status: dict) -> dict[str, dict[str, float]]:
        out = {}
        for name, process in status.items():
            groups = {"zenoh": 0.0, "python_user": 0.0, "python_kernel": 0.0,
                      "process": cpu_time_s(process["pid"]) or 0.0}  # its threads', ended ones included
            for task in Path(f"/proc/{process['pid']}/task").glob("*"):
                try:
                    stat = (task / "stat").read_text()
                except OSError:  # the thread ended
                    continue
                comm, fields = stat[stat.index("(") + 1:stat.rindex(")")], stat[stat.rindex(")") + 2:].split()
                user_s, kernel_s = int(fields[11]) / self._tick_s, int(fields[12]) / self._tick_s  # utime, stime
                if comm.startswith(ZENOH_THREADS):
                    groups["zenoh"] += user_s + kernel_s
                else:
                    groups["python_user"] += user_s
                    groups["python_kernel"] += kernel_s
            out[name] = groups
        return out


def sample_path_cpu_s(path: Path, deployment: Path = DEPLOYMENT) -> dict[str, float]:
    """Per process, the CPU the port samples of a deployed run cost it outside the codels'
    computation, measured by doing that work again here on the run's own recorded samples:
    for every sample a process wrote, what :class:`~genomz.runtime.ports.OutPort` adds to the
    monolith's in-memory write (packing, a Zenoh put, the tap's record; the value's check is
    the monolith's too), and for every sample it read, one check and decode
    (:func:`~genomz.runtime.ports.decode_sample`) per in port connected to it."""
    from genomz.record.reader import RecordingReader
    from genomz.record.tap import Tap
    from genomz.runtime.ports import decode_sample
    from genomz.transport import ZenohSettings, open_session, unpack_sample

    d = resolve(load(deployment))
    process_of = {comp: p.name for p in d.processes for comp in p.components}
    readers = in_ports_by_source(d)
    samples: dict[tuple[str, str], list[bytes]] = {}
    for m in RecordingReader(path).messages():
        parts = m.topic.rsplit("/", 3)  # NS/COMP/port/PORT
        if len(parts) == 4 and parts[2] == "port" and parts[1] in process_of:
            samples.setdefault((parts[1], parts[3]), []).append(bytes(m.message.data))
    cpu_s = dict.fromkeys(process_of.values(), 0.0)
    folder = tempfile.TemporaryDirectory(prefix="sample-path-")
    session = open_session(ZenohSettings(listen=[], multicast=False))  # alone: no subscriber, as in the run
    tap = Tap(Path(folder.name) / "replay.tap")
    try:
        for (comp, port), packed in samples.items():
            decoded = [unpack_sample(data) for data in packed]
            key = port_key(f"sample_path_{os.getpid()}", comp, port)
            publisher = session.declare_publisher(key)
            cpu0 = time.thread_time()
            for t_s, seq, value in decoded:
                data = pack_sample(t_s, seq, value)
                publisher.put(data)
                tap.sample(key, data)
            cpu_s[process_of[comp]] += time.thread_time() - cpu0
            publisher.undeclare()
            for reader, value_type in readers.get(f"{comp}/{port}", []):
                cpu0 = time.thread_time()
                for data in packed:
                    decode_sample(data, value_type)
                cpu_s[process_of[reader]] += time.thread_time() - cpu0
    finally:
        tap.close()
        session.close()
        folder.cleanup()
    return {name: round(spent_s, 3) for name, spent_s in cpu_s.items()}


def in_ports_by_source(d: Deployment) -> dict[str, list[tuple[str, Any]]]:
    """``COMP/PORT`` of each out port read in the deployment: the readers and their ports' types."""
    readers: dict[str, list[tuple[str, Any]]] = {}
    for name, spec in d.components.items():
        for port in spec.declaration.ports:
            source = spec.connections.get(port.name)
            if port.direction == "in" and source:
                writer, _, remote = source.partition("/")
                readers.setdefault(f"{writer}/{remote or port.name}", []).append((name, port.type))
    return readers


def recorded_codel_s(path: Path) -> dict[str, float]:
    """Per component, the time its tasks' cycles took as its last recorded ``genom_state`` says
    (cycles x mean cycle: wall time, published every half second)."""
    from genomz.record.reader import RecordingReader
    from genomz.transport import unpack_sample

    last: dict[str, dict] = {}
    suffix = f"/port/{STATE_PORT.name}"
    for m in RecordingReader(path).messages():
        if m.topic.endswith(suffix):
            last[m.topic[:-len(suffix)].rsplit("/", 1)[-1]] = unpack_sample(m.message.data)[2]
    return {comp: round(sum(t["cycles"] * t["mean_s"] for t in state["tasks"]), 3) for comp, state in last.items()}


# -- the comparison --------------------------------------------------------------------------------
def compare(pairs: int, folder: Path, profile: bool, deployment: Path = DEPLOYMENT) -> dict:
    """``pairs`` deployed and monolith runs, interleaved: each pair's figures and the medians."""
    rows = []
    for i in range(pairs):
        deployed = run_deployed(folder / f"deployed{i}", deployment)
        monolith = run_monolith(folder / f"monolith{i}", deployment=deployment)
        rows.append({"pair": i, "deployed": deployed, "monolith": monolith,
                     "wall_ratio": round(deployed["wall_s"] / monolith["wall_s"], 3),
                     "cpu_ratio": round(deployed["cpu_s"] / monolith["cpu_s"], 3),
                     "deployed_hash": summary_hash(deployed["summary"]),
                     "monolith_hash": summary_hash(monolith["summary"])})
    hashes = {r[k] for r in rows for k in ("deployed_hash", "monolith_hash")}
    profiled = run_monolith(folder / "monolith-profiled", profile=True, deployment=deployment) if profile else None
    return {"pairs": rows, "profile": profiled["profile"] if profiled else None,
            "where": where_the_time_goes(rows), "median_wall_ratio": statistics.median(r["wall_ratio"] for r in rows),
            "median_cpu_ratio": statistics.median(r["cpu_ratio"] for r in rows),
            "monolith_kernel_s": round(statistics.median(r["monolith"]["kernel_s"] for r in rows), 2),
            "monolith_outside_codels_s": round(statistics.median(
                r["monolith"]["cpu_s"] - sum(r["monolith"]["codel_s"].values()) for r in rows), 2),
            "figures_match": len(hashes) == 1, "summary_hashes": sorted(h[:10] for h in hashes)}


def where_the_time_goes(rows: list[dict]) -> dict[str, dict[str, float]]:
    """Per process of the deployed run (the monolith's component of that name), medians over
    the pairs: the deployed process's CPU, the monolith's time in that component's codels (the
    same computation on the same data, bit for bit: the codels' share of that CPU), and the
    deployed codels' time as their ``genom_state`` says (wall time: preemption counts); and
    the deployed process's CPU split between its Zenoh threads and its Python ones."""
    def median(run: str, key: str, name: str) -> float:
        return round(statistics.median(r[run][key].get(name, 0.0) for r in rows), 2)

    def threads(name: str, group: str) -> float:
        return round(statistics.median(r["deployed"]["thread_cpu_s"].get(name, {}).get(group, 0.0) for r in rows), 2)
    return {n: {"deployed_cpu_s": median("deployed", "cpu_by_process_s", n),
                "monolith_codel_s": median("monolith", "codel_s", n),
                "deployed_codel_wall_s": median("deployed", "codel_s", n),
                "sample_path_s": median("deployed", "sample_path_s", n),
                "zenoh_threads_s": threads(n, "zenoh"), "python_user_s": threads(n, "python_user"),
                "python_kernel_s": threads(n, "python_kernel"), "ended_threads_s": threads(n, "ended_threads")}
            for n in rows[0]["deployed"]["cpu_by_process_s"]}


def where_table(where: dict[str, dict[str, float]]) -> str:
    lines = [f"{'process':>10}  {'deployed CPU s':>14}  {'monolith codels s':>17}  {'deployment adds s':>17}  "
             f"{'of which port samples s':>23}  {'deployed codels wall s':>22}  {'zenoh threads s':>15}  {'python user s':>13}  {'python kernel s':>15}  {'ended threads s':>15}"]
    for name, w in where.items():
        lines.append(f"{name:>10}  {w['deployed_cpu_s']:>14.2f}  {w['monolith_codel_s']:>17.2f}  "
                     f"{w['deployed_cpu_s'] - w['monolith_codel_s']:>17.2f}  {w['sample_path_s']:>23.2f}  "
                     f"{w['deployed_codel_wall_s']:>22.2f}  "
                     f"{w['zenoh_threads_s']:>15.2f}  {w['python_user_s']:>13.2f}  {w['python_kernel_s']:>15.2f}  "
                     f"{w['ended_threads_s']:>15.2f}")
    total = {k: sum(w[k] for w in where.values()) for k in ("deployed_cpu_s", "monolith_codel_s", "sample_path_s")}
    lines.append(f"{'all':>10}  {total['deployed_cpu_s']:>14.2f}  {total['monolith_codel_s']:>17.2f}  "
                 f"{total['deployed_cpu_s'] - total['monolith_codel_s']:>17.2f}  {total['sample_path_s']:>23.2f}")
    return "\n".join(lines)


def table(result: dict) -> str:
    lines = [f"{'pair':>4}  {'deployed wall s':>15}  {'monolith wall s':>15}  {'wall ratio':>10}  "
             f"{'deployed CPU s':>14}  {'monolith CPU s':>14}  {'CPU ratio':>9}  figures"]
    for r in result["pairs"]:
        same = "same" if r["deployed_hash"] == r["monolith_hash"] else "DIFFER"
        lines.append(f"{r['pair']:>4}  {r['deployed']['wall_s']:>15.2f}  {r['monolith']['wall_s']:>15.2f}  "
                     f"{r['wall_ratio']:>10.3f}  {r['deployed']['cpu_s']:>14.2f}  {r['monolith']['cpu_s']:>14.2f}  "
                     f"{r['cpu_ratio']:>9.3f}  {same} ({r['deployed_hash'][:10]} / {r['monolith_hash'][:10]})")
    lines.append(f"median wall ratio deployed/monolith {result['median_wall_ratio']:.3f}, "
                 f"CPU ratio {result['median_cpu_ratio']:.3f}; figures "
                 f"{'identical in every run' if result['figures_match'] else 'NOT identical'}; "
                 f"the monolith's CPU outside its codels {result['monolith_outside_codels_s']:.2f} s, "
                 f"in the kernel {result['monolith_kernel_s']:.2f} s")
    return "\n".join(lines)


def brief(result: dict) -> dict:
    """The JSON line: the comparison without the summaries and profiles."""
    def slim(run: dict) -> dict:
        return {k: v for k, v in run.items() if k not in ("summary", "profile", "outcome")}
    return dict(result, profile=None, pairs=[dict(r, deployed=slim(r["deployed"]), monolith=slim(r["monolith"]))
                               for r in result["pairs"]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=3, help="deployed/monolith pairs, interleaved")
    parser.add_argument("--out", type=Path, help="keep the runs' folders here (default: a temporary folder)")
    parser.add_argument("--profile", action="store_true", help="after the pairs, one more monolith run with its mission phase cProfiled")
    parser.add_argument("--deployment", type=Path, default=DEPLOYMENT,
                        help="the deployment file (default deploy/blackboard.toml); its [mission] is run")
    parser.add_argument("--one", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one is not None:  # the child of run_monolith
        os.chdir(ROOT)
        result = mission_in_process(args.one, args.profile, args.deployment.resolve())
        (args.one / "monolith.json").write_text(json.dumps(result, indent=1))
        return
    if args.pairs < 1:
        parser.error("--pairs must be at least 1")
    with tempfile.TemporaryDirectory(prefix="monolith-") as tmp:
        folder = args.out or Path(tmp)
        result = compare(args.pairs, folder, args.profile, args.deployment.resolve())
    if result["profile"]:
        print(result["profile"])
    print(where_table(result["where"]))
    print(table(result))
    print(json.dumps(brief(result)))


if __name__ == "__main__":
    main()
