"""Datagram transport of the real-time stream: UDP on the loopback interface.

Why UDP (and not shared memory) for the simulated robot: it is what the arms do (UR RTDE,
Franka FCI and KUKA FRI stream their 500 Hz - 1 kHz state and take torques over UDP or
TCP on a dedicated network link), so the runner meets the same failure modes it will meet on
hardware -- a packet that is lost, late, duplicated or corrupt, a peer that goes silent --
and handles them with the same code. The two processes share nothing but the datagrams: a
crash or a stall of one cannot corrupt the other's memory. The price is a kernel round trip
per packet (~10-30 µs on loopback for both directions together, measured in docs/HARDWARE.md),
small against the 1 ms period. A shared-memory ring (``multiprocessing.shared_memory`` with
a sequence lock) would cut that to about a microsecond; it would implement the same two calls
(:meth:`send`, :meth:`recv_into`) on the same packet bytes (:mod:`amgc.hardware.packets`),
so the runner and the robot process would not change.

Only ``127.0.0.1`` is accepted: the simulated robot is never reachable from outside the
machine. A datagram from any other peer than the connected one is dropped by the kernel
(``connect`` filters the source address).
"""

from __future__ import annotations

import socket
from typing import Self

from amgc.errors import InputError

LOOPBACK = "127.0.0.1"


class UdpEndpoint:
    """One end of the stream: a UDP socket bound to an ephemeral port of ``127.0.0.1``.

    ``connect(port)`` fixes the peer (then only its datagrams are received); ``send`` and
    ``recv_into`` move one datagram. Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, host: str = LOOPBACK, port: int = 0) -> None:
        if host != LOOPBACK:
            raise InputError(f"host: expected {LOOPBACK!r} (the simulated robot is loopback-only), got {host!r}")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 16)
            self._sock.bind((host, port))
        except OSError:
            self._sock.close()
            raise
        self._sock.setblocking(False)
        self.port = self._sock.getsockname()[1]
        self.peer: tuple[str, int] | None = None
        self._timeout: float | None = 0.0

    def connect(self, port: int) -> None:
        """Send to and receive only from ``127.0.0.1:port``."""
        if not (isinstance(port, int) and 0 < port < 65536):
            raise InputError(f"port: expected an integer in [1, 65535], got {port!r}")
        self.peer = (LOOPBACK, port)
        self._sock.connect(self.peer)

    def send(self, data) -> bool:
        """Send one datagram to the peer; ``False`` if the kernel refused it (peer gone, buffer full)."""
        try:
            self._sock.send(data)
            return True
        except OSError:  # ECONNREFUSED after the peer closed, ENOBUFS, EAGAIN
            return False

    def recv_into(self, buffer, timeout: float) -> int:
        """Receive one datagram into ``buffer`` within ``timeout`` [s] (0: only if one is
        waiting); its size in bytes, or 0 if none came."""
        if timeout != self._timeout:
            self._sock.settimeout(max(0.0, timeout))
            self._timeout = timeout
        try:
            return self._sock.recv_into(buffer)
        except (TimeoutError, BlockingIOError, InterruptedError):
            return 0
        except ConnectionRefusedError:  # an ICMP "port unreachable" of an earlier send
            return 0

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
