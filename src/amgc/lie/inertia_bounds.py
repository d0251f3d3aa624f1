"""Bounded subsets of P(4) around a nominal pseudo-inertia and the projection onto them.

The set used by the bounded adaptation laws (docs/ADAPTATION.md)::

    B_c(L0) = { L in P(4) :  (1/c) L0  <=  L  <=  c L0 }     (Loewner order, c > 1)

"every direction of the body's second-moment ellipsoid, its mass and its first moment are
within a factor ``c`` of the nominal body's". In the whitened coordinates
``Z = G0^{-1} L G0^{-T}`` (``L0 = G0 G0^T``, any square root: Cholesky here) the set is
``{ (1/c) 1 <= Z <= c 1 }``, i.e. the eigenvalues ``z_j`` of ``L0^{-1} L`` lie in ``[1/c, c]``.

Properties (proofs in docs/ADAPTATION.md):

- ``B_c(L0)`` is compact, convex (an LMI set) and geodesically convex for the affine-invariant
  metric; every element is physically consistent (``L >= L0 / c > 0``) [WKS].
- :func:`project` clips the ``z_j`` to ``[1/c, c]``: ``P(L) = G0 U clip(z) U^T G0^T`` with
  ``Z = U diag(z) U^T``. This is the **log-det Bregman projection**
  ``argmin_{X in B_c} d_h(X || L)``, ``d_h(X || L) = tr(L^-1 X) - log det(L^-1 X) - 4`` (the
  paper's eq. ``Bregman`` with ``gamma = 1``), so for every ``L*`` in the set the generalised
  Pythagorean inequality ``d_h(L* || P(L)) <= d_h(L* || L) - d_h(P(L) || L)`` holds
  [Bregman 1967; Censor & Zenios 1997]. With the same clipping in the Euclidean geometry of
  the constant metric ``<X, Y>_0 = tr(L0^-1 X L0^-1 Y)`` it is the Euclidean projection onto the
  same set (:func:`project_euclidean`; there ``Z`` is clipped in the same way).
- Points inside are returned unchanged (bit for bit); the projection is idempotent.

References: [WKS] Wensing, Kim, Slotine, RA-L 3(1) 2018 (early access 2017); [LWP] Lee, Wensing,
Park, T-RO 36(2) 2020 (log-det geometry of P(4), the paper's 2019 citation); L. M. Bregman,
USSR Comp. Math. Math. Phys. 7(3) 1967; Y. Censor, S. A. Zenios, *Parallel Optimization*,
Oxford 1997, ch. 2.
"""

from __future__ import annotations

import math

import numpy as np

from amgc.errors import InputError
from amgc.lie.pseudo_inertia import checked_spd, checked_symmetric

__all__ = [
    "DEFAULT_BOUND",
    "INSIDE_RTOL",
    "bound_factor",
    "bound_margin",
    "in_bounds",
    "project",
    "project_euclidean",
    "whitened_eigenvalues",
]

#: Default bound factor ``c`` of the bounded AMGC law (docs/ADAPTATION.md: why 2).
DEFAULT_BOUND = 2.0
#: Relative tolerance of membership: ``z_j`` in ``[(1 - rtol)/c, (1 + rtol) c]`` counts as inside
#: (the clipped bounds themselves are reproduced only up to round-off).
INSIDE_RTOL = 1e-9


def bound_factor(name: str, value) -> float:
    """``value`` as a bound factor ``c`` (a finite number > 1), else :class:`InputError` naming ``name``."""
    from amgc.control.gains import scalar_validator  # the one scalar check (finite, not bool)

    c = scalar_validator("positive")(name, value)
    if not c > 1.0:
        raise InputError(f"{name}: expected a bound factor c > 1, got {value!r}")
    return c


def _whiten(L, L0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(L, G0, z, U)``: ``L`` symmetrised, ``L0 = G0 G0^T`` (Cholesky) and the eigen-
    decomposition ``G0^{-1} L G0^{-T} = U diag(z) U^T`` (``z`` ascending)."""
    L = checked_symmetric(L, "L", 4, "4x4 pseudo-inertia")
    L0s, _, _ = checked_spd(L0, "L0")
    G0 = np.linalg.cholesky(L0s)
    Gi = np.linalg.inv(G0)
    Z = Gi @ L @ Gi.T
    z, U = np.linalg.eigh(0.5 * (Z + Z.T))
    return L, G0, z, U


def whitened_eigenvalues(L, L0) -> np.ndarray:
    """The eigenvalues (4,) ascending of ``L0^{-1} L`` (``L`` symmetric, ``L0`` SPD, (4, 4))."""
    return _whiten(L, L0)[2]


def in_bounds(L, L0, c: float, rtol: float = INSIDE_RTOL) -> bool:
    """``True`` iff ``(1/c) L0 <= L <= c L0`` up to the relative tolerance ``rtol``."""
    c = bound_factor("c", c)
    z = whitened_eigenvalues(L, L0)
    return bool(z[0] >= (1.0 - rtol) / c and z[-1] <= (1.0 + rtol) * c)


def bound_margin(L, L0, c: float) -> float:
    """``log c - max_j |log z_j|`` (dimensionless): the affine-invariant distance from ``L`` to
    the boundary of ``B_c(L0)`` along the whitened eigen-directions; ``> 0`` inside, ``0`` on the
    boundary, ``< 0`` outside, ``-inf`` for a non-SPD ``L``."""
    c = bound_factor("c", c)
    z = whitened_eigenvalues(L, L0)
    if not z[0] > 0.0:
        return -math.inf
    return math.log(c) - max(abs(math.log(z[0])), abs(math.log(z[-1])))


def _clip(L, L0, c: float):
    """``(P(L), z, clip(z))`` with ``clip(z) is None`` when ``L`` is inside (returned as given)."""
    L, G0, z, U = _whiten(L, L0)
    lo, hi = 1.0 / c, c
    if z[0] >= (1.0 - INSIDE_RTOL) * lo and z[-1] <= (1.0 + INSIDE_RTOL) * hi:
        return L, z, None
    zc = np.clip(z, lo, hi)
    C = G0 @ U
    out = (C * zc) @ C.T
    return 0.5 * (out + out.T), z, zc


def project(L, L0, c: float) -> tuple[np.ndarray, float]:
    """Log-det Bregman (affine-invariant) projection of an SPD ``L`` (4, 4) onto ``B_c(L0)``.

    Returns ``(P(L), d)`` with ``d = d_R(L, P(L)) = sqrt(sum_j log^2(z_j / clip(z_j)))`` the
    affine-invariant distance moved (eq. ``d_R lam``; ``0.0`` and ``L`` itself when ``L`` is
    already inside up to :data:`INSIDE_RTOL`). ``L`` symmetric and finite; an ``L`` that is
    not numerically positive definite (an exponential-map step so large that round-off lost
    its definiteness) is clipped all the same and reported with ``d = inf``.
    """
    c = bound_factor("c", c)
    out, z, zc = _clip(L, L0, c)
    if zc is None:
        return out, 0.0
    if not z[0] > 0.0:
        return out, math.inf
    return out, float(np.sqrt(np.sum(np.log(z / zc) ** 2)))


def project_euclidean(L, L0, c: float) -> tuple[np.ndarray, float]:
    """Euclidean projection of a symmetric ``L`` (4, 4) onto ``B_c(L0)`` for the constant
    metric ``<X, Y>_0 = tr(L0^-1 X L0^-1 Y)`` (the same clipping of the whitened eigenvalues;
    ``L`` need not be positive definite). Returns ``(P(L), |L - P(L)|_0)``."""
    c = bound_factor("c", c)
    out, z, zc = _clip(L, L0, c)
    if zc is None:
        return out, 0.0
    return out, float(np.sqrt(np.sum((z - zc) ** 2)))
