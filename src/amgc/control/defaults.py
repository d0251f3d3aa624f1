"""Robot-scaled default gains for every controller (docs/GAINS.md has the derivation).

A controller calls :func:`fill_defaults` for the gains its caller did not give. The benchmark
heavy-duty 4R (:func:`amgc.model.home.is_benchmark_4r`) gets the paper's gains, exactly as
before (the reproduction does not change by a digit); every other robot gets gains scaled by
its own inertia, reach and control period:

- bandwidths [1/s]: ``kappa = min(N_ARM sqrt(g/l), C_DT/dt)`` for the velocity loop and
  ``lam = kappa/2`` for the position loop (``l`` = :func:`amgc.model.home.reach`,
  ``g = |gravity|`` or 9.81 without gravity; ``N_ARM = 6``, ``C_DT = 0.05``);
- body-level velocity gains ``K_v,i = kappa M_i`` and joint-level ``k_a,i = kappa I_m,i``, so
  that the joint-space damping is ``kappa M(q)`` at every ``q`` (for MGC, AMGC, VDC): one
  velocity bandwidth for a 50 g wrist and a 500 kg shoulder alike;
- joint-space laws (CTC, Slotine-Li, Lee-Kwon-Park): ``k_p = lam^2``, ``k_d = 2 lam`` (CTC),
  ``Lambda = lam`` and a scalar ``K_v = k 1_6`` with ``k`` chosen so that the fastest mode of
  ``M(q_home)^-1 sum_i J_i^T K_v J_i`` is ``kappa``;
- task-space GIC: ``K_d = 2 kappa Abar^+``, ``K_p = lam kappa Abar_vv^+`` and ``K_R`` whose
  small-angle stiffness ``tr(K_R) 1 - K_R`` is ``lam kappa Abar_ww^+`` (:func:`rotational_gain`),
  with ``Abar`` the tip mobility ``J M^-1 J^T`` averaged over the default reference (so
  ``Abar^+`` is the harmonic mean of the tip's operational inertias, and ``Abar_vv^+``,
  ``Abar_ww^+`` the inertias of a pure translation / rotation; made positive definite where the
  arm cannot move); the null-space posture bandwidth ``k_n = lam`` (more than 6 joints);
- adaptation gains: ``gamma`` has units of energy, so it is the paper's value scaled by the
  arm's potential-energy scale ``E = m g l`` relative to the 4R's (AMGC, Lee-Kwon-Park); the
  Euclidean Slotine-Li update couples with the velocity loop as an oscillator of frequency
  ``w_a = sqrt(lambda_max(Y^T M^-1 Y)/gamma)`` (``Y`` the static joint-torque regressor at
  home), which the discrete update keeps stable only for ``w_a dt`` well below 1:
  ``gamma = lambda_max(Y^T M^-1 Y) (dt/C_ADAPT)^2`` with ``C_ADAPT = 0.1`` (1.2e-4 on the 4R,
  whose paper-scale value is 1e-4). ``sigma`` (a rate) is the paper's.

``dt`` is the control period [s]: a controller that has none uses :data:`DEFAULT_DT` (1 ms,
the closed loop's default); :func:`amgc.control.registry.make_controller` passes the run's.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from amgc.model.home import default_home, is_benchmark_4r, reach
from amgc.model.robot import Robot

#: Control period assumed when a controller is given none [s].
DEFAULT_DT = 1e-3
#: Velocity bandwidth as a multiple of the arm's pendulum frequency ``sqrt(g/l)``.
N_ARM = 6.0
#: Largest velocity bandwidth times the control period (discrete pole ``1 - kappa dt >= 0.95``).
C_DT = 0.05
#: Slotine-Li: the adaptation loop's frequency ``sqrt(lambda_max(Y^T M^-1 Y)/gamma)`` times dt.
C_ADAPT = 0.1
#: Position bandwidth over velocity bandwidth.
POSITION_RATIO = 0.5



def bandwidths(robot: Robot, dt: float = DEFAULT_DT) -> tuple[float, float]:
    """``(kappa, lam)``: velocity- and position-loop bandwidths [1/s] for ``robot`` at ``dt``."""
    g = float(np.linalg.norm(robot.gravity)) or 9.81
    kappa = min(N_ARM * np.sqrt(g / reach(robot)), C_DT / float(dt))
    return kappa, POSITION_RATIO * kappa


def _energy(robot: Robot) -> float:
    """Potential-energy scale ``m g l`` [J]."""
    g = float(np.linalg.norm(robot.gravity)) or 9.81
    return robot.total_mass * g * reach(robot)


@lru_cache(maxsize=1)
def _ref_energy() -> float:
    from amgc.model.robots import heavy_duty_4r

    return _energy(heavy_duty_4r())


def _body_jacobians(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Body Jacobians ``J_i`` (n, 6, n) of every body frame at ``q``."""
    from amgc.lie import se3

    data = robot.kinematics(q, robot.create_data())
    n = robot.dof
    J = np.zeros((n, 6, n))
    for i in range(n):
        T_inv = se3.inverse(data.T_world[i])
        for j in range(i + 1):
            J[i, :, j] = se3.Ad(T_inv @ data.T_world[j]) @ robot.screws[j]
    return J


def _home(robot: Robot) -> np.ndarray:
    return default_home(robot)  # cached on the robot


def _joint_space_kv(robot: Robot, kappa: float) -> float:
    """Scalar ``k`` with ``lambda_max(M^-1 sum J_i^T (k 1) J_i) = kappa`` at home."""
    q = _home(robot)
    J = _body_jacobians(robot, q)
    D1 = np.einsum("kai,kaj->ij", J, J)
    M = robot.mass_matrix(q)
    fastest = float(np.max(np.real(np.linalg.eigvals(np.linalg.solve(M, D1)))))
    return kappa / fastest


def _spd_inverse(A: np.ndarray) -> np.ndarray:
    """``A^+`` (k, k) of a symmetric PSD ``A`` made positive definite: on the directions ``A``
    does not reach (eigenvalues below ``1e-10`` of the largest: the tip motions an arm with
    fewer than 6 joints cannot make) it is ``1e-3`` of its smallest eigenvalue on the others.
    The added gain acts only where the arm cannot move at home, and is small next to every gain
    it has there, so it cannot leak a large gain into other joints as the arm moves."""
    w, U = np.linalg.eigh(0.5 * (A + A.T))
    reached = w > 1e-10 * max(float(w.max()), 1e-300)
    inv = np.zeros_like(w)
    inv[reached] = 1.0 / w[reached]
    inv[~reached] = 1e-3 * inv[reached].min()
    return (U * inv) @ U.T


#: Configurations of the default reference (one period) over which GIC's mobility is averaged.
GIC_SAMPLES = 21


def _reference_samples(robot: Robot) -> list[np.ndarray]:
    """``GIC_SAMPLES`` joint configurations (n,) of the robot's default reference over one
    period (the home alone if that reference cannot be made)."""
    from amgc.errors import WorkspaceError
    from amgc.sim.references import default_reference, default_reference_name

    try:  # a coarse ODE grid is enough for an average
        coarse = {"ode_step": 0.02} if default_reference_name(robot).endswith("circle") else {}
        ref = default_reference(robot, **coarse)
        ts = np.linspace(0.0, float(getattr(ref, "period", 10.0)), GIC_SAMPLES)
        return [np.asarray(ref.joint(t)[0], dtype=float) for t in ts]
    except WorkspaceError:
        return [_home(robot)]


def _operational_inertias(robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """GIC's inertia scales from the tip mobility ``A(q) = J M^-1 J^T`` (tip body Jacobian,
    ``(omega, v)`` order) averaged over the default reference, ``Abar`` (the harmonic mean of
    the operational inertias ``A(q)^+``): ``Abar^+`` (6, 6) and the inverses of its angular and
    linear blocks ``Abar_ww^+``, ``Abar_vv^+`` (3, 3), the inertias felt by a pure rotation /
    translation with the other free (``J_v^T A_vv^-1 J_v <= M``).

    Why the average: a constant task-space gain shaped by ``A(q_home)^+`` alone gives heavy
    links' directions gains that, as ``J`` turns along the path, land on light joints (on a
    chain of 500 kg and 50 g links, 300 times the intended damping bandwidth half a circle
    later, beyond the discrete bound ``2/dt``). Since every ``A(q_k) <= N Abar``, the averaged
    gain is within ``N`` (in practice 2 to 10) of the intended one at every sample, and
    equal to it on a path of constant mobility."""
    As = []
    for q in _reference_samples(robot):
        J = robot.body_jacobian(q)
        A = J @ np.linalg.solve(robot.mass_matrix(q), J.T)
        As.append(0.5 * (A + A.T))
    A = np.mean(As, axis=0)
    return _spd_inverse(A), _spd_inverse(A[:3, :3]), _spd_inverse(A[3:, 3:])


#: Smallest eigenvalue of GIC's ``K_R`` relative to the smallest rotational stiffness asked for.
_KR_FLOOR = 1e-3


def rotational_gain(S: np.ndarray) -> np.ndarray:
    """GIC's ``K_R`` (3, 3) SPD whose small-angle rotational stiffness is ``S`` (3, 3) SPD, or
    below it where ``S`` cannot be met.

    The potential ``tr(K_R (1 - R_d^T R))`` of [SPRCH] has, at ``R = R_d exp(theta^)``, the
    Hessian ``tr(K_R) 1 - K_R`` (not ``2 K_R``, unless ``K_R`` is isotropic): the stiffness about
    an eigenvector of ``K_R`` is the sum of the *other two* eigenvalues. So
    ``K_R = tr(S)/2 1 - S`` (same eigenvectors), which is positive definite only when every
    eigenvalue of ``S`` is below the sum of the other two. Where it is not (a rotation the arm
    can hardly make has a huge operational inertia, e.g. arms with fewer than 6 joints), the
    largest eigenvalue is lowered to ``s_1 + s_2 - 2 eps`` (``eps = _KR_FLOOR s_1``): the
    stiffness is then ``S`` in the two other directions and below ``S`` in that one."""
    w, U = np.linalg.eigh(0.5 * (S + S.T))
    eps = _KR_FLOOR * w[0]
    w = w.copy()
    w[2] = min(w[2], w[0] + w[1] - 2.0 * eps)
    k = 0.5 * np.sum(w) - w
    return (U * k) @ U.T


def rotational_stiffness(K_R: np.ndarray) -> np.ndarray:
    """Small-angle stiffness ``tr(K_R) 1 - K_R`` (3, 3) [N m/rad] of GIC's rotational gain
    ``K_R`` (3, 3): the Hessian of ``tr(K_R (1 - R_d^T R))`` at ``R = R_d``."""
    return np.trace(K_R) * np.eye(3) - K_R


def _regressor_scale(robot: Robot) -> float:
    """``lambda_max(Y^T M^-1 Y)`` at home [(1/s^2) J], ``Y`` (n, 10n) the static (gravity)
    joint-torque regressor (Pinocchio's), ``M`` the joint-space inertia."""
    import pinocchio as pin

    from amgc.model.pinocchio_bridge import to_pinocchio

    q = _home(robot)
    model = to_pinocchio(robot)
    z = np.zeros(robot.dof)
    Y = np.array(pin.computeJointTorqueRegressor(model, model.createData(), q, z, z)).reshape(robot.dof, -1)
    return max(float(np.linalg.eigvalsh(Y.T @ np.linalg.solve(robot.mass_matrix(q), Y)).max()), 1e-300)


def paper_gains(controller: str) -> dict[str, Any]:
    """The gains the package has always used on the benchmark 4R (the paper's, and the
    benchmark defaults of docs/BENCHMARK.md §4)."""
    from amgc.control.adaptive_baselines import NaturalAdaptiveController, SlotineLiController
    from amgc.control.amgc import PAPER_GAMMA_ADAPT, PAPER_SIGMA
    from amgc.control.gic import DEFAULT_KD, DEFAULT_KN, DEFAULT_KP, DEFAULT_KR
    from amgc.control.mgc import PAPER_GAMMA, PAPER_KV
    from amgc.control.vdc import DEFAULT_KV, DEFAULT_LAMBDA

    table = {
        "mgc": {"Gamma": PAPER_GAMMA, "Kv": PAPER_KV, "k_a": 0.0},
        "amgc": {"Gamma": PAPER_GAMMA, "Kv": PAPER_KV, "k_a": 0.0, "gamma": PAPER_GAMMA_ADAPT, "sigma": PAPER_SIGMA},
        "vdc": {"lam": DEFAULT_LAMBDA, "Kv": DEFAULT_KV, "k_a": 0.0},
        "gic": {"K_p": DEFAULT_KP, "K_R": DEFAULT_KR, "K_d": DEFAULT_KD, "k_n": DEFAULT_KN},
        "ctc": {"kp": 9.0, "kd": 6.0},
        "slotine-li": {"Lambda": 5.0, "Kv": 2000.0, "gamma": SlotineLiController.DEFAULT_GAMMA},
        "lee-natural": {"Lambda": 5.0, "Kv": 2000.0, "gamma": NaturalAdaptiveController.DEFAULT_GAMMA},
    }
    return dict(table[controller])


def scaled_gains(controller: str, robot: Robot, dt: float = DEFAULT_DT) -> dict[str, Any]:
    """The robot-scaled gains of ``controller`` (module docstring) for any robot."""
    kappa, lam = bandwidths(robot, dt)
    Kv_bodies = kappa * robot.spatial_inertias
    k_a = kappa * robot.armature
    energy_ratio = _energy(robot) / _ref_energy()
    if controller in ("mgc", "amgc"):
        out: dict[str, Any] = {"Gamma": np.full(6, lam), "Kv": Kv_bodies, "k_a": k_a}
        if controller == "amgc":
            from amgc.control.amgc import PAPER_GAMMA_ADAPT, PAPER_SIGMA

            out.update(gamma=PAPER_GAMMA_ADAPT * energy_ratio, sigma=PAPER_SIGMA)
        return out
    if controller == "vdc":
        return {"lam": lam, "Kv": Kv_bodies, "k_a": k_a}
    if controller == "ctc":
        return {"kp": lam * lam, "kd": 2.0 * lam}
    if controller == "gic":
        Lx, Lw, Lv = _operational_inertias(robot)
        return {"K_p": lam * kappa * Lv, "K_R": rotational_gain(lam * kappa * Lw), "K_d": 2.0 * kappa * Lx,
                "k_n": lam}
    if controller in ("slotine-li", "lee-natural"):
        from amgc.control.adaptive_baselines import NaturalAdaptiveController

        if controller == "slotine-li":
            gamma = _regressor_scale(robot) * (dt / C_ADAPT) ** 2
        else:
            gamma = NaturalAdaptiveController.DEFAULT_GAMMA * energy_ratio
        return {"Lambda": lam, "Kv": _joint_space_kv(robot, kappa), "gamma": gamma}
    raise KeyError(controller)


def default_gains(controller: str, robot: Robot, dt: float | None = None) -> dict[str, Any]:
    """Default gains of ``controller`` (a registry name) for ``robot`` at control period ``dt``:
    the paper's on the benchmark 4R, :func:`scaled_gains` otherwise. Cached on the (immutable)
    robot per controller and period; a new dict (of shared arrays) each call."""
    dt = DEFAULT_DT if dt is None else float(dt)
    cache = robot.__dict__.get("_default_gains")
    if cache is None:
        cache = {}
        object.__setattr__(robot, "_default_gains", cache)
    key = (controller, dt)
    if key not in cache:
        cache[key] = paper_gains(controller) if is_benchmark_4r(robot) else scaled_gains(controller, robot, dt)
    return dict(cache[key])


def fill_defaults(controller: str, robot: Robot, given: dict[str, Any], dt: float | None = None) -> dict[str, Any]:
    """``given`` with every entry that is ``None`` replaced by its :func:`default_gains` value
    (computed only if some entry is missing)."""
    if all(v is not None for v in given.values()):
        return dict(given)
    defaults = default_gains(controller, robot, dt)
    return {k: (defaults[k] if v is None and k in defaults else v) for k, v in given.items()}


#: The gains each controller gets a default for (the keys of :func:`default_gains`).
_KEYS = {
    "mgc": ("Gamma", "Kv", "k_a"), "amgc": ("Gamma", "Kv", "k_a", "gamma", "sigma"),
    "vdc": ("lam", "Kv", "k_a"), "gic": ("K_p", "K_R", "K_d", "k_n"), "ctc": ("kp", "kd"),
    "slotine-li": ("Lambda", "Kv", "gamma"), "lee-natural": ("Lambda", "Kv", "gamma"),
}


def robot_scaled(gains, controller: str | None = None):
    """The :class:`~amgc.control.gains.GainSet` ``gains`` with the default of every gain that
    :func:`default_gains` knows replaced by the robot-scaled one (``controller`` defaults to
    the set's name). MGC's ``Kv`` keeps following ``Kv_per_inertia`` when that is given."""
    name = controller or gains.controller

    def scaled(key):
        def default(robot, resolved):
            if key == "Kv" and resolved.get("Kv_per_inertia") is not None:
                return resolved["Kv_per_inertia"] * robot.spatial_inertias
            return default_gains(name, robot, resolved.get("dt"))[key]

        return default

    known = _KEYS[name]
    for key in gains.names:
        if key in known:
            gains = gains.with_default(key, scaled(key))
    return gains


__all__ = [
    "C_DT",
    "DEFAULT_DT",
    "N_ARM",
    "POSITION_RATIO",
    "bandwidths",
    "default_gains",
    "fill_defaults",
    "paper_gains",
    "rotational_gain",
    "rotational_stiffness",
    "scaled_gains",
]

