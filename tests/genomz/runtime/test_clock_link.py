"""The clock link: hellos until the master listens, ticks out, reports back, a wake-up."""

import queue
import socket
import threading

from genomz.model import Port
from genomz.runtime.lockstep.auth import new_key, seal
from genomz.runtime.lockstep.link import HELLO_EVERY_S, MAX_DATAGRAM, MasterLink, ParticipantLink, new_link_address, relayed
from genomz.runtime.lockstep.wire import TICK_PART_BYTES, tick_datagrams
from genomz.transport import unpack_sample
from genomz.types import Array, Str, Struct, decode, encode
from tests.support import wait_for


def start_master(address: str) -> tuple[MasterLink, "queue.Queue[tuple[str, dict]]"]:
    heard: queue.Queue[tuple[str, dict]] = queue.Queue()
    return MasterLink(address, lambda comp, body: heard.put((comp, body))), heard


def receive_in_thread(link: ParticipantLink) -> "queue.Queue[bytes | None]":
    got: queue.Queue[bytes | None] = queue.Queue()
    threading.Thread(target=lambda: got.put(link.recv()), daemon=True).start()
    return got


def test_a_participant_up_before_its_master_is_heard_once_the_master_listens():
    address = new_link_address()
    participant = ParticipantLink(address, "arm")  # its first hello goes nowhere
    got = receive_in_thread(participant)  # says hello again every HELLO_EVERY_S while it waits
    master, heard = start_master(address)
    try:
        assert heard.get(timeout=5 * HELLO_EVERY_S) == ("arm", {"comp": "arm", "hello": True})
        master.send("arm", [b"tick 0"])
        assert got.get(timeout=2) == b"tick 0"
        participant.report(0, {"joint_state": 3}, {"joint_state": b"sample 3"})
        comp, body = heard.get(timeout=2)
        while body.get("hello"):  # a hello sent before the tick arrived may come first
            comp, body = heard.get(timeout=2)
        assert (comp, body) == ("arm", {"comp": "arm", "tick": 0, "seqs": {"joint_state": 3},
                                         "samples": {"joint_state": b"sample 3"}})
    finally:
        participant.close()
        master.close()


def test_send_each_gives_each_participant_heard_its_own_and_a_gone_or_unknown_one_costs_nothing():
    address = new_link_address()
    master, heard = start_master(address)
    participants = [ParticipantLink(address, name) for name in ("arm", "force", "gone")]
    try:
        assert {heard.get(timeout=2)[0] for _ in participants} == {"arm", "force", "gone"}
        participants[2].close()
        waiting = [receive_in_thread(p) for p in participants[:2]]
        # the closed one's address refuses, and nobody said hello as "ghost": both ignored
        master.send_each([("gone", [b"tick 7"]), ("force", [b"tick 7 f"]), ("ghost", [b"?"]), ("arm", [b"tick 7 a"])])
        assert [w.get(timeout=2) for w in waiting] == [b"tick 7 a", b"tick 7 f"]
    finally:
        for p in participants:
            p.close()
        master.close()


def test_wake_returns_an_empty_message_to_a_blocked_receiver():
    participant = ParticipantLink(new_link_address(), "twin")  # no master at all
    try:
        got = receive_in_thread(participant)
        participant.wake()
        assert got.get(timeout=2) == b""
    finally:
        participant.close()


def test_samples_beyond_a_part_go_in_datagrams_before_the_tick_and_all_arrive_in_order():
    samples = {f"arm/p{i}": bytes([i]) * 5000 for i in range(20)}  # 100 kB in all
    datagrams = tick_datagrams(0.05, 10, {"tick": 10, "t_s": 0.05, "seqs": {"arm/p0": 3}}, samples)
    assert len(datagrams) >= 100_000 // TICK_PART_BYTES
    assert all(len(d) < MAX_DATAGRAM for d in datagrams)
    address = new_link_address()
    master, heard = start_master(address)
    participant = ParticipantLink(address, "force")
    try:
        assert heard.get(timeout=2)[0] == "force"
        master.send("force", datagrams)
        bodies = [unpack_sample(participant.recv())[2] for _ in datagrams]
        assert [b.get("part", False) for b in bodies] == [True] * (len(datagrams) - 1) + [False]
        assert bodies[-1]["seqs"] == {"arm/p0": 3}  # the tick itself comes last
        assert {k: v for b in bodies for k, v in b["samples"].items()} == samples
        assert participant.poll() is None  # nothing more, and poll does not wait
    finally:
        participant.close()
        master.close()


def test_only_ports_whose_samples_have_a_small_size_bound_are_relayed():
    assert relayed(Port.out("q", Array(float, size=6)).type)
    assert relayed(Struct(mode=Str(max_length=32), q=Array(float, size=6)))
    assert not relayed(Struct(message=Str()))  # no bound: the mission state, a log line
    assert not relayed(Array(float, size=100_000))  # bounded, but too large for a datagram


def test_a_tick_in_more_parts_than_the_kernel_queues_reaches_a_reader_that_drains_them():
    address = new_link_address()
    master, heard = start_master(address)
    participant = ParticipantLink(address, "force")
    try:
        assert heard.get(timeout=2)[0] == "force"
        datagrams = [bytes([i]) * 20_000 for i in range(40)]  # the kernel keeps 10 a socket
        got: queue.Queue[bytes | None] = queue.Queue()
        reader = threading.Thread(target=lambda: [got.put(participant.recv()) for _ in datagrams], daemon=True)
        reader.start()
        master.send("force", datagrams)
        assert [got.get(timeout=2) for _ in datagrams] == datagrams
    finally:
        participant.close()
        master.close()


HELLO = encode({"comp": "arm", "hello": True})


def test_a_report_to_a_master_whose_queue_is_full_waits_for_room_and_arrives():
    address = new_link_address()
    master_sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)  # a master busy elsewhere: it reads nothing yet
    master_sock.bind("\0" + address)
    participant = ParticipantLink(address, "arm")  # its hello is the first datagram queued
    filler = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        while True:  # fill the master's queue to the kernel's bound
            try:
                filler.sendto(b"x", socket.MSG_DONTWAIT, "\0" + address)
            except BlockingIOError:
                break
        sent = threading.Thread(target=participant.report, args=(4, {"q": 9}, {}), daemon=True)
        sent.start()
        sent.join(3 * HELLO_EVERY_S)  # longer than a receive's wait: the report still waits for room
        assert sent.is_alive()
        master_sock.settimeout(2)  # now it reads: the report gets in, and nothing is left to wait
        received = []
        while not received or sent.is_alive() or received[-1] in (b"x", HELLO):
            received.append(master_sock.recv(MAX_DATAGRAM))
        reports = [decode(d) for d in received if d not in (b"x", HELLO)]
        assert reports == [{"comp": "arm", "tick": 4, "seqs": {"q": 9}, "samples": {}}]
    finally:
        participant.close()
        filler.close()
        master_sock.close()


def test_a_participant_takes_only_what_comes_from_the_master_s_address():
    address = new_link_address()
    master, heard = start_master(address)
    participant = ParticipantLink(address, "arm")
    foreign = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    foreign.bind(f"\0{address}/forger")
    try:
        assert heard.get(timeout=2)[0] == "arm"
        foreign.sendto(b"a forged tick", participant._sock.getsockname())
        assert wait_for(lambda: participant.poll() is None and participant.refused == 1, 2)
        master.send("arm", [b"tick 0"])
        foreign.sendto(b"a forged tick", participant._sock.getsockname())
        assert receive_in_thread(participant).get(timeout=2) == b"tick 0"
        assert participant.poll() is None and participant.refused == 2
    finally:
        foreign.close()
        participant.close()
        master.close()


def test_with_the_run_s_key_the_master_takes_sealed_hellos_and_reports_from_the_socket_that_said_hello_only():
    address, key = new_link_address(), new_key()
    heard: queue.Queue[tuple[str, dict]] = queue.Queue()
    master = MasterLink(address, lambda comp, body: heard.put((comp, body)), key)
    participant = ParticipantLink(address, "arm", key)
    foreign = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    foreign.bind(f"\0{address}/arm/forged")
    try:
        assert heard.get(timeout=2) == ("arm", {"comp": "arm", "hello": True})
        hello = encode({"comp": "arm", "hello": True})
        report = encode({"comp": "arm", "tick": 0, "seqs": {}, "samples": {}})
        for forged in (hello, seal(new_key(), "arm", hello), report, seal(key, "arm", report)):
            foreign.sendto(forged, f"\0{address}")  # the last sealed right, but not from arm's socket
        assert wait_for(lambda: master.refused == 4, 2) and heard.empty()
        master.send("arm", [b"tick 0"])  # still to arm: no forged hello took its place
        assert receive_in_thread(participant).get(timeout=2) == b"tick 0"
        participant.report(0, {}, {})
        comp, body = heard.get(timeout=2)
        while body.get("hello"):
            comp, body = heard.get(timeout=2)
        assert (comp, body["tick"]) == ("arm", 0)
    finally:
        foreign.close()
        participant.close()
        master.close()
