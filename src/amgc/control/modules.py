"""Control modules of MGC/AMGC (paper §3-§4): one object per rigid body and per joint.

A :class:`RigidBodyController` has two ports: it takes its body's measured twist (and pose)
and the desired pose/twist/acceleration of its body, and it produces its required wrench
``F^r_i`` from the child's required wrench, which is the only thing it receives from another
module. A :class:`JointController` takes the required twists of the two bodies it connects and
the required wrench of its child body and produces the joint torque.

Every per-tick number is written into preallocated rows of a :class:`ModuleState`, so a
control loop allocates nothing per module.
"""

from __future__ import annotations

import numpy as np

from amgc.dynamics.recursions import euler_poincare_wrench
from amgc.lie import se3
from amgc.lie.pseudo_inertia import spatial_from_pseudo
from amgc.model.modules import BodyModule, JointModule


class RigidBodyController:
    """Body ``i``'s geometric control law (paper eqs. ``e``, ``eq:log_error``, ``Ve``, ``Vri``,
    ``A^r``, ``Fri``; adaptive ``Fr_ad`` when the inertia estimate is supplied).

    Gains: ``Gamma`` (6,) diagonal of ``Gamma_i`` [1/s], ``Kv`` (6, 6) [N m s, N s], and
    ``Kz`` (6, 6), the weight of the configuration energy ``Psi_i = 1/2 eta^T Kz eta``
    (eq. ``eq:configuration_energy``; used only in the Lyapunov diagnostic).
    """

    def __init__(self, body: BodyModule, Gamma: np.ndarray, Kv: np.ndarray, Kz: np.ndarray):
        self.body = body
        self.Gamma = np.asarray(Gamma, dtype=float)
        self.Kv = np.asarray(Kv, dtype=float)
        self.Kz = np.asarray(Kz, dtype=float)
        self.M_nominal = body.spatial_inertia

    def required_motion(
        self,
        T: np.ndarray,
        V: np.ndarray,
        T_d: np.ndarray,
        V_d: np.ndarray,
        A_d: np.ndarray,
        out: "ModuleRow",
    ) -> None:
        """Configuration error and required twist/acceleration of the body.

        - ``e_i = (T^d_i)^{-1} T_i`` (eq. ``e``), ``eta_i = log(e_i)^vee`` (eq. ``eq:log_error``)
        - ``V^e_i = Ad_{e^{-1}} V^d_i - V_i`` (eq. ``Ve``)
        - ``V^r_i = Ad_{e^{-1}} V^d_i - Gamma eta_i`` (eq. ``Vri``)
        - ``A^r_i = Ad_{e^{-1}} A^d_i + [V^e_i, Ad_{e^{-1}} V^d_i] - Gamma eta_dot_i`` (after ``Vri``),
          with the exact ``eta_dot = -J_r(eta)^{-1} V^e`` (docs/BENCHMARK.md §2): ``d/dt e = -e (V^e)^``.
        """
        e = se3.inverse(T_d) @ T
        eta = se3.log(e)
        X_e_inv = se3.Ad_inv(e)
        V_d_here = X_e_inv @ V_d
        V_err = V_d_here - V
        eta_dot = -se3.right_jacobian_inv(eta) @ V_err
        out.eta[:] = eta
        out.V_e[:] = V_err
        out.V_r[:] = V_d_here - self.Gamma * eta
        out.A_r[:] = X_e_inv @ A_d + se3.bracket(V_err, V_d_here) - self.Gamma * eta_dot
        out.eta_dot[:] = eta_dot

    def select_motion(self, row: "ModuleRow", P: np.ndarray) -> None:
        """Hybrid motion/force selection (docs/CONTACT.md): replace ``eta`` by ``P eta`` in
        ``V^r = Ad V^d - Gamma eta`` and ``eta_dot`` by ``P eta_dot`` in ``A^r`` (``P`` (6, 6) a
        projector in this body's frame; ``row.eta`` keeps the full error for diagnostics)."""
        row.V_r[:] += self.Gamma * (row.eta - P @ row.eta)
        row.A_r[:] += self.Gamma * (row.eta_dot - P @ row.eta_dot)

    def required_wrench(
        self,
        V: np.ndarray,
        row: "ModuleRow",
        X_child: np.ndarray | None,
        F_r_child: np.ndarray | None,
        M: np.ndarray | None = None,
    ) -> None:
        """Required wrench (eq. ``Fri``; eq. ``Fr_ad`` with the estimate ``M = M_hat_i``):

        ``F^r_i = M A^r_i - ad_{V_i}^T (M V^r_i) + K_v (V^r_i - V_i) + Ad_{T_{i,i+1}^{-1}}^T F^r_{i+1}``.

        The child's required wrench arrives through ``X_child = Ad_{T_{i,i+1}^{-1}}`` (its port).
        """
        M = self.M_nominal if M is None else M
        F = euler_poincare_wrench(M, row.A_r, V, row.V_r) + self.Kv @ (row.V_r - V)
        if X_child is not None:
            F = F + X_child.T @ F_r_child
        row.F_r[:] = F

    def lyapunov(self, V: np.ndarray, row: "ModuleRow", M: np.ndarray | None = None) -> float:
        """``V_i = 1/2 ||V^r_i - V_i||^2_M + Psi_i(e_i)`` (eq. ``v_i``; the paper's ``||.||^2_M``
        with the factor 1/2 its derivative ``dV1`` assumes)."""
        M = self.M_nominal if M is None else M
        s = row.V_r - V
        return float(0.5 * s @ M @ s + 0.5 * row.eta @ self.Kz @ row.eta)


class JointController:
    """Joint ``i``'s module (eqs. ``dthetar``, ``Jri``, ``tau_i``).

    ``k_a`` [N m s/rad] is the joint velocity gain; ``I_m`` comes from the joint module.
    """

    def __init__(self, joint: JointModule, screw: np.ndarray, k_a: float):
        self.joint = joint
        self.screw = np.asarray(screw, dtype=float)
        self._screw_norm2 = float(self.screw @ self.screw)
        self.k_a = float(k_a)

    def required_joint_velocity(
        self,
        V_r: np.ndarray,
        A_r: np.ndarray,
        X: np.ndarray,
        V_r_parent: np.ndarray,
        A_r_parent: np.ndarray,
        dtheta: float,
        row: "ModuleRow",
    ) -> None:
        """Required joint velocity and its exact derivative (eq. ``dthetar``, docs/BENCHMARK.md §2):

        ``xi_i dtheta^r_i = V^r_i - Ad_{T_{i-1,i}^{-1}} V^r_{i-1}`` solved by least squares,
        ``dtheta^r = xi^T w / xi^T xi`` with ``w`` the right side; the residual
        ``w - xi dtheta^r`` is kept as a diagnostic. With ``d/dt (X W) = X W' - [xi dtheta, X W]``
        (``X`` moves with the actual joint), ``ddtheta^r = xi^T (A^r_i - X A^r_{i-1}
        + [xi dtheta_i, X V^r_{i-1}]) / xi^T xi``.
        """
        XV = X @ V_r_parent
        w = V_r - XV
        dth_r = float(self.screw @ w) / self._screw_norm2
        w_dot = A_r - X @ A_r_parent + se3.bracket(self.screw * dtheta, XV)
        row.dtheta_r = dth_r
        row.ddtheta_r = float(self.screw @ w_dot) / self._screw_norm2
        row.residual[:] = w - self.screw * dth_r

    def torque(self, row: "ModuleRow", dtheta: float) -> float:
        """``tau_i = xi_i^T F^r_i + J^r_i`` (eq. ``tau_i``), ``J^r_i = I_m ddtheta^r +
        k_a (dtheta^r - dtheta)`` (eq. ``Jri``)."""
        J_r = self.joint.armature * row.ddtheta_r + self.k_a * (row.dtheta_r - dtheta)
        return float(self.screw @ row.F_r) + J_r

    def lyapunov(self, row: "ModuleRow", dtheta: float) -> float:
        """``V_ai = 1/2 I_m (dtheta^r - dtheta)^2`` (eq. ``Va``)."""
        return 0.5 * self.joint.armature * (row.dtheta_r - dtheta) ** 2


class ModuleRow:
    """Views into one module's row of :class:`ModuleState` (no copies)."""

    __slots__ = ("_s", "_i", "eta", "eta_dot", "V_e", "V_r", "A_r", "F_r", "residual")

    def __init__(self, state: "ModuleState", i: int):
        self._s, self._i = state, i
        self.eta = state.eta[i]
        self.eta_dot = state.eta_dot[i]
        self.V_e = state.V_e[i]
        self.V_r = state.V_r[i]
        self.A_r = state.A_r[i]
        self.F_r = state.F_r[i]
        self.residual = state.residual[i]

    @property
    def dtheta_r(self) -> float:
        return float(self._s.dtheta_r[self._i])

    @dtheta_r.setter
    def dtheta_r(self, value: float) -> None:
        self._s.dtheta_r[self._i] = value

    @property
    def ddtheta_r(self) -> float:
        return float(self._s.ddtheta_r[self._i])

    @ddtheta_r.setter
    def ddtheta_r(self, value: float) -> None:
        self._s.ddtheta_r[self._i] = value


class ModuleState:
    """Per-tick quantities of all modules, (n, ...) arrays reused across ticks."""

    def __init__(self, n: int):
        self.eta = np.zeros((n, 6))
        self.eta_dot = np.zeros((n, 6))
        self.V_e = np.zeros((n, 6))
        self.V_r = np.zeros((n, 6))
        self.A_r = np.zeros((n, 6))
        self.F_r = np.zeros((n, 6))
        self.residual = np.zeros((n, 6))
        self.dtheta_r = np.zeros(n)
        self.ddtheta_r = np.zeros(n)
        self.rows = [ModuleRow(self, i) for i in range(n)]


def spatial_inertia_of(L_hat: np.ndarray) -> np.ndarray:
    """``M_hat = f^{-1}(L_hat)`` (the one-to-one map of paper §4)."""
    return spatial_from_pseudo(L_hat)
