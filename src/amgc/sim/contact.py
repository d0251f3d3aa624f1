"""Contact with the environment: a flat surface touched by a spherical tip, and a 6-axis
force/torque sensor at the tip frame (docs/CONTACT.md).

The environment is one more module at the tip port (paper eq. ``Fi`` with body ``n + 1`` the
environment): it exerts the wrench ``F_ext`` on the tip, and the tip body's balance reads
``F_n = M_n A_n - ad^T_{V_n}(M_n V_n) - Ad^T_{T_{n,tip}^{-1}} F_ext``. Wrenches here are
``(torque, force)`` in the **tip frame**, twists ``(omega, v)`` (docs/BENCHMARK.md §1).

Geometry (both plants): a plane through ``point`` with unit normal ``normal`` pointing to the
robot's side, and a sphere of radius ``tip_radius`` centred at the tip frame's origin. The
penetration is ``delta = r - (p_tip - point) . n``; the contact point ``c = p_tip - r n``.

- MuJoCo (:func:`mjcf_contact_elements`): a box geom (the plate) whose top face is the plane,
  a sphere geom on the last body, and one explicit ``<pair>`` between them (no other
  collisions: both geoms have ``contype = conaffinity = 0``), ``condim = 3`` (normal force and
  two-dimensional sliding friction with the elliptic cone), ``friction = mu``,
  ``solref = (timeconst, dampratio)`` and ``solimp = (d0, dwidth, width, midpoint, power)``
  (MuJoCo's soft-constraint model: the reference acceleration ``-b v - k r`` with
  ``k = 1/(dwidth^2 timeconst^2 dampratio^2)``, ``b = 2/(dwidth timeconst)``).
- Native plant (:meth:`ContactSurface.penalty_wrench`): a compliant penalty surface,
  normal force ``f_n = max(0, k delta + b d(delta)/dt)`` for ``delta > 0`` (``k``
  ``stiffness`` [N/m], ``b`` ``damping`` [N s/m]; the max keeps the surface from pulling), and
  regularised Coulomb friction ``f_t = -mu f_n v_t / sqrt(|v_t|^2 + eps^2)`` on the slip
  velocity ``v_t`` of the contact point (``eps`` = ``friction_velocity`` [m/s]). Stored
  energy ``1/2 k delta^2`` for ``delta > 0``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from amgc._validation import as_array, nonnegative_scalar, positive_scalar
from amgc.errors import InputError


def _unit(name: str, v) -> np.ndarray:
    v = as_array(name, v, (3,)).astype(float)
    norm = float(np.linalg.norm(v))
    if norm < 1e-12:
        raise InputError(f"{name}: expected a non-zero (3,) vector, got {v.tolist()}")
    return v / norm


@dataclass(frozen=True)
class ContactSurface:
    """A flat surface touched by the tip sphere (see the module docstring).

    Parameters
    ----------
    point : (3,) a point of the surface, world frame [m]
    normal : (3,) outward normal (towards the robot), world frame (normalised here)
    friction : Coulomb coefficient ``mu`` (>= 0)
    tip_radius : radius ``r`` of the tip sphere [m], centred at the tip frame origin
    stiffness, damping : the native plant's penalty ``k`` [N/m] and ``b`` [N s/m]
    friction_velocity : ``eps`` [m/s] of the native plant's regularised friction
    solref : MuJoCo ``(timeconst [s], dampratio)``
    solimp : MuJoCo ``(d0, dwidth, width [m], midpoint, power)``
    half_size : half extents ``(a, b)`` [m] of the MuJoCo plate in its plane (thickness 5 cm)
    """

    point: np.ndarray
    normal: np.ndarray
    friction: float = 0.3
    tip_radius: float = 0.02
    stiffness: float = 1e7
    damping: float = 2e5
    friction_velocity: float = 1e-3
    solref: tuple[float, float] = (0.02, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    solreffriction: tuple[float, float] = (0.2, 1.0)
    half_size: tuple[float, float] = (2.0, 2.0)
    _frame: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "point", as_array("point", self.point, (3,)).astype(float).copy())
        n = _unit("normal", self.normal)
        set_(self, "normal", n)
        set_(self, "friction", nonnegative_scalar("friction", self.friction))
        set_(self, "tip_radius", positive_scalar("tip_radius", self.tip_radius))
        set_(self, "stiffness", positive_scalar("stiffness", self.stiffness))
        set_(self, "damping", nonnegative_scalar("damping", self.damping))
        set_(self, "friction_velocity", positive_scalar("friction_velocity", self.friction_velocity))
        solref = as_array("solref", self.solref, (2,))
        solimp = as_array("solimp", self.solimp, (5,))
        if solref[0] <= 0 or solref[1] <= 0:
            raise InputError(f"solref: expected (timeconst > 0, dampratio > 0), got {solref.tolist()}")
        set_(self, "solref", tuple(float(x) for x in solref))
        set_(self, "solimp", tuple(float(x) for x in solimp))
        set_(self, "solreffriction", tuple(float(x) for x in as_array("solreffriction", self.solreffriction, (2,))))
        set_(self, "half_size", tuple(float(positive_scalar("half_size", x)) for x in self.half_size))
        # surface frame: columns (u, w, n), u and w span the plane
        e = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = e - (e @ n) * n
        u /= np.linalg.norm(u)
        set_(self, "_frame", np.column_stack([u, np.cross(n, u), n]))

    @property
    def frame(self) -> np.ndarray:
        """Rotation (3, 3) of the surface frame: columns ``u, w`` in the plane, ``n`` last."""
        return self._frame.copy()

    # ------------------------------------------------------------------ geometry
    def penetration(self, p_tip: np.ndarray) -> float:
        """``delta = r - (p_tip - point) . n`` [m] (positive: in contact)."""
        return float(self.tip_radius - (p_tip - self.point) @ self.normal)

    def penetration_batch(self, p_tip: np.ndarray) -> np.ndarray:
        """``delta`` (N,) for tip positions (N, 3)."""
        return self.tip_radius - (np.asarray(p_tip) - self.point) @ self.normal

    # ------------------------------------------------------------------ penalty model
    def penalty_wrench(self, T_tip: np.ndarray, V_tip: np.ndarray) -> tuple[np.ndarray, float, float]:
        """The compliant surface's wrench on the tip ``(torque, force)`` (6,) in the tip frame,
        the normal force ``f_n`` [N] and the penetration ``delta`` [m], for the tip pose
        ``T_tip`` (4, 4) and its body twist ``V_tip`` (6,)."""
        R, p = T_tip[:3, :3], T_tip[:3, 3]
        n, r = self.normal, self.tip_radius
        delta = self.penetration(p)
        W = np.zeros(6)
        if delta <= 0.0:
            return W, 0.0, delta
        omega, v = R @ V_tip[:3], R @ V_tip[3:]  # world-frame angular and linear velocity of the tip
        arm = -r * n  # contact point relative to the tip
        v_c = v + np.cross(omega, arm)
        v_n = float(v_c @ n)
        f_n = self.stiffness * delta - self.damping * v_n  # d(delta)/dt = -v_n
        if f_n <= 0.0:
            return W, 0.0, delta
        v_t = v_c - v_n * n
        f_t = -self.friction * f_n * v_t / np.sqrt(v_t @ v_t + self.friction_velocity**2)
        f = f_n * n + f_t
        m = np.cross(arm, f)
        W[:3] = R.T @ m
        W[3:] = R.T @ f
        return W, f_n, delta

    def stored_energy(self, delta: np.ndarray) -> np.ndarray:
        """Penalty spring energy ``1/2 k max(delta, 0)^2`` [J]."""
        d = np.maximum(np.asarray(delta, dtype=float), 0.0)
        return 0.5 * self.stiffness * d * d

    def normal_force_of(self, T_tip: np.ndarray, W_tip: np.ndarray) -> float:
        """Normal component ``n . (R f)`` [N] of a tip wrench ``(torque, force)`` (6,)."""
        return float(self.normal @ (T_tip[:3, :3] @ W_tip[3:]))

    def as_dict(self) -> dict:
        return {
            "point": self.point.tolist(), "normal": self.normal.tolist(), "friction": self.friction,
            "tip_radius": self.tip_radius, "stiffness": self.stiffness, "damping": self.damping,
            "friction_velocity": self.friction_velocity, "solref": list(self.solref),
            "solimp": list(self.solimp),
        }


def mjcf_contact_elements(surface: ContactSurface) -> tuple[str, str, str]:
    """MJCF snippets ``(world_geom, tip_geom, contact_section)`` for ``surface``.

    The plate is a box of half thickness 2.5 cm whose top face is the surface plane; its
    frame is the surface frame (``u, w, n``). The tip sphere sits at the tip frame origin.
    """
    from amgc.sim.mjcf import _num, _vec, quat_wxyz

    R = surface._frame
    t = 0.025
    centre = surface.point - t * surface.normal
    a, b = surface.half_size
    world = (f'<geom name="plate" type="box" size="{_num(a)} {_num(b)} {_num(t)}" pos="{_vec(centre)}"'
             f' quat="{_vec(quat_wxyz(R))}" contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/>')
    tip = (f'<geom name="tip_sphere" type="sphere" size="{_num(surface.tip_radius)}" pos="POS"'
           ' contype="0" conaffinity="0" mass="0" rgba="0.9 0.3 0.2 1"/>')
    mu = surface.friction
    contact = (
        "  <contact>\n"
        f'    <pair geom1="tip_sphere" geom2="plate" condim="3" friction="{_num(mu)} {_num(mu)} 0 0 0"'
        f' solref="{_vec(surface.solref)}" solreffriction="{_vec(surface.solreffriction)}"'
        f' solimp="{_vec(surface.solimp)}"/>\n'
        "  </contact>"
    )
    return world, tip, contact


class ForceTorqueSensor:
    """A simulated 6-axis force/torque sensor at the tip frame.

    It measures the environment's wrench on the tip ``(torque, force)`` [N m, N] in the tip
    frame, adds zero-mean Gaussian noise of standard deviations ``noise_torque`` [N m] and
    ``noise_force`` [N] (per axis, seeded), and low-passes with a first-order filter of time
    constant ``time_constant`` [s] (0: none), discretised exactly at the control period:
    ``y_k = y_{k-1} + (1 - exp(-dt/tau)) (x_k - y_{k-1})``.
    """

    def __init__(self, noise_force: float = 0.0, noise_torque: float = 0.0, time_constant: float = 0.0,
                 seed: int = 0):
        self.noise_force = nonnegative_scalar("noise_force", noise_force)
        self.noise_torque = nonnegative_scalar("noise_torque", noise_torque)
        self.time_constant = nonnegative_scalar("time_constant", time_constant)
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._y: np.ndarray | None = None

    def measure(self, W_true: np.ndarray, dt: float) -> np.ndarray:
        """The measured wrench (6,) for the true wrench ``W_true`` (6,) over one period ``dt``."""
        x = np.array(W_true, dtype=float)
        if self.noise_force > 0.0 or self.noise_torque > 0.0:
            std = np.r_[np.full(3, self.noise_torque), np.full(3, self.noise_force)]
            x += std * self._rng.standard_normal(6)
        if self.time_constant == 0.0 or self._y is None:
            self._y = x
        else:
            self._y = self._y + (1.0 - np.exp(-dt / self.time_constant)) * (x - self._y)
        return self._y.copy()

    def as_dict(self) -> dict:
        return {"noise_force": self.noise_force, "noise_torque": self.noise_torque,
                "time_constant": self.time_constant, "seed": self.seed}


# ------------------------------------------------------------------ the port's wrenches and power
def add_environment_wrench(robot, data, W_env: np.ndarray) -> None:
    """Add the environment to the wrenches a plant's joints transmit (paper eq. ``Fi`` with the
    environment as the tip body's child): ``data.F`` (n, 6) of an inverse-dynamics pass at the
    plant's actual accelerations gets ``F_n -= Ad^T_{T_{n,tip}^{-1}} W_env`` and every parent
    the change through its child port, ``dF_i = Ad^T_{T_{i,i+1}^{-1}} dF_{i+1}``. ``W_env``
    (6,) is the environment's wrench on the tip ``(torque, force)``, tip frame."""
    dF = -(robot.tip_adjoint_inverse.T @ np.asarray(W_env, dtype=float))
    n = robot.dof
    data.F[n - 1] += dF
    for i in range(n - 2, -1, -1):
        dF = data.X[i + 1].T @ dF
        data.F[i] += dF


def port_power_flows(controller, F_actual: np.ndarray, W_env: np.ndarray, dq: np.ndarray) -> dict[str, float]:
    """The virtual power flows of eq. ``eq:vpf`` at the environment port and their sum over
    the modules of an MGC/AMGC ``controller`` after its tick [W].

    With ``dF_i = F^r_i - F_i``, ``dV_i = V^r_i - V_i`` (``F_actual`` (n, 6) the plant's
    transmitted wrenches with the environment, :func:`add_environment_wrench`), the
    environment port's ``dF_{n+1} = F^r_{n+1} - F_{n+1}`` (``F_{n+1} = -W_env``, the wrench
    the robot exerts on the environment) and ``dV_{n+1} = Ad_{T_{n,tip}^{-1}} dV_n``:

    - ``port``: ``p_{n+1} = <dF_{n+1}, dV_{n+1}>``, the boundary flow the paper's proof drops;
    - ``bodies``: ``sum_i <dB_i, dV_i>`` with ``dB_i = dF_i - Ad^T dF_{i+1}`` each body's own
      part of its balance (eq. ``Fri`` minus eq. ``Fi``);
    - ``joints``: ``sum_i (xi_i^T dF_i)(dtheta^r_i - dtheta_i)``, the joint ports;
    - ``residual``: ``sum_i <dF_i, r_i>``, the part eq. ``dthetar``'s residual ``r_i`` leaves;
    - ``balance``: ``bodies + port - joints - residual``: the internal flows ``p_i`` cancel
      between adjacent modules, so this is zero up to round-off when the environment port
      is the only boundary (tested).
    """
    robot, st, act = controller.robot, controller.state, controller._actual
    X_tip = robot.tip_adjoint_inverse
    task = controller.interaction
    dF = st.F_r - F_actual
    dV = st.V_r - act.V
    n = robot.dof
    dF_env = task.last_wrench + np.asarray(W_env, dtype=float)
    port = float(dF_env @ (X_tip @ dV[n - 1]))
    child = np.empty_like(dF)
    child[n - 1] = X_tip.T @ dF_env
    for i in range(n - 1):
        child[i] = act.X[i + 1].T @ dF[i + 1]
    bodies = float(np.einsum("ij,ij->", dF - child, dV))
    joints = float(np.einsum("ij,ij->i", robot.screws, dF) @ (st.dtheta_r - np.asarray(dq, dtype=float)))
    residual = float(np.einsum("ij,ij->", dF, st.residual))
    return {"port": port, "bodies": bodies, "joints": joints, "residual": residual,
            "balance": bodies + port - joints - residual}


# ------------------------------------------------------------------ energy and figures
def port_power(result) -> np.ndarray:
    """Power the robot delivers to the environment through the tip port, ``-<F_ext, V_tip>``
    (N,) [W], from a contact run's recorded wrench and tip twist."""
    d = result.diagnostics
    return -np.einsum("ij,ij->i", d["contact_wrench"], d["tip_twist"])


def energy_balance(result, plant_robot) -> dict[str, float]:
    """The tip port's energy balance of a contact run [J]:

    - ``actuator_work``: ``sum_k tau_k . (q_{k+1} - q_k)``, exact for the zero-order hold;
    - ``robot_energy_change``: ``E(T) - E(0)`` of ``plant_robot`` (kinetic + potential);
    - ``environment_work``: ``int -<F_ext, V_tip> dt`` (trapezoidal rule on the control grid);
    - ``residual``: ``actuator_work - robot_energy_change - environment_work`` (the integration
      error: zero up to the trapezoid's and RK4's errors).
    """
    from amgc.sim.plants import NativePlant

    t, q, dq, tau = result.t, result.q, result.dq, result.tau
    work = float(np.sum(np.einsum("ij,ij->i", tau[:-1], np.diff(q, axis=0))))
    plant = NativePlant(plant_robot)
    energies = []
    for k in (0, len(t) - 1):
        plant.reset(q[k], dq[k])
        energies.append(plant.energy())
    env = float(np.trapezoid(port_power(result), t))
    dE = energies[1] - energies[0]
    return {"actuator_work": work, "robot_energy_change": dE, "environment_work": env,
            "residual": work - dE - env}


def surface_axes(normal) -> tuple[np.ndarray, np.ndarray]:
    """In-plane unit vectors ``(u, w)`` of a surface with unit ``normal`` (3,), as in
    :attr:`ContactSurface.frame` (the figures' axes)."""
    n = np.asarray(normal, dtype=float)
    e = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = e - (e @ n) * n
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def plot_contact(result):
    """Three panels of a contact run: the normal force against the desired one, the tip's path
    in the surface (actual and desired, in the surface frame), and the power through the tip
    port with the environment's cumulative work."""
    task, d, t = result.meta["contact_task"], result.diagnostics, result.t
    u, w = surface_axes(task["normal"])
    p, pd = result.tip_position, result.tip_position_desired
    return plot_contact_signals(
        t, d["contact_normal_force"], result.desired_normal_force(), (p @ u, p @ w), (pd @ u, pd @ w),
        port_power(result), task["t_trace"],
        f"{result.meta.get('label', '')} on {result.meta.get('plant', '')}: {task['scenario']}")


def plot_contact_signals(t, f_n, f_d, path, path_d, power, t_trace: float, title: str, axes=None):
    """:func:`plot_contact` from the signals: time ``t`` (N,) [s], normal force ``f_n`` and
    desired ``f_d`` (N,) [N], the tip centre ``path = (u, w)`` and desired ``path_d`` in the
    surface frame (each (N,) [m], drawn from ``t_trace`` [s] on), the tip-port power (N,) [W]
    (also from a results file's thinned series). ``axes``: three axes to draw into (a row of
    a larger figure; ``title`` then heads the first), else a new figure."""
    import matplotlib.pyplot as plt

    t, power = np.asarray(t, dtype=float), np.asarray(power, dtype=float)
    if axes is None:
        fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    else:
        fig, ax = None, axes
    ax[0].plot(t, f_n, label="normal force")
    ax[0].plot(t, f_d, "--", label="desired")
    ax[0].set_xlabel("t [s]")
    ax[0].set_ylabel("f_n [N]")
    ax[0].legend()
    trace = t >= t_trace
    ax[1].plot(np.asarray(path[0])[trace], np.asarray(path[1])[trace], label="tip")
    ax[1].plot(np.asarray(path_d[0])[trace], np.asarray(path_d[1])[trace], "--", label="desired")
    ax[1].set_aspect("equal", adjustable="datalim")
    ax[1].set_xlabel("u [m]")
    ax[1].set_ylabel("w [m]")
    ax[1].set_title("path on the surface")
    ax[1].legend()
    ax[2].plot(t, power, label="-<F_ext, V_tip> [W]")
    ax2 = ax[2].twinx()
    ax2.plot(t, np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))]), "k:",
             label="work [J]")
    ax2.set_ylabel("work on the environment [J]")
    ax[2].set_xlabel("t [s]")
    ax[2].set_ylabel("tip-port power [W]")
    ax[2].legend(loc="upper left")
    if fig is None:
        ax[0].set_title(title, fontsize=9, loc="left")
        return None
    fig.suptitle(title)
    fig.tight_layout()
    return fig
