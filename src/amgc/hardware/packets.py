"""The fixed binary packet layout of the real-time stream (state up, torques down).

Every packet is little-endian and laid out as::

    offset size type   field
    0      4    u32    magic       0x43474D41 ("AMGC" in memory order)
    4      1    u8     version     PROTOCOL_VERSION
    5      1    u8     kind        KIND_STATE (robot -> controller) or KIND_COMMAND
    6      2    u16    dof         number of joints n
    8      4    u32    flags       FLAG_* bits
    12     4    u32    nfloat      number of float64 payload values
    16     8    u64    seq         tick number of the robot clock (state k, or the answer to state k)
    24     8    u64    ack         state: seq of the last command the robot accepted in time
                                   (ACK_NONE before the first); command: unused (= seq)
    32     8    f64    t           robot time of the state [s] (seq * dt)
    40     8    i64    t_send      sender's CLOCK_MONOTONIC at send [ns] (same clock in both
                                   processes of one machine: latencies between them are exact)
    48     8*m f64    payload     state: q (n), dq (n), tip wrench (6, (torque, force) in the tip
                                   frame; zeros unless FLAG_HAS_WRENCH); command: tau (n)
    48+8m  4    u32    crc32       zlib.crc32 of bytes [0, 48 + 8m)

The float64 values are copied byte for byte, so a state or torque arrives bit-exactly (NaN
payloads and signed zeros included). A packet with a wrong magic, version, kind, size,
``dof`` or checksum is rejected by :meth:`PacketCodec.decode` (it returns ``False``): the
receiver counts it and treats the tick as having no fresh data.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

from amgc.errors import InputError

MAGIC = 0x43474D41
PROTOCOL_VERSION = 1
KIND_STATE = 1
KIND_COMMAND = 2

#: state: the robot holds its brakes (a protective stop, its own or requested)
FLAG_BRAKED = 1 << 0
#: state: the payload's wrench is a measurement
FLAG_HAS_WRENCH = 1 << 1
#: state: the robot's own watchdog stopped it (no valid command for its timeout)
FLAG_ROBOT_WATCHDOG = 1 << 2
#: command: engage the brakes (safe stop); tau is ignored while braked
FLAG_BRAKE = 1 << 8

#: ``ack`` before the robot accepted any command
ACK_NONE = (1 << 64) - 1

HEADER = struct.Struct("<IBBHIIQQdq")
HEADER_SIZE = HEADER.size  # 48
CRC = struct.Struct("<I")
assert HEADER_SIZE == 48


def payload_floats(kind: int, dof: int) -> int:
    """Number of float64 payload values of a packet of ``kind`` for ``dof`` joints."""
    return 2 * dof + 6 if kind == KIND_STATE else dof


def packet_size(kind: int, dof: int) -> int:
    """Bytes of a packet of ``kind`` for ``dof`` joints (header, payload, checksum)."""
    return HEADER_SIZE + 8 * payload_floats(kind, dof) + CRC.size


class PacketCodec:
    """Encoder/decoder of one packet kind for ``dof`` joints over a preallocated buffer.

    After :meth:`decode` (or before :meth:`encode`) the fields are in ``seq``, ``ack``,
    ``t``, ``t_send``, ``flags`` and ``payload`` (a float64 view of the buffer: ``q``,
    ``dq``, ``wrench`` for states, ``tau`` for commands, also views). Nothing is allocated
    per packet.
    """

    def __init__(self, kind: int, dof: int) -> None:
        if kind not in (KIND_STATE, KIND_COMMAND):
            raise InputError(f"kind: expected KIND_STATE (1) or KIND_COMMAND (2), got {kind!r}")
        if not (isinstance(dof, int) and 1 <= dof < 1 << 16):
            raise InputError(f"dof: expected an integer in [1, 65535], got {dof!r}")
        self.kind, self.dof = kind, dof
        self.nfloat = payload_floats(kind, dof)
        self.size = packet_size(kind, dof)
        self._crc_at = HEADER_SIZE + 8 * self.nfloat
        self.buffer = bytearray(self.size)
        self._mv = memoryview(self.buffer)
        self._head = self._mv[:self._crc_at]
        self.payload = np.frombuffer(self.buffer, dtype="<f8", count=self.nfloat, offset=HEADER_SIZE)
        n = dof
        if kind == KIND_STATE:
            self.q, self.dq, self.wrench = self.payload[:n], self.payload[n:2 * n], self.payload[2 * n:]
        else:
            self.tau = self.payload
        self.seq = 0
        self.ack = ACK_NONE
        self.t = 0.0
        self.t_send = 0
        self.flags = 0
        self.rejected = 0  # packets that failed decode

    def encode(self) -> memoryview:
        """Write the header fields and the checksum around the payload; the packet's bytes."""
        HEADER.pack_into(self.buffer, 0, MAGIC, PROTOCOL_VERSION, self.kind, self.dof, self.flags,
                         self.nfloat, self.seq, self.ack, self.t, self.t_send)
        CRC.pack_into(self.buffer, self._crc_at, zlib.crc32(self._head))
        return self._mv

    def decode(self, nbytes: int) -> bool:
        """Check the ``nbytes`` received into :attr:`buffer`; fill the fields if valid.

        Returns ``False`` (and counts it in :attr:`rejected`) for a packet of the wrong size,
        magic, version, kind, ``dof`` or checksum.
        """
        if nbytes != self.size:
            self.rejected += 1
            return False
        magic, version, kind, dof, flags, nfloat, seq, ack, t, t_send = HEADER.unpack_from(self.buffer, 0)
        if (magic != MAGIC or version != PROTOCOL_VERSION or kind != self.kind or dof != self.dof
                or nfloat != self.nfloat
                or CRC.unpack_from(self.buffer, self._crc_at)[0] != zlib.crc32(self._head)):
            self.rejected += 1
            return False
        self.flags, self.seq, self.ack, self.t, self.t_send = flags, seq, ack, t, t_send
        return True
