"""Adaptive baselines beside AMGC (docs/BENCHMARK.md §6), on the same per-link regressor.

Both are the joint-space adaptive controller of Slotine and Li, written with the recursive
Newton-Euler structure of Niemeyer and Slotine so that it uses the same per-link regressor
``Y_i`` as AMGC; they differ only in how the 10 parameters of each link move:

- :class:`SlotineLiController` (``"slotine-li"``): the Euclidean gradient
  ``dphi_hat_i/dt = (1/gamma) Y_i^T s_i`` (Slotine & Li, "On the adaptive control of robot
  manipulators", IJRR 6(3) 1987). Nothing keeps ``phi_hat`` physically consistent.
- :class:`NaturalAdaptiveController` (``"lee-natural"``): the natural-gradient law of Lee, Kwon
  and Park ("A natural adaptive control law for robot manipulators", IROS 2018):
  ``dL_hat_i/dt = (1/gamma) L_hat_i Lcal_i L_hat_i`` with ``tr(L Lcal_i) = s_i^T Y_i phi(L)``
  (the affine-invariant metric's gradient), integrated with the exponential map on P(4).

Control law (joint space, regressor per link):
  ``dq_r = dq_d + Lambda (q_d - q)``, ``ddq_r = ddq_d + Lambda (dq_d - dq)``;
  ``V^r_i = X_i V^r_{i-1} + xi_i dq_r_i``,
  ``A^r_i = X_i A^r_{i-1} - [xi_i dq_i, X_i V^r_{i-1}] + xi_i ddq_r_i`` (``A^r_0 = (0, -g)``);
  ``F_i = Y_i phi_hat_i + K_v (V^r_i - V_i) + X_{i+1}^T F_{i+1}``,
  ``tau_i = xi_i^T F_i + I_m ddq_r_i``, with
  ``Y_i phi = M A^r_i + C_i(V_i) V^r_i`` and the skew-symmetric ``C(V) = M ad_V - ad_V^T M``
  (so ``Y_i = Y(V_i, V^r_i, A^r_i + [V_i, V^r_i])`` in the Euler-Poincare regressor), and
  ``s_i = V^r_i - V_i = J_i (dq_r - dq)``.

Optional ``bound=c``: after every update the estimate is projected onto the same set
``B_c(L0) = {L0/c <= L <= c L0}`` as AMGC's bounded law (docs/ADAPTATION.md): the log-det
Bregman projection for Lee-Kwon-Park, a Euclidean one for Slotine-Li (these bounded variants
run the reference path).

Two paths: ``step`` runs :func:`amgc.compiled.benchmarks.adaptive_kernel` (the law, the
diagnostics and the update as compiled stages, one call per tick); ``step_reference`` is the
pure-numpy reference, used when ``AMGC_DISABLE_JIT=1``, by subclasses with another
``_update``, and for any tick the kernel refuses (bad input, or an update the reference
refuses: it raises the reference's errors). Both agree to ~1e-13 over many ticks, the
Bregman diagnostic to ``eps cond(L_hat)`` (tests/control/test_fast_benchmarks.py). ``tau``, ``V_r``,
``A_r``, ``F``, the estimates ``L_hat``, the gains ``Lambda``, ``Kv``, ``L0``, ``L_true`` and
the diagnostics are views into the compiled path's buffers, current after every tick
whichever path ran; ``gamma``, ``sigma``, ``dt`` are properties copied into them.
"""

from __future__ import annotations

import numpy as np

from amgc.control.amgc import adaptation_direction
from amgc.control.anti_windup import SaturationGate
from amgc.control.base import CompiledStep, Controller, ScalarGain, TrueDiagnosticsPeriod
from amgc.control.defaults import robot_scaled
from amgc.control.gains import Gain, GainSet, scalar_validator
from amgc.dynamics.recursions import twist_recursion
from amgc.lie import inertia_bounds as ib
from amgc.lie import pseudo_inertia as p4
from amgc.lie.se3 import bracket
from amgc.model.robot import Robot


class _JointSpaceAdaptive(SaturationGate, TrueDiagnosticsPeriod, CompiledStep, Controller):
    """Shared Slotine-Li structure; subclasses define the parameter update.

    While saturated (#11, :mod:`amgc.control.anti_windup`): with effort limits known
    (:meth:`set_effort_limits`), ``saturation_adaptation="gate"`` (default) keeps ``L_hat`` on
    every tick whose commanded torque exceeds a limit. The compiled kernel gates itself (the
    limits are among its constants), so the compiled closed loop runs it too."""

    #: Default adaptation gain; the Euclidean law needs a very different scale (see subclasses).
    DEFAULT_GAMMA = 1e4

    #: The declared gains (:mod:`amgc.control.gains`); ``gamma``'s default is the subclass's
    #: ``DEFAULT_GAMMA``.
    GAINS = GainSet(
        "slotine-li",
        Gain("Lambda", "joint", "positive", default=5.0, doc="joint error bandwidth [1/s]"),
        Gain("Kv", "matrix6", "spd", default=2000.0, doc="twist-error damping [N m s | N s]"),
        Gain("gamma", "scalar", "positive", default=None, doc="adaptation gain (> 0)"),
        Gain("sigma", "scalar", "nonnegative", default=0.0, doc="leakage toward L0 [1/s]"),
        Gain("dt", "scalar", "positive", default=1e-3, doc="period of the discrete update [s]"),
        Gain("plant_wrench_diagnostics", "flag", default=False),
        # #12: optional projection onto B_c(L0) (docs/ADAPTATION.md); None: the published law
        Gain("bound", "object", default=None,
             parse=lambda name, v, robot: None if v is None else ib.bound_factor(name, v),
             doc="bound factor c > 1 of the projection onto {L0/c <= L <= c L0} (default: none)"),
    )
    GAINS = robot_scaled(GAINS)  # #11: robot-scaled defaults (control/defaults.py)

    def __init__(self, robot: Robot, *, Lambda=None, Kv=None, gamma=None, sigma=None, dt=None,
                 bound: float | None = None, plant_wrench_diagnostics: bool = False,
                 saturation_adaptation: str = "gate"):
        g = self.GAINS.resolve(robot, Lambda=Lambda, Kv=Kv, gamma=gamma, sigma=sigma, dt=dt, bound=bound,
                               plant_wrench_diagnostics=plant_wrench_diagnostics)
        super().__init__(robot)
        n = robot.dof
        self.Lambda, self.Kv = g["Lambda"], g["Kv"]
        self.gamma = self.DEFAULT_GAMMA if g["gamma"] is None else g["gamma"]
        self.sigma = g["sigma"]
        self.dt = g["dt"]
        self.L0 = robot.pseudo_inertias
        self.L_hat = self.L0.copy()
        self._data = robot.create_data()
        self.V_r = np.zeros((n, 6))
        self.A_r = np.zeros((n, 6))
        self.F = np.zeros((n, 6))
        self.L_true = None
        self.true_diagnostics_every = 1  # control.base.TrueDiagnosticsPeriod
        self._true_countdown = np.zeros(1)
        self._diag = {"Lhat_min_eig": np.zeros(n), "Lhat_norm": np.zeros(n), "joint_error_norm": np.zeros(1)}
        self.summaries = {"min_eig_Lhat": ("Lhat_min_eig", "min")}
        # -- optional bound B_c(L0) (#12, docs/ADAPTATION.md): the same set as AMGC's bounded law
        self.bound = g["bound"]
        if self.bound is not None:
            self._diag.update({k: np.zeros(n) for k in ("bound_margin", "projection_distance", "projection_active")})
            from amgc.control.amgc import ADAPTIVE_SUMMARIES

            self.summaries = dict(ADAPTIVE_SUMMARIES)
        self._init_saturation(saturation_adaptation)  # #11: anti-windup
        self._attach_fast()

    # ------------------------------------------------------------------ compiled path
    def _bind_fast(self):
        """The compiled step, unless the class brings its own update law (the kernel knows the
        two below)."""
        natural = {SlotineLiController._update: False, NaturalAdaptiveController._update: True}.get(
            type(self)._update)
        if natural is None or self.bound is not None:  # the bounded variants: reference path
            return None
        from amgc.compiled import load

        kernels = load("benchmarks")
        return None if kernels is None else kernels.bind_adaptive(self, natural)

    def _set_scalar(self, name: str, value: float) -> None:
        """Store a scalar gain and copy it into the compiled path's constants."""
        self.__dict__["_" + name] = value
        if self.__dict__.get("_fast") is not None:
            self._fast.sync(self)

    gamma = ScalarGain(scalar_validator("positive"), "Adaptation gain (> 0).")
    sigma = ScalarGain(scalar_validator("nonnegative"), "Leakage toward ``L0`` [1/s] (>= 0).")
    dt = ScalarGain(
        scalar_validator("positive"), "Period of the discrete update [s] (> 0); the simulation sets the control period."
    )

    # ------------------------------------------------------------------ control law
    def attach_plant_model(self, plant_robot: Robot) -> None:
        self.L_true = plant_robot.pseudo_inertias
        self._diag.setdefault("bregman", np.zeros(self.robot.dof))
        if self._fast is not None:
            self._attach_fast()  # rebind with L_true in the constants

    def reset(self) -> None:
        self.L_hat[:] = self.L0
        self._true_countdown[0] = 0.0  # the distance on the next tick

    def compiled_tick(self):  # this class's kernel computes its step (control.base.CompiledTick)
        """The kernel's tick (the saturation gate included: its limits are in the kernel's
        constants, :meth:`_sync_effort_limit`)."""
        return CompiledStep.compiled_tick(self)

    def _sync_effort_limit(self) -> None:
        """The compiled kernel's copy of the gate's limits (0: none, or the gate off)."""
        fast = self.__dict__.get("_fast")
        if fast is not None:
            from amgc.compiled.benchmarks import set_adaptive_effort_limits

            set_adaptive_effort_limits(fast.K, self.kernel_effort_limits())

    def step_reference(self, t, q, dq, q_d, dq_d, ddq_d):
        """:meth:`step` in pure numpy (the reference path)."""
        robot, data, n = self.robot, self._data, self.robot.dof
        dq_r = dq_d + self.Lambda * (q_d - q)
        ddq_r = ddq_d + self.Lambda * (dq_d - dq)
        robot.forward_pass(q, dq, np.zeros(n), data, np.zeros(6))
        Vp, Ap = np.zeros(6), robot.base_acceleration
        for i in range(n):
            X, xi = data.X[i], robot.screws[i]
            self.V_r[i] = twist_recursion(X, Vp, xi, dq_r[i])
            # A^r_i with the actual joint rate in the bracket (X moves with the actual joint).
            self.A_r[i] = X @ Ap - bracket(xi * dq[i], X @ Vp) + xi * ddq_r[i]
            Vp, Ap = self.V_r[i], self.A_r[i]
        regressors = []
        for i in range(n - 1, -1, -1):
            V, Vr = data.V[i], self.V_r[i]
            Y = p4.wrench_regressor(self.A_r[i] + bracket(V, Vr), V, Vr)
            regressors.append(Y)
            F = Y @ p4.params_from_pseudo(self.L_hat[i]) + self.Kv @ (Vr - V)
            if i + 1 < n:
                F = F + data.X[i + 1].T @ self.F[i + 1]
            self.F[i] = F
            self.tau[i] = robot.screws[i] @ F + robot.armature[i] * ddq_r[i]
        regressors.reverse()
        self._diagnose(q_d - q)
        if self._saturation_gate():  # #11: hold the estimates on a saturated tick
            if self.bound is not None:
                self._diag["projection_distance"][:] = 0.0
                self._diag["projection_active"][:] = 0.0
            return self.tau
        for i in range(n):
            self._update(i, regressors[i], self.V_r[i] - data.V[i])
            if self.bound is not None:
                self._project(i)
        return self.tau

    #: The projection onto B_c(L0) matching the law's geometry (set by the subclasses).
    _projection = None

    def _project(self, i: int) -> None:
        """``L_hat_i <- P(L_hat_i)`` onto ``B_c(L0_i)`` (``bound`` given), with the diagnostics."""
        L, moved = type(self)._projection(self.L_hat[i], self.L0[i], self.bound)
        self.L_hat[i] = L
        self._diag["projection_distance"][i] = moved
        self._diag["projection_active"][i] = 1.0 if moved > 0.0 else 0.0

    def _diagnose(self, e: np.ndarray) -> None:
        eig = np.linalg.eigvalsh(self.L_hat)
        self._diag["Lhat_min_eig"][:] = eig[:, 0]
        self._diag["Lhat_norm"][:] = np.linalg.norm(self.L_hat, axis=(1, 2))
        self._diag["joint_error_norm"][0] = float(np.linalg.norm(e))
        if self.bound is not None:
            self._diag["bound_margin"][:] = [ib.bound_margin(L, L0, self.bound) for L, L0 in zip(self.L_hat, self.L0)]
        if self._true_due():  # (true_diagnostics_every)
            for i in range(self.robot.dof):
                self._diag["bregman"][i] = (p4.bregman_logdet(self.L_true[i], self.L_hat[i], self.gamma)
                                            if eig[i, 0] > 0 else np.inf)
        self._count_tick()

    def _update(self, i: int, Y: np.ndarray, s: np.ndarray) -> None:
        raise NotImplementedError

    def gains(self) -> dict:
        return {"Lambda": self.Lambda.tolist(), "Kv": float(self.Kv[0, 0]), "gamma": self.gamma, "sigma": self.sigma,
                "bound": self.bound}


class SlotineLiController(_JointSpaceAdaptive):
    """Slotine-Li with the Euclidean gradient update ``dphi_hat/dt = (1/gamma) Y^T s -
    sigma (phi_hat - phi_0)`` of each link's 10 parameters (Pinocchio ordering)."""

    #: The Euclidean gradient's rate is ``Y^T s / gamma`` in raw parameter units (kg, kg m,
    #: kg m^2) while the natural law's scales with ``L^2``; on the 9.35 t arm ``gamma = 1e-4``
    #: gives comparable adaptation speed (measured on S2: e_rms 0.4 mm over 40 s, estimates still
    #: in P(4)); ``gamma = 3e-5`` already leaves P(4) (tests/control/test_amgc.py).
    DEFAULT_GAMMA = 1e-4

    name = "slotine-li"
    #: ``bound`` given: the Euclidean projection onto B_c(L0) (constant metric tr(L0^-1 X L0^-1 Y)).
    _projection = staticmethod(ib.project_euclidean)

    def _update(self, i, Y, s):
        phi = p4.params_from_pseudo(self.L_hat[i])
        phi0 = p4.params_from_pseudo(self.L0[i])
        phi = phi + self.dt * (Y.T @ s / self.gamma - self.sigma * (phi - phi0))
        self.L_hat[i] = p4.pseudo_from_params(phi)


class NaturalAdaptiveController(_JointSpaceAdaptive):
    """Lee-Kwon-Park natural adaptive law on P(4) in the Slotine-Li controller, integrated by
    the exponential map (stays SPD)."""

    name = "lee-natural"
    GAINS = robot_scaled(_JointSpaceAdaptive.GAINS.extend("lee-natural"))  # #11
    #: ``bound`` given: the log-det Bregman projection onto B_c(L0), as AMGC's bounded law.
    _projection = staticmethod(ib.project)

    def _update(self, i, Y, s):
        # Lcal with tr(L Lcal) = s^T Y phi(L); Y = Y_EP(V, V_r, A_r + [V, V_r]).
        V = self._data.V[i]
        Lcal = adaptation_direction(s, V, self.V_r[i], self.A_r[i] + bracket(V, self.V_r[i]))
        L = self.L_hat[i]
        D = (L @ Lcal @ L) / self.gamma - self.sigma * (L - self.L0[i])
        self.L_hat[i] = p4.spd_exp_step(L, D, self.dt)


__all__ = ["SlotineLiController", "NaturalAdaptiveController"]
