"""The environment port at the tip: the required wrench on the environment, hybrid
motion/force selection in the task frame, and a force loop for any controller.

The environment is module ``n + 1`` of the chain (paper Fig. ``fig:interconnected``): the tip
body's required-wrench balance (eq. ``Fri``) receives, through its child port
``Ad^T_{T_{n,tip}^{-1}}``, the **required wrench on the environment** ``F^r_{n+1}``
(``(torque, force)`` in the tip frame, the wrench the robot must exert on the environment)
instead of a child body's ``F^r_{n+1}``; nothing else changes hands between modules. Since
``sum_i xi_i^T Ad^T ... F^r_{n+1} = J_b^T F^r_{n+1}``, the port adds exactly the tip
Jacobian transpose of the required environment wrench to the joint torques.

:class:`TipForceTask` computes ``F^r_{n+1}`` from the measured tip wrench (a
:class:`~amgc.sim.contact.ForceTorqueSensor` reading of the environment's wrench on the tip)
and the desired normal force ``f_d(t)`` (the robot pushing along ``-n``):

- ``mode="hybrid"``: ``f_cmd = f_d + k_f (f_d - f_m) + k_i int (f_d - f_m) dt`` along the normal
  (``f_m = n . R f_meas``, the measured normal force); in the motion directions the measured
  wrench enters the tip's balance: ``F^r_{n+1} = -S_m W_meas - f_cmd (0, n_t)`` (``S_m W`` the
  moment and the tangential force: the friction the robot must overcome, so the motion loop
  sees free space; ``compensate=False`` leaves it to the motion loop); and the motion selection ``S_m = 1 - S_f`` with
  ``S_f = diag(0_3, n_t n_t^T)`` (``n_t = R_tip^T n``) applied to the tip module's configuration
  error in the tip frame: ``eta_sel = Ad_{T_nt} S_m Ad_{T_nt^{-1}} eta`` replaces ``eta`` in its
  ``V^r`` and ``A^r`` (eqs. ``Vri`` and after): no position feedback along the normal at the
  tip (``dS/dt`` neglected: the tool's orientation is held).
- ``mode="impedance"``: no force measurement used: ``f_cmd = f_d`` (feed-forward); the
  contact force is set by the motion loop's stiffness and damping against the surface.

The integral is anti-windup clamped to ``|k_i I| <= windup`` [N] and advanced by the
time between calls (no state besides it).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from amgc._validation import as_array, nonnegative_scalar
from amgc.control.base import Controller
from amgc.errors import InputError


def smoothstep(x: np.ndarray | float) -> np.ndarray:
    """Quintic ``10 x^3 - 15 x^4 + 6 x^5`` clipped to [0, 1] and its first two derivatives
    (C2 ramps): returns ``(s, ds/dx, d2s/dx2)``."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    s = x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
    ds = 30.0 * x * x * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


#: Force loop defaults: proportional gain [-] and the integral rate [1/s] at a 1 kHz loop.
K_F_DEFAULT, K_I_DEFAULT = 0.2, 20.0
#: Largest integral rate times the control period (``k_i dt <= C_FORCE_DT``).
C_FORCE_DT = 0.02


def default_force_gains(dt: float = 1e-3) -> dict[str, float]:
    """The force loop's default gains for the control period ``dt`` [s]: ``k_f = 0.2`` and
    ``k_i = min(20, C_FORCE_DT/dt)`` 1/s. Both act on the measured force error, so they are
    dimensionless in the robot's size (the same on the 9.35 t 4R at 5 kN and on a 4 kg arm at
    10 N; docs/CONTACT.md): only the sampled integrator's rate is bounded, by the period, as
    the velocity loops' bandwidths are in :mod:`amgc.control.defaults`."""
    dt = float(dt)
    if not dt > 0.0:
        raise InputError(f"dt: expected a positive control period [s], got {dt!r}")
    return {"k_f": K_F_DEFAULT, "k_i": min(K_I_DEFAULT, C_FORCE_DT / dt)}


class ForceProfile:
    """Desired normal force ``f_d(t)`` [N]: 0 until ``t_start``, a quintic ramp to ``force``
    over ``ramp`` [s], then constant."""

    def __init__(self, force: float, t_start: float, ramp: float):
        self.force = nonnegative_scalar("force", force)
        self.t_start = nonnegative_scalar("t_start", t_start)
        self.ramp = nonnegative_scalar("ramp", ramp)

    @property
    def t_end(self) -> float:
        """End of the ramp [s]."""
        return self.t_start + self.ramp

    def __call__(self, t: float | np.ndarray) -> np.ndarray | float:
        t = np.asarray(t, dtype=float)
        if self.ramp == 0.0:
            out = np.where(t >= self.t_start, self.force, 0.0)
        else:
            out = self.force * smoothstep((t - self.t_start) / self.ramp)[0]
        return float(out) if out.ndim == 0 else out

    def as_dict(self) -> dict:
        return {"force": self.force, "t_start": self.t_start, "ramp": self.ramp}


class TipForceTask:
    """The environment port's law (module docstring).

    Parameters
    ----------
    normal : (3,) outward surface normal in the world frame (the task frame's third axis)
    force : ``f_d(t)`` [N], a callable (e.g. :class:`ForceProfile`) or a constant
    mode : ``"hybrid"`` (force loop on the measured wrench + motion selection at the tip)
        or ``"impedance"`` (desired force fed forward, no measurement)
    k_f : proportional force gain [-] (hybrid)
    k_i : integral force gain [1/s] (hybrid)
    windup : bound of the integral's contribution [N] (default: the largest desired force)
    select_motion : hybrid only: drop the tip module's normal position feedback (default True)
    compensate : hybrid only: return the measured wrench's motion-direction part (the
        tangential force and the moment, i.e. friction) in ``F^r_{n+1}`` (default True)
    """

    MODES = ("hybrid", "impedance")

    def __init__(self, normal, force: Callable[[float], float] | float, *, mode: str = "hybrid",
                 k_f: float = K_F_DEFAULT, k_i: float = K_I_DEFAULT, windup: float | None = None,
                 select_motion: bool = True, compensate: bool = True):
        n = as_array("normal", normal, (3,)).astype(float)
        if np.linalg.norm(n) < 1e-12:
            raise InputError(f"normal: expected a non-zero (3,) vector, got {n.tolist()}")
        self.normal = n / np.linalg.norm(n)
        fmax = getattr(force, "force", None)
        if not callable(force):
            fmax = value = nonnegative_scalar("force", force)
            force = lambda t, _v=value: _v
        self.force = force
        if mode not in self.MODES:
            raise InputError(f"mode: expected one of {list(self.MODES)}, got {mode!r}")
        self.mode = mode
        self.k_f = nonnegative_scalar("k_f", k_f)
        self.k_i = nonnegative_scalar("k_i", k_i)
        if windup is None:  # the largest desired force, when known
            self.windup = np.inf if fmax is None else float(fmax)
        else:
            self.windup = nonnegative_scalar("windup", windup)
        self.select_motion = bool(select_motion) and mode == "hybrid"
        self.compensate = bool(compensate) and mode == "hybrid"
        self.measured = np.zeros(6)
        self.reset()

    def reset(self) -> None:
        self._integral = 0.0
        self._t_prev: float | None = None
        self.measured = np.zeros(6)
        self.last_wrench = np.zeros(6)  # F^r_{n+1} of the last tick (tip frame)
        self.last = {"desired_normal_force": 0.0, "commanded_normal_force": 0.0, "measured_normal_force": 0.0}

    def observe(self, W_meas: np.ndarray) -> None:
        """The sensor's measured environment wrench on the tip ``(torque, force)`` (6,), tip frame."""
        self.measured = as_array("tip_wrench", W_meas, (6,)).copy()

    def measured_normal_force(self, T_tip: np.ndarray) -> float:
        return float(self.normal @ (T_tip[:3, :3] @ self.measured[3:]))

    def required_wrench(self, t: float, T_tip: np.ndarray) -> np.ndarray:
        """``F^r_{n+1}`` (6,) ``(torque, force)`` in the tip frame at time ``t`` [s] for the
        actual tip pose ``T_tip`` (4, 4): the robot pushes with ``f_cmd`` along ``-n``."""
        f_d = float(self.force(t))
        if self.mode == "hybrid":
            f_m = self.measured_normal_force(T_tip)
            err = f_d - f_m
            if self._t_prev is not None and t > self._t_prev:
                self._integral += err * (t - self._t_prev)
                if self.k_i > 0.0:
                    bound = self.windup / self.k_i
                    self._integral = float(np.clip(self._integral, -bound, bound))
            self._t_prev = t
            f_cmd = f_d + self.k_f * err + self.k_i * self._integral
        else:
            f_m = self.measured_normal_force(T_tip)
            f_cmd = f_d
        self.last = {"desired_normal_force": f_d, "commanded_normal_force": f_cmd, "measured_normal_force": f_m}
        n_t = T_tip[:3, :3].T @ self.normal
        F = np.zeros(6)
        if self.compensate and self.mode == "hybrid":  # S_m part: the measured wrench, returned
            F[:3] = -self.measured[:3]
            F[3:] = -(self.measured[3:] - n_t * (n_t @ self.measured[3:]))
        F[3:] -= f_cmd * n_t
        self.last_wrench = F.copy()
        return F

    def motion_projector(self, T_tip: np.ndarray, X_tip: np.ndarray) -> np.ndarray | None:
        """The projector (6, 6) in the last body's frame that removes the normal translation
        of the tip frame: ``Ad_{T_nt} S_m Ad_{T_nt^{-1}}`` with ``X_tip = Ad_{T_nt^{-1}}``;
        ``None`` when the motion is not selected (impedance mode)."""
        if not self.select_motion:
            return None
        n_t = T_tip[:3, :3].T @ self.normal
        S = np.eye(6)
        S[3:, 3:] -= np.outer(n_t, n_t)
        return np.linalg.solve(X_tip, S @ X_tip)

    def in_contact(self, T_tip: np.ndarray, threshold: float) -> bool:
        return abs(self.measured_normal_force(T_tip)) > threshold

    def gains(self) -> dict:
        return {"mode": self.mode, "k_f": self.k_f, "k_i": self.k_i, "windup": self.windup,
                "select_motion": self.select_motion, "compensate": self.compensate}


class TipPort:
    """Mixin: a controller with an environment port at its tip (``interaction`` a
    :class:`TipForceTask` or ``None``). ``set_interaction(task)`` connects it (assigning
    ``interaction`` does the same), ``observe_tip_wrench(W)`` hands it the sensor reading each
    tick (the closed loop does)."""

    _interaction: TipForceTask | None = None

    @property
    def interaction(self) -> TipForceTask | None:
        """The environment port's task, or ``None``; assigning it is :meth:`set_interaction`."""
        return self._interaction

    @interaction.setter
    def interaction(self, task: TipForceTask | None) -> None:
        self.set_interaction(task)

    def set_interaction(self, task: TipForceTask | None) -> None:
        if task is not None and not isinstance(task, TipForceTask):
            raise InputError(f"interaction: expected a TipForceTask or None, got {type(task).__name__}")
        self._interaction = task
        d = self._diag
        if task is not None:
            for k in ("desired_normal_force", "commanded_normal_force", "measured_normal_force"):
                d[k] = np.zeros(1)
            if "power_flow" in d and hasattr(self, "state"):  # eq:vpf at the port (closed loop)
                for k in self.PORT_FLOWS:
                    d[k] = np.full(1, np.nan)
        else:
            for k in self.PORT_FLOWS:
                d.pop(k, None)

    def reset(self) -> None:
        super().reset()
        if self.interaction is not None:
            self.interaction.reset()

    def observe_tip_wrench(self, W_meas: np.ndarray) -> None:
        if self.interaction is not None:
            self.interaction.observe(W_meas)

    def _record_interaction(self) -> None:
        for k, v in self.interaction.last.items():
            self._diag[k][0] = v

    #: Diagnostics of :meth:`observe_port_flow` (eq. ``eq:vpf`` at the port), [W].
    PORT_FLOWS = {"port_power_flow": "port", "module_power": "bodies", "joint_power": "joints",
                  "power_balance": "balance"}

    def observe_port_flow(self, F_actual: np.ndarray, W_env: np.ndarray, dq: np.ndarray) -> None:
        """The virtual power flows at the environment port and their sum over the modules
        (:func:`amgc.sim.contact.port_power_flows`), recorded as diagnostics when the
        controller keeps its power flows (``plant_wrench_diagnostics``); the closed loop calls
        it after :meth:`observe_plant_wrench` with the plant's wrenches including the
        environment's, the environment's wrench on the tip ``W_env`` (6,) and ``dq`` (n,)."""
        if "power_flow" not in self._diag or not hasattr(self, "state"):
            return
        from amgc.sim.contact import port_power_flows

        flows = port_power_flows(self, F_actual, W_env, dq)
        for key, name in self.PORT_FLOWS.items():
            self._diag.setdefault(key, np.zeros(1))[0] = flows[name]


class ForceLoopController(TipPort, Controller):
    """Any controller plus the environment port as an outer force loop:
    ``tau = inner(q, dq, ...) + J_b(q)^T F^r_{n+1}`` (the same port term MGC adds through its
    tip module). ``name`` is ``inner.name + "+force"``; benchmarks: GIC in impedance mode
    (its SE(3) stiffness sets the contact force), computed torque with the hybrid force loop."""

    def __init__(self, inner: Controller, task: TipForceTask):
        super().__init__(inner.robot)
        self.inner = inner
        self.name = f"{inner.name}+force"
        self._data = inner.robot.create_data()
        self._diag = dict(inner.diagnostics())
        self.set_interaction(task)

    def reset(self) -> None:
        self.inner.reset()
        self.interaction.reset()

    def step(self, t, q, dq, q_d, dq_d, ddq_d):
        tau = self.inner.step(t, q, dq, q_d, dq_d, ddq_d)
        robot = self.robot
        J = robot.body_jacobian(q, self._data)  # fills the kinematics
        F = self.interaction.required_wrench(t, self._data.T_world_tip)
        self.tau[:] = tau + J.T @ F
        self._diag.update(self.inner.diagnostics())
        self._record_interaction()
        return self.tau

    def gains(self) -> dict:
        return {**self.inner.gains(), "force": self.interaction.gains()}
