"""The robot interface the real-time runner talks to (implement it for your arm's SDK).

The arm owns the clock, as on UR RTDE, Franka FCI and KUKA FRI: every control period it
publishes a state numbered ``seq`` and expects the torques answering that state before its
next period starts. The runner (:func:`amgc.hardware.runner.run_hil`) needs five calls::

    iface.dof, iface.dt            # joints n, the robot's control period [s]
    iface.start()                  # begin streaming (after the controller is warmed up)
    iface.read_state(state, timeout) -> bool
                                   # the newest state into ``state`` (a RobotState), waiting
                                   # at most ``timeout`` [s]; False when none came
    iface.write_torque(seq, tau, brake=False)
                                   # torques (n,) [N m or N] answering state ``seq``; with
                                   # brake=True the robot engages its brakes (safe stop)
    iface.clock() -> int           # CLOCK_MONOTONIC [ns], the clock the timestamps use
    iface.stop() -> dict           # end streaming; a report (counts, the robot's own log)

For a real arm, ``read_state`` wraps the SDK's receive (libfranka's ``robot.read_once()``,
FRI's ``monitor``/``command`` callbacks, RTDE's ``receive()``), copies ``q``, ``dq`` (and the
tip wrench if the arm measures one) into the preallocated :class:`RobotState`, and returns;
``write_torque`` wraps the SDK's torque command; ``brake`` maps to the arm's protective stop
(Franka: stop the control loop, which engages the brakes; UR: ``protective_stop``; FRI:
switch to monitoring). Nothing else of the runner depends on the arm.
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable

import numpy as np

from amgc.hardware.packets import ACK_NONE


class RobotState:
    """One state sample of an ``n``-joint arm, preallocated and filled in place.

    ``seq`` tick number of the robot clock; ``t`` robot time [s]; ``q``, ``dq`` (n,) joint
    positions [rad or m] and velocities [rad/s or m/s]; ``wrench`` (6,) tip wrench
    ``(torque, force)`` in the tip frame [N m, N], valid when ``has_wrench``; ``t_send``
    [ns, CLOCK_MONOTONIC] when the robot published it, ``t_recv`` when the runner got it;
    ``ack`` the last command seq the robot accepted in time (:data:`ACK_NONE` before the
    first); ``braked`` the robot holds its brakes; ``robot_watchdog`` its own watchdog
    stopped it; ``skipped`` valid states that were overtaken by a newer one in the same read.
    """

    __slots__ = (
        "ack",
        "braked",
        "dq",
        "has_wrench",
        "q",
        "robot_watchdog",
        "seq",
        "skipped",
        "t",
        "t_recv",
        "t_send",
        "wrench",
    )

    def __init__(self, dof: int) -> None:
        self.seq = -1
        self.t = 0.0
        self.q = np.zeros(dof)
        self.dq = np.zeros(dof)
        self.wrench = np.zeros(6)
        self.has_wrench = False
        self.t_send = 0
        self.t_recv = 0
        self.ack = ACK_NONE
        self.braked = False
        self.robot_watchdog = False
        self.skipped = 0


@runtime_checkable
class RobotInterface(Protocol):
    """What :func:`~amgc.hardware.runner.run_hil` needs from a robot (module docstring)."""

    dof: int
    dt: float

    def start(self) -> None: ...

    def read_state(self, state: RobotState, timeout: float) -> bool: ...

    def write_torque(self, seq: int, tau: np.ndarray, brake: bool = False) -> None: ...

    def clock(self) -> int: ...

    def stop(self) -> dict: ...


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC [ns]: the clock of every timestamp of the stream."""
    return time.monotonic_ns()
