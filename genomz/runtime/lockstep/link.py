"""The lockstep's ticks and reports between the processes of one machine, over Unix datagrams.

Through Zenoh a tick crosses four threads: the master's, its session's sending thread, the
participant session's receiving thread and the participant's task; a report the same four
back. Both are on every tick's critical path. A Unix datagram goes from one Python thread to
the other through the kernel alone: a ping-pong between two processes here took 50 µs a round
trip and 7 µs of CPU a side, against 470 µs and 77 µs through Zenoh. The launcher gives its
processes a link address; the master still publishes every tick on ``<ns>/@clock`` for
recorders, tools and participants elsewhere, and takes reports from both.

Between participants of the link, port samples travel with the clock too: a report carries the
last sample of each out port written during the tick, and the master hands them to every
participant with the next tick it sends it (all those reported since the tick it took before:
a participant with nothing due gets no tick). A reader then has, when the tick arrives, the sample it must
read at that tick, without waiting for zenoh to bring it (two more threads a side, ten
deliveries a tick in the blackboard deployment); its in port drops its zenoh subscription once
the link brings its writer's samples (:meth:`genomz.runtime.ports.InPort.take_relayed`). Only
ports whose samples have a size bound (:func:`relayed`) go this way; the others, and everything
to or from elsewhere, stay on zenoh, where every sample is published as before.

A participant says hello (its component name) until the master answers, and again whenever it
has heard nothing for ``HELLO_EVERY_S``: the master, which may start after it, learns where to
send ticks, and sends the tick it waits on again to one that missed it. Addresses are Linux
abstract socket names: no file to clean up, gone with the socket.

Anyone on the machine may send to these sockets (their names are listed in ``/proc/net/unix``).
A datagram's source is the name its sender's socket holds, set by the kernel: a participant takes
only what comes from the master's address (which the master holds), and the master takes a
participant's reports only from the socket that said hello as it. With the run's key
(:mod:`genomz.runtime.lockstep.auth`), hellos and reports are also sealed with a tag of it, so that
only the run's own processes can say hello: the master drops and counts (:attr:`MasterLink.refused`)
every datagram that fails either check.
"""

from __future__ import annotations

import os
import socket
import struct
import threading
import time
import uuid
from typing import Callable, Sequence

from genomz.packing import max_packed_bytes
from genomz.runtime.lockstep.auth import TAG_BYTES, is_tag_of, seal
from genomz.runtime.lockstep.wire import report_message
from genomz.types import Type, decode, encode

__all__ = ["ParticipantLink", "MasterLink", "new_link_address", "relayed"]

HELLO_EVERY_S = 0.2
"""A participant that heard nothing from the master for this long says hello again."""
MAX_DATAGRAM = 1 << 16
"""A tick carries every out port's sequence number: a few kB for a whole deployment."""
RELAYED_SAMPLE_MAX_BYTES = 16 * 1024
"""A port whose samples may be larger is not relayed (its samples stay on zenoh alone)."""
QUEUE_FULL_WAIT_S = 0.02
"""How long the master keeps trying a datagram to a participant whose queue is full (the kernel
queues 10 datagrams a socket: a tick in many parts can outrun a reader that is draining them)."""
SEND_TIMEOUT_S = 1.0
"""How long a participant's report or hello may wait for room in the master's queue (it sleeps
meanwhile) before it is dropped: the master then resends the tick, which brings the report again."""
SAMPLE_HEADER_MAX_BYTES = 1 + 9 + 9
"""``[timestamp_s, seq, value]`` around a value: an array marker, a float64, an integer."""


def relayed(port_type: Type) -> bool:
    """Whether samples of this type travel with the ticks (their size has a small bound)."""
    bound = max_packed_bytes(port_type)
    return bound is not None and SAMPLE_HEADER_MAX_BYTES + bound <= RELAYED_SAMPLE_MAX_BYTES


def new_link_address() -> str:
    """A fresh address for a master (an abstract socket name, without its leading NUL)."""
    return f"genomz-clock-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def _abstract(name: str) -> str:
    return "\0" + name


def _source(name: str) -> bytes:
    """The source address ``recvfrom`` gives for a datagram sent from a socket bound to ``name``."""
    return _abstract(name).encode()


def _set_kernel_timeouts(sock: socket.socket, receive_s: float, send_s: float) -> None:
    """Bound a blocking socket's waits in the kernel itself. A Python timeout would make the socket
    non-blocking, and a send to a master whose queue is full (the kernel queues 10 datagrams) then
    spins (poll says writable, sendto says EAGAIN) until the timeout, on the cores the master
    needs to drain that queue: blocking, the sender sleeps until the master reads."""
    for option, seconds in ((socket.SO_RCVTIMEO, receive_s), (socket.SO_SNDTIMEO, send_s)):
        whole = int(seconds)
        sock.setsockopt(socket.SOL_SOCKET, option, struct.pack("ll", whole, int((seconds - whole) * 1e6)))


class ParticipantLink:
    """One component's end: receives ticks (from the master's address only), sends hellos and
    reports, sealed with ``key`` when given."""

    authentic = True
    """What :meth:`recv` and :meth:`poll` return came from the master (its source is the master's)."""

    def __init__(self, address: str, comp: str, key: bytes | None = None):
        self.comp = comp
        self._key = key
        self._master = _abstract(address)
        self._master_source = _source(address)
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.bind(_abstract(f"{address}/{comp}/{os.getpid()}-{uuid.uuid4().hex[:6]}"))
        self._own_source = self._sock.getsockname()
        _set_kernel_timeouts(self._sock, receive_s=HELLO_EVERY_S, send_s=SEND_TIMEOUT_S)
        self._hello = seal(key, comp, encode({"comp": comp, "hello": True}))
        self.refused = 0
        """Datagrams dropped because they came from another socket than the master's."""
        self._send(self._hello)

    def report(self, tick: int, seqs: dict[str, int], samples: dict[str, bytes], next_s: float | None = None) -> None:
        """``samples``: the last sample of each out port written since the last report;
        ``next_s``: when the participant's next task is due (None: at every tick)."""
        self._send(seal(self._key, self.comp, report_message(tick, seqs, next_s, self.comp, samples)))

    def recv(self) -> bytes | None:
        """The master's next message, waited for without the GIL; ``b""`` after :meth:`wake`,
        None once closed."""
        while True:
            try:
                data, source = self._sock.recvfrom(MAX_DATAGRAM)
            except BlockingIOError:  # HELLO_EVERY_S without a message
                self._send(self._hello)  # the master may not be listening yet, or missed us
                continue
            except OSError:
                return None
            if self._from_master(data, source):
                return data

    def poll(self) -> bytes | None:
        """The master's next message if one is there, else None (never waits)."""
        while True:
            try:
                data, source = self._sock.recvfrom(MAX_DATAGRAM, socket.MSG_DONTWAIT)
            except OSError:  # nothing there (BlockingIOError), or closed
                return None
            if self._from_master(data, source):
                return data

    def _from_master(self, data: bytes, source: bytes | None) -> bool:
        """Whether a datagram is the master's, or our own wake-up; the others are counted."""
        if source == self._master_source or (source == self._own_source and not data):
            return True
        self.refused += 1
        return False

    def wake(self) -> None:
        """Make a blocked :meth:`recv` return ``b""``."""
        try:
            self._sock.sendto(b"", socket.MSG_DONTWAIT, self._sock.getsockname())
        except OSError:  # closed already, or messages wait there already: nobody to wake
            pass

    def close(self) -> None:
        self._sock.close()

    def _send(self, data: bytes) -> None:
        try:
            self._sock.sendto(data, self._master)
        except OSError:  # no master (yet, or any more), or it is not reading: the hello repeats
            pass


class MasterLink:
    """The master's end: learns participants from their hellos, sends them ticks, hands every
    hello and report to ``on_message(comp, body)`` from a thread of its own. With ``key``, only
    hellos and reports sealed with it are taken."""

    def __init__(self, address: str, on_message: Callable[[str, dict], None], key: bytes | None = None):
        self.address = address
        self._on_message = on_message
        self._key = key
        self.refused = 0
        """Datagrams dropped: not a hello or a report, not sealed with the key, or a report from
        another socket than the one that said hello as its component."""
        self._peers: dict[str, bytes | str] = {}
        self._lock = threading.Lock()
        self._closed = False
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.bind(_abstract(address))
        self._thread = threading.Thread(target=self._serve, name="clock-link", daemon=True)
        self._thread.start()

    def send(self, comp: str, datagrams: Sequence[bytes]) -> None:
        with self._lock:
            peer = self._peers.get(comp)
        if peer is not None:
            for data in datagrams:
                self._send_to(peer, data)

    def send_each(self, datagrams_of: Sequence[tuple[str, Sequence[bytes]]]) -> None:
        """To each participant named, its own datagrams, in that order (the unknown skipped)."""
        with self._lock:
            peers = [(self._peers[c], data) for c, data in datagrams_of if c in self._peers]
        for peer, datagrams in peers:
            for data in datagrams:
                self._send_to(peer, data)

    def close(self) -> None:
        self._closed = True
        try:
            self._sock.sendto(b"", _abstract(self.address))  # wake the serving thread
        except OSError:
            pass
        self._thread.join(2)
        self._sock.close()

    def _send_to(self, peer: bytes | str, data: bytes) -> None:
        give_up = None
        while True:
            try:
                self._sock.sendto(data, socket.MSG_DONTWAIT, peer)
                return
            except BlockingIOError:  # its queue is full: it may be reading them, try again
                give_up = give_up or time.monotonic() + QUEUE_FULL_WAIT_S
                if time.monotonic() > give_up:
                    return  # not reading: the tick goes again after RESEND_AFTER_S, or on a hello
                time.sleep(0.0002)
            except OSError:  # gone: a lost participant is dropped by its liveliness
                return

    def _serve(self) -> None:
        while not self._closed:
            try:
                data, peer = self._sock.recvfrom(MAX_DATAGRAM)
            except OSError:
                return
            if not data:  # the wake-up
                continue
            body = self._checked(data, peer)
            if body is None:
                self.refused += 1
            else:
                self._on_message(body["comp"], body)

    def _checked(self, data: bytes, peer: bytes | None) -> dict | None:
        """The hello or report ``data`` holds, checked (None: not the protocol's, or forged); a
        hello's sender is from now on the socket of its participant."""
        payload = data[TAG_BYTES:] if self._key is not None else data
        try:
            body = decode(payload)
            comp = body["comp"]
        except (ValueError, KeyError, TypeError):
            return None
        if type(comp) is not str or peer is None:
            return None
        if self._key is not None and not is_tag_of(self._key, comp, payload, data[:TAG_BYTES]):
            return None
        with self._lock:
            if body.get("hello"):
                self._peers[comp] = peer
            elif self._peers.get(comp) != peer:
                return None
        return body
