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
3. the controller's compiled tick on its packed buffers, obtained the one documented way,
   :meth:`Controller.compiled_tick() <amgc.control.base.Controller.compiled_tick>`
   (:class:`~amgc.control.base.CompiledTick`: kernel, ``P``, ``S``, power-flow kernel,
   ``finish``);
4. non-finite torque check, saturation, recording of ``q``, ``dq``, ``tau``;
5. MGC/AMGC's virtual power flows (``observe_plant_wrench``): the plant's acceleration (the
   first RK4 stage of the step below, which is the same evaluation: ``M(q)^-1 (tau - d dq -
   h(q, dq))``) and the plant's joint wrenches by the RNEA on the *plant's* constants, then
   ``power_flow_kernel``;
6. the controller's diagnostics (read from its buffer at offsets computed once by
   :func:`plan`, since the controller's ``diagnostics()`` arrays are views of it);
7. the plant's RK4 (:func:`amgc.compiled.dynamics.rk4`, the arithmetic of the native plant's
   own step) and its checks; the plant is driven through
   :meth:`NativePlant.compiled_plant() <amgc.sim.plants.NativePlant.compiled_plant>`.

The controller model's tip poses and ``G(q)`` of the recorded ``q`` (what ``simulate``
computes after the Python loop, by ``rnea_kernel``) are computed by
:func:`amgc.compiled.loop.path_passes`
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
controller without a compiled tick (``compiled_tick()`` is ``None``: the JIT is off, or no
kernel), or whose class changes the law below the class that defines ``compiled_tick``
(:func:`amgc.control.base.compiled_tick_applies`), or that overrides ``diagnostics()``.

The loop itself, :func:`amgc.compiled.loop.run_ticks`, is in the compiled layer; this module is
its Python side: planning, chunks, fallbacks, progress, the tip/gravity worker thread.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from amgc.compiled import jit_disabled_by_environment
from amgc.compiled.cache import compile_elsewhere, import_kernels, ready

import_kernels("loop")  # compiles nothing: run_ticks / native_plant_step / path_passes on first use
from amgc.compiled.core import JIT_ENABLED  # noqa: E402
from amgc.compiled.loop import (  # noqa: E402
    AFTER_CONTROLLER,
    AFTER_WRENCH,
    CHUNK,
    CTRL_FALLBACK,
    DIVERGED_STATE,
    DONE,
    PLANT_BAD_WORK,
    PLANT_NONFINITE,
    PLANT_NOT_PD,
    START,
    TAU_NONFINITE,
    TIP,
    WRENCH_FALLBACK,
    function_pointer,
    native_plant_step,
    no_power_flow,
    path_passes,
    plant_work_size,
    run_ticks,
)

__all__ = ["CHUNK", "PLANT_COVERS", "CompiledRun", "compile_ahead", "plan"]

#: The compiled loop's kernels handed to a second process on a first run, while this one compiles
#: the controller's tick (~9-10 s for MGC's on the project's 2-core machine) and then the loop
#: itself (``run_ticks``, ~2.7 s): the native plant's step (~9 s: the forward dynamics and RK4),
#: then the path passes, which share the plant's robot helpers (compiled after it, ~2 s; alone,
#: ~4 s): the model's tip poses and gravity along the run, and the reference's feed-forward
#: torques. This split balances the two processes (docs/PERFORMANCE.md, "First run").
LOOP_KERNELS = ("loop.native_plant_step", "loop.path_passes")


def compile_ahead() -> list[str]:
    """Before building a controller for a run on the native plant (``amgc simulate``): hand
    the compiled loop to a second process (:func:`amgc.compiled.cache.compile_elsewhere`) if
    it is not cached, so that it compiles while this process compiles the controller's tick
    (both on a first run); :func:`plan` then waits for it. Returns the kernels handed over
    (``[]``: cached already, or no second process)."""
    return compile_elsewhere(LOOP_KERNELS) if _jit_available() else []

#: A plant class that defines one of these below the one defining ``compiled_plant`` steps
#: differently from the compiled RK4 (:func:`amgc.compiled.binding_covers`).
PLANT_COVERS = ("step", "_advance", "acceleration", "_ddq")


def _jit_available() -> bool:
    return JIT_ENABLED and not jit_disabled_by_environment()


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


class CompiledRun:
    """One run of the compiled loop, set up by :func:`plan` with the arrays ``simulate``
    allocated; :meth:`run` fills them and returns ``(status, message, k_end)`` as the Python
    loop leaves them. ``T_tip`` and ``gravity_torque`` (N, 4, 4), (N, n) are filled along."""

    def __init__(self, **kw):
        self.__dict__.update(kw)

    # ---------------------------------------------------------------- the run
    def run(self, bar, progress_callback, diag_rec: dict, alongside=None) -> tuple[str, str, int]:
        """The compiled loop over the run; ``alongside``: a job (no arguments) for the worker
        thread before the path passes (``None``, or no worker on one core: not run)."""
        k_end = 0
        self._posted, self._jobs = 0, []
        self._pool = ThreadPoolExecutor(max_workers=1) if (os.cpu_count() or 1) > 1 else None
        if alongside is not None and self._pool is not None:
            self._jobs.append(self._pool.submit(alongside))
        try:
            status, message, k_end = self._run(bar, progress_callback)
            self._post(k_end)
        finally:
            self.plant.set_time(float(self.clock[0]))
            if self._pool is not None:
                self._pool.shutdown(wait=True)
        for job in self._jobs:
            job.result()
        self._export_diagnostics(diag_rec, k_end)
        self.rec_diag = None  # the diagnostics' views keep the flat recording
        return status, message, k_end

    def _post(self, upto: int) -> None:
        """Tip poses and ``G(q)`` of the recorded ticks ``posted .. upto - 1``: in the worker
        thread (both compiled functions release the GIL) or here."""
        k0, self._posted = self._posted, max(upto, self._posted)
        if upto <= k0:
            return
        args = (self.Cc, self.rec_q, self.rec_q, self.rec_q, TIP, k0, upto, self.T_tip, self.gravity_torque)
        if self._pool is None:
            path_passes(*args)
        else:
            self._jobs.append(self._pool.submit(path_passes, *args))

    def _run(self, bar, progress_callback) -> tuple[str, str, int]:
        from amgc.errors import DivergenceError, InputError

        N, steps = self.N, self.steps
        k, stage = 0, START
        self._bar_done = self._cb_done = 0
        while True:
            k1 = min((k // CHUNK + 1) * CHUNK, N)
            status, kk, aux = run_ticks(*self._args(k, k1, stage))
            self._post(k1 if status == DONE else kk)  # rows final from here on
            self._progress(bar, progress_callback, min(k1, steps) if status == DONE else kk)
            if status == DONE:
                if k1 >= N:
                    return "ok", "", N
                k, stage = k1, START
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
                k, stage = kk, AFTER_CONTROLLER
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
                k, stage = kk, AFTER_WRENCH
                continue
            dt, kind = self.dt, self.plant.kind
            if status == PLANT_BAD_WORK:  # pragma: no cover -- plan sizes the buffer
                raise RuntimeError("compiled loop: the plant step refused its work buffer")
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
        return (self.step, self.power, self.plant_step, self.P, self.S, self.tau_idx, self.diag_idx, self.wrench,
                k0, k1, stage, self.steps,
                self.Cp, self.W, self.cplant.q, self.cplant.dq, self.visc, self.dt, self.substeps, self.clock,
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
        kernel returned ``status`` (what the Python loop would have run): the tick's
        ``finish`` (:class:`~amgc.control.base.CompiledTick`)."""
        return self.tick.finish(self.times[k], status, *self._controller_inputs(k))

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
        the Python loop's (N, ...) arrays): a view of its columns of the flat recording (the
        same values; copying them out cost ~8 ms of S1's 60 s run, and the views keep no more
        memory alive than the copies would)."""
        if k_end == 0:  # the Python loop records a diagnostic's name with its first value
            return
        for name, (a, b, shape) in self.diag_slices.items():
            diag_rec[name] = self.rec_diag[:k_end, a:b].reshape((k_end,) + shape)


def plan(controller, plant, *, times, samples, steps: int, dt: float, velocity_bound, limit, measurement,
         meas_q, meas_dq, rec_q, rec_dq, rec_tau, wants_wrench: bool, plant_data):
    """``(CompiledRun, "")`` for this run, or ``(None, reason)`` when the compiled loop does
    not cover it (then the Python loop runs). ``simulate`` calls it after ``controller.reset()``
    with the arrays it allocated (the run fills ``rec_q``, ``rec_dq``, ``rec_tau`` and, through
    :meth:`CompiledRun.run`, the diagnostics)."""
    from amgc.compiled import binding_covers
    from amgc.control.base import Controller, compiled_tick_applies

    def no(reason):
        return None, reason

    if not _jit_available():
        return no("the JIT is disabled (AMGC_DISABLE_JIT or NUMBA_DISABLE_JIT)")
    binder = getattr(plant, "compiled_plant", None)
    if binder is None or not binding_covers(plant, "compiled_plant", PLANT_COVERS):
        return no(f"the plant ({type(plant).__name__}) has no compiled step (not a NativePlant)")
    cplant = binder()
    if cplant is None:
        return no("the plant's step is not compiled (JIT disabled or Coulomb friction: numpy RK4)")
    robot = controller.robot
    fd_model = robot.compiled_dynamics()
    if fd_model is None:
        return no("no compiled dynamics for the controller's robot")
    if type(controller).diagnostics is not Controller.diagnostics:
        return no("the controller overrides diagnostics()")
    real = (int, float, np.integer, np.floating)
    if isinstance(velocity_bound, bool) or not isinstance(velocity_bound, real):
        return no("velocity_bound is not a real number")
    tick = controller.compiled_tick()
    if tick is None:
        return no("the controller has no compiled tick (it runs its reference (numpy) step)")
    if not compiled_tick_applies(controller):
        return no(f"{type(controller).__name__} changes the law below its compiled tick")
    # compiled here in this order, while a second process compiles LOOP_KERNELS (compile_ahead) ...
    step, power, P, S = ready(tick.step), tick.power, tick.P, tick.S
    ready(no_power_flow)
    if power is not None:
        ready(power)
    ready(run_ticks)
    # ... and waited for (or compiled here, if not handed over)
    plant_step = ready(cplant.step if cplant.step is not None else native_plant_step)
    ready(path_passes)  # the tip poses and G(q) along the run, and simulate's tau_ff
    if not (P.dtype == np.float64 and P.ndim == 2 and P.flags.c_contiguous and P.flags.writeable
            and S.dtype == np.float64 and S.ndim == 1 and S.flags.c_contiguous and S.flags.writeable):
        return no("the controller's buffers are not C-contiguous float64 arrays")
    if wants_wrench:
        if power is None or "power_flow" not in controller.diagnostics():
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
    for a in (cplant.q, cplant.dq):
        if not (a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable and a.shape == (n,)):
            return no("the plant's state arrays are not writable C-contiguous float64")
    N = steps + 1
    Cp, Cc = cplant.C, fd_model.C
    measure = measurement is not None
    run = CompiledRun(
        tick=tick, step=function_pointer(step),
        power=function_pointer(power if power is not None else no_power_flow), P=P, S=S,
        plant_step=function_pointer(plant_step), W=np.zeros(plant_work_size(n)),
        controller=controller, plant=plant, cplant=cplant, robot=robot,
        tau_idx=tau_idx, diag_idx=diag_idx, diag_slices=slices, wrench=bool(wants_wrench),
        N=N, steps=int(steps), times=times, dt=float(dt), substeps=cplant.substeps,
        Cp=Cp, Cc=Cc,
        visc=cplant.viscous,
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
