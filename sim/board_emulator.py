"""An emulator of H2bis's VxWorks-era controller board, answering the bridge protocol over UDP.

It speaks :mod:`h2bis.drivers.bridge_protocol` (see ``docs/bridge-protocol.md``) on
127.0.0.1, backed by :class:`KinematicBoardModel`: commanded wheel and joint speeds are clamped
to the board's limits and integrated exactly (piecewise constant) into angles on the board
clock; the F/T sensor returns a constant synthetic wrench, sampled at 100 Hz. Like the real
board it has a command watchdog: speeds not re-commanded within ``watchdog_s`` fall to zero
and the WATCHDOG_TRIPPED status flag is set until the next speed command. Corrupt requests are
dropped silently; unknown messages and non-finite commands are answered with NACK.

Fault injection (:class:`FaultConfig`, seeded, reproducible) applies to the board's replies:
loss, corruption (one flipped bit), duplication (the same datagram sent twice), delay, and
silence (nothing answered at all, switchable at run time with :attr:`BoardEmulator.silent`).
Lost requests and lost replies look the same to the driver, so only replies are faulted.

Run standalone (for trying the driver by hand, or from another process)::

    python -m sim.board_emulator --port 47000 --loss 0.1 --seed 1
"""

from __future__ import annotations

import argparse
import heapq
import math
import signal
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from h2bis.drivers import bridge_protocol as wire
from h2bis.drivers.bridge_protocol import Frame, MsgId, NackCode, Status

MICROSECONDS_PER_SECOND = 1e6
FT_SAMPLE_RATE_HZ = 100.0
WHEEL_COUNT = 2
JOINT_COUNT = 6
POLL_INTERVAL_S = 0.01
DATAGRAM_BUFFER_BYTES = 2048
LOG_LENGTH = 100_000  # requests and faults remembered (a long-running emulator stays bounded)


@dataclass(frozen=True)
class BoardLimits:
    """The board's servo limits and its command watchdog period."""

    wheel_speed_rad_s: float = 10.0
    joint_speed_rad_s: float = 2.0
    watchdog_s: float = 0.05


@dataclass(frozen=True)
class FaultConfig:
    """Faults injected on the board's replies; each rate is a probability per reply."""

    loss_rate: float = 0.0
    corruption_rate: float = 0.0
    duplication_rate: float = 0.0
    delay_rate: float = 0.0
    delay_s: float = 0.0
    seed: int = 0


@dataclass
class KinematicBoardModel:
    """Wheel and joint angles that integrate the commanded speeds on the board clock, s."""

    limits: BoardLimits = BoardLimits()
    wrench: tuple[float, ...] = (0.0,) * 6  # synthetic F/T reading: fx fy fz N, tx ty tz N·m
    wheel_angles_rad: np.ndarray = field(default_factory=lambda: np.zeros(WHEEL_COUNT))
    joint_angles_rad: np.ndarray = field(default_factory=lambda: np.zeros(JOINT_COUNT))
    wheel_speeds_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(WHEEL_COUNT))
    joint_speeds_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(JOINT_COUNT))
    status: int = 0
    time_s: float = 0.0
    last_command_s: float = 0.0

    def advance(self, now_s: float) -> None:
        """Integrate the speeds up to ``now_s``; past the watchdog period they are zero."""
        speeds_valid_until_s = self.last_command_s + self.limits.watchdog_s
        moving_s = max(0.0, min(now_s, speeds_valid_until_s) - self.time_s)
        self.wheel_angles_rad += self.wheel_speeds_rad_s * moving_s
        self.joint_angles_rad += self.joint_speeds_rad_s * moving_s
        if now_s > speeds_valid_until_s:
            self.wheel_speeds_rad_s[:] = 0.0
            self.joint_speeds_rad_s[:] = 0.0
            self.status |= Status.WATCHDOG_TRIPPED
        self.time_s = max(self.time_s, now_s)

    def command_wheels(self, speeds_rad_s: Sequence[float], now_s: float) -> None:
        """Set the wheel speeds (clamped), rad/s, from ``now_s`` on."""
        self._command(self.wheel_speeds_rad_s, speeds_rad_s, self.limits.wheel_speed_rad_s, now_s)

    def command_joints(self, speeds_rad_s: Sequence[float], now_s: float) -> None:
        """Set the joint speeds (clamped), rad/s, from ``now_s`` on."""
        self._command(self.joint_speeds_rad_s, speeds_rad_s, self.limits.joint_speed_rad_s, now_s)

    def wrench_stamp_s(self) -> float:
        """When the F/T sensor took its latest sample (it samples at 100 Hz), s."""
        return math.floor(self.time_s * FT_SAMPLE_RATE_HZ) / FT_SAMPLE_RATE_HZ

    def _command(self, target: np.ndarray, speeds: Sequence[float], limit: float, now_s: float) -> None:
        self.advance(now_s)
        requested = np.asarray(speeds, dtype=float)
        target[:] = np.clip(requested, -limit, limit)
        saturated = bool(np.any(np.abs(requested) > limit))
        self.status = Status.SATURATED if saturated else 0
        self.last_command_s = now_s


class _FaultInjector:
    """Decides, reproducibly from its seed, what happens to each reply."""

    def __init__(self, config: FaultConfig) -> None:
        self.config = config
        self._rng = np.random.default_rng(config.seed)
        self.log: deque[tuple[int, str]] = deque(maxlen=LOG_LENGTH)  # (ack of the reply, fault)

    def deliveries(self, data: bytes, ack: int, now_s: float) -> list[tuple[float, bytes]]:
        """The (send time, datagram) pairs that stand for one reply."""
        lose, corrupt, duplicate, delay = self._rng.random(4)  # always 4 draws: reproducible
        if lose < self.config.loss_rate:
            self.log.append((ack, "lost"))
            return []
        if corrupt < self.config.corruption_rate:
            self.log.append((ack, "corrupted"))
            data = self._flip_one_bit(data)
        send_s = now_s
        if delay < self.config.delay_rate:
            self.log.append((ack, "delayed"))
            send_s += self.config.delay_s
        if duplicate < self.config.duplication_rate:
            self.log.append((ack, "duplicated"))
            return [(send_s, data), (send_s, data)]
        return [(send_s, data)]

    def _flip_one_bit(self, data: bytes) -> bytes:
        bit = int(self._rng.integers(len(data) * 8))
        flipped = bytearray(data)
        flipped[bit // 8] ^= 1 << (bit % 8)
        return bytes(flipped)


class BoardEmulator:
    """A UDP server on 127.0.0.1 that answers the bridge protocol (use as a context manager).

    ``port=0`` picks a free port (see :attr:`address`). ``clock`` gives board time in seconds
    (default: the host's monotonic clock, from when the emulator was made).
    """

    def __init__(
        self,
        port: int = 0,
        model: KinematicBoardModel | None = None,
        faults: FaultConfig = FaultConfig(),
        clock: Callable[[], float] | None = None,
    ) -> None:
        self.model = model or KinematicBoardModel()
        self._faults = _FaultInjector(faults)
        self.requests: deque[Frame] = deque(maxlen=LOG_LENGTH)  # valid requests received, answered or not
        self.lock = threading.Lock()  # held while handling a request; take it to read the model
        self._silent = threading.Event()
        self._stopping = threading.Event()
        self._clock = clock or _monotonic_since_now()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", port))
        self._next_seq = 1
        self._pending: list[tuple[float, int, bytes, tuple[str, int]]] = []  # send time heap
        self._thread: threading.Thread | None = None

    @property
    def address(self) -> tuple[str, int]:
        """The (host, port) the board listens on."""
        return self._sock.getsockname()

    @property
    def fault_log(self) -> deque[tuple[int, str]]:
        """(seq of the request answered, "lost" | "corrupted" | "delayed" | "duplicated") per fault."""
        return self._faults.log

    @property
    def fault_config(self) -> FaultConfig:
        """The faults injected from now on (settable at run time; the seeded stream goes on)."""
        return self._faults.config

    @fault_config.setter
    def fault_config(self, config: FaultConfig) -> None:
        self._faults.config = config

    @property
    def silent(self) -> bool:
        """Whether the board answers nothing (a hung or powered-off board)."""
        return self._silent.is_set()

    @silent.setter
    def silent(self, value: bool) -> None:
        if value:
            self._silent.set()
        else:
            self._silent.clear()

    def start(self) -> BoardEmulator:
        """Serve in a background thread until :meth:`stop`."""
        self._thread = threading.Thread(target=self.serve_until_stopped, name="board-emulator",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving, join the thread, close the socket."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join()
        self._sock.close()

    def __enter__(self) -> BoardEmulator:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def serve_until_stopped(self) -> None:
        """Answer requests and send delayed replies until :meth:`stop`."""
        while not self._stopping.is_set():
            self._sock.settimeout(self._wait_s())  # 0 when a delayed reply is due: non-blocking
            try:
                data, peer = self._sock.recvfrom(DATAGRAM_BUFFER_BYTES)
            except (TimeoutError, BlockingIOError):
                data = None
            if data is not None:
                self._handle(data, peer)
            self._send_due()

    def _wait_s(self) -> float:
        if not self._pending:
            return POLL_INTERVAL_S
        return min(POLL_INTERVAL_S, max(0.0, self._pending[0][0] - self._clock()))

    def _handle(self, data: bytes, peer: tuple[str, int]) -> None:
        try:
            request = wire.decode(data)
        except wire.FrameError:
            return  # a corrupt request is dropped, as the board's driver does
        with self.lock:
            self.requests.append(request)
            if self.silent:
                return
            now_s = self._clock()
            reply = self._answer(request, now_s)
            deliveries = self._faults.deliveries(wire.encode(reply), reply.ack, now_s)
        for send_s, datagram in deliveries:
            heapq.heappush(self._pending, (send_s, reply.seq, datagram, peer))

    def _answer(self, request: Frame, now_s: float) -> Frame:
        """The reply to ``request``, applying it to the model at board time ``now_s``."""
        model = self.model
        model.advance(now_s)
        stamp_s, payload = now_s, ()
        match request.msg_id:
            case MsgId.HEARTBEAT:
                pass
            case MsgId.SET_WHEEL_SPEEDS | MsgId.SET_JOINT_SPEEDS if not wire.all_finite(request.payload):
                return self._reply(request, MsgId.NACK, now_s, (float(NackCode.BAD_VALUE),))
            case MsgId.SET_WHEEL_SPEEDS:
                model.command_wheels(request.payload[:WHEEL_COUNT], now_s)
            case MsgId.SET_JOINT_SPEEDS:
                model.command_joints(request.payload[:JOINT_COUNT], now_s)
            case MsgId.READ_WHEELS:
                payload = tuple(model.wheel_angles_rad)
            case MsgId.READ_JOINTS:
                payload = tuple(model.joint_angles_rad)
            case MsgId.READ_WRENCH:
                stamp_s, payload = model.wrench_stamp_s(), model.wrench
            case _:
                return self._reply(request, MsgId.NACK, now_s, (float(NackCode.UNKNOWN_MESSAGE),))
        return self._reply(request, wire.reply_id(request.msg_id), stamp_s, payload)

    def _reply(self, request: Frame, msg_id: int, stamp_s: float, payload: Sequence[float]) -> Frame:
        seq, self._next_seq = self._next_seq, (self._next_seq + 1) % wire.SEQ_MODULUS
        return Frame(msg_id, seq, ack=request.seq, stamp_us=round(stamp_s * MICROSECONDS_PER_SECOND),
                     status=self.model.status, payload=wire.padded_payload(payload))

    def _send_due(self) -> None:
        now_s = self._clock()
        while self._pending and self._pending[0][0] <= now_s:
            _, _, datagram, peer = heapq.heappop(self._pending)
            self._sock.sendto(datagram, peer)


def _monotonic_since_now() -> Callable[[], float]:
    origin_s = time.monotonic()
    return lambda: time.monotonic() - origin_s


def _parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--port", type=int, default=47_000, help="UDP port on 127.0.0.1 (0: any)")
    parser.add_argument("--loss", type=float, default=0.0, help="reply loss probability")
    parser.add_argument("--corruption", type=float, default=0.0, help="reply corruption probability")
    parser.add_argument("--duplication", type=float, default=0.0, help="reply duplication probability")
    parser.add_argument("--delay-rate", type=float, default=0.0, help="probability of delaying a reply")
    parser.add_argument("--delay", type=float, default=0.0, help="delay of a delayed reply, s")
    parser.add_argument("--seed", type=int, default=0, help="fault injection seed")
    return parser.parse_args(argv)


def _interrupt(*_: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> None:
    """Serve until Ctrl-C or SIGTERM; prints the address first, on one line, then flushes."""
    args = _parse_args(argv)
    faults = FaultConfig(args.loss, args.corruption, args.duplication, args.delay_rate, args.delay,
                         args.seed)
    emulator = BoardEmulator(args.port, faults=faults)
    host, port = emulator.address
    signal.signal(signal.SIGTERM, _interrupt)  # stopped as by Ctrl-C (which a background job may ignore)
    try:  # the address inside: a stop as soon as it is read must end the serving quietly too
        print(f"board emulator listening on {host}:{port}", flush=True)
        emulator.serve_until_stopped()
    except KeyboardInterrupt:
        pass
    finally:
        emulator.stop()


if __name__ == "__main__":
    main()
