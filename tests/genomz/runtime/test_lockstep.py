"""Lockstep across processes: deterministic to the bit, and readers pinned to the tick, with the
ticks through Zenoh, through the clock link (Unix datagrams) or a mix of both."""

import contextlib
import math
import queue
import signal
import subprocess
import sys
import threading
import time
from types import SimpleNamespace
from typing import Callable, Iterator

import msgpack
import pytest

import genomz
from genomz.runtime.lockstep import (
    CENSUS_TICK, MAX_SKIP_S, ClockMaster, LockstepClock, MasterLink, ParticipantLink, PinnedPorts, done_key,
    new_link_address,
)
from genomz.runtime.lockstep.wire import tick_datagrams
from genomz.process import ComponentPlan, ProcessPlan
from genomz.procs import stop_processes
from genomz.transport import alive_key, clock_key, open_session, pack_sample, unpack_sample
from tests.support import ROOT, unique_ns, wait_for

SOURCE = str(ROOT / "tests/fixtures/components/chain_source.py")
SINK = str(ROOT / "tests/fixtures/components/chain_sink.py")
CHAIN = {SINK: {"X": "source/X"}}
"""What each spec of the chain reads."""
TICKS = 120  # at 200 Hz: 0.6 s of simulated time


TRANSPORTS = ("zenoh", "link", "mixed")
"""How the ticks travel: all through Zenoh, all through the link, the source's through the link."""


def links_of(transport: str) -> tuple[str | None, str | None, str | None]:
    """The master's link address, the source process's and the sink process's."""
    address = None if transport == "zenoh" else new_link_address()
    return address, address, address if transport == "link" else None


def start_process(tmp_path, ns: str, name: str, spec: str, params: dict | None = None,
                  link: str | None = None) -> subprocess.Popen:
    component = ComponentPlan(spec=spec, params=params or {}, connections=CHAIN.get(spec, {}))
    plan = ProcessPlan(name=name, ns=ns, clock="lockstep", components=[component], clock_link=link)
    path = tmp_path / f"{name}.json"
    path.write_text(plan.to_json())
    return subprocess.Popen([sys.executable, "-m", "genomz.process", str(path)], cwd=ROOT)


def reap(procs: list[subprocess.Popen]) -> None:
    """Wait for each process to exit (asked to), kill it if it lingers."""
    stop_processes(procs, [(None, 10.0), (signal.SIGKILL, 5.0)])


def run_chain(tmp_path, ns: str, sink_params: dict | None = None, transport: str = "zenoh",
              observer: object | None = None) -> tuple[list[bytes], list[bytes], list[int]]:
    """Run source and sink in two lockstep processes for TICKS ticks; their raw port samples."""
    master_link, source_link, sink_link = links_of(transport)
    procs = [start_process(tmp_path, ns, "p_source", SOURCE, link=source_link),
             start_process(tmp_path, ns, "p_sink", SINK, sink_params, link=sink_link)]
    got: dict[str, list[bytes]] = {"source": [], "sink": []}
    lock = threading.Lock()

    def collect(sample):
        with lock:
            got[str(sample.key_expr).split("/")[1]].append(sample.payload.to_bytes())

    with genomz.connect(ns=ns) as g:
        try:
            source, sink = g.component("source", timeout=15), g.component("sink", timeout=15)
            subs = [g.session.declare_subscriber(f"{ns}/source/port/X", collect),
                    g.session.declare_subscriber(f"{ns}/sink/port/Y", collect)]
            time.sleep(0.5)  # let the subscriptions reach the writers before tick 0
            rq_source = source.Run(n=TICKS // 2, wait=False)
            rq_sink = sink.Run(n=TICKS, wait=False)
            master = ClockMaster(g.session, ns, ["source", "sink"], rate_hz=200, link=master_link,
                                 observer=observer).start(ticks=TICKS)
            assert master.wait_tick(TICKS - 1, timeout_s=60)
            rq_source.wait(timeout=10)
            seen = rq_sink.wait(timeout=10)["seen"]
            master.stop()
            time.sleep(0.5)  # let the last samples, still travelling on a busy machine, arrive
            for s in subs:
                s.undeclare()
            source.kill()
            sink.kill()
        finally:
            reap(procs)
    return got["source"], got["sink"], seen


def test_two_lockstep_runs_give_the_same_port_data_bit_for_bit(tmp_path):
    first = run_chain(tmp_path, unique_ns("lockstep_a"))
    second = run_chain(tmp_path, unique_ns("lockstep_b"))
    assert len(first[0]) == TICKS // 2 and len(first[1]) == TICKS
    assert first == second


@pytest.mark.parametrize("transport", ["link", "mixed"])
def test_ticks_through_the_link_give_the_port_data_of_ticks_through_zenoh_bit_for_bit(tmp_path, transport):
    assert run_chain(tmp_path, unique_ns(f"lockstep_{transport}"), transport=transport) == \
        run_chain(tmp_path, unique_ns("lockstep_zenoh"))


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_a_reader_sees_the_value_of_the_previous_tick(tmp_path, transport):
    _, _, seen = run_chain(tmp_path, unique_ns("lockstep_pin"), transport=transport)
    # sink runs every tick (5 ms), source every other tick (10 ms) from tick 0: at tick k the
    # sink sees what the source had written by the end of tick k-1, i.e. ceil(k/2) samples
    assert seen == [(k + 1) // 2 for k in range(TICKS)]


def test_on_the_link_a_participant_is_ticked_only_at_the_ticks_a_task_of_it_is_due(tmp_path):
    """The source's 10 ms task on a 5 ms tick: the master sends it every other tick (its reports
    say when its task is due next), and the sink still sees at each tick what the source wrote
    by the end of the one before."""
    stamps = Stamps()
    _, _, seen = run_chain(tmp_path, unique_ns("lockstep_due"), transport="link", observer=stamps)
    reported = {c: [e[1] for e in stamps.events if e[0] == "report" and e[2] == c] for c in ("source", "sink")}
    assert reported["sink"] == [CENSUS_TICK, *range(TICKS)]
    assert reported["source"] == [CENSUS_TICK, *range(0, TICKS, 2)]
    assert seen == [(k + 1) // 2 for k in range(TICKS)]


@pytest.mark.parametrize("transport", ["zenoh", "link"])
def test_at_tick_0_a_slow_reader_does_not_see_what_its_writer_wrote_during_tick_0(tmp_path, transport):
    """The census before tick 0 pins tick 0's reads like any other tick's."""
    _, _, seen = run_chain(tmp_path, unique_ns("lockstep_t0"), {"first_read_delay_s": 0.2}, transport)
    assert seen == [(k + 1) // 2 for k in range(TICKS)]


@pytest.mark.parametrize("transport", ["zenoh", "link"])
def test_a_participant_that_dies_is_dropped_and_the_others_tick_on(tmp_path, transport):
    ns = unique_ns("lockstep_lost")
    master_link, source_link, sink_link = links_of(transport)
    procs = [start_process(tmp_path, ns, "p_source", SOURCE, link=source_link),
             start_process(tmp_path, ns, "p_sink", SINK, link=sink_link)]
    with genomz.connect(ns=ns) as g:
        master = None
        try:
            sink = g.component("sink", timeout=15)
            g.component("source", timeout=15)
            master = ClockMaster(g.session, ns, ["source", "sink"], rate_hz=200, link=master_link).start()
            assert master.wait_tick(20, timeout_s=30)
            procs[0].kill()  # the source's process dies without a word
            procs[0].wait(10)
            reached = master.tick
            assert master.wait_tick(reached + 100, timeout_s=30), "the clock stopped with its participant"
            assert master.lost == ["source"] and master.participants == ["sink"]
            sink.kill()
        finally:
            if master is not None:
                master.stop()
            for p in procs:
                if p.poll() is None:
                    p.kill()
                p.wait(10)


HARD_OF_HEARING = """
import sys, zenoh
from genomz.runtime.lockstep import done_key
from genomz.transport import alive_key, clock_key, open_session, unpack_sample
from genomz.types import encode
ns = sys.argv[1]
session = open_session()
token = session.liveliness().declare_token(alive_key(ns, "deaf"))
ticks = session.declare_subscriber(clock_key(ns), zenoh.handlers.FifoChannel(64))
copies = {}
print("ready", flush=True)
while True:
    _, tick, _ = unpack_sample(ticks.recv().payload.to_bytes())
    copies[tick] = copies.get(tick, 0) + 1
    if copies[tick] == 2:  # deaf to the first copy of every tick
        session.put(done_key(ns, "deaf"), encode({"tick": tick, "seqs": {}}))
    if tick == 2:
        break
token.undeclare(); ticks.undeclare(); session.close()
"""


def test_the_master_sends_a_tick_again_to_a_participant_that_missed_it():
    ns = unique_ns("lockstep_resend")
    proc = subprocess.Popen([sys.executable, "-c", HARD_OF_HEARING, ns], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    with genomz.connect(ns=ns) as g:
        master = None
        try:
            assert proc.stdout.readline().strip() == "ready"
            started = time.monotonic()
            master = ClockMaster(g.session, ns, ["deaf"], rate_hz=200).start(ticks=2)
            assert master.wait_tick(1, timeout_s=20), "the master did not send the ticks again"
            # the census and ticks 0 and 1 each went through only on their second copy
            assert time.monotonic() - started >= 3 * ClockMaster.RESEND_AFTER_S
        finally:
            if master is not None:
                master.stop()
            if proc.poll() is None:
                proc.kill()
            proc.wait(10)


class FakeInPort:
    """An in port as PinnedPorts sees it: what it received, whether its writer lives."""

    def __init__(self, received: int, alive: bool):
        self.remote, self.received, self.alive = "source/X", received, alive

    def pin(self, seq):
        pass

    def progress(self) -> tuple[int, int, int]:
        return 0, self.received, 0

    def writer_alive(self) -> bool:
        return self.alive


def test_a_tick_does_not_wait_for_samples_of_a_writer_that_died_after_its_report():
    """Its report can outrun its last samples (the link is quicker than Zenoh): they never come."""
    targets = {"X": 5}
    assert not PinnedPorts({"X": FakeInPort(received=3, alive=True)}).caught_up(targets)
    assert PinnedPorts({"X": FakeInPort(received=3, alive=False)}).caught_up(targets)
    assert PinnedPorts({"X": FakeInPort(received=5, alive=True)}).caught_up(targets)


def next_tick(link: ParticipantLink, after: int) -> dict:
    """The body of the first tick after ``after`` the link brings (a hello may bring a copy)."""
    while True:
        body = unpack_sample(link.recv())[2]
        if body["tick"] > after:
            return body


@contextlib.contextmanager
def master_of_two_links(what: str, ticks: int = 2,
                        **master_args) -> Iterator[tuple[ClockMaster, ParticipantLink, ParticipantLink]]:
    """A master ticking ``ticks`` times for participants ``a`` and ``b``, alive (their tokens) and on
    its link, whose ticks and reports the test exchanges by hand."""
    ns, address = unique_ns(what), new_link_address()
    tokens_session = open_session()
    tokens = [tokens_session.liveliness().declare_token(alive_key(ns, c)) for c in ("a", "b")]
    a, b = ParticipantLink(address, "a"), ParticipantLink(address, "b")
    try:
        with genomz.connect(ns=ns) as g:
            master = ClockMaster(g.session, ns, ["a", "b"], rate_hz=200, link=address, **master_args).start(ticks=ticks)
            try:
                yield master, a, b
            finally:
                master.stop()
    finally:
        a.close()
        b.close()
        for token in tokens:
            token.undeclare()
        tokens_session.close()


def test_on_the_link_each_tick_brings_the_samples_its_participants_reported_with_the_last_one():
    with master_of_two_links("relay") as (master, a, b):
        assert [next_tick(p, CENSUS_TICK - 1)["tick"] for p in (a, b)] == [CENSUS_TICK] * 2
        a.report(CENSUS_TICK, {"X": 1}, {"X": b"x1"})  # written before ticking began
        b.report(CENSUS_TICK, {"Y": 0}, {})
        for body in (next_tick(p, CENSUS_TICK) for p in (a, b)):
            assert body["seqs"] == {"a/X": 1, "b/Y": 0} and body["samples"] == {"a/X": b"x1"}
        a.report(0, {"X": 1}, {})
        b.report(0, {"Y": 1}, {"Y": b"y1"})
        for body in (next_tick(p, 0) for p in (a, b)):
            assert body["seqs"] == {"a/X": 1, "b/Y": 1} and body["samples"] == {"b/Y": b"y1"}


def test_a_participant_not_due_gets_no_tick_and_its_next_one_brings_the_samples_it_missed():
    with master_of_two_links("skipped", ticks=4) as (master, a, b):
        for p in (a, b):
            next_tick(p, CENSUS_TICK - 1)
        a.report(CENSUS_TICK, {}, {}, next_s=0.0)
        b.report(CENSUS_TICK, {"Y": 0}, {})
        for p in (a, b):
            next_tick(p, CENSUS_TICK)
        a.report(0, {}, {}, next_s=0.015)  # its task is due next at tick 3
        for tick in range(3):
            if tick:
                assert next_tick(b, tick - 1)["tick"] == tick
            b.report(tick, {"Y": tick + 1}, {"Y": b"y%d" % (tick + 1)})
        first_after_0 = unpack_sample(a.recv())[2]  # nothing came for ticks 1 and 2, not even on a hello
        assert first_after_0["tick"] == 3 and first_after_0["t_s"] == pytest.approx(0.015)
        assert first_after_0["seqs"] == {"b/Y": 3} and first_after_0["samples"] == {"b/Y": b"y3"}
        assert next_tick(b, 2)["samples"] == {"b/Y": b"y3"}
        for p in (a, b):
            p.report(3, {}, {})
        assert master.wait_tick(3, timeout_s=20)


def test_a_tick_at_which_nobody_is_due_passes_at_once():
    with master_of_two_links("nobody_due", ticks=3) as (master, a, b):
        for tick, next_s in ((CENSUS_TICK, 0.0), (0, 0.010)):
            for p in (a, b):
                next_tick(p, tick - 1)
                p.report(tick, {}, {}, next_s=next_s)
        assert [next_tick(p, 0)["tick"] for p in (a, b)] == [2, 2]  # tick 1 went by, sent to nobody
        for p in (a, b):
            p.report(2, {}, {})
        assert master.wait_tick(2, timeout_s=20) and master.stuck is None


def test_a_report_that_puts_its_next_task_far_ahead_goes_without_ticks_for_max_skip_s_at_most():
    """A forged report cannot starve a participant of ticks for longer than MAX_SKIP_S."""
    skip = round(MAX_SKIP_S * 200)  # ticks at 200 Hz
    with master_of_two_links("far_ahead", ticks=skip + 2) as (master, a, b):
        for tick in (CENSUS_TICK, 0):
            for p in (a, b):
                next_tick(p, tick - 1)
            a.report(tick, {}, {}, next_s=0.0 if tick == CENSUS_TICK else 1e9)
            b.report(tick, {}, {})
        for tick in range(1, skip + 1):
            assert next_tick(b, tick - 1)["tick"] == tick
            b.report(tick, {}, {})
        assert next_tick(a, 0)["tick"] == skip


class RelayedInPort(FakeInPort):
    """An in port whose writer's samples come only with the ticks (its zenoh subscription gone)."""

    decl = SimpleNamespace(direction="in")

    def __init__(self):
        super().__init__(received=0, alive=True)

    def take_relayed(self, remote: str, data: bytes) -> None:
        self.received = max(self.received, unpack_sample(data)[1])


def test_a_tick_whose_samples_were_lost_waits_for_the_tick_sent_again_and_then_runs():
    """The tick's datagram came but not the part with its samples: the participant must keep
    reading the link while it waits (the master sends the whole tick again), or wait forever."""
    address = new_link_address()
    heard: queue.Queue[tuple[str, dict]] = queue.Queue()
    master = MasterLink(address, lambda comp, body: heard.put((comp, body)))
    clock = LockstepClock(None, "ns", "r", link=address)
    port = RelayedInPort()
    clock.attach(["main"], {"X": port}, dict)
    ran = threading.Event()
    task = threading.Thread(target=lambda: clock.wait_until("main", 0.0) and ran.set(), daemon=True)
    try:
        assert heard.get(timeout=2)[1].get("hello")
        task.start()
        master.send("r", [pack_sample(0.0, CENSUS_TICK, {"tick": CENSUS_TICK, "t_s": 0.0, "seqs": {}})])
        while heard.get(timeout=2)[1].get("tick") != CENSUS_TICK:
            pass
        body = {"tick": 0, "t_s": 0.0, "seqs": {"source/X": 1}}
        master.send("r", [pack_sample(0.0, 0, body)])  # as if the part before it was lost
        assert not ran.wait(0.5) and port.received == 0
        master.send("r", tick_datagrams(0.0, 0, body, {"source/X": pack_sample(0.0, 1, 1.0)}))
        assert ran.wait(2), "the participant did not take the tick sent again"
        assert port.received == 1 and clock.tick == 0
    finally:
        clock.cycle_done("main", 0.0)
        clock.stop()
        task.join(2)
        master.close()


@contextlib.contextmanager
def source_and_sink(tmp_path, ns: str) -> Iterator[tuple[genomz.Client, object, object, Callable[[], ClockMaster]]]:
    """The chain's source and sink in two lockstep processes, their ticks through Zenoh: a
    client, their proxies and what starts their master; all of it stopped afterwards."""
    procs = [start_process(tmp_path, ns, "p_source", SOURCE), start_process(tmp_path, ns, "p_sink", SINK)]
    masters: list[ClockMaster] = []

    def start_master() -> ClockMaster:
        masters.append(ClockMaster(g.session, ns, ["source", "sink"], rate_hz=200).start())
        return masters[-1]

    with genomz.connect(ns=ns) as g:
        try:
            source, sink = g.component("source", timeout=15), g.component("sink", timeout=15)
            yield g, source, sink, start_master
            source.kill()
            sink.kill()
        finally:
            for master in masters:
                master.stop()
            reap(procs)


def test_a_forged_sample_with_a_low_seq_on_a_source_key_does_not_freeze_the_ticks(tmp_path):
    """The source wrote 5 samples and is idle: a sample with seq -1 on its key was the latest the
    sink had, below the 5 the master asks for, and the clock waited for good."""
    ns = unique_ns("lockstep_forged")
    with source_and_sink(tmp_path, ns) as (g, source, sink, start_master):
        source.Run(n=5, wait=False)
        rq_sink = sink.Run(n=400, wait=False)
        master = start_master()
        assert master.wait_tick(30, timeout_s=30)
        g.session.put(f"{ns}/source/port/X", pack_sample(0.0, -1, 0.5))
        reached = master.tick
        assert master.wait_tick(reached + 100, timeout_s=30), f"the clock froze at tick {master.tick}"
        seen = rq_sink.wait(timeout=30)["seen"]
        assert seen[:10] == [(k + 1) // 2 for k in range(10)] and seen[20] == 5
        expected = [{"name": "X", "received": 6, "dropped_invalid": 0, "dropped_too_large": 0, "epochs": 1,
                     "remote": "source/X"}]
        assert wait_for(lambda: sink.port("genom_state").read(timeout=5).value["ports"] == expected, 10)


class EpochPort(FakeInPort):
    """An in port whose writer may have begun epochs: (epochs, latest seq, last seq before)."""

    def __init__(self, epochs: int, latest: int, before: int = 0):
        super().__init__(received=latest, alive=True)
        self.epochs, self.before, self.asked = epochs, before, 0

    def progress(self) -> tuple[int, int, int]:
        return self.epochs, self.received, self.before

    def ask_writer(self) -> None:
        self.asked += 1


def test_a_restarted_writer_s_lower_seqs_are_waited_for_in_its_new_epoch():
    port = EpochPort(epochs=0, latest=10)
    ports = PinnedPorts({"X": port})
    assert ports.caught_up({"X": 10})
    ports.pin({"X": 10})
    assert not ports.caught_up({"X": 3})  # restarted, at 3: the old epoch's 10 must not count
    assert port.asked == 1  # and it is asked for its last sample
    assert ports.caught_up({"X": 0})  # restarted, nothing written yet: nothing to wait for
    port.epochs, port.received, port.before = 1, 3, 10
    assert ports.caught_up({"X": 3})
    ports.pin({"X": 3})
    assert not ports.caught_up({"X": 4})  # from now on the new epoch is followed, tick by tick
    port.received = 4
    assert ports.caught_up({"X": 4})


def test_a_new_epoch_seen_before_its_writer_reported_it_is_followed_once_it_does():
    port = EpochPort(epochs=0, latest=10)
    ports = PinnedPorts({"X": port})
    ports.pin({"X": 10})
    port.epochs, port.received, port.before = 1, 1, 10  # the restarted writer's first sample came first
    assert ports.caught_up({"X": 10})  # its report of 1 did not come yet: the 10 it had reached counts
    ports.pin({"X": 10})
    assert ports.caught_up({"X": 1})
    ports.pin({"X": 1})
    assert not ports.caught_up({"X": 2})


MUTE_AFTER_TICK_0 = """
import sys, zenoh
from genomz.runtime.lockstep import done_key
from genomz.transport import alive_key, clock_key, open_session, unpack_sample
from genomz.types import encode
ns = sys.argv[1]
session = open_session()
token = session.liveliness().declare_token(alive_key(ns, "mute"))
ticks = session.declare_subscriber(clock_key(ns), zenoh.handlers.FifoChannel(64))
print("ready", flush=True)
while True:
    _, tick, _ = unpack_sample(ticks.recv().payload.to_bytes())
    if tick <= 0:
        session.put(done_key(ns, "mute"), encode({"tick": tick, "seqs": {}}))
"""


def test_a_tick_with_no_report_for_the_bound_stops_the_master_saying_who_it_waited_for():
    ns = unique_ns("lockstep_stuck")
    proc = subprocess.Popen([sys.executable, "-c", MUTE_AFTER_TICK_0, ns], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    said: list[str] = []
    with genomz.connect(ns=ns) as g:
        master = None
        try:
            assert proc.stdout.readline().strip() == "ready"
            started = time.monotonic()
            master = ClockMaster(g.session, ns, ["mute"], rate_hz=200, log=said.append, stuck_after_s=1.5).start()
            master.wait_tick(10, timeout_s=30)
            assert master.stuck == "tick 1 stuck 1.5 s waiting for mute" and master.tick == 1
            assert said[-1] == "lockstep: tick 1 stuck 1.5 s waiting for mute; stopping"
            assert 1.5 <= time.monotonic() - started < 20
        finally:
            if master is not None:
                master.stop()
            proc.kill()
            proc.wait(10)


def test_a_forged_seq_far_ahead_makes_no_tick_wait_and_the_writer_s_own_seqs_are_followed_again():
    port = EpochPort(epochs=0, latest=10**12)  # a forged sample after the writer's 50
    ports = PinnedPorts({"X": port})
    assert ports.caught_up({"X": 51})
    ports.pin({"X": 51})
    port.epochs, port.received, port.before = 1, 51, 10**12  # the writer's 51: below, a new epoch
    assert ports.caught_up({"X": 51})
    ports.pin({"X": 51})
    assert not ports.caught_up({"X": 52})  # the writer's epoch is followed again: its 52 is waited for


def test_forged_clock_messages_and_reports_stop_neither_a_participant_nor_the_master(tmp_path):
    ns = unique_ns("lockstep_forged_clock")
    with source_and_sink(tmp_path, ns) as (g, source, sink, start_master):
        rq_sink = sink.Run(n=300, wait=False)
        master = start_master()
        assert master.wait_tick(20, timeout_s=30)
        forged = [{"tick": math.inf, "t_s": 0.0, "seqs": {}}, {"tick": 10**6, "t_s": math.nan, "seqs": {}},
                  {"tick": 10**6, "t_s": 1.0, "seqs": {"source/X": "five"}}, {"tick": 10**6, "t_s": 1.0, "seqs": []},
                  {"tick": 10**6, "t_s": 1.0, "samples": {"source/X": 5}}, "not a tick", [1, 2]]
        for body in forged:
            g.session.put(clock_key(ns), msgpack.packb([0.0, 0, body]))
            g.session.put(done_key(ns, "source"), msgpack.packb({"tick": master.tick + 1, "seqs": {"X": "five"}}))
        g.session.put(clock_key(ns), b"\xc1 garbage")
        reached = master.tick
        assert master.wait_tick(reached + 100, timeout_s=30), f"the clock stopped at tick {master.tick}"
        assert len(rq_sink.wait(timeout=30)["seen"]) == 300


class Stamps:
    """A TickObserver keeping what it was told, in order."""

    def __init__(self):
        self.events: list[tuple] = []

    def on_tick_start(self, tick: int) -> None:
        self.events.append(("start", tick))

    def on_tick_sending(self, tick: int) -> None:
        self.events.append(("sending", tick))

    def on_report(self, tick: int, comp: str) -> None:
        self.events.append(("report", tick, comp))


def test_an_observer_is_told_each_tick_s_start_first_send_and_first_report_of_each_participant():
    stamps = Stamps()
    with master_of_two_links("observed", observer=stamps) as (master, a, b):
        for tick in (CENSUS_TICK, 0, 1):
            for p in (a, b):
                next_tick(p, tick - 1)
            a.report(tick, {}, {})
            a.report(tick, {}, {})  # a copy: not a second report
            b.report(tick, {}, {})
        assert master.wait_tick(1, timeout_s=20)
    expected = []
    for tick in (CENSUS_TICK, 0, 1):
        expected += [("start", tick), ("sending", tick), ("report", tick, "a"), ("report", tick, "b")]
    assert stamps.events == expected
