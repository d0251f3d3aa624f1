"""The per-tick checks of the hardware safety layer (:mod:`amgc.hardware.safety`) as kernels.

Plain-Python functions here, compiled by :func:`kernels` (numba, ``cache=True``; the package's
one fingerprint, :mod:`amgc.compiled.cache`, covers them and the cause codes they return,
which are defined here and re-exported by :mod:`amgc.hardware.safety`). Importing this module
does not import numba: with ``AMGC_DISABLE_JIT=1`` :func:`kernels` returns the functions as
they are. They take what the runner hands them (no declared signature).
"""

from __future__ import annotations

import math

# ---------------------------------------------------------------------------- causes the kernels return
OK = 0
NONFINITE_STATE = 1
JOINT_LIMIT = 2
VELOCITY_LIMIT = 3
FROZEN_SENSOR = 4
NONFINITE_TORQUE = 5


def check_state(q, dq, q_prev, dq_prev, qmin, qmax, vmax, frozen, frozen_ticks):
    """``(cause, joint, frozen)`` for the measured state; updates ``q_prev``/``dq_prev``."""
    n = q.shape[0]
    same = True
    for i in range(n):
        if not (math.isfinite(q[i]) and math.isfinite(dq[i])):
            return NONFINITE_STATE, i, frozen
        if q[i] != q_prev[i] or dq[i] != dq_prev[i]:
            same = False
        q_prev[i] = q[i]
        dq_prev[i] = dq[i]
    for i in range(n):
        if q[i] < qmin[i] or q[i] > qmax[i]:
            return JOINT_LIMIT, i, frozen
        if abs(dq[i]) > vmax[i]:
            return VELOCITY_LIMIT, i, frozen
    frozen = frozen + 1 if same else 0
    if frozen_ticks > 0 and frozen >= frozen_ticks:
        return FROZEN_SENSOR, -1, frozen
    return OK, -1, frozen


def filter_velocity(dq, dq_f, alpha):
    """First-order low pass ``dq_f += alpha (dq - dq_f)`` in place."""
    for i in range(dq.shape[0]):
        dq_f[i] += alpha * (dq[i] - dq_f[i])


def limit_torque(tau, limit, rate_step, tau_prev, out):
    """``(cause, joint, clipped, rate_limited)``: ``out`` = ``tau`` clipped to ``±limit`` and
    to ``tau_prev ± rate_step``; ``tau_prev`` becomes ``out``. Non-finite: nothing written."""
    n = tau.shape[0]
    for i in range(n):
        if not math.isfinite(tau[i]):
            return NONFINITE_TORQUE, i, 0, 0
    clipped = 0
    rated = 0
    for i in range(n):
        x = tau[i]
        if x > limit[i]:
            x = limit[i]
            clipped += 1
        elif x < -limit[i]:
            x = -limit[i]
            clipped += 1
        lo = tau_prev[i] - rate_step[i]
        hi = tau_prev[i] + rate_step[i]
        if x > hi:
            x = hi
            rated += 1
        elif x < lo:
            x = lo
            rated += 1
        out[i] = x
        tau_prev[i] = x
    return OK, -1, clipped, rated


_COMPILED = {}


def kernels():
    """``(check_state, filter_velocity, limit_torque)``: compiled (once per process, from the
    disk cache when there), or the plain functions when the JIT is disabled."""
    from amgc.compiled import jit_disabled_by_environment

    if jit_disabled_by_environment():
        return check_state, filter_velocity, limit_torque
    if not _COMPILED:
        from amgc.compiled import core  # noqa: F401  (drops a stale disk cache first)
        from amgc.compiled.core import KERNEL
        from numba import njit

        _COMPILED["k"] = tuple(njit(**KERNEL)(f) for f in (check_state, filter_velocity, limit_torque))
    return _COMPILED["k"]
