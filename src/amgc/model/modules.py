"""The modules a manipulator is decomposed into (paper §2.2, Fig. ``fig:interconnected``).

A serial chain alternates joint modules and rigid-body modules:
``base -> joint 1 -> body 1 -> joint 2 -> body 2 -> ... -> body n -> tip frame``.

- A :class:`BodyModule` carries what body ``i`` owns: its spatial inertia ``M_i`` about its frame
  origin, the placement ``T_{i-1,i}(0)`` of its frame in the parent frame, and the screw
  ``xi_i`` (in frame ``i``) of the joint that moves it, so that (paper eq. ``Ti``)
  ``T_{i-1,i}(theta_i) = T_{i-1,i}(0) exp(xi_i^ theta_i)``.
- A :class:`JointModule` carries the actuator: its kind and motor inertia ``I_m`` (eq. ``Ji``;
  Pinocchio's and MuJoCo's *armature*).

Both are immutable; per-tick numbers live in workspaces (:class:`amgc.model.robot.RobotData`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from amgc._validation import as_array, check_pose, nonnegative_scalar
from amgc.errors import InputError
from amgc.lie import se3
from amgc.lie.so3 import vee3
from amgc.lie.pseudo_inertia import (
    is_physically_consistent,
    pseudo_from_spatial,
)

JointKind = Literal["revolute", "prismatic"]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class JointModule:
    """Joint ``i``: kind, motor inertia ``I_m`` [kg m^2 or kg] and optional limits.

    ``position_limits`` are ``(lower, upper)`` [rad or m] (informational; the plants do not
    enforce them), ``effort_limit`` is ``|tau| <= effort_limit`` [N m or N] used when a
    simulation saturates torques.
    """

    name: str
    kind: JointKind
    armature: float = 0.0
    position_limits: tuple[float, float] = (-np.inf, np.inf)
    effort_limit: float = np.inf

    def __post_init__(self) -> None:
        if self.kind not in ("revolute", "prismatic"):
            raise InputError(
                f"kind of joint {self.name!r}: expected 'revolute' or 'prismatic', got {self.kind!r}"
            )
        object.__setattr__(self, "armature", nonnegative_scalar(f"armature of joint {self.name!r}", self.armature))


@dataclass(frozen=True, eq=False)
class BodyModule:
    """Rigid body ``i``: name, ``T_{i-1,i}(0)`` (4, 4), screw ``xi_i`` (6,) in frame ``i`` and
    spatial inertia ``M_i`` (6, 6) about the frame origin, ``(omega, v)`` ordering [SI units].
    """

    name: str
    T_parent_body_zero: np.ndarray
    screw: np.ndarray
    spatial_inertia: np.ndarray
    pseudo_inertia: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        T0 = check_pose(f"T_parent_body_zero of body {self.name!r}", self.T_parent_body_zero)
        xi = as_array(f"screw of body {self.name!r}", self.screw, (6,))
        M = as_array(f"spatial_inertia of body {self.name!r}", self.spatial_inertia, (6, 6))
        if not is_physically_consistent(M):
            raise InputError(
                f"spatial_inertia of body {self.name!r}: expected a physically consistent inertia"
                " (pseudo-inertia positive definite), got smallest pseudo-inertia eigenvalue"
                f" {np.linalg.eigvalsh(pseudo_from_spatial(0.5 * (M + M.T))).min():.3e}"
            )
        object.__setattr__(self, "T_parent_body_zero", _frozen(T0))
        object.__setattr__(self, "screw", _frozen(xi))
        object.__setattr__(self, "spatial_inertia", _frozen(0.5 * (M + M.T)))
        object.__setattr__(self, "pseudo_inertia", _frozen(pseudo_from_spatial(self.spatial_inertia)))

    @property
    def mass(self) -> float:
        """Mass [kg]."""
        return float(self.spatial_inertia[5, 5])

    @property
    def com(self) -> np.ndarray:
        """Centre of mass in the body frame [m], (3,)."""
        return vee3(self.spatial_inertia[:3, 3:6]) / self.mass

    def local_transform(self, theta: float) -> np.ndarray:
        """``T_{i-1,i}(theta) = T_{i-1,i}(0) exp(xi^ theta)`` (paper eq. ``Ti``), (4, 4)."""
        return self.T_parent_body_zero @ se3.exp(self.screw * theta)


def screw_kind(screw: np.ndarray, name: str) -> JointKind:
    """Classify a unit screw: revolute ``(a, -a x r)`` with ``|a| = 1``, prismatic ``(0, a)``.

    Raises :class:`InputError` for helical or non-unit screws (unsupported).
    """
    w, v = screw[:3], screw[3:]
    nw = float(np.linalg.norm(w))
    if nw < 1e-12:
        if abs(np.linalg.norm(v) - 1.0) > 1e-9:
            raise InputError(
                f"screw of body {name!r}: prismatic screw (0, a) needs |a| = 1, got |a| = {np.linalg.norm(v):.6g}"
            )
        return "prismatic"
    if abs(nw - 1.0) > 1e-9:
        raise InputError(f"screw of body {name!r}: revolute screw (a, v) needs |a| = 1, got |a| = {nw:.6g}")
    if abs(w @ v) > 1e-9:
        raise InputError(
            f"screw of body {name!r}: expected zero pitch (a . v = 0), got a . v = {w @ v:.3e}"
            " (helical joints are unsupported)"
        )
    return "revolute"
