"""The compiled closed loop: ticks of :func:`amgc.sim.closed_loop.simulate` for a native
plant and a controller's compiled tick, in one numba function (:func:`run_ticks`); its Python
side (planning, fallbacks, progress) is :mod:`amgc.sim.fast_loop`.

One loop for every controller: the controller's tick and power-flow kernels are *arguments*
(numba first-class functions, :data:`amgc.compiled.core.TICK` / ``POWER``: the compiled
kernels' C entry points, called through a pointer), so the loop neither links nor recompiles
them. The plant's step is :func:`amgc.compiled.dynamics.rk4` (the arithmetic of
``rk4_step_kernel``), its first stage shared with the power-flow diagnostic. Explicit
signatures, compiled when this module is first imported, cached on disk; the package's
fingerprint (:mod:`amgc.compiled.cache`) keeps the cache consistent with the passes it inlines.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, types
from numba.core.types.function_type import CompileResultWAP

from amgc.compiled.core import POWER, TICK, b1, f8, i8, ivec, kernel, mat, min_, ten, vec
from amgc.compiled.dynamics import fd, finite, fk, rk4, rnea
from amgc.compiled.layout import A0

#: Ticks per call of the compiled loop (a multiple of 500: ``progress_callback``'s period).
CHUNK = 2000

# ----------------------------------------------------------------------------- status codes
DONE = 0             # the chunk ran to its end
DIVERGED_STATE = 1   # tick k: non-finite state or |dq| > velocity_bound (nothing done)
CTRL_FALLBACK = 2    # tick k: the controller kernel returned aux != OK (measured state ready)
TAU_NONFINITE = 3    # tick k: torque aux is non-finite (nothing recorded)
WRENCH_FALLBACK = 4  # tick k: power-flow acceleration failed (M(q) not pos. def.) or non-finite
PLANT_NOT_PD = 5     # tick k: the plant's RK4 met a non positive definite M(q)
PLANT_NONFINITE = 6  # tick k: the plant's state after the RK4 is non-finite

#: Resume stages of a tick: from its start, after the controller, after the power flows.
START, AFTER_CONTROLLER, AFTER_WRENCH = 0, 1, 2

_jit = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)
_inl = dict(fastmath=False, error_model="numpy", forceinline=True)

# ----------------------------------------------------------------------------- signatures
_STEP = types.FunctionType(TICK)   # a controller's compiled tick (amgc.control.base.CompiledTick)
_POWER = types.FunctionType(POWER)  # its power-flow kernel
_LOOP = types.UniTuple(i8, 3)(
    _STEP, _POWER, mat, vec, ivec, ivec, b1,   # step, power, P, S, tau_idx, diag_idx, wrench
    i8, i8, i8, i8,                            # k0, k1, stage, steps
    mat, vec, vec, vec, f8, i8, vec,           # Cp, q, dq, visc, dt, substeps, clock
    min_, min_, min_,                          # s_q, s_dq, s_ddq
    b1, i8, mat, mat,                          # measure, delay, meas_q, meas_dq
    b1, vec, f8,                               # has_limit, limit, bound
    mat, mat, mat, mat, vec)                   # rec_q, rec_dq, rec_tau, rec_diag, tau_k
_TIP = i8(mat, mat, i8, i8, ten, mat)

# ----------------------------------------------------------------------------- work arrays
#: The plant's RK4 workspace (``rk4_step_kernel``'s carving of its work buffer, as arrays).
_PlantWork = namedtuple("_PlantWork",
                        "T_local X T_world T_world_tip V A F bias zdd Ic H L qs vs kq kv tt acc tau")
#: The controller model's tip pose and gravity pass.
_ModelWork = namedtuple("_ModelWork", "T_local X T_world T_world_tip V A F zero")


@njit(**_inl)
def _plant_work(n):
    return _PlantWork(np.zeros((n, 4, 4)), np.zeros((n, 6, 6)), np.zeros((n, 4, 4)), np.zeros((4, 4)),
                      np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6)), np.zeros(n), np.zeros(n),
                      np.zeros((n, 6, 6)), np.zeros((n, n)), np.zeros((n, n)), np.zeros(n), np.zeros(n),
                      np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))


@njit(**_inl)
def _model_work(n):
    return _ModelWork(np.zeros((n, 4, 4)), np.zeros((n, 6, 6)), np.zeros((n, 4, 4)), np.zeros((4, 4)),
                      np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6)), np.zeros(n))


# ----------------------------------------------------------------------------- tick pieces
@njit(**_inl)
def _state_ok(q, dq, bound):
    """The Python loop's screen: finite ``q``, ``dq`` and ``max |dq| <= bound`` (not ``>``)."""
    n = q.shape[0]
    for j in range(n):
        if not (math.isfinite(q[j]) and math.isfinite(dq[j])):
            return False
    for j in range(n):
        if abs(dq[j]) > bound:
            return False
    return True


@njit(**_inl)
def _finite_state(q, dq):
    for j in range(q.shape[0]):
        if not (math.isfinite(q[j]) and math.isfinite(dq[j])):
            return False
    return True


@njit(**_inl)
def _measure(k, delay, q, dq, rec_q, rec_dq, meas_q, meas_dq):
    """The measured state of tick ``k``, in place in ``meas_q[k]``, ``meas_dq[k]`` (the Python
    loop's ``q_c += q if j == k else rec_q[j]``, ``j = max(k - delay, 0)``)."""
    j = k - delay if k > delay else 0
    for i in range(q.shape[0]):
        if j == k:
            meas_q[k, i] += q[i]
            meas_dq[k, i] += dq[i]
        else:
            meas_q[k, i] += rec_q[j, i]
            meas_dq[k, i] += rec_dq[j, i]


@njit(**_inl)
def _torque(k, stage, S, tau_idx, tau_k, has_limit, limit, q, dq, rec_q, rec_dq, rec_tau):
    """The controller's torque into ``tau_k`` (unless a Python fallback left it there), the
    finiteness check (index of the first non-finite entry, else ``-1``), ``np.clip`` to the
    limits, and the records of the tick."""
    n = q.shape[0]
    if stage == START:
        for i in range(n):
            tau_k[i] = S[tau_idx[i]]
    for i in range(n):
        if not math.isfinite(tau_k[i]):
            return i
    if has_limit:
        for i in range(n):
            x = tau_k[i]
            lo = -limit[i]
            if x < lo:
                x = lo
            if x > limit[i]:
                x = limit[i]
            tau_k[i] = x
    for i in range(n):
        rec_q[k, i] = q[i]
        rec_dq[k, i] = dq[i]
        rec_tau[k, i] = tau_k[i]
    return -1


@njit(**_inl)
def _stage0(Cp, q, dq, tau, visc, w):
    """The first RK4 stage ``w.acc = M(q)^-1 (tau - visc dq - h(q, dq))`` on the plant's
    constants (also the plant acceleration of the power-flow diagnostic); ``False`` when
    ``M(q)`` is not numerically positive definite."""
    for i in range(q.shape[0]):
        w.tt[i] = tau[i] - visc[i] * dq[i]
    return fd(Cp, q, dq, w.tt, w.T_local, w.X, w.T_world, w.T_world_tip, w.V, w.A, w.F, w.bias, w.zdd,
               w.Ic, w.H, w.L, w.acc, False)


@njit(**_inl)
def _finish_tick(k, steps, S, diag_idx, rec_diag, q, dq, tau_k, Cp, visc, dt, substeps, clock, w, have0):
    """The rest of a tick: the controller's diagnostics, then the plant's step and its checks
    (a status)."""
    for j in range(diag_idx.shape[0]):
        rec_diag[k, j] = S[diag_idx[j]]
    if k < steps:
        if not rk4(Cp, q, dq, tau_k, visc, dt, substeps, w.T_local, w.X, w.T_world, w.T_world_tip, w.V,
                   w.A, w.F, w.bias, w.zdd, w.Ic, w.H, w.L, w.qs, w.vs, w.kq, w.kv, w.tt, w.acc, have0):
            return PLANT_NOT_PD
        clock[0] += dt
        if not _finite_state(q, dq):
            return PLANT_NONFINITE
    return DONE


def function_pointer(dispatcher):
    """``dispatcher`` (a kernel compiled for its one signature) as the first-class function
    argument ``run_ticks`` takes, its C address looked up once: passed as the dispatcher
    itself, numba looks the address up again on every call (~1 ms per chunk and kernel)."""
    return CompileResultWAP(dispatcher.overloads[dispatcher.signatures[0]])


@kernel(POWER, **_jit)
def no_power_flow(S, F):
    """The power-flow argument of controllers without one (never called: ``wrench`` is off)."""
    return 0


@kernel(_TIP, **_jit)
def tip_and_gravity(Cc, rec_q, k0, k1, rec_T, rec_G):
    """The controller model's tip poses and ``G(q)`` of the recorded ``q`` of ticks ``k0 ..
    k1 - 1`` (``rnea_kernel(Cc, True, q, 0, 0)``: what ``simulate`` computes after its Python loop).
    Runs in a second thread, one chunk behind the loop. Returns 0."""
    g = _model_work(rec_q.shape[1])
    for k in range(k0, k1):
        fk(Cc, rec_q[k], g.T_local, g.X, g.T_world, rec_T[k])
        rnea(Cc, A0, g.zero, g.zero, g.T_local, g.V, g.A, g.F, rec_G[k])
    return 0


# ----------------------------------------------------------------------------- the loop
@kernel(_LOOP, **_jit)
def run_ticks(step, power, P, S, tau_idx, diag_idx, wrench, k0, k1, stage, steps,
          Cp, q, dq, visc, dt, substeps, clock, s_q, s_dq, s_ddq, measure, delay, meas_q, meas_dq,
          has_limit, limit, bound, rec_q, rec_dq, rec_tau, rec_diag, tau_k):
    """Ticks ``k0 .. k1 - 1`` of the controller with kernel ``step`` on its buffers ``P``,
    ``S`` (and ``power`` for its power flows when ``wrench``) on the native plant with
    constants ``Cp`` and state ``q``, ``dq`` (integrated in place), the first tick from
    ``stage``. Returns ``(status, tick, aux)``; ``(DONE, k1, 0)`` at the end of the range."""
    n = q.shape[0]
    w = _plant_work(n)
    for k in range(k0, k1):
        st = stage if k == k0 else START
        if st == START:
            if not _state_ok(q, dq, bound):
                return DIVERGED_STATE, k, 0
            if measure:
                _measure(k, delay, q, dq, rec_q, rec_dq, meas_q, meas_dq)
                cq, cdq = meas_q[k], meas_dq[k]
            else:
                cq, cdq = q, dq
            cs = step(P, S, cq, cdq, s_q[k], s_dq[k], s_ddq[k])
            if cs != 0:
                return CTRL_FALLBACK, k, cs
        if st <= AFTER_CONTROLLER:
            j = _torque(k, st, S, tau_idx, tau_k, has_limit, limit, q, dq, rec_q, rec_dq, rec_tau)
            if j >= 0:
                return TAU_NONFINITE, k, j
        have0 = False
        if wrench and st <= AFTER_CONTROLLER:
            # the plant's acceleration, also the first stage of its RK4 step below
            have0 = _stage0(Cp, q, dq, tau_k, visc, w)
            if not (have0 and finite(w.acc)):  # numpy's solve, or the error Python raises
                return WRENCH_FALLBACK, k, 0
            # the plant's joint wrenches at (q, dq, ddq) (rnea_kernel on its kinematics above)
            rnea(Cp, A0, dq, w.acc, w.T_local, w.V, w.A, w.F, w.tau)
            power(S, w.F)
        status = _finish_tick(k, steps, S, diag_idx, rec_diag, q, dq, tau_k, Cp, visc, dt, substeps, clock, w,
                              have0)
        if status != DONE:
            return status, k, 0
    return DONE, k1, 0
