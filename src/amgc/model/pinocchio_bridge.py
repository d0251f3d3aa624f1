"""Our robot model as a Pinocchio model (the independent reference and a plant).

Pinocchio orders spatial vectors ``(linear, angular)``; ours are ``(angular, linear)``.
A revolute screw with an offset axis, ``xi = (a, -a x r)``, is a Pinocchio
``RevoluteUnaligned`` joint placed at the axis point ``r`` (``r = a x v`` for ``|a| = 1``,
``r`` orthogonal to ``a``): ``T0 exp(xi^ q) = (T0 Tr(r)) Rot(a, q) Tr(-r)``, so the body
frame sits at ``Tr(-r)`` in the joint frame and the next placement starts from there.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from amgc.errors import InputError
from amgc.lie.pseudo_inertia import params_from_spatial
from amgc.model.robot import Robot


def _translation(r: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = r
    return T


def axis_point(screw: np.ndarray) -> np.ndarray:
    """Point on a revolute screw's axis closest to the frame origin, ``r = a x v`` (3,)."""
    return np.cross(screw[:3], screw[3:]) if np.linalg.norm(screw[:3]) > 0 else np.zeros(3)


def to_pinocchio(robot: Robot) -> pin.Model:
    """A Pinocchio model with the same joints, inertias, armature, gravity and a ``tip`` frame."""
    model = pin.Model()
    model.name = robot.name
    parent = 0
    T_prev_body_in_joint = np.eye(4)  # body frame of the previous body, in its joint frame
    for i, body in enumerate(robot.bodies):
        xi = body.screw
        r = axis_point(xi)
        if np.linalg.norm(xi[:3]) > 0:
            jmodel = pin.JointModelRevoluteUnaligned(*xi[:3])
        else:
            jmodel = pin.JointModelPrismaticUnaligned(*xi[3:])
        placement = T_prev_body_in_joint @ body.T_parent_body_zero @ _translation(r)
        jid = model.addJoint(parent, jmodel, pin.SE3(placement), robot.joints[i].name)
        T_body_in_joint = _translation(-r)
        inertia = pin.Inertia.FromDynamicParameters(params_from_spatial(body.spatial_inertia))
        model.appendBodyToJoint(jid, pin.SE3(T_body_in_joint).act(inertia), pin.SE3.Identity())
        model.addFrame(pin.Frame(body.name, jid, pin.SE3(T_body_in_joint), pin.FrameType.BODY))
        parent = jid
        T_prev_body_in_joint = T_body_in_joint
    model.addFrame(
        pin.Frame("tip", parent, pin.SE3(T_prev_body_in_joint @ robot.T_last_tip), pin.FrameType.OP_FRAME)
    )
    model.armature = np.array(robot.armature, dtype=float)
    model.gravity = pin.Motion(np.asarray(robot.gravity, dtype=float), np.zeros(3))
    return model


# ------------------------------------------------------------------ converters
# amgc orders spatial vectors angular-first: twists (omega, v), wrenches (tau, f); Pinocchio
# linear-first: Motion (v, omega), Force (f, tau). The swap is its own inverse; it acts on the
# first axis of a (6,) vector or a (6, k) matrix (e.g. a Jacobian's rows), and on both sides
# of a (6, 6) operator (spatial inertia, adjoint) with :func:`spatial_matrix_to_ours`.

#: The permutation ``P`` (6, 6) between the two orders (``P = P^T = P^-1``).
SWAP = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])


def _swap(x) -> np.ndarray:
    if isinstance(x, (pin.Motion, pin.Force)):
        x = x.vector
    a = np.asarray(x, dtype=float)
    if a.shape[:1] != (6,):
        raise InputError(f"x: expected a spatial vector (6,) or a (6, k) matrix, got shape {a.shape}")
    return np.concatenate([a[3:6], a[0:3]], axis=0)


def motion_to_ours(m) -> np.ndarray:
    """Pinocchio ``(linear, angular)`` motion (a ``pin.Motion``, a (6,) vector or a (6, k)
    matrix such as a Jacobian) to amgc's twist order ``(omega, v)``."""
    return _swap(m)


def motion_to_pinocchio(V) -> np.ndarray:
    """amgc twist ``(omega, v)`` (6,) or (6, k) to Pinocchio's ``(linear, angular)`` order
    (wrap with ``pin.Motion(...)`` for a (6,) vector)."""
    return _swap(V)


def force_to_ours(f) -> np.ndarray:
    """Pinocchio ``(linear, angular)`` force (a ``pin.Force`` or (6,)/(6, k) array) to amgc's
    wrench order ``(tau, f)``."""
    return _swap(f)


def force_to_pinocchio(F) -> np.ndarray:
    """amgc wrench ``(tau, f)`` (6,) or (6, k) to Pinocchio's ``(f, tau)`` order."""
    return _swap(F)


def spatial_matrix_to_ours(X) -> np.ndarray:
    """A (6, 6) operator in Pinocchio's order (``pin.Inertia.matrix()``, ``SE3.action``) in
    amgc's: ``P X P``. Its own inverse (:func:`spatial_matrix_to_pinocchio`)."""
    if isinstance(X, pin.Inertia):
        X = X.matrix()
    X = np.asarray(X, dtype=float)
    if X.shape != (6, 6):
        raise InputError(f"X: expected a (6, 6) spatial matrix, got shape {X.shape}")
    return SWAP @ X @ SWAP


def spatial_matrix_to_pinocchio(X) -> np.ndarray:
    """An amgc (6, 6) operator (``BodyModule.spatial_inertia``, ``se3.Ad``) in Pinocchio's
    order: ``P X P``."""
    return spatial_matrix_to_ours(X)


__all__ = [
    "SWAP",
    "axis_point",
    "force_to_ours",
    "force_to_pinocchio",
    "motion_to_ours",
    "motion_to_pinocchio",
    "spatial_matrix_to_ours",
    "spatial_matrix_to_pinocchio",
    "to_pinocchio",
]
