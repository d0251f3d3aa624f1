"""Adaptive Modular Geometric Control (paper §4): MGC whose body modules adapt on P(4).

Each rigid-body module uses its estimate ``M_hat_i = f^{-1}(L_hat_i)`` in the required wrench
(eq. ``Fr_ad``) and moves ``L_hat_i`` by the geometric law (eq. ``M_adapt``)::

    dL_hat/dt = (1/gamma) L_hat  Lcal_hat  L_hat  -  sigma (L_hat - L0)

Derivation of ``Lcal_hat_i`` (docs/BENCHMARK.md §2). With ``s_i = V^r_i - V_i`` and the regressor
``Y_i phi = M(phi) A^r_i - ad_{V_i}^T (M(phi) V^r_i)``, subtracting eq. ``Fi`` from
eq. ``Fr_ad`` gives ``M s_dot = (F^r - F) - Y (phi_hat - phi) + ad_V^T M s - K_v s
- Ad^T (F^r_{i+1} - F_{i+1})``, so ``d/dt (1/2 s^T M s)`` contains the cross term
``-s^T Y (phi_hat - phi) = -tr((L_hat - L) Lcal_hat)`` when ``Lcal_hat`` is the symmetric matrix
with ``tr(L Lcal_hat) = s^T Y phi(L)`` for all ``L``. The Bregman term's derivative
(eq. ``Ddot``) under the law above is ``tr(Lcal_hat (L_hat - L)) - gamma sigma (...)``: the
plus sign cancels the cross term. Since ``a^T M(L) b = tr(L a_hat^T b_hat)`` for 4x4 hats
of twists (a point mass has velocity ``a_hat x``), the matrix is, in closed form,

    Lcal_hat = sym(s_hat^T A_hat^r) - sym((ad_V s)_hat^T V_hat^r),   sym(X) = (X + X^T)/2.

Discrete update (default ``"exp"``): the affine-invariant exponential map
``L <- L^{1/2} expm(dt L^{-1/2} D L^{-1/2}) L^{1/2}``, SPD for any step; ``"euler"``
(``L <- L + dt D``) is offered to show what it costs.

Law (gain ``law``): ``"bounded"`` (default) follows every step with the log-det Bregman
projection onto ``B_c(L0) = {L0/c <= L <= c L0}`` (``c`` = gain ``bound``, default 2;
:func:`amgc.lie.inertia_bounds.project`, the Euclidean clipping for ``"euler"``) and caps one
exponential-map step's affine-invariant length at ``2 log c``; estimates then stay physically
consistent and bounded by construction, and the paper's Lyapunov argument keeps holding (the
projection adds a non-positive Bregman term when the true body is in the set;
docs/ADAPTATION.md). ``"paper"`` is eq. ``M_adapt`` as printed (its estimates can escape to
infinity in finite time, e.g. from S1's start).

As for MGC, :meth:`~AdaptiveModularGeometricController.step` runs the compiled tick
(:func:`amgc.compiled.mgc.amgc_step_kernel`: the MGC tick with ``M_hat``, the adaptation
diagnostics, then eq. ``M_adapt`` for every body) and
:meth:`~AdaptiveModularGeometricController.step_reference` the numpy reference; ``L_hat``,
``M_hat``, ``L0`` and ``L_true`` are views of the packed buffers. A step the compiled
exponential map does not take (``|dt L^-1/2 D L^-1/2|_F > 1``, or an ``L_hat`` that is not
numerically SPD) is taken by the reference ``_adapt``, which raises the same
:class:`~amgc.lie.pseudo_inertia.InertiaError` when ``exp`` would overflow.
"""

from __future__ import annotations

import numpy as np

from amgc._validation import nonnegative_scalar
from amgc.control.anti_windup import SaturationGate
from amgc.control.base import ScalarGain, TrueDiagnosticsPeriod
from amgc.control.defaults import robot_scaled
from amgc.control.gains import Gain, as_real, scalar_validator, show
from amgc.control.mgc import ModularGeometricController
from amgc.errors import InputError, InputTypeError
from amgc.lie import inertia_bounds as ib
from amgc.lie import pseudo_inertia as p4
from amgc.lie.inertia_bounds import DEFAULT_BOUND
from amgc.lie.se3 import ad as ad_matrix
from amgc.lie.se3 import hat
from amgc.model.robot import Robot

#: How AMGC adapts in contact (docs/CONTACT.md).
CONTACT_ADAPTATION = ("gate", "ignore")

#: The paper's adaptation gains (§Results, docs/BENCHMARK.md §4).
PAPER_GAMMA_ADAPT = 1e4
PAPER_SIGMA = 0.1

#: Per-body diagnostics of the adaptation: ``|L_hat|_F``, ``lambda_min(L_hat)``, the margin
#: ``log c - max_j |log z_j|`` of ``L_hat`` to the bound ``B_c(L0)`` (``z_j`` the eigenvalues of
#: ``L0^-1 L_hat``; < 0: outside), and, per tick, the distance the projection moved the new
#: estimate (``d_R``; 0 when it did not act) and whether it acted (0/1).
_ADAPT_DIAGNOSTICS = ("Lhat_norm", "Lhat_min_eig", "bound_margin", "projection_distance", "projection_active")
#: Scalar summaries of adaptive runs (``SimulationResult.metrics``): the smallest eigenvalue and
#: bound margin of any estimate, the largest projection step and the fraction of body-ticks
#: at which the projection acted.
ADAPTIVE_SUMMARIES = {"min_eig_Lhat": ("Lhat_min_eig", "min"), "min_bound_margin": ("bound_margin", "min"),
                      "max_projection": ("projection_distance", "max"),
                      "projection_fraction": ("projection_active", "mean")}


def adaptation_direction(s: np.ndarray, V: np.ndarray, V_r: np.ndarray, A_r: np.ndarray) -> np.ndarray:
    """``Lcal_hat`` (4, 4): the symmetric matrix with ``tr(L Lcal_hat) = s^T Y(V, V^r, A^r) phi(L)``.

    ``s = V^r - V``, ``V``, ``V^r`` twists (6,) and ``A^r`` (6,); see the module docstring.
    """
    S = hat(s)
    X1 = S.T @ hat(A_r)
    X2 = hat(ad_matrix(V) @ s).T @ hat(V_r)
    X = X1 - X2
    return 0.5 * (X + X.T)


def _robot_argument(name: str, value, robot) -> Robot:
    if not isinstance(value, Robot):
        raise InputTypeError(f"{name}: expected an amgc Robot, got {type(value).__name__}")
    if value.dof != robot.dof:
        raise InputError(f"{name}: expected a robot with {robot.dof} joints, got {value.dof}")
    return value


class AdaptiveModularGeometricController(SaturationGate, TrueDiagnosticsPeriod, ModularGeometricController):
    """AMGC: MGC gains plus ``gamma`` (one for the whole manipulator), leakage ``sigma`` [1/s],
    nominal ``L0`` (default: the controller model's pseudo-inertias) and ``L_hat(0) = L0``;
    ``law`` (``"bounded"`` default, or ``"paper"``) and ``bound`` (``c > 1``, default 2).

    ``update``: ``"exp"`` (default, stays on P(4)) or ``"euler"``. The estimates are state:
    ``L_hat`` (n, 4, 4) is readable after every tick and ``reset()`` returns to ``L_hat(0)``.
    Give ``true_robot`` (or let the simulation attach the plant's model) to get the distance
    diagnostics against the true pseudo-inertias.

    In contact (an environment port connected by :meth:`set_interaction` and a measured normal
    force above ``contact_threshold`` [N]), ``contact_adaptation`` says how the adaptation
    keeps the contact wrench from passing for an inertia error (docs/CONTACT.md): ``"gate"``
    (default) holds ``L_hat`` while in contact (the estimates learn in free motion only);
    ``"ignore"`` adapts as in free space (for comparison: the constrained motion error then
    drifts the estimates, see the tests).

    While saturated (anti-windup, docs/ADAPTATION.md): once the actuators' effort limits are
    known (:meth:`set_effort_limits`; :func:`amgc.sim.closed_loop.simulate` passes the limits
    it saturates at), ``saturation_adaptation="gate"`` (default) holds ``L_hat`` on every tick
    whose commanded torque exceeds a limit (the plant does not receive that torque, so the
    tracking error of that tick says nothing about the inertia estimate); ``"ignore"``
    adapts through saturation (the estimates then wind up).
    """

    name = "amgc"

    #: MGC's gains plus the adaptation's (:mod:`amgc.control.gains`).
    GAINS = ModularGeometricController.GAINS.extend(
        "amgc",
        Gain("gamma", "scalar", "positive", default=PAPER_GAMMA_ADAPT, doc="adaptation gain (> 0)"),
        Gain("sigma", "scalar", "nonnegative", default=PAPER_SIGMA, doc="leakage toward L0 [1/s] (>= 0)"),
        Gain("L0", "object", default=None, parse=lambda name, v, robot: AdaptiveModularGeometricController
             ._pseudo_stack(name, v, robot.dof), doc="nominal pseudo-inertias (n, 4, 4) in P(4)"),
        Gain("L_hat0", "object", default=None, parse=lambda name, v, robot: AdaptiveModularGeometricController
             ._pseudo_stack(name, v, robot.dof), doc="initial estimates (n, 4, 4) in P(4)"),
        Gain("update", "choice", choices=("exp", "euler"), default="exp"),
        Gain("dt", "scalar", "positive", default=1e-3, doc="period of the discrete update [s]"),
        Gain("true_robot", "object", default=None, parse=_robot_argument, doc="an amgc Robot"),
        # #12: the bounded law (docs/ADAPTATION.md)
        Gain("law", "choice", choices=("bounded", "paper"), default="bounded",
             doc="'bounded' (projection onto {L0/c <= L <= c L0}) or 'paper' (eq. M_adapt as printed)"),
        Gain("bound", "object", default=DEFAULT_BOUND, parse=lambda name, v, robot: ib.bound_factor(name, v),
             doc="bound factor c > 1 of the law='bounded' set"),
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
        gamma: float | None = None,
        sigma: float | None = None,
        L0: np.ndarray | None = None,
        L_hat0: np.ndarray | None = None,
        update: str | None = None,
        law: str | None = None,
        bound: float | None = None,
        dt: float | None = None,
        true_robot: Robot | None = None,
        Kv_per_inertia: float | None = None,
        plant_wrench_diagnostics: bool = True,
        contact_adaptation: str = "gate",
        contact_threshold: float = 0.0,
        saturation_adaptation: str = "gate",
    ):
        if Kv is not None and Kv_per_inertia is not None:
            raise InputError("Kv_per_inertia: give Kv or Kv_per_inertia, not both")
        g = self.GAINS.resolve(robot, Gamma=Gamma, Kv=Kv, k_a=k_a, Kz=Kz, Kv_per_inertia=Kv_per_inertia,
                               plant_wrench_diagnostics=plant_wrench_diagnostics, gamma=gamma, sigma=sigma,
                               L0=L0, L_hat0=L_hat0, update=update, dt=dt, true_robot=true_robot,
                               law=law, bound=bound)
        self._init_gains(robot, g)
        gamma, sigma, dt, update, L0, L_hat0, true_robot = (
            g[k] for k in ("gamma", "sigma", "dt", "update", "L0", "L_hat0", "true_robot"))
        n = robot.dof
        if contact_adaptation not in CONTACT_ADAPTATION:
            raise InputError(
                f"contact_adaptation: expected one of {list(CONTACT_ADAPTATION)}, got {contact_adaptation!r}"
            )
        self.contact_adaptation = contact_adaptation
        self.contact_threshold = nonnegative_scalar("contact_threshold", contact_threshold)
        self._init_saturation(saturation_adaptation)  # #11: anti-windup (control/anti_windup.py)
        self.gamma = gamma
        self.sigma = sigma
        self.dt = dt
        self.update = update
        self.law = g["law"]
        self.bound = g["bound"]
        L0 = robot.pseudo_inertias if L0 is None else L0
        self.L_hat0 = L0.copy() if L_hat0 is None else L_hat0
        if self._layout is None:
            self.L0 = L0
            self.L_hat = self.L_hat0.copy()
            self.M_hat = np.array([p4.spatial_from_pseudo(L) for L in self.L_hat])
        else:  # the views made by _bind_buffers
            from amgc.compiled.mgc import set_nominal

            set_nominal(self._P, L0)  # L0 and its Cholesky factor (the bound's whitening)
            self.L_hat[:] = self.L_hat0
            self.M_hat[:] = [p4.spatial_from_pseudo(L) for L in self.L_hat]
        self.L_true = None
        if self._layout is None:
            self._true_countdown = np.zeros(1)
        self.true_diagnostics_every = 1
        if true_robot is not None:
            self._set_true(true_robot.pseudo_inertias)
        if self.law == "bounded" and not all(ib.in_bounds(L, L0i, self.bound) for L, L0i in zip(self.L_hat0, L0)):
            raise InputError(f"L_hat0: expected initial estimates inside the bound {{L0/c <= L <= c L0}}, "
                             f"c = {self.bound:g} (law='bounded')")
        self._diag.update({k: self._diag_array(k, n) for k in _ADAPT_DIAGNOSTICS})
        self._add_true_diagnostics()
        self.summaries = dict(ADAPTIVE_SUMMARIES)

    # ------------------------------------------------------------------ scalar parameters
    # Properties so that the compiled path's copy in the constants buffer follows them (the
    # simulation sets ``dt`` to its control period after construction).
    def _set_scalar(self, name: str, value: float) -> None:
        self.__dict__["_" + name] = value
        if self.__dict__.get("_layout") is not None:
            self._P[self.robot.dof, self._layout["P_row_n"][name]] = value

    gamma = ScalarGain(scalar_validator("positive"), "Adaptation gain ``gamma`` (> 0; one for the whole manipulator).")
    sigma = ScalarGain(scalar_validator("nonnegative"), "Leakage ``sigma`` [1/s] (>= 0).")
    dt = ScalarGain(scalar_validator("positive"), "Period of the discrete adaptation step [s] (the control period).")

    # -- the bounded law (docs/ADAPTATION.md) ------------------------------------------------
    @property
    def law(self) -> str:
        """``"bounded"`` (default: eq. ``M_adapt`` followed by the log-det Bregman projection onto
        ``B_c(L0) = {L0/c <= L <= c L0}``, :func:`amgc.lie.inertia_bounds.project`) or
        ``"paper"`` (eq. ``M_adapt`` as printed)."""
        return self._law

    @law.setter
    def law(self, value) -> None:
        self._set_choice("law", value, ("bounded", "paper"), column="project")

    @property
    def bound(self) -> float:
        """Bound factor ``c > 1`` of ``B_c(L0)`` (used by law="bounded"; the ``bound_margin``
        diagnostic is measured against it for both laws)."""
        return self._bound

    @bound.setter
    def bound(self, value) -> None:
        self._set_scalar("bound", ib.bound_factor("bound", value))

    @property
    def update(self) -> str:
        """``"exp"`` (affine-invariant exponential map) or ``"euler"``."""
        return self._update

    @update.setter
    def update(self, value) -> None:
        self._set_choice("update", value, ("exp", "euler"), column="euler", flag="euler")

    def _set_choice(self, name: str, value, choices: tuple[str, str], column: str, flag: str | None = None) -> None:
        """Set the string option ``name`` (one of ``choices``) and, once the packed buffers exist,
        its 0/1 column of the kernel constants (1 when ``value == flag``, default ``choices[0]``)."""
        if value not in choices:
            raise InputError(f"{name}: expected {' or '.join(map(repr, choices))}, got {value!r}")
        self.__dict__["_" + name] = value
        if self.__dict__.get("_layout") is not None:
            self._P[self.robot.dof, self._layout["P_row_n"][column]] = 1.0 if value == (flag or choices[0]) else 0.0

    # ------------------------------------------------------------------ packed buffers
    _DERIVED = ModularGeometricController._DERIVED + ("L_hat", "M_hat", "L0", "L_true", "_true_countdown")
    _KERNEL = "amgc_step_kernel"

    def _bind_buffers(self) -> None:
        super()._bind_buffers()
        self.L_hat = self._view("L_hat")
        self.M_hat = self._view("M")
        self.L0 = self._constant("L0")
        self._true_countdown = self._view("true_countdown")
        has_true = self._P[self.robot.dof, self._layout["P_row_n"]["has_true"]] != 0.0
        self.L_true = self._constant("L_true") if has_true else None
        if "_update" in self.__dict__:  # unpickling: the diagnostics of __init__
            for k in _ADAPT_DIAGNOSTICS:
                self._diag[k] = self._view(k)
            self._add_true_diagnostics()

    def _diag_array(self, name: str, n: int) -> np.ndarray:
        return np.zeros(n) if self._layout is None else self._view(name)

    def _set_true(self, L_true: np.ndarray) -> None:
        if self._layout is None:
            self.L_true = L_true
            return
        n = self.robot.dof
        c = self._layout["P"]["L_true"][0]
        self._P[:n, c:c + 16] = np.asarray(L_true, dtype=float).reshape(n, 16)
        self._P[n, self._layout["P_row_n"]["has_true"]] = 1.0
        self.L_true = self._constant("L_true")

    @staticmethod
    def _pseudo_stack(name: str, L, n: int) -> np.ndarray:
        arr = as_real(name, L, f"({n}, 4, 4) pseudo-inertias")
        if arr.shape != (n, 4, 4):
            raise InputError(f"{name}: expected ({n}, 4, 4) pseudo-inertias, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{name}: expected finite values, got {show(arr)}")
        for i, Li in enumerate(arr):
            if not p4.is_physically_consistent(Li):
                raise InputError(f"{name}[{i}]: expected a symmetric positive-definite pseudo-inertia")
        return arr.copy()

    def _add_true_diagnostics(self) -> None:
        if self.L_true is not None:
            n = self.robot.dof
            for k in ("bregman", "riemannian_distance", "lambda_max_ratio"):
                self._diag[k] = self._diag_array(k, n)
            self._diag["lyapunov_adaptive_total"] = self._diag_array("lyapunov_adaptive_total", 1)

    def attach_plant_model(self, plant_robot: Robot) -> None:
        """Know the true pseudo-inertias (for the ``d_h``, ``d_R`` and ``lambda_max`` diagnostics)."""
        if self.L_true is None:
            self._set_true(plant_robot.pseudo_inertias)
            self._add_true_diagnostics()

    def reset(self) -> None:
        super().reset()
        self.L_hat[:] = self.L_hat0
        self.M_hat[:] = [p4.spatial_from_pseudo(L) for L in self.L_hat]
        self._true_countdown[0] = 0.0  # the distances on the next tick
        if self.__dict__.get("_layout") is not None:  # the compiled tick's warm starts: as a new controller's
            self._view("eig_vectors")[:] = 0.0

    def _inertia(self, i: int) -> np.ndarray:
        return self.M_hat[i]

    #: ``amgc_step_kernel`` computes this class's ``step_reference`` (control.base.CompiledTick).
    compiled_tick = ModularGeometricController.compiled_tick

    def step_reference(self, t, q, dq, q_d, dq_d, ddq_d):
        """:meth:`step` in numpy: the MGC reference tick with ``M_hat`` (eq. ``Fr_ad``), the
        adaptation diagnostics, then :meth:`_adapt` (the reference implementation)."""
        tau = super().step_reference(t, q, dq, q_d, dq_d, ddq_d)  # uses M_hat (eq. Fr_ad)
        self._adapt_diagnostics()
        self._adapt()
        return tau

    def _after_port_tick(self) -> None:
        """After the MGC tick with the environment port on ``M_hat`` (compiled MGC tick + the
        port's part): the adaptation diagnostics (compiled helpers) and eq. ``M_adapt`` in numpy
        with the lean exponential step (:func:`_lean_exp_step`; the reference validates every
        matrix)."""
        from amgc.compiled import mgc as fast_mgc

        n = self.robot.dof
        if all(fast_mgc.adapt_diagnostics_body(self._P, self._S, n, i) for i in range(n)):
            d = self._diag  # margins included, no projection yet (as the kernel does)
            if self.L_true is not None:
                d["lyapunov_adaptive_total"][0] = d["lyapunov_total"][0] + d["bregman"].sum()
            self._count_tick()
        else:
            self._adapt_diagnostics()
        self._adapt(lean=True)

    def _kernel_status(self, status: int) -> None:
        from amgc.compiled.core import ADAPT_FALLBACK

        if status != ADAPT_FALLBACK:
            super()._kernel_status(status)
        # the compiled MGC part is done; the adaptation of this tick goes the reference way
        self._adapt_diagnostics()
        self._adapt()

    def _contact_gate(self) -> bool:
        """True when the adaptation holds (``"gate"``, an environment port connected and the
        measured normal force above ``contact_threshold``)."""
        task = self.interaction
        if task is None or self.contact_adaptation == "ignore":
            return False
        return task.in_contact(self._actual.T_world_tip, self.contact_threshold)

    # -- anti-windup (#11, control/anti_windup.py) -------------------------------------------
    def _sync_effort_limit(self) -> None:
        """The compiled kernel's copy in ``P`` (0: no limit, or anti-windup off)."""
        if self.__dict__.get("_layout") is not None and "_effort_limit" in self.__dict__:
            c = self._layout["P"]["effort_limit"][0]
            self._P[:self.robot.dof, c] = self.kernel_effort_limits()

    def _adapt(self, lean: bool = False) -> None:
        """One step of eq. ``M_adapt`` for every body module (in contact: see the class
        docstring's ``contact_adaptation``). ``lean``: the exponential step without the
        validation of every matrix (:func:`_lean_exp_step`), falling back to the validated one
        when the estimate is not numerically SPD."""
        st, act = self.state, self._actual
        if self._contact_gate() or self._saturation_gate():
            return
        for i in range(self.robot.dof):
            s = st.V_r[i] - act.V[i]
            Lcal = adaptation_direction(s, act.V[i], st.V_r[i], st.A_r[i])
            L = self.L_hat[i]
            D = (L @ Lcal @ L) / self.gamma - self.sigma * (L - self.L0[i])
            if self.law == "bounded" and self.update == "exp":
                D = self._capped_step(L, D)
            if self.update == "exp":
                L_new = _lean_exp_step(L, D, self.dt) if lean else None
                if L_new is None:
                    L_new = p4.spd_exp_step(L, D, self.dt)
            else:
                L_new = L + self.dt * D
                L_new = 0.5 * (L_new + L_new.T)
            if self.law == "bounded":
                project = ib.project if self.update == "exp" else ib.project_euclidean
                L_new, moved = project(L_new, self.L0[i], self.bound)
                self._diag["projection_distance"][i] = moved
                self._diag["projection_active"][i] = 1.0 if moved > 0.0 else 0.0
            self.L_hat[i] = L_new
            self.M_hat[i] = (p4.spatial_from_pseudo(L_new) if self.update == "exp" and not lean
                             else _spatial_unchecked(L_new))

    def _capped_step(self, L: np.ndarray, D: np.ndarray) -> np.ndarray:
        """law="bounded", update="exp": ``D`` scaled so that one step's affine-invariant length
        ``|dt L^-1/2 D L^-1/2|_2`` is at most ``2 log c``, the spectral diameter of ``B_c(L0)``
        (a longer step would leave the set however it pointed; docs/ADAPTATION.md)."""
        w, U = np.linalg.eigh(L)
        Si = (U / np.sqrt(w)) @ U.T
        Y = self.dt * (Si @ D @ Si)
        length = float(np.max(np.abs(np.linalg.eigvalsh(0.5 * (Y + Y.T)))))
        cap = 2.0 * np.log(self.bound)
        return D if length <= cap else D * (cap / length)

    def _adapt_diagnostics(self) -> None:
        d = self._diag
        eig = np.linalg.eigvalsh(self.L_hat)
        d["Lhat_norm"][:] = np.linalg.norm(self.L_hat, axis=(1, 2))
        d["Lhat_min_eig"][:] = eig[:, 0]
        d["bound_margin"][:] = [ib.bound_margin(L, L0, self.bound) for L, L0 in zip(self.L_hat, self.L0)]
        d["projection_distance"][:] = 0.0
        d["projection_active"][:] = 0.0
        if self._true_due():
            for i, (L, Lh) in enumerate(zip(self.L_true, self.L_hat)):
                if eig[i, 0] > 0:
                    d["bregman"][i] = p4.bregman_logdet(L, Lh, self.gamma)
                    d["riemannian_distance"][i] = p4.affine_invariant_distance(L, Lh)
                    d["lambda_max_ratio"][i] = p4.lambda_max_ratio(L, Lh)
                else:
                    d["bregman"][i] = d["riemannian_distance"][i] = d["lambda_max_ratio"][i] = np.inf
        if self.L_true is not None:
            d["lyapunov_adaptive_total"][0] = d["lyapunov_total"][0] + d["bregman"].sum()
        self._count_tick()

    def gains(self) -> dict:
        g = super().gains()
        g.update({"gamma": self.gamma, "sigma": self.sigma, "update": self.update, "law": self.law,
                  "bound": self.bound})
        return g


def _lean_exp_step(L: np.ndarray, D: np.ndarray, dt: float) -> np.ndarray | None:
    """:func:`amgc.lie.pseudo_inertia.spd_exp_step` without validation, the same formula
    ``C C^T``, ``C = L^{1/2} V exp(mu/2)`` with ``(mu, V)`` the eigen-decomposition of
    ``dt L^{-1/2} D L^{-1/2}``; ``None`` when ``L`` is not numerically SPD or the step is large
    (the validated step then decides)."""
    s, U = np.linalg.eigh(L)
    if not s[0] > 1e-14 * s[-1]:
        return None
    r = np.sqrt(s)
    Si = (U / r) @ U.T
    X = dt * (Si @ D @ Si)
    mu, V = np.linalg.eigh(0.5 * (X + X.T))
    if not np.abs(mu).max() < 1.0:
        return None
    C = (((U * r) @ U.T) @ V) * np.exp(0.5 * mu)
    return C @ C.T


def _spatial_unchecked(L: np.ndarray) -> np.ndarray:
    """``f^{-1}(L)`` without the SPD check (explicit Euler may leave P(4); we let it show)."""
    Sigma, h, m = L[:3, :3], L[:3, 3], L[3, 3]
    I_O = np.trace(Sigma) * np.eye(3) - Sigma
    from amgc.lie.so3 import hat3

    M = np.zeros((6, 6))
    M[:3, :3] = I_O
    M[:3, 3:] = hat3(h)
    M[3:, :3] = hat3(h).T
    M[3:, 3:] = m * np.eye(3)
    return M


AMGC = AdaptiveModularGeometricController
