"""The bridge driver: H2bis's platform, arm and F/T sensor through the VxWorks-era board.

:class:`BridgeDriver` satisfies :class:`~h2bis.drivers.platform.PlatformDriver`,
:class:`~h2bis.drivers.arm.ArmDriver` and
:class:`~h2bis.drivers.force_sensor.ForceSensorDriver`. It speaks the UDP protocol of
:mod:`h2bis.drivers.bridge_protocol` (90-byte big-endian frames, sequence numbers,
CRC-16/CCITT; full description in ``docs/bridge-protocol.md``).

Every call is one transaction: send one request, wait at most ``reply_timeout_s`` for the one
reply that acknowledges it, return its data. The driver never acts on any other frame. A frame
that is corrupt (size, magic, version, CRC, or not a reply), duplicated (a board sequence number
already seen), late (it answers a request that already timed out), or a request that gets no
valid answer in time, makes the call raise a :class:`BridgeFault` subclass; before raising, the
driver commands zero speed to the wheels and to the joints (fire-and-forget). Faults are not
latched: the next call tries again, and succeeds if the link is healthy. The board has its own
watchdog: speeds that are not re-commanded within its period (50 ms) fall to zero.

Timeouts use the host's monotonic clock (socket timeouts): this driver is for realtime
deployments; the returned time stamps are board time.

Driver factories for the components' driver slots (kind ``bridge``): :func:`platform`,
:func:`arm`, :func:`force_sensor` build a driver from the deployment's settings ``host``,
``port``, ``reply_timeout_s``, ``silence_timeout_s`` (:func:`bridge_config`), e.g.
``drivers = { platform = { kind = "bridge", host = "10.0.0.2", port = 47000 } }``.
"""

from __future__ import annotations

import socket
import time
from collections import deque
from collections.abc import Sequence
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from h2bis.drivers import bridge_protocol as wire
from h2bis.drivers.arm import ARM_JOINT_COUNT, JointAngles
from h2bis.drivers.bridge_protocol import Frame, MsgId
from h2bis.drivers.faults import DriverFault
from h2bis.drivers.force_sensor import WrenchSample
from h2bis.drivers.platform import WheelAngles

MICROSECONDS_PER_SECOND = 1e6
RECENT_SEQ_MEMORY = 256  # board seqs remembered for duplicate detection, own seqs for ignoring
DATAGRAM_BUFFER_BYTES = 2048


class BridgeFault(DriverFault):
    """The link to the board misbehaved; the driver has commanded zero speed."""


class FrameLost(BridgeFault):
    """No valid reply to a request within the reply timeout (request or reply lost, or late)."""


class FrameLate(BridgeFault):
    """A reply arrived for a request that had already timed out."""


class FrameDuplicated(BridgeFault):
    """A frame arrived whose board sequence number had already been received."""


class FrameCorrupt(BridgeFault):
    """A datagram that is not a valid reply: wrong size, magic, version or CRC, or a request."""


class BoardSilent(FrameLost):
    """No valid frame at all from the board for ``silence_timeout_s``."""


class BoardRejected(BridgeFault):
    """The board answered NACK (unknown message or invalid value)."""


@dataclass(frozen=True)
class BridgeConfig:
    """Where the board is and how long to wait for it.

    ``reply_timeout_s`` should stay below the control period that calls the driver (5 ms for
    the actuator loops on a dedicated link); ``silence_timeout_s`` is how long without any
    valid frame before faults are reported as :class:`BoardSilent`.
    """

    board_host: str = "127.0.0.1"
    board_port: int = 47_000
    reply_timeout_s: float = 0.004
    silence_timeout_s: float = 0.05


@dataclass
class LinkStats:
    """Counters since the driver was opened: requests sent, replies used, and every refused
    frame (corrupt, duplicated, late) or failed request (lost, silent, rejected) by kind."""

    requests: int = 0
    replies: int = 0
    lost: int = 0
    late: int = 0
    duplicated: int = 0
    corrupt: int = 0
    rejected: int = 0
    silent: int = 0

    def count(self, fault: BridgeFault) -> None:
        """Count ``fault`` under its kind."""
        kinds = {
            BoardSilent: "silent",
            FrameLost: "lost",
            FrameLate: "late",
            FrameDuplicated: "duplicated",
            FrameCorrupt: "corrupt",
            BoardRejected: "rejected",
        }
        name = kinds[type(fault)]
        setattr(self, name, getattr(self, name) + 1)


@dataclass
class _SeqMemory:
    """A bounded set of sequence numbers."""

    order: deque[int] = field(default_factory=lambda: deque(maxlen=RECENT_SEQ_MEMORY))
    members: set[int] = field(default_factory=set)

    def add(self, seq: int) -> None:
        if len(self.order) == self.order.maxlen:
            self.members.discard(self.order[0])
        self.order.append(seq)
        self.members.add(seq)

    def __contains__(self, seq: int) -> bool:
        return seq in self.members


class BridgeDriver:
    """Platform, arm and force sensor drivers over the board's UDP link."""

    def __init__(self, config: BridgeConfig = BridgeConfig()) -> None:
        self.config = config
        self.stats = LinkStats()
        self.board_status = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.connect((config.board_host, config.board_port))
        self._next_seq = 1
        self._last_board_seq: int | None = None
        self._board_seqs_seen = _SeqMemory()
        self._ignored_acks = _SeqMemory()
        self._last_valid_rx_s = time.monotonic()

    # -- the driver protocols -------------------------------------------------------------

    def set_wheel_speeds(self, right_rad_s: float, left_rad_s: float) -> None:
        """Command the wheel servos, rad/s; the board clamps to its limit."""
        self._transact(MsgId.SET_WHEEL_SPEEDS, (right_rad_s, left_rad_s))

    def read_wheel_angles(self) -> WheelAngles:
        """The wheel encoder angles, rad, stamped with board time, s."""
        reply = self._transact(MsgId.READ_WHEELS)
        return WheelAngles(reply.payload[0], reply.payload[1], _stamp_s(reply))

    def set_joint_speeds(self, speeds_rad_s: Sequence[float]) -> None:
        """Command the six joint servos, rad/s; the board clamps to its limits."""
        if len(speeds_rad_s) != ARM_JOINT_COUNT:
            raise ValueError(f"expected {ARM_JOINT_COUNT} joint speeds, got {len(speeds_rad_s)}")
        self._transact(MsgId.SET_JOINT_SPEEDS, tuple(speeds_rad_s))

    def read_joint_angles(self) -> JointAngles:
        """The joint encoder angles j1 … j6, rad, stamped with board time, s."""
        reply = self._transact(MsgId.READ_JOINTS)
        return JointAngles(reply.payload[:ARM_JOINT_COUNT], _stamp_s(reply))

    def read_wrench(self) -> WrenchSample:
        """The latest raw F/T sample (sensor frame), stamped with its sampling time, s."""
        reply = self._transact(MsgId.READ_WRENCH)
        return WrenchSample(reply.payload[0:3], reply.payload[3:6], _stamp_s(reply))

    # -- link management ------------------------------------------------------------------

    def heartbeat(self) -> int:
        """Check the link; returns the board's status flags (:class:`wire.Status`)."""
        return self._transact(MsgId.HEARTBEAT).status

    def close(self) -> None:
        """Close the socket (the board's watchdog then stops the robot)."""
        self._sock.close()

    def __enter__(self) -> BridgeDriver:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- transactions ---------------------------------------------------------------------

    def _transact(self, msg_id: MsgId, payload: Sequence[float] = ()) -> Frame:
        """One request and its reply; on any fault: command zero, count, raise."""
        try:
            self._drain()
            seq = self._send(msg_id, payload)
            return self._await_reply(seq, msg_id)
        except BridgeFault:
            self._command_zero()
            raise

    def _send(self, msg_id: MsgId, payload: Sequence[float]) -> int:
        seq = self._next_seq
        self._next_seq = (seq + 1) % wire.SEQ_MODULUS
        frame = Frame(msg_id, seq, stamp_us=int(time.monotonic() * MICROSECONDS_PER_SECOND),
                      payload=wire.padded_payload(payload))
        try:
            self._sock.send(wire.encode(frame))
        except ConnectionRefusedError:
            pass  # an ICMP "port unreachable" from an earlier datagram: this one may be lost
        self.stats.requests += 1
        return seq

    def _command_zero(self) -> None:
        """Send zero speeds to wheels and joints without waiting; their replies are ignored."""
        for msg_id, count in ((MsgId.SET_WHEEL_SPEEDS, 2), (MsgId.SET_JOINT_SPEEDS, ARM_JOINT_COUNT)):
            self._ignored_acks.add(self._send(msg_id, (0.0,) * count))

    def _drain(self) -> None:
        """Read what arrived between calls (nothing is awaited); raise the first fault in it."""
        self._sock.setblocking(False)
        first_fault: BridgeFault | None = None
        try:
            while (data := self._receive()) is not None:
                try:
                    self._accept(data, awaited=None)
                except BridgeFault as fault:
                    first_fault = first_fault or fault
        finally:
            self._sock.setblocking(True)
        if first_fault is not None:
            raise first_fault

    def _await_reply(self, seq: int, msg_id: MsgId) -> Frame:
        deadline = time.monotonic() + self.config.reply_timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            self._sock.settimeout(remaining)
            data = self._receive()
            if data is None:
                continue
            try:
                reply = self._accept(data, awaited=seq)
            except BridgeFault:
                self._ignored_acks.add(seq)  # its reply, if it comes, is not a new fault
                raise
            if reply is not None:
                return self._checked_reply(reply, msg_id)
        raise self._timeout_fault(msg_id, seq)

    def _receive(self) -> bytes | None:
        """One datagram, or None if none came (timeout, nothing pending, ICMP refusal)."""
        try:
            return self._sock.recv(DATAGRAM_BUFFER_BYTES)
        except (BlockingIOError, TimeoutError, ConnectionRefusedError):
            return None

    def _accept(self, data: bytes, awaited: int | None) -> Frame | None:
        """The reply to ``awaited`` if ``data`` is it; None if it is a reply to ignore."""
        try:
            frame = wire.decode(data)
        except wire.FrameError as error:
            raise self._counted(FrameCorrupt(str(error))) from None
        if frame.msg_id < wire.REPLY_BIT:
            raise self._counted(FrameCorrupt(f"a request (0x{frame.msg_id:02x}) came from the board"))
        if frame.seq in self._board_seqs_seen:
            raise self._counted(FrameDuplicated(f"board frame {frame.seq} received twice"))
        self._board_seqs_seen.add(frame.seq)
        self._last_valid_rx_s = time.monotonic()
        in_order = self._last_board_seq is None or wire.seq_newer(frame.seq, self._last_board_seq)
        if in_order:
            self._last_board_seq = frame.seq
        if frame.ack in self._ignored_acks:
            return None
        if not in_order or frame.ack != awaited:
            raise self._counted(FrameLate(f"board frame {frame.seq} (reply to request {frame.ack}) "
                                          "arrived after its time"))
        self.stats.replies += 1
        self.board_status = frame.status
        return frame

    def _checked_reply(self, reply: Frame, msg_id: MsgId) -> Frame:
        if reply.msg_id == MsgId.NACK:
            code = wire.NackCode(int(reply.payload[0]))
            raise self._counted(BoardRejected(f"board refused {msg_id.name}: {code.name}"))
        if reply.msg_id != wire.reply_id(msg_id):
            raise self._counted(FrameCorrupt(f"reply 0x{reply.msg_id:02x} does not answer {msg_id.name}"))
        return reply

    def _timeout_fault(self, msg_id: MsgId, seq: int) -> FrameLost:
        silent_for_s = time.monotonic() - self._last_valid_rx_s
        if silent_for_s >= self.config.silence_timeout_s:
            return self._counted(BoardSilent(f"no valid frame from the board for {silent_for_s * 1e3:.0f} ms"))
        return self._counted(FrameLost(f"no reply to {msg_id.name} (seq {seq}) "
                                       f"within {self.config.reply_timeout_s * 1e3:.1f} ms"))

    def _counted(self, fault: BridgeFault) -> BridgeFault:
        self.stats.count(fault)
        return fault


def _stamp_s(reply: Frame) -> float:
    return reply.stamp_us / MICROSECONDS_PER_SECOND


# -- driver factories (kind "bridge" of the components' driver slots) ------------------------

BRIDGE_SETTINGS = {"host": "board_host", "port": "board_port", "reply_timeout_s": "reply_timeout_s",
                   "silence_timeout_s": "silence_timeout_s"}
"""Deployment setting -> :class:`BridgeConfig` field."""


def bridge_config(settings: Mapping[str, Any]) -> BridgeConfig:
    """A BridgeConfig from driver settings (defaults for what is not said; unknown keys refused)."""
    unknown = sorted(set(settings) - set(BRIDGE_SETTINGS))
    if unknown:
        raise ValueError(f"bridge driver: unknown setting {unknown[0]!r} "
                         f"(known: {', '.join(BRIDGE_SETTINGS)})")
    return BridgeConfig(**{BRIDGE_SETTINGS[k]: v for k, v in settings.items()})


def driver(ctx) -> BridgeDriver:
    """The bridge driver of a component's slot: a PlatformDriver, ArmDriver and
    ForceSensorDriver over the board link, configured by the slot's settings."""
    config = bridge_config(ctx.settings)
    ctx.log(f"{ctx.slot}: bridge to {config.board_host}:{config.board_port}")
    return BridgeDriver(config)


platform = arm = force_sensor = driver
"""The factories of the locomotion, arm and force components' ``bridge`` kind (one link each)."""
