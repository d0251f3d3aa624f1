"""Compiled closed loop: all the ticks of :func:`amgc.sim.closed_loop.simulate` in one numba
function, for a :class:`~amgc.sim.plants.NativePlant` (viscous damping only) and a controller
with a compiled step.

:func:`amgc.sim.closed_loop.simulate` dispatches here (``compiled=None``, the default, or
``True``) when :func:`plan` accepts the run; otherwise its Python loop runs. The compiled
tick does what the Python tick does, in the same order and with the same compiled kernels,
so the results are the same numbers (bitwise, up to the sign of zeros; the tests compare
every field with ``np.array_equal``):

1. screen the plant state (non-finite, ``|dq| > velocity_bound``);
2. the measured state (noise drawn up front, delay) if a
   :class:`~amgc.sim.measurement.Measurement` is given;
3. the controller's compiled step on its packed buffers: :mod:`amgc.control.fast_mgc`
   (``mgc_step_kernel``, ``amgc_step_kernel``) or :mod:`amgc.control.fast_benchmarks`
   (``ctc_kernel``, ``vdc_kernel``, ``gic_kernel``, ``adaptive_kernel``);
4. non-finite torque check, saturation, recording of ``q``, ``dq``, ``tau``;
5. MGC/AMGC's virtual power flows (``observe_plant_wrench``): the plant's acceleration (the
   first RK4 stage of the step below, which is the same evaluation: ``M(q)^-1 (tau - d dq -
   h(q, dq))``) and the plant's joint wrenches by the RNEA on the *plant's* constants, then
   ``power_flow_kernel``;
6. the controller's diagnostics (read from its buffer at offsets computed once by
   :func:`plan`, since the controller's ``diagnostics()`` arrays are views of it);
7. the plant's RK4 (:func:`amgc.dynamics.fast.rk4_step_kernel`'s arithmetic, stage by stage)
   and its checks.

The controller model's tip poses and ``G(q)`` of the recorded ``q`` (what ``simulate``
computes after the Python loop, by ``rnea_kernel``) are computed by :func:`_tip_and_gravity`
in a second thread, one chunk behind the loop (both release the GIL).

Anything the compiled tick does not do itself goes back to Python for that tick, which then
resumes the compiled loop: a tick the controller kernel refuses (AMGC's ``ADAPT_FALLBACK``, a
benchmark kernel's refusal: the controller's own Python fallback runs, with the same
exception handling and divergence messages as the Python loop), a plant mass matrix that is
not numerically positive definite (or a non-finite acceleration) in the power-flow evaluation
(the Python code then raises what the Python loop raises). The loop runs in chunks of
:data:`CHUNK` ticks; between chunks the progress bar and ``progress_callback`` get the calls
the Python loop would have made during them (the same calls, in bursts).

Not covered (the Python loop runs): other plants, Coulomb friction (the numpy RK4), a
controller on its numpy reference path or of another class than the package's seven, a
controller that overrides ``diagnostics()``.

Compilation: one loop, :func:`_loop`, for every controller: the controller's step and power
flow kernels are *arguments* (numba first-class functions: the compiled kernels' C entry
points, called through a pointer), so the loop neither links nor recompiles them and is never
stale with respect to them. It has an explicit signature, is compiled when this module is
first imported (~6 s of CPU once) and cached on disk (``cache=True``; ~0.1 s to load). The
numba cache is keyed on this file only, while the loop inlines the passes of
:mod:`amgc.dynamics.fast`: a fingerprint of that file is compiled in (returned by a call on an
empty tick range) and checked on first use; a stale loop is recompiled and re-cached.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
from collections import namedtuple
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from numba import njit, types

from amgc.dynamics import fast as _fast
from amgc.dynamics.fast import _A0, _fd, _finite, _fk, _rnea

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

# resume stages of a tick
_START, _AFTER_CONTROLLER, _AFTER_WRENCH = 0, 1, 2

_jit = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)
_inl = dict(fastmath=False, error_model="numpy", forceinline=True)

# ----------------------------------------------------------------------------- signatures
_f8, _i8, _b1 = types.float64, types.int64, types.boolean
_v = types.Array(_f8, 1, "C")
_m = types.Array(_f8, 2, "C")
_t = types.Array(_f8, 3, "C")
_vin = types.Array(_f8, 1, "C", readonly=True)
_min = types.Array(_f8, 2, "C", readonly=True)
_iv = types.Array(_i8, 1, "C")
#: A controller kernel ``(P, S, q, dq, q_d, dq_d, ddq_d) -> status`` (fast_mgc's and
#: fast_benchmarks' share it) and a power-flow kernel ``(S, F) -> status``.
_STEP = types.FunctionType(_i8(_m, _v, _vin, _vin, _vin, _vin, _vin))
_POWER = types.FunctionType(_i8(_v, _min))
_LOOP = types.UniTuple(_i8, 3)(
    _STEP, _POWER, _m, _v, _iv, _iv, _b1,    # step, power, P, S, tau_idx, diag_idx, wrench
    _i8, _i8, _i8, _i8,                      # k0, k1, stage, steps
    _m, _v, _v, _v, _f8, _i8, _v,            # Cp, q, dq, visc, dt, substeps, clock
    _min, _min, _min,                        # s_q, s_dq, s_ddq
    _b1, _i8, _m, _m,                        # measure, delay, meas_q, meas_dq
    _b1, _v, _f8,                            # has_limit, limit, bound
    _m, _m, _m, _m, _v)                      # rec_q, rec_dq, rec_tau, rec_diag, tau_k
_TIP = _i8(_m, _m, _i8, _i8, _t, _m)

# ----------------------------------------------------------------------------- freshness
#: Fingerprint of the source the loops inline (:mod:`amgc.dynamics.fast`).
_FP_DYNAMICS = int(hashlib.sha256((Path(_fast.__file__)).read_bytes()).hexdigest()[:15], 16)
_ready: dict[str, bool] = {}


def _recompile(dispatcher) -> None:
    """``Dispatcher.recompile()`` for the declared signatures (``args -> return``), under which
    numba keys their cache entries (``recompile()`` passes the argument types only), as
    :func:`amgc.control.fast_mgc._recompile` does."""
    try:
        sigs = [cres.signature for cres in dispatcher.overloads.values()]
        can_compile = dispatcher._can_compile
        dispatcher._make_finalizer()()
        dispatcher._reset_overloads()
        dispatcher._cache.flush()
    except AttributeError:  # numba internals changed: the public method
        dispatcher.recompile()
        return
    dispatcher._can_compile = True
    try:
        for sig in sigs:
            dispatcher.compile(sig)
    finally:
        dispatcher._can_compile = can_compile


def _fresh(name: str, dispatcher, call) -> None:
    """Once per process and function: ``call()`` runs it on an empty tick range, which returns
    the fingerprint compiled into it; if that is not :data:`_FP_DYNAMICS` (``fast.py`` changed
    since it was cached), recompile it."""
    if _ready.get(name):
        return
    if call() != _FP_DYNAMICS:
        _recompile(dispatcher)
    _ready[name] = True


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
    if stage == _START:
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
    return _fd(Cp, q, dq, w.tt, w.T_local, w.X, w.T_world, w.T_world_tip, w.V, w.A, w.F, w.bias, w.zdd,
               w.Ic, w.H, w.L, w.acc)


@njit(**_inl)
def _rk4(Cp, q, dq, tau, visc, dt, substeps, w, have_stage0):
    """:func:`amgc.dynamics.fast.rk4_step_kernel` on ``(q, dq)`` in place (the same stage
    arithmetic), its very first stage taken from ``w.acc`` when ``have_stage0``. ``False``
    when a stage's ``M(q)`` is not positive definite (``q``, ``dq`` then hold the state after
    the previous substep, as the kernel leaves them)."""
    n = q.shape[0]
    qs, vs, kq, kv, acc, tt = w.qs, w.vs, w.kq, w.kv, w.acc, w.tt
    h = dt / substeps
    for sub in range(substeps):
        for stage in range(4):
            if not (have_stage0 and sub == 0 and stage == 0):
                qx = q if stage == 0 else qs
                vx = dq if stage == 0 else vs
                for k in range(n):
                    tt[k] = tau[k] - visc[k] * vx[k]
                if not _fd(Cp, qx, vx, tt, w.T_local, w.X, w.T_world, w.T_world_tip, w.V, w.A, w.F,
                           w.bias, w.zdd, w.Ic, w.H, w.L, acc):
                    return False
            if stage == 0:
                for k in range(n):
                    kq[k] = dq[k]
                    kv[k] = acc[k]
                    qs[k] = 0.5 * h * dq[k] + q[k]
                    vs[k] = 0.5 * h * acc[k] + dq[k]
            elif stage < 3:
                c = 0.5 * h if stage == 1 else h
                for k in range(n):
                    kq[k] += 2.0 * vs[k]
                    kv[k] += 2.0 * acc[k]
                    qs[k] = c * vs[k] + q[k]
                    vs[k] = c * acc[k] + dq[k]
            else:
                for k in range(n):
                    kq[k] += vs[k]
                    kv[k] += acc[k]
                    q[k] += (h / 6.0) * kq[k]
                    dq[k] += (h / 6.0) * kv[k]
    return True


@njit(**_inl)
def _finish_tick(k, steps, S, diag_idx, rec_diag, q, dq, tau_k, Cp, visc, dt, substeps, clock, w, have0):
    """The rest of a tick: the controller's diagnostics, then the plant's step and its checks
    (a status)."""
    for j in range(diag_idx.shape[0]):
        rec_diag[k, j] = S[diag_idx[j]]
    if k < steps:
        if not _rk4(Cp, q, dq, tau_k, visc, dt, substeps, w, have0):
            return PLANT_NOT_PD
        clock[0] += dt
        if not _finite_state(q, dq):
            return PLANT_NONFINITE
    return DONE


@njit(_i8(_v, _min), **_jit)
def _no_power_flow(S, F):
    """The power-flow argument of controllers without one (never called: ``wrench`` is off)."""
    return 0


@njit(_TIP, **_jit)
def _tip_and_gravity(Cc, rec_q, k0, k1, rec_T, rec_G):
    """The controller model's tip poses and ``G(q)`` of the recorded ``q`` of ticks ``k0 ..
    k1 - 1`` (``rnea_kernel(Cc, True, q, 0, 0)``: ``simulate``'s ``_tip_poses_and_gravity``).
    Runs in a second thread, one chunk behind the loop. Returns :data:`_FP_DYNAMICS` as
    compiled."""
    g = _model_work(rec_q.shape[1])
    for k in range(k0, k1):
        _fk(Cc, rec_q[k], g.T_local, g.X, g.T_world, rec_T[k])
        _rnea(Cc, _A0, g.zero, g.zero, g.T_local, g.V, g.A, g.F, rec_G[k])
    return _FP_DYNAMICS


# ----------------------------------------------------------------------------- the loop
@njit(_LOOP, **_jit)
def _loop(step, power, P, S, tau_idx, diag_idx, wrench, k0, k1, stage, steps,
          Cp, q, dq, visc, dt, substeps, clock, s_q, s_dq, s_ddq, measure, delay, meas_q, meas_dq,
          has_limit, limit, bound, rec_q, rec_dq, rec_tau, rec_diag, tau_k):
    """Ticks ``k0 .. k1 - 1`` of the controller with kernel ``step`` on its buffers ``P``,
    ``S`` (and ``power`` for its power flows when ``wrench``) on the native plant with
    constants ``Cp`` and state ``q``, ``dq`` (integrated in place), the first tick from
    ``stage``. Returns ``(status, tick, aux)``; ``(DONE, k1, _FP_DYNAMICS as compiled)`` at
    the end of the range."""
    n = q.shape[0]
    w = _plant_work(n)
    for k in range(k0, k1):
        st = stage if k == k0 else _START
        if st == _START:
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
        if st <= _AFTER_CONTROLLER:
            j = _torque(k, st, S, tau_idx, tau_k, has_limit, limit, q, dq, rec_q, rec_dq, rec_tau)
            if j >= 0:
                return TAU_NONFINITE, k, j
        have0 = False
        if wrench and st <= _AFTER_CONTROLLER:
            # the plant's acceleration, also the first stage of its RK4 step below
            have0 = _stage0(Cp, q, dq, tau_k, visc, w)
            if not (have0 and _finite(w.acc)):  # numpy's solve, or the error Python raises
                return WRENCH_FALLBACK, k, 0
            # the plant's joint wrenches at (q, dq, ddq) (rnea_kernel on its kinematics above)
            _rnea(Cp, _A0, dq, w.acc, w.T_local, w.V, w.A, w.F, w.tau)
            power(S, w.F)
        status = _finish_tick(k, steps, S, diag_idx, rec_diag, q, dq, tau_k, Cp, visc, dt, substeps, clock, w,
                              have0)
        if status != DONE:
            return status, k, 0
    return DONE, k1, _FP_DYNAMICS


# ============================================================================= Python side
_MGC_KERNELS = ("mgc_step_kernel", "amgc_step_kernel")
#: The controller classes the loop runs, ``(module, name) -> kernel module``.
_KNOWN = {
    ("amgc.control.mgc", "ModularGeometricController"): "mgc",
    ("amgc.control.amgc", "AdaptiveModularGeometricController"): "mgc",
    ("amgc.control.computed_torque", "ComputedTorque"): "bench",
    ("amgc.control.vdc", "VirtualDecompositionController"): "bench",
    ("amgc.control.gic", "GeometricImpedanceController"): "bench",
    ("amgc.control.adaptive_baselines", "SlotineLiController"): "bench",
    ("amgc.control.adaptive_baselines", "NaturalAdaptiveController"): "bench",
}
_BENCH_KERNELS = ("ctc_kernel", "vdc_kernel", "gic_kernel", "adaptive_kernel")


def _jit_available() -> bool:
    return _fast.JIT_ENABLED and not _fast.jit_disabled_by_environment()


def _indices(buffer: np.ndarray, view) -> np.ndarray | None:
    """Flat indices (row-major over ``view``'s shape) of ``view``'s elements in the 1-D
    C-contiguous float64 ``buffer``, or ``None`` if ``view`` is not a float64 view of it."""
    if not (isinstance(view, np.ndarray) and view.dtype == np.float64 and buffer.ndim == 1
            and buffer.flags.c_contiguous and buffer.dtype == np.float64):
        return None
    start = view.__array_interface__["data"][0] - buffer.__array_interface__["data"][0]
    if start < 0 or start % 8 or any(s % 8 for s in view.strides):
        return None
    base = np.arange(buffer.size, dtype=np.int64)
    offset = start // 8
    if view.size == 0:
        return np.zeros(0, dtype=np.int64)
    last = offset + sum((d - 1) * (s // 8) for d, s in zip(view.shape, view.strides))
    first = offset + sum((d - 1) * (s // 8) for d, s in zip(view.shape, view.strides) if s < 0)
    if first < 0 or last >= buffer.size or not np.shares_memory(view, buffer):
        return None
    idx = np.lib.stride_tricks.as_strided(base[offset:], shape=view.shape, strides=view.strides)
    return np.ascontiguousarray(idx).reshape(-1)


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.flags.writeable:
        a = a.view()
        a.flags.writeable = False
    return a


def _controller_family(controller):
    """``((family, step kernel, power kernel, P, S), "")`` of a controller whose compiled step
    the loop can call, else ``(None, reason)``. Exactly the package's classes (a subclass may
    change the step); looked up without importing the other controllers' modules."""
    cls = type(controller)
    known = _KNOWN.get((cls.__module__, cls.__qualname__))
    module = sys.modules.get(cls.__module__)
    if known is None or getattr(module, cls.__qualname__, None) is not cls:
        return None, f"no compiled loop for {cls.__name__} (only the package's compiled controllers)"
    if known == "mgc":
        kernel = controller.__dict__.get("_kernel")
        name = getattr(kernel, "__name__", None)
        if kernel is None or name not in _MGC_KERNELS or controller.__dict__.get("_layout") is None:
            return None, "the controller runs its reference (numpy) step"
        from amgc.control import fast_mgc

        if getattr(fast_mgc, name) is not kernel:
            return None, "the controller's kernel is not amgc.control.fast_mgc's"
        return ("mgc", kernel, fast_mgc.power_flow_kernel, controller._P, controller._S), ""
    if known == "bench":
        fast = controller.__dict__.get("_fast")
        kernel = getattr(fast, "kernel", None)
        name = getattr(kernel, "__name__", None)
        if fast is None or name not in _BENCH_KERNELS:
            return None, "the controller runs its reference (numpy) step"
        from amgc.control import fast_benchmarks

        if getattr(fast_benchmarks, name) is not kernel:
            return None, "the controller's kernel is not amgc.control.fast_benchmarks'"
        return ("bench", kernel, _no_power_flow, fast.K, fast.W), ""
    return None, f"no compiled loop for {cls.__name__} (only the package's compiled controllers)"


class CompiledRun:
    """One run of the compiled loop, set up by :func:`plan` with the arrays ``simulate``
    allocated; :meth:`run` fills them and returns ``(status, message, k_end)`` as the Python
    loop leaves them. ``T_tip`` and ``gravity_torque`` (N, 4, 4), (N, n) are filled along."""

    def __init__(self, **kw):
        self.__dict__.update(kw)

    # ---------------------------------------------------------------- the run
    def run(self, bar, progress_callback, diag_rec: dict) -> tuple[str, str, int]:
        k_end = 0
        self._posted, self._jobs = 0, []
        self._pool = ThreadPoolExecutor(max_workers=1) if (os.cpu_count() or 1) > 1 else None
        try:
            status, message, k_end = self._run(bar, progress_callback)
            self._post(k_end)
        finally:
            self.plant._time = float(self.clock[0])
            if self._pool is not None:
                self._pool.shutdown(wait=True)
        for job in self._jobs:
            job.result()
        self._export_diagnostics(diag_rec, k_end)
        self.rec_diag = None  # the flat recording is copied out
        return status, message, k_end

    def _post(self, upto: int) -> None:
        """Tip poses and ``G(q)`` of the recorded ticks ``posted .. upto - 1``: in the worker
        thread (both compiled functions release the GIL) or here."""
        k0, self._posted = self._posted, max(upto, self._posted)
        if upto <= k0:
            return
        args = (self.Cc, self.rec_q, k0, upto, self.T_tip, self.gravity_torque)
        if self._pool is None:
            _tip_and_gravity(*args)
        else:
            self._jobs.append(self._pool.submit(_tip_and_gravity, *args))

    def _run(self, bar, progress_callback) -> tuple[str, str, int]:
        from amgc.errors import DivergenceError, InputError

        N, steps = self.N, self.steps
        _fresh("loop", _loop, lambda: _loop(*self._args(0, 0, _START))[2])
        _fresh("tip", _tip_and_gravity,
               lambda: _tip_and_gravity(self.Cc, self.rec_q, 0, 0, self.T_tip, self.gravity_torque))
        k, stage = 0, _START
        self._bar_done = self._cb_done = 0
        while True:
            k1 = min((k // CHUNK + 1) * CHUNK, N)
            status, kk, aux = _loop(*self._args(k, k1, stage))
            self._post(k1 if status == DONE else kk)  # rows final from here on
            self._progress(bar, progress_callback, min(k1, steps) if status == DONE else kk)
            if status == DONE:
                if k1 >= N:
                    return "ok", "", N
                k, stage = k1, _START
                continue
            t = self.times[kk]
            if status == DIVERGED_STATE:
                return "diverged", (f"simulation diverged at t = {t:.4f} s: "
                                    f"{self._state_problem(self.plant.q, self.plant.dq)}"), kk
            if status == CTRL_FALLBACK:
                try:
                    tau = self._controller_fallback(kk, aux)
                except (InputError, DivergenceError, FloatingPointError, np.linalg.LinAlgError) as exc:
                    return "diverged", (f"simulation diverged at t = {t:.4f} s: controller "
                                        f"{self.controller.name!r} failed: {exc}"), kk
                self.tau_k[:] = tau
                k, stage = kk, _AFTER_CONTROLLER
                continue
            if status == TAU_NONFINITE:
                j = int(aux)
                try:  # the input that caused it, named as controller.step names it (#14)
                    self.controller._screen_inputs(*self._controller_inputs(kk))
                except InputError as exc:
                    return "diverged", (f"simulation diverged at t = {t:.4f} s: controller "
                                        f"{self.controller.name!r} failed: {exc}"), kk
                return "diverged", (f"simulation diverged at t = {t:.4f} s: controller "
                                    f"{self.controller.name!r} returned tau[{j}] = {self.tau_k[j]}"
                                    f" (joint {self.robot.joints[j].name!r})"), kk
            if status == WRENCH_FALLBACK:
                from amgc.sim.closed_loop import plant_wrench_failure

                plant = self.plant
                why = plant_wrench_failure(self.controller, plant, self.plant_data, plant.q, plant.dq,
                                           self.tau_k.copy())
                if why:  # a blown-up state: the run ends as diverged, as in the Python loop (#14)
                    return "diverged", f"simulation diverged at t = {t:.4f} s: {why}", kk
                k, stage = kk, _AFTER_WRENCH
                continue
            dt, kind = self.dt, self.plant.kind
            if status == PLANT_NOT_PD:
                exc = (f"{kind} plant: non-finite state in an RK4 stage after t = {self.clock[0]:.6g} s"
                       " (rk4_step: the mass matrix is not numerically positive definite)")
            elif status == PLANT_NONFINITE:
                exc = f"{kind} plant: non-finite state at t = {self.clock[0]:.6g} s"
            else:  # pragma: no cover
                raise RuntimeError(f"compiled loop: unknown status {status}")
            return "diverged", f"simulation diverged at t = {t + dt:.4f} s: {exc}", kk + 1

    def _args(self, k0, k1, stage):
        """The loop's arguments for ticks ``k0 .. k1 - 1`` from ``stage`` (the plant's own
        state arrays are integrated in place)."""
        return (self.step, self.power, self.P, self.S, self.tau_idx, self.diag_idx, self.wrench,
                k0, k1, stage, self.steps,
                self.Cp, self.plant._q, self.plant._dq, self.visc, self.dt, self.substeps, self.clock,
                self.s_q, self.s_dq, self.s_ddq, self.measure, self.delay, self.meas_q, self.meas_dq,
                self.has_limit, self.limit, self.bound, self.rec_q, self.rec_dq, self.rec_tau, self.rec_diag,
                self.tau_k)

    def _controller_inputs(self, k: int) -> tuple:
        """Tick ``k``'s controller inputs ``(q, dq, q_d, dq_d, ddq_d)`` (measured state)."""
        if self.measure:
            q_c, dq_c = self.meas_q[k], self.meas_dq[k]
        else:
            q_c, dq_c = self.plant.q, self.plant.dq
        return (q_c, dq_c, self.s_q[k], self.s_dq[k], self.s_ddq[k])

    def _controller_fallback(self, k: int, status: int):
        """Tick ``k``'s controller step the way ``controller.step`` finishes it after its
        kernel returned ``status`` (what the Python loop would have run)."""
        c = self.controller
        args = self._controller_inputs(k)
        if self.family == "mgc":
            c._kernel_failed(status, *args)
            return c.tau
        return c._fast.reference(self.times[k], *args)

    def _progress(self, bar, callback, completed: int) -> None:
        """The bar's ``update(100)`` and ``callback(k + 1, steps)`` calls the Python loop makes
        after the plant steps of ticks ``0 .. completed - 1``."""
        done = (completed // 100) * 100
        if done > self._bar_done:
            bar.update(done - self._bar_done)
            self._bar_done = done
        if callback is not None:
            for m in range(self._cb_done + 500, (completed // 500) * 500 + 1, 500):
                callback(m, self.steps)
                self._cb_done = m

    def _state_problem(self, q, dq) -> str:
        from amgc.sim.closed_loop import _state_problem

        return _state_problem(q, dq, self.velocity_bound, self.robot)

    def _export_diagnostics(self, diag_rec: dict, k_end: int) -> None:
        """Each diagnostic's recording of ticks ``0 .. k_end - 1`` (what ``simulate`` keeps of
        the Python loop's (N, ...) arrays): a copy of its columns of the flat recording."""
        if k_end == 0:  # the Python loop records a diagnostic's name with its first value
            return
        for name, (a, b, shape) in self.diag_slices.items():
            diag_rec[name] = np.ascontiguousarray(self.rec_diag[:k_end, a:b]).reshape((k_end,) + shape)


def plan(controller, plant, *, times, samples, steps: int, dt: float, velocity_bound, limit, measurement,
         meas_q, meas_dq, rec_q, rec_dq, rec_tau, wants_wrench: bool, plant_data):
    """``(CompiledRun, "")`` for this run, or ``(None, reason)`` when the compiled loop does
    not cover it (then the Python loop runs). ``simulate`` calls it after ``controller.reset()``
    with the arrays it allocated (the run fills ``rec_q``, ``rec_dq``, ``rec_tau`` and, through
    :meth:`CompiledRun.run`, the diagnostics)."""
    from amgc.control.base import Controller
    from amgc.sim.plants import NativePlant

    def no(reason):
        return None, reason

    if not _jit_available():
        return no("the JIT is disabled (AMGC_DISABLE_JIT or NUMBA_DISABLE_JIT)")
    if type(plant) is not NativePlant:
        return no(f"the plant is {type(plant).__name__}, not a NativePlant")
    if np.any(plant.friction_coulomb > 0.0):
        return no("the plant has Coulomb friction (numpy RK4)")
    robot = controller.robot
    fd_plant, fd_model = plant.robot._fast(), robot._fast()
    if fd_plant is None or fd_model is None:
        return no("no compiled dynamics for the robots")
    if type(controller).diagnostics is not Controller.diagnostics:
        return no("the controller overrides diagnostics()")
    real = (int, float, np.integer, np.floating)
    if isinstance(velocity_bound, bool) or not isinstance(velocity_bound, real):
        return no("velocity_bound is not a real number")
    found, reason = _controller_family(controller)
    if found is None:
        return no(reason)
    family, step, power, P, S = found
    if not (P.dtype == np.float64 and P.ndim == 2 and P.flags.c_contiguous and P.flags.writeable
            and S.dtype == np.float64 and S.ndim == 1 and S.flags.c_contiguous and S.flags.writeable):
        return no("the controller's buffers are not C-contiguous float64 arrays")
    if wants_wrench:
        if family != "mgc" or "power_flow" not in controller._diag or controller._power_kernel is None:
            return no("plant-wrench diagnostics of this controller are not compiled")
    n = robot.dof
    tau_idx = _indices(S, controller.tau)
    if tau_idx is None or tau_idx.shape != (n,):
        return no("the controller's tau is not a view of its compiled buffer")
    diag = controller.diagnostics()
    parts, slices, col = [], {}, 0
    for name, value in diag.items():
        idx = _indices(S, value)
        if idx is None:
            return no(f"diagnostic {name!r} is not a view of the controller's compiled buffer")
        parts.append(idx)
        slices[name] = (col, col + idx.size, tuple(np.shape(value)))
        col += idx.size
    diag_idx = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    q_arr, dq_arr = plant._q, plant._dq
    for a in (q_arr, dq_arr):
        if not (a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable and a.shape == (n,)):
            return no("the plant's state arrays are not writable C-contiguous float64")
    N = steps + 1
    Cp, Cc = fd_plant.C, fd_model.C
    measure = measurement is not None
    run = CompiledRun(
        family=family, step=step, power=power, P=P, S=S, controller=controller, plant=plant, robot=robot,
        tau_idx=tau_idx, diag_idx=diag_idx, diag_slices=slices, wrench=bool(wants_wrench),
        N=N, steps=int(steps), times=times, dt=float(dt), substeps=int(plant.substeps),
        Cp=Cp, Cc=Cc,
        visc=np.ascontiguousarray(plant.damping + plant.friction_viscous, dtype=np.float64),
        clock=np.array([float(plant.time)]),
        s_q=_read_only(samples.q), s_dq=_read_only(samples.dq), s_ddq=_read_only(samples.ddq),
        measure=measure, delay=int(measurement.delay_ticks) if measure else 0,
        meas_q=meas_q if measure else np.zeros((1, n)), meas_dq=meas_dq if measure else np.zeros((1, n)),
        has_limit=limit is not None,
        limit=np.ascontiguousarray(limit, dtype=np.float64) if limit is not None else np.zeros(n),
        bound=float(velocity_bound), velocity_bound=velocity_bound,
        rec_q=rec_q, rec_dq=rec_dq, rec_tau=rec_tau,
        rec_diag=np.empty((N, col)),  # every row the run keeps is written
        T_tip=np.empty((N, 4, 4)), gravity_torque=np.empty((N, n)), tau_k=np.zeros(n),
        plant_data=plant_data if plant_data is not None else plant.robot.create_data(),
    )
    for a in (run.meas_q, run.meas_dq):
        if not (a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable):
            return no("the measurement noise arrays are not writable C-contiguous float64")
    return run, ""
