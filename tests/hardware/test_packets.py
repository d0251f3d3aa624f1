"""The stream's packet layout and the loopback transport: bit-exact, corruption rejected."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from amgc.errors import InputError
from amgc.hardware import packets as pk
from amgc.hardware.transport import UdpEndpoint

_bits = st.integers(min_value=0, max_value=(1 << 64) - 1)  # every float64 bit pattern


def _floats_from_bits(bits) -> np.ndarray:
    return np.array(bits, dtype=np.uint64).view(np.float64)


@given(n=st.integers(1, 9), data=st.data())
def test_state_and_command_round_trip_bit_exactly_through_udp(n, data):
    q_bits = data.draw(st.lists(_bits, min_size=n, max_size=n))
    dq_bits = data.draw(st.lists(_bits, min_size=n, max_size=n))
    w_bits = data.draw(st.lists(_bits, min_size=6, max_size=6))
    tau_bits = data.draw(st.lists(_bits, min_size=n, max_size=n))
    seq = data.draw(st.integers(0, (1 << 64) - 1))
    t = data.draw(st.floats(allow_nan=False))
    with UdpEndpoint() as a, UdpEndpoint() as b:
        a.connect(b.port)
        b.connect(a.port)
        tx, rx = pk.PacketCodec(pk.KIND_STATE, n), pk.PacketCodec(pk.KIND_STATE, n)
        tx.q[:], tx.dq[:], tx.wrench[:] = (_floats_from_bits(x) for x in (q_bits, dq_bits, w_bits))
        tx.seq, tx.ack, tx.t, tx.t_send, tx.flags = seq, seq ^ 1, t, -123456789, pk.FLAG_HAS_WRENCH
        assert a.send(tx.encode())
        nbytes = b.recv_into(rx.buffer, 5.0)
        assert nbytes == pk.packet_size(pk.KIND_STATE, n) and rx.decode(nbytes)
        for got, bits in ((rx.q, q_bits), (rx.dq, dq_bits), (rx.wrench, w_bits)):
            assert got.view(np.uint64).tolist() == bits
        assert (rx.seq, rx.ack, rx.t, rx.t_send, rx.flags) == (seq, seq ^ 1, t, -123456789, pk.FLAG_HAS_WRENCH)
        ctx, crx = pk.PacketCodec(pk.KIND_COMMAND, n), pk.PacketCodec(pk.KIND_COMMAND, n)
        ctx.tau[:] = _floats_from_bits(tau_bits)
        ctx.seq = seq
        assert b.send(ctx.encode())
        nbytes = a.recv_into(crx.buffer, 5.0)
        assert crx.decode(nbytes) and crx.tau.view(np.uint64).tolist() == tau_bits and crx.seq == seq


def test_layout_is_the_documented_one():
    c = pk.PacketCodec(pk.KIND_COMMAND, 3)
    c.tau[:] = [1.0, -0.0, 2.5]
    c.seq, c.ack, c.t, c.t_send, c.flags = 7, 7, 0.007, 99, pk.FLAG_BRAKE
    raw = bytes(c.encode())
    assert len(raw) == 48 + 3 * 8 + 4
    assert struct.unpack_from("<IBBHIIQQdq", raw) == (0x43474D41, 1, 2, 3, pk.FLAG_BRAKE, 3, 7, 7, 0.007, 99)
    assert struct.unpack_from("<3d", raw, 48) == (1.0, -0.0, 2.5)
    import zlib

    assert struct.unpack_from("<I", raw, 72)[0] == zlib.crc32(raw[:72])


@pytest.mark.parametrize("corrupt", ["flip_payload", "flip_crc", "short", "wrong_kind", "wrong_dof", "magic"])
def test_corrupt_packets_are_rejected(corrupt):
    tx, rx = pk.PacketCodec(pk.KIND_STATE, 4), pk.PacketCodec(pk.KIND_STATE, 4)
    tx.q[:] = [1.0, 2.0, 3.0, 4.0]
    raw = bytearray(tx.encode())
    size = len(raw)
    if corrupt == "flip_payload":
        raw[60] ^= 0x01
    elif corrupt == "flip_crc":
        raw[-1] ^= 0x80
    elif corrupt == "short":
        size -= 8
    elif corrupt == "wrong_kind":
        raw = bytearray(pk.PacketCodec(pk.KIND_COMMAND, 4).encode()) + bytes(size - pk.packet_size(2, 4))
    elif corrupt == "wrong_dof":
        raw = bytearray(pk.PacketCodec(pk.KIND_STATE, 5).encode())[:size]
    else:
        raw[0] ^= 0xFF
    rx.buffer[:len(raw)] = raw[:len(rx.buffer)]
    assert not rx.decode(size)
    assert rx.rejected == 1
    rx.buffer[:] = tx.encode()
    assert rx.decode(len(rx.buffer)) and rx.q.tolist() == [1.0, 2.0, 3.0, 4.0]


def test_bad_arguments_name_themselves():
    with pytest.raises(InputError, match="kind"):
        pk.PacketCodec(3, 4)
    with pytest.raises(InputError, match="dof"):
        pk.PacketCodec(pk.KIND_STATE, 0)
    with pytest.raises(InputError, match="127.0.0.1"):
        UdpEndpoint(host="0.0.0.0")
    with UdpEndpoint() as e, pytest.raises(InputError, match="port"):
        e.connect(70000)


def test_recv_times_out_without_a_packet():
    with UdpEndpoint() as a:
        assert a.recv_into(bytearray(100), 0.01) == 0
        assert a.recv_into(bytearray(100), 0.0) == 0
