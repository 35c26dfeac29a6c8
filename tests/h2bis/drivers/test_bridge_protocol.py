"""The bridge wire format: layout, CRC, and what decoding refuses."""

import struct

import numpy as np
import pytest

from h2bis.drivers import bridge_protocol as wire
from h2bis.drivers.bridge_protocol import Frame, MsgId


def sample_frame() -> Frame:
    return Frame(MsgId.WRENCH_REPLY, seq=0x01020304, ack=0xA0B0C0D0, stamp_us=123_456_789,
                 status=wire.Status.SATURATED, payload=(1.5, -2.25, 3.0, 0.0, 1e-9, -7.0, 0.0, 42.0))


def test_crc_is_ccitt_false():
    assert wire.crc16_ccitt(b"123456789") == 0x29B1


def test_frame_is_90_big_endian_bytes_with_crc_last():
    data = wire.encode(sample_frame())
    assert len(data) == 90 == wire.FRAME_SIZE
    assert data[0:2] == b"H2" and data[2] == 1 and data[3] == MsgId.WRENCH_REPLY
    assert data[4:8] == bytes([1, 2, 3, 4])
    assert struct.unpack(">Q", data[12:20])[0] == 123_456_789
    assert struct.unpack(">d", data[24:32])[0] == 1.5
    assert int.from_bytes(data[88:90], "big") == wire.crc16_ccitt(data[:88])


def test_decode_inverts_encode():
    rng = np.random.default_rng(3)
    for _ in range(50):
        frame = Frame(int(rng.integers(256)), int(rng.integers(2**32)), int(rng.integers(2**32)),
                      int(rng.integers(2**63)), int(rng.integers(2**16)), tuple(rng.normal(size=8)))
        assert wire.decode(wire.encode(frame)) == frame


def test_every_single_bit_flip_is_refused():
    data = wire.encode(sample_frame())
    for bit in range(len(data) * 8):
        flipped = bytearray(data)
        flipped[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(wire.FrameError):
            wire.decode(bytes(flipped))


@pytest.mark.parametrize("size", [0, 89, 91, 180])
def test_wrong_size_is_refused(size):
    with pytest.raises(wire.FrameError, match="bytes"):
        wire.decode(bytes(size))


def test_wrong_magic_or_version_is_refused_even_with_a_good_crc():
    data = bytearray(wire.encode(sample_frame()))
    for offset, value in ((0, 0x00), (2, 2)):
        bad = bytearray(data)
        bad[offset] = value
        bad[88:90] = wire.crc16_ccitt(bytes(bad[:88])).to_bytes(2, "big")
        with pytest.raises(wire.FrameError):
            wire.decode(bytes(bad))


def test_sequence_numbers_compare_across_the_wrap():
    assert wire.seq_newer(1, 0) and wire.seq_newer(0, 2**32 - 1) and wire.seq_newer(5, 2**32 - 3)
    assert not wire.seq_newer(0, 1) and not wire.seq_newer(7, 7)
    assert not wire.seq_newer(2**32 - 1, 0)


def test_payload_holds_at_most_eight_values():
    with pytest.raises(ValueError):
        wire.padded_payload([0.0] * 9)
    assert wire.padded_payload([1.0, 2.0]) == (1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
