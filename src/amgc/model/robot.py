"""The immutable robot model and its per-call workspace (model/data split, as in Pinocchio).

``Robot`` holds the chain of :class:`~amgc.model.modules.BodyModule` and
:class:`~amgc.model.modules.JointModule`, the tip frame and gravity; it never changes after
construction. Every evaluation writes into a :class:`RobotData` that a control loop creates
once (``robot.create_data()``) and reuses, so no call allocates a new workspace.

Gravity enters as the base acceleration ``A_0 = (0, -g)`` (docs/BENCHMARK.md §1, Featherstone's device):
the same recursions then give gravity torques.

Two implementations of the dynamics passes: ``inverse_dynamics``, ``mass_matrix`` and
``forward_dynamics`` run compiled numba kernels (:mod:`amgc.dynamics.fast`, built and cached
on a robot's first dynamics call, ~10 s once per environment, then loaded from numba's disk
cache); the pure-numpy ``*_reference`` methods are the readable reference they are tested
against (agreement to ~1e-15). Setting the environment variable ``AMGC_DISABLE_JIT=1`` (or
numba's ``NUMBA_DISABLE_JIT=1``) before a robot's first dynamics call makes every method use
the reference path (with ``AMGC_DISABLE_JIT``, numba is not even imported).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from amgc._validation import (
    MAX_JOINT_EFFORT,
    MAX_JOINT_STATE,
    as_array,
    check_pose,
    joint_vector,
    positive_scalar,
    screen_joint_inputs,
)
from amgc.dynamics.recursions import (
    acceleration_recursion,
    joint_torque,
    twist_recursion,
    wrench_recursion,
)
from amgc.errors import InputError, InputTypeError, UnknownNameError
from amgc.compiled import jit_disabled_by_environment
from amgc.compiled.layout import ROBOT_DATA_FIELDS, pass_flags, robot_data_layout, robot_data_size
from amgc.compiled.status import OK
from amgc.lie import se3
from amgc.model.modules import BodyModule, JointModule, screw_kind


@dataclass(frozen=True, eq=False)
class Poses:
    """Forward kinematics: ``T_world_body`` (n, 4, 4) and ``T_world_tip`` (4, 4) [m]."""

    T_world_body: np.ndarray
    T_world_tip: np.ndarray


class RobotData:
    """Workspace of one robot: filled by the model's passes, reused across calls.

    Attributes (n = dof), all in body frames, ``(omega, v)`` / ``(tau, f)`` ordering:
      ``q, dq, ddq`` (n,)          the joint state of the last pass
      ``T_local`` (n, 4, 4)         ``T_{i-1,i}(q_i)`` (eq. ``Ti``)
      ``X`` (n, 6, 6)               ``Ad_{T_{i-1,i}^{-1}}``
      ``T_world`` (n, 4, 4)         ``T_i`` (world pose of body i)
      ``T_world_tip`` (4, 4)        tip pose
      ``V``, ``A``, ``F`` (n, 6)    body twists, accelerations (incl. gravity) and wrenches
      ``tau`` (n,)                  joint torques of the last inverse-dynamics pass
      ``mass_matrix`` (n, n), ``composite`` (n, 6, 6)   ``M(q)`` and composite inertias ``Ic_i``
      ``ddq_out`` (n,)              accelerations of the last forward-dynamics pass
      ``cholesky`` (n, n)           lower Cholesky factor of ``mass_matrix`` from the last
                                    compiled forward-dynamics pass (not filled by the reference)
      ``buffer`` (2 n^2 + 127 n + 16,)   the flat float64 array all of the above are views of
                                    (:func:`amgc.compiled.layout.robot_data_layout`), which the
                                    compiled passes take as ONE argument; ``None`` once a field
                                    has been rebound to another array (the passes then work on
                                    a packed copy and write the fields back: slower, same numbers)
    """

    def __init__(self, dof: int):
        self._bind(int(dof), np.zeros(robot_data_size(int(dof))))
        for name in ("T_local", "X", "T_world", "T_world_tip"):
            view = getattr(self, name)
            view[...] = np.eye(view.shape[-1])

    def _bind(self, n: int, buffer: np.ndarray) -> None:
        """Make ``buffer`` this workspace's, every field a view of it."""
        object.__setattr__(self, "buffer", buffer)
        for name, (offset, shape) in robot_data_layout(n).items():
            object.__setattr__(self, name, buffer[offset:offset + math.prod(shape)].reshape(shape))

    def __setattr__(self, name: str, value) -> None:
        if name == "buffer":
            raise AttributeError("RobotData.buffer is read-only (the fields are views of it)")
        if name in _ROBOT_DATA_FIELD_NAMES:
            object.__setattr__(self, "buffer", None)  # the fields no longer all live in it
        object.__setattr__(self, name, value)

    def __getstate__(self) -> dict:
        """Pickle / deep-copy: the buffer alone while the fields are its views, else the fields."""
        if self.buffer is not None:
            return {"dof": self.q.shape[0], "buffer": self.buffer}
        return dict(self.__dict__)

    def __setstate__(self, state: dict) -> None:
        if state.get("buffer") is None:
            self.__dict__.update(state)
        else:
            self._bind(state["dof"], state["buffer"])


_ROBOT_DATA_FIELD_NAMES = frozenset(name for name, _ in ROBOT_DATA_FIELDS)


#: ``AMGC_DISABLE_JIT`` set to a true value (:func:`amgc.compiled.jit_disabled_by_environment`).
_jit_disabled_by_environment = jit_disabled_by_environment


@dataclass(frozen=True, eq=False)
class Robot:
    """A serial chain of body and joint modules, with a tip frame and gravity.

    Parameters
    ----------
    bodies, joints : sequences of equal length ``n`` (body ``i`` is moved by joint ``i``)
    T_last_tip : (4, 4) pose of the tip frame in the last body's frame
    gravity : (3,) gravity acceleration in the world (= base) frame [m/s^2]
    name : label used in reports
    """

    bodies: tuple[BodyModule, ...]
    joints: tuple[JointModule, ...]
    T_last_tip: np.ndarray = field(default_factory=lambda: np.eye(4))
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    name: str = "robot"

    def __post_init__(self) -> None:
        bodies, joints = tuple(self.bodies), tuple(self.joints)
        if len(bodies) == 0:
            raise InputError("bodies: expected at least one body module, got none")
        if len(bodies) != len(joints):
            raise InputError(f"joints: expected one joint per body ({len(bodies)}), got {len(joints)}")
        for b, j in zip(bodies, joints):
            kind = screw_kind(b.screw, b.name)
            if kind != j.kind:
                raise InputError(f"joint {j.name!r}: kind {j.kind!r} does not match the screw of body"
                                 f" {b.name!r} ({kind})")
        object.__setattr__(self, "bodies", bodies)
        object.__setattr__(self, "joints", joints)
        T_tip = check_pose("T_last_tip", self.T_last_tip).copy()
        T_tip.setflags(write=False)
        object.__setattr__(self, "T_last_tip", T_tip)
        g = as_array("gravity", self.gravity, (3,)).copy()
        g.setflags(write=False)
        object.__setattr__(self, "gravity", g)
        # Stacked constants for the passes (read-only).
        for attr, value in (
            ("_screws", np.array([b.screw for b in bodies])),
            ("_inertias", np.array([b.spatial_inertia for b in bodies])),
            ("_armature", np.array([j.armature for j in joints])),
            ("_X_tip", se3.Ad_inv(T_tip)),
        ):
            value.setflags(write=False)
            object.__setattr__(self, attr, value)

    # ------------------------------------------------------------------ derived state
    def compiled_dynamics(self):
        """The compiled :class:`~amgc.dynamics.fast.FastDynamics` of this robot (its packed
        constants ``C`` and the bound robot-pass kernels), built on first use and kept as
        derived (not model) state; ``None`` when the JIT is disabled."""
        try:
            return self.__dict__["_fast_dynamics"]
        except KeyError:
            pass
        fast = None
        if not _jit_disabled_by_environment():
            from amgc.dynamics import fast as fast_module

            if fast_module.JIT_ENABLED:
                fast = fast_module.FastDynamics(self)
        object.__setattr__(self, "_fast_dynamics", fast)
        return fast

    _fast = compiled_dynamics  # the name the methods below use

    def __getstate__(self) -> dict:
        """Pickle the model only: the compiled-dynamics cache is rebuilt on first use."""
        state = dict(self.__dict__)
        state.pop("_fast_dynamics", None)
        return state

    # ------------------------------------------------------------------ properties
    @property
    def dof(self) -> int:
        """Number of joints ``n``."""
        return len(self.bodies)

    @property
    def screws(self) -> np.ndarray:
        """Joint screws ``xi_i`` in body frames, (n, 6)."""
        return self._screws

    @property
    def spatial_inertias(self) -> np.ndarray:
        """Spatial inertias ``M_i`` about body-frame origins, (n, 6, 6)."""
        return self._inertias

    @property
    def pseudo_inertias(self) -> np.ndarray:
        """Pseudo-inertias ``L_i`` (n, 4, 4)."""
        return np.array([b.pseudo_inertia for b in self.bodies])

    @property
    def tip_adjoint_inverse(self) -> np.ndarray:
        """``Ad_{T_last_tip^{-1}}`` (6, 6): a last-body twist expressed in the tip frame."""
        return self._X_tip

    @property
    def armature(self) -> np.ndarray:
        """Motor inertias ``I_m`` (n,)."""
        return self._armature

    @property
    def total_mass(self) -> float:
        """Sum of link masses [kg]."""
        return float(sum(b.mass for b in self.bodies))

    @property
    def base_acceleration(self) -> np.ndarray:
        """``A_0 = (0, -g)``: gravity as a base acceleration (docs/BENCHMARK.md §1), (6,)."""
        return np.concatenate([np.zeros(3), -self.gravity])

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def body_names(self) -> list[str]:
        return [b.name for b in self.bodies]

    def body_index(self, name: str) -> int:
        """Index of the body called ``name``; :class:`UnknownNameError` if there is none."""
        for i, b in enumerate(self.bodies):
            if b.name == name:
                return i
        raise UnknownNameError(f"body: expected one of {self.body_names}, got {name!r}")

    # ------------------------------------------------------------------ variants
    def with_density_scale(self, scale: float) -> "Robot":
        """The same robot with every link's density scaled (``m``, ``h``, ``I`` together)."""
        s = positive_scalar("density_scale", scale)
        bodies = tuple(replace(b, spatial_inertia=s * b.spatial_inertia) for b in self.bodies)
        return replace(self, bodies=bodies)

    def with_inertias(self, spatial_inertias: Sequence[np.ndarray]) -> "Robot":
        """The same kinematics with new spatial inertias (n, 6, 6)."""
        M = as_array("spatial_inertias", spatial_inertias, (self.dof, 6, 6))
        return replace(self, bodies=tuple(replace(b, spatial_inertia=Mi) for b, Mi in zip(self.bodies, M)))

    def with_gravity(self, gravity: np.ndarray) -> "Robot":
        return replace(self, gravity=np.asarray(gravity, dtype=float))

    def with_armature(self, armature: Sequence[float]) -> "Robot":
        a = as_array("armature", armature, (self.dof,))
        return replace(self, joints=tuple(replace(j, armature=float(ai)) for j, ai in zip(self.joints, a)))

    def with_base_pose(self, T_world_base: np.ndarray) -> "Robot":
        """The robot mounted at ``T_world_base`` in a new world frame (gravity rotated along)."""
        T = check_pose("T_world_base", T_world_base)
        b0 = replace(self.bodies[0], T_parent_body_zero=T @ self.bodies[0].T_parent_body_zero)
        return replace(self, bodies=(b0,) + self.bodies[1:], gravity=T[:3, :3] @ self.gravity)

    # ------------------------------------------------------------------ passes
    def create_data(self) -> RobotData:
        """A fresh workspace for this robot."""
        return RobotData(self.dof)

    def _check_q(self, name: str, value) -> np.ndarray:
        bound = MAX_JOINT_EFFORT if name in ("ddq", "tau") else MAX_JOINT_STATE
        return joint_vector(name, value, self.dof, bound)

    @staticmethod
    def _check_workspace(data) -> None:
        """Refuse a ``data`` that is neither ``None`` nor a :class:`RobotData`."""
        if data is not None and not isinstance(data, RobotData):
            raise InputTypeError(f"data: expected a RobotData (robot.create_data()) or None, got"
                                 f" {type(data).__name__}")

    def _screen(self, data, **named) -> None:
        """Refuse bad joint vectors (non-finite, complex, wrong shape, overflowing magnitude,
        ``MAX_JOINT_STATE`` for ``q``/``dq``, ``MAX_JOINT_EFFORT`` for ``ddq``/``tau``) and a
        ``data`` that is not a :class:`RobotData`, before either path runs."""
        self._check_workspace(data)
        screen_joint_inputs(self.dof, ((k, v, MAX_JOINT_EFFORT if k in ("ddq", "tau") else MAX_JOINT_STATE)
                                       for k, v in named.items()))

    def kinematics(self, q: np.ndarray, data: RobotData) -> RobotData:
        """Fill ``T_local``, ``X``, ``T_world``, ``T_world_tip`` for ``q`` (eq. ``Ti``).
        Compiled kernel; the reference is :meth:`kinematics_reference`."""
        self._screen(data, q=q)
        fast = self._fast()
        if fast is None:
            return self.kinematics_reference(q, data)
        return fast.kinematics(q, data)

    def kinematics_reference(self, q: np.ndarray, data: RobotData) -> RobotData:
        """Pure-numpy :meth:`kinematics`: ``T_{i-1,i}(q_i) = T_{i-1,i}(0) exp(xi_i^ q_i)``."""
        q = self._check_q("q", q)
        data.q[:] = q
        T_parent = np.eye(4)
        for i, body in enumerate(self.bodies):
            T = body.local_transform(q[i])
            data.T_local[i] = T
            data.X[i] = se3.Ad_inv(T)
            T_parent = T_parent @ T
            data.T_world[i] = T_parent
        data.T_world_tip[:] = T_parent @ self.T_last_tip
        return data

    def forward_kinematics(self, q: np.ndarray, data: RobotData | None = None) -> Poses:
        """World poses of every body and of the tip frame, (n, 4, 4) and (4, 4)."""
        data = self.kinematics(q, data or self.create_data())
        return Poses(data.T_world.copy(), data.T_world_tip.copy())

    def forward_pass(self, q, dq, ddq, data: RobotData, A0: np.ndarray) -> None:
        """Kinematics plus the twist and acceleration recursions (eqs. ``Ti``, ``Vi``, ``Ai``)
        into ``data`` (``q``, ``dq``, ``ddq`` recorded; ``T_local``, ``X``, ``T_world``,
        ``T_world_tip``, ``V``, ``A`` (n, 6) filled) with the base acceleration ``A0`` (6,)
        (``robot.base_acceleration`` for gravity, zeros for none). No wrenches: the controllers'
        actual and desired passes (MGC, AMGC, VDC, GIC, the adaptive baselines) use it."""
        self.kinematics(q, data)
        data.dq[:] = dq
        data.ddq[:] = ddq
        V_parent = np.zeros(6)
        A_parent = A0
        for i in range(self.dof):
            X, xi = data.X[i], self._screws[i]
            data.V[i] = twist_recursion(X, V_parent, xi, dq[i])
            data.A[i] = acceleration_recursion(X, A_parent, V_parent, xi, dq[i], ddq[i])
            V_parent, A_parent = data.V[i], data.A[i]

    def _backward_pass(self, data: RobotData, armature_ddq: np.ndarray | None) -> None:
        """Wrench recursion (eq. ``Fi``) and joint torques ``tau_i = xi_i^T F_i + I_m ddq_i``."""
        n = self.dof
        for i in range(n - 1, -1, -1):
            child = i + 1 < n
            data.F[i] = wrench_recursion(
                self._inertias[i], data.A[i], data.V[i],
                data.X[i + 1] if child else None, data.F[i + 1] if child else None,
            )
            ddq_i = 0.0 if armature_ddq is None else armature_ddq[i]
            data.tau[i] = joint_torque(self._screws[i], data.F[i], self._armature[i], ddq_i)

    def inverse_dynamics(
        self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, data: RobotData | None = None,
        *, gravity: bool = True, screen: bool = True,
    ) -> np.ndarray:
        """Joint torques ``tau`` (n,) for motion ``(q, dq, ddq)`` by the paper's recursions
        ``Vi``, ``Ai``, ``Fi``, with ``tau_i = xi_i^T F_i + I_m ddq_i``. Equals Pinocchio's ``rnea``.

        Per-body ``V``, ``A``, ``F`` of the pass stay in ``data``; the result is ``data.tau``
        when ``data`` is given, else a new array. ``screen=False`` skips the magnitude screen
        (``|q|, |dq| <= MAX_JOINT_STATE``, ``|ddq| <= MAX_JOINT_EFFORT``; still refusing
        non-finite input on the compiled path): for the recorded states of a diverged run, which
        may be huge but are reported, not refused. Compiled kernel (module docstring); the
        reference is :meth:`inverse_dynamics_reference`.
        """
        fast = self.__dict__.get("_fast_dynamics") or self._fast()  # (the first lookup is the cache)
        if fast is None:
            if screen:
                self._screen(data, q=q, dq=dq, ddq=ddq)
            return self.inverse_dynamics_reference(q, dq, ddq, data, gravity=gravity)
        if type(data) is RobotData:
            # The common path, one dispatch: the kernel screens the inputs (``BOUNDED``); on any
            # refusal (a status, or TypeError for an argument it does not take, e.g. a rebound
            # field's ``buffer = None``) it wrote nothing and FastDynamics below says why.
            try:
                if fast.rnea_kernel(fast.C, pass_flags(gravity, screen), q, dq, ddq, data.buffer) == OK:
                    return data.tau
            except TypeError:
                pass
        self._check_workspace(data)
        if data is None:
            return fast.inverse_dynamics(q, dq, ddq, self.create_data(), gravity, screen).copy()
        return fast.inverse_dynamics(q, dq, ddq, data, gravity, screen)

    def inverse_dynamics_reference(
        self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, data: RobotData | None = None,
        *, gravity: bool = True,
    ) -> np.ndarray:
        """:meth:`inverse_dynamics` by the pure-numpy recursions of
        :mod:`amgc.dynamics.recursions` (the reference implementation)."""
        q = self._check_q("q", q)
        dq = self._check_q("dq", dq)
        ddq = self._check_q("ddq", ddq)
        own = data is None
        data = data or self.create_data()
        A0 = self.base_acceleration if gravity else np.zeros(6)
        self.forward_pass(q, dq, ddq, data, A0)
        self._backward_pass(data, ddq)
        return data.tau.copy() if own else data.tau

    def gravity_torques(self, q: np.ndarray, data: RobotData | None = None) -> np.ndarray:
        """Static torques ``G(q)`` (n,) [N m]."""
        z = np.zeros(self.dof)
        return np.array(self.inverse_dynamics(q, z, z, data))

    def bias_forces(self, q: np.ndarray, dq: np.ndarray, data: RobotData | None = None) -> np.ndarray:
        """``C(q, dq) dq + G(q)`` (n,), the torques at zero acceleration."""
        return np.array(self.inverse_dynamics(q, dq, np.zeros(self.dof), data))

    def mass_matrix(self, q: np.ndarray, data: RobotData | None = None) -> np.ndarray:
        """Joint-space inertia ``M(q)`` (n, n), armature on the diagonal (composite-rigid-body
        algorithm on the same modules: ``Ic_i = M_i + X_{i+1}^T Ic_{i+1} X_{i+1}``). Equals
        Pinocchio's ``crba``.

        The result is ``data.mass_matrix`` when ``data`` is given, else a new array. Compiled
        kernel; the reference is :meth:`mass_matrix_reference`."""
        self._screen(data, q=q)
        fast = self._fast()
        if fast is None:
            return self.mass_matrix_reference(q, data)
        if data is None:
            return fast.mass_matrix(q, self.create_data()).copy()
        return fast.mass_matrix(q, data)

    def mass_matrix_reference(self, q: np.ndarray, data: RobotData | None = None) -> np.ndarray:
        """:meth:`mass_matrix` in pure numpy (the reference implementation)."""
        own = data is None
        data = self.kinematics(q, data or self.create_data())
        n = self.dof
        H = data.mass_matrix
        Ic = data.composite
        for i in range(n - 1, -1, -1):
            Ic[i] = self._inertias[i]
            if i + 1 < n:
                Ic[i] += data.X[i + 1].T @ Ic[i + 1] @ data.X[i + 1]
        for i in range(n):
            F = Ic[i] @ self._screws[i]
            H[i, i] = self._screws[i] @ F + self._armature[i]
            for j in range(i - 1, -1, -1):
                F = data.X[j + 1].T @ F
                H[i, j] = H[j, i] = self._screws[j] @ F
        return H.copy() if own else H

    def forward_dynamics(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, data: RobotData | None = None,
        *, screen: bool = True,
    ) -> np.ndarray:
        """Joint accelerations ``ddq = M(q)^{-1} (tau - C(q, dq) dq - G(q))`` (n,), a new array
        (also left in ``data.ddq_out``). Equals Pinocchio's ``aba``.

        ``data`` keeps the bias pass (``tau`` = ``C dq + G``, ``V``, ``A``, ``F``) and
        ``mass_matrix``. ``screen=False`` skips the magnitude screen of the inputs (the plants'
        RK4 stages, whose own checks turn a blown-up state into a
        :class:`~amgc.errors.DivergenceError`). Compiled kernel (RNEA + CRBA + Cholesky); the
        reference is :meth:`forward_dynamics_reference`."""
        fast = self.__dict__.get("_fast_dynamics") or self._fast()
        if fast is None:
            if screen:
                self._screen(data, tau=tau, q=q, dq=dq)  # tau first, as the reference
            return self.forward_dynamics_reference(q, dq, tau, data)
        if type(data) is RobotData:  # the common path, one dispatch (as inverse_dynamics)
            try:
                if fast.forward_dynamics_kernel(fast.C, pass_flags(True, screen), q, dq, tau, data.buffer) == OK:
                    return data.ddq_out.copy()
            except TypeError:
                pass
        self._check_workspace(data)  # the magnitude screen runs in the kernel (tau, q, dq)
        return fast.forward_dynamics(q, dq, tau, data or self.create_data(), screen).copy()

    def forward_dynamics_reference(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, data: RobotData | None = None
    ) -> np.ndarray:
        """:meth:`forward_dynamics` in pure numpy: reference RNEA bias, reference CRBA and
        ``np.linalg.solve`` (the reference implementation)."""
        tau = self._check_q("tau", tau)
        data = data or self.create_data()
        h = np.array(self.inverse_dynamics_reference(q, dq, np.zeros(self.dof), data))
        H = self.mass_matrix_reference(q, data)
        ddq = np.linalg.solve(H, tau - h)
        data.ddq_out[:] = ddq
        return ddq

    def body_jacobian(self, q: np.ndarray, data: RobotData | None = None) -> np.ndarray:
        """Body Jacobian of the tip frame (6, n): ``V_tip = J_b(q) dq`` in the tip frame,
        column ``j`` = ``Ad_{T_tip^{-1} T_j} xi_j``."""
        data = self.kinematics(q, data or self.create_data())
        T_tip_inv = se3.inverse(data.T_world_tip)
        J = np.empty((6, self.dof))
        for j in range(self.dof):
            J[:, j] = se3.Ad(T_tip_inv @ data.T_world[j]) @ self._screws[j]
        return J

    def tip_twist(self, q: np.ndarray, dq: np.ndarray, data: RobotData | None = None) -> np.ndarray:
        """Body twist of the tip frame (6,)."""
        return self.body_jacobian(q, data) @ self._check_q("dq", dq)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_urdf(cls, path, tip: str, **kwargs) -> "Robot":
        """Serial chain from a URDF, base .. ``tip`` (a link or frame name), by Pinocchio's parser.

        Fixed joints are merged into their parent bodies; see :func:`amgc.model.urdf.robot_from_urdf`.
        """
        from amgc.model.urdf import robot_from_urdf

        return robot_from_urdf(path, tip, **kwargs)

    @classmethod
    def from_mjcf(cls, path, tip: str, **kwargs) -> "Robot":
        """Serial chain from an MJCF file (MuJoCo's XML), base .. ``tip`` (a body or site name),
        by Pinocchio's MJCF reader; see :func:`amgc.model.urdf.robot_from_mjcf`."""
        from amgc.model.urdf import robot_from_mjcf

        return robot_from_mjcf(path, tip, **kwargs)

    @classmethod
    def from_pinocchio(cls, model, tip: str, **kwargs) -> "Robot":
        """Serial chain of a ``pinocchio.Model``, root .. frame ``tip``; see
        :func:`amgc.model.urdf.robot_from_pinocchio`."""
        from amgc.model.urdf import robot_from_pinocchio

        return robot_from_pinocchio(model, tip, **kwargs)

    def summary(self) -> str:
        """A human-readable table of the chain."""
        lines = [f"{self.name}: {self.dof} joints, total mass {self.total_mass:.3f} kg,"
                 f" gravity {self.gravity.tolist()} m/s^2"]
        lines.append(f"{'#':>2} {'joint':<16} {'kind':<9} {'body':<16} {'mass kg':>10}"
                     f" {'com (body frame) m':>26} {'armature':>9}")
        for i, (b, j) in enumerate(zip(self.bodies, self.joints)):
            c = ", ".join(f"{x:+.3f}" for x in b.com)
            lines.append(f"{i + 1:>2} {j.name:<16} {j.kind:<9} {b.name:<16} {b.mass:>10.3f} {c:>26} {j.armature:>9.3g}")
        return "\n".join(lines)
