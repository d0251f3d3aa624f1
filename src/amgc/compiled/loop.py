"""The compiled closed loop: ticks of :func:`amgc.sim.closed_loop.simulate` for a native
plant and a controller's compiled tick (:func:`run_ticks`); its Python side (planning,
fallbacks, progress) is :mod:`amgc.sim.fast_loop`.

One loop for every controller and plant: the controller's tick and power-flow kernels and the
plant's step are *arguments* (numba first-class functions, :data:`amgc.compiled.core.TICK`,
``POWER``, ``PLANT``: the compiled kernels' C entry points, called through a pointer), so the
loop neither links nor recompiles them, and it is small: it compiles in about a second, while
the native plant's step, :func:`native_plant_step` (:func:`amgc.compiled.dynamics.rk4`, the
arithmetic of ``rk4_step_kernel``, its first stage shared with the power-flow diagnostic),
compiles on its own, in parallel with the controller's tick on a first run
(:func:`amgc.compiled.cache.compile_elsewhere`). Explicit signatures, compiled on first use,
cached on disk; the package's fingerprint (:mod:`amgc.compiled.cache`) keeps the cache
consistent with the passes they inline.
"""

from __future__ import annotations

import math

import numpy as np
from numba import types

from amgc._validation import MAX_JOINT_EFFORT, MAX_JOINT_STATE
from amgc.compiled.core import (OK, POWER, TICK, FunctionPointer, b1, f8, helper, i8, ivec, kernel, mat, min_, row,
                                ten, vec, view, vin, whole)
from amgc.compiled.dynamics import fd, finite, fk, rk4, rnea, screened3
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
PLANT_BAD_WORK = 7   # tick k: the plant step's work buffer has the wrong size (nothing done)

#: Resume stages of a tick: from its start, after the controller, after the power flows.
START, AFTER_CONTROLLER, AFTER_WRENCH = 0, 1, 2

#: Flags of a plant step (:data:`PLANT`): ``WRENCH``, first the plant's
#: acceleration ``M(q)^-1 (tau - viscous dq - h(q, dq))`` and its joint wrenches at ``(q, dq,
#: ddq)`` into its work buffer (:func:`plant_wrench`); ``STEP``, then advance ``(q, dq)`` by
#: the RK4 (its first stage that acceleration when ``WRENCH``). A plant step returns ``DONE``,
#: ``WRENCH_FALLBACK`` (nothing advanced) or ``PLANT_NOT_PD``.
WRENCH, STEP = 1, 2

_jit = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)
_inl = dict(fastmath=False, error_model="numpy", forceinline=True)

# ----------------------------------------------------------------------------- work arrays
def plant_work_size(n: int) -> int:
    """Floats of :func:`native_plant_step`'s work buffer for ``n`` joints (:func:`_plant_views`):
    the RK4's arrays (kinematics ``68 n + 16``, ``V, A, F`` ``18 n``, ``bias, zdd`` ``2 n``,
    ``Ic`` ``36 n``, ``H, L`` ``2 n^2``, six joint vectors), then the power-flow diagnostic's
    joint wrenches (``6 n``) and joint torques (``n``)."""
    return 2 * n * n + 137 * n + 16


@helper(**_inl)
def _plant_views(W, n):
    """The arrays of :func:`native_plant_step` carved from its work buffer ``W``
    (:func:`plant_work_size`): ``T_local, X, T_world, T_world_tip, V, A, F, bias, zdd, Ic, H, L,
    qs, vs, kq, kv, tt, acc, wrench, wrench_tau``."""
    o4, o6, ow = 16 * n, 52 * n, 68 * n + 16
    ov = ow + 18 * n
    oi = ov + 2 * n
    oh = oi + 36 * n
    oj = oh + 2 * n * n
    ox = oj + 6 * n
    return (view(W, 0, (n, 4, 4)), view(W, o4, (n, 6, 6)), view(W, o6, (n, 4, 4)), view(W, 68 * n, (4, 4)),
            view(W, ow, (n, 6)), view(W, ow + 6 * n, (n, 6)), view(W, ow + 12 * n, (n, 6)),
            view(W, ov, (n,)), view(W, ov + n, (n,)), view(W, oi, (n, 6, 6)),
            view(W, oh, (n, n)), view(W, oh + n * n, (n, n)),
            view(W, oj, (n,)), view(W, oj + n, (n,)), view(W, oj + 2 * n, (n,)), view(W, oj + 3 * n, (n,)),
            view(W, oj + 4 * n, (n,)), view(W, oj + 5 * n, (n,)), view(W, ox, (n, 6)), view(W, ox + 6 * n, (n,)))


@helper(**_inl)
def plant_wrench(W, n):
    """The plant's joint wrenches (n, 6) in the work buffer ``W`` of :func:`native_plant_step`
    (the ``wrench`` of :func:`_plant_views`)."""
    return _plant_views(W, n)[18]


# ----------------------------------------------------------------------------- signatures
#: The signature every compiled plant step shares (:class:`amgc.sim.plants.CompiledPlant`):
#: ``(constants C, work buffer W, q, dq (advanced in place), tau, viscous, dt, substeps, flags)
#: -> status`` (flags :data:`WRENCH`, :data:`STEP`; ``W`` of :func:`plant_work_size` floats).
PLANT = i8(mat, vec, vec, vec, vin, vin, f8, i8, i8)
_STEP = types.FunctionType(TICK)    # a controller's compiled tick (amgc.control.base.CompiledTick)
_POWER = types.FunctionType(POWER)  # its power-flow kernel
_PLANT = types.FunctionType(PLANT)  # the plant's step (amgc.sim.plants.CompiledPlant)
_LOOP = types.UniTuple(i8, 3)(
    _STEP, _POWER, _PLANT, mat, vec, ivec, ivec, b1,  # step, power, plant, P, S, tau_idx, diag_idx, wrench
    i8, i8, i8, i8,                            # k0, k1, stage, steps
    mat, vec, vec, vec, vec, f8, i8, vec,      # Cp, W, q, dq, visc, dt, substeps, clock
    min_, min_, min_,                          # s_q, s_dq, s_ddq
    b1, i8, mat, mat,                          # measure, delay, meas_q, meas_dq
    b1, vec, f8,                               # has_limit, limit, bound
    mat, mat, mat, mat, vec)                   # rec_q, rec_dq, rec_tau, rec_diag, tau_k
_PATH = i8(mat, mat, mat, mat, i8, i8, i8, ten, mat)

#: Flags of :func:`path_passes`: ``RATES``, the rows of ``DQ``, ``DDQ`` (else zero: ``G(q)``);
#: ``SCREEN``, refuse a row beyond the public dynamics' screen (non-finite, or past the magnitude
#: bounds); ``TIP``, write the tip poses.
RATES, SCREEN, TIP = 1, 2, 4

# ----------------------------------------------------------------------------- tick pieces
@helper(**_inl)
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


@helper(**_inl)
def _finite_state(q, dq):
    for j in range(q.shape[0]):
        if not (math.isfinite(q[j]) and math.isfinite(dq[j])):
            return False
    return True


@helper(**_inl)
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


@helper(**_inl)
def _torque(k, stage, S, tau_idx, tau_k, has_limit, limit, q, dq, rec_q, rec_dq, rec_tau):
    """The controller's torque into ``tau_k`` (unless a Python fallback left it there), the
    finiteness check (index of the first non-finite entry, else ``-1``), ``np.clip`` to the
    limits, and the records of the tick. One exit, and every array's last use in the last
    statement (``live``), so numba pairs away the reference counts of the array arguments (an
    early ``return`` kept them: two atomic calls of ~6 ns per array and tick)."""
    n = q.shape[0]
    if stage == START:
        for i in range(n):
            tau_k[i] = S[tau_idx[i]]
    bad = -1
    for i in range(n):
        if not math.isfinite(tau_k[i]):
            bad = i
            break
    if bad < 0:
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
    live = (S.shape[0] + tau_idx.shape[0] + tau_k.shape[0] + limit.shape[0] + q.shape[0] + dq.shape[0] + rec_q.shape[0]
            + rec_dq.shape[0] + rec_tau.shape[0])
    return bad if live >= 0 else bad


def function_pointer(dispatcher):
    """``dispatcher`` (a kernel compiled for its one signature) as the first-class function
    argument ``run_ticks`` takes, its C address looked up once: passed as the dispatcher
    itself, numba looks the address up again on every call (~1 ms per chunk and kernel)."""
    return FunctionPointer(dispatcher.overloads[dispatcher.signatures[0]])


@kernel(POWER, **_jit)
def no_power_flow(S, F):
    """The power-flow argument of controllers without one (never called: ``wrench`` is off)."""
    return 0


@kernel(_PATH, **_jit)
def path_passes(C, Q, DQ, DDQ, flags, k0, k1, T, TAU):
    """Rows ``k0 .. k1 - 1`` of a joint path ``Q`` (N, n): the tip poses ``T[k]`` (if ``flags &
    TIP``) and the inverse dynamics with gravity ``TAU[k] = rnea(Q[k], DQ[k], DDQ[k])`` (zero
    rates unless ``flags & RATES``: ``G(q)``), by the helpers of ``fk_kernel`` and
    ``rnea_kernel`` (the same numbers). The compiled loop's model pass (tip poses and ``G`` of
    the recorded ``q``, in a second thread one chunk behind the loop) and the reference's
    feed-forward torques. Returns ``-1``, or with ``flags & SCREEN`` the first row an input of
    which the public dynamics' screen refuses (rows from it on not written)."""
    n = Q.shape[1]
    T_local, X, T_world = np.zeros((n, 4, 4)), np.zeros((n, 6, 6)), np.zeros((n, 4, 4))
    V, A, F, zero, Tk = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6)), np.zeros(n), np.zeros((4, 4))
    for k in range(k0, k1):
        q = Q[k]
        dq = DQ[k] if flags & RATES != 0 else zero
        ddq = DDQ[k] if flags & RATES != 0 else zero
        if flags & SCREEN != 0 and screened3(True, q, MAX_JOINT_STATE, dq, MAX_JOINT_STATE, ddq,
                                             MAX_JOINT_EFFORT) != OK:
            return k
        fk(C, q, T_local, X, T_world, Tk)
        rnea(C, A0, dq, ddq, T_local, V, A, F, TAU[k])
        if flags & TIP != 0:
            for r in range(4):
                for c in range(4):
                    T[k, r, c] = Tk[r, c]
    return -1


# ----------------------------------------------------------------------------- the plant
@kernel(PLANT, **_jit)
def native_plant_step(C, W, q, dq, tau, visc, dt, substeps, flags):
    """The native plant's step (:data:`PLANT`): with ``flags & WRENCH``, its acceleration ``acc =
    M(q)^-1 (tau - visc dq - h(q, dq))`` (``WRENCH_FALLBACK``, nothing advanced, if ``M(q)`` is
    not numerically positive definite or ``acc`` is not finite: what numpy's solve and the Python
    loop's screen refuse) and its joint wrenches at ``(q, dq, acc)`` (RNEA on its constants
    ``C``; :func:`plant_wrench`); with ``flags & STEP``, the RK4 of ``(q, dq)`` in place,
    ``substeps`` steps of ``dt / substeps`` with ``tau`` held and the damping force ``-visc dq``
    (:func:`amgc.compiled.dynamics.rk4`, the arithmetic of ``rk4_step_kernel``; ``PLANT_NOT_PD``
    when a stage's ``M(q)`` is not positive definite), its first stage ``acc`` when both.
    ``PLANT_BAD_WORK`` (nothing done) unless ``W`` has :func:`plant_work_size` ``(n)`` floats."""
    n = q.shape[0]
    # one exit and every array alive to the last statement (``live``): numba then pairs away the
    # reference counts of the array arguments (12 atomic calls a tick otherwise)
    status = DONE
    if W.shape[0] != 2 * n * n + 137 * n + 16 or dq.shape[0] != n or tau.shape[0] != n or visc.shape[0] != n:
        status = PLANT_BAD_WORK
    else:
        (T_local, X, T_world, T_world_tip, V, A, F, bias, zdd, Ic, H, L, qs, vs, kq, kv, tt, acc, wrench,
         wrench_tau) = _plant_views(W, n)
        have0 = flags & WRENCH != 0
        if have0:
            for i in range(n):
                tt[i] = tau[i] - visc[i] * dq[i]
            if fd(C, q, dq, tt, T_local, X, T_world, T_world_tip, V, A, F, bias, zdd, Ic, H, L, acc, False) \
                    and finite(acc):
                rnea(C, A0, dq, acc, T_local, V, A, wrench, wrench_tau)
            else:
                status = WRENCH_FALLBACK
        if status == DONE and flags & STEP != 0:
            if not rk4(C, q, dq, tau, visc, dt, substeps, T_local, X, T_world, T_world_tip, V, A, F, bias, zdd,
                       Ic, H, L, qs, vs, kq, kv, tt, acc, have0):
                status = PLANT_NOT_PD
    live = C.shape[0] + W.shape[0] + q.shape[0] + dq.shape[0] + tau.shape[0] + visc.shape[0]
    return status if live >= 0 else status


# ----------------------------------------------------------------------------- the loop
@kernel(_LOOP, **_jit)
def run_ticks(step, power, plant, P, S, tau_idx, diag_idx, wrench, k0, k1, stage, steps,
              Cp, W, q, dq, visc, dt, substeps, clock, s_q, s_dq, s_ddq, measure, delay, meas_q, meas_dq,
              has_limit, limit, bound, rec_q, rec_dq, rec_tau, rec_diag, tau_k):
    """Ticks ``k0 .. k1 - 1`` of the controller with kernel ``step`` on its buffers ``P``,
    ``S`` (and ``power`` for its power flows when ``wrench``) on the plant stepped by ``plant``
    with constants ``Cp``, work buffer ``W`` (:func:`plant_work_size`) and state ``q``, ``dq``
    (integrated in place), the
    first tick from ``stage``. Returns ``(status, tick, aux)``; ``(DONE, k1, 0)`` at the end of
    the range."""
    F = plant_wrench(W, q.shape[0])  # (W: checked by the plant step, which runs before F is read)
    for k in range(k0, k1):
        st = stage if k == k0 else START
        if st == START:
            if not _state_ok(q, dq, bound):
                return DIVERGED_STATE, k, 0
            if measure:
                _measure(k, delay, q, dq, rec_q, rec_dq, meas_q, meas_dq)
                cq, cdq = row(meas_q, k), row(meas_dq, k)
            else:
                cq, cdq = whole(q), whole(dq)
            cs = step(P, S, cq, cdq, row(s_q, k), row(s_dq, k), row(s_ddq, k))
            if cs != 0:
                return CTRL_FALLBACK, k, cs
        if st <= AFTER_CONTROLLER:
            j = _torque(k, st, S, tau_idx, tau_k, has_limit, limit, q, dq, rec_q, rec_dq, rec_tau)
            if j >= 0:
                return TAU_NONFINITE, k, j
        flags = WRENCH if wrench and st <= AFTER_CONTROLLER else 0
        if k < steps:
            flags |= STEP
        # the plant's acceleration and joint wrenches at this tick (for the power flows: they
        # leave the plant alone), then its step
        status = plant(Cp, W, q, dq, tau_k, visc, dt, substeps, flags) if flags != 0 else DONE
        if status == WRENCH_FALLBACK:
            return WRENCH_FALLBACK, k, 0
        if flags & WRENCH != 0:
            power(S, F)
        for j in range(diag_idx.shape[0]):
            rec_diag[k, j] = S[diag_idx[j]]
        if status != DONE:
            return status, k, 0
        if flags & STEP != 0:
            clock[0] += dt
            if not _finite_state(q, dq):
                return PLANT_NONFINITE, k, 0
    return DONE, k1, 0
