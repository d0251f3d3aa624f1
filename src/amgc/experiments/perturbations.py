"""Physically consistent perturbations of a robot's inertial parameters, for robustness studies.

Every inertial perturbation here acts on a body's pseudo-inertia [WKS]
``L = int [x; 1] [x; 1]^T dm`` (4, 4) by a congruence ``L -> A L A^T`` with an invertible
``A`` (4, 4). A congruence maps symmetric positive-definite matrices to symmetric
positive-definite matrices, so a perturbed body stays physically consistent (realisable by a
non-negative density) by construction; :func:`check_consistent` verifies it anyway with
:func:`amgc.lie.pseudo_inertia.is_physically_consistent` and names the body otherwise.
The affine maps ``x -> B x + t`` of the mass distribution are the congruences with
``A = [[B, t], [0, 1]]``:

- :func:`scale_density`: density times ``s`` (``A = sqrt(s) 1``): mass, first and second
  moments scale together (centre of mass unchanged);
- :func:`scale_inertia`: the spread about the centre of mass ``c`` stretched by ``sqrt(k)``
  (``x -> c + sqrt(k) (x - c)``): the rotational inertia about the COM times ``k``, mass and
  COM unchanged;
- :func:`shift_com`: the whole distribution translated by ``delta`` [m] in body axes
  (``A = [[1, delta], [0, 1]]``): COM moves by ``delta``, mass and inertia about the COM kept;
- :func:`congruence`: a general ``A`` per body, e.g. :func:`random_congruence`
  ``A = expm(sigma G)`` with ``G`` (4, 4) of independent standard normal entries (so
  ``A -> 1`` as ``sigma -> 0``; the mass changes by a factor ``~ exp(2 sigma G_44)``).

:func:`add_tip_payload` adds an unknown payload, a point mass or a homogeneous sphere
centred at ``offset`` in the tip frame, to the last body (``spatial_inertia`` +
``transform_spatial_inertia``); its pseudo-inertia is positive semi-definite, so the sum
stays positive definite.

Per-body values are given as sequences aligned with ``robot.bodies`` (``None`` or the
identity value leaves a body unchanged).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.linalg

from amgc.errors import InputError
from amgc.lie.pseudo_inertia import (
    is_physically_consistent,
    pseudo_from_spatial,
    spatial_from_pseudo,
    spatial_inertia,
    transform_spatial_inertia,
)

__all__ = [
    "PerturbationError",
    "density_congruence",
    "inertia_congruence",
    "com_congruence",
    "random_congruence",
    "congruence",
    "scale_density",
    "scale_inertia",
    "shift_com",
    "add_tip_payload",
    "check_consistent",
]


class PerturbationError(InputError):
    """A perturbation is invalid or would make a body physically inconsistent."""


# ---------------------------------------------------------------------------- congruences
def density_congruence(s: float) -> np.ndarray:
    """``A = sqrt(s) 1`` (4, 4): density times ``s > 0``."""
    if not (np.isfinite(s) and s > 0):
        raise PerturbationError(f"density scale: expected a positive factor, got {s!r}")
    return np.sqrt(s) * np.eye(4)


def inertia_congruence(k: float, com: np.ndarray) -> np.ndarray:
    """``A`` (4, 4) of ``x -> c + sqrt(k) (x - c)``: rotational inertia about the COM ``c`` times ``k > 0``."""
    if not (np.isfinite(k) and k > 0):
        raise PerturbationError(f"inertia scale: expected a positive factor, got {k!r}")
    r = np.sqrt(k)
    A = np.eye(4)
    A[:3, :3] *= r
    A[:3, 3] = (1.0 - r) * np.asarray(com, dtype=float)
    return A


def com_congruence(delta: np.ndarray) -> np.ndarray:
    """``A = [[1, delta], [0, 1]]`` (4, 4): the mass distribution translated by ``delta`` [m]."""
    d = np.asarray(delta, dtype=float)
    if d.shape != (3,) or not np.all(np.isfinite(d)):
        raise PerturbationError(f"com offset: expected 3 finite numbers [m], got {np.asarray(delta).tolist()!r}")
    A = np.eye(4)
    A[:3, 3] = d
    return A


def random_congruence(rng: np.random.Generator, sigma: float) -> np.ndarray:
    """``A = expm(sigma G)`` (4, 4), ``G_ij ~ N(0, 1)`` independent: a random congruence near 1."""
    if not (np.isfinite(sigma) and sigma >= 0):
        raise PerturbationError(f"congruence sigma: expected a non-negative number, got {sigma!r}")
    return scipy.linalg.expm(sigma * rng.standard_normal((4, 4)))


# ---------------------------------------------------------------------------- robot variants
def _per_body(robot, name: str, values) -> list:
    if values is None:
        return [None] * robot.dof
    values = list(values)
    if len(values) != robot.dof:
        raise PerturbationError(
            f"{name}: expected one value per body ({robot.dof}: {robot.body_names}), got {len(values)}"
        )
    return values


def congruence(robot, A: Sequence[np.ndarray | None], what: str = "congruence"):
    """``robot`` with body ``i``'s pseudo-inertia replaced by ``A_i L_i A_i^T`` (``None``: unchanged)."""
    A = _per_body(robot, what, A)
    M = np.array(robot.spatial_inertias, dtype=float)
    for i, Ai in enumerate(A):
        if Ai is None:
            continue
        Ai = np.asarray(Ai, dtype=float)
        if Ai.shape != (4, 4) or not np.all(np.isfinite(Ai)):
            raise PerturbationError(
                f"{what} of body {robot.bodies[i].name!r}: expected a finite 4x4 matrix, got shape {Ai.shape}"
            )
        if abs(np.linalg.det(Ai)) < 1e-12:
            raise PerturbationError(f"{what} of body {robot.bodies[i].name!r}: expected an invertible 4x4 matrix")
        L = pseudo_from_spatial(M[i])
        L2 = Ai @ L @ Ai.T
        M[i] = spatial_from_pseudo(0.5 * (L2 + L2.T))
    return check_consistent(robot.with_inertias(M), what) if any(a is not None for a in A) else robot


def scale_density(robot, scales: Sequence[float | None]):
    """Body ``i``'s density times ``scales[i]`` (mass, first and second moments together)."""
    s = _per_body(robot, "density scales", scales)
    for x in s:
        if x is not None:
            density_congruence(float(x))  # validates
    # exactly s M (the congruence sqrt(s) L sqrt(s)), as Robot.with_density_scale
    M = np.array([Mi if x is None else float(x) * Mi for x, Mi in zip(s, robot.spatial_inertias)])
    return check_consistent(robot.with_inertias(M), "density scale")


def scale_inertia(robot, factors: Sequence[float | None]):
    """Body ``i``'s rotational inertia about its COM times ``factors[i]`` (mass and COM kept)."""
    k = _per_body(robot, "inertia scales", factors)
    A = [None if x is None else inertia_congruence(float(x), b.com) for x, b in zip(k, robot.bodies)]
    return congruence(robot, A, "inertia scale")


def shift_com(robot, offsets: Sequence[np.ndarray | None]):
    """Body ``i``'s mass distribution translated by ``offsets[i]`` (3,) [m] in body axes."""
    d = _per_body(robot, "com offsets", offsets)
    return congruence(robot, [None if x is None else com_congruence(x) for x in d], "com offset")


def add_tip_payload(robot, mass: float, radius: float = 0.0, offset: Sequence[float] = (0.0, 0.0, 0.0)):
    """``robot`` carrying a payload of ``mass`` [kg] at its tip: a homogeneous sphere of
    ``radius`` [m] (0: a point mass) centred at ``offset`` (3,) [m] in the tip frame, rigidly
    added to the last body. ``mass = 0`` returns ``robot`` unchanged."""
    m = float(mass)
    r = float(radius)
    if not (np.isfinite(m) and m >= 0):
        raise PerturbationError(f"payload mass: expected a non-negative mass [kg], got {mass!r}")
    if not (np.isfinite(r) and r >= 0):
        raise PerturbationError(f"payload radius: expected a non-negative radius [m], got {radius!r}")
    c = np.asarray(offset, dtype=float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise PerturbationError(f"payload offset: expected 3 finite numbers [m], got {np.asarray(offset).tolist()!r}")
    if m == 0.0:
        return robot
    M_tip = spatial_inertia(m, c, (0.4 * m * r * r) * np.eye(3))  # about the tip origin, tip axes
    M_last = transform_spatial_inertia(M_tip, np.asarray(robot.T_last_tip))  # in the last body's frame
    M = np.array(robot.spatial_inertias, dtype=float)
    M[-1] = M[-1] + M_last
    return check_consistent(robot.with_inertias(M), "payload")


def check_consistent(robot, what: str = "perturbation"):
    """``robot`` if every body's inertia is physically consistent, else :class:`PerturbationError`."""
    for b in robot.bodies:
        if not is_physically_consistent(b.spatial_inertia):
            lam = float(np.linalg.eigvalsh(pseudo_from_spatial(b.spatial_inertia)).min())
            raise PerturbationError(
                f"{what}: body {b.name!r} is no longer physically consistent"
                f" (smallest pseudo-inertia eigenvalue {lam:.3e})"
            )
    return robot
