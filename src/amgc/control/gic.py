"""Geometric impedance control on SE(3) of the end effector: a task-space benchmark.

Source
------
[SPRCH] J. Seo, N. P. S. Prakash, A. Rose, J. Choi, R. Horowitz, "Geometric impedance
control on SE(3) for robotic manipulators", IFAC-PapersOnLine 56(2), 2023 (IFAC World
Congress), the tracking law eq. (32) with the elastic wrench of its SE(3) potential.

[SPRCH] orders twists and wrenches **linear first**, ``(v, omega)``, ``(f, m)``; everything
below is translated to the package's ``(omega, v)``, ``(tau, f)`` (docs/BENCHMARK.md §1), so gains act in
our order too: ``K_d`` (6, 6) has its **angular block first**.

Notation: actual tip pose ``g = (R, p)`` and desired ``g_d = (R_d, p_d)`` (the forward
kinematics of ``theta`` and ``theta_d``), tip body Jacobian ``J_b(q)`` (6, n), actual tip
body twist ``V^b = J_b(q) dtheta``, desired tip body twist and acceleration

(G1)  ``V_d = J_b(q_d) dtheta_d``, ``dV_d = J_b(q_d) ddtheta_d + dJ_b(q_d, dtheta_d) dtheta_d``

(both from one twist/acceleration recursion of the desired motion with gravity off: the tip
is fixed to the last body, so ``V_d = X_tip V_n``, ``dV_d = X_tip A_n``).

(G2) elastic wrench: the gradient, in tip body coordinates, of the SE(3) potential
     ``P = 1/2 e_p^T K_p e_p + tr(K_R (1 - R_d^T R))`` with ``e_p = R_d^T (p - p_d)`` (the
     position error in the desired frame, so ``K_p`` acts along the desired axes), i.e.
     ``d/ds P(g exp(s W^)) = f_G . W``; in our order ``f_G = (f_R, f_p)``::

       f_p = R^T R_d K_p R_d^T (p - p_d)
       f_R = (K_R R_d^T R - R^T R_d K_R)^vee

(G3) desired twist seen in the actual tip frame and the twist error::

       g_ed = g^{-1} g_d,   V*_d = Ad_{g_ed} V_d,   e_V = V^b - V*_d

(G4) its time derivative, from ``d/dt g_ed = g_ed V_d^ - V^b^ g_ed``::

       d/dt Ad_{g_ed} = Ad_{g_ed} ad_{V_d} - ad_{V^b} Ad_{g_ed}
       dV*_d = (d/dt Ad_{g_ed}) V_d + Ad_{g_ed} dV_d

(G5) task-space inertia and Coriolis matrices (``M``, ``C`` the joint-space ones,
     ``C dtheta`` the Coriolis/centrifugal torques)::

       M~ = J^-T M J^-1,   C~ = J^-T (C - M J^-1 dJ_b) J^-1

(G6) the control law, eq. (32) of [SPRCH] with gravity compensated in joint space::

       tau = J_b^T (M~ dV*_d + C~ V*_d - f_G - K_d e_V) + G(q)

``J^-1`` for any ``n``: the dynamically consistent inverse
``J^-1 = M^-1 J_b^T (J_b M^-1 J_b^T)^+`` (n, 6), ``J^-T`` its transpose. It is computed as
``L^-T (J_b L^-T)^+`` with ``M = L L^T`` (Cholesky), the same matrix by
``A^T (A A^T)^+ = A^+``. For ``n = 6`` it is ``J_b^{-1}``; for ``n < 6`` with full column
rank it is ``J_b^+`` and ``J_b^T J^-T = 1_n``; for ``n > 6`` ``J_b^T J^-T`` projects out
the null-space motion, which this law leaves undamped (no null-space term, as in
[SPRCH]). The products are formed directly:
``J_b^T J^-T [M J^-1 dV*_d + C J^-1 V*_d - M J^-1 dJ_b J^-1 V*_d]``. ``C(q, dtheta)`` is
applied to ``u = J^-1 V*_d`` with the *actual* ``dtheta`` (not an RNEA bias with velocity
``u``), so the matrix is formed (Pinocchio's ``computeCoriolisMatrix``).

Feed-forward exactness: with a perfect model and ``theta = theta_d``, ``dtheta = dtheta_d``:
``g_ed = 1``, ``V*_d = V^b``, ``d/dt Ad_{g_ed} = 0``, ``f_G = e_V = 0``; for ``n <= 6`` and
``J_b`` of full column rank ``J^-1 J_b = 1_n``, so
``tau = M ddtheta_d + C dtheta_d + G``: the inverse dynamics of the desired motion.

Default gains (for the benchmark heavy-duty 4R, 9350 kg, reach 7 m; far too stiff for a
UR5 or a Panda, re-tune there): the joint stiffness the law induces is about
``J_b^T diag(2 K_R, K_p) J_b``, and with joint inertias up to 6e4 kg m^2 and levers of
5-6 m, ``K_p = 2e4 N/m`` and ``K_R = 1e4 N m`` (small-angle stiffness 2e4 N m/rad) give
closed-loop natural frequencies of 2.1, 3.0, 3.4 rad/s (and 17 rad/s for the light tool)
at the check configuration; ``K_d = diag(1e4 1_3, 2e4 1_3)`` makes the slow modes slightly
over-damped (no overshoot). From the
benchmark check configuration ``(-10, 70, -90, -70) deg`` to ``(2.60, 55.81, -80.19, -65.62) deg``
the tip error falls monotonically from 1.37 m to 0.043 m in 3 s (rotation error 0.0095 rad).

Joint-space quantities (``M`` with armature, ``C``, ``G``, ``J_b``, ``dJ_b``, the actual
tip pose) come from Pinocchio on :func:`amgc.model.pinocchio_bridge.to_pinocchio` of the
controller's model (equal to the package's recursions to round-off, and faster); the
desired tip motion (G1) from the package's own recursions.

The Coriolis matrix. ``C dtheta`` fixes only the product with ``dtheta``; the law applies
``C`` to ``u = J^-1 V*_d``, so the factorisation matters off the perfect start. Pinocchio's
``computeCoriolisMatrix`` is the Christoffel-consistent one
(``C_ij = sum_k Gamma_ijk dtheta_k``, checked against finite differences of ``M(q)``), which
in body frames reads::

       C = sum_i J_i^T (M_i dJ_i + B(M_i, V_i) J_i),
       B(M, V) P = 1/2 (M [V, P] - ad_V^T (M P) - ad_P^T (M V))

(``J_i`` the body Jacobian of link ``i``, ``dJ_i`` its time derivative, ``V_i`` the actual
body twists; Echeandia & Wensing, J. Comput. Nonlinear Dynam. 16(9), 2021). The other
natural choice ``B = M ad_V - ad_V^T M`` also gives ``C dtheta`` = Coriolis torques and
``dM/dt - 2 C`` skew, but differs from Pinocchio's by a term vanishing along ``dtheta``
(0.1 to 1.3 times ``max|C|`` on random states of the 4R and a 6-dof chain). Both paths use
the Christoffel-consistent ``C``: the reference takes Pinocchio's, the compiled path computes
the same matrix (applied to ``u``, from the formula above). Pinocchio's ``LOCAL`` Jacobian
time variation is the exact time derivative of ``J_b`` (checked by finite differences).

Two paths: ``step`` runs :func:`amgc.compiled.benchmarks.gic_kernel`, which computes all
of the above itself (tip Jacobian and its derivative by the twist/acceleration recursions,
``M`` by the CRBA and ``G`` by the RNEA of :mod:`amgc.dynamics.fast`, ``C u`` by an O(n)
recursion without forming ``C``, the Cholesky factor, ``L^-T`` and the pseudo-inverse by a
one-sided Jacobi SVD with ``np.linalg.pinv``'s cutoff); ``step_reference`` is the
Pinocchio/numpy reference, used when ``AMGC_DISABLE_JIT=1`` and for any tick the kernel
refuses (bad input, ``M`` not positive definite: it raises the reference's errors). They
agree to ~1e-13 (tests/control/test_fast_benchmarks.py). ``tau``, the gains ``K_p``, ``K_R``,
``K_d`` and the diagnostics are views into the compiled path's buffers.
"""

from __future__ import annotations

import numpy as np

from amgc._validation import as_array, nonnegative_scalar
from amgc.control.base import CompiledStep, Controller
from amgc.control.defaults import robot_scaled
from amgc.control.gains import Gain, GainSet
from amgc.lie import se3
from amgc.lie.so3 import log_so3, vee3
from amgc.model.robot import Robot

#: Default translational stiffness ``K_p = k_p 1_3`` [N/m].
DEFAULT_KP = 2.0e4
#: Default rotational stiffness ``K_R = k_R 1_3`` [N m] (small-angle stiffness ``2 k_R`` [N m/rad]).
DEFAULT_KR = 1.0e4
#: Default damping ``K_d = diag(d_R 1_3, d_p 1_3)``: angular [N m s], linear [N s].
DEFAULT_KD = (1.0e4, 1.0e4, 1.0e4, 2.0e4, 2.0e4, 2.0e4)
#: Default null-space posture bandwidth ``k_n`` [1/s] (used only by arms with more than 6 joints;
#: robot-scaled defaults give ``lam``, docs/GAINS.md).
DEFAULT_KN = 0.0


def Ad_dot(Ad_g: np.ndarray, V_d: np.ndarray, V_b: np.ndarray) -> np.ndarray:
    """``d/dt Ad_{g_ed} = Ad_{g_ed} ad_{V_d} - ad_{V^b} Ad_{g_ed}`` (6, 6) for
    ``d/dt g_ed = g_ed V_d^ - V^b^ g_ed`` (eq. G4); ``Ad_g`` (6, 6), twists (6,)."""
    return Ad_g @ se3.ad(V_d) - se3.ad(V_b) @ Ad_g


def elastic_wrench(T: np.ndarray, T_d: np.ndarray, K_p: np.ndarray, K_R: np.ndarray) -> np.ndarray:
    """``f_G = (f_R, f_p)`` (6,) [N m, N] of eq. (G2) for poses ``T``, ``T_d`` (4, 4) and
    stiffnesses ``K_p``, ``K_R`` (3, 3), in the tip body frame."""
    R, p, R_d, p_d = T[:3, :3], T[:3, 3], T_d[:3, :3], T_d[:3, 3]
    f_p = R.T @ R_d @ K_p @ R_d.T @ (p - p_d)
    A = K_R @ R_d.T @ R
    f_R = vee3(A - A.T)  # (A - A^T) is skew: vee3 reads it exactly
    return np.concatenate([f_R, f_p])


class GeometricImpedanceController(CompiledStep, Controller):
    """Geometric impedance control on SE(3) [SPRCH, eq. (32)]: eqs. (G1)-(G6) of the module
    docstring, on the controller model's tip frame.

    Parameters
    ----------
    robot : the controller's model
    K_p : translational stiffness, scalar, (3,) diagonal or (3, 3) SPD [N/m], along the
        desired tip frame's axes (default ``2e4 1_3``)
    K_R : rotational stiffness, scalar, (3,) or (3, 3) SPD [N m] (default ``1e4 1_3``)
    K_d : twist-error damping, scalar, (6,) or (6, 6) SPD in ``(omega, v)`` order
        [N m s | N s] (default ``diag(1e4, 1e4, 1e4, 2e4, 2e4, 2e4)``)
    k_n : null-space posture bandwidth [1/s] >= 0, arms with more than 6 joints only (not in
        [SPRCH], whose law leaves the self-motion undamped): the term (G7)
        ``tau_N = M N (ddtheta_d + 2 k_n (dtheta_d - dtheta) + k_n^2 (theta_d - theta))`` with
        ``N = 1 - J^-1 J_b`` the dynamically consistent null-space projector, so that
        ``J_b M^-1 tau_N = 0`` (the tip does not feel it) and the self-motion follows the
        reference's joint trajectory, critically damped at ``k_n``. ``0`` switches it off.
        Robot-scaled default ``lam`` (docs/GAINS.md). With it on, the controller runs the
        compiled SPRCH kernel plus (G7) in numpy and is not offered to the compiled loop.

    Diagnostics: ``position_error`` (1,) ``|p - p_d|`` [m], ``rotation_error`` (1,) the angle
    of ``R_d^T R`` [rad], ``twist_error_norm`` (1,) ``|e_V|`` (mixed units).
    """

    name = "gic"

    #: The declared gains (:mod:`amgc.control.gains`).
    GAINS = GainSet(
        "gic",
        Gain("K_p", "matrix3", "spd", default=DEFAULT_KP, doc="translational stiffness [N/m]"),
        Gain("K_R", "matrix3", "spd", default=DEFAULT_KR, doc="rotational stiffness [N m]"),
        Gain("K_d", "matrix6", "spd", default=DEFAULT_KD, doc="twist-error damping [N m s | N s]"),
        Gain("k_n", "scalar", "nonnegative", default=DEFAULT_KN,
             doc="null-space posture bandwidth [1/s] (more than 6 joints)"),
    )
    GAINS = robot_scaled(GAINS)  # #11: robot-scaled defaults (control/defaults.py)

    def __init__(self, robot: Robot, K_p=None, K_R=None, K_d=None, k_n=None):
        g = self.GAINS.resolve(robot, K_p=K_p, K_R=K_R, K_d=K_d, k_n=k_n)
        super().__init__(robot)
        self.K_p, self.K_R, self.K_d = g["K_p"], g["K_R"], g["K_d"]
        self._posture_gain = np.zeros(1)  # k_n where (G7) acts, else 0 (the kernel's constant)
        self.k_n = float(g["k_n"])
        self._posture_data = robot.create_data()
        self._pinocchio: tuple | None = None  # (model, data, tip frame id): built on the reference path's first use
        self._des = robot.create_data()
        self._zero6 = np.zeros(6)
        self._diag = {
            "position_error": np.zeros(1),
            "rotation_error": np.zeros(1),
            "twist_error_norm": np.zeros(1),
        }
        self._attach_fast()

    # ------------------------------------------------------------------ compiled path
    def _bind_fast(self):
        from amgc.compiled import load

        kernels = load("benchmarks")
        if kernels is None:
            return None
        return kernels.bind_gic(self)

    @property
    def k_n(self) -> float:
        """Null-space posture bandwidth [1/s] (:meth:`posture_torque`)."""
        return self._k_n

    @k_n.setter
    def k_n(self, value) -> None:
        self._k_n = nonnegative_scalar("k_n", value)
        self._posture_gain[0] = self._k_n if self.posture_active else 0.0

    @property
    def posture_active(self) -> bool:
        """Whether the null-space posture term (G7) acts: more than 6 joints and ``k_n > 0``."""
        return self.robot.dof > 6 and self._k_n > 0.0

    def posture_torque(self, q, dq, q_d, dq_d, ddq_d) -> np.ndarray:
        """The null-space posture torque (G7) (n,) [N m]: ``M N a`` with
        ``a = ddtheta_d + 2 k_n (dtheta_d - dtheta) + k_n^2 (theta_d - theta)`` and
        ``N = 1 - J^-1 J_b`` (``J^-1`` the dynamically consistent inverse of the tip body
        Jacobian), so that ``J_b M^-1 tau_N = 0``."""
        data = self._posture_data
        J = self.robot.body_jacobian(q, data)
        M = self.robot.mass_matrix(q, data).copy()
        k = self.k_n
        a = np.asarray(ddq_d, float) + 2.0 * k * (np.asarray(dq_d, float) - dq) + k * k * (np.asarray(q_d, float) - q)
        Na = a - self.consistent_inverse(J, M) @ (J @ a)
        return M @ Na

    # ------------------------------------------------------------------ model terms
    @property
    def pin_model(self):
        """Pinocchio's model of the controller's robot (:func:`~amgc.model.pinocchio_bridge.to_pinocchio`),
        which the reference path evaluates; built, and Pinocchio imported, on first use (the
        compiled path never needs it: ~0.2 s of a study worker's start)."""
        return self._pinocchio_model()[0]

    def _pinocchio_model(self) -> tuple:
        """``(model, data, tip frame id)`` of :attr:`pin_model`."""
        if self._pinocchio is None:
            from amgc.model.pinocchio_bridge import to_pinocchio

            model = to_pinocchio(self.robot)
            self._pinocchio = (model, model.createData(), model.getFrameId("tip"))
        return self._pinocchio

    def _actual_terms(self, q: np.ndarray, dq: np.ndarray):
        """Tip pose (4, 4), ``J_b``, ``dJ_b`` (6, n) in our order, ``M``, ``C`` (n, n), ``G`` (n,)."""
        import pinocchio as pin

        m, d, f = self._pinocchio_model()
        pin.computeJointJacobiansTimeVariation(m, d, q, dq)  # also forward kinematics
        pin.updateFramePlacement(m, d, f)
        J = pin.getFrameJacobian(m, d, f, pin.LOCAL).reshape(6, -1)  # (6,) for one joint
        dJ = pin.getFrameJacobianTimeVariation(m, d, f, pin.LOCAL).reshape(6, -1)
        J = np.concatenate([J[3:], J[:3]])  # (linear, angular) -> (angular, linear)
        dJ = np.concatenate([dJ[3:], dJ[:3]])
        T = d.oMf[f].homogeneous.copy()
        M = pin.crba(m, d, q)  # armature on the diagonal; upper triangle filled
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(m, d, q, dq).copy()
        G = pin.computeGeneralizedGravity(m, d, q).copy()
        return T, J, dJ, M, C, G

    def desired_tip_motion(self, q_d: np.ndarray, dq_d: np.ndarray, ddq_d: np.ndarray):
        """Desired tip pose (4, 4), body twist ``V_d`` and body acceleration ``dV_d`` (6,)
        (eq. G1), by the package's recursions with gravity off."""
        robot, des = self.robot, self._des
        robot.forward_pass(q_d, dq_d, ddq_d, des, self._zero6)
        X_tip = robot.tip_adjoint_inverse
        return des.T_world_tip, X_tip @ des.V[-1], X_tip @ des.A[-1]

    @staticmethod
    def tip_reference(T, V_b, T_d, V_d, dV_d) -> tuple[np.ndarray, np.ndarray]:
        """``V*_d = Ad_{g_ed} V_d`` and ``dV*_d`` (6,) (eqs. G3-G4) for the actual and
        desired tip poses ``T``, ``T_d`` (4, 4), the actual body twist ``V_b`` and the desired
        body twist and acceleration ``V_d``, ``dV_d`` (6,)."""
        Ad_g = se3.Ad(se3.inverse(T) @ T_d)
        return Ad_g @ V_d, Ad_dot(Ad_g, V_d, V_b) @ V_d + Ad_g @ dV_d

    @staticmethod
    def consistent_inverse(J: np.ndarray, M: np.ndarray) -> np.ndarray:
        """Dynamically consistent inverse ``M^-1 J^T (J M^-1 J^T)^+`` (n, 6) of ``J`` (6, n),
        computed as ``L^-T (J L^-T)^+`` with ``M = L L^T``."""
        Lit = np.linalg.inv(np.linalg.cholesky(M)).T  # L^-T (n, n), n small
        return Lit @ np.linalg.pinv(J @ Lit)

    # ------------------------------------------------------------------ control law
    def compiled_tick(self):  # this class's kernel computes its step (control.base.CompiledTick)
        """The compiled kernel's tick: eqs. (G1)-(G6) and, on arms with more than 6 joints, the
        posture term (G7)."""
        return CompiledStep.compiled_tick(self)

    def step_reference(self, t, q, dq, q_d, dq_d, ddq_d):
        """:meth:`step` with Pinocchio's joint-space terms and numpy (the reference path)."""
        tau = self._sprch_reference(t, q, dq, q_d, dq_d, ddq_d)
        if self.posture_active:
            tau += self.posture_torque(np.asarray(q, float), np.asarray(dq, float), q_d, dq_d, ddq_d)
        return tau

    def _sprch_reference(self, t, q, dq, q_d, dq_d, ddq_d):
        """Eqs. (G1)-(G6) of [SPRCH] (no posture term), Pinocchio and numpy."""
        n = self.robot.dof
        q = as_array("q", q, (n,))
        dq = as_array("dq", dq, (n,))
        T, J, dJ, M, C, G = self._actual_terms(q, dq)
        T_d, V_d, dV_d = self.desired_tip_motion(q_d, dq_d, ddq_d)
        V_b = J @ dq
        V_ds, dV_ds = self.tip_reference(T, V_b, T_d, V_d, dV_d)  # (G3)-(G4)
        e_V = V_b - V_ds
        # (G2)
        f_G = elastic_wrench(T, T_d, self.K_p, self.K_R)
        # (G5)-(G6): J^T J^-T [M J^-1 dV*_d + (C - M J^-1 dJ) J^-1 V*_d] - J^T (f_G + K_d e_V) + G
        Jinv = self.consistent_inverse(J, M)
        u = Jinv @ V_ds
        w = M @ (Jinv @ dV_ds) + C @ u - M @ (Jinv @ (dJ @ u))
        self.tau[:] = J.T @ (Jinv.T @ w) - J.T @ (f_G + self.K_d @ e_V) + G
        d = self._diag
        d["position_error"][0] = np.linalg.norm(T[:3, 3] - T_d[:3, 3])
        d["rotation_error"][0] = np.linalg.norm(log_so3(T_d[:3, :3].T @ T[:3, :3]))
        d["twist_error_norm"][0] = np.linalg.norm(e_V)
        return self.tau

    def gains(self) -> dict:
        return {"K_p": self.K_p.tolist(), "K_R": self.K_R.tolist(), "K_d": self.K_d.tolist(), "k_n": self.k_n}
