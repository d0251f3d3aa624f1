"""Virtual Decomposition Control (VDC) of a serial chain: a non-adaptive benchmark.

Sources
-------
- [Zhu] W.-H. Zhu, *Virtual Decomposition Control: Toward Hyper Degrees of Freedom Robots*,
  Springer, 2010 (Ch. 2-3: rigid-body dynamics in body frames, required velocities,
  virtual power flows, the serial-chain control law).
- [HKPM] J.-P. Humaloja, J. Koivumäki, L. Paunonen, J. Mattila, "Decentralized
  stabilization of ..." (VDC of serial manipulators), IEEE Trans. Automatic Control 67(5),
  2021 (full title to be checked against the paper; the form used here: joint-space
  required velocity, required twists and wrenches by the recursions below).

Conventions are the package's (docs/BENCHMARK.md §1): body twists ``V = (omega, v)``, wrenches
``F = (tau, f)``, ``X_i = Ad_{T_{i-1,i}^{-1}}`` (from the **actual** configuration),
spatial inertias ``M_i`` about the body-frame origin. [Zhu] orders twists ``(v, omega)``;
every block below is permuted to ``(omega, v)``.

Control law (one tick), ``i = 1..n``:

(VDC1) required joint velocity and its derivative, ``lambda`` (n,) [1/s]::

       dtheta_r  = dtheta_d  + lambda (theta_d  - theta)
       ddtheta_r = ddtheta_d + lambda (dtheta_d - dtheta)

(VDC2) required twists (twist recursion driven by ``dtheta_r``), base ``V_r,0 = 0``::

       V_r,i = X_i V_r,i-1 + xi_i dtheta_r,i

(VDC3) their exact time derivatives (``dX_i/dt = -ad_{xi_i dtheta_i} X_i`` with the
       **actual** joint rate), base ``dV_r,0 = A_0 = (0, -g)``::

       dV_r,i = X_i dV_r,i-1 - [xi_i dtheta_i, X_i V_r,i-1] + xi_i ddtheta_r,i

       Gravity enters **only** through ``A_0`` (Featherstone's device, as in the plant's
       recursions), so no separate gravity term ``G_i`` is added in (VDC4).

(VDC4) required net wrench of body ``i`` (``K_i`` (6, 6) [N m s, N s])::

       F*_r,i = M_i dV_r,i + C_i(omega_i) V_r,i + K_i (V_r,i - V_i)

(VDC5) required wrench at the origin of frame ``i`` (wrench recursion, tip to base)::

       F_r,i = F*_r,i + X_{i+1}^T F_r,i+1          (F_r,n+1 = 0)

(VDC6) joint torque (``I_m`` the model's armature, ``k_a >= 0`` [N m s])::

       tau_i = xi_i^T F_r,i + I_m,i ddtheta_r,i + k_a,i (dtheta_r,i - dtheta_i)

The Coriolis/centrifugal matrix ``C_i``
----------------------------------------
The stability argument of VDC (virtual power flows, [Zhu] Ch. 3) needs a matrix ``C`` with
(a) ``C V = -ad_V^T (M V)`` along the body's own twist ``V`` (so that ``M dV + C V`` is the
Euler-Poincaré net wrench of the body) and (b) ``C`` skew-symmetric (so that
``d/dt 1/2 e^T M e = e^T (M de + C e)`` for ``e = V_r - V``, ``M`` constant in body axes).

``coriolis="zhu"`` (default): [Zhu]'s ``C_A(omega_A)``, which depends only on the angular
velocity and holds for a body frame at **any** origin (the COM at ``c`` in body axes, mass
``m``, rotational inertia ``I_c`` about the COM). Permuted to ``(omega, v)``::

       C(omega) = [[ omega^ I_c + I_c omega^ - m c^ omega^ c^ ,  m c^ omega^ ],
                   [ -m omega^ c^                              ,  m omega^    ]]

  Check of (a): the force row is ``m omega x (v - c x omega)``; the torque row is
  ``omega x I_c omega - m c x (omega x (c x omega)) + m c x (omega x v)``, and with
  ``I_O = I_c - m c^ c^`` the Jacobi identity gives
  ``omega x (c x (c x omega)) = c x (omega x (c x omega))``, so it equals the torque of
  ``-ad_V^T (M V)``. Check of (b): every diagonal block is skew
  (``(omega^ I_c)^T = -I_c omega^``, ``(c^ omega^ c^)^T = -c^ omega^ c^``) and the
  off-diagonal blocks are minus each other's transpose.

``coriolis="lie"``: the frame-free choice ``C(V) = M ad_V - ad_V^T M`` (uses ``v`` as well
as ``omega``): (a) holds because ``ad_V V = 0``, (b) because
``(M ad_V - ad_V^T M)^T = ad_V^T M - M ad_V``.

Both satisfy (a) and (b); their difference ``D`` is skew with ``D(V) V = 0``, so it changes
only the transient (``D(V) V_r = D(V)(V_r - V)``), never the feed-forward at ``V_r = V``.

Default gains (for the benchmark heavy-duty 4R, 9350 kg; re-tune for other robots):
``K_i = 2000 1_6`` is MGC's body-level ``Kv`` (paper §Results), so both controllers damp
every body's twist error equally; ``lambda = 5 1/s`` then makes the joint-error loop faster
than the ``K``-limited velocity loop (rates of ``sum_i J_i^T K_i J_i`` against the joint
inertia: 1.1-1.3 1/s for the three heavy modes at the check configuration), so the
tip converges smoothly and monotonically: from the benchmark check configuration
``(-10, 70, -90, -70) deg`` to ``(2.60, 55.81, -80.19, -65.62) deg`` the tip error falls
from 1.37 m to 0.06 m in 3 s (``lambda = 2``: 0.10 m; ``lambda = 2, K = 2e4 1_6``: 0.004 m), with an
initial torque step (besides gravity) of about 74 kN m on the slew joint. ``k_a = 0`` as
in MGC's paper settings.

Feed-forward exactness: with a perfect model and ``theta = theta_d``,
``dtheta = dtheta_d`` we get ``dtheta_r = dtheta``, ``V_r,i = V_i``, ``dV_r,i`` = the
plant's body accelerations for ``ddtheta_d`` (gravity included), so
``F*_r,i = M_i A_i - ad_{V_i}^T M_i V_i`` and ``tau`` equals the inverse dynamics of the
desired motion (armature included).

Two paths: ``step`` runs :func:`amgc.compiled.benchmarks.vdc_kernel` (the equations above
as compiled stages, one call per tick); ``step_reference`` is the pure-numpy reference, used
when ``AMGC_DISABLE_JIT=1`` and for any tick the kernel refuses (bad input: it raises the
reference's errors). Both agree to ~1e-15 (tests/control/test_fast_benchmarks.py).
``tau``, ``dq_r``, ``ddq_r``, ``V_r``, ``A_r``, ``F_r``, the gains ``lam``, ``Kv``, ``k_a`` and the
diagnostics are views into the compiled path's buffers, current after every tick whichever
path ran (``coriolis`` is read when the controller is built).
"""

from __future__ import annotations

import numpy as np

from amgc._validation import as_array
from amgc.control.base import CompiledStep, Controller
from amgc.control.defaults import robot_scaled
from amgc.control.gains import Gain, GainSet
from amgc.dynamics.recursions import acceleration_recursion
from amgc.lie import se3
from amgc.lie.so3 import hat3
from amgc.model.robot import Robot

#: Default ``lambda`` [1/s]: required-velocity bandwidth on the joint position error.
DEFAULT_LAMBDA = 5.0
#: Default ``K_i = k_v 1_6`` (the same body-level velocity gain as MGC's ``Kv``).
DEFAULT_KV = 2000.0

_CORIOLIS = ("zhu", "lie")


def zhu_coriolis(M: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """[Zhu]'s skew-symmetric ``C(omega)`` (6, 6) in ``(omega, v)`` order for the spatial
    inertia ``M`` (6, 6) about the frame origin and angular velocity ``omega`` (3,) [rad/s]
    (module docstring). ``C(omega) V = -ad_V^T (M V)`` for ``V = (omega, v)``."""
    m = M[3, 3]
    # M = [[I_O, m c^], [-m c^, m 1]], I_O = I_c - m c^ c^ (a massless body: c^ = 0, I_c = I_O).
    c_hat = M[:3, 3:] / m if m > 0.0 else np.zeros((3, 3))
    I_c = M[:3, :3] + m * (c_hat @ c_hat)
    W = hat3(omega)
    C = np.empty((6, 6))
    C[:3, :3] = W @ I_c + I_c @ W - m * (c_hat @ W @ c_hat)
    C[:3, 3:] = m * (c_hat @ W)
    C[3:, :3] = -m * (W @ c_hat)
    C[3:, 3:] = m * W
    return C


def lie_coriolis(M: np.ndarray, V: np.ndarray) -> np.ndarray:
    """The skew-symmetric ``C(V) = M ad_V - ad_V^T M`` (6, 6); ``C(V) V = -ad_V^T (M V)``."""
    A = se3.ad(V)
    return M @ A - A.T @ M


class VirtualDecompositionController(CompiledStep, Controller):
    """VDC ([Zhu], [HKPM]): eqs. (VDC1)-(VDC6) of the module docstring. Non-adaptive.

    Parameters
    ----------
    robot : the controller's model (its inertias, armature and gravity are used)
    lam : ``lambda``, scalar or (n,) [1/s] > 0 (default 5)
    Kv : ``K_i``, scalar (``k 1_6``), (6,) diagonal, (6, 6) or (n, 6, 6) symmetric positive
        definite [N m s (angular block), N s (linear block)] (default ``2000 1_6``, MGC's ``Kv``)
    k_a : joint velocity gain, scalar or (n,) >= 0 [N m s or N s] (default 0)
    coriolis : ``"zhu"`` (default, [Zhu]'s ``C(omega)``) or ``"lie"`` (``M ad_V - ad_V^T M``)

    Diagnostics: ``joint_error_norm`` (1,) ``|theta_d - theta|`` [rad/m], ``twist_error_norm``
    (n,) ``|V_r,i - V_i|`` (mixed units), ``required_velocity_error`` (n,)
    ``dtheta_r - dtheta``.
    """

    name = "vdc"

    #: The declared gains (:mod:`amgc.control.gains`).
    GAINS = GainSet(
        "vdc",
        Gain("lam", "joint", "positive", default=DEFAULT_LAMBDA, doc="required-velocity bandwidth [1/s]"),
        Gain("Kv", "body_matrix6", "spd", default=DEFAULT_KV, doc="K_i [N m s | N s]"),
        Gain("k_a", "joint", "nonnegative", default=0.0, doc="joint velocity gain [N m s]"),
        Gain("coriolis", "choice", choices=_CORIOLIS, default="zhu"),
    )
    GAINS = robot_scaled(GAINS)  # #11: robot-scaled defaults (control/defaults.py)

    def __init__(
        self,
        robot: Robot,
        lam: float | np.ndarray | None = None,
        Kv: float | np.ndarray | None = None,
        k_a: float | np.ndarray | None = None,
        *,
        coriolis: str | None = None,
    ):
        g = self.GAINS.resolve(robot, lam=lam, Kv=Kv, k_a=k_a, coriolis=coriolis)
        super().__init__(robot)
        n = robot.dof
        self.lam, self.Kv, self.k_a, self.coriolis = g["lam"], g["Kv"], g["k_a"], g["coriolis"]
        self._M = robot.spatial_inertias
        self._screws = robot.screws
        self._armature = robot.armature
        self._A0 = robot.base_acceleration
        self._act = robot.create_data()
        self._zero = np.zeros(n)
        self.dq_r = np.zeros(n)
        self.ddq_r = np.zeros(n)
        self.V_r = np.zeros((n, 6))
        self.A_r = np.zeros((n, 6))
        self.F_r = np.zeros((n, 6))
        self._diag = {
            "joint_error_norm": np.zeros(1),
            "twist_error_norm": np.zeros(n),
            "required_velocity_error": np.zeros(n),
        }
        self._attach_fast()

    # ------------------------------------------------------------------ compiled path
    def _bind_fast(self):
        from amgc.compiled import load

        kernels = load("benchmarks")
        return None if kernels is None else kernels.bind_vdc(self)

    # ------------------------------------------------------------------ control law
    def _C(self, i: int, V: np.ndarray) -> np.ndarray:
        if self.coriolis == "zhu":
            return zhu_coriolis(self._M[i], V[:3])
        return lie_coriolis(self._M[i], V)

    #: This class's compiled kernel computes its ``step_reference`` (control.base.CompiledTick).
    compiled_tick = CompiledStep.compiled_tick

    def step_reference(self, t, q, dq, q_d, dq_d, ddq_d):
        """:meth:`step` in pure numpy (the reference path)."""
        robot, act = self.robot, self._act
        n = robot.dof
        q = as_array("q", q, (n,))
        dq = as_array("dq", dq, (n,))
        # (VDC1) required joint velocity and acceleration.
        e = q_d - q
        np.add(dq_d, self.lam * e, out=self.dq_r)
        np.add(ddq_d, self.lam * (dq_d - dq), out=self.ddq_r)
        # Actual pass: X_i and V_i from the measured state (A unused).
        robot.forward_pass(q, dq, self._zero, act, np.zeros(6))
        # (VDC2)-(VDC3) required twists and their exact derivatives, base to tip.
        V_p, A_p = np.zeros(6), self._A0
        for i in range(n):
            X, xi = act.X[i], self._screws[i]
            self.V_r[i] = X @ V_p + xi * self.dq_r[i]
            self.A_r[i] = acceleration_recursion(X, A_p, V_p, xi, dq[i], self.ddq_r[i])
            V_p, A_p = self.V_r[i], self.A_r[i]
        # (VDC4)-(VDC6) required wrenches tip to base, then joint torques.
        for i in range(n - 1, -1, -1):
            Vr, V = self.V_r[i], act.V[i]
            F = self._M[i] @ self.A_r[i] + self._C(i, V) @ Vr + self.Kv[i] @ (Vr - V)
            if i + 1 < n:
                F = F + act.X[i + 1].T @ self.F_r[i + 1]
            self.F_r[i] = F
            self.tau[i] = (
                self._screws[i] @ F
                + self._armature[i] * self.ddq_r[i]
                + self.k_a[i] * (self.dq_r[i] - dq[i])
            )
        d = self._diag
        d["joint_error_norm"][0] = np.linalg.norm(e)
        d["twist_error_norm"][:] = np.linalg.norm(self.V_r - act.V, axis=1)
        np.subtract(self.dq_r, dq, out=d["required_velocity_error"])
        return self.tau

    def gains(self) -> dict:
        n = self.robot.dof
        Kv = self.Kv
        same = all(np.array_equal(Kv[0], Kv[i]) for i in range(n))
        return {
            "lam": self.lam.tolist(),
            "Kv": (Kv[0].tolist() if same else Kv.tolist()),
            "k_a": self.k_a.tolist(),
            "coriolis": self.coriolis,
        }
