"""Toward a real arm: the robot interface, a simulated robot in its own process, the real-time
runner and the safety layer (docs/HARDWARE.md).

- :mod:`amgc.hardware.protocol`: :class:`RobotInterface` (what to implement for an arm's SDK)
  and :class:`RobotState`;
- :mod:`amgc.hardware.packets`, :mod:`amgc.hardware.transport`: the fixed binary packet layout
  and UDP on loopback;
- :mod:`amgc.hardware.sim_robot`: :class:`SimulatedRobot`, a plant stepping against the wall
  clock in a separate process;
- :mod:`amgc.hardware.safety`: :class:`SafetyLayer` (limits, filtering, watchdogs, safe stop);
- :mod:`amgc.hardware.runner`: :func:`run_hil` (read → compute → check → write at 1 kHz);
- :mod:`amgc.hardware.faults`: fault injection; :mod:`amgc.hardware.realtime`: process set-up.
"""

from amgc.hardware.faults import FAULT_KINDS, Fault
from amgc.hardware.protocol import RobotInterface, RobotState
from amgc.hardware.runner import run_hil, timing_summary
from amgc.hardware.safety import SafetyConfig, SafetyLayer, default_torque_limits
from amgc.hardware.sim_robot import SimulatedRobot

__all__ = [
    "FAULT_KINDS", "Fault", "RobotInterface", "RobotState", "SafetyConfig", "SafetyLayer",
    "SimulatedRobot", "default_torque_limits", "run_hil", "timing_summary",
]
