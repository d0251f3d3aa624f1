"""Plants: the simulated robots a controller runs against.

A plant integrates the dynamics of *its own* (true) :class:`~amgc.model.robot.Robot`, which
may differ from the controller's model, between control ticks with the torque held constant
over the tick (zero-order hold)::

    M(q) ddq + C(q, dq) dq + G(q) = tau + tau_passive(dq)
    tau_passive(dq) = -(damping + friction_viscous) * dq - friction_coulomb * tanh(dq / COULOMB_VELOCITY)

``M`` includes the armature (motor inertia) on its diagonal. Damping and friction are
per-joint, non-negative, default 0; they are plant-only effects for robustness studies (the
controllers' models have none). The Coulomb term is smoothed by ``tanh`` with the velocity
scale :data:`COULOMB_VELOCITY` = 0.01 rad/s (or m/s for prismatic joints), so the dynamics
stay smooth and RK4 keeps its order.

Three interchangeable back-ends (:func:`make_plant`):

- ``"native"``: :class:`NativePlant`, our ``Robot.forward_dynamics`` in classic RK4 on ``(q, dq)``;
- ``"pinocchio"``: :class:`PinocchioPlant`, the same RK4 with ``pin.aba`` on
  :func:`~amgc.model.pinocchio_bridge.to_pinocchio`;
- ``"mujoco"``: :class:`MujocoPlant`, MuJoCo's own RK4 (``mjINT_RK4``) on the MJCF of
  :func:`~amgc.sim.mjcf.robot_to_mjcf`, torques through ``qfrc_applied``.

``step(tau, dt)`` advances by ``dt`` [s] in ``substeps`` RK4 steps of ``dt / substeps``.

Energy: ``E = 1/2 dq^T M(q) dq - sum_i m_i g . p_com,i`` [J] (``g`` the world gravity vector,
``p_com,i`` the world position of body ``i``'s centre of mass; armature kinetic energy
included). Each back-end computes it with its own library (see the classes); the three
agree to round-off.
"""

from __future__ import annotations

import math

from abc import ABC, abstractmethod
from typing import Any, NamedTuple

import numpy as np

from amgc._validation import as_array, positive_scalar
from amgc.errors import DivergenceError, InputError, InputTypeError, UnknownNameError
from amgc.model.robot import Robot
from amgc.sim.mjcf import per_joint, robot_to_mjcf

#: Velocity scale of the smooth Coulomb friction ``-fc tanh(dq / COULOMB_VELOCITY)`` [rad/s or m/s].
COULOMB_VELOCITY = 0.01

#: Names accepted by :func:`make_plant`.
PLANT_KINDS = ("native", "pinocchio", "mujoco")


class Plant(ABC):
    """A simulated robot with state ``(q, dq)`` (each (n,), rad or m and rad/s or m/s).

    Parameters
    ----------
    robot : the plant's (true) model.
    substeps : number of integration steps per :meth:`step` (each of ``dt / substeps``).
    damping : joint damping ``d`` [N m s/rad or N s/m], scalar or (n,), force ``-d dq``.
    friction_viscous : viscous friction ``fv`` (same units), scalar or (n,), force ``-fv dq``.
    friction_coulomb : Coulomb friction ``fc`` [N m or N], scalar or (n,), force
        ``-fc tanh(dq / COULOMB_VELOCITY)``.
    contact : a :class:`~amgc.sim.contact.ContactSurface` the tip sphere touches, or ``None``
        (free space, the default: the plant is exactly as without the argument). The RK4
        plants add the penalty surface's wrench as ``J_b(q)^T F_ext(q, dq)`` at every RK4
        stage; MuJoCo gets the plate, the tip sphere and a contact pair in its MJCF.
    """

    kind: str = ""

    def __init__(
        self,
        robot: Robot,
        *,
        substeps: int = 1,
        damping: np.ndarray | float = 0.0,
        friction_viscous: np.ndarray | float = 0.0,
        friction_coulomb: np.ndarray | float = 0.0,
        contact=None,
    ) -> None:
        if not isinstance(robot, Robot):
            raise InputTypeError(f"robot: expected an amgc Robot, got {type(robot).__name__}")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise InputError(f"substeps: expected a positive integer, got {substeps!r}")
        self.robot = robot
        self.substeps = int(substeps)
        n = robot.dof
        self.damping = per_joint("damping", damping, n)
        self.friction_viscous = per_joint("friction_viscous", friction_viscous, n)
        self.friction_coulomb = per_joint("friction_coulomb", friction_coulomb, n)
        for a in (self.damping, self.friction_viscous, self.friction_coulomb):
            a.setflags(write=False)
        self._q = np.zeros(n)
        self._dq = np.zeros(n)
        self._time = 0.0
        self.contact = _check_contact(contact)

    # ------------------------------------------------------------------ state
    @property
    def dof(self) -> int:
        """Number of joints ``n``."""
        return self.robot.dof

    @property
    def q(self) -> np.ndarray:
        """Joint positions (n,) [rad or m] (a copy)."""
        return self._q.copy()

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities (n,) [rad/s or m/s] (a copy)."""
        return self._dq.copy()

    def set_time(self, t: float) -> None:
        """Set the plant clock [s] (after compiled code advanced the state, :class:`CompiledPlant`)."""
        self._time = float(t)

    @property
    def time(self) -> float:
        """Simulated time since the last :meth:`reset` [s]."""
        return self._time

    def reset(self, q0: np.ndarray, dq0: np.ndarray | None = None) -> None:
        """Set the state to ``(q0, dq0)`` (each (n,); ``dq0`` defaults to zero) and time to 0."""
        n = self.dof
        q0 = as_array("q0", q0, (n,))
        dq0 = np.zeros(n) if dq0 is None else as_array("dq0", dq0, (n,))
        self._q[:] = q0
        self._dq[:] = dq0
        self._time = 0.0
        self._on_reset()

    def _on_reset(self) -> None:
        """Hook: push the state into a back-end (MuJoCo)."""

    # ------------------------------------------------------------------ dynamics
    def passive_torque(self, dq: np.ndarray) -> np.ndarray:
        """Damping and friction generalized forces ``tau_passive(dq)`` (n,) [N m or N]."""
        return (
            -(self.damping + self.friction_viscous) * dq
            - self.friction_coulomb * np.tanh(dq / COULOMB_VELOCITY)
        )

    def _check_tau(self, tau) -> np.ndarray:
        return as_array("tau", tau, (self.dof,))

    def step(self, tau: np.ndarray, dt: float) -> None:
        """Advance the state by ``dt`` [s] with the joint torques ``tau`` (n,) [N m or N] held.

        Raises :class:`~amgc.errors.DivergenceError` when the state becomes non-finite.
        """
        if not (type(tau) is np.ndarray and tau.dtype == np.float64 and tau.shape == (self.dof,)
                and np.isfinite(tau).all()):
            tau = self._check_tau(tau)  # the slow path names what is wrong
        if not (type(dt) is float and dt > 0.0 and math.isfinite(dt)):
            dt = positive_scalar("dt", dt)
        self._advance(tau, dt)
        self._time += dt
        if not (np.isfinite(self._q).all() and np.isfinite(self._dq).all()):
            raise DivergenceError(
                f"{self.kind} plant: non-finite state at t = {self._time:.6g} s",
                time=self._time, where="state",
            )

    @abstractmethod
    def _advance(self, tau: np.ndarray, dt: float) -> None:
        """Integrate ``self._q``, ``self._dq`` over ``dt`` with ``tau`` held (validated)."""

    @abstractmethod
    def acceleration(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations ``ddq`` (n,) of the plant model at ``(q, dq)`` under ``tau``,
        damping and friction included [rad/s^2 or m/s^2]."""

    @abstractmethod
    def energy(self) -> float:
        """Kinetic plus potential energy of the current state [J] (module docstring)."""

    # ------------------------------------------------------------------ contact (issue 16)
    def tip_contact(self) -> tuple[np.ndarray, float, float, np.ndarray, np.ndarray]:
        """The environment at the current state: its wrench on the tip ``(torque, force)``
        (6,) [N m, N] in the tip frame, the normal force [N], the penetration [m], the tip
        pose (4, 4) and the tip body twist (6,). :class:`InputError` without a contact."""
        if self.contact is None:
            raise InputError("contact: this plant has no contact surface (give contact= to make_plant)")
        data = self.robot.create_data() if getattr(self, "_cdata", None) is None else self._cdata
        self._cdata = data
        J = self.robot.body_jacobian(self._q, data)
        V = J @ self._dq
        T = data.T_world_tip.copy()
        W, f_n, delta = self._environment_wrench(T, V)
        return W, f_n, delta, T, V

    def _environment_wrench(self, T_tip: np.ndarray, V_tip: np.ndarray) -> tuple[np.ndarray, float, float]:
        """``(W, f_n, delta)`` at the current state; the penalty surface by default."""
        return self.contact.penalty_wrench(T_tip, V_tip)

    def acceleration_and_tip_wrench(self, q: np.ndarray, dq: np.ndarray,
                                    tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`acceleration` at ``(q, dq, tau)`` and the environment's wrench on the tip
        (6,) ``(torque, force)`` [N m, N] in the tip frame that goes with it (the penalty
        surface's depends on ``(q, dq)`` only; MuJoCo's on ``tau`` too)."""
        ddq = self.acceleration(q, dq, tau)
        data = self.__dict__.get("_sdata")
        if data is None:
            data = self._sdata = self.robot.create_data()
        J = self.robot.body_jacobian(np.asarray(q, dtype=float), data)
        W, _, _ = self.contact.penalty_wrench(data.T_world_tip, J @ np.asarray(dq, dtype=float))
        return ddq, W

    def _contact_torque(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``J_b(q)^T F_ext(q, dq)`` (n,): the penalty surface's generalized force."""
        data = self.__dict__.get("_sdata")
        if data is None:
            data = self._sdata = self.robot.create_data()
        J = self.robot.body_jacobian(q, data)
        W, _, _ = self.contact.penalty_wrench(data.T_world_tip, J @ dq)
        return J.T @ W


class _RK4Plant(Plant):
    """Classic fourth-order Runge-Kutta on ``x = (q, dq)``, ``dx/dt = (dq, ddq(q, dq, tau))``."""

    def __init__(self, robot: Robot, **kwargs) -> None:
        super().__init__(robot, **kwargs)
        n = robot.dof
        self._qs = np.zeros(n)
        self._vs = np.zeros(n)
        self._kq = np.zeros(n)
        self._kv = np.zeros(n)
        self._tau_total = np.zeros(n)

    @abstractmethod
    def _ddq(self, q: np.ndarray, dq: np.ndarray, tau_total: np.ndarray) -> np.ndarray:
        """Rigid-body forward dynamics at ``(q, dq)`` under the total generalized force."""

    def _f(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        if not (np.isfinite(q).all() and np.isfinite(dq).all()):
            raise DivergenceError(
                f"{self.kind} plant: non-finite state in an RK4 stage after t = {self._time:.6g} s",
                time=self._time, where="state",
            )
        np.add(tau, self.passive_torque(dq), out=self._tau_total)
        if self.contact is not None:
            self._tau_total += self._contact_torque(q, dq)
        return self._ddq(q, dq, self._tau_total)

    def acceleration(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        n = self.dof
        q = as_array("q", q, (n,))
        dq = as_array("dq", dq, (n,))
        tau = self._check_tau(tau)
        return np.array(self._f(q, dq, tau))

    def _advance(self, tau: np.ndarray, dt: float) -> None:
        h = dt / self.substeps
        q, v = self._q, self._dq
        qs, vs, kq, kv = self._qs, self._vs, self._kq, self._kv
        for _ in range(self.substeps):
            a1 = self._f(q, v, tau)
            kq[:] = v
            kv[:] = a1
            np.multiply(0.5 * h, v, out=qs)
            qs += q
            np.multiply(0.5 * h, a1, out=vs)
            vs += v
            a2 = self._f(qs, vs, tau)
            kq += 2.0 * vs
            kv += 2.0 * a2
            np.multiply(0.5 * h, vs, out=qs)  # vs holds the stage-2 velocity
            qs += q
            np.multiply(0.5 * h, a2, out=vs)
            vs += v
            a3 = self._f(qs, vs, tau)
            kq += 2.0 * vs
            kv += 2.0 * a3
            np.multiply(h, vs, out=qs)
            qs += q
            np.multiply(h, a3, out=vs)
            vs += v
            a4 = self._f(qs, vs, tau)
            kq += vs
            kv += a4
            q += (h / 6.0) * kq
            v += (h / 6.0) * kv


class CompiledPlant(NamedTuple):
    """A plant's compiled step (:meth:`NativePlant.compiled_plant`), the one way compiled code
    (:mod:`amgc.sim.fast_loop`) drives a plant: the packed constants ``C`` of its robot
    (:mod:`amgc.compiled.layout`), its live state arrays ``q``, ``dq`` (n,) (writable,
    integrated in place), the viscous coefficients ``viscous`` (n,) [N m s/rad] of the passive
    force ``-viscous * dq``, the RK4 ``substeps`` per control tick, and the step kernel
    ``step`` with its work buffer size ``work_size(n)`` (signature
    :data:`amgc.compiled.core.PLANT`; the loop calls it through a function pointer, as it calls
    a controller's tick; default :func:`amgc.compiled.loop.native_plant_step`). After advancing
    the state, the caller sets the clock with :meth:`Plant.set_time`."""

    C: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    viscous: np.ndarray
    substeps: int
    step: Any = None
    work_size: Any = None


class NativePlant(_RK4Plant):
    """RK4 on our :meth:`Robot.forward_dynamics` (recursive Newton-Euler bias + CRBA + solve).

    Energy from our model: ``1/2 dq^T M dq`` (CRBA, armature included) and
    ``-sum m_i g . p_com,i`` from our forward kinematics. One ``RobotData`` is reused.
    """

    kind = "native"

    def __init__(self, robot: Robot, **kwargs) -> None:
        super().__init__(robot, **kwargs)
        self._data = robot.create_data()
        self._masses = np.array([b.mass for b in robot.bodies])
        self._coms = np.array([np.append(b.com, 1.0) for b in robot.bodies])  # (n, 4)

    def _ddq(self, q, dq, tau_total):
        return self.robot.forward_dynamics(q, dq, tau_total, self._data, screen=False)  # RK4 stage: _f checks

    def compiled_plant(self) -> CompiledPlant | None:
        """This plant's :class:`CompiledPlant` (live state arrays), or ``None`` when its step is
        not compiled (JIT disabled, or Coulomb friction: the numpy RK4)."""
        fd = self.robot.compiled_dynamics()
        if fd is None or np.any(self.friction_coulomb > 0.0):
            return None
        from amgc.compiled.cache import import_kernels

        loop = import_kernels("loop")  # compiles nothing: the step on first use
        viscous = np.ascontiguousarray(self.damping + self.friction_viscous, dtype=np.float64)
        return CompiledPlant(fd.C, self._q, self._dq, viscous, int(self.substeps), loop.native_plant_step,
                             loop.plant_work_size)

    def _advance(self, tau: np.ndarray, dt: float) -> None:
        """The compiled RK4 (:meth:`FastDynamics.rk4_step`) when the passive forces are
        viscous only; the numpy RK4 of :class:`_RK4Plant` otherwise (smooth Coulomb friction)."""
        fast = self.__dict__.get("_fast_rk4", False)
        if fast is False:  # decided once per plant
            fd = self.robot.compiled_dynamics()
            fast = None if fd is None or np.any(self.friction_coulomb > 0.0) or self.contact is not None else fd
            self._fast_rk4 = fast
            self._viscous = np.ascontiguousarray(self.damping + self.friction_viscous, dtype=float)
        if fast is None:
            return super()._advance(tau, dt)
        try:
            fast.rk4_step(self._q, self._dq, tau, self._viscous, dt, self.substeps)
        except np.linalg.LinAlgError as exc:  # a stage left the finite states (M(q) of NaN q)
            raise DivergenceError(
                f"{self.kind} plant: non-finite state in an RK4 stage after t = {self._time:.6g} s ({exc})",
                time=self._time, where="state",
            ) from exc

    def energy(self) -> float:
        data = self.robot.kinematics(self._q, self._data)
        M = self.robot.mass_matrix(self._q, data)
        kinetic = 0.5 * float(self._dq @ M @ self._dq)
        p_com = np.einsum("nij,nj->ni", data.T_world[:, :3, :], self._coms)  # (n, 3)
        potential = -float(self._masses @ (p_com @ self.robot.gravity))
        return kinetic + potential


class PinocchioPlant(_RK4Plant):
    """RK4 on Pinocchio's articulated-body algorithm ``pin.aba`` (armature included).

    ``model`` (``pin.Model``) and ``data`` are exposed. Energy: ``1/2 dq^T crba(q) dq`` +
    ``pin.computePotentialEnergy`` (same convention as ours). Pinocchio's own
    ``computeKineticEnergy`` is *not* used: in Pinocchio 4.1 it adds the armature term for
    the (unaligned) prismatic joints but not for the revolute ones.
    """

    kind = "pinocchio"

    def __init__(self, robot: Robot, **kwargs) -> None:
        import pinocchio as pin

        from amgc.model.pinocchio_bridge import to_pinocchio

        super().__init__(robot, **kwargs)
        self._pin = pin
        self.model = to_pinocchio(robot)
        self.data = self.model.createData()

    def _ddq(self, q, dq, tau_total):
        return self._pin.aba(self.model, self.data, q, dq, tau_total)

    def energy(self) -> float:
        pin = self._pin
        M = np.array(pin.crba(self.model, self.data, self._q))
        M = np.triu(M) + np.triu(M, 1).T
        kinetic = 0.5 * float(self._dq @ M @ self._dq)
        return kinetic + float(pin.computePotentialEnergy(self.model, self.data, self._q))


class MujocoPlant(Plant):
    """MuJoCo's RK4 (``mjINT_RK4``) on the MJCF of :func:`~amgc.sim.mjcf.robot_to_mjcf`.

    ``tau`` enters as ``data.qfrc_applied`` (generalized forces, held over each ``mj_step``;
    MuJoCo's RK4 keeps it constant across the four stages, a zero-order hold). Damping and
    viscous friction are the joints' MuJoCo ``damping`` (passive force ``-d qvel``, evaluated
    at every RK4 stage, as in the other plants). The smooth Coulomb term is added to
    ``qfrc_applied`` at the start of each ``mj_step`` and held over it (MuJoCo has no smooth
    per-stage hook short of a global ``mjcb_passive`` callback): an O(h) deviation from the
    other plants when ``friction_coulomb > 0``, none otherwise.

    ``opt.timestep`` is ``dt / substeps`` (set at construction from ``dt`` and updated when
    :meth:`step` gets another ``dt``).

    ``model``: the user's own MJCF scene instead of the generated one: a ``mujoco.MjModel`` or
    the path of an MJCF file (geoms, contacts, other bodies and its integrator kept; a copy is
    used). The robot's joints are matched to the scene's by name (hinge for revolute, slide for
    prismatic); the plant's state is theirs, every other degree of freedom of the scene evolves
    under MuJoCo alone from its ``qpos0``. The scene's actuators are disabled: amgc's torques
    enter as ``qfrc_applied`` at the matched joints (effort limits come from the robot model).
    At construction the scene's joint-space inertia and gravity torques at the robot's ``q = 0``
    (other joints at ``qpos0``) are compared with the robot model's: a ``UserWarning`` gives
    the relative difference when it exceeds ``inertia_tolerance`` (``inertia_mismatch``
    keeps the two numbers). Auto-reset on bad accelerations is disabled: a
    diverging simulation raises :class:`~amgc.errors.DivergenceError` instead of silently
    restarting (MuJoCo's own warning still goes through its handler, by default stdout and
    ``./MUJOCO_LOG.TXT``; ``mujoco.set_mju_user_warning`` redirects it). ``model``
    (``mujoco.MjModel``), ``data`` and ``mjcf`` (str) are exposed.

    Energy: MuJoCo's own (``mjENBL_ENERGY``; ``data.energy = (potential, kinetic)`` computed
    by ``mj_forward`` on a scratch ``MjData``). MuJoCo's potential is ``-sum m_i g . xipos_i``
    (the same sign and zero as ours; no springs here) and its kinetic energy is
    ``1/2 qvel^T qM qvel`` with armature included, so it equals the native definition to
    round-off (checked in the tests). Note that after ``mj_step`` ``data.energy`` belongs to
    the state *before* the step; hence the scratch evaluation.
    """

    kind = "mujoco"

    def __init__(self, robot: Robot, *, dt: float = 1e-3, model=None, inertia_tolerance: float = 1e-6,
                 **kwargs) -> None:
        import mujoco

        super().__init__(robot, **kwargs)
        self._mj = mujoco
        h = positive_scalar("dt", dt) / self.substeps
        self._qadr = self._vadr = None  # the robot's joints in a user scene (None: generated MJCF)
        if model is None:
            self.mjcf = robot_to_mjcf(
                robot, timestep=h, damping=self.damping + self.friction_viscous, integrator="RK4",
                contact=self.contact,
            )
            self.model = mujoco.MjModel.from_xml_string(self.mjcf)
        else:
            if self.contact is not None:
                raise InputError("contact: a user scene (model=) brings its own geoms; expected contact=None")
            if np.any(self.damping > 0) or np.any(self.friction_viscous > 0):
                raise InputError("damping: a user scene brings its own joint damping; expected 0 with model=")
            self.mjcf = None
            self.model = self._user_model(model)
        self.model.opt.timestep = h
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self.model.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)
        W = mujoco.mjtWarning
        self._bad_warnings = (int(W.mjWARN_BADQPOS), int(W.mjWARN_BADQVEL), int(W.mjWARN_BADQACC))
        self._warning_counts = (0, 0, 0)
        self.inertia_mismatch: dict[str, float] | None = None
        if model is not None:
            self._check_inertia(inertia_tolerance)
        elif self.model.nq != robot.dof or self.model.nv != robot.dof:
            raise InputError(
                f"robot: MJCF has nq={self.model.nq}, nv={self.model.nv}, expected {robot.dof}"
            )

    # ------------------------------------------------------------------ user scene (#11)
    def _user_model(self, model):
        """A copy of the user's ``MjModel`` (or the compiled MJCF file), actuators disabled,
        with the robot's joints located by name."""
        import copy
        from pathlib import Path

        mj = self._mj
        if isinstance(model, (str, Path)):
            path = Path(model)
            if not path.is_file():
                raise InputError(f"model: expected an MJCF file or a mujoco.MjModel, got {str(path)!r} (no such file)")
            try:
                model = mj.MjModel.from_xml_path(str(path))
            except Exception as exc:
                raise InputError(f"model: MuJoCo could not load {str(path)!r}: {exc}") from exc
        elif isinstance(model, mj.MjModel):
            model = copy.deepcopy(model)
        else:
            raise InputTypeError(f"model: expected an MJCF path or a mujoco.MjModel, got {type(model).__name__}")
        want = {"revolute": int(mj.mjtJoint.mjJNT_HINGE), "prismatic": int(mj.mjtJoint.mjJNT_SLIDE)}
        qadr, vadr, missing = [], [], []
        for joint in self.robot.joints:
            jid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, joint.name)
            if jid < 0:
                missing.append(joint.name)
                continue
            if int(model.jnt_type[jid]) != want[joint.kind]:
                raise InputError(f"model: joint {joint.name!r} of the scene is not a {joint.kind} joint"
                                 f" (MuJoCo type {int(model.jnt_type[jid])})")
            qadr.append(int(model.jnt_qposadr[jid]))
            vadr.append(int(model.jnt_dofadr[jid]))
        if missing:
            names = [mj.mj_id2name(model, mj.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
            raise UnknownNameError(f"model: the scene has no joints named {missing}; its joints are {names}")
        self._qadr, self._vadr = np.array(qadr), np.array(vadr)
        model.opt.disableflags |= int(mj.mjtDisableBit.mjDSBL_ACTUATION)
        return model

    def _check_inertia(self, tolerance: float) -> None:
        """Compare the scene's ``M(q)`` and ``G(q)`` at ``q = 0`` with the robot model's."""
        import warnings

        mj, m = self._mj, self.model
        d = mj.MjData(m)
        n = self.dof
        M_full = np.zeros((m.nv, m.nv))
        mj.mj_forward(m, d)
        mj.mj_fullM(m, d, M_full)
        v = self._vadr
        M_scene = M_full[np.ix_(v, v)]
        G_scene = d.qfrc_bias[v].copy()
        M_ours = self.robot.mass_matrix(np.zeros(n))
        G_ours = self.robot.gravity_torques(np.zeros(n))
        dM = float(np.abs(M_scene - M_ours).max() / max(np.abs(M_ours).max(), 1e-300))
        dG = float(np.abs(G_scene - G_ours).max() / max(np.abs(G_ours).max(), 1e-12))
        self.inertia_mismatch = {"mass_matrix": dM, "gravity_torque": dG}
        if max(dM, dG) > tolerance:
            from amgc.model.urdf import caller_stacklevel as _caller_stacklevel

            warnings.warn(
                f"mujoco plant: the scene's inertias differ from the robot model {self.robot.name!r}: mass"
                f" matrix by {dM:.2e}, gravity torques by {dG:.2e} (relative, at q = 0); the controller's"
                " model is not the plant", stacklevel=_caller_stacklevel())

    def _on_reset(self) -> None:
        mj = self._mj
        mj.mj_resetData(self.model, self.data)
        self._warning_counts = (0, 0, 0)
        self._put_state(self.data)
        mj.mj_forward(self.model, self.data)

    def _put_state(self, d, q=None, dq=None) -> None:
        q = self._q if q is None else q
        dq = self._dq if dq is None else dq
        if self._qadr is None:
            d.qpos[:] = q
            d.qvel[:] = dq
        else:
            d.qpos[self._qadr] = q
            d.qvel[self._vadr] = dq

    def _advance(self, tau: np.ndarray, dt: float) -> None:
        mj, m, d = self._mj, self.model, self.data
        h = dt / self.substeps
        if m.opt.timestep != h:
            m.opt.timestep = h
        # MuJoCo's state is the plant state (in case a caller touched data).
        self._put_state(d)
        coulomb = np.any(self.friction_coulomb > 0.0)
        v = slice(None) if self._vadr is None else self._vadr
        for _ in range(self.substeps):
            if coulomb:
                d.qfrc_applied[v] = tau - self.friction_coulomb * np.tanh(d.qvel[v] / COULOMB_VELOCITY)
            else:
                d.qfrc_applied[v] = tau
            mj.mj_step(m, d)
        self._q[:] = d.qpos if self._qadr is None else d.qpos[self._qadr]
        self._dq[:] = d.qvel if self._vadr is None else d.qvel[self._vadr]
        counts = tuple(int(d.warning[w].number) for w in self._bad_warnings)
        if counts != self._warning_counts:
            self._warning_counts = counts
            raise DivergenceError(
                "mujoco plant: MuJoCo flagged a bad (NaN, Inf or > 1e10) qpos/qvel/qacc"
                f" after t = {self._time:.6g} s",
                time=self._time, where="state",
            )

    def acceleration(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        n = self.dof
        q = as_array("q", q, (n,))
        dq = as_array("dq", dq, (n,))
        tau = self._check_tau(tau)
        s = self._scratch
        if self._vadr is not None:  # the scene's other degrees of freedom as they are now
            s.qpos[:], s.qvel[:] = self.data.qpos, self.data.qvel
        self._put_state(s, q, dq)
        v = slice(None) if self._vadr is None else self._vadr
        s.qfrc_applied[v] = tau - self.friction_coulomb * np.tanh(dq / COULOMB_VELOCITY)
        self._mj.mj_forward(self.model, s)
        return s.qacc[v].copy()

    def _environment_wrench(self, T_tip, V_tip):
        """The tip's contact wrench from MuJoCo's constraint forces at the current state under
        the generalized force of the last step (MuJoCo's soft contact force depends on the
        applied force; ``mj_forward`` on the scratch data; ``mj_contactForce`` per contact, in the contact
        frame whose normal points from the tip sphere (geom1) to the plate: the force on the
        tip is minus the frame's transpose times it)."""
        mj, s = self._mj, self._scratch
        s.qpos[:] = self._q
        s.qvel[:] = self._dq
        s.qfrc_applied[:] = self.data.qfrc_applied  # the generalized force held over the last step
        mj.mj_forward(self.model, s)
        return self._scratch_contact_wrench(T_tip)

    def acceleration_and_tip_wrench(self, q, dq, tau):
        """:meth:`Plant.acceleration_and_tip_wrench`: the contact wrench of the same
        ``mj_forward`` (under ``tau``) as the acceleration."""
        ddq = self.acceleration(q, dq, tau)
        data = self.__dict__.get("_sdata")
        if data is None:
            data = self._sdata = self.robot.create_data()
        self.robot.kinematics(np.asarray(q, dtype=float), data)
        return ddq, self._scratch_contact_wrench(data.T_world_tip)[0]

    def _scratch_contact_wrench(self, T_tip):
        """``(W, f_n, delta)`` from the contacts of the scratch data's last ``mj_forward``."""
        mj, s = self._mj, self._scratch
        R, p = T_tip[:3, :3], T_tip[:3, 3]
        f = np.zeros(3)
        m = np.zeros(3)
        out = np.zeros(6)
        for i in range(s.ncon):
            c = s.contact[i]
            mj.mj_contactForce(self.model, s, i, out)
            frame = c.frame.reshape(3, 3)
            fi = -(frame.T @ out[:3])
            ti = -(frame.T @ out[3:])
            f += fi
            m += ti + np.cross(c.pos - p, fi)
        W = np.concatenate([R.T @ m, R.T @ f])
        return W, float(self.contact.normal @ f), self.contact.penetration(p)

    def energy(self) -> float:
        s = self._scratch
        if self._vadr is not None:
            s.qpos[:], s.qvel[:] = self.data.qpos, self.data.qvel
        self._put_state(s)
        self._mj.mj_forward(self.model, s)
        return float(s.energy[0] + s.energy[1])


def _check_contact(contact):
    """``None`` or a :class:`~amgc.sim.contact.ContactSurface`, else :class:`InputTypeError`."""
    if contact is None:
        return None
    from amgc.sim.contact import ContactSurface

    if not isinstance(contact, ContactSurface):
        raise InputTypeError(f"contact: expected an amgc ContactSurface or None, got {type(contact).__name__}")
    return contact


_PLANTS: dict[str, type[Plant]] = {
    "native": NativePlant, "pinocchio": PinocchioPlant, "mujoco": MujocoPlant,
}


def make_plant(
    kind: str,
    robot: Robot,
    *,
    dt: float = 1e-3,
    substeps: int = 1,
    damping: np.ndarray | float = 0.0,
    friction_viscous: np.ndarray | float = 0.0,
    friction_coulomb: np.ndarray | float = 0.0,
    contact=None,
    plant_model=None,
) -> Plant:
    """A plant of ``kind`` (``'native'``, ``'pinocchio'`` or ``'mujoco'``) for ``robot``.
    ``plant_model`` (MuJoCo only): the user's MJCF scene, a path or a ``mujoco.MjModel``
    (:class:`MujocoPlant`).

    ``dt`` [s] is the control period the MuJoCo plant's ``opt.timestep = dt / substeps`` is
    initialised with (the RK4 plants take ``dt`` per :meth:`Plant.step` only). Other
    arguments as in :class:`Plant`. Unknown kinds raise :class:`~amgc.errors.UnknownNameError`.
    """
    cls = _PLANTS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise UnknownNameError(f"plant: expected one of {list(PLANT_KINDS)}, got {kind!r}")
    kwargs = dict(
        substeps=substeps, damping=damping,
        friction_viscous=friction_viscous, friction_coulomb=friction_coulomb,
    )
    if contact is not None:  # issue 16: only then, so free-space plants are built as before
        kwargs["contact"] = contact
    if cls is MujocoPlant:
        return MujocoPlant(robot, dt=dt, model=plant_model, **kwargs)
    if plant_model is not None:
        raise InputError(f"plant_model: a user scene needs the 'mujoco' plant, got plant {kind!r}")
    positive_scalar("dt", dt)
    return cls(robot, **kwargs)
