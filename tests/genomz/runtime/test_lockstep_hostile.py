"""Lockstep against a peer that forges: samples of any seq, reports and ticks through Zenoh,
datagrams on the clock link, while a participant is stopped (SIGSTOP) and after it goes on."""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Iterator

import pytest

import genomz
from genomz.process import ComponentPlan, ProcessPlan
from genomz.procs import stop_processes
from genomz.runtime.lockstep import (
    CENSUS_TICK, CLOCK_KEY_ENV, ClockMaster, LockstepClock, MasterLink, done_key, new_key, new_link_address,
)
from genomz.runtime.lockstep.auth import TAG_BYTES
from genomz.transport import clock_key, pack_sample
from genomz.types import encode
from tests.support import ROOT, unique_ns, wait_for

SOURCE = str(ROOT / "tests/fixtures/components/chain_source.py")
SINK = str(ROOT / "tests/fixtures/components/chain_sink.py")
CHAIN = {SINK: {"X": "source/X"}}
"""What each spec of the chain reads."""
ENOUGH_TICKS = 40
"""Ticks the clock must still go after a forgery: a wedged clock goes none."""


def start_process(tmp_path: Path, ns: str, name: str, spec: str, link: str | None, key: bytes | None) -> subprocess.Popen:
    plan = ProcessPlan(name=name, ns=ns, clock="lockstep", components=[ComponentPlan(spec=spec, connections=CHAIN.get(spec, {}))],
                       clock_link=link)
    path = tmp_path / f"{name}.json"
    path.write_text(plan.to_json())
    env = {k: v for k, v in os.environ.items() if k != CLOCK_KEY_ENV}
    if key is not None:
        env[CLOCK_KEY_ENV] = key.hex()
    return subprocess.Popen([sys.executable, "-m", "genomz.process", str(path)], cwd=ROOT, env=env)


@contextlib.contextmanager
def chain(tmp_path: Path, what: str, transport: str, key: bytes | None = None,
          ) -> Iterator[tuple[genomz.Client, str, list[subprocess.Popen], ClockMaster, str | None]]:
    """The chain's source and sink in two lockstep processes given ``key``, ticked by a master with
    it, through Zenoh or the link: a client, the namespace, the processes, the master, the link's
    address. Everything is stopped afterwards (a stopped process continued first)."""
    ns = unique_ns(what)
    address = new_link_address() if transport == "link" else None
    procs = [start_process(tmp_path, ns, "p_source", SOURCE, address, key),
             start_process(tmp_path, ns, "p_sink", SINK, address, key)]
    try:
        with genomz.connect(ns=ns) as g:
            g.component("source", timeout=15)
            g.component("sink", timeout=15)
            master = ClockMaster(g.session, ns, ["source", "sink"], rate_hz=200, link=address, key=key).start()
            try:
                yield g, ns, procs, master, address
            finally:
                master.stop()
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGCONT)
        stop_processes(procs, [(signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)])


def assert_ticks_go_on(master: ClockMaster, why: str) -> None:
    reached = master.tick
    assert master.wait_tick(reached + ENOUGH_TICKS, timeout_s=30) and master.stuck is None, \
        f"{why}: the clock stopped at tick {master.tick} ({master.stuck})"


def forge_samples(g: genomz.Client, ns: str, master: ClockMaster, seqs: list[int]) -> None:
    """Put a sample of each seq on the source's port, as a plain peer may; the ticks go on after each."""
    for seq in seqs:
        g.session.put(f"{ns}/source/port/X", pack_sample(0.0, seq, 0.5))
        time.sleep(0.1)  # let it reach the sink before the ticks that must not wait for it
        assert_ticks_go_on(master, f"a forged sample of seq {seq}")


@pytest.mark.parametrize("transport", ["zenoh", "link"])
def test_forged_samples_of_any_seq_before_their_writer_wrote_anything_leave_the_ticks_going(tmp_path, transport):
    """The source never writes: the forged sample is the first the sink has of it (seq -1 was the
    latest, below the 0 the master asks for, and the clock waited for good)."""
    with chain(tmp_path, "forged_first", transport) as (g, ns, procs, master, _):
        assert master.wait_tick(20, timeout_s=30)
        forge_samples(g, ns, master, [-1, 0, -(1 << 63), (1 << 63) - 1, 3, 2, 1])


def test_forged_samples_going_back_after_their_writer_wrote_leave_the_ticks_going(tmp_path):
    """The source wrote 5 and is idle: forged 3 then 2 began two epochs, and the 5 its own epoch
    reached was no longer known (the clock waited for good)."""
    with chain(tmp_path, "forged_back", "zenoh") as (g, ns, procs, master, _):
        g.component("source").Run(n=5, wait=False)
        assert master.wait_tick(60, timeout_s=30)
        forge_samples(g, ns, master, [3, 2, 1, -1, 0, (1 << 63) - 1, 4, -(1 << 63)])


@contextlib.contextmanager
def stopped(proc: subprocess.Popen) -> Iterator[None]:
    """``proc`` stopped (SIGSTOP) meanwhile, continued (SIGCONT) afterwards."""
    os.kill(proc.pid, signal.SIGSTOP)
    try:
        yield
    finally:
        os.kill(proc.pid, signal.SIGCONT)


def test_forged_reports_and_ticks_through_zenoh_neither_tick_on_without_a_stopped_participant_nor_stop_it(tmp_path):
    key = new_key()
    with chain(tmp_path, "forged_reports", "zenoh", key) as (g, ns, procs, master, _):
        assert master.wait_tick(20, timeout_s=30)
        real_reports: queue.Queue = queue.Queue()
        spy = g.session.declare_subscriber(done_key(ns, "source"), lambda s: real_reports.put(s))
        with stopped(procs[1]):  # the sink
            time.sleep(0.5)  # the tick under way waits for it now
            stopped_at = master.tick
            copied = real_reports.get(timeout=5)  # a report of the source, its tag with it
            for tick in range(stopped_at, stopped_at + 100):
                body = encode({"tick": tick, "seqs": {"Y": 10**9}})
                g.session.put(done_key(ns, "sink"), body)  # no tag
                g.session.put(done_key(ns, "sink"), body, attachment=bytes(TAG_BYTES))  # a wrong one
                g.session.put(done_key(ns, "sink"), copied.payload.to_bytes(), attachment=copied.attachment)
                g.session.put(clock_key(ns), pack_sample(0.0, tick + 1, {"tick": tick + 1, "t_s": 1.0,
                                                                          "seqs": {"source/X": 10**9}}))
            time.sleep(1.0)
            assert master.tick == stopped_at, "forged reports ticked on without the sink"
            assert master.refused >= 300
        spy.undeclare()
        assert_ticks_go_on(master, "the sink continued")


def participant_sockets(address: str, comp: str) -> list[bytes]:
    """The abstract names bound by ``comp``'s end of the link, as anyone on the machine reads them."""
    names = []
    for line in Path("/proc/net/unix").read_text().splitlines()[1:]:
        path = line.split()[-1] if len(line.split()) >= 8 else ""
        if path.startswith(f"@{address}/{comp}/"):
            names.append(b"\0" + path[1:].encode())
    return names


def test_forged_link_datagrams_from_a_foreign_socket_neither_tick_on_nor_steal_a_stopped_participant(tmp_path):
    """Hellos and reports as the sink, unsealed or sealed with a wrong tag, and ticks sent to the
    sink's own socket: dropped; once continued, the sink gets its ticks again."""
    key = new_key()
    with chain(tmp_path, "forged_link", "link", key) as (g, ns, procs, master, address):
        assert master.wait_tick(20, timeout_s=30)
        sink_sockets = participant_sockets(address, "sink")
        assert sink_sockets
        foreign = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        foreign.bind(f"\0{address}/sink/forged")
        try:
            with stopped(procs[1]):
                time.sleep(0.5)
                stopped_at = master.tick
                for tick in range(stopped_at, stopped_at + 100):
                    hello = encode({"comp": "sink", "hello": True})
                    report = encode({"comp": "sink", "tick": tick, "seqs": {"Y": 10**9}, "samples": {}})
                    forged_tick = pack_sample(1.0, tick + 1, {"tick": tick + 1, "t_s": 1.0, "seqs": {"source/X": 10**9}})
                    for data in (hello, bytes(TAG_BYTES) + hello, report, bytes(TAG_BYTES) + report):
                        foreign.sendto(data, f"\0{address}")
                    for name in sink_sockets:
                        with contextlib.suppress(BlockingIOError):  # its queue is full: it is stopped
                            foreign.sendto(forged_tick, socket.MSG_DONTWAIT, name)
                time.sleep(1.0)
                assert master.tick == stopped_at, "forged datagrams ticked on without the sink"
                assert master.refused >= 400
            assert_ticks_go_on(master, "the sink continued")
        finally:
            foreign.close()


def test_a_participant_stopped_and_continued_without_forgery_goes_on(tmp_path):
    key = new_key()
    with chain(tmp_path, "stop_cont", "link", key) as (g, ns, procs, master, _):
        assert master.wait_tick(20, timeout_s=30)
        with stopped(procs[0]):
            time.sleep(1.0)
        assert_ticks_go_on(master, "the source continued")
        assert master.refused == 0


def test_on_the_link_a_participant_takes_a_tick_of_the_master_that_skips_ahead():
    """Dropped while it was stopped, a participant is ticked again from the tick under way: it
    must take it, though nothing said it was not due before (datagrams from the master's own
    address are the master's)."""
    address = new_link_address()
    heard: queue.Queue[tuple[str, dict]] = queue.Queue()
    master = MasterLink(address, lambda comp, body: heard.put((comp, body)))
    clock = LockstepClock(None, "ns", "r", link=address)
    clock.attach(["main"], {}, dict)
    ran_at: queue.Queue[int] = queue.Queue()

    def task() -> None:
        for t_s in (0.0, 0.005):
            if not clock.wait_until("main", t_s):
                return
            ran_at.put(clock.tick)
            clock.cycle_done("main", t_s)

    thread = threading.Thread(target=task, daemon=True)
    try:
        assert heard.get(timeout=2)[1].get("hello")
        thread.start()
        for tick in (CENSUS_TICK, 0):
            master.send("r", [pack_sample(0.0, tick, {"tick": tick, "t_s": 0.0, "seqs": {}})])
            while heard.get(timeout=2)[1].get("tick") != tick:
                pass
        assert ran_at.get(timeout=2) == 0
        master.send("r", [pack_sample(0.035, 7, {"tick": 7, "t_s": 0.035, "seqs": {}})])
        assert ran_at.get(timeout=2) == 7
    finally:
        clock.stop()
        thread.join(2)
        master.close()


def test_a_master_whose_participant_never_comes_alive_gives_up_saying_whom_it_waited_for():
    said: list[str] = []
    with genomz.connect(ns=unique_ns("lockstep_never")) as g:
        master = ClockMaster(g.session, g.ns, ["ghost"], rate_hz=200, log=said.append, stuck_after_s=1.0).start()
        try:
            assert master.wait_tick(0, timeout_s=30)
            assert master.stuck == "the start stuck 1 s waiting for ghost"
            assert said == ["lockstep: the start stuck 1 s waiting for ghost; stopping"]
        finally:
            master.stop()


@pytest.mark.parametrize("transport", ["zenoh", "link"])
def test_a_participant_stopped_past_its_liveliness_lease_is_dropped_and_rejoins_once_continued(tmp_path, transport):
    """Stopped longer than the Zenoh lease, the sink is dropped and the source ticks on alone;
    continued, its token comes back: it takes the tick under way, far ahead of its own."""
    with chain(tmp_path, "long_stop", transport, new_key()) as (g, ns, procs, master, _):
        assert master.wait_tick(20, timeout_s=30)
        with stopped(procs[1]):
            assert wait_for(lambda: master.lost == ["sink"], 60), "the stopped sink was never dropped"
            assert_ticks_go_on(master, "the sink dropped")
        assert wait_for(lambda: master.rejoined == ["sink"], 60), "the continued sink never came back"
        assert_ticks_go_on(master, "the sink back")
        assert master.participants == ["sink", "source"]
