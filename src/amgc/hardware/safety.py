"""The safety layer between the controller and the motors.

Every tick the runner passes the measured state and the controller's torques through a
:class:`SafetyLayer`; nothing reaches the robot that it has not checked:

1. the **state** must be finite, inside the joints' position limits and under the velocity
   limit, and must not be frozen (``q`` and ``dq`` bit-identical for ``frozen_ticks`` ticks:
   an encoder or a bus that stopped updating while the packets keep coming);
2. the **velocity** the controller sees is optionally low-pass filtered (first order,
   ``dq_f += a (dq - dq_f)``, ``a = 1 - exp(-2 pi f_c dt)``), for encoder-differentiated
   velocities (off by default: the simulated robot's velocities are exact);
3. the **torques** must be finite; they are clipped to ``|tau_i| <= torque_limit_i`` (the
   robot's effort limits, or :func:`default_torque_limits`) and their change per tick to
   ``torque_rate_limit_i dt``.

A failed check is a **trip**: logged with the robot time, the tick and the cause, after
which the controller is no longer stepped (its adaptation is frozen at the trip) and the
layer commands a safe stop: for a trusted state a controlled stop (category 1 of
IEC 60204-1: gravity compensation of the controller's model plus joint damping
``-D dq`` with ``D_i = M_ii(q) / stop_time_constant``, until every ``|dq_i| <
stop_velocity`` or ``stop_timeout``), then the brakes; for an untrusted state (non-finite,
frozen, stale) the brakes at once (category 0). The runner adds the timing watchdogs (no
fresh state for ``stale_ticks``, ``max_consecutive_misses`` deadlines missed in a row,
commands not acknowledged for ``ack_ticks``, the robot's own stop, Ctrl-C); they trip
through the same :meth:`SafetyLayer.trip`.

The per-tick checks are compiled (numba, :mod:`amgc.compiled.safety`; warmed up by
:meth:`SafetyLayer.warm_up`) and cost well under a microsecond; with ``AMGC_DISABLE_JIT=1`` they run as plain Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from amgc.errors import InputError

# ---------------------------------------------------------------------------- causes
# (the ones the per-tick kernels return live with them, in amgc.compiled.safety)
from amgc.compiled.safety import (
    FROZEN_SENSOR,
    JOINT_LIMIT,
    NONFINITE_STATE,
    NONFINITE_TORQUE,
    OK,
    VELOCITY_LIMIT,
)

STALE_STATE = 6
DEADLINE_MISSES = 7
COMMANDS_UNACKED = 8
ROBOT_STOPPED = 9
INTERRUPTED = 10
CONTROLLER_ERROR = 11

CAUSES = {
    NONFINITE_STATE: "non-finite state",
    JOINT_LIMIT: "joint beyond its position limit",
    VELOCITY_LIMIT: "joint velocity beyond the limit",
    FROZEN_SENSOR: "frozen sensor",
    NONFINITE_TORQUE: "non-finite torque",
    STALE_STATE: "no fresh state",
    DEADLINE_MISSES: "deadline missed several times in a row",
    COMMANDS_UNACKED: "torque commands not reaching the robot",
    ROBOT_STOPPED: "the robot stopped itself",
    INTERRUPTED: "interrupted (Ctrl-C / SIGINT)",
    CONTROLLER_ERROR: "the controller raised",
}
#: causes after which the measured state is not trusted: brakes at once (category 0)
UNTRUSTED_STATE = (NONFINITE_STATE, FROZEN_SENSOR, STALE_STATE, ROBOT_STOPPED)


# ---------------------------------------------------------------------------- kernels
def _kernels():
    """The compiled per-tick checks (:mod:`amgc.compiled.safety`)."""
    from amgc.compiled import safety

    return safety.kernels()


# ---------------------------------------------------------------------------- config
def default_torque_limits(robot, reference=None, *, factor: float = 3.0, floor: float = 0.1,
                          samples: int = 400) -> np.ndarray:
    """Per-joint torque limits (n,) [N m or N]: the robot's ``effort_limit`` where finite;
    otherwise ``factor`` times the largest ``|tau|`` of the robot's inverse dynamics along
    ``reference`` (``samples`` points; the static gravity torques at its start when there is
    no reference), and at least ``floor`` times the largest such joint limit (so that a joint
    that carries no load on this path, e.g. a slew axis parallel to gravity, can still move)."""
    n = robot.dof
    effort = np.array([j.effort_limit for j in robot.joints], dtype=float)
    if np.all(np.isfinite(effort)):
        return effort
    if reference is not None:
        duration = float(getattr(reference, "period", 0.0) or 10.0)
        s = reference.sample(np.linspace(0.0, duration, samples))
        data = robot.create_data()
        peak = np.zeros(n)
        for k in range(len(s.q)):
            peak = np.maximum(peak, np.abs(robot.inverse_dynamics(s.q[k], s.dq[k], s.ddq[k], data)))
    else:
        peak = np.abs(robot.gravity_torques(np.zeros(n)))
    scaled = factor * peak
    scaled = np.maximum(scaled, floor * max(float(scaled.max()), 1.0))
    return np.where(np.isfinite(effort), effort, scaled)


@dataclass
class SafetyConfig:
    """Safety limits and watchdogs (defaults in the module docstring and docs/HARDWARE.md).

    ``torque_limit`` (n,) or scalar [N m or N] (default :func:`default_torque_limits`);
    ``torque_rate_limit`` [N m/s] (default ``torque_limit / rate_time``, full scale in
    ``rate_time`` = 20 ms); ``position_limits`` ``(lower (n,), upper (n,))`` [rad or m]
    (default: the robot's joint limits, infinite where it has none); ``velocity_limit``
    [rad/s or m/s] (default none); ``velocity_filter_hz`` cut-off [Hz] (default none);
    watchdog counts in ticks; ``stop_*`` the controlled stop.
    """

    torque_limit: np.ndarray | float | None = None
    torque_rate_limit: np.ndarray | float | None = None
    rate_time: float = 0.02
    position_limits: tuple | None = None
    velocity_limit: np.ndarray | float | None = None
    velocity_filter_hz: float | None = None
    stale_ticks: int = 5
    frozen_ticks: int = 20
    max_consecutive_misses: int = 5
    ack_ticks: int = 10
    stop_time_constant: float = 0.1
    stop_velocity: float = 0.01
    stop_timeout: float = 0.5
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("stale_ticks", "frozen_ticks", "max_consecutive_misses", "ack_ticks"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise InputError(f"{name}: expected a non-negative integer number of ticks, got {v!r}")
        for name in ("rate_time", "stop_time_constant", "stop_velocity", "stop_timeout"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name}: expected a positive number, got {v!r}")
        if self.velocity_filter_hz is not None and not (self.velocity_filter_hz > 0):
            raise InputError("velocity_filter_hz: expected a positive cut-off [Hz] or None,"
                             f" got {self.velocity_filter_hz!r}")


def _per_joint(name, value, n):
    a = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy() if value is not None else None
    if a is not None and np.any(~(a > 0)):
        raise InputError(f"{name}: expected positive values, got {a.tolist()}")
    return a


@dataclass
class Trip:
    """One safety trip: robot time ``t`` [s], tick ``seq``, ``code``, ``cause``, ``detail``."""

    t: float
    seq: int
    code: int
    cause: str
    detail: str

    def as_dict(self) -> dict:
        return {"t": self.t, "seq": self.seq, "code": self.code, "cause": self.cause, "detail": self.detail}


class SafetyLayer:
    """Checks, limits and the safe stop for one run of ``robot`` (the controller's model) at
    period ``dt`` [s]; see the module docstring. ``reference`` scales the default torque limits."""

    def __init__(self, robot, dt: float, config: SafetyConfig | None = None, reference=None) -> None:
        self.robot, self.dt = robot, float(dt)
        self.config = cfg = config or SafetyConfig()
        n = self.n = robot.dof
        limit = _per_joint("torque_limit", cfg.torque_limit, n)
        self.torque_limit = limit if limit is not None else default_torque_limits(robot, reference)
        rate = _per_joint("torque_rate_limit", cfg.torque_rate_limit, n)
        self.torque_rate_limit = rate if rate is not None else self.torque_limit / cfg.rate_time
        self.rate_step = self.torque_rate_limit * self.dt
        if cfg.position_limits is not None:
            lo, hi = (np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy() for x in cfg.position_limits)
        else:
            lo = np.array([j.position_limits[0] for j in robot.joints], dtype=float)
            hi = np.array([j.position_limits[1] for j in robot.joints], dtype=float)
        if np.any(~(lo < hi)):
            raise InputError(f"position_limits: expected lower < upper, got {lo.tolist()}, {hi.tolist()}")
        self.qmin, self.qmax = lo, hi
        v = _per_joint("velocity_limit", cfg.velocity_limit, n)
        self.vmax = v if v is not None else np.full(n, np.inf)
        fc = cfg.velocity_filter_hz
        self.alpha = 1.0 if fc is None else 1.0 - math.exp(-2.0 * math.pi * fc * self.dt)
        self._check_state, self._filter, self._limit = _kernels()
        self.trips: list[Trip] = []
        self.counts = {"torque_clipped_ticks": 0, "torque_rate_limited_ticks": 0}
        self._q_prev, self._dq_prev = np.full(n, np.nan), np.full(n, np.nan)
        self.dq_filtered = np.zeros(n)
        self.tau_prev = np.zeros(n)
        self.tau_out = np.zeros(n)
        self._frozen = 0
        self._data = robot.create_data()
        self._stop_D = None
        self._stop_t0 = None
        self.braking = False

    # ------------------------------------------------------------------ lifecycle
    def reset(self, q0: np.ndarray, dq0: np.ndarray) -> None:
        """Before the first tick: the filter starts at ``dq0``, the rate limiter at the model's
        gravity torques ``G(q0)`` (what the arm holds when its brakes release)."""
        self.trips.clear()
        self.counts = dict.fromkeys(self.counts, 0)
        self._q_prev[:] = np.nan
        self._dq_prev[:] = np.nan
        self._frozen = 0
        self.dq_filtered[:] = dq0
        self.tau_prev[:] = np.clip(self.robot.gravity_torques(q0), -self.torque_limit, self.torque_limit)
        self._stop_D = None
        self._stop_t0 = None
        self.braking = False

    def warm_up(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Compile and run every per-tick path once (then :meth:`reset` again)."""
        self.check_state(q, dq)
        self.filter_velocity(dq)
        self.limit_torque(np.zeros(self.n))
        self.limit_torque(np.full(self.n, np.nan))
        self.safe_stop_torque(0.0, q, dq)
        self.reset(q, dq)

    @property
    def tripped(self) -> bool:
        return bool(self.trips)

    # ------------------------------------------------------------------ per tick
    def check_state(self, q: np.ndarray, dq: np.ndarray) -> tuple[int, int]:
        """``(cause, joint)`` of the state check (``OK``, -1 when it passes)."""
        code, joint, self._frozen = self._check_state(
            q, dq, self._q_prev, self._dq_prev, self.qmin, self.qmax, self.vmax, self._frozen,
            self.config.frozen_ticks)
        return code, joint

    def filter_velocity(self, dq: np.ndarray) -> np.ndarray:
        """The velocity the controller sees (``dq`` itself when the filter is off)."""
        if self.alpha >= 1.0:
            return dq
        self._filter(dq, self.dq_filtered, self.alpha)
        return self.dq_filtered

    def limit_torque(self, tau: np.ndarray) -> tuple[int, int]:
        """Clip and rate-limit ``tau`` into :attr:`tau_out`; ``(cause, joint)``."""
        code, joint, clipped, rated = self._limit(tau, self.torque_limit, self.rate_step, self.tau_prev, self.tau_out)
        if clipped:
            self.counts["torque_clipped_ticks"] += 1
        if rated:
            self.counts["torque_rate_limited_ticks"] += 1
        return code, joint

    # ------------------------------------------------------------------ trips and the stop
    def trip(self, t: float, seq: int, code: int, detail: str = "") -> Trip:
        """Log a trip (the first one starts the safe stop; later ones are logged too)."""
        trip = Trip(float(t), int(seq), int(code), CAUSES[code], detail)
        self.trips.append(trip)
        if code in UNTRUSTED_STATE:
            self.braking = True
        return trip

    def safe_stop_torque(self, t: float, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, bool]:
        """``(tau, brake)`` of the safe stop at robot time ``t`` [s] for the state ``(q, dq)``:
        damping plus gravity compensation (rate-limited, clipped) until the arm is slow or the
        stop times out, then (or at once for an untrusted state) the brakes."""
        cfg = self.config
        if not self.braking:
            if self._stop_t0 is None:
                self._stop_t0 = t
                M = self.robot.mass_matrix(q, self._data)
                self._stop_D = np.diag(M).copy() / cfg.stop_time_constant
            slow = bool(np.all(np.abs(dq) < cfg.stop_velocity)) and t > self._stop_t0
            if slow or t - self._stop_t0 >= cfg.stop_timeout or not np.all(np.isfinite(dq)):
                self.braking = True
            else:
                tau = self.robot.gravity_torques(q, self._data) - self._stop_D * dq
                code, _ = self.limit_torque(tau)
                if code == OK:
                    return self.tau_out, False
                self.braking = True
        self.tau_out[:] = 0.0
        return self.tau_out, True

    def summary(self) -> dict:
        """Limits in force, counts and the trips (JSON-serialisable)."""
        def lst(a):
            return [None if not np.isfinite(x) else float(x) for x in a]
        return {
            "torque_limit": lst(self.torque_limit), "torque_rate_limit": lst(self.torque_rate_limit),
            "position_limits": [lst(self.qmin), lst(self.qmax)], "velocity_limit": lst(self.vmax),
            "velocity_filter_hz": self.config.velocity_filter_hz,
            "stale_ticks": self.config.stale_ticks, "frozen_ticks": self.config.frozen_ticks,
            "max_consecutive_misses": self.config.max_consecutive_misses, "ack_ticks": self.config.ack_ticks,
            **self.counts, "trips": [tr.as_dict() for tr in self.trips],
        }
