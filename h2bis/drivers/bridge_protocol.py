"""The wire format of the H2bis board link: fixed-size big-endian UDP frames with a CRC.

This is the protocol that the bridge driver (:mod:`codels.drivers.bridge`) speaks and that the
board emulator (:mod:`sim.board_emulator`) answers, written the way a VxWorks-era robot
controller board would speak it: one datagram = one frame, every frame the same size, every
field big-endian (network order), a 16-bit CRC at the end. The full description, with how to
point the driver at a real board, is ``docs/bridge-protocol.md``.

Frame (90 bytes, ``struct`` format ``>HBBIIQHH8dH``)::

    offset size type     field
         0    2 uint16   magic     0x4832 ("H2")
         2    1 uint8    version   1
         3    1 uint8    msg_id    see MsgId
         4    4 uint32   seq       the sender's sequence number, +1 per frame sent (wraps)
         8    4 uint32   ack       reply: the seq of the request it answers; request: 0
        12    8 uint64   stamp_us  the sender's clock, microseconds (replies: board time)
        20    2 uint16   status    board status flags (see Status); 0 in requests
        22    2 uint16   reserved  0
        24   64 8×float64 payload  meaning per msg_id; unused slots are 0.0
        88    2 uint16   crc       CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of bytes 0..87

The driver sends requests (msg_id < 0x80); the board answers each valid request with exactly
one reply whose msg_id is ``request | 0x80`` (or NACK) and whose ``ack`` is the request's seq.
"""

from __future__ import annotations

import binascii
import enum
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

MAGIC = 0x4832
VERSION = 1
PAYLOAD_SLOTS = 8
FRAME_STRUCT = struct.Struct(">HBBIIQHH8dH")
FRAME_SIZE = FRAME_STRUCT.size
CRC_INIT = 0xFFFF
SEQ_MODULUS = 1 << 32
REPLY_BIT = 0x80


class MsgId(enum.IntEnum):
    """Message ids. Requests come from the driver; each reply is ``request | 0x80``."""

    HEARTBEAT = 0x01  # payload: none. Keeps the board's watchdog fed.
    SET_WHEEL_SPEEDS = 0x10  # payload: [right, left] rad/s
    SET_JOINT_SPEEDS = 0x11  # payload: [j1 … j6] rad/s
    READ_WHEELS = 0x20  # payload: none
    READ_JOINTS = 0x21  # payload: none
    READ_WRENCH = 0x22  # payload: none
    HEARTBEAT_REPLY = 0x81  # payload: none
    WHEEL_SPEEDS_REPLY = 0x90  # payload: [right, left] wheel angles rad
    JOINT_SPEEDS_REPLY = 0x91  # payload: [j1 … j6] joint angles rad
    WHEELS_REPLY = 0xA0  # payload: [right, left] wheel angles rad
    JOINTS_REPLY = 0xA1  # payload: [j1 … j6] joint angles rad
    WRENCH_REPLY = 0xA2  # payload: [fx, fy, fz] N, [tx, ty, tz] N·m, sensor frame
    NACK = 0xFF  # payload: [error code] (see NackCode)


class Status(enum.IntFlag):
    """Board status flags carried by every reply."""

    WATCHDOG_TRIPPED = 0x0001  # no valid command within the watchdog period: outputs zeroed
    SATURATED = 0x0002  # the last speed command exceeded a limit and was clamped


class NackCode(enum.IntEnum):
    """Why the board refused a request (payload[0] of a NACK)."""

    UNKNOWN_MESSAGE = 1
    BAD_VALUE = 2  # a non-finite number in a command


@dataclass(frozen=True)
class Frame:
    """One decoded frame."""

    msg_id: int
    seq: int
    ack: int = 0
    stamp_us: int = 0
    status: int = 0
    payload: tuple[float, ...] = (0.0,) * PAYLOAD_SLOTS


class FrameError(ValueError):
    """Bytes that are not a valid frame: wrong size, magic, version, or CRC."""


def crc16_ccitt(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (check value of b"123456789": 0x29B1)."""
    return binascii.crc_hqx(data, CRC_INIT)


def padded_payload(values: Sequence[float]) -> tuple[float, ...]:
    """``values`` as the 8 payload slots, zero-filled."""
    if len(values) > PAYLOAD_SLOTS:
        raise ValueError(f"payload holds {PAYLOAD_SLOTS} values, got {len(values)}")
    return tuple(float(v) for v in values) + (0.0,) * (PAYLOAD_SLOTS - len(values))


def encode(frame: Frame) -> bytes:
    """The 90 bytes of ``frame``, CRC included."""
    body = FRAME_STRUCT.pack(
        MAGIC,
        VERSION,
        frame.msg_id,
        frame.seq % SEQ_MODULUS,
        frame.ack % SEQ_MODULUS,
        frame.stamp_us,
        frame.status,
        0,
        *padded_payload(frame.payload),
        0,
    )
    return body[:-2] + crc16_ccitt(body[:-2]).to_bytes(2, "big")


def decode(data: bytes) -> Frame:
    """The frame in ``data``; :class:`FrameError` if it is not a valid one."""
    if len(data) != FRAME_SIZE:
        raise FrameError(f"frame is {len(data)} bytes, expected {FRAME_SIZE}")
    magic, version, msg_id, seq, ack, stamp_us, status, _reserved, *rest = FRAME_STRUCT.unpack(data)
    payload, crc = tuple(rest[:PAYLOAD_SLOTS]), rest[PAYLOAD_SLOTS]
    if crc != crc16_ccitt(data[:-2]):
        raise FrameError("CRC mismatch")
    if magic != MAGIC:
        raise FrameError(f"bad magic 0x{magic:04x}")
    if version != VERSION:
        raise FrameError(f"unsupported version {version}")
    return Frame(msg_id, seq, ack, stamp_us, status, payload)


def reply_id(request_id: int) -> int:
    """The msg_id that answers ``request_id``."""
    return request_id | REPLY_BIT


def seq_newer(a: int, b: int) -> bool:
    """Whether sequence number ``a`` comes after ``b``, modulo 2**32 (RFC 1982 arithmetic)."""
    return 0 < (a - b) % SEQ_MODULUS < SEQ_MODULUS // 2


def all_finite(values: Sequence[float]) -> bool:
    """Whether every value is a finite float (commands with NaN or inf are refused)."""
    return all(math.isfinite(v) for v in values)
