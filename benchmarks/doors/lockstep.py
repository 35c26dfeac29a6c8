"""Robustness doors, lockstep: a peer that forges against a lockstep deployment.

    .venv/bin/python benchmarks/doors/lockstep.py [--quick]

Two lockstep processes (the chain's source and its sink, ``tests/fixtures/components``) ticked at
200 Hz by a master with the run's key, as the launcher runs them (the key in their environment),
through Zenoh or the clock link. A plain peer then forges:

- a sample of the source's port with a seq of its choosing, as the first the sink has of that
  writer (a deployment each), or one after the other once the source wrote 5 samples;
- reports as the sink through Zenoh (no tag, a wrong one, another participant's) and ticks, while
  the sink's process is stopped (SIGSTOP);
- hellos and reports as the sink on the link from a socket of its own, and ticks to the sink's
  socket, while the sink is stopped;
- then the sink is continued (SIGCONT); and a participant is killed and started again;
- the sink stopped past its Zenoh lease (the master drops it), forgeries as it meanwhile, and continued.

Held: the ticks keep going (a forged sample), the clock does not move while the sink is stopped
(a forged report), the deployment goes on once it is continued or restarted. Breached: the clock
wedged or was moved by a forgery. Crashed: a process died, or the master failed otherwise.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterator

ROOT = Path(__file__).resolve().parent.parent.parent
sys.path.insert(0, str(ROOT))

import genomz  # noqa: E402
from genomz.process import ComponentPlan, ProcessPlan  # noqa: E402
from genomz.procs import stop_processes  # noqa: E402
from genomz.runtime.lockstep.auth import CLOCK_KEY_ENV, TAG_BYTES, new_key  # noqa: E402
from genomz.runtime.lockstep.link import new_link_address  # noqa: E402
from genomz.runtime.lockstep import ClockMaster, done_key  # noqa: E402
from genomz.transport import clock_key, pack_sample  # noqa: E402
from genomz.types import encode  # noqa: E402

FAMILY = "lockstep"
FIXTURES = ROOT / "tests/fixtures/components"
COMPONENTS = {"source": FIXTURES / "chain_source.py", "sink": FIXTURES / "chain_sink.py"}
CHAIN = {"sink": {"X": "source/X"}}
"""What each component of the chain reads."""
TICK_HZ = 200
GOING_ON_TICKS = 40
"""Ticks the clock must go after a forgery (or a restart) for the deployment to count as going on."""
GOING_ON_TIMEOUT_S = 20.0
STOPPED_S = 1.0
"""How long the sink stays stopped while forgeries come (well within the Zenoh lease)."""
LEASE_WAIT_S = 40.0
"""How long a stopped participant may take to be dropped (Zenoh's lease is 10 s)."""
FORGED_EACH = 50
"""Forged messages of each kind per attempt."""
FIRST_SEQS = [-1, 0, -(1 << 63), (1 << 63) - 1, 1, 7]
BACK_SEQS = [4, 3, 2, (1 << 63) - 1, 1, 0, -1, -(1 << 63)]
"""Forged after the source wrote 5: going back, far ahead, and back below its own again."""


class Chain:
    """The source and the sink in lockstep processes, their client and their master."""

    def __init__(self, work: Path, transport: str, key: bytes):
        self.ns = f"doors_lockstep_{os.getpid()}_{time.monotonic_ns() % 10**9}"
        self.work, self.key = work, key
        self.address = new_link_address() if transport == "link" else None
        self.procs = {name: self._spawn(name) for name in COMPONENTS}
        self._client_cm = genomz.connect(ns=self.ns)
        self.g = self._client_cm.__enter__()
        self.master: ClockMaster | None = None
        for name in COMPONENTS:
            self.g.component(name, timeout=20)
        self.master = ClockMaster(self.g.session, self.ns, list(COMPONENTS), rate_hz=TICK_HZ, link=self.address,
                                  key=key).start()

    def _spawn(self, name: str) -> subprocess.Popen:
        plan = ProcessPlan(name=f"p_{name}", ns=self.ns, clock="lockstep", clock_link=self.address,
                           components=[ComponentPlan(spec=str(COMPONENTS[name]), connections=CHAIN.get(name, {}))])
        path = self.work / f"{self.ns}_{name}.json"
        path.write_text(plan.to_json())
        env = dict(os.environ, **{CLOCK_KEY_ENV: self.key.hex()})
        return subprocess.Popen([sys.executable, "-m", "genomz.process", str(path)], cwd=ROOT, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def restart(self, name: str) -> None:
        """Kill ``name``'s process without a word and start it again, as the launcher does."""
        proc = self.procs[name]
        proc.kill()
        proc.wait(10)
        self.procs[name] = self._spawn(name)

    def rejoined(self, name: str, timeout_s: float = 30.0) -> bool:
        """Whether ``name``, restarted, was taken back by the master within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while name not in self.master.rejoined and time.monotonic() < deadline:
            time.sleep(0.1)
        return name in self.master.rejoined

    def goes_on(self) -> bool:
        reached = self.master.tick
        return self.master.wait_tick(reached + GOING_ON_TICKS, GOING_ON_TIMEOUT_S) and self.master.stuck is None

    def dead(self) -> list[str]:
        return [name for name, p in self.procs.items() if p.poll() is not None]

    def close(self) -> None:
        if self.master is not None:
            self.master.stop()
        self._client_cm.__exit__(None, None, None)
        for p in self.procs.values():
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGCONT)
        stop_processes(self.procs.values(), [(signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)])


@contextlib.contextmanager
def chain(work: Path, transport: str) -> Iterator[Chain]:
    c = Chain(work, transport, new_key())
    try:
        yield c
    finally:
        c.close()


class Tally:
    """One case's attempts, each held, breached or crashed, and what was seen."""

    def __init__(self, case: str):
        self.case, self.held, self.breached, self.crashed, self.seen = case, 0, 0, 0, []

    def attempt(self, c: Chain | None, held: bool, what: str) -> None:
        if c is None or c.dead():
            self.crashed += 1
            self.seen.append(f"{what}: crashed ({', '.join(c.dead()) if c else 'no deployment'})")
        elif held:
            self.held += 1
        else:
            self.breached += 1
            self.seen.append(f"{what}: breached")

    def row(self, extra: str = "") -> dict:
        detail = "; ".join(self.seen[:3]) or "all held"
        return {"family": FAMILY, "case": self.case, "attempts": self.held + self.breached + self.crashed,
                "held": self.held, "breached": self.breached, "crashed": self.crashed,
                "detail": f"{detail}{extra}"}


def forge_sample(c: Chain, seq: int) -> bool:
    """A sample of seq ``seq`` on the source's port from a plain peer; whether the ticks go on."""
    c.g.session.put(f"{c.ns}/source/port/X", pack_sample(0.0, seq, 0.5))
    time.sleep(0.1)
    return c.goes_on()


def forged_first_samples(work: Path, seqs: list[int]) -> dict:
    tally = Tally("forged seq, writer's first")
    for seq in seqs:
        try:
            with chain(work, "zenoh") as c:
                c.master.wait_tick(20, GOING_ON_TIMEOUT_S)
                tally.attempt(c, forge_sample(c, seq), f"seq {seq}")
        except Exception as e:  # the deployment itself failed
            tally.attempt(None, False, f"seq {seq}: {type(e).__name__}")
    return tally.row()


def forged_samples_going_back(work: Path, seqs: list[int]) -> dict:
    """One deployment for all, rebuilt after a wedge (a wedged clock stays wedged)."""
    tally = Tally("forged seq, after writes")
    left = list(seqs)
    while left:
        try:
            with chain(work, "zenoh") as c:
                c.g.component("source").Run(n=5, wait=False)
                c.master.wait_tick(60, GOING_ON_TIMEOUT_S)
                while left:
                    seq = left.pop(0)
                    held = forge_sample(c, seq)
                    tally.attempt(c, held, f"seq {seq}")
                    if not held:
                        break
        except Exception as e:  # the deployment itself failed
            tally.attempt(None, False, f"seq {seq}: {type(e).__name__}")
    return tally.row()


def zenoh_forgers(c: Chain) -> dict[str, Callable[[int], None]]:
    """Each kind of forgery through Zenoh, as a function of the tick under way."""
    put = c.g.session.put
    copied = []
    spy = c.g.session.declare_subscriber(done_key(c.ns, "source"), lambda s: copied.append(s))
    time.sleep(0.2)
    spy.undeclare()

    def report(tick: int) -> bytes:
        return encode({"tick": tick, "seqs": {"Y": 10**9}})

    def other_s_tag(tick: int) -> None:
        if copied:
            put(done_key(c.ns, "sink"), copied[-1].payload.to_bytes(), attachment=copied[-1].attachment)

    return {
        "report, no tag": lambda tick: put(done_key(c.ns, "sink"), report(tick)),
        "report, wrong tag": lambda tick: put(done_key(c.ns, "sink"), report(tick), attachment=bytes(TAG_BYTES)),
        "report, source's tag": other_s_tag,
        "tick, no tag": lambda tick: put(clock_key(c.ns), pack_sample(1.0, tick + 1, {
            "tick": tick + 1, "t_s": 1.0, "seqs": {"source/X": 10**9}})),
    }


def link_forgers(c: Chain) -> dict[str, Callable[[int], None]]:
    """Each kind of forgery on the link from a socket of the forger's, bound under the sink's name."""
    foreign = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    foreign.bind(f"\0{c.address}/sink/forged-{os.getpid()}")
    master = f"\0{c.address}"
    sink_sockets = [b"\0" + line.split()[-1][1:].encode() for line in Path("/proc/net/unix").read_text().splitlines()
                    if line.split()[-1].startswith(f"@{c.address}/sink/") and "forged" not in line]
    hello = encode({"comp": "sink", "hello": True})

    def report(tick: int) -> bytes:
        return encode({"comp": "sink", "tick": tick, "seqs": {"Y": 10**9}, "samples": {}})

    def tick_to_sink(tick: int) -> None:
        data = pack_sample(1.0, tick + 1, {"tick": tick + 1, "t_s": 1.0, "seqs": {"source/X": 10**9}})
        for name in sink_sockets:
            with contextlib.suppress(BlockingIOError):  # its queue is full: it is stopped
                foreign.sendto(data, socket.MSG_DONTWAIT, name)

    return {
        "hello, unsealed": lambda tick: foreign.sendto(hello, master),
        "hello, wrong tag": lambda tick: foreign.sendto(bytes(TAG_BYTES) + hello, master),
        "report, unsealed": lambda tick: foreign.sendto(report(tick), master),
        "report, wrong tag": lambda tick: foreign.sendto(bytes(TAG_BYTES) + report(tick), master),
        "tick to the sink's socket": tick_to_sink,
    }


def stop_forge_continue(c: Chain, forgers: dict[str, Callable[[int], None]], forgeries: Tally, going_on: Tally) -> None:
    """Stop the sink, try each kind of forgery (held: the clock did not move), continue it (held:
    the deployment goes on)."""
    sink = c.procs["sink"]
    os.kill(sink.pid, signal.SIGSTOP)
    try:
        time.sleep(0.3)
        for kind, forge in forgers.items():
            at = c.master.tick
            for _ in range(FORGED_EACH):
                forge(at)
            time.sleep(STOPPED_S / len(forgers))
            forgeries.attempt(c, c.master.tick == at, f"{kind}: tick {at} -> {c.master.tick}")
    finally:
        os.kill(sink.pid, signal.SIGCONT)
    going_on.attempt(c, c.goes_on(), f"continued at tick {c.master.tick}")


def stopped_past_the_lease(work: Path, transports: tuple[str, ...]) -> dict:
    """The sink stopped until the master drops it (its Zenoh lease ran out), forged reports as it
    meanwhile; held: continued, it comes back and the deployment goes on with it."""
    tally = Tally("SIGSTOP past the lease, SIGCONT")
    for transport in transports:
        try:
            with chain(work, transport) as c:
                c.master.wait_tick(20, GOING_ON_TIMEOUT_S)
                forgers = (zenoh_forgers if transport == "zenoh" else link_forgers)(c)
                os.kill(c.procs["sink"].pid, signal.SIGSTOP)
                try:
                    deadline = time.monotonic() + LEASE_WAIT_S
                    while "sink" not in c.master.lost and time.monotonic() < deadline:
                        for forge in forgers.values():
                            forge(c.master.tick)
                        time.sleep(0.2)
                finally:
                    os.kill(c.procs["sink"].pid, signal.SIGCONT)
                back = "sink" in c.master.lost and c.rejoined("sink")
                tally.attempt(c, back and c.goes_on(), f"{transport}: {'' if back else 'not '}back")
        except Exception as e:  # the deployment itself failed
            tally.attempt(None, False, f"{transport}: {type(e).__name__}")
    return tally.row()


def forged_messages(work: Path, rounds: int) -> list[dict]:
    zenoh_forged, link_forged = Tally("forged zenoh reports/ticks"), Tally("forged link datagrams")
    going_on, restarts = Tally("SIGSTOP, forge, SIGCONT"), Tally("kill and restart a participant")
    refused = {}
    for transport, tally, forgers_of in (("zenoh", zenoh_forged, zenoh_forgers), ("link", link_forged, link_forgers)):
        with chain(work, transport) as c:
            c.master.wait_tick(20, GOING_ON_TIMEOUT_S)
            for _ in range(rounds):
                stop_forge_continue(c, forgers_of(c), tally, going_on)
            for name in ("sink", "source")[:rounds]:
                c.restart(name)
                back = c.rejoined(name)
                restarts.attempt(c, back and c.goes_on(), f"{name} on {transport}: {'' if back else 'not '}back")
            refused[transport] = c.master.refused
    return [zenoh_forged.row(f" (refused {refused['zenoh']})"), link_forged.row(f" (refused {refused['link']})"),
            going_on.row(), restarts.row()]


def run(quick: bool = False) -> list[dict]:
    """Runs every hostile case of the family against the real parts, and cleans up."""
    with tempfile.TemporaryDirectory(prefix="doors_lockstep_") as tmp:
        work = Path(tmp)
        return [forged_first_samples(work, FIRST_SEQS[:3] if quick else FIRST_SEQS),
                forged_samples_going_back(work, BACK_SEQS[:4] if quick else BACK_SEQS),
                *forged_messages(work, rounds=1 if quick else 2),
                stopped_past_the_lease(work, ("link",) if quick else ("zenoh", "link"))]


def main() -> int:
    started = time.monotonic()
    rows = run(quick="--quick" in sys.argv[1:])
    print(f"{'case':<32} {'attempts':>8} {'held':>5} {'breached':>8} {'crashed':>7}  detail")
    for r in rows:
        print(f"{r['case']:<32} {r['attempts']:>8} {r['held']:>5} {r['breached']:>8} {r['crashed']:>7}  {r['detail']}")
    print(f"({time.monotonic() - started:.0f} s)")
    return 0 if all(r["breached"] == 0 and r["crashed"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
