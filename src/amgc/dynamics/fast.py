"""Compiled dynamics of one robot: :class:`FastDynamics` binds the robot-pass kernels of
:mod:`amgc.compiled.dynamics` to a :class:`~amgc.model.robot.Robot`.

The kernels (kinematics, RNEA, CRBA, forward dynamics, RK4) live in the compiled layer
(:mod:`amgc.compiled`, each algorithm once); this module is their Python side: it packs the
robot's constants (:func:`amgc.compiled.layout.pack_constants`), calls the kernels on a
:class:`~amgc.model.robot.RobotData`, and turns a kernel's status into the same exceptions as
the reference path (re-validating the inputs with :func:`amgc._validation.as_array`).

The kernels carry explicit signatures: an argument of another type raises ``TypeError`` at
dispatch instead of compiling a new specialisation, so the dispatcher *is* the cheap type
check and :class:`FastDynamics` converts and validates the inputs only then. They compile
when :mod:`amgc.compiled.dynamics` is first imported (announced on stderr, once per
environment) and are cached on disk; ``amgc.model.robot`` imports this module lazily, on a
robot's first dynamics call.

Disabling: set ``AMGC_DISABLE_JIT=1`` (or numba's own ``NUMBA_DISABLE_JIT=1``) before a robot's
first dynamics call and every :class:`~amgc.model.robot.Robot` method uses the pure-numpy
reference path (with ``AMGC_DISABLE_JIT``, numba is not even imported). :data:`JIT_ENABLED`
is ``False`` under ``NUMBA_DISABLE_JIT``.

Thread safety: the kernels hold the GIL, so the RK4 work buffer a :class:`FastDynamics`
reuses between calls is never used by two threads at once.
"""

from __future__ import annotations

import numpy as np

from amgc._validation import MAX_JOINT_EFFORT, MAX_JOINT_STATE, as_array, positive_scalar, screen_joint_inputs
from amgc.compiled import jit_disabled_by_environment
from amgc.compiled import cache
from amgc.compiled.layout import ROBOT_COLUMNS, pack_constants, pass_flags, robot_data_size, work_size
from amgc.errors import InputError

_kernels = cache.import_kernels("dynamics")  # compiles nothing: each kernel on first use
from amgc.compiled.dynamics import (  # noqa: E402
    BAD_SHAPE,
    JIT_ENABLED,
    NON_FINITE,
    NOT_POSITIVE_DEFINITE,
    OK,
)

__all__ = [
    "BAD_SHAPE", "JIT_ENABLED", "NON_FINITE", "NOT_POSITIVE_DEFINITE", "OK", "ROBOT_COLUMNS",
    "FastDynamics", "jit_disabled_by_environment", "pack_constants", "work_size",
]

#: Column of the armature in the packed constants (tests perturb it).
_IM = ROBOT_COLUMNS.IM

_F64 = np.dtype(np.float64)

#: Workspace attributes each pass writes (checked, in the fallback, before a retry).
_KIN = ("q", "T_local", "X", "T_world", "T_world_tip")
_RNEA = _KIN + ("dq", "ddq", "V", "A", "F", "tau")
_CRBA = _KIN + ("composite", "mass_matrix")
_FD = _RNEA + ("composite", "mass_matrix", "cholesky", "ddq_out")
#: ... and the flat buffer they are views of (what the kernels take).
_ALL = _FD + ("buffer",)


class _Kernel:
    """A kernel of :mod:`amgc.compiled.dynamics` as a lazy attribute: compiled (or loaded from
    the disk cache) by :func:`amgc.compiled.cache.ready` on first access, then stored on the
    instance (a plain attribute from then on)."""

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, obj, objtype=None):
        k = cache.ready(getattr(_kernels, self.name))
        if obj is not None:
            obj.__dict__[self.name] = k
        return k


class FastDynamics:
    """Compiled dynamics of one :class:`~amgc.model.robot.Robot` (derived, not model, state).

    Holds float64 copies of the robot's constants: ``T0`` (n, 4, 4) (the bodies'
    ``T_parent_body_zero``), ``screws`` (n, 6), ``inertias`` (n, 6, 6), ``armature`` (n,),
    ``T_tip`` (4, 4), ``A0 = robot.base_acceleration`` (6,) (for inspection), the same packed
    for the kernels into ``C`` (:func:`pack_constants`; the kernels read only ``C``), and the
    RK4 work buffer ``work``.

    The methods fill a :class:`~amgc.model.robot.RobotData` as the reference path does and
    return arrays held in it. Inputs go to the kernel as they come; only when the kernel
    refuses them (``TypeError`` at dispatch: not a C-contiguous float64 array; or a non-zero
    status: wrong length, non-finite) are they re-validated by
    :func:`~amgc._validation.as_array` in the reference path's order, which raises the same
    :class:`~amgc.errors.InputError` / ``InputTypeError``, then retried.
    """

    fk_kernel = _Kernel()
    rnea_kernel = _Kernel()
    rnea_batch_kernel = _Kernel()
    tip_jacobian_batch_kernel = _Kernel()
    task4_rates_batch_kernel = _Kernel()
    crba_kernel = _Kernel()
    forward_dynamics_kernel = _Kernel()
    rk4_step_kernel = _Kernel()

    def __init__(self, robot) -> None:
        self.dof = n = robot.dof
        self.T0 = np.ascontiguousarray([b.T_parent_body_zero for b in robot.bodies], dtype=float)
        self.screws = np.array(robot.screws, dtype=float)
        self.inertias = np.array(robot.spatial_inertias, dtype=float)
        self.armature = np.array(robot.armature, dtype=float)
        self.T_tip = np.array(robot.T_last_tip, dtype=float)
        self.A0 = np.array(robot.base_acceleration, dtype=float)
        self.C = pack_constants(robot)
        self.work = np.zeros(work_size(n))

    # ---------------------------------------------------------------- validation fallback
    def _inputs(self, *named) -> list[np.ndarray]:
        """Validate ``(name, value)`` pairs in order (raises as the reference path does) and
        return them as C-contiguous float64 arrays."""
        n = self.dof
        return [np.ascontiguousarray(as_array(name, value, (n,))) for name, value in named]

    def _check_data(self, data, names) -> None:
        n = self.dof
        shapes = {
            "q": (n,), "dq": (n,), "ddq": (n,), "T_local": (n, 4, 4), "X": (n, 6, 6),
            "T_world": (n, 4, 4), "T_world_tip": (4, 4), "V": (n, 6), "A": (n, 6), "F": (n, 6),
            "tau": (n,), "mass_matrix": (n, n), "composite": (n, 6, 6), "cholesky": (n, n),
            "ddq_out": (n,), "buffer": (robot_data_size(n),),
        }
        for name in names:
            a = getattr(data, name, None)
            if not (isinstance(a, np.ndarray) and a.dtype == _F64 and a.shape == shapes[name]
                    and a.flags.c_contiguous and a.flags.writeable):
                got = f"{a.dtype} array of shape {a.shape}" if isinstance(a, np.ndarray) else type(a).__name__
                raise InputError(
                    f"data.{name}: expected a writable C-contiguous float64 array of shape"
                    f" {shapes[name]} (a workspace of this {n}-dof robot), got {got}"
                )

    @staticmethod
    def _failed(status: int, what: str) -> Exception:
        if status == NOT_POSITIVE_DEFINITE:
            return np.linalg.LinAlgError(f"{what}: the mass matrix is not numerically positive definite")
        return RuntimeError(f"{what}: compiled kernel returned status {status} on validated input")

    def _on_packed_copy(self, data, written, run):
        """Run ``run(copy)`` on a packed :class:`~amgc.model.robot.RobotData` copy of ``data``
        (whose fields were rebound, so ``data.buffer`` is ``None``) and write the fields the pass
        writes (``written``) back into ``data``'s arrays (checked first)."""
        from amgc.model.robot import RobotData

        self._check_data(data, written)
        packed = RobotData(self.dof)
        for name in _FD:
            a = getattr(data, name, None)
            if isinstance(a, np.ndarray) and a.shape == getattr(packed, name).shape:
                getattr(packed, name)[...] = a
        try:
            return run(packed)
        finally:
            for name in written:
                getattr(data, name)[...] = getattr(packed, name)

    # ---------------------------------------------------------------- passes
    # ``data.buffer`` goes to the kernels as one argument (the fields are its views).
    def kinematics(self, q, data):
        """Fill ``data.q``, ``T_local``, ``X``, ``T_world``, ``T_world_tip``; returns ``data``."""
        W = data.buffer
        if W is None:
            self._on_packed_copy(data, _KIN, lambda packed: self.kinematics(q, packed))
            return data
        try:
            status = self.fk_kernel(self.C, q, W)
        except TypeError:
            status = -1
        if status != OK:
            (q,) = self._inputs(("q", q))
            self._check_data(data, _ALL)
            status = self.fk_kernel(self.C, q, W)
            if status != OK:
                raise self._failed(status, "kinematics")
        return data

    def inverse_dynamics(self, q, dq, ddq, data, gravity: bool = True, bounded: bool = False) -> np.ndarray:
        """RNEA into ``data`` (``q``, ``dq``, ``ddq``, kinematics, ``V``, ``A``, ``F``, ``tau``);
        returns ``data.tau``. ``gravity=False`` uses a zero base acceleration. ``bounded``: the
        magnitude screen of :meth:`Robot.inverse_dynamics <amgc.model.robot.Robot.inverse_dynamics>`
        runs in the kernel; a refused input raises the screen's error naming it."""
        W = data.buffer
        if W is None:
            self._on_packed_copy(data, _RNEA, lambda packed: self.inverse_dynamics(q, dq, ddq, packed, gravity,
                                                                                   bounded))
            return data.tau
        try:
            status = self.rnea_kernel(self.C, pass_flags(gravity, bounded), q, dq, ddq, W)
        except TypeError:
            status = -1
        if status != OK:
            if bounded:
                screen_joint_inputs(self.dof, (("q", q, MAX_JOINT_STATE), ("dq", dq, MAX_JOINT_STATE),
                                               ("ddq", ddq, MAX_JOINT_EFFORT)))
            q, dq, ddq = self._inputs(("q", q), ("dq", dq), ("ddq", ddq))
            self._check_data(data, _ALL)
            status = self.rnea_kernel(self.C, pass_flags(gravity, bounded), q, dq, ddq, W)
            if status != OK:
                raise self._failed(status, "inverse_dynamics")
        return data.tau

    def inverse_dynamics_path(self, q, dq, ddq, bounded: bool = True) -> tuple[np.ndarray, int]:
        """``(tau, k)``: the inverse dynamics (with gravity) of every row of the paths ``q``,
        ``dq``, ``ddq`` (N, n) in one kernel call (:func:`amgc.compiled.dynamics.rnea_batch_kernel`),
        and ``k = -1``, or the first row whose input the kernel refused (non-finite; beyond the
        magnitude screen when ``bounded``), from which on ``tau`` is not filled: the caller
        names the bad input by the per-row call."""
        # writable C-contiguous copies: the kernel then shares the specialisation of the robot
        # passes with the loop's kernels (a first run compiles less)
        q, dq, ddq = (np.array(x, dtype=float, order="C") for x in (q, dq, ddq))
        if q.ndim != 2 or q.shape[1] != self.dof or dq.shape != q.shape or ddq.shape != q.shape:
            raise InputError(f"q, dq, ddq: expected three (N, {self.dof}) arrays, got shapes"
                             f" {q.shape}, {dq.shape}, {ddq.shape}")
        tau = np.empty(q.shape)
        k = self.rnea_batch_kernel(self.C, bool(bounded), q, dq, ddq, tau)
        if k == -2:
            raise self._failed(BAD_SHAPE, "inverse_dynamics_path")
        return tau, int(k)

    def tip_jacobians_path(self, Q, out=None) -> tuple[np.ndarray, np.ndarray]:
        """``(T_tip, J)``: the tip poses (N, 4, 4) and tip body Jacobians (N, 6, n) of every row
        of ``Q`` (N, n) in one kernel call (:func:`amgc.compiled.dynamics.tip_jacobian_batch_kernel`,
        which releases the GIL), into ``out = (T_tip, J)`` if given (C-contiguous float64).
        Raises :class:`~amgc.errors.InputError` naming the first non-finite row."""
        Q = np.require(Q, float, ("C", "W"))  # a copy only if needed
        if Q.ndim != 2 or Q.shape[1] != self.dof:
            raise InputError(f"Q: expected an (N, {self.dof}) array of joint positions, got shape {Q.shape}")
        T_tip, J = (np.empty((Q.shape[0], 4, 4)), np.empty((Q.shape[0], 6, self.dof))) if out is None else out
        k = self.tip_jacobian_batch_kernel(self.C, Q, T_tip, J)
        if k == -2:
            raise self._failed(BAD_SHAPE, "tip_jacobians_path")
        if k >= 0:
            raise InputError(f"Q[{k}]: expected finite joint positions, got {Q[k]}")
        return T_tip, J

    def task4_rates_path(self, J, T_tip, dP, ddP, threshold: float, out=None):
        """``(dQ, ddQ, sigma, k)``: the benchmark 4R's task-space joint rates (N, 4) of tip body
        Jacobians ``J`` (N, 6, 4), tip poses ``T_tip`` (N, 4, 4) and task rates ``dP``, ``ddP``
        (N, 3), in one kernel call (:func:`amgc.compiled.dynamics.task4_rates_batch_kernel`,
        which releases the GIL), into ``out = (dQ, ddQ, sigma)`` if given; ``k = -1``, or the
        first row with ``sigma_min(J_task) < threshold`` (rows from it on not solved).
        ``sigma`` (N,) holds the smallest singular values of the task Jacobians where the
        kernel computed them (always at ``k``), NaN where a shifted Cholesky factorization
        certified them above ``threshold``."""
        J, T_tip, dP, ddP = (np.require(x, float, ("C", "W")) for x in (J, T_tip, dP, ddP))  # copies only if needed
        N = J.shape[0]
        dQ, ddQ, sigma = (np.empty((N, 4)), np.empty((N, 4)), np.empty(N)) if out is None else out
        k = self.task4_rates_batch_kernel(J, T_tip, dP, ddP, dQ, ddQ, sigma, float(threshold))
        if k == -2:
            raise InputError(f"J, T_tip, dP, ddP: expected (N, 6, 4), (N, 4, 4), (N, 3), (N, 3) arrays, got"
                             f" shapes {J.shape}, {T_tip.shape}, {dP.shape}, {ddP.shape}")
        return dQ, ddQ, sigma, int(k)

    def mass_matrix(self, q, data) -> np.ndarray:
        """CRBA into ``data`` (``q``, kinematics, ``composite``); returns ``data.mass_matrix``."""
        W = data.buffer
        if W is None:
            self._on_packed_copy(data, _CRBA, lambda packed: self.mass_matrix(q, packed))
            return data.mass_matrix
        try:
            status = self.crba_kernel(self.C, q, W)
        except TypeError:
            status = -1
        if status != OK:
            (q,) = self._inputs(("q", q))
            self._check_data(data, _ALL)
            status = self.crba_kernel(self.C, q, W)
            if status != OK:
                raise self._failed(status, "mass_matrix")
        return data.mass_matrix

    def forward_dynamics(self, q, dq, tau, data, bounded: bool = False) -> np.ndarray:
        """``ddq = M(q)^{-1} (tau - h(q, dq))`` into ``data.ddq_out`` (returned). ``data`` also
        holds the bias pass (``tau`` = ``h``, ``V``, ``A``, ``F``; ``ddq`` = 0), ``mass_matrix``,
        ``composite`` and the Cholesky factor ``cholesky`` of the mass matrix.

        Should the factorisation fail (``M(q)`` not numerically positive definite, which
        physically consistent inertias exclude), the system is solved by
        ``np.linalg.solve`` like the reference path, and ``data.cholesky`` is not valid.
        ``bounded``: the magnitude screen of ``Robot.forward_dynamics`` runs in the kernel."""
        W = data.buffer
        if W is None:
            self._on_packed_copy(data, _FD, lambda packed: self.forward_dynamics(q, dq, tau, packed, bounded))
            return data.ddq_out
        try:
            status = self.forward_dynamics_kernel(self.C, pass_flags(True, bounded), q, dq, tau, W)
        except TypeError:
            status = -1
        if status == OK:
            return data.ddq_out
        if bounded and status != NOT_POSITIVE_DEFINITE:
            screen_joint_inputs(self.dof, (("tau", tau, MAX_JOINT_EFFORT), ("q", q, MAX_JOINT_STATE),
                                           ("dq", dq, MAX_JOINT_STATE)))
        tau, q, dq = self._inputs(("tau", tau), ("q", q), ("dq", dq))
        if status != NOT_POSITIVE_DEFINITE:
            self._check_data(data, _ALL)
            status = self.forward_dynamics_kernel(self.C, pass_flags(True, bounded), q, dq, tau, W)
        if status == NOT_POSITIVE_DEFINITE:
            data.ddq_out[:] = np.linalg.solve(data.mass_matrix, tau - data.tau)
        elif status != OK:
            raise self._failed(status, "forward_dynamics")
        return data.ddq_out

    def rk4_step(self, q: np.ndarray, dq: np.ndarray, tau, damping, dt: float, substeps: int = 1) -> None:
        """Advance ``q``, ``dq`` in place by ``substeps`` classic RK4 steps of ``dt / substeps``
        [s] with ``tau`` (n,) held and the generalized damping force ``-damping * dq``
        (``damping``: (n,) array, fastest, or a scalar).

        ``q`` and ``dq`` must be writable C-contiguous float64 (n,) arrays. States that become
        non-finite during the steps are not checked (the caller checks, as the plants do).
        """
        if (type(dt) is float and dt > 0.0 and type(substeps) is int and substeps >= 1
                and type(damping) is np.ndarray and type(tau) is np.ndarray):
            try:
                status = self.rk4_step_kernel(self.C, self.work, q, dq, tau, damping, dt, substeps)
            except TypeError:
                status = -1
            if status == OK:
                return
            if status == NOT_POSITIVE_DEFINITE:
                raise self._failed(status, "rk4_step")
        n = self.dof
        for name, a in (("q", q), ("dq", dq)):
            if not (isinstance(a, np.ndarray) and a.dtype == _F64 and a.shape == (n,)
                    and a.flags.c_contiguous and a.flags.writeable):
                got = f"{a.dtype} array of shape {a.shape}" if isinstance(a, np.ndarray) else type(a).__name__
                raise InputError(f"{name}: expected a writable C-contiguous float64 array of shape"
                                 f" ({n},) (it is updated in place), got {got}")
        self._inputs(("q", q), ("dq", dq))  # finiteness
        (tau,) = self._inputs(("tau", tau))
        d = np.asarray(damping, dtype=float) if isinstance(damping, (int, float, np.ndarray)) else damping
        if isinstance(d, np.ndarray) and d.ndim == 0:
            d = np.full(n, float(d))
        (damping,) = self._inputs(("damping", d))
        dt = positive_scalar("dt", dt)
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise InputError(f"substeps: expected a positive integer, got {substeps!r}")
        status = self.rk4_step_kernel(self.C, self.work, q, dq, tau, damping, float(dt), int(substeps))
        if status != OK:
            raise self._failed(status, "rk4_step")
