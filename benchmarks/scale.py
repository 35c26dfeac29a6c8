"""How cost grows with the work: lockstep participants, port readers, callers, recorded
channels, the mission against the same computation in one process, and two hosts.

    .venv/bin/python benchmarks/scale.py [--quick]

Everything runs as the launcher runs it, one process per component, on loopback:
- lockstep: N idle components (``benchmarks/components/idle.py``: a 5 ms task, an empty codel)
  launched by :class:`genomz.deploy.launch.Launcher` in a process of its own; its clock master
  is observed (:class:`genomz.runtime.lockstep.TickObserver`: CLOCK_MONOTONIC stamps of each
  tick's start and send and of each report's arrival): wall ms per tick is the median interval
  between two ticks sent, and the per-tick profile is where that interval goes, with the CPU each process used
  over the measured ticks (all its threads, and by thread name); 32 participants 8 to a process
  set grouping against one process each;
- past one machine: the same deployment through a Zenoh router, its processes on 127.0.0.2 and
  127.0.0.3 standing in for two hosts (their ticks and reports through Zenoh), against one host
  (and, but with --quick, all of them on 127.0.0.2: Zenoh and the router without a second host);
- fan-out: ``beacon`` (``genomz launch``) writes its out port at 100 Hz, each sample stamped
  with CLOCK_MONOTONIC (shared by the processes of a machine); N subscribers spread over up to 8
  processes: the median, over samples, of the one-way latency to the last reader;
- calls: N callers (threads spread over up to 8 processes) call ``echo.Echo`` in a loop;
- recording: ``genomz record`` (the subscriber) and 100 channels published at rising rates:
  the highest rate recorded with nothing lost (messages in the file against messages sent);
- the mission: ``run_deployed`` and ``run_monolith`` of ``benchmarks/monolith.py``,
  interleaved pairs, the median ratio of their wall times (and of their CPU times, which the
  machine's other load disturbs less) and whether their summaries agree field for field.

The machine is shared and noisy: medians and ratios only, side by side in one run. Prints one
table, the profiles of the goals, and, last, one JSON object.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import genomz  # noqa: E402
from genomz.excerpt import excerpt  # noqa: E402
from genomz.procs import stop_processes  # noqa: E402
from genomz.transport import RELIABLE, open_session, pack_sample, unpack_sample  # noqa: E402

COMPONENTS = ROOT / "benchmarks" / "components"
TICK_HZ = 200
LOCKSTEP_SIZES = (1, 2, 4, 8, 16, 32)
FANOUT_SIZES = (1, 4, 16, 64)
CALLER_SIZES = (1, 4, 16)
MAX_PROCESSES = 8
"""Readers and callers are spread over at most this many processes."""
RECORD_CHANNELS = 100
RECORD_PUBLISHERS = 2
"""Processes publishing the channels, each its share of them and of the rate."""
HOSTS = ("127.0.0.2", "127.0.0.3")
MULTIHOST_SIZE = 8
GROUPED = 8
"""Components a process in the row that sets grouping against one process per component."""
STOP_STEPS = [(None, 10.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)]
SUMMARY_NOISE = 0.02
"""Relative difference of two summary figures still taken as the same (the mission's noise)."""
CORES = os.cpu_count() or 1
GOAL_LOCKSTEP_RATIO = 8.0
GOAL_FANOUT_RATIO = 64.0
GOAL_MISSION_RATIO = 1.0
FAR_GOAL_MISSION_RATIO = 0.7


def median(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


def percentile(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q / 100 * len(ordered)))]


def unique_ns(what: str) -> str:
    return f"bench_scale_{what}_{os.getpid()}_{time.monotonic_ns() % 10**9}"


def run_child(args: list[str], timeout_s: float, **popen: Any) -> str:
    """Run this file in another mode, in a process of its own; its stdout (cleaned up after
    ``timeout_s`` whatever happens)."""
    proc = subprocess.Popen([sys.executable, __file__, *args], cwd=ROOT, stdout=subprocess.PIPE, text=True, **popen)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
        return out
    finally:
        stop_processes([proc], STOP_STEPS)


# -- lockstep: a launcher of its own, its clock master observed -----------------------------------
class TickStamps:
    """A :class:`~genomz.runtime.lockstep.TickObserver` stamping (CLOCK_MONOTONIC) when each tick
    begins, when it goes out, and when each report arrives; ``marks`` (ticks counted from the
    first one it sees) are events set as those ticks begin, so that nobody waits tick by tick."""

    def __init__(self, marks: tuple[int, ...]):
        self.begun_s: dict[int, float] = {}
        self.sent_s: dict[int, float] = {}
        self.reported_s: dict[int, dict[str, float]] = {}
        self.first_tick: int | None = None
        self.marks = {offset: threading.Event() for offset in marks}

    def on_tick_start(self, tick: int) -> None:
        self.begun_s[tick] = time.monotonic()
        if self.first_tick is None:
            self.first_tick = tick
        mark = self.marks.get(tick - self.first_tick)
        if mark is not None:
            mark.set()

    def on_tick_sending(self, tick: int) -> None:
        self.sent_s[tick] = time.monotonic()

    def on_report(self, tick: int, comp: str) -> None:
        self.reported_s.setdefault(tick, {})[comp] = time.monotonic()


def thread_cpu_s(pids: list[int]) -> dict[str, float]:
    """CPU seconds used so far by the threads of ``pids``, summed by thread name (Linux: Python
    threads are all ``python``; Zenoh's are ``rx-N``, ``tx-N``, ``net-N``, ``acc-N``...)."""
    used: dict[str, float] = {}
    for pid in pids:
        for task in Path(f"/proc/{pid}/task").glob("*"):
            try:
                name = (task / "comm").read_text().strip().rstrip("0123456789-") or "?"
                fields = (task / "stat").read_text().rpartition(")")[2].split()
            except OSError:  # a thread that ended in between
                continue
            used[name] = used.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return used


def launch_timed(deployment: Path, run_dir: Path, out: Path, warmup: int, ticks: int) -> int:
    """The child: launch ``deployment``, its clock master observed by :class:`TickStamps` from
    its first ticks on; from ``warmup`` ticks after the first one it saw, account for the CPU of
    every process (the launcher's included) over ``ticks`` ticks, then stop the launcher
    (SIGTERM, as one stops it) and write the stamps to ``out``."""
    from genomz.deploy.cpu import CpuAccount
    from genomz.deploy.launch import Launcher
    from genomz.deploy.model import load
    from genomz.deploy.resolve import resolve

    launcher = Launcher(resolve(load(deployment)), run_dir, out=open(run_dir.parent / f"{run_dir.name}.out", "w"))
    stamps = TickStamps(marks=(warmup, warmup + ticks))
    account = CpuAccount()
    window: list[int] = []
    threads: list[dict[str, float]] = []

    def mark(offset: int, marker: Callable[[dict[str, int]], None]) -> None:
        stamps.marks[offset].wait(600)
        marker({**launcher.processes.pids(), "launcher": os.getpid()})
        threads.append(thread_cpu_s(list(launcher.processes.pids().values())))
        window.append(launcher.master.tick)

    def measure_then_stop() -> None:
        while launcher.master is None:
            time.sleep(0.01)
        launcher.master.observer = stamps
        mark(warmup, account.mark_start)
        mark(warmup + ticks, account.mark_stop)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=measure_then_stop, daemon=True).start()
    code = launcher.run()
    result: dict[str, Any] = {"code": code}
    if len(window) == 2:
        result.update(begun=stamps.begun_s, sent=stamps.sent_s, reported=stamps.reported_s,
                      first_tick=stamps.first_tick, cpu=account.while_running(), cpu_ticks=window[1] - window[0],
                      participant_threads_s={n: s - threads[0].get(n, 0.0) for n, s in threads[1].items()})
    out.write_text(json.dumps(result))
    return 0


def idle_spec(folder: Path, name: str) -> str:
    path = folder / f"{name}.py"
    path.write_text(f"import sys\nsys.path.insert(0, {str(COMPONENTS)!r})\nfrom idle import named\n\n"
                    f"component = named({name!r})\n")
    return str(path)


def deployment_file(folder: Path, ns: str, clock: str, specs: dict[str, str], hosts: tuple[str, ...] = (),
                    per_process: int = 1) -> Path:
    """A deployment of ``specs`` (component -> spec), ``per_process`` components a process; with
    ``hosts``, through a router, the processes spread over those addresses."""
    lines = [f'namespace = "{ns}"', f"clock = {clock}"]
    if hosts:
        lines += ["[zenoh]", "router = true"]
    names = list(specs)
    for i in range(0, len(names), per_process):
        members = ", ".join(f'"{n}"' for n in names[i:i + per_process])
        lines += ["[[process]]", f'name = "p{i}"', f"components = [{members}]"]
        if hosts:
            lines.append(f'host = "{hosts[i // per_process % len(hosts)]}"')
    for name, spec in specs.items():
        lines += [f"[component.{name}]", f'spec = "{spec}"']
    path = folder / f"{ns}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def measure_lockstep(count: int, ticks: int, hosts: tuple[str, ...] = (), per_process: int = 1) -> dict:
    """Ms per tick of ``count`` idle participants (``per_process`` a process) and the per-tick
    profile of the critical path."""
    warmup = 20
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        ns = unique_ns(f"ls{count}")
        out = folder / "stamps.json"
        specs = {f"idle{i}": idle_spec(folder, f"idle{i}") for i in range(count)}
        deployment = deployment_file(folder, ns, f'{{ mode = "lockstep", rate_hz = {TICK_HZ} }}', specs, hosts,
                                     per_process)
        run_child(["--launch-timed", str(deployment), str(folder / "run"), str(out), str(warmup), str(ticks)],
                  timeout_s=120 + 3 * count + ticks * 0.5)
        stamps = json.loads(out.read_text()) if out.exists() else {}
    if "sent" not in stamps:
        raise RuntimeError(f"lockstep with {count} participants: the launcher did not tick (stamps {stamps})")
    first = stamps["first_tick"] + warmup
    return tick_profile(stamps, first, first + ticks)


def tick_profile(stamps: dict, first: int, last: int) -> dict:
    """From the master's stamps, ticks ``first`` to ``last``: the interval between two ticks
    sent, split into the master's packing (begun -> sent), the participants' ticks (sent -> each
    report) and the master's wake-up after the last report (-> next tick begun)."""
    sent = {int(k): v for k, v in stamps["sent"].items()}
    begun = {int(k): v for k, v in stamps["begun"].items()}
    reported = {int(k): v for k, v in stamps["reported"].items()}
    intervals, packing, last_report, wake_up, ranks = [], [], [], [], []
    last_of: dict[str, int] = {}
    per_comp: dict[str, list[float]] = {}
    for k in range(first, last):
        if not all(t in sent and t in begun for t in (k, k + 1)) or not reported.get(k):
            continue
        intervals.append(sent[k + 1] - sent[k])
        packing.append(sent[k] - begun[k])
        delays = sorted((t - sent[k], c) for c, t in reported[k].items())
        ranks.append([d for d, _ in delays])
        last_report.append(delays[-1][0])
        last_of[delays[-1][1]] = last_of.get(delays[-1][1], 0) + 1
        wake_up.append(begun[k + 1] - (sent[k] + delays[-1][0]))
        for d, c in delays:
            per_comp.setdefault(c, []).append(d)
    n = min((len(r) for r in ranks), default=0)
    cpu_s = dict(stamps["cpu"]["cpu_s"])
    launcher_s = cpu_s.pop("launcher")
    return {"ms_per_tick": median(intervals) * 1e3, "ticks": len(intervals),
            "cpu_ms_per_tick": {"launcher": launcher_s / stamps["cpu_ticks"] * 1e3,
                                "each process": median(list(cpu_s.values())) / stamps["cpu_ticks"] * 1e3,
                                "all": (launcher_s + sum(cpu_s.values())) / stamps["cpu_ticks"] * 1e3},
            "cores_busy": (launcher_s + sum(cpu_s.values())) / stamps["cpu"]["wall_s"],
            "mean_ms_per_tick": stamps["cpu"]["wall_s"] / stamps["cpu_ticks"] * 1e3,
            "participant_threads_ms_per_tick": {n: s / stamps["cpu_ticks"] * 1e3 for n, s in sorted(
                stamps["participant_threads_s"].items(), key=lambda kv: -kv[1]) if s > 0},
            "packing_ms": median(packing) * 1e3, "to_last_report_ms": median(last_report) * 1e3,
            "wake_up_ms": median(wake_up) * 1e3,
            "report_rank_ms": [median([r[i] for r in ranks]) * 1e3 for i in range(n)],
            "per_participant_ms": {c: median(v) * 1e3 for c, v in sorted(per_comp.items())},
            "most_often_last": sorted(last_of.items(), key=lambda kv: -kv[1])[:3]}


# -- fan-out and calls: a deployment of beacon and echo, readers and callers elsewhere ------------
class Servers:
    """``genomz launch`` of the beacon and echo components, in the background until closed."""

    def __init__(self, folder: Path):
        self.ns = unique_ns("servers")
        deployment = deployment_file(folder, self.ns, '{ mode = "realtime" }',
                                     {name: str(COMPONENTS / f"{name}.py") for name in ("beacon", "echo")})
        self.log = open(folder / "servers.out", "w")
        self.proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "launch", str(deployment),
                                      "--run-dir", str(folder / "servers")], cwd=ROOT, stdout=self.log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        self.client = genomz.connect(ns=self.ns)

    def component(self, name: str) -> genomz.ComponentProxy:
        return self.client.component(name, timeout=60)

    def close(self) -> None:
        self.client.close()
        stop_processes([self.proc], [(signal.SIGTERM, 20.0), (signal.SIGKILL, 5.0)])
        self.log.close()


def spread(count: int) -> list[int]:
    """``count`` readers or callers over at most :data:`MAX_PROCESSES` processes, as evenly as can be."""
    procs = min(count, MAX_PROCESSES)
    return [count // procs + (1 if i < count % procs else 0) for i in range(procs)]


def start_children(mode: str, per_process: list[int], args: list[str]) -> list[subprocess.Popen]:
    procs = [subprocess.Popen([sys.executable, __file__, mode, str(k), *args], cwd=ROOT, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True) for k in per_process]
    for p in procs:
        if p.stdout.readline().strip() != "ready":
            raise RuntimeError(f"a {mode} process did not start")
    return procs


def tell(procs: list[subprocess.Popen], word: str) -> None:
    """A line to each child still running (one that is done has closed its input)."""
    for p in procs:
        try:
            p.stdin.write(word + "\n")
            p.stdin.flush()
        except BrokenPipeError:
            pass


def collect(procs: list[subprocess.Popen], timeout_s: float) -> list[dict]:
    try:
        return [json.loads(p.communicate(timeout=timeout_s)[0].strip().splitlines()[-1]) for p in procs]
    finally:
        stop_processes(procs, STOP_STEPS)


def read_beats(readers: int, ns: str, key: str, samples: int) -> None:
    """The child: ``readers`` subscribers of ``key`` in one session; each sample's one-way
    latency (µs) per subscriber, by seq; ends once all got ``samples`` or the parent says so."""
    session = open_session()
    got: list[dict[int, float]] = [{} for _ in range(readers)]
    done = threading.Event()

    def reader(i: int) -> Callable[[Any], None]:
        def on_sample(sample: Any) -> None:
            arrived_ns = time.monotonic_ns()
            _, seq, value = unpack_sample(sample.payload.to_bytes())
            got[i][seq] = (arrived_ns - value["t_ns"]) / 1e3
            if all(len(g) >= samples for g in got):
                done.set()
        return on_sample

    subs = [session.declare_subscriber(key, reader(i)) for i in range(readers)]
    print("ready", flush=True)
    threading.Thread(target=lambda: (sys.stdin.readline(), done.set()), daemon=True).start()
    done.wait()
    for s in subs:
        s.undeclare()
    session.close()
    print(json.dumps({"latency_us": [{str(k): v for k, v in g.items()} for g in got]}), flush=True)


def measure_fanout(servers: Servers, count: int, samples: int) -> dict:
    """Median over samples of the one-way latency to the last of ``count`` readers."""
    beacon = servers.component("beacon")
    procs = start_children("--read", spread(count), [servers.ns, beacon.port("Data").key, str(samples)])
    time.sleep(1.0)  # the beacon's session learns of the new subscribers
    last = beacon.port("Data").read()
    first_seq = (last.seq if last is not None else 0) + 1
    beacon.Emit(n=samples, timeout=samples * 0.05 + 60)
    time.sleep(0.5)
    tell(procs, "stop")  # those still waiting for a sample that will not come
    results = collect(procs, 60)
    per_reader = [r for res in results for r in res["latency_us"]]
    seqs = range(first_seq, first_seq + samples)
    to_last = [max(r[str(s)] for r in per_reader) for s in seqs if all(str(s) in r for r in per_reader)]
    to_first = [min(r[str(s)] for r in per_reader) for s in seqs if all(str(s) in r for r in per_reader)]
    by_process = [median([max(r[str(s)] for r in res["latency_us"]) for s in seqs
                          if all(str(s) in r for r in res["latency_us"])]) for res in results]
    return {"readers": count, "processes": len(procs), "samples": samples, "complete": len(to_last),
            "to_last_us": median(to_last), "to_first_us": median(to_first),
            "last_by_process_us": sorted(by_process)}


def call_echo(callers: int, ns: str, seconds: float) -> None:
    """The child: ``callers`` threads calling echo.Echo in a loop for ``seconds`` once told to go."""
    blob = {"t_ns": 0, "data": [0.123456789] * 20}
    with genomz.connect(ns=ns) as client:
        proxies = [client.component("echo", timeout=60) for _ in range(callers)]
        for p in proxies:
            for _ in range(20):
                p.Echo(blob=blob)  # warm up
        print("ready", flush=True)
        sys.stdin.readline()
        rtts: list[list[float]] = [[] for _ in range(callers)]
        end_s = time.perf_counter() + seconds

        def loop(i: int) -> None:
            while True:
                t0 = time.perf_counter()
                proxies[i].Echo(blob=blob)
                t1 = time.perf_counter()
                if t1 > end_s:
                    return
                rtts[i].append((t1 - t0) * 1e6)

        threads = [threading.Thread(target=loop, args=(i,)) for i in range(callers)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    print(json.dumps({"rtt_us": [x for r in rtts for x in r]}), flush=True)


def measure_calls(servers: Servers, count: int, seconds: float) -> dict:
    servers.component("echo")
    procs = start_children("--call", spread(count), [servers.ns, str(seconds)])
    tell(procs, "go")
    rtts = [x for res in collect(procs, seconds + 60) for x in res["rtt_us"]]
    return {"callers": count, "processes": len(procs), "calls_per_s": len(rtts) / seconds,
            "median_rtt_us": median(rtts), "p99_rtt_us": percentile(rtts, 99)}


# -- recording: genomz record and 100 channels ---------------------------------------------------
def publish_channels(ns: str, channels: range, rate_hz: float, seconds: float) -> None:
    """The child: ``rate_hz`` messages a second, round robin over ``channels`` (key numbers;
    reliable, as out ports are), on an absolute schedule; how many it sent, at what rate."""
    session = open_session()
    pubs = [session.declare_publisher(f"{ns}/bench{i:03d}/port/data", congestion_control=RELIABLE)
            for i in channels]
    time.sleep(1.0)  # the recorder learns of them
    n = int(rate_hz * seconds)
    value = {"q": [0.1] * 12}
    start_s = time.perf_counter()
    for i in range(n):
        ahead_s = start_s + i / rate_hz - time.perf_counter()
        if ahead_s > 0:
            time.sleep(ahead_s)
        pubs[i % len(pubs)].put(pack_sample(time.perf_counter(), i // len(pubs) + 1, value))
    elapsed_s = time.perf_counter() - start_s
    time.sleep(0.3)
    for p in pubs:
        p.undeclare()
    session.close()
    print(json.dumps({"sent": n, "rate_hz": n / elapsed_s}), flush=True)


def measure_recording(rate_hz: float, seconds: float, folder: Path) -> dict:
    from genomz.record.reader import RecordingReader

    ns = unique_ns(f"rec{int(rate_hz)}")
    half = RECORD_CHANNELS // RECORD_PUBLISHERS
    path = folder / f"{ns}.mcap"
    recorder = subprocess.Popen([sys.executable, "-m", "genomz.cli", "record", "-o", str(path), "--ns", ns],
                                cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        recorder.stderr.readline()  # it says where it records once it subscribes
        publishers = [subprocess.Popen([sys.executable, __file__, "--publish", ns, str(first), str(first + half),
                                        str(rate_hz / RECORD_PUBLISHERS), str(seconds)], cwd=ROOT,
                                       stdout=subprocess.PIPE, text=True)
                      for first in range(0, RECORD_CHANNELS, half)]
        sent = collect(publishers, seconds * 4 + 60)
        recorder.send_signal(signal.SIGINT)
        recorder.communicate(timeout=60)
    finally:
        stop_processes([recorder], STOP_STEPS)
    recorded = sum(1 for m in RecordingReader(path).messages() if m.topic.startswith(f"{ns}/bench"))
    total = sum(s["sent"] for s in sent)
    return {"target_hz": rate_hz, "published_hz": sum(s["rate_hz"] for s in sent), "sent": total,
            "recorded": recorded, "lost": total - recorded}


# -- the mission against the monolith --------------------------------------------------------------
def load_monolith() -> Any | None:
    """``benchmarks/monolith.py`` when it is there, else None."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        return importlib.import_module("monolith")
    except ModuleNotFoundError as e:
        if e.name != "monolith":
            raise
        return None


def figures_that_differ(a: Any, b: Any, untimed: tuple[str, ...], tolerance: float = 0.0,
                        where: str = "") -> list[str]:
    """The summary fields that differ, beyond a relative ``tolerance`` for numbers (the
    ``untimed`` keys aside: the machine's figures, which are what is measured)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b)) if k not in untimed
                for d in figures_that_differ(a.get(k), b.get(k), untimed, tolerance, f"{where}.{k}".lstrip("."))]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b))
                for d in figures_that_differ(x, y, untimed, tolerance, f"{where}[{i}]")]
    numbers = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (a, b))
    if numbers and math.isclose(a, b, rel_tol=tolerance, abs_tol=tolerance):
        return []
    return [] if a == b else [f"{where}: {str(a)[:40]} vs {str(b)[:40]}"]


def measure_mission(pairs: int, folder: Path) -> dict | None:
    monolith = load_monolith()
    if monolith is None:
        return None
    untimed = tuple(getattr(monolith, "UNTIMED_SUMMARY_KEYS", ("wall_time_s", "wall_over_sim")))
    ratios, cpu_ratios, walls, cpu = [], [], [], []
    differences: list[str] = []
    beyond_noise: list[str] = []
    for i in range(pairs):
        runs = {}
        for kind in (("deployed", "monolith") if i % 2 == 0 else ("monolith", "deployed")):
            out_dir = folder / f"{kind}{i}"
            run = monolith.run_deployed if kind == "deployed" else monolith.run_monolith
            runs[kind] = run(out_dir)
        ratios.append(runs["deployed"]["wall_s"] / runs["monolith"]["wall_s"])
        cpu_ratios.append(runs["deployed"]["cpu_s"] / runs["monolith"]["cpu_s"])
        walls.append((runs["deployed"]["wall_s"], runs["monolith"]["wall_s"]))
        summaries = runs["deployed"]["summary"], runs["monolith"]["summary"]
        differences += figures_that_differ(*summaries, untimed)
        beyond_noise += figures_that_differ(*summaries, untimed, SUMMARY_NOISE)
        cpu.append((runs["deployed"].get("cpu_by_process_s", {}), runs["monolith"].get("cpu_s")))
    return {"ratio": median(ratios), "ratios": ratios, "cpu_ratio": median(cpu_ratios), "walls_s": walls, "pairs": pairs,
            "agree": not differences, "within_noise": not beyond_noise, "differences": differences[:5],
            "cpu_s": cpu[-1]}


# -- the table ------------------------------------------------------------------------------------
def verdict(value: float, goal: float) -> str:
    return "met" if value <= goal else "MISSED"


def lockstep_profile_lines(label: str, p: dict) -> list[str]:
    ranks = p["report_rank_ms"]
    marks = sorted({0, len(ranks) // 4, len(ranks) // 2, 3 * len(ranks) // 4, len(ranks) - 1})
    last = ", ".join(f"{c} {n}/{p['ticks']}" for c, n in p["most_often_last"])
    return [f"  {label}: {p['ms_per_tick']:.2f} ms a tick = master packs {p['packing_ms']:.2f}"
            f" + tick sent -> last report {p['to_last_report_ms']:.2f} + master wakes {p['wake_up_ms']:.2f}",
            f"    CPU ms a tick: launcher {p['cpu_ms_per_tick']['launcher']:.2f}, each other process "
            f"{p['cpu_ms_per_tick']['each process']:.2f}, all {p['cpu_ms_per_tick']['all']:.2f} "
            f"({p['cores_busy']:.2f} cores busy); over the {CORES} cores, no tick can be shorter than "
            f"{p['cpu_ms_per_tick']['all'] / CORES:.2f} ms (mean tick {p['mean_ms_per_tick']:.2f} ms, "
            f"the pauses included)",
            "    participants' CPU ms a tick by thread, all together: "
            + ", ".join(f"{n} {ms:.2f}" for n, ms in p["participant_threads_ms_per_tick"].items()),
            "    k-th report after the send (ms): " + ", ".join(f"#{i + 1} {ranks[i]:.2f}" for i in marks),
            f"    last to report most often: {last}"]


def print_results(r: dict) -> None:
    rows: list[tuple[str, str, str, str]] = []
    ls = r["lockstep"]
    for n, p in ls.items():
        rows.append(("lockstep ms/tick", n, f"{p['ms_per_tick']:.2f}", ""))
    ls_ratio = ls["32"]["ms_per_tick"] / ls["4"]["ms_per_tick"]
    rows.append((f"lockstep ms/tick, {GROUPED} a process", "32", f"{r['grouped']['ms_per_tick']:.2f}",
                 f"{32 // GROUPED} processes"))
    rows.append(("lockstep 32 / 4", "", f"{ls_ratio:.2f}", f"<= {GOAL_LOCKSTEP_RATIO:g}: {verdict(ls_ratio, GOAL_LOCKSTEP_RATIO)}"))
    for label, p in r["multihost"].items():
        rows.append((f"lockstep ms/tick, {label}", str(MULTIHOST_SIZE), f"{p['ms_per_tick']:.2f}", ""))
    mh_ratio = r["multihost"]["two hosts, router"]["ms_per_tick"] / r["multihost"]["one host"]["ms_per_tick"]
    rows.append(("two hosts / one host", str(MULTIHOST_SIZE), f"{mh_ratio:.2f}", ""))
    fo = r["fanout"]
    for n, p in fo.items():
        rows.append(("fan-out µs to last reader", n, f"{p['to_last_us']:.0f}", f"{p['complete']}/{p['samples']} complete"))
    fo_ratio = fo["64"]["to_last_us"] / fo["1"]["to_last_us"]
    rows.append(("fan-out 64 / 1", "", f"{fo_ratio:.2f}", f"<= {GOAL_FANOUT_RATIO:g}: {verdict(fo_ratio, GOAL_FANOUT_RATIO)}"))
    for n, p in r["calls"].items():
        rows.append(("calls/s", n, f"{p['calls_per_s']:.0f}", f"p99 {p['p99_rtt_us']:.0f} µs, median {p['median_rtt_us']:.0f} µs"))
    for p in r["record"]:
        rows.append(("recorded, 100 channels", f"{p['published_hz']:.0f}/s", f"{p['recorded']}/{p['sent']}",
                     "nothing lost" if p["lost"] == 0 else f"{p['lost']} lost"))
    mission = r["mission"]
    if mission is None:
        rows.append(("mission / monolith", "", "-", "monolith: not available"))
    elif "failed" in mission:
        rows.append(("mission / monolith", "", "-", f"monolith: failed: {mission['failed']}"))
    else:
        agree = "summaries agree field for field" if mission["agree"] else \
            ("summaries within 2 %: " if mission["within_noise"] else "summaries DIFFER: ") + "; ".join(mission["differences"])
        one_pair = "; one pair: the machine's load decides" if mission["pairs"] < 3 else ""
        rows.append(("mission / monolith", f"{mission['pairs']} pair{'s' if mission['pairs'] > 1 else ''}",
                     f"{mission['ratio']:.2f}",
                     f"<= {GOAL_MISSION_RATIO:g}: {verdict(mission['ratio'], GOAL_MISSION_RATIO)}, far goal "
                     f"{FAR_GOAL_MISSION_RATIO:g}: {verdict(mission['ratio'], FAR_GOAL_MISSION_RATIO)}; "
                     f"CPU ratio {mission['cpu_ratio']:.2f}; {agree}{one_pair}"))
    widths = [max(len(row[i]) for row in rows + [("what", "N", "value", "")]) for i in range(3)]
    print(f"{'what':<{widths[0]}}  {'N':>{widths[1]}}  {'value':>{widths[2]}}  goal / note")
    for what, n, value, note in rows:
        print(f"{what:<{widths[0]}}  {n:>{widths[1]}}  {value:>{widths[2]}}  {note}")
    print("\nwhere the time goes (per tick, medians; CLOCK_MONOTONIC stamps taken in the clock master):")
    for n in ("4", "32"):
        print("\n".join(lockstep_profile_lines(f"{n} participants", ls[n])))
    print("\n".join(lockstep_profile_lines(f"32 participants, {GROUPED} a process", r["grouped"])))
    print("\n".join(lockstep_profile_lines("two hosts, router", r["multihost"]["two hosts, router"])))
    for n in ("1", "64"):
        p = fo[n]
        print(f"  fan-out {n}: first reader {p['to_first_us']:.0f} µs, last {p['to_last_us']:.0f} µs; last reader "
              f"of each of the {p['processes']} processes: " + ", ".join(f"{x:.0f}" for x in p["last_by_process_us"]))
    if mission is not None and "failed" not in mission:
        deployed_cpu, monolith_cpu = mission["cpu_s"]
        print("  mission pairs, wall (deployed s, monolith s): "
              + ", ".join(f"({a:.1f}, {b:.1f})" for a, b in mission["walls_s"])
              + f"; CPU deployed / monolith (median) {mission['cpu_ratio']:.2f}")
        print(f"  CPU s of the last pair: monolith {monolith_cpu}; deployed "
              f"{sum(deployed_cpu.values()):.1f} = " + ", ".join(f"{p} {s:.1f}" for p, s in deployed_cpu.items()))
    print(json.dumps(summary_json(r, ls_ratio, fo_ratio, mh_ratio)))


def summary_json(r: dict, ls_ratio: float, fo_ratio: float, mh_ratio: float) -> dict:
    lossless = [p["published_hz"] for p in r["record"] if p["lost"] == 0]
    mission = r["mission"] if r["mission"] is not None and "failed" not in r["mission"] else None
    return {
        "lockstep_ms_per_tick": {n: round(p["ms_per_tick"], 3) for n, p in r["lockstep"].items()},
        "lockstep_32_over_4": round(ls_ratio, 3),
        "lockstep_32_grouped_ms_per_tick": round(r["grouped"]["ms_per_tick"], 3),
        "lockstep_cpu_ms_per_tick": {n: {k: round(v, 3) for k, v in p["cpu_ms_per_tick"].items()}
                                     for n, p in r["lockstep"].items()},
        "fanout_one_way_us": {n: round(p["to_last_us"], 1) for n, p in r["fanout"].items()},
        "fanout_64_over_1": round(fo_ratio, 3),
        "calls_per_s": {n: round(p["calls_per_s"], 1) for n, p in r["calls"].items()},
        "calls_p99_us": {n: round(p["p99_rtt_us"], 1) for n, p in r["calls"].items()},
        "record_msgs_per_s": round(max(lossless, default=0.0)),
        "record": r["record"],
        "mission_vs_monolith": None if mission is None else round(mission["ratio"], 3),
        "mission_cpu_vs_monolith": None if mission is None else round(mission["cpu_ratio"], 3),
        "mission": mission if mission is not None else r["mission"] or "monolith: not available",
        "multihost_ms_per_tick": {k: round(p["ms_per_tick"], 3) for k, p in r["multihost"].items()},
        "two_hosts_over_one": round(mh_ratio, 3),
        "goals": {"lockstep_32_over_4": ls_ratio <= GOAL_LOCKSTEP_RATIO,
                  "fanout_64_over_1": fo_ratio <= GOAL_FANOUT_RATIO,
                  "mission_vs_monolith": None if mission is None else mission["ratio"] <= GOAL_MISSION_RATIO},
    }


def measure_all(quick: bool) -> dict:
    ticks = 400 if quick else 4000
    r: dict[str, Any] = {"lockstep": {}, "multihost": {}, "fanout": {}, "calls": {}}
    for n in LOCKSTEP_SIZES:
        r["lockstep"][str(n)] = measure_lockstep(n, ticks)
        print(f"lockstep {n}: {r['lockstep'][str(n)]['ms_per_tick']:.2f} ms/tick", file=sys.stderr, flush=True)
    r["grouped"] = measure_lockstep(LOCKSTEP_SIZES[-1], ticks, per_process=GROUPED)
    print(f"lockstep {LOCKSTEP_SIZES[-1]} in {LOCKSTEP_SIZES[-1] // GROUPED} processes: "
          f"{r['grouped']['ms_per_tick']:.2f} ms/tick", file=sys.stderr, flush=True)
    layouts = [("one host", ()), ("one other host, router", HOSTS[:1]), ("two hosts, router", HOSTS)]
    for label, hosts in (layouts[::2] if quick else layouts):
        r["multihost"][label] = measure_lockstep(MULTIHOST_SIZE, ticks, hosts)
        print(f"{label}: {r['multihost'][label]['ms_per_tick']:.2f} ms/tick", file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        servers = Servers(folder)
        try:
            for n in FANOUT_SIZES:
                r["fanout"][str(n)] = measure_fanout(servers, n, 100 if quick else 1000)
                print(f"fan-out {n}: {r['fanout'][str(n)]['to_last_us']:.0f} µs", file=sys.stderr, flush=True)
            for n in CALLER_SIZES:
                r["calls"][str(n)] = measure_calls(servers, n, 2.0 if quick else 10.0)
                print(f"calls {n}: {r['calls'][str(n)]['calls_per_s']:.0f}/s", file=sys.stderr, flush=True)
        finally:
            servers.close()
        r["record"] = [measure_recording(rate, 1.0 if quick else 4.0, folder)
                       for rate in ((10_000, 40_000) if quick else (10_000, 20_000, 40_000, 80_000))]
        print("recording: " + ", ".join(f"{p['published_hz']:.0f}/s lost {p['lost']}" for p in r["record"]),
              file=sys.stderr, flush=True)
        try:
            r["mission"] = measure_mission(1 if quick else 3, folder)
        except (RuntimeError, OSError, subprocess.SubprocessError, KeyError, ValueError) as e:
            r["mission"] = {"failed": excerpt(str(e), 300)}  # the figures above are kept
    return r


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter windows, one mission pair: under 5 minutes")
    ap.add_argument("--launch-timed", nargs=5, help=argparse.SUPPRESS)
    ap.add_argument("--read", nargs=4, help=argparse.SUPPRESS)
    ap.add_argument("--call", nargs=3, help=argparse.SUPPRESS)
    ap.add_argument("--publish", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.launch_timed:
        deployment, run_dir, out, warmup, ticks = args.launch_timed
        return launch_timed(Path(deployment), Path(run_dir), Path(out), int(warmup), int(ticks))
    if args.read:
        read_beats(int(args.read[0]), args.read[1], args.read[2], int(args.read[3]))
        return 0
    if args.call:
        call_echo(int(args.call[0]), args.call[1], float(args.call[2]))
        return 0
    if args.publish:
        ns, first, end, rate_hz, seconds = args.publish
        publish_channels(ns, range(int(first), int(end)), float(rate_hz), float(seconds))
        return 0
    print_results(measure_all(args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
