"""Computed torque: joint-space PD plus inverse dynamics (the classical reference).

``tau = ID(q, dq, ddq_d + K_d (dq_d - dq) + K_p (q_d - q))``, with ``ID`` the controller
model's inverse dynamics (gravity included). With a perfect model the closed loop is
``e'' + K_d e' + K_p e = 0`` in every joint [Spong, Hutchinson, Vidyasagar, *Robot Modeling
and Control*, 2nd ed., 2020, §9.3; Siciliano et al., *Robotics*, 2009, §8.5.2].

Two paths: ``step`` runs the compiled kernel of :mod:`amgc.compiled.benchmarks` (one call
per tick: the law above and the compiled RNEA); ``step_reference`` is the pure-numpy
reference (:meth:`amgc.model.robot.Robot.inverse_dynamics_reference`), used when
``AMGC_DISABLE_JIT=1`` and for any tick the kernel refuses (bad input: it raises the
reference's errors). ``tau``, ``kp``, ``kd`` and the diagnostics are views into the compiled
path's buffers and show the current values after every tick whichever path ran.
"""

from __future__ import annotations

import numpy as np

from amgc.control.base import CompiledStep, Controller
from amgc.control.defaults import robot_scaled
from amgc.control.gains import Gain, GainSet
from amgc.model.robot import Robot


class ComputedTorque(CompiledStep, Controller):
    """Computed-torque control with per-joint gains ``kp`` [1/s^2] and ``kd`` [1/s].

    Defaults: ``kp = omega_n^2``, ``kd = 2 omega_n`` (critically damped) with
    ``omega_n = 3 rad/s``.
    """

    name = "ctc"

    #: The declared gains (:mod:`amgc.control.gains`); ``kp, kd > 0`` make the error dynamics
    #: ``e'' + kd e' + kp e = 0`` stable.
    GAINS = GainSet(
        "ctc",
        Gain("kp", "joint", "positive", default=9.0, doc="position gain [1/s^2]"),
        Gain("kd", "joint", "positive", default=6.0, doc="velocity gain [1/s]"),
    )
    GAINS = robot_scaled(GAINS)  # #11: robot-scaled defaults (control/defaults.py)

    def __init__(self, robot: Robot, kp: float | np.ndarray | None = None, kd: float | np.ndarray | None = None):
        g = self.GAINS.resolve(robot, kp=kp, kd=kd)
        super().__init__(robot)
        n = robot.dof
        self.kp, self.kd = g["kp"], g["kd"]
        self._data = robot.create_data()
        self._ddq_cmd = np.zeros(n)
        self._diag = {"joint_error": np.zeros(n)}
        self._attach_fast()

    # ------------------------------------------------------------------ compiled path
    def _bind_fast(self):
        from amgc.compiled import load

        kernels = load("benchmarks")
        return None if kernels is None else kernels.bind_ctc(self)

    # ------------------------------------------------------------------ control law
    #: This class's compiled kernel computes its ``step_reference`` (control.base.CompiledTick).
    compiled_tick = CompiledStep.compiled_tick

    def step_reference(self, t, q, dq, q_d, dq_d, ddq_d):
        """:meth:`step` in pure numpy (the reference path)."""
        e = self._diag["joint_error"]
        np.subtract(q_d, q, out=e)
        np.add(ddq_d, self.kd * (dq_d - dq) + self.kp * e, out=self._ddq_cmd)
        self.tau[:] = self.robot.inverse_dynamics_reference(q, dq, self._ddq_cmd, self._data)
        return self.tau

    def gains(self) -> dict:
        return {"kp": self.kp.tolist(), "kd": self.kd.tolist()}
