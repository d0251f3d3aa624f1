"""Modular Geometric Control (paper §3): body and joint modules composed into a controller.

One tick (see docs/ARCHITECTURE.md):
  1. actual pass: ``T_i``, ``V_i`` from the measured ``(q, dq)`` by eqs. ``Ti``, ``Vi``;
  2. desired pass: ``T^d_i``, ``V^d_i``, ``A^d_i`` from ``(q_d, dq_d, ddq_d)`` by ``Ti``,
     ``Vi``, ``Ai`` with gravity as the base acceleration;
  3. each :class:`RigidBodyController`: ``eta_i``, ``V^e_i``, ``V^r_i``, ``A^r_i``;
  4. each :class:`JointController`: ``dtheta^r_i``, ``ddtheta^r_i`` (eq. ``dthetar``);
  5. tip to base: ``F^r_i`` (eq. ``Fri``), each body receiving only its child's ``F^r_{i+1}``;
  6. joint torques ``tau_i = xi_i^T F^r_i + J^r_i`` (eqs. ``tau_i``, ``Jri``).

Two implementations of the tick: :meth:`ModularGeometricController.step` runs the compiled
kernel of :mod:`amgc.compiled.mgc` (the same module laws, one numba function each);
:meth:`~ModularGeometricController.step_reference` is the readable pure-numpy reference
(``RigidBodyController`` / ``JointController`` of :mod:`amgc.control.modules`) it is tested
against (agreement ~1e-13). With the compiled path the controller's numbers live in two packed
buffers (constants ``_P``, per-tick state ``_S``) and every public array (``tau``, ``state.*``,
``diagnostics()``, the gains) is a view of them, written in place by either path.
``AMGC_DISABLE_JIT=1`` (or ``NUMBA_DISABLE_JIT=1``) at construction selects the reference path
(plain arrays; numba is not imported).
"""

from __future__ import annotations

import math

import numpy as np

from amgc._validation import as_array
from amgc.compiled import load
from amgc.control.base import CompiledTick, Controller
from amgc.control.defaults import robot_scaled
from amgc.control.force import TipPort
from amgc.control.gains import Gain, GainSet
from amgc.control.modules import JointController, ModuleRow, ModuleState, RigidBodyController
from amgc.errors import InputError
from amgc.model.robot import Robot

#: The paper's gains (§Results, docs/BENCHMARK.md §4).
PAPER_GAMMA = (30.0, 30.0, 30.0, 20.0, 0.1, 10.0)
PAPER_KV = 2000.0


def _fast_module():
    """:mod:`amgc.compiled.mgc` when the compiled path is enabled, else ``None`` (numba is
    then not imported)."""
    return load("mgc")


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


class ModularGeometricController(TipPort, Controller):
    """MGC: ``Gamma`` (6,) or (n, 6), ``Kv`` scalar, (6, 6) or (n, 6, 6), ``k_a`` scalar or (n,).

    Defaults are the paper's: ``Gamma = diag(30, 30, 30, 20, 0.1, 10)``, ``Kv = 2000 I``,
    ``k_a = 0``. ``Kz`` (configuration-energy weight, diagnostics only) defaults to ``Kv``.
    Set ``plant_wrench_diagnostics=False`` to skip the virtual power flows (saves one plant
    dynamics evaluation per tick).

    Environment port (docs/CONTACT.md): :meth:`set_interaction` with a
    :class:`~amgc.control.force.TipForceTask` connects the tip module's child port to the
    environment (its required wrench ``F^r_{n+1}`` enters eq. ``Fri`` of the tip body; in hybrid
    mode the tip module's normal position feedback is deselected). With a task set, every tick
    runs :meth:`step_reference`; without one (the default) nothing changes.
    """

    name = "mgc"

    #: The declared gains (:mod:`amgc.control.gains`): shapes, constraints, defaults.
    GAINS = GainSet(
        "mgc",
        Gain("Gamma", "body6", "positive", default=PAPER_GAMMA,
             doc="position-error weights of eq. Vr, (6,) or (n, 6) > 0 [1/s]"),
        Gain("Kv_per_inertia", "scalar", "positive", default=None,
             doc="K_v,i = kappa M_i: a uniform velocity bandwidth kappa [1/s] (instead of Kv)"),
        Gain("Kv", "body_matrix6", "spd",
             default=lambda robot, g: PAPER_KV if g["Kv_per_inertia"] is None
             else g["Kv_per_inertia"] * robot.spatial_inertias,
             doc="twist-error damping of eq. Fri, SPD [N m s | N s]"),
        Gain("Kz", "body_matrix6", "psd", default=lambda robot, g: g["Kv"],
             doc="configuration-energy weight (diagnostics only), PSD"),
        Gain("k_a", "joint", "nonnegative", default=0.0, doc="joint velocity gain >= 0 [N m s]"),
        Gain("plant_wrench_diagnostics", "flag", default=True),
    )
    GAINS = robot_scaled(GAINS)  # #11: robot-scaled defaults (control/defaults.py)

    def __init__(
        self,
        robot: Robot,
        Gamma=None,
        Kv=None,
        k_a=None,
        Kz=None,
        *,
        Kv_per_inertia: float | None = None,
        plant_wrench_diagnostics: bool = True,
    ):
        if Kv is not None and Kv_per_inertia is not None:
            raise InputError(f"Kv_per_inertia: give Kv or Kv_per_inertia, not both (got Kv_per_inertia ="
                             f" {Kv_per_inertia!r} and a Kv)")
        g = self.GAINS.resolve(robot, Gamma=Gamma, Kv=Kv, k_a=k_a, Kz=Kz, Kv_per_inertia=Kv_per_inertia,
                               plant_wrench_diagnostics=plant_wrench_diagnostics)
        self._init_gains(robot, g)

    def _init_gains(self, robot: Robot, g: dict) -> None:
        """Build the modules (or the packed buffers) from the resolved gains ``g``."""
        super().__init__(robot)
        n = robot.dof
        plant_wrench_diagnostics = g["plant_wrench_diagnostics"]
        self.Gamma, self.Kv, self.Kz, self.k_a = g["Gamma"], g["Kv"], g["Kz"], g["k_a"]
        self.wants_plant_wrench = plant_wrench_diagnostics
        self._layout = None  # where the packed buffers keep what (compiled path only)
        self._kernel = self._power_kernel = self._tick_call = None
        fast = _fast_module()
        if fast is None:
            self.bodies = [
                RigidBodyController(b, self.Gamma[i], self.Kv[i], self.Kz[i]) for i, b in enumerate(robot.bodies)
            ]
            self.joints = [JointController(j, robot.screws[i], self.k_a[i]) for i, j in enumerate(robot.joints)]
            self._actual = robot.create_data()
            self._desired = robot.create_data()
            self.state = ModuleState(n)
            self._diag = {
                "eta_norm": np.zeros(n),
                "twist_error_norm": np.zeros(n),
                "lyapunov_body": np.zeros(n),
                "lyapunov_joint": np.zeros(n),
                "lyapunov_total": np.zeros(1),
                "dthetar_residual": np.zeros(n),
            }
            if plant_wrench_diagnostics:
                self._diag.update({"power_flow": np.full(n, np.nan), "power_residual": np.full(1, np.nan)})
        else:
            self._P, self._S = fast.pack(robot, self.Gamma, self.Kv, self.Kz, self.k_a)
            self._layout = fast.layout(n)
            self._bind_buffers()
            self._resolve_kernels(fast)

    # ------------------------------------------------------------------ packed buffers
    #: Attributes that are views of the packed buffers or compiled objects: not pickled,
    #: rebuilt by :meth:`_bind_buffers` / :meth:`_resolve_kernels`.
    _DERIVED = ("Gamma", "Kv", "Kz", "k_a", "bodies", "joints", "tau", "_actual", "_desired", "state",
                "_diag", "_kernel", "_power_kernel", "_tick_call")
    _KERNEL = "mgc_step_kernel"

    def _view(self, name: str) -> np.ndarray:
        """The block ``name`` of the state buffer ``_S`` (a C-contiguous view)."""
        o, shape = self._layout["S"][name]
        return self._S[o:o + math.prod(shape)].reshape(shape)

    def _constant(self, name: str) -> np.ndarray:
        """The per-body constants ``name`` (n, ...) of ``_P`` (a read-only view)."""
        c, shape = self._layout["P"][name]
        n = self.robot.dof
        return _read_only(self._P[:n, c:c + math.prod(shape)].reshape((n,) + shape))

    def _bind_buffers(self) -> None:
        """(Re)build every public array as a view of ``_P`` / ``_S`` (and the reference
        modules on those views), so that both paths read and write the same numbers."""
        robot, n = self.robot, self.robot.dof
        self.Gamma, self.Kv, self.Kz, self.k_a = (self._constant(k) for k in ("Gamma", "Kv", "Kz", "k_a"))
        self.bodies = [
            RigidBodyController(b, self.Gamma[i], self.Kv[i], self.Kz[i]) for i, b in enumerate(robot.bodies)
        ]
        self.joints = [JointController(j, robot.screws[i], self.k_a[i]) for i, j in enumerate(robot.joints)]
        self.tau = self._view("tau")
        for attr, pre in (("_actual", "a_"), ("_desired", "d_")):
            data = robot.create_data()
            for field in ("q", "dq", "ddq", "T_local", "X", "T_world", "T_world_tip", "V", "A"):
                setattr(data, field, self._view(pre + field))
            setattr(self, attr, data)
        st = self.state = ModuleState(n)
        for field in ("eta", "eta_dot", "V_e", "V_r", "A_r", "F_r", "residual", "dtheta_r", "ddtheta_r"):
            setattr(st, field, self._view(field))
        st.rows = [ModuleRow(st, i) for i in range(n)]
        names = ["eta_norm", "twist_error_norm", "lyapunov_body", "lyapunov_joint", "lyapunov_total",
                 "dthetar_residual"]
        if self.wants_plant_wrench:
            names += ["power_flow", "power_residual"]
        self._diag = {k: self._view(k) for k in names}

    def _resolve_kernels(self, fast) -> None:
        if fast is None:
            self._kernel = self._power_kernel = self._tick_call = None
            return
        from amgc.compiled.cache import ready

        self._kernel = ready(getattr(fast, self._KERNEL))  # compiled on first use (once)
        self._power_kernel = ready(fast.power_flow_kernel)
        self._bind_fast_path()

    def _bind_fast_path(self) -> None:
        """``_tick_call``: what :meth:`step`'s common path needs, ``(kernel, P, S, tau)``, in one
        attribute (each attribute read of the tick costs ~30 ns, about as much as an array
        argument's dispatch); ``None`` on the reference path and with an environment port."""
        kernel = self._kernel
        common = kernel is not None and self.interaction is None
        self._tick_call = (kernel, self._P, self._S, self.tau) if common else None

    def set_interaction(self, task) -> None:
        super().set_interaction(task)
        self._bind_fast_path()

    def __getstate__(self) -> dict:
        """Pickle the model, gains and packed buffers; views and compiled kernels are rebuilt."""
        state = dict(self.__dict__)
        for k in self._DERIVED if self._layout is not None else ("_kernel", "_power_kernel", "_tick_call"):
            state.pop(k, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._kernel = self._power_kernel = self._tick_call = None
        if self._layout is not None:
            self._bind_buffers()
            self._resolve_kernels(_fast_module())

    # The inertia each body module uses; AMGC overrides this with its estimates.
    def _inertia(self, i: int) -> np.ndarray:
        return self.bodies[i].M_nominal

    def step(self, t, q, dq, q_d, dq_d, ddq_d):
        """Joint torques (n,) for the measured ``q, dq`` and the desired ``q_d, dq_d, ddq_d``:
        the compiled tick (:mod:`amgc.compiled.mgc`), else :meth:`step_reference`.
        Returns ``self.tau`` (overwritten by the next tick)."""
        fast = self._tick_call
        if fast is None:  # the reference path, or the port tick
            return self._checked_step(self._step, t, q, dq, q_d, dq_d, ddq_d)
        # the common path: one kernel call (status 0: done, every torque finite; otherwise
        # Controller._checked_step, which traces a refused tick or a non-finite torque)
        kernel, P, S, tau = fast
        try:
            status = kernel(P, S, q, dq, q_d, dq_d, ddq_d)
        except TypeError:  # not C-contiguous float64 arrays: validate and convert
            status = -1
        if status == 0:
            return tau
        return self._refused(status, t, q, dq, q_d, dq_d, ddq_d)

    def _refused(self, status, t, q, dq, q_d, dq_d, ddq_d):
        """:meth:`step` after the kernel returned ``status`` != 0 (a closure over ``status``
        in :meth:`step` itself would cost the common path a cell, ~60 ns)."""
        return self._checked_step(lambda *args: self._settle(status, *args), t, q, dq, q_d, dq_d, ddq_d)

    def _settle(self, status, t, q, dq, q_d, dq_d, ddq_d):
        """What :meth:`_step` does after the kernel returned ``status``."""
        if status != 0:
            self._kernel_failed(status, q, dq, q_d, dq_d, ddq_d)
        return self.tau

    def _step(self, t, q, dq, q_d, dq_d, ddq_d):
        kernel = self._kernel
        if kernel is None:
            return self.step_reference(t, q, dq, q_d, dq_d, ddq_d)
        if self.interaction is not None:
            return self._step_with_port(t, q, dq, q_d, dq_d, ddq_d)
        try:
            status = kernel(self._P, self._S, q, dq, q_d, dq_d, ddq_d)
        except TypeError:  # not C-contiguous float64 arrays: validate and convert
            status = -1
        return self._settle(status, t, q, dq, q_d, dq_d, ddq_d)

    def compiled_tick(self) -> CompiledTick | None:
        """The compiled tick (:class:`~amgc.control.base.CompiledTick`): the kernel of
        :mod:`amgc.compiled.mgc` on the packed ``P``/``S``, the power-flow kernel of
        :meth:`observe_plant_wrench`, and ``finish`` = what :meth:`step` does after a refused
        tick (validate and retry; AMGC: the reference adaptation). ``None`` on the reference
        path."""
        if self._kernel is None or self.interaction is not None:  # the port tick is not compiled
            return None

        def finish(t, status, q, dq, q_d, dq_d, ddq_d):
            self._kernel_failed(status, q, dq, q_d, dq_d, ddq_d)
            return self.tau

        return CompiledTick(self._kernel, self._P, self._S, self._power_kernel, finish)

    # ------------------------------------------------------------------ environment port
    def _step_with_port(self, t, q, dq, q_d, dq_d, ddq_d):
        """:meth:`step_reference` with the environment port, faster: the compiled MGC tick
        (free space, with this controller's module inertias), then the port's part, which is
        linear in the tip module's rows (:meth:`_apply_port`); agrees with the reference to
        round-off (tested). Any input the kernel refuses goes to :meth:`step_reference`."""
        from amgc.compiled import mgc as fast_mgc
        from amgc.compiled.cache import ready

        try:
            status = ready(fast_mgc.mgc_step_kernel)(self._P, self._S, q, dq, q_d, dq_d, ddq_d)
        except TypeError:
            status = -1
        if status not in (fast_mgc.OK, fast_mgc.TORQUE_NOT_FINITE):
            return self.step_reference(t, q, dq, q_d, dq_d, ddq_d)
        self._apply_port(t, np.asarray(dq, dtype=float))
        self._update_diagnostics(dq)
        self._record_interaction()
        self._after_port_tick()
        return self.tau

    def _after_port_tick(self) -> None:
        """Hook after a port tick (AMGC adapts here)."""

    def _apply_port(self, t: float, dq: np.ndarray) -> None:
        """Turn a free-space tick into the tick with the environment port: the tip module's
        motion selection and its required wrench with the environment as its child
        (eq. ``Fri``), the change of the tip wrench carried to every parent body through the
        ports ``Ad^T_{T_{i,i+1}^{-1}}`` (``F^r`` is linear in the child's), the last joint's
        required velocity (eq. ``dthetar``) and every joint torque (eqs. ``tau_i``, ``Jri``)."""
        robot, act, st, n = self.robot, self._actual, self.state, self.robot.dof
        task, i = self.interaction, n - 1
        T_tip = act.T_world_tip
        P = task.motion_projector(T_tip, robot.tip_adjoint_inverse)
        if P is not None:
            self.bodies[i].select_motion(st.rows[i], P)
        F_env = task.required_wrench(t, T_tip)
        F_old = st.F_r[i].copy()
        self.bodies[i].required_wrench(act.V[i], st.rows[i], robot.tip_adjoint_inverse, F_env, self._inertia(i))
        dF = st.F_r[i] - F_old
        for j in range(n - 2, -1, -1):
            dF = act.X[j + 1].T @ dF
            st.F_r[j] += dF
        Vp, Ap = (np.zeros(6), robot.base_acceleration) if n == 1 else (st.V_r[i - 1], st.A_r[i - 1])
        self.joints[i].required_joint_velocity(st.V_r[i], st.A_r[i], act.X[i], Vp, Ap, dq[i], st.rows[i])
        for j, joint in enumerate(self.joints):
            self.tau[j] = joint.torque(st.rows[j], dq[j])

    def _check_inputs(self, q, dq, q_d, dq_d, ddq_d) -> list[np.ndarray]:
        """The five joint-state inputs as finite (n,) float64 arrays, else :class:`InputError`
        naming the first bad one."""
        n = self.robot.dof
        return [np.ascontiguousarray(as_array(name, value, (n,))) for name, value in
                (("q", q), ("dq", dq), ("q_d", q_d), ("dq_d", dq_d), ("ddq_d", ddq_d))]

    def _kernel_failed(self, status: int, q, dq, q_d, dq_d, ddq_d) -> None:
        """The kernel refused the inputs (dispatch ``TypeError``, wrong length, non-finite) or
        asked for the reference: raise as the reference path does, or retry / finish. A tick
        done with a non-finite torque (``TORQUE_NOT_FINITE``) needs nothing more here: the
        caller traces the torque to its input (``Controller._checked_step``, or the compiled
        loop's torque check)."""
        from amgc.compiled import core as fast_mgc
        from amgc.compiled.mgc import TORQUE_NOT_FINITE

        if status == TORQUE_NOT_FINITE:
            return
        if status in (-1, fast_mgc.NON_FINITE, fast_mgc.BAD_SHAPE):
            args = self._check_inputs(q, dq, q_d, dq_d, ddq_d)
            status = self._kernel(self._P, self._S, *args)
        if status not in (fast_mgc.OK, TORQUE_NOT_FINITE):
            self._kernel_status(status)

    def _kernel_status(self, status: int) -> None:
        raise RuntimeError(f"{self.name}: compiled kernel returned status {status} on validated input")

    def step_reference(self, t, q, dq, q_d, dq_d, ddq_d):
        """:meth:`step` by the pure-numpy module objects (the reference implementation)."""
        q, dq, q_d, dq_d, ddq_d = self._check_inputs(q, dq, q_d, dq_d, ddq_d)
        robot, act, des, st = self.robot, self._actual, self._desired, self.state
        n = robot.dof
        zero = np.zeros(n)
        # 1-2. actual and desired passes through the plant-model recursions (Ti, Vi, Ai).
        robot.forward_pass(q, dq, zero, act, np.zeros(6))
        robot.forward_pass(q_d, dq_d, ddq_d, des, robot.base_acceleration)
        # 3. body modules: required twist and acceleration.
        for i, body in enumerate(self.bodies):
            body.required_motion(act.T_world[i], act.V[i], des.T_world[i], des.V[i], des.A[i], st.rows[i])
        task = self.interaction
        if task is not None:  # the environment port: motion selection at the tip module
            T_tip = act.T_world_tip
            P = task.motion_projector(T_tip, robot.tip_adjoint_inverse)
            if P is not None:
                self.bodies[n - 1].select_motion(st.rows[n - 1], P)
            F_env = task.required_wrench(t, T_tip)  # F^r_{n+1}: the tip module's child port
        # 4. joint modules: required joint velocity from adjacent required twists.
        V_r0, A_r0 = np.zeros(6), robot.base_acceleration
        for i, joint in enumerate(self.joints):
            Vp, Ap = (V_r0, A_r0) if i == 0 else (st.V_r[i - 1], st.A_r[i - 1])
            joint.required_joint_velocity(st.V_r[i], st.A_r[i], act.X[i], Vp, Ap, dq[i], st.rows[i])
        # 5. required wrenches, tip to base: each body hears only its child's F^r.
        for i in range(n - 1, -1, -1):
            child = i + 1 < n
            if not child and task is not None:  # the environment is the tip body's child
                self.bodies[i].required_wrench(act.V[i], st.rows[i], robot.tip_adjoint_inverse, F_env, self._inertia(i))
                continue
            self.bodies[i].required_wrench(
                act.V[i], st.rows[i], act.X[i + 1] if child else None,
                st.F_r[i + 1] if child else None, self._inertia(i))
        # 6. joint torques.
        for i, joint in enumerate(self.joints):
            self.tau[i] = joint.torque(st.rows[i], dq[i])
        self._update_diagnostics(dq)
        if task is not None:
            self._record_interaction()
        return self.tau

    def _update_diagnostics(self, dq: np.ndarray) -> None:
        d, st, act = self._diag, self.state, self._actual
        d["eta_norm"][:] = np.linalg.norm(st.eta, axis=1)
        d["twist_error_norm"][:] = np.linalg.norm(st.V_r - act.V, axis=1)
        for i, (b, j) in enumerate(zip(self.bodies, self.joints)):
            d["lyapunov_body"][i] = b.lyapunov(act.V[i], st.rows[i], self._inertia(i))
            d["lyapunov_joint"][i] = j.lyapunov(st.rows[i], dq[i])
        d["lyapunov_total"][0] = d["lyapunov_body"].sum() + d["lyapunov_joint"].sum()
        d["dthetar_residual"][:] = np.linalg.norm(st.residual, axis=1)

    def observe_plant_wrench(self, F_actual: np.ndarray) -> None:
        """Virtual power flows with the wrenches the plant's joints transmit (n, 6):
        ``p_i = <F^r_i - F_i, V^r_i - V_i>`` (eq. ``eq:vpf``), and the part of the summed
        flows that does not cancel because eq. ``dthetar`` has a residual:
        ``sum_i <F^r_i - F_i, w_i - xi_i dtheta^r_i>``. Compiled when available
        (:func:`amgc.compiled.mgc.power_flow_kernel`), else :meth:`observe_plant_wrench_reference`."""
        kernel = self._power_kernel
        if kernel is not None and "power_flow" in self._diag:
            try:
                if kernel(self._S, F_actual) == 0:
                    return
            except TypeError:
                pass
        self.observe_plant_wrench_reference(F_actual)

    def observe_plant_wrench_reference(self, F_actual: np.ndarray) -> None:
        """:meth:`observe_plant_wrench` in numpy (the reference)."""
        st = self.state
        dF = st.F_r - F_actual
        self._diag["power_flow"][:] = np.einsum("ij,ij->i", dF, st.V_r - self._actual.V)
        self._diag["power_residual"][0] = float(np.einsum("ij,ij->", dF, st.residual))

    def gains(self) -> dict:
        g = {
            "Gamma": self.Gamma.tolist() if not np.all(self.Gamma == self.Gamma[0]) else self.Gamma[0].tolist(),
            "Kv": float(self.Kv[0, 0, 0]) if np.allclose(self.Kv, self.Kv[0, 0, 0] * np.eye(6)) else self.Kv.tolist(),
            "k_a": self.k_a.tolist(),
        }
        if self.interaction is not None:
            g["force"] = self.interaction.gains()
        return g


MGC = ModularGeometricController
