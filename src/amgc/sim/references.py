"""Desired trajectories: joint references with exact derivatives and the desired tip pose.

A :class:`Reference` gives the desired joint trajectory ``theta^d(t)``, ``dtheta^d(t)``,
``ddtheta^d(t)`` (n,) [rad, rad/s, rad/s^2 or m, m/s, m/s^2] of a robot. The derivatives are
*exact*: analytic formulas, or the task Jacobian and its exact time derivative, never finite
differences. Every reference also gives the desired tip pose ``T_tip^d(t) = FK(theta^d(t))``
(4, 4) and, on a whole grid of times at once, a :class:`ReferenceSamples` (precomputed before
a run). ``sample``/``validate`` check the whole grid first and raise
:class:`~amgc.errors.WorkspaceError` naming the time [s] and the target when the reference
leaves the workspace or passes too close to a singularity.

References provided (:func:`make_reference` by name):

- ``"circle"`` (:class:`CircleReference`): the paper's tilted circle for the benchmark 4R,
  ``P^d(t) = R_x(pi/6) [5 + 0.5 cos(2 pi t/T), 0, -0.5 + 0.5 sin(2 pi t/T)]`` [m], ``T = 60 s``,
  tool pitch ``zeta^d = theta_2 + theta_3 + theta_4 = -pi/2``; closed-form inverse kinematics.
- ``"paper-literal"`` (:class:`PaperLiteralReference`): the formula as printed in the paper,
  ``... -0.5 + 0.5 cos(2 pi t/T)`` in the third entry (a straight segment traversed back and
  forth).
- ``"joint-sine"`` (:class:`JointSineReference`): ``theta^d = q_home + A sin(2 pi f t + phi)``,
  any robot.
- ``"pose-circle"`` (:class:`PoseCircleReference`): the tip moves on a horizontal circle
  through its home pose, orientation held, for robots with at least 6 joints; inverse
  kinematics by damped-least-squares differential IK on SE(3) with a null-space pull to home.

Conventions: twists ``(omega, v)``, body twists left-trivialised ``dT/dt = T V^`` (docs/BENCHMARK.md §1);
the benchmark 4R's world frame has z pointing down.

References
----------
- [Siciliano] B. Siciliano, L. Sciavicco, L. Villani, G. Oriolo, *Robotics: Modelling,
  Planning and Control*, Springer 2009: §3.5 (closed-loop differential inverse kinematics,
  damped least squares, null-space motion), §3.7 (inverse kinematics), §2.12 (closed-form
  IK of planar arms).
- [MLS] R. Murray, Z. Li, S. Sastry, *A Mathematical Introduction to Robotic Manipulation*,
  1994, §3.4 (body Jacobian ``J_b``, its columns ``Ad_{T_tip^{-1} T_j} xi_j``).
- [Barfoot] T. D. Barfoot, *State Estimation for Robotics*, 2nd ed., 2024, §7.1 (SE(3) log
  and Jacobians).
- [Golub-Pereyra] G. Golub, V. Pereyra, "The differentiation of pseudo-inverses ...",
  SIAM J. Numer. Anal. 10(2), 1973 (derivative of the (damped) pseudo-inverse).
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Sequence

import numpy as np

from amgc._validation import as_array, nonnegative_scalar, positive_scalar
from amgc.compiled.cache import idle_cpu
from amgc.errors import InputError, InputTypeError, UnknownNameError, WorkspaceError
from amgc.lie import batch, se3
from amgc.model.robot import Robot

__all__ = [
    "ReferenceSamples",
    "Reference",
    "CircleReference",
    "PaperLiteralReference",
    "JointSineReference",
    "PoseCircleReference",
    "PositionCircleReference",
    "REFERENCE_NAMES",
    "make_reference",
    "default_home",
    "default_reference",
    "default_reference_name",
]


# ============================================================================================
# Samples
# ============================================================================================


@dataclass(frozen=True, eq=False)
class ReferenceSamples:
    """A reference precomputed on a grid of ``N`` times (read-only arrays).

    Attributes
    ----------
    t : (N,) times [s], non-decreasing
    q, dq, ddq : (N, n) desired joint positions, velocities, accelerations
        [rad, rad/s, rad/s^2 (m, m/s, m/s^2 for prismatic joints)]
    T_tip : (N, 4, 4) desired tip pose ``FK(q_d(t))`` in the world frame [m]
    p_tip : (N, 3) desired tip position [m] for task references (``None`` for joint-space
        references such as ``"joint-sine"``; use ``T_tip[:, :3, 3]`` there)
    zeta : (N,) desired tool pitch ``theta_2 + theta_3 + theta_4`` [rad] of the benchmark
        4R references, else ``None``
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    T_tip: np.ndarray
    p_tip: np.ndarray | None = None
    zeta: np.ndarray | None = None

    _ARRAYS = ("t", "q", "dq", "ddq", "T_tip", "p_tip", "zeta")  # (not a dataclass field)

    def __post_init__(self) -> None:
        self._freeze(copied=self._ARRAYS)

    def _freeze(self, copied) -> None:
        """Every array field as float64 and read-only: a copy for the fields in ``copied``,
        else the array itself."""
        for name in self._ARRAYS:
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.array(value, dtype=float, copy=True) if name in copied else np.asarray(value, dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def adopt(cls, **fields) -> "ReferenceSamples":
        """Samples from arrays the caller has just computed and keeps no other reference to:
        made read-only in place instead of copied (S1's 60 001 points: ~8 ms of copies). ``t``
        is copied all the same (it is the caller's grid)."""
        unexpected = sorted(set(fields) - set(cls._ARRAYS))
        if unexpected:
            raise TypeError(f"ReferenceSamples.adopt: unexpected fields {unexpected}")
        self = object.__new__(cls)
        for name in cls._ARRAYS:
            object.__setattr__(self, name, fields.get(name))
        self._freeze(copied=("t",))
        return self

    def __len__(self) -> int:
        return int(self.t.shape[0])


# ============================================================================================
# Batched kinematics (vectorised over a leading axis of N configurations)
# ============================================================================================


# cross products, brackets, poses, the SE(3) log and J_r^{-1}: amgc.lie.batch (the branches and
# thresholds of amgc.lie.so3 / se3)
_cross, _bracket, _make_poses = batch.cross, batch.bracket, batch.make_poses


#: Grids of at least this many points are sampled by compiled kernels where a reference has
#: them (``tip_jacobian_batch_kernel``, ``task4_rates_batch_kernel``: ~20 ms for S1's 60 001
#: points, where numpy takes ~0.5 s); smaller ones by the numpy batch, which takes less than the
#: kernels' first compilation (~7 s once per environment). The two agree to ~1e-15 relative.
COMPILED_SAMPLING_MIN = 20_000


class _ChainKinematics:
    """Forward kinematics and the tip body Jacobian of a :class:`Robot`, vectorised over N
    configurations. The same formula as :meth:`Robot.kinematics` (paper eq. ``Ti``,
    ``T_{i-1,i}(theta) = T_{i-1,i}(0) exp(xi^ theta)``), with the exponential of a unit screw in
    closed form [MLS §2.4]: revolute (``|w| = 1``, ``w . v = 0``, so ``xi^3 = -xi^``)
    ``exp(xi^ theta) = I + sin(theta) xi^ + (1 - cos(theta)) xi^2``; prismatic (``xi^2 = 0``)
    ``exp(xi^ theta) = I + theta xi^``. ``T_{i-1,i}(0) xi^`` and ``T_{i-1,i}(0) xi^2`` are
    precomputed.
    """

    def __init__(self, robot: Robot):
        self.robot = robot
        self.n = robot.dof
        self.screws = np.array(robot.screws, dtype=float)  # (n, 6)
        self.revolute = [bool(np.linalg.norm(s[:3]) > 0.5) for s in self.screws]
        T0 = np.array([b.T_parent_body_zero for b in robot.bodies])
        xi_hat = np.array([se3.hat(s) for s in self.screws])
        self.T0 = T0
        self.A = T0 @ xi_hat
        self.B = T0 @ xi_hat @ xi_hat
        self.T_last_tip = np.array(robot.T_last_tip)

    def forward(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """World rotations/positions of every body and of the tip for Q (N, n):
        ``R_b`` (N, n, 3, 3), ``p_b`` (N, n, 3), ``R_t`` (N, 3, 3), ``p_t`` (N, 3)."""
        N = Q.shape[0]
        T_b = np.empty((N, self.n, 4, 4))
        T = None
        for i in range(self.n):
            th = Q[:, i, None, None]
            if self.revolute[i]:
                T_loc = self.T0[i] + np.sin(th) * self.A[i] + (1.0 - np.cos(th)) * self.B[i]
            else:
                T_loc = self.T0[i] + th * self.A[i]
            T = T_loc if T is None else T @ T_loc
            T_b[:, i] = T
        T_t = T @ self.T_last_tip
        return T_b[:, :, :3, :3], T_b[:, :, :3, 3], T_t[:, :3, :3], T_t[:, :3, 3]

    def body_jacobian(
        self, R_b: np.ndarray, p_b: np.ndarray, R_t: np.ndarray, p_t: np.ndarray
    ) -> np.ndarray:
        """Tip body Jacobian (N, 6, n): column ``j`` = ``Ad_{G_j} xi_j``, ``G_j = T_tip^{-1} T_j``
        [MLS §3.4]: ``(R_G w_j, p_G x R_G w_j + R_G v_j)``."""
        RG = np.einsum("nba,nkbc->nkac", R_t, R_b)  # R_t^T R_j  (N, n, 3, 3)
        pG = np.einsum("nba,nkb->nka", R_t, p_b - p_t[:, None, :])  # R_t^T (p_j - p_t)
        w = np.einsum("nkac,kc->nka", RG, self.screws[:, :3])
        v = np.einsum("nkac,kc->nka", RG, self.screws[:, 3:]) + _cross(pG, w)
        return np.concatenate([w, v], axis=-1).transpose(0, 2, 1)

    def compiled(self, N: int):
        """The robot's compiled dynamics if a batch of ``N`` configurations is to use them
        (:data:`COMPILED_SAMPLING_MIN`), else ``None``."""
        return self.robot.compiled_dynamics() if N >= COMPILED_SAMPLING_MIN else None

    def tip_jacobians(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tip rotations ``R_t`` (N, 3, 3), positions ``p_t`` (N, 3) and body Jacobians ``J``
        (N, 6, n) for Q (N, n): :meth:`forward` and :meth:`body_jacobian` in one compiled call
        (:meth:`amgc.dynamics.fast.FastDynamics.tip_jacobians_path`, the same formula) for a
        large batch (:meth:`compiled`), else these two."""
        fast = self.compiled(Q.shape[0])
        if fast is None:
            R_b, p_b, R_t, p_t = self.forward(Q)
            return R_t, p_t, self.body_jacobian(R_b, p_b, R_t, p_t)
        T_t, J = fast.tip_jacobians_path(Q)
        return T_t[:, :3, :3], T_t[:, :3, 3], J

    def poses(self, Q: np.ndarray) -> np.ndarray:
        """Tip poses (N, 4, 4)."""
        _, _, R_t, p_t = self.forward(Q)
        return _make_poses(R_t, p_t)


def _jacobian_dot(J: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Exact time derivative of the tip body Jacobian (N, 6, n) along ``dq`` (N, n).

    Column ``j``: ``d/dt J_j = [Ad_{G_j} V_j - V_tip, J_j]`` with ``G_j = T_tip^{-1} T_j`` and
    ``V_j`` the body twist of body ``j``. Since ``Ad_{G_j} V_j = sum_{k<=j} J_k dq_k`` and
    ``V_tip = sum_k J_k dq_k``, this is ``[J_j, S_j]`` with ``S_j = sum_{k>j} J_k dq_k``.
    """
    cols = J * dq[:, None, :]  # J_k dq_k
    suffix = np.cumsum(cols[:, :, ::-1], axis=2)[:, :, ::-1]  # sum_{k>=j}
    S = np.concatenate([suffix[:, :, 1:], np.zeros_like(suffix[:, :, :1])], axis=2)  # k > j
    return _bracket(J.transpose(0, 2, 1), S.transpose(0, 2, 1)).transpose(0, 2, 1)


def _tip_bias_acceleration(J: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """``dJ/dt dq`` (N, 6): the tip body acceleration at ``ddq = 0`` without gravity, i.e.
    ``Ad_{T_last,tip}^{-1} A_n`` of the acceleration recursion (eq. ``Ai``) with ``ddq = 0``:
    ``sum_{j<k} dq_j dq_k [J_j, J_k]``."""
    return np.einsum("nij,nj->ni", _jacobian_dot(J, dq), dq)


# ============================================================================================
# Base class
# ============================================================================================


def _fmt_vec(v: np.ndarray, digits: int = 3) -> str:
    return "(" + ", ".join(f"{x:.{digits}f}" for x in np.asarray(v, dtype=float)) + ")"


class Reference(ABC):
    """A desired joint trajectory with exact derivatives (abstract).

    Subclasses set ``name`` and implement :meth:`_evaluate` (vectorised over a grid). The
    public API:

    - :meth:`joint` ``(t) -> (q_d, dq_d, ddq_d)``, each (n,);
    - :meth:`tip_pose` ``(t) -> (4, 4)``, ``FK(q_d(t))``;
    - :meth:`sample` ``(times) -> ReferenceSamples``, after validating the whole grid;
    - :meth:`validate` ``(times)``: raise :class:`WorkspaceError` (naming the time and the
      target) if the reference is not executable on the grid.

    Every reference also checks the desired joint positions against the joints'
    ``position_limits`` (``check_limits=False`` disables it).
    """

    name: ClassVar[str] = "reference"

    def __init__(self, robot: Robot, *, check_limits: bool = True):
        if not isinstance(robot, Robot):
            raise InputTypeError(f"robot: expected an amgc.Robot, got {type(robot).__name__}")
        self.robot = robot
        self.check_limits = bool(check_limits)
        self._kin = _ChainKinematics(robot)
        self._last: tuple[np.ndarray, ReferenceSamples] | None = None

    # ---------------------------------------------------------------- public API
    def joint(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired ``q_d, dq_d, ddq_d`` (n,) at time ``t`` [s] (validated at ``t``)."""
        s = self._evaluate(np.array([self._check_time(t)]))  # leaves the grid cache alone
        if self.check_limits:
            self._check_joint_limits(s)
        return s.q[0].copy(), s.dq[0].copy(), s.ddq[0].copy()

    def tip_pose(self, t: float) -> np.ndarray:
        """Desired tip pose ``FK(q_d(t))`` (4, 4) in the world frame [m]."""
        q, _, _ = self.joint(t)
        return self.robot.forward_kinematics(q).T_world_tip

    def sample(self, times: np.ndarray | Sequence[float]) -> ReferenceSamples:
        """The reference on the grid ``times`` (N,) [s], non-decreasing.

        The whole grid is validated first: :class:`WorkspaceError` names the first time [s]
        at which the target is unreachable, near a singularity, or violates a joint limit.
        """
        t = self._check_times(times)
        if self._last is not None and np.array_equal(self._last[0], t):
            return self._last[1]
        samples = self._evaluate(t)
        if self.check_limits:
            self._check_joint_limits(samples)
        self._last = (t.copy(), samples)
        return samples

    def validate(self, times: np.ndarray | Sequence[float]) -> None:
        """Raise :class:`WorkspaceError` (naming the time [s] and the target) if the reference
        cannot be executed on ``times`` (N,); the computed samples are cached for
        :meth:`sample`."""
        self.sample(times)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, robot={self.robot.name!r})"

    # ---------------------------------------------------------------- subclass hook
    @abstractmethod
    def _evaluate(self, t: np.ndarray) -> ReferenceSamples:
        """Samples on the checked grid ``t`` (N,), raising :class:`WorkspaceError` on failure."""

    # ---------------------------------------------------------------- helpers
    def _check_time(self, t: Any) -> float:
        try:
            x = float(t)
        except (TypeError, ValueError) as exc:
            raise InputTypeError(f"t: expected a time in seconds (a number), got {t!r}") from exc
        if not np.isfinite(x):
            raise InputError(f"t: expected a finite time [s], got {x}")
        return x

    def _check_times(self, times: Any) -> np.ndarray:
        try:
            t = np.asarray(times, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputTypeError(
                f"times: expected a 1-D array of times [s], got {type(times).__name__}"
            ) from exc
        if t.ndim == 0:
            t = t.reshape(1)
        if t.ndim != 1 or t.size == 0:
            raise InputError(
                f"times: expected a non-empty 1-D array of times [s], got shape {t.shape}"
            )
        if not np.all(np.isfinite(t)):
            k = int(np.flatnonzero(~np.isfinite(t))[0])
            raise InputError(f"times: expected finite times, got {t[k]} at index {k}")
        if t.size > 1 and np.any(np.diff(t) < 0.0):
            k = int(np.flatnonzero(np.diff(t) < 0.0)[0])
            raise InputError(
                f"times: expected non-decreasing times, got t[{k}] = {t[k]}"
                f" > t[{k + 1}] = {t[k + 1]}"
            )
        return t

    def _fail(self, what: str) -> WorkspaceError:
        return WorkspaceError(f"reference {self.name!r}: {what}")

    def _check_joint_limits(self, s: ReferenceSamples) -> None:
        lo = np.array([j.position_limits[0] for j in self.robot.joints])
        hi = np.array([j.position_limits[1] for j in self.robot.joints])
        bad = (s.q < lo - 1e-12) | (s.q > hi + 1e-12)
        if np.any(bad):
            k, j = (int(i) for i in np.argwhere(bad)[0])
            joint = self.robot.joints[j]
            raise self._fail(
                f"joint {joint.name!r} = {s.q[k, j]:.4f} at t = {s.t[k]:.3f} s is outside its"
                f" position limits [{lo[j]:.4f}, {hi[j]:.4f}] (pass check_limits=False to skip"
                " this check)"
            )


# ============================================================================================
# Benchmark 4R: task references with closed-form inverse kinematics
# ============================================================================================


def _close(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    return bool(np.allclose(a, b, rtol=0.0, atol=tol))


def _benchmark_4r_geometry(
    robot: Robot, name: str
) -> tuple[np.ndarray, float, float, float, float]:
    """Base position and link lengths ``(p_base, l1, l2, l3, l4)`` [m] of a benchmark-4R-like
    robot (joint 1 about z, joints 2-4 about y, links along x), read from the model;
    :class:`InputError` naming ``robot`` otherwise."""
    expected = (
        f"robot: the {name!r} reference is defined for the benchmark heavy-duty 4R (4 revolute"
        " joints: joint 1 about z, joints 2-4 about y, link offsets and tool tip along x)"
    )
    if robot.dof != 4:
        raise InputError(f"{expected}, got {robot.name!r} with {robot.dof} joints")
    z_axis = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    y_axis = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    screws = robot.screws
    if not (_close(screws[0], z_axis) and all(_close(screws[i], y_axis) for i in (1, 2, 3))):
        raise InputError(
            f"{expected}, got {robot.name!r} with screws {np.round(screws, 3).tolist()}"
        )
    if any(j.kind != "revolute" for j in robot.joints):
        raise InputError(f"{expected}, got joint kinds {[j.kind for j in robot.joints]}")
    T0 = [b.T_parent_body_zero for b in robot.bodies]
    if not _close(T0[0][:3, :3], np.eye(3)):
        raise InputError(f"{expected}, got a rotated first body placement in {robot.name!r}")
    lengths = []
    for i, T in enumerate(T0[1:] + [robot.T_last_tip]):
        label = robot.bodies[i + 1].name if i < 3 else "tip"
        if not (_close(T[:3, :3], np.eye(3)) and _close(T[1:3, 3], np.zeros(2)) and T[0, 3] > 0.0):
            raise InputError(
                f"{expected}, got the placement of {label!r} with rotation"
                f" {np.round(T[:3, :3], 3).tolist()} and offset {np.round(T[:3, 3], 3).tolist()}"
            )
        lengths.append(float(T[0, 3]))
    l1, l2, l3, l4 = lengths
    return np.array(T0[0][:3, 3], dtype=float), l1, l2, l3, l4


def _distinct_digits(a: float, b: float) -> int:
    """Decimals (2 to 9) needed for ``a`` and ``b`` to print differently."""
    for d in range(2, 10):
        if f"{a:.{d}f}" != f"{b:.{d}f}":
            return d
    return 9


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


class _Benchmark4RTaskReference(Reference):
    """Common machinery of the 4R task references: a desired tip position ``P^d(t)`` and
    pitch ``zeta^d``, closed-form IK, and exact joint derivatives through the task Jacobian.

    Task ``x = (p_tip (3), zeta)`` with ``zeta = theta_2 + theta_3 + theta_4``:
    ``J_task = [R_tip J_b[3:, :]; (0, 1, 1, 1)]`` (4, 4), ``dtheta = J_task^{-1} dx``,
    ``ddtheta = J_task^{-1} (ddx - dJ_task dtheta)`` with
    ``dJ_task dtheta = (R_tip (a_b + w_b x v_b), 0)``, where ``V_b = (w_b, v_b) = J_b dtheta`` is
    the tip body twist and ``a_b`` the linear part of the tip body acceleration at
    ``ddtheta = 0`` (``dJ_b dtheta``, exact).

    The local circle is ``P^d(t) = R_x(tilt) (center + radius (cos(wt) a + sin(wt) b))``,
    ``w = 2 pi / period``; subclasses choose ``a``, ``b`` (3,).
    """

    _dir_cos: ClassVar[np.ndarray]
    _dir_sin: ClassVar[np.ndarray]

    def __init__(
        self,
        robot: Robot,
        *,
        period: float = 60.0,
        center: Sequence[float] = (5.0, 0.0, -0.5),
        radius: float = 0.5,
        tilt: float = np.pi / 6.0,
        pitch: float = -np.pi / 2.0,
        singularity_threshold: float = 1e-3,
        check_limits: bool = True,
    ):
        """
        Parameters
        ----------
        robot : the benchmark heavy-duty 4R (:func:`amgc.robots.heavy_duty_4r`, any density
            scale); other robots raise :class:`InputError` naming ``robot``
        period : ``T`` [s] (paper: 60)
        center : (3,) centre of the circle before the tilt [m] (paper: (5, 0, -0.5))
        radius : [m] (paper: 0.5)
        tilt : rotation about the world x axis applied to the circle [rad] (paper: pi/6)
        pitch : desired tool pitch ``zeta^d = theta_2 + theta_3 + theta_4`` [rad] (paper: -pi/2,
            tool pointing down)
        singularity_threshold : smallest admissible singular value of ``J_task``
        """
        super().__init__(robot, check_limits=check_limits)
        self._base, self.l1, self.l2, self.l3, self.l4 = _benchmark_4r_geometry(robot, self.name)
        self.period = positive_scalar("period", period)
        self.center = as_array("center", center, (3,)).copy()
        self.radius = nonnegative_scalar("radius", radius)
        self.tilt = float(as_array("tilt", tilt, ()))
        self.pitch = float(as_array("pitch", pitch, ()))
        self.singularity_threshold = nonnegative_scalar(
            "singularity_threshold", singularity_threshold
        )
        self._R_tilt = _rot_x(self.tilt)

    # ---------------------------------------------------------------- task trajectory
    def position(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired tip position, velocity and acceleration ``P^d, dP^d, ddP^d`` (N, 3) [m, m/s,
        m/s^2] at times ``t`` (N,) [s] (analytic)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = 2.0 * np.pi / self.period
        c, s = np.cos(w * t)[:, None], np.sin(w * t)[:, None]
        a, b, r = self._dir_cos, self._dir_sin, self.radius
        local = self.center + r * (c * a + s * b)
        dlocal = r * w * (-s * a + c * b)
        ddlocal = -(w * w) * r * (c * a + s * b)
        # R_tilt x for each row (einsum: numpy's matmul hands an (N, 3) @ (3, 3) product to BLAS,
        # whose threads make it ~30x slower on a busy 2-core machine)
        return tuple(np.einsum("ij,nj->ni", self._R_tilt, x) for x in (local, dlocal, ddlocal))

    # ---------------------------------------------------------------- inverse kinematics
    def inverse_kinematics(self, p: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """Closed-form IK (N, 4) of tip positions ``p`` (N, 3) [m] at pitch ``zeta^d``, elbow
        branch ``theta_3 < 0`` [Siciliano §2.12].

        ``theta_1 = atan2(y, x)``; in the arm plane ``(r, z)`` a link at absolute angle ``phi``
        points along ``(cos phi, -sin phi)``; wrist = tip ``- l4 (cos zeta, -sin zeta)``;
        two-link IK of the wrist from the shoulder ``(l1, 0)``. Raises :class:`WorkspaceError`
        naming the time (``t`` (N,) [s], for the message) of the first unreachable target.
        """
        p = np.atleast_2d(np.asarray(p, dtype=float))
        times = np.full(p.shape[0], np.nan) if t is None else np.atleast_1d(t)
        d = p - self._base
        theta1 = np.arctan2(d[:, 1], d[:, 0])
        r = np.hypot(d[:, 0], d[:, 1])
        z = d[:, 2]
        zeta = self.pitch
        a = r - self.l4 * np.cos(zeta) - self.l1  # wrist, relative to the shoulder
        h = -(z + self.l4 * np.sin(zeta))  # height (up = -z)
        D = np.hypot(a, h)
        l2, l3 = self.l2, self.l3
        c3 = (D * D - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
        bad = (np.abs(c3) > 1.0) | (r < 1e-9)
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            if r[k] < 1e-9:
                why = "on the slew axis (joint 1 undefined)"
            elif D[k] > l2 + l3:
                d = _distinct_digits(D[k], l2 + l3)
                why = f"wrist distance {D[k]:.{d}f} m > reach {l2 + l3:.{d}f} m"
            else:
                d = _distinct_digits(D[k], abs(l2 - l3))
                why = f"wrist distance {D[k]:.{d}f} m < inner reach {abs(l2 - l3):.{d}f} m"
            raise self._fail(
                f"target position {_fmt_vec(p[k])} m at t = {times[k]:.3f} s is outside the"
                f" workspace ({why})"
            )
        theta3 = -np.arccos(c3)
        theta2 = np.arctan2(h, a) - np.arctan2(l3 * np.sin(theta3), l2 + l3 * np.cos(theta3))
        theta4 = zeta - theta2 - theta3
        return np.stack([theta1, theta2, theta3, theta4], axis=-1)

    # ---------------------------------------------------------------- evaluation
    def _evaluate(self, t: np.ndarray) -> ReferenceSamples:
        """Task rates to joint rates: ``J_task dQ = (dP, 0)``, ``J_task ddQ = (ddP - R_tip (a_v +
        w x v), 0)`` with ``J_task = [R_tip J_v; (0, 1, 1, 1)]`` (position and pitch rows), ``(w,
        v) = J_b dQ``, ``a = dJ_b/dt dQ``; compiled in two kernel calls
        (:meth:`~amgc.dynamics.fast.FastDynamics.task4_rates_path`) on a large grid
        (:data:`COMPILED_SAMPLING_MIN`, :meth:`_evaluate_compiled`), else the numpy batch below
        (the reference)."""
        N = t.shape[0]
        fast = self._kin.compiled(N)
        if fast is not None:
            return self._evaluate_compiled(t, fast)
        P, dP, ddP = self.position(t)
        Q = self.inverse_kinematics(P, t)
        R_t, p_t, Jb = self._kin.tip_jacobians(Q)  # Jb (N, 6, 4)
        J_task = np.empty((N, 4, 4))
        J_task[:, :3, :] = R_t @ Jb[:, 3:, :]
        J_task[:, 3, :] = (0.0, 1.0, 1.0, 1.0)
        # sigma_min(J_task) = sqrt(lambda_min(J_task^T J_task)) (a symmetric eigensolve: half an SVD's time)
        sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(J_task.transpose(0, 2, 1) @ J_task)[:, 0], 0.0))
        bad = sigma < self.singularity_threshold
        if np.any(bad):
            raise self._near_singularity(P, t, Q, sigma, int(np.flatnonzero(bad)[0]))
        dx = np.concatenate([dP, np.zeros((N, 1))], axis=1)
        ddx = np.concatenate([ddP, np.zeros((N, 1))], axis=1)
        dQ = np.linalg.solve(J_task, dx[..., None])[..., 0]
        V = np.einsum("nij,nj->ni", Jb, dQ)
        a_b = _tip_bias_acceleration(Jb, dQ)
        bias = np.zeros((N, 4))
        bias[:, :3] = np.einsum("nij,nj->ni", R_t, a_b[:, 3:] + _cross(V[:, :3], V[:, 3:]))
        ddQ = np.linalg.solve(J_task, (ddx - bias)[..., None])[..., 0]
        return ReferenceSamples(
            t=t, q=Q, dq=dQ, ddq=ddQ, T_tip=_make_poses(R_t, p_t), p_tip=P,
            zeta=np.full(N, self.pitch),
        )

    def _evaluate_compiled(self, t: np.ndarray, fast) -> ReferenceSamples:
        """:meth:`_evaluate` by the compiled kernels: the task trajectory, the IK, the tip
        Jacobians and the joint rates of rows ``a .. b - 1`` written into the grid's arrays;
        on a grid of at least ``2 *`` :data:`COMPILED_SAMPLING_MIN` points with a core free
        (:func:`amgc.compiled.cache.idle_cpu`: more than one, and the load average, this process
        counted, below ``cpus``; with both busy, as in ``amgc reproduce``'s two workers, a second thread only shares
        a core), the second half in a second thread (numpy's array loops and both kernels release
        the GIL; every row is computed by the same arithmetic either way). The error raised is
        the whole grid's: the first unreachable time, else the first one near a singularity."""
        N = t.shape[0]
        P, Q, dQ, ddQ = np.empty((N, 3)), np.empty((N, 4)), np.empty((N, 4)), np.empty((N, 4))
        T_tip, Jb, sigma = np.empty((N, 4, 4)), np.empty((N, 6, 4)), np.empty(N)

        def rows(a: int, b: int, failures: list) -> None:
            ts = t[a:b]
            P[a:b], dP, ddP = self.position(ts)
            try:
                Q[a:b] = self.inverse_kinematics(P[a:b], ts)
            except WorkspaceError as exc:
                failures[0] = exc
                return
            fast.tip_jacobians_path(Q[a:b], out=(T_tip[a:b], Jb[a:b]))
            _, _, _, k = fast.task4_rates_path(Jb[a:b], T_tip[a:b], dP, ddP, self.singularity_threshold,
                                               out=(dQ[a:b], ddQ[a:b], sigma[a:b]))
            if k >= 0:
                failures[1] = self._near_singularity(P[a:b], ts, Q[a:b], sigma[a:b], k)

        m = N // 2 if N >= 2 * COMPILED_SAMPLING_MIN and idle_cpu(counting_self=True) else N
        first, last = [None, None], [None, None]  # each half's (unreachable, near-singular) error
        second = None
        if m < N:
            second = threading.Thread(target=rows, args=(m, N, last), name="amgc-reference-sampling")
            second.start()
        try:
            rows(0, m, first)
        finally:
            if second is not None:
                second.join()
        # as on the whole grid: the IK's error (the first unreachable time) before the screen's
        for exc in (first[0], last[0], first[1], last[1]):
            if exc is not None:
                raise exc
        return ReferenceSamples.adopt(t=t, q=Q, dq=dQ, ddq=ddQ, T_tip=T_tip, p_tip=P, zeta=np.full(N, self.pitch))

    def _near_singularity(self, P, t, Q, sigma, k: int) -> WorkspaceError:
        """The error for grid point ``k``, where ``sigma_min(J_task) = sigma[k]`` is below the threshold."""
        return self._fail(
            f"target position {_fmt_vec(P[k])} m at t = {t[k]:.3f} s is too close to a"
            f" singularity (sigma_min(J_task) = {sigma[k]:.2e}"
            f" < {self.singularity_threshold:.1e};"
            f" q = {_fmt_vec(np.rad2deg(Q[k]), 2)} deg)"
        )


class CircleReference(_Benchmark4RTaskReference):
    """The paper's tilted circle for the benchmark 4R (``name = "circle"``):

    ``P^d(t) = R_x(pi/6) [5 + 0.5 cos(2 pi t/T), 0, -0.5 + 0.5 sin(2 pi t/T)]`` [m], ``T = 60 s``,
    ``zeta^d = -pi/2``; ``theta^d(0) = (2.60, 55.81, -80.19, -65.62) deg`` and
    ``P^d(0) = (5.5, 0.25, -0.433) m`` (benchmark check, docs/BENCHMARK.md §3). ``center``, ``radius``, ``tilt``,
    ``period`` and ``pitch`` default to the paper's values.
    """

    name: ClassVar[str] = "circle"
    _dir_cos: ClassVar[np.ndarray] = np.array([1.0, 0.0, 0.0])
    _dir_sin: ClassVar[np.ndarray] = np.array([0.0, 0.0, 1.0])


class PaperLiteralReference(_Benchmark4RTaskReference):
    """The paper's printed formula (``name = "paper-literal"``):

    ``P^d(t) = R_x(pi/6) [5 + 0.5 cos(2 pi t/T), 0, -0.5 + 0.5 cos(2 pi t/T)]`` [m]: a straight
    segment traversed back and forth (cosine in both entries), ``zeta^d = -pi/2``.
    """

    name: ClassVar[str] = "paper-literal"
    _dir_cos: ClassVar[np.ndarray] = np.array([1.0, 0.0, 1.0])
    _dir_sin: ClassVar[np.ndarray] = np.array([0.0, 0.0, 0.0])


# ============================================================================================
# Joint-space sine
# ============================================================================================


def _per_joint(name: str, value: Any, n: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputTypeError(
            f"{name}: expected a number or an array of shape ({n},), got {type(value).__name__}"
        ) from exc
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    return as_array(name, arr, (n,)).copy()


class JointSineReference(Reference):
    """Independent joint sines (``name = "joint-sine"``), any robot:

    ``theta^d(t) = q_home + A sin(2 pi f t + phi)``, ``dtheta^d = 2 pi f A cos(.)``,
    ``ddtheta^d = -(2 pi f)^2 A sin(.)`` (analytic).
    """

    name: ClassVar[str] = "joint-sine"

    def __init__(
        self,
        robot: Robot,
        q_home: Sequence[float] | None = None,
        amplitude: float | Sequence[float] = 0.2,
        frequency: float | Sequence[float] = 0.2,
        phase: float | Sequence[float] = 0.0,
        *,
        check_limits: bool = True,
    ):
        """
        Parameters
        ----------
        q_home : (n,) centre [rad or m]; default: 0 moved the least into the joint's position
            limits shrunk by the amplitude (so that the whole sine stays within the limits;
            the middle of the limits if the amplitude is too large), i.e. zeros for joints
            without limits
        amplitude : ``A``, scalar or (n,) [rad or m]
        frequency : ``f``, scalar or (n,) [Hz], >= 0
        phase : ``phi``, scalar or (n,) [rad]
        """
        super().__init__(robot, check_limits=check_limits)
        n = robot.dof
        self.amplitude = _per_joint("amplitude", amplitude, n)
        self.frequency = _per_joint("frequency", frequency, n)
        if np.any(self.frequency < 0.0):
            raise InputError(
                f"frequency: expected non-negative frequencies [Hz], got {self.frequency.tolist()}"
            )
        if q_home is None:
            lo = np.array([j.position_limits[0] for j in robot.joints]) + np.abs(self.amplitude)
            hi = np.array([j.position_limits[1] for j in robot.joints]) - np.abs(self.amplitude)
            mid = 0.5 * (np.where(np.isfinite(lo), lo, 0.0) + np.where(np.isfinite(hi), hi, 0.0))
            q_home = np.where(lo <= hi, np.clip(0.0, lo, hi), mid)
        self.q_home = as_array("q_home", q_home, (n,)).copy()
        self.phase = _per_joint("phase", phase, n)

    def _evaluate(self, t: np.ndarray) -> ReferenceSamples:
        w = 2.0 * np.pi * self.frequency
        arg = t[:, None] * w + self.phase
        s, c = np.sin(arg), np.cos(arg)
        q = self.q_home + self.amplitude * s
        dq = self.amplitude * w * c
        ddq = -self.amplitude * w * w * s
        return ReferenceSamples(t=t, q=q, dq=dq, ddq=ddq, T_tip=self._kin.poses(q))


# ============================================================================================
# Pose circle by damped-least-squares differential IK on SE(3)
# ============================================================================================


@dataclass
class _RhsTerms:
    """Intermediate terms of the IK ODE right-hand side at (theta, t), batched over N."""

    J: np.ndarray  # (N, 6, n)
    Jp: np.ndarray  # (N, n, 6) damped pseudo-inverse
    Minv: np.ndarray  # (N, 6, 6) (J J^T + lambda^2 I)^{-1}
    R_e: np.ndarray  # (N, 3, 3) rotation of the pose error e = T^{-1} T_d
    p_e: np.ndarray  # (N, 3)
    eta: np.ndarray  # (N, 6) log(e)
    V_d: np.ndarray  # (N, 6) body twist of T_d
    A_d: np.ndarray  # (N, 6) body acceleration of T_d
    y: np.ndarray  # (N, 6) Ad_e V_d + K_e eta
    z: np.ndarray  # (N, n) k_n (q_home - theta)
    dq: np.ndarray  # (N, n)
    R_t: np.ndarray  # (N, 3, 3)
    p_t: np.ndarray  # (N, 3)


#: Damping ``delta`` [rad/rad] of the orientation task's pseudo-inverse ``B^+`` in
#: :class:`PositionCircleReference` (rotations the free joints can make only with
#: ``sigma(B) << delta`` are not asked for).
_ORIENTATION_DAMPING = 0.1


class PoseCircleReference(Reference):
    """A tip circle through the home pose, orientation held (``name = "pose-circle"``).

    Desired tip pose ``T_d(t) = (R_home, p(t))``,
    ``p(t) = p_home + radius (cos(2 pi t/T) - 1) u + radius sin(2 pi t/T) w`` [m], with ``u, w``
    an orthonormal basis of the plane normal to ``normal`` (``u`` = the world x axis projected
    on the plane, or y if x is nearly normal; ``w = normal x u``). Its body twist and
    acceleration are analytic: ``V_d = (0, R_home^T dp)``, ``A_d = (0, R_home^T ddp)``.

    Joint trajectory: the solution of the closed-loop differential IK ODE [Siciliano §3.5]

        ``dtheta = J^+ (Ad_e V_d + K_e eta) + (I - J^+ J) k_n (q_home - theta)``,

    ``e = T(theta)^{-1} T_d(t)`` (pose error in the tip frame), ``eta = log(e)^vee``, ``J`` the
    tip body Jacobian (6, n) [MLS §3.4], ``J^+ = J^T (J J^T + lambda^2 I)^{-1}`` (damped least
    squares). ``Ad_e V_d`` is the desired twist in the actual tip frame; since
    ``d eta/dt = J_r^{-1}(eta) (V_d - Ad_{e^{-1}} J dtheta)``, ``J J^+ = I`` gives
    ``d eta/dt = -K_e eta``: exact tracking from ``theta(0) = q_home`` (``eta(0) = 0``).

    The ODE is integrated by RK4 on a fixed internal grid ``t_k = k ode_step`` (cached, grown
    on demand); ``theta^d(t)`` between nodes is one RK4 step from the preceding node, so that
    ``theta^d`` does not depend on the requested grid. ``dtheta^d`` is the right-hand side at
    ``theta^d(t)`` and ``ddtheta^d`` its exact time derivative (chain rule with the exact
    ``dJ/dt`` column ``[Ad_{G_j} V_j - V_tip, J_j]``, ``d(J^+) = dJ^T M^{-1} - J^+ (dJ J^T + J dJ^T)
    M^{-1}``, ``d(Ad_e V_d) = Ad_e ([xi_e, V_d] + A_d)`` and ``d eta = J_r^{-1}(eta) xi_e`` with
    ``xi_e = V_d - Ad_{e^{-1}} J dtheta``).

    :class:`WorkspaceError` (naming the time and target) when ``sigma_min(J)`` drops below
    ``singularity_threshold`` or the pose error exceeds ``pose_tolerance`` on the internal
    grid or the requested grid. Requires ``n >= 6`` joints and times ``t >= 0``.
    """

    name: ClassVar[str] = "pose-circle"
    _min_dof: ClassVar[int] = 6
    _task: ClassVar[str] = "holds a full SE(3) tip pose"

    def __init__(
        self,
        robot: Robot,
        q_home: Sequence[float],
        radius: float = 0.1,
        period: float = 10.0,
        normal: Sequence[float] = (0.0, 0.0, 1.0),
        *,
        pose_gain: float = 10.0,
        nullspace_gain: float = 1.0,
        damping: float = 1e-6,
        ode_step: float | None = None,
        singularity_threshold: float = 1e-3,
        pose_tolerance: float = 1e-6,
        check_limits: bool = True,
    ):
        """
        Parameters
        ----------
        robot : a serial chain with at least 6 joints (a full SE(3) pose is held)
        q_home : (n,) home configuration [rad or m]; the circle starts at its tip pose
        radius : [m]; period : ``T`` [s]
        normal : (3,) normal of the circle's plane in the world frame (default world z)
        pose_gain : ``K_e`` [1/s]; nullspace_gain : ``k_n`` [1/s] (pull toward ``q_home``)
        damping : ``lambda`` of the damped pseudo-inverse
        ode_step : internal RK4 step [s], default ``min(5e-3, period/1000)``
        singularity_threshold : smallest admissible ``sigma_min(J)``
        pose_tolerance : largest admissible ``|log(T^{-1} T_d)|`` (the IK cannot track beyond)
        """
        super().__init__(robot, check_limits=check_limits)
        n = robot.dof
        if n < self._min_dof:
            raise InputError(
                f"robot: the {self.name!r} reference {self._task} and needs at least"
                f" {self._min_dof} joints, got {robot.name!r} with {n}"
                + ("; use 'position-circle' (tip position only)" if n >= 3 else "; use 'joint-sine'")
            )
        self.q_home = as_array("q_home", q_home, (n,)).copy()
        self.radius = nonnegative_scalar("radius", radius)
        self.period = positive_scalar("period", period)
        nrm = as_array("normal", normal, (3,))
        if np.linalg.norm(nrm) < 1e-12:
            raise InputError(f"normal: expected a non-zero vector, got {nrm.tolist()}")
        nrm = nrm / np.linalg.norm(nrm)
        e = np.array([1.0, 0.0, 0.0]) if abs(nrm[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = e - (e @ nrm) * nrm
        self.normal = nrm
        self.u = u / np.linalg.norm(u)
        self.w = np.cross(nrm, self.u)
        self.pose_gain = nonnegative_scalar("pose_gain", pose_gain)
        self.nullspace_gain = nonnegative_scalar("nullspace_gain", nullspace_gain)
        self.damping = nonnegative_scalar("damping", damping)
        default_step = min(5e-3, self.period / 1000.0)
        self.ode_step = positive_scalar("ode_step", default_step if ode_step is None else ode_step)
        self.singularity_threshold = nonnegative_scalar(
            "singularity_threshold", singularity_threshold
        )
        self.pose_tolerance = positive_scalar("pose_tolerance", pose_tolerance)
        _, _, R_t, p_t = self._kin.forward(self.q_home[None])
        self.T_home = _make_poses(R_t[0], p_t[0])
        # Internal RK4 grid: nodes theta(k * ode_step), k = 0 .. len - 1 (validated).
        self._nodes: list[np.ndarray] = []
        self._node_rate = np.zeros((1, n))  # right-hand side at the last node

    # ---------------------------------------------------------------- desired pose
    def _circle(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World tip position ``p_d``, ``dp_d``, ``ddp_d`` (N, 3) [m, m/s, m/s^2] on the circle
        through the home tip at times ``t`` (N,) [s]."""
        om = 2.0 * np.pi / self.period
        c, s = np.cos(om * t)[:, None], np.sin(om * t)[:, None]
        r = self.radius
        p = self.T_home[:3, 3] + r * (c - 1.0) * self.u + r * s * self.w
        dp = r * om * (-s * self.u + c * self.w)
        ddp = -r * om * om * (c * self.u + s * self.w)
        return p, dp, ddp

    def desired_pose(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``T_d`` (N, 4, 4) and its body twist ``V_d`` and acceleration ``A_d`` (N, 6) at
        times ``t`` (N,) [s] (analytic)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        p, dp, ddp = self._circle(t)
        R = self.T_home[:3, :3]
        N = t.shape[0]
        T = _make_poses(np.broadcast_to(R, (N, 3, 3)), p)
        V = np.concatenate([np.zeros((N, 3)), dp @ R], axis=1)  # R^T dp
        A = np.concatenate([np.zeros((N, 3)), ddp @ R], axis=1)
        return T, V, A

    # ---------------------------------------------------------------- the ODE
    def _rhs(self, Q: np.ndarray, t: np.ndarray) -> _RhsTerms:
        """Right-hand side ``dtheta`` (N, n) of the IK ODE at (Q (N, n), t (N,)), with terms."""
        R_t, p_t, J = self._kin.tip_jacobians(Q)
        T_d, V_d, A_d = self.desired_pose(t)
        R_e = np.einsum("nba,nbc->nac", R_t, T_d[:, :3, :3])  # R^T R_d
        p_e = np.einsum("nba,nb->na", R_t, T_d[:, :3, 3] - p_t)  # R^T (p_d - p)
        eta = batch.log_se3(R_e, p_e)
        w_d = np.einsum("nij,nj->ni", R_e, V_d[:, :3])
        v_d = np.einsum("nij,nj->ni", R_e, V_d[:, 3:])
        AdV = np.concatenate([w_d, _cross(p_e, w_d) + v_d], axis=1)
        y = AdV + self.pose_gain * eta
        M = J @ J.transpose(0, 2, 1) + (self.damping**2) * np.eye(6)
        Minv = np.linalg.inv(M)
        Jp = J.transpose(0, 2, 1) @ Minv  # (N, n, 6)
        z = self.nullspace_gain * (self.q_home - Q)
        Jz = np.einsum("nij,nj->ni", J, z)
        dq = np.einsum("nij,nj->ni", Jp, y) + z - np.einsum("nij,nj->ni", Jp, Jz)
        return _RhsTerms(J, Jp, Minv, R_e, p_e, eta, V_d, A_d, y, z, dq, R_t, p_t)

    def _ddq(self, Q: np.ndarray, t: np.ndarray, r: _RhsTerms) -> np.ndarray:
        """Exact time derivative (N, n) of the right-hand side along the solution."""
        J, Jp, Minv, dq = r.J, r.Jp, r.Minv, r.dq
        mv = lambda A, x: np.einsum("nij,nj->ni", A, x)  # noqa: E731
        Jd = _jacobian_dot(J, dq)
        V_th = mv(J, dq)
        # Ad_{e^{-1}} V_th = (R_e^T w, R_e^T (v - p_e x w))
        RT = r.R_e.transpose(0, 2, 1)
        w_th, v_th = V_th[:, :3], V_th[:, 3:]
        AdinvV = np.concatenate([mv(RT, w_th), mv(RT, v_th - _cross(r.p_e, w_th))], axis=1)
        xi_e = r.V_d - AdinvV  # body twist of e
        inner = _bracket(xi_e, r.V_d) + r.A_d
        w_i = mv(r.R_e, inner[:, :3])
        d_AdV = np.concatenate([w_i, _cross(r.p_e, w_i) + mv(r.R_e, inner[:, 3:])], axis=1)
        dy = d_AdV + self.pose_gain * batch.right_jacobian_inv_apply(r.eta, xi_e)
        JdT = Jd.transpose(0, 2, 1)
        Md = Jd @ J.transpose(0, 2, 1) + J @ JdT
        dJp = JdT @ Minv - Jp @ Md @ Minv
        z, dz = r.z, -self.nullspace_gain * dq
        d_null = dz - mv(dJp, mv(J, z)) - mv(Jp, mv(Jd, z)) - mv(Jp, mv(J, dz))
        return mv(dJp, r.y) + mv(Jp, dy) + d_null

    def _rk4(
        self, Q: np.ndarray, t: np.ndarray, h: np.ndarray, k1: np.ndarray | None = None
    ) -> np.ndarray:
        """One RK4 step of sizes ``h`` (N,) from ``(Q, t)`` (N, n), (N,); ``k1`` = the
        right-hand side at ``(Q, t)`` if already known."""
        hh = h[:, None]
        if k1 is None:
            k1 = self._rhs(Q, t).dq
        k2 = self._rhs(Q + 0.5 * hh * k1, t + 0.5 * h).dq
        k3 = self._rhs(Q + 0.5 * hh * k2, t + 0.5 * h).dq
        k4 = self._rhs(Q + hh * k3, t + h).dq
        return Q + hh * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0

    #: How messages name the task: (Jacobian, error, unit of both).
    _TASK_WORDS = ("J", "pose error", "")

    def _task_jacobian_and_error(self, r: _RhsTerms) -> tuple[np.ndarray, np.ndarray]:
        """The task Jacobian (N, m, n) and task error (N, m) whose conditioning and size
        :meth:`_check_state` watches."""
        return r.J, r.eta

    def _target_text(self, T_d: np.ndarray) -> str:
        """The target of one node, for messages; ``T_d`` (4, 4)."""
        return f"target pose (position {_fmt_vec(T_d[:3, 3])} m, orientation held at home)"

    def _check_state(self, t: np.ndarray, r: _RhsTerms, T_d: np.ndarray) -> None:
        """Refuse the first node near a singularity or off its target (``WorkspaceError``)."""
        J, e = self._task_jacobian_and_error(r)
        sigma = np.linalg.svd(J, compute_uv=False)[:, -1]
        err = np.linalg.norm(e, axis=1)
        bad = (sigma < self.singularity_threshold) | ~(err <= self.pose_tolerance)
        if not np.any(bad):
            return
        k = int(np.flatnonzero(bad)[0])
        jac, what, unit = self._TASK_WORDS
        target = f"{self._target_text(T_d[k])} at t = {t[k]:.3f} s"
        if sigma[k] < self.singularity_threshold:
            raise self._fail(
                f"{target} is too close to a singularity (sigma_min({jac}) = {sigma[k]:.2e}{unit} <"
                f" {self.singularity_threshold:.1e}{unit}); choose another start with --home (q_home)"
            )
        raise self._fail(
            f"{target} cannot be tracked by the differential IK ({what} {err[k]:.2e}{unit} >"
            f" {self.pose_tolerance:.1e}{unit}; target out of reach?)"
        )

    def _extend_nodes(self, k_max: int) -> None:
        """Integrate the node grid up to node ``k_max``, validating every node."""
        h = self.ode_step
        if not self._nodes:
            q0 = self.q_home[None].copy()
            t0 = np.zeros(1)
            r0 = self._rhs(q0, t0)
            self._check_state(t0, r0, self.desired_pose(t0)[0])
            self._nodes.append(q0[0])
            self._node_rate = r0.dq
        Q = self._nodes[-1][None]
        hv = np.array([h])
        while len(self._nodes) <= k_max:
            k = len(self._nodes) - 1
            Q = self._rk4(Q, np.array([k * h]), hv, k1=self._node_rate)
            t1 = np.array([(k + 1) * h])
            if not np.all(np.isfinite(Q)):
                raise self._fail(f"the differential IK diverged at t = {t1[0]:.3f} s")
            r = self._rhs(Q, t1)
            self._check_state(t1, r, self.desired_pose(t1)[0])
            self._nodes.append(Q[0].copy())
            self._node_rate = r.dq  # k1 of the next step

    def _evaluate(self, t: np.ndarray) -> ReferenceSamples:
        if np.any(t < 0.0):
            raise InputError(
                f"times: the {self.name!r} reference starts at t = 0 s, got t = {t.min()} s"
            )
        h = self.ode_step
        k = np.floor(t / h).astype(int)
        self._extend_nodes(int(k.max()))
        Q0 = np.array([self._nodes[i] for i in k])
        t0 = k * h
        s = t - t0
        Q = self._rk4(Q0, t0, s)
        on_node = s == 0.0
        Q[on_node] = Q0[on_node]
        r = self._rhs(Q, t)
        T_d = self.desired_pose(t)[0]
        self._check_state(t, r, T_d)
        ddq = self._ddq(Q, t, r)
        return ReferenceSamples(
            t=t, q=Q, dq=r.dq, ddq=ddq, T_tip=_make_poses(r.R_t, r.p_t), p_tip=T_d[:, :3, 3],
        )


# ============================================================================================
# Position circle (arms with 3 to 5 joints): the tip position follows the circle
# ============================================================================================


@dataclass
class _PositionTerms:
    """Terms of the position-task IK right-hand side at (theta, t), batched over N."""

    J: np.ndarray  # (N, 6, n) tip body Jacobian
    Jp: np.ndarray  # (N, 3, n) world linear-velocity Jacobian R_t J_v
    Jpinv: np.ndarray  # (N, n, 3) damped pseudo-inverse
    Minv: np.ndarray  # (N, 3, 3)
    e: np.ndarray  # (N, 3) p_d - p [m]
    dp_d: np.ndarray  # (N, 3)
    ddp_d: np.ndarray  # (N, 3)
    y: np.ndarray  # (N, 3) dp_d + K_e e
    z: np.ndarray  # (N, n) k_n (q_home - theta) - (k_o/2) B^+ v
    dq: np.ndarray  # (N, n)
    R_t: np.ndarray  # (N, 3, 3)
    p_t: np.ndarray  # (N, 3)
    A: np.ndarray  # (N, 3, 3) R_home^T R_t
    v: np.ndarray  # (N, 3) vee(A - A^T)
    Jwinv: np.ndarray  # (N, n, 3) damped pseudo-inverse of B = J_w (1 - J_p^+ J_p)
    Mw: np.ndarray  # (N, 3, 3) (B B^T + delta^2 1)^-1


#: Damping ``delta`` [rad/rad] of the orientation task's pseudo-inverse ``B^+`` in
#: :class:`PositionCircleReference` (rotations the free joints can make only with
#: ``sigma(B) << delta`` are not asked for).
_ORIENTATION_DAMPING = 0.1


class PositionCircleReference(PoseCircleReference):
    """The tip *position* on the circle of :class:`PoseCircleReference`, for arms that cannot
    hold a full pose (``name = "position-circle"``, 3 or more joints); the home orientation
    held as far as the joints left over by the position allow.

    Joint trajectory: the closed-loop differential IK ODE on the world tip position, with the
    orientation as a secondary task in the null space of the position (gradient projection)::

        dtheta = J_p^+ (dp_d + K_e (p_d - p)) + (I - J_p^+ J_p) z,
        z = -(k_o/2) B^+ vee(A - A^T) + k_n (q_home - theta),   A = R_home^T R(theta),

    ``J_p = R_tip J_v`` (3, n) the world linear-velocity Jacobian, ``J_p^+`` its damped
    pseudo-inverse, ``J_w`` (3, n) the tip body angular-velocity Jacobian, ``B = J_w (1 - J_p^+
    J_p)`` the rotations the joints left free by the position can make and ``B^+`` its
    pseudo-inverse damped by ``delta = 0.1`` (task priority [Siciliano §3.7]). The position
    error obeys ``de/dt = -K_e e`` (exact tracking from ``q_home``);
    ``vee(A - A^T)/2 = sin(angle) axis`` is the orientation error, so the
    joints the position does not use (``n - 3`` of them) reduce it at rate ``k_o``
    (``orientation_gain``, default 10/s): the components of the home orientation the arm can
    hold while its tip runs the circle are held, the others are left free. On a 5-joint arm
    such as SO-101 (pan, three parallel pitch joints, a roll) that is the tool's pitch and its
    roll about the tool axis; the yaw follows the pan that the circle needs. A 3-joint arm has
    no joint left: its orientation is free. ``k_n`` (``nullspace_gain``; default 0 when
    ``k_o > 0``, else 1/s) pulls the remaining null-space motion toward ``q_home``.
    ``ddtheta^d`` is the exact derivative along the solution (``dJ_p = R (w^ J_v + dJ_v)``,
    ``w = J_w dtheta``, ``d/dt vee(A - A^T) = (tr(A) 1 - A^T) w``). Same parameters and checks
    as :class:`PoseCircleReference` (the singularity check on ``sigma_min(J_p)`` [m], the
    tolerance on ``|p_d - p|`` [m]), plus ``orientation_gain`` ``k_o`` [1/s] >= 0 (0: the
    orientation is not a task, the redundant joints are pulled toward ``q_home`` only).
    """

    name: ClassVar[str] = "position-circle"
    _min_dof: ClassVar[int] = 3
    _task: ClassVar[str] = "moves the tip position"

    def __init__(self, robot: Robot, q_home: Sequence[float], radius: float = 0.1, period: float = 10.0,
                 normal: Sequence[float] = (0.0, 0.0, 1.0), *, orientation_gain: float = 10.0,
                 nullspace_gain: float | None = None, **kwargs: Any):
        self.orientation_gain = nonnegative_scalar("orientation_gain", orientation_gain)
        if nullspace_gain is None:
            nullspace_gain = 0.0 if self.orientation_gain > 0.0 else 1.0
        super().__init__(robot, q_home, radius, period, normal, nullspace_gain=nullspace_gain, **kwargs)

    def _rhs(self, Q: np.ndarray, t: np.ndarray) -> _PositionTerms:
        mv = lambda A, x: np.einsum("nij,nj->ni", A, x)
        R_t, p_t, J = self._kin.tip_jacobians(Q)
        Jp = R_t @ J[:, 3:]
        p_d, dp_d, ddp_d = self._circle(t)
        e = p_d - p_t
        y = dp_d + self.pose_gain * e
        Minv = np.linalg.inv(Jp @ Jp.transpose(0, 2, 1) + (self.damping**2) * np.eye(3))
        Jpinv = Jp.transpose(0, 2, 1) @ Minv
        A = np.einsum("ji,njk->nik", self.T_home[:3, :3], R_t)  # R_home^T R
        v = np.stack([A[:, 2, 1] - A[:, 1, 2], A[:, 0, 2] - A[:, 2, 0], A[:, 1, 0] - A[:, 0, 1]], axis=1)
        # the orientation Jacobian restricted to the position's null space, B = J_w N
        B = J[:, :3] @ (np.eye(J.shape[2]) - Jpinv @ Jp)
        Mw = np.linalg.inv(B @ B.transpose(0, 2, 1) + _ORIENTATION_DAMPING**2 * np.eye(3))
        Jwinv = B.transpose(0, 2, 1) @ Mw
        z = self.nullspace_gain * (self.q_home - Q) - 0.5 * self.orientation_gain * mv(Jwinv, v)
        dq = mv(Jpinv, y) + z - mv(Jpinv, mv(Jp, z))
        return _PositionTerms(J, Jp, Jpinv, Minv, e, dp_d, ddp_d, y, z, dq, R_t, p_t, A, v, Jwinv, Mw)

    def _ddq(self, Q: np.ndarray, t: np.ndarray, r: _PositionTerms) -> np.ndarray:
        mv = lambda A, x: np.einsum("nij,nj->ni", A, x)
        dq = r.dq
        Jd = _jacobian_dot(r.J, dq)
        w = mv(r.J[:, :3], dq)  # body angular velocity of the tip: dR/dt = R w^
        W = np.zeros((len(w), 3, 3))
        W[:, 0, 1], W[:, 0, 2], W[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
        W[:, 1, 0], W[:, 2, 0], W[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
        dJp = r.R_t @ (W @ r.J[:, 3:] + Jd[:, 3:])
        dy = r.ddp_d + self.pose_gain * (r.dp_d - mv(r.Jp, dq))
        dJpT = dJp.transpose(0, 2, 1)
        Md = dJp @ r.Jp.transpose(0, 2, 1) + r.Jp @ dJpT
        dJpinv = dJpT @ r.Minv - r.Jpinv @ Md @ r.Minv
        trA = np.einsum("nii->n", r.A)
        dv = trA[:, None] * w - np.einsum("nki,nk->ni", r.A, w)  # (tr(A) 1 - A^T) w
        Jw, dJw = r.J[:, :3], Jd[:, :3]
        N = np.eye(Jw.shape[2]) - r.Jpinv @ r.Jp
        B = Jw @ N
        dB = dJw @ N - Jw @ (dJpinv @ r.Jp + r.Jpinv @ dJp)
        dBT = dB.transpose(0, 2, 1)
        dJwinv = dBT @ r.Mw - r.Jwinv @ (dB @ B.transpose(0, 2, 1) + B @ dBT) @ r.Mw
        dz = -self.nullspace_gain * dq - 0.5 * self.orientation_gain * (mv(dJwinv, r.v) + mv(r.Jwinv, dv))
        z = r.z
        d_null = dz - mv(dJpinv, mv(r.Jp, z)) - mv(r.Jpinv, mv(dJp, z)) - mv(r.Jpinv, mv(r.Jp, dz))
        return mv(dJpinv, r.y) + mv(r.Jpinv, dy) + d_null

    _TASK_WORDS = ("J_p", "position error", " m")

    def _task_jacobian_and_error(self, r: _PositionTerms) -> tuple[np.ndarray, np.ndarray]:
        return r.Jp, r.e

    def _target_text(self, T_d: np.ndarray) -> str:
        return f"target position {_fmt_vec(T_d[:3, 3])} m"


# ============================================================================================
# Factory
# ============================================================================================

_REGISTRY: dict[str, type[Reference]] = {
    "circle": CircleReference,
    "paper-literal": PaperLiteralReference,
    "joint-sine": JointSineReference,
    "pose-circle": PoseCircleReference,
    "position-circle": PositionCircleReference,
}

#: Names accepted by :func:`make_reference`.
REFERENCE_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def make_reference(name: str, robot: Robot, **kwargs: Any) -> Reference:
    """The reference called ``name`` (one of :data:`REFERENCE_NAMES`) for ``robot``; keyword
    arguments go to its constructor. :class:`UnknownNameError` lists the valid names."""
    try:
        cls = _REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownNameError(
            f"reference: expected one of {list(REFERENCE_NAMES)}, got {name!r}"
        ) from None
    return cls(robot, **kwargs)


def default_reference_name(robot: Robot) -> str:
    """The reference a robot follows when none is named: ``circle`` (the paper's) for the
    benchmark 4R, ``pose-circle`` for 6 or more joints, ``position-circle`` for 3 to 5,
    ``joint-sine`` for 1 or 2 (a tip circle is not reachable by fewer than 3 joints)."""
    from amgc.model.home import is_benchmark_4r

    if is_benchmark_4r(robot):
        return "circle"
    return "pose-circle" if robot.dof >= 6 else ("position-circle" if robot.dof >= 3 else "joint-sine")


def default_reference(robot: Robot, q_home: Sequence[float] | None = None, **kwargs: Any) -> Reference:
    """:func:`default_reference_name`'s reference for ``robot``, starting at ``q_home``
    (default: :func:`default_home`); keyword arguments go to its constructor."""
    name = default_reference_name(robot)
    if name != "circle":
        kwargs["q_home"] = default_home(robot) if q_home is None else q_home
    return make_reference(name, robot, **kwargs)


def default_home(robot: Robot) -> np.ndarray:
    """A home configuration (n,) for ``joint-sine`` / ``pose-circle`` / ``position-circle`` when
    none is given: the well-conditioned configuration inside the joint limits of
    :func:`amgc.model.home.default_home` (zeros for the benchmark 4R, as always)."""
    from amgc.model.home import default_home as _home

    return _home(robot)


# public names of the 4R task helpers (used by amgc.experiments.contact_tasks)
Benchmark4RTaskReference = _Benchmark4RTaskReference
rot_x = _rot_x
