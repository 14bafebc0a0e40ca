"""The binary FBG sample packet (one UDP datagram per sample); see docs/online.md.

Little-endian, a 20-byte header then the channel values::

    offset size type   field
    0      4    bytes  magic b"CGFB"
    4      1    u8     version (1)
    5      1    u8     flags: bit 0 set = values are float64, else float32
    6      2    u16    channel count C
    8      4    u32    sequence number (wraps)
    12     8    i64    t_ns, the interrogator's device time
    20     4C|8C       C values, wavelength in nm, in the stream's channel order

A motor state (for a model with actuation inputs, docs/online.md) travels in
the same layout with magic b"CGMO": its count is the state's length and its
values every motor's position (m) then every motor's tension (N), in
``runner.stream.motor_names`` order, stamped on the FBG packets' clock.

A datagram that is shorter or longer than its header says, carries another
magic or version, or another channel count, is dropped and counted by reason.
The values themselves (a lost peak's NaN, an implausible wavelength) are the
detector's to check (:mod:`contactguard.online.guard`).
"""

from __future__ import annotations

import struct

import numpy as np

MAGIC = b"CGFB"
MOTOR_MAGIC = b"CGMO"
VERSION = 1
FLAG_FLOAT64 = 0x01
HEADER = struct.Struct("<4sBBHIq")
HEADER_BYTES = HEADER.size  # 20

# decode results
OK = 0
SHORT = 1
OVERSIZED = 2
GARBAGE = 3  # wrong magic
BAD_VERSION = 4
WRONG_CHANNELS = 5
REASONS = ("ok", "short", "oversized", "garbage", "bad_version", "wrong_channels")


def encode(seq: int, t_ns: int, values: np.ndarray, float64: bool = False, magic: bytes = MAGIC) -> bytes:
    """One packet for the sample ``values`` (shape (C,)) at device time ``t_ns``
    (``magic`` :data:`MOTOR_MAGIC`: a motor state)."""
    v = np.asarray(values, dtype="<f8" if float64 else "<f4")
    flags = FLAG_FLOAT64 if float64 else 0
    return HEADER.pack(magic, VERSION, flags, v.shape[0], seq & 0xFFFFFFFF, int(t_ns)) + v.tobytes()


class PacketDecoder:
    """Decodes datagrams received into :attr:`buffer` without allocating.

    Receive with ``sock.recvfrom_into(decoder.buffer)`` and call
    :meth:`decode` with the byte count; on :data:`OK`, :attr:`values` (a view
    of the buffer, float32 or float64, shape (C,)), :attr:`seq` and
    :attr:`t_ns` hold the sample until the next receive.
    """

    def __init__(self, n_channels: int, magic: bytes = MAGIC, buffer: bytearray | None = None) -> None:
        self.n_channels = n_channels
        self.magic = magic
        self._size32 = HEADER_BYTES + 4 * n_channels
        self._size64 = HEADER_BYTES + 8 * n_channels
        # One byte more than the largest valid packet, so that a longer one is seen as such
        # (a shared buffer, for two packet kinds on one socket, may be longer still).
        self.buffer = bytearray(self._size64 + 1) if buffer is None else buffer
        if len(self.buffer) < self._size64 + 1:
            raise ValueError(f"packet buffer of {len(self.buffer)} bytes; {self._size64 + 1} needed for {n_channels} values")
        self._f32 = np.frombuffer(self.buffer, dtype="<f4", count=n_channels, offset=HEADER_BYTES)
        self._f64 = np.frombuffer(self.buffer, dtype="<f8", count=n_channels, offset=HEADER_BYTES)
        self.values: np.ndarray = self._f32
        self.seq = 0
        self.t_ns = 0

    def decode(self, n: int) -> int:
        if n < HEADER_BYTES:
            return SHORT
        magic, version, flags, count, seq, t_ns = HEADER.unpack_from(self.buffer)
        if magic != self.magic:
            return GARBAGE
        if version != VERSION:
            return BAD_VERSION
        if count != self.n_channels:
            return WRONG_CHANNELS
        if flags & FLAG_FLOAT64:
            expected, values = self._size64, self._f64
        else:
            expected, values = self._size32, self._f32
        if n < expected:
            return SHORT
        if n > expected:
            return OVERSIZED
        self.values = values
        self.seq = seq
        self.t_ns = t_ns
        return OK
