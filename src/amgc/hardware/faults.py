"""Fault injection for the hardware-in-the-loop runs.

A fault is ``KIND[:RATE][@START[-STOP]][/TICKS]`` (the ``amgc hil --fault`` syntax): at each
tick of robot time ``t`` in ``[START, STOP)`` [s] it happens with probability ``RATE``
(default 1, every tick; START default 0, STOP default the end). Kinds:

=================  ======  ==================================================================
kind               side    what happens
=================  ======  ==================================================================
drop-state         robot   the state packet of the tick is not sent (a lost datagram)
delay-state        robot   the state packet is sent ``TICKS`` periods late (default 5)
freeze-sensor      robot   the state keeps the values of START (fresh seq and timestamps):
                           a frozen encoder
lose-command       robot   a torque command that arrives is discarded (a lost datagram)
nan-torque         runner  the controller's torque has a NaN in joint 0
stall-controller   runner  the controller takes ``TICKS`` periods longer (default 2): a stall
=================  ======  ==================================================================

Robot-side faults are drawn in the robot process (seeded), runner-side ones in the runner;
both count what they did, and the result reports the counts.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass

import numpy as np

from amgc.errors import InputError

ROBOT_FAULTS = ("drop-state", "delay-state", "freeze-sensor", "lose-command")
RUNNER_FAULTS = ("nan-torque", "stall-controller")
FAULT_KINDS = ROBOT_FAULTS + RUNNER_FAULTS
_DEFAULT_TICKS = {"delay-state": 5, "stall-controller": 2}

_SYNTAX = re.compile(
    r"^(?P<kind>[a-z-]+)(?::(?P<rate>[0-9.eE+-]+))?(?:@(?P<start>[0-9.eE+]+)(?:-(?P<stop>[0-9.eE+]+))?)?"
    r"(?:/(?P<ticks>[0-9]+))?$"
)


@dataclass(frozen=True)
class Fault:
    """One injected fault: ``kind`` (:data:`FAULT_KINDS`), probability ``rate`` per tick in
    ``[start, stop)`` [s], ``ticks`` (delay of ``delay-state``, stall of ``stall-controller``)."""

    kind: str
    rate: float = 1.0
    start: float = 0.0
    stop: float = math.inf
    ticks: int = 0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise InputError(f"fault kind: expected one of {list(FAULT_KINDS)}, got {self.kind!r}")
        if not (0.0 <= self.rate <= 1.0):
            raise InputError(f"fault {self.kind} rate: expected a probability in [0, 1], got {self.rate!r}")
        if not (0.0 <= self.start < self.stop):
            raise InputError(f"fault {self.kind} window: expected 0 <= start < stop, got [{self.start}, {self.stop})")
        if self.ticks == 0 and self.kind in _DEFAULT_TICKS:
            object.__setattr__(self, "ticks", _DEFAULT_TICKS[self.kind])
        if self.ticks < 0:
            raise InputError(f"fault {self.kind} ticks: expected a non-negative integer, got {self.ticks!r}")

    @classmethod
    def parse(cls, text: str) -> Fault:
        """``KIND[:RATE][@START[-STOP]][/TICKS]`` (module docstring), e.g. ``drop-state:0.05``,
        ``freeze-sensor@1``, ``lose-command@1-1.2``, ``delay-state:0.1/3``."""
        m = _SYNTAX.match(text.strip()) if isinstance(text, str) else None
        if m is None:
            raise InputError(f"fault: expected KIND[:RATE][@START[-STOP]][/TICKS] with KIND one of"
                             f" {list(FAULT_KINDS)}, got {text!r}")
        try:
            return cls(kind=m["kind"], rate=float(m["rate"]) if m["rate"] else 1.0,
                       start=float(m["start"]) if m["start"] else 0.0,
                       stop=float(m["stop"]) if m["stop"] else math.inf,
                       ticks=int(m["ticks"]) if m["ticks"] else 0)
        except ValueError as exc:
            raise InputError(f"fault: could not read the numbers of {text!r}: {exc}") from None

    def as_dict(self) -> dict:
        d = asdict(self)
        d["stop"] = None if math.isinf(self.stop) else self.stop
        return d


class FaultDraws:
    """Per-tick decisions for a list of faults (one seeded generator, one draw per active fault)."""

    def __init__(self, faults, seed: int = 0) -> None:
        self.faults = tuple(faults)
        self._rng = np.random.default_rng(seed)
        self.counts = {f.kind: 0 for f in self.faults}

    def active(self, kind: str, t: float) -> Fault | None:
        """The fault of ``kind`` if it happens at time ``t`` (counted), else ``None``."""
        for f in self.faults:
            if f.kind == kind and f.start <= t < f.stop and (f.rate >= 1.0 or self._rng.random() < f.rate):
                self.counts[kind] += 1
                return f
        return None

    def has(self, kind: str) -> bool:
        return any(f.kind == kind for f in self.faults)
