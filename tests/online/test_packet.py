"""The binary packet: what a sender writes is what the runner reads; every kind
of bad datagram is refused with its reason."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from contactguard.online import packet


def _decode(data: bytes, n_channels: int = 9) -> tuple[int, packet.PacketDecoder]:
    dec = packet.PacketDecoder(n_channels)
    n = min(len(data), len(dec.buffer))
    dec.buffer[:n] = data[:n]
    return dec.decode(n), dec


@pytest.mark.parametrize("float64", [False, True])
def test_round_trip_keeps_sequence_time_and_values(float64: bool) -> None:
    values = 1550.0 + np.arange(9) * 0.123456789
    code, dec = _decode(packet.encode(7, 1_700_000_000_123_456_789, values, float64=float64))
    assert code == packet.OK
    assert dec.seq == 7 and dec.t_ns == 1_700_000_000_123_456_789
    np.testing.assert_allclose(dec.values, values, rtol=0 if float64 else 1e-7)
    assert len(packet.encode(0, 0, values, float64)) == 20 + 9 * (8 if float64 else 4)


def test_sequence_number_wraps_at_32_bits() -> None:
    code, dec = _decode(packet.encode(2**32 + 5, 0, np.ones(9)))
    assert code == packet.OK and dec.seq == 5


GOOD = packet.encode(1, 10, np.full(9, 1550.0))


@pytest.mark.parametrize(
    ("data", "lost", "infinite"),
    [
        (packet.encode(1, 10, np.array([1550.0] * 8 + [np.nan])), [8], []),
        (packet.encode(1, 10, np.array([np.inf] + [1550.0] * 8), float64=True), [], [0]),
        (packet.HEADER.pack(packet.MAGIC, 1, 0, 9, 1, 10) + struct.pack("<8f", *([1550.0] * 8)) + b"\x00\x00\xc0\x7f", [8], []),
    ],
)
def test_lost_and_infinite_values_are_passed_on_for_the_detector_to_judge(data: bytes, lost: list[int], infinite: list[int]) -> None:
    """A lost peak (NaN) is held by the detector as ingest holds it, an
    infinite value refused as implausible: the decoder keeps them as sent."""
    code, dec = _decode(data)
    assert code == packet.OK
    assert list(np.flatnonzero(np.isnan(dec.values))) == lost and list(np.flatnonzero(np.isinf(dec.values))) == infinite


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (GOOD[:10], "short"),
        (GOOD[:-1], "short"),
        (GOOD + b"\0", "oversized"),
        (GOOD + b"\0" * 200, "oversized"),
        (b"\xff" * len(GOOD), "garbage"),
        (b"HELLO WORLD, this is not a packet at all!!", "garbage"),
        (GOOD[:4] + b"\x02" + GOOD[5:], "bad_version"),
        (packet.encode(1, 10, np.full(8, 1550.0)), "wrong_channels"),
    ],
)
def test_bad_datagram_is_refused_with_its_reason(data: bytes, reason: str) -> None:
    code, _ = _decode(data)
    assert packet.REASONS[code] == reason
