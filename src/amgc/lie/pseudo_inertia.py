"""P(4): inertial parameters, spatial inertias and pseudo-inertias, and their geometry.

Three equivalent descriptions of a rigid body's mass distribution, all about the origin of
the body frame and in body axes:

- the **parameter vector** ``phi`` (10,), in **Pinocchio's ordering**
  (what ``pin.Inertia.toDynamicParameters()`` returns)::

      phi = [m, h_x, h_y, h_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]

  with ``m`` the mass [kg], ``h = m c`` the first mass moment [kg m] (``c`` the centre of
  mass [m]) and ``I = I_O`` the rotational inertia **about the frame origin** [kg m^2]
  (not about the centre of mass);
- the **spatial inertia** ``M`` (6, 6), in the paper's twist order ``(omega, v)``::

      M = [[I_O, hat(h)], [hat(h)^T, m 1]]

  (Pinocchio's ``Inertia.matrix()`` is the same matrix in ``(v, omega)`` order);
- the **pseudo-inertia** ``L`` (4, 4) [WKS]::

      L = [[Sigma, h], [h^T, m]],   Sigma = 1/2 tr(I_O) 1 - I_O   (I_O = tr(Sigma) 1 - Sigma)

  ``Sigma = int x x^T dm`` is the second moment of the mass distribution. The body is
  physically consistent (realisable by a non-negative density) iff ``L`` is symmetric
  positive definite [WKS]; the set of such ``L`` is the manifold ``P(4)``.

``phi -> M`` and ``phi -> L`` are linear bijections onto their images (``L`` ranges over
all symmetric 4x4 matrices). On ``P(4)`` the module provides the affine-invariant metric
and distance [Pennec, Moakher], the log-det Bregman divergence [LWP] used as the
parameter-error term of the paper's Lyapunov function, the affine-invariant exponential
map used to integrate the adaptation law ``M_adapt``, the trace representation of linear
functionals of ``phi`` (the paper's symmetric matrix ``\\mathscr{L}_i``), and the
Euler-Poincare wrench regressor ``Y``.

Every function validates its input and raises :class:`InertiaError` (a ``ValueError``)
naming the offending argument, what was expected and what was received (non-numeric input:
:class:`amgc.errors.InputTypeError`, a ``TypeError``).

References
----------
- [WKS] P. M. Wensing, S. Kim, J.-J. E. Slotine, "Linear matrix inequalities for
  physically consistent inertial parameter identification: a statistical perspective on
  the mass distribution", IEEE Robotics and Automation Letters 3(1):60-67, 2018
  (early access 2017).
- [LWP] T. Lee, P. M. Wensing, F. C. Park, "Geometric robot dynamic identification: a
  convex programming approach", IEEE Transactions on Robotics 36(2):348-365, 2020
  (the paper cites it as 2019).
- [Pennec] X. Pennec, P. Fillard, N. Ayache, "A Riemannian framework for tensor
  computing", International Journal of Computer Vision 66(1):41-66, 2006.
- [Moakher] M. Moakher, "A differential geometric approach to the geometric mean of
  symmetric positive-definite matrices", SIAM J. Matrix Anal. Appl. 26(3):735-747, 2005.
- [MR] K. M. Lynch, F. C. Park, *Modern Robotics*, Cambridge University Press, 2017, §8.2
  (twists ``(omega, v)`` as here).
- [Paper] "Adaptive Modular Geometric Control of Robotic Manipulators"; equation labels
  (``Metric``, ``Bregman``, ``d_h lam``, ``eq:dR_def``, ``eq:lambda_max_final``,
  ``M_adapt``, ``Fri``) are the paper's ``\\label`` names.
"""

from __future__ import annotations

import numpy as np

from amgc.errors import InputError, InputTypeError
from amgc.lie.se3 import Ad_inv, ad
from amgc.lie.so3 import hat3, vee3

__all__ = [
    "InertiaError",
    "checked_spd",
    "checked_symmetric",
    "spatial_from_params",
    "params_from_spatial",
    "pseudo_from_params",
    "params_from_pseudo",
    "pseudo_from_spatial",
    "spatial_from_pseudo",
    "spatial_inertia",
    "transform_spatial_inertia",
    "is_physically_consistent",
    "affine_invariant_inner",
    "affine_invariant_distance",
    "bregman_logdet",
    "bregman_eigenvalues",
    "lambda_max_ratio",
    "spd_exp_step",
    "euler_step",
    "trace_representation",
    "functional_from_trace_matrix",
    "wrench_regressor",
]

#: Relative tolerance of the symmetry and structure checks (``|X - X^T| <= tol * max|X|``).
SYMMETRY_RTOL = 1e-9
#: Relative tolerance of the PSD / triangle-inequality checks in :func:`spatial_inertia`.
CONSISTENCY_RTOL = 1e-10
#: Largest ``|eig(dt L^-1/2 D L^-1/2)|`` accepted by :func:`spd_exp_step` (``exp`` under/overflow).
_EXP_LIMIT = 700.0
#: Below this ``|lambda - 1|`` the Bregman summand ``lambda - 1 - log(lambda)`` uses a series.
_SERIES_CUTOFF = 1e-2
#: Public names of the two thresholds above (the compiled layer bakes them in).
EXP_LIMIT, SERIES_CUTOFF = _EXP_LIMIT, _SERIES_CUTOFF


class InertiaError(InputError):
    """Invalid inertial input: wrong shape, non-finite, non-symmetric, not positive definite,
    or physically inconsistent. The message names the argument, what was expected and what
    was received.

    A :class:`ValueError` (through :class:`amgc.errors.InputError`). Non-numeric input
    raises :class:`amgc.errors.InputTypeError` (a :class:`TypeError`), as everywhere in amgc.
    """


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------


def _array(x: object, name: str, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``x`` as a finite float64 array of the given shape, else :class:`InertiaError`."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputTypeError(
            f"{name}: expected a numeric {what} of shape {shape}, got {type(x).__name__}"
        ) from exc
    if a.shape != shape:
        raise InertiaError(f"{name}: expected {what} of shape {shape}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = int(np.size(a) - np.count_nonzero(np.isfinite(a)))
        raise InertiaError(f"{name}: expected finite entries, got {bad} NaN/inf entries")
    return a


def _scalar(x: object, name: str, what: str) -> float:
    """``x`` as a finite Python float, else :class:`InertiaError`."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputTypeError(f"{name}: expected {what} (a number), got {x!r}") from exc
    if a.shape != ():
        raise InertiaError(f"{name}: expected {what} (a scalar), got shape {a.shape}")
    if not np.isfinite(a):
        raise InertiaError(f"{name}: expected {what} (finite), got {float(a)}")
    return float(a)


def _asymmetry(X: np.ndarray) -> float:
    """``max|X - X^T| / max(max|X|, tiny)``: relative asymmetry of a square matrix."""
    scale = float(np.max(np.abs(X)))
    return float(np.max(np.abs(X - X.T))) / max(scale, np.finfo(float).tiny)


def checked_symmetric(x: object, name: str, n: int, what: str) -> np.ndarray:
    """``x`` as a finite symmetric ``(n, n)`` array (symmetrised), else :class:`InertiaError`."""
    X = _array(x, name, (n, n), what)
    rel = _asymmetry(X)
    if rel > SYMMETRY_RTOL:
        raise InertiaError(
            f"{name}: expected a symmetric {what}, got relative asymmetry "
            f"max|X - X^T|/max|X| = {rel:.2e} (tolerance {SYMMETRY_RTOL:.0e})"
        )
    return 0.5 * (X + X.T)


def checked_spd(x: object, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``x`` as an SPD 4x4 pseudo-inertia: returns ``(L, s, U)`` with ``L = U diag(s) U^T``."""
    L = checked_symmetric(x, name, 4, "4x4 pseudo-inertia")
    s, U = np.linalg.eigh(L)
    if not s[0] > 0.0:
        raise InertiaError(
            f"{name}: expected a symmetric positive-definite 4x4 pseudo-inertia, "
            f"got smallest eigenvalue {s[0]:.1e}"
        )
    return L, s, U


def _spatial_structure_error(M: np.ndarray) -> str | None:
    """Why ``M`` (finite, (6, 6)) is not of the form ``[[I, hat(h)], [hat(h)^T, m 1]]``."""
    scale = max(float(np.max(np.abs(M))), np.finfo(float).tiny)
    rel = _asymmetry(M)
    if rel > SYMMETRY_RTOL:
        return f"got relative asymmetry max|M - M^T|/max|M| = {rel:.2e}"
    m = float(np.trace(M[3:, 3:])) / 3.0
    dev = float(np.max(np.abs(M[3:, 3:] - m * np.eye(3)))) / scale
    if dev > SYMMETRY_RTOL:
        return f"got a lower-right block that is not m*1 (relative deviation {dev:.2e})"
    H = M[:3, 3:]
    dev = float(np.max(np.abs(H + H.T))) / scale
    if dev > SYMMETRY_RTOL:
        return f"got an upper-right block that is not skew (relative deviation {dev:.2e})"
    return None


def _spatial(x: object, name: str) -> np.ndarray:
    """``x`` as a structurally valid 6x6 spatial inertia, else :class:`InertiaError`."""
    what = "6x6 spatial inertia [[I_O, hat(h)], [hat(h)^T, m 1]]"
    M = _array(x, name, (6, 6), what)
    err = _spatial_structure_error(M)
    if err is not None:
        raise InertiaError(f"{name}: expected a {what}, {err}")
    return M


def _inertia_from_vec(v: np.ndarray) -> np.ndarray:
    """``[Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` (Pinocchio's order) -> symmetric (3, 3)."""
    xx, xy, yy, xz, yz, zz = v
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _vec_from_inertia(I: np.ndarray) -> np.ndarray:
    """Symmetric (3, 3) -> ``[Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` (Pinocchio's order)."""
    return np.array([I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]])


def _eig_sym(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigendecomposition of the symmetric part of ``X``."""
    return np.linalg.eigh(0.5 * (X + X.T))


# --------------------------------------------------------------------------------------------
# Conversions phi <-> M <-> L
# --------------------------------------------------------------------------------------------


def spatial_from_params(phi: np.ndarray) -> np.ndarray:
    """Spatial inertia ``M`` (6, 6), order ``(omega, v)``, from ``phi`` (10,) (Pinocchio order).

    Any ``phi`` is accepted (the map is linear); use :func:`is_physically_consistent` to
    test consistency.
    """
    p = _array(phi, "phi", (10,), "parameter vector [m, h, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]")
    M = np.zeros((6, 6))
    H = hat3(p[1:4])
    # [MR §8.2; docs/BENCHMARK.md §1]: M = [[I_O, hat(h)], [hat(h)^T, m 1]], h = m c
    M[:3, :3] = _inertia_from_vec(p[4:])
    M[:3, 3:] = H
    M[3:, :3] = H.T
    M[3:, 3:] = p[0] * np.eye(3)
    return M


def params_from_spatial(M: np.ndarray) -> np.ndarray:
    """Parameter vector ``phi`` (10,) (Pinocchio order) from a spatial inertia ``M`` (6, 6).

    ``M`` must have the structure ``[[I_O, hat(h)], [hat(h)^T, m 1]]`` (relative tolerance
    ``SYMMETRY_RTOL``); it need not be physically consistent.
    """
    M = _spatial(M, "M")
    m = float(np.trace(M[3:, 3:])) / 3.0
    # Average the redundant entries: hat(h) appears as the upper-right block and (transposed)
    # as the lower-left one.
    h = 0.5 * (vee3(M[:3, 3:]) - vee3(M[3:, :3]))
    I = 0.5 * (M[:3, :3] + M[:3, :3].T)
    return np.concatenate([[m], h, _vec_from_inertia(I)])


def pseudo_from_params(phi: np.ndarray) -> np.ndarray:
    """Pseudo-inertia ``L`` (4, 4) from ``phi`` (10,) (Pinocchio order). Linear in ``phi``."""
    p = _array(phi, "phi", (10,), "parameter vector [m, h, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]")
    I = _inertia_from_vec(p[4:])
    L = np.empty((4, 4))
    # [WKS] L = [[Sigma, h], [h^T, m]], Sigma = 1/2 tr(I_O) 1 - I_O
    L[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
    L[:3, 3] = p[1:4]
    L[3, :3] = p[1:4]
    L[3, 3] = p[0]
    return L


def params_from_pseudo(L: np.ndarray) -> np.ndarray:
    """Parameter vector ``phi`` (10,) (Pinocchio order) from a symmetric ``L`` (4, 4).

    Any symmetric ``L`` is accepted; ``L`` need not be positive definite.
    """
    L = checked_symmetric(L, "L", 4, "4x4 pseudo-inertia")
    Sigma = L[:3, :3]
    # [WKS] I_O = tr(Sigma) 1 - Sigma (inverse of Sigma = 1/2 tr(I_O) 1 - I_O)
    I = np.trace(Sigma) * np.eye(3) - Sigma
    return np.concatenate([[L[3, 3]], L[:3, 3], _vec_from_inertia(I)])


def pseudo_from_spatial(M: np.ndarray) -> np.ndarray:
    """Pseudo-inertia ``L`` (4, 4) from a spatial inertia ``M`` (6, 6), via ``phi``."""
    return pseudo_from_params(params_from_spatial(M))


def spatial_from_pseudo(L: np.ndarray) -> np.ndarray:
    """Spatial inertia ``M`` (6, 6) from a symmetric pseudo-inertia ``L`` (4, 4), via ``phi``."""
    return spatial_from_params(params_from_pseudo(L))


def spatial_inertia(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """Spatial inertia ``M`` (6, 6) about the body-frame origin, order ``(omega, v)``.

    Parameters: ``mass`` [kg] (> 0), ``com`` (3,) centre of mass in the body frame [m],
    ``inertia_com`` (3, 3) rotational inertia about the centre of mass in body axes
    [kg m^2]: symmetric, positive semi-definite, with principal moments satisfying the
    triangle inequalities ``I_1 <= I_2 + I_3`` (physical consistency [WKS]). Degenerate
    bodies on the boundary (point masses, rods, laminae) are accepted within a relative
    tolerance ``CONSISTENCY_RTOL``; their pseudo-inertia is only semi-definite.
    """
    m = _scalar(mass, "mass", "a positive mass [kg]")
    if not m > 0.0:
        raise InertiaError(f"mass: expected a positive mass [kg], got {m}")
    c = _array(com, "com", (3,), "centre of mass [m]")
    Ic = checked_symmetric(inertia_com, "inertia_com", 3, "3x3 rotational inertia about the COM")
    moments = np.linalg.eigvalsh(Ic)
    tol = CONSISTENCY_RTOL * max(float(np.max(np.abs(moments))), np.finfo(float).tiny)
    if moments[0] < -tol:
        raise InertiaError(
            "inertia_com: expected a positive semi-definite rotational inertia, got "
            f"principal moments {np.array2string(moments, precision=4)}"
        )
    # [WKS] triangle inequalities <=> Sigma_c = 1/2 tr(I_c) 1 - I_c >= 0
    excess = moments[2] - (moments[0] + moments[1])
    if excess > tol:
        raise InertiaError(
            "inertia_com: expected principal moments satisfying the triangle inequality "
            f"I_max <= I_a + I_b, got {np.array2string(moments, precision=4)} "
            f"({moments[2]:.4g} > {moments[0]:.4g} + {moments[1]:.4g})"
        )
    C = hat3(c)
    # [MR §8.2.2, Steiner's theorem]: I_O = I_c + m hat(c)^T hat(c) = I_c + m (|c|^2 1 - c c^T)
    I_O = Ic + m * (C.T @ C)
    I_O = 0.5 * (I_O + I_O.T)
    return spatial_from_params(np.concatenate([[m], m * c, _vec_from_inertia(I_O)]))


def transform_spatial_inertia(M: np.ndarray, T_ab: np.ndarray) -> np.ndarray:
    """Inertia (6, 6) in frame ``{a}`` of a body whose spatial inertia ``M`` is given in ``{b}``.

    ``T_ab`` (4, 4) is the pose of ``{b}`` in ``{a}``. Kinetic energy is frame independent:
    with ``V_b = Ad_{T_ab}^{-1} V_a``, ``M_a = Ad_{T_ab}^{-T} M_b Ad_{T_ab}^{-1}``.
    """
    M = _spatial(M, "M")
    T = _array(T_ab, "T_ab", (4, 4), "homogeneous transform")
    R = T[:3, :3]
    if (
        float(np.max(np.abs(R.T @ R - np.eye(3)))) > 1e-9
        or np.linalg.det(R) <= 0.0
        or float(np.max(np.abs(T[3] - np.array([0.0, 0.0, 0.0, 1.0])))) > 0.0
    ):
        raise InertiaError(
            "T_ab: expected a homogeneous transform [[R, p], [0, 1]] with R in SO(3), got "
            f"|R^T R - 1|_max = {float(np.max(np.abs(R.T @ R - np.eye(3)))):.1e}, "
            f"det R = {np.linalg.det(R):.3g}, last row {T[3]}"
        )
    A = Ad_inv(T)
    # [MR §8.2.2, eq. (8.42)]: G_a = Ad_{T_ba}^T G_b Ad_{T_ba}, T_ba = T_ab^{-1}
    Ma = A.T @ M @ A
    return 0.5 * (Ma + Ma.T)


def is_physically_consistent(L_or_M: np.ndarray, tol: float = 0.0) -> bool:
    """``True`` iff the pseudo-inertia is symmetric with smallest eigenvalue ``> tol``.

    Accepts a pseudo-inertia ``L`` (4, 4) or a spatial inertia ``M`` (6, 6). ``tol`` is an
    absolute threshold on ``lambda_min(L)`` (mixed units kg, kg m, kg m^2). Non-symmetric
    matrices, and 6x6 matrices without the spatial-inertia structure, give ``False``; a
    wrong shape or non-finite entries raise :class:`InertiaError`.
    """
    t = _scalar(tol, "tol", "a finite threshold")
    if np.shape(L_or_M) == (6, 6):
        M = _array(L_or_M, "L_or_M", (6, 6), "4x4 pseudo-inertia or 6x6 spatial inertia")
        if _spatial_structure_error(M) is not None:
            return False
        L = pseudo_from_spatial(M)
    else:
        L = _array(L_or_M, "L_or_M", (4, 4), "4x4 pseudo-inertia or 6x6 spatial inertia")
        if _asymmetry(L) > SYMMETRY_RTOL:
            return False
        L = 0.5 * (L + L.T)
    # [WKS] physical consistency <=> L > 0
    return bool(np.linalg.eigvalsh(L)[0] > t)


# --------------------------------------------------------------------------------------------
# Geometry of P(4)
# --------------------------------------------------------------------------------------------


def affine_invariant_inner(L: np.ndarray, X: np.ndarray, Y: np.ndarray) -> float:
    """Affine-invariant inner product of tangents ``X, Y`` (4, 4) symmetric at ``L`` in P(4).

    Invariant under ``(L, X, Y) -> (A L A^T, A X A^T, A Y A^T)`` for invertible ``A``.
    """
    _, s, U = checked_spd(L, "L")
    Xs = checked_symmetric(X, "X", 4, "4x4 symmetric tangent")
    Ys = checked_symmetric(Y, "Y", 4, "4x4 symmetric tangent")
    Li = (U / s) @ U.T
    # [Paper eq. Metric; Pennec; Moakher]: G_L(X, Y) = 1/2 tr(L^-1 X L^-1 Y)
    A = Li @ Xs
    B = Li @ Ys
    return 0.5 * float(np.sum(A * B.T))


def affine_invariant_distance(L1: np.ndarray, L2: np.ndarray) -> float:
    """Affine-invariant distance ``sqrt(sum_j log(lambda_j)^2)``, ``lambda_j = eig(L1^-1 L2)``.

    Symmetric in its arguments, invariant under ``L -> A L A^T``. Computed from the
    generalised symmetric eigenproblem ``L2 x = lambda L1 x``. Note: this is the geodesic
    distance of the metric ``tr(L^-1 X L^-1 Y)``; the paper's ``Metric`` carries a factor
    1/2, whose geodesic distance is this value divided by ``sqrt(2)``. We follow the
    paper's eq. ``d_R lam``.
    """
    import scipy.linalg  # here, not at import: scipy.linalg costs ~0.45 s to import, amgc itself ~0.15 s

    A, _, _ = checked_spd(L1, "L1")
    B, _, _ = checked_spd(L2, "L2")
    lam = scipy.linalg.eigh(B, A, eigvals_only=True)
    # [Paper eqs. eq:dR_def, d_R lam; Moakher]: d = ||log(L1^-1/2 L2 L1^-1/2)||_F
    return float(np.sqrt(np.sum(np.log(lam) ** 2)))


def bregman_eigenvalues(L: np.ndarray, L_hat: np.ndarray) -> np.ndarray:
    """The 4 eigenvalues (ascending, > 0) of ``L_hat^-1 L`` for SPD ``L, L_hat`` (4, 4)."""
    import scipy.linalg  # see affine_invariant_distance

    A, _, _ = checked_spd(L, "L")
    B, _, _ = checked_spd(L_hat, "L_hat")
    # L x = lambda L_hat x  <=>  L_hat^-1 L x = lambda x
    return scipy.linalg.eigh(A, B, eigvals_only=True)


def _lambda_minus_log_minus_one(lam: np.ndarray) -> np.ndarray:
    """``lam - 1 - log(lam)`` without cancellation near ``lam = 1`` (series in ``x = lam - 1``)."""
    x = lam - 1.0
    out = x - np.log1p(x)
    small = np.abs(x) < _SERIES_CUTOFF
    if np.any(small):
        xs = x[small]
        # x - log(1 + x) = sum_{k>=2} (-1)^k x^k / k; |x| < 1e-2 -> 12 terms reach 1e-24 rel.
        acc = np.zeros_like(xs)
        for k in range(13, 1, -1):
            acc = acc * xs + ((-1.0) ** k) / k
        out[small] = acc * xs * xs
    return out


def bregman_logdet(L: np.ndarray, L_hat: np.ndarray, gamma: float = 1.0) -> float:
    """Log-det Bregman divergence ``d_h(L || L_hat)`` [dimensionless x ``gamma``] of SPD (4, 4).

    ``gamma (log(det L_hat / det L) + tr(L_hat^-1 L) - 4)``, computed as
    ``gamma sum_j (lambda_j - 1 - log lambda_j)`` over the eigenvalues of ``L_hat^-1 L``.
    Non-negative, zero iff ``L == L_hat`` (exactly 0.0 for identical inputs), invariant under
    ``L -> A L A^T``; not symmetric in its arguments.
    """
    g = _scalar(gamma, "gamma", "a positive weight")
    if not g > 0.0:
        raise InertiaError(f"gamma: expected a positive weight, got {g}")
    lam = bregman_eigenvalues(L, L_hat)
    if np.array_equal(np.asarray(L, dtype=float), np.asarray(L_hat, dtype=float)):
        return 0.0
    # [Paper eqs. Bregman, d_h lam; LWP (log-det divergence)]
    return g * float(np.sum(_lambda_minus_log_minus_one(lam)))


def lambda_max_ratio(L: np.ndarray, L_hat: np.ndarray) -> float:
    """``lambda_max(L_hat^-1 L)`` for SPD ``L, L_hat`` (4, 4) [Paper eq. eq:lambda_max_final]."""
    return float(bregman_eigenvalues(L, L_hat)[-1])


def spd_exp_step(L: np.ndarray, D: np.ndarray, dt: float) -> np.ndarray:
    """One step of ``dL/dt = D`` along the affine-invariant geodesic: ``Exp_L(dt D)`` (4, 4).

    ``L_new = L^{1/2} expm(dt L^{-1/2} D L^{-1/2}) L^{1/2}``, SPD for every step in exact
    arithmetic; first-order equal to ``L + dt D``. ``L`` (4, 4) SPD, ``D`` (4, 4) symmetric,
    ``dt`` [s]. In floating point ``cond(L_new) <= cond(L) exp(spread of the eigenvalues of
    dt L^-1/2 D L^-1/2)`` must stay below ~1e16 for ``L_new`` to be numerically SPD; steps
    whose ``exp`` would under/overflow raise :class:`InertiaError`.
    """
    _, s, U = checked_spd(L, "L")
    Ds = checked_symmetric(D, "D", 4, "4x4 symmetric tangent")
    h = _scalar(dt, "dt", "a finite step [s]")
    r = np.sqrt(s)
    S = (U * r) @ U.T  # L^{1/2}
    Si = (U / r) @ U.T  # L^{-1/2}
    mu, V = _eig_sym(h * (Si @ Ds @ Si))
    if mu[0] < -_EXP_LIMIT or mu[-1] > _EXP_LIMIT:
        raise InertiaError(
            f"dt: expected a step with |eig(dt L^-1/2 D L^-1/2)| <= {_EXP_LIMIT:g} (exp would "
            f"under/overflow), got eigenvalues in [{mu[0]:.3g}, {mu[-1]:.3g}] for dt = {h:g}"
        )
    # [Pennec; Moakher]: Exp_L(X) = L^{1/2} expm(L^{-1/2} X L^{-1/2}) L^{1/2}, written as
    # C C^T with C = L^{1/2} V exp(mu/2) so the result is a Gram matrix
    with np.errstate(over="ignore", invalid="ignore"):
        C = (S @ V) * np.exp(0.5 * mu)
        out = C @ C.T
    if not np.all(np.isfinite(out)):
        raise InertiaError(
            f"dt: expected a step whose result is finite, got overflow for dt = {h:g} "
            f"(eig(dt L^-1/2 D L^-1/2) up to {mu[-1]:.3g})"
        )
    return 0.5 * (out + out.T)


def euler_step(L: np.ndarray, D: np.ndarray, dt: float) -> np.ndarray:
    """Explicit Euler step ``L + dt D`` (4, 4); may leave P(4). For comparison only."""
    Ls = checked_symmetric(L, "L", 4, "4x4 pseudo-inertia")
    Ds = checked_symmetric(D, "D", 4, "4x4 symmetric tangent")
    h = _scalar(dt, "dt", "a finite step [s]")
    return Ls + h * Ds


# --------------------------------------------------------------------------------------------
# Linear functionals of phi as trace pairings, and the wrench regressor
# --------------------------------------------------------------------------------------------


def trace_representation(g: np.ndarray) -> np.ndarray:
    """Symmetric ``Lg`` (4, 4) with ``tr(pseudo_from_params(phi) @ Lg) == g @ phi`` for all ``phi``.

    ``g`` (10,) holds the coefficients of a linear functional in Pinocchio's order
    ``[g_m, g_h (3), g_xx, g_xy, g_yy, g_xz, g_yz, g_zz]``.

    Derivation. Write ``g @ phi = g_m m + g_h . h + <G_I, I>`` with ``<., .>`` the Frobenius
    product and ``G_I = [[g_xx, g_xy/2, g_xz/2], [g_xy/2, g_yy, g_yz/2], [g_xz/2, g_yz/2,
    g_zz]]`` (off-diagonals halved because ``I_xy`` occurs twice in the symmetric ``I``).
    With ``L = [[Sigma, h], [h^T, m]]`` and ``Lg = [[A, b], [b^T, c]]``,
    ``tr(L Lg) = tr(Sigma A) + 2 b . h + c m``. Since ``I = tr(Sigma) 1 - Sigma``,
    ``<G_I, I> = tr(Sigma) tr(G_I) - tr(Sigma G_I) = tr(Sigma (tr(G_I) 1 - G_I))``. Hence
    ``A = tr(G_I) 1 - G_I``, ``b = g_h / 2``, ``c = g_m``. Uniqueness: ``phi -> L`` is a
    bijection onto the symmetric 4x4 matrices, on which the trace pairing is non-degenerate.

    This gives the paper's ``\\mathscr{L}_i`` (docs/BENCHMARK.md §2, ``M_adapt``) as
    ``trace_representation(Y.T @ s)``.
    """
    v = _array(g, "g", (10,), "linear functional on [m, h, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]")
    xx, xy, yy, xz, yz, zz = v[4:]
    G = np.array([[xx, 0.5 * xy, 0.5 * xz], [0.5 * xy, yy, 0.5 * yz], [0.5 * xz, 0.5 * yz, zz]])
    Lg = np.empty((4, 4))
    # Derivation above: A = tr(G_I) 1 - G_I, b = g_h / 2, c = g_m
    Lg[:3, :3] = np.trace(G) * np.eye(3) - G
    Lg[:3, 3] = 0.5 * v[1:4]
    Lg[3, :3] = 0.5 * v[1:4]
    Lg[3, 3] = v[0]
    return Lg


def functional_from_trace_matrix(Lg: np.ndarray) -> np.ndarray:
    """Inverse of :func:`trace_representation`: ``g`` (10,) with ``g @ phi == tr(L(phi) Lg)``.

    ``Lg`` (4, 4) symmetric.
    """
    X = checked_symmetric(Lg, "Lg", 4, "4x4 trace-representation matrix")
    A = X[:3, :3]
    # Inverting A = tr(G) 1 - G: tr(A) = 2 tr(G), so G = tr(A)/2 1 - A
    G = 0.5 * np.trace(A) * np.eye(3) - A
    coeffs = np.array([G[0, 0], 2 * G[0, 1], G[1, 1], 2 * G[0, 2], 2 * G[1, 2], G[2, 2]])
    return np.concatenate([[X[3, 3]], 2.0 * X[:3, 3], coeffs])


def _momentum_regressor(X: np.ndarray) -> np.ndarray:
    """``K(X)`` (6, 10) with ``K(X) @ phi == spatial_from_params(phi) @ X`` for ``X = (w, v)``.

    ``M X = (I_O w + h x v, m v - h x w)`` = ``(I_O w - hat(v) h, m v + hat(w) h)``.
    """
    # [docs/BENCHMARK.md §1]: M X = (I_O w + hat(h) v, hat(h)^T w + m v)
    w, v = X[:3], X[3:]
    K = np.zeros((6, 10))
    K[3:, 0] = v
    K[:3, 1:4] = -hat3(v)
    K[3:, 1:4] = hat3(w)
    wx, wy, wz = w
    # Columns Ixx, Ixy, Iyy, Ixz, Iyz, Izz of I_O w.
    K[:3, 4:] = np.array(
        [
            [wx, wy, 0.0, wz, 0.0, 0.0],
            [0.0, wx, wy, 0.0, wz, 0.0],
            [0.0, 0.0, 0.0, wx, wy, wz],
        ]
    )
    return K


def wrench_regressor(A: np.ndarray, V: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``Y`` (6, 10) with ``Y @ phi == M(phi) A - ad_V^T (M(phi) W)`` for twists (6,).

    The paper's ``Y_i(V_i, V^r_i, A^r_i)`` is ``wrench_regressor(A_r, V, V_r)`` (the model
    part of eq. ``Fri``); ``wrench_regressor(Vdot, V, V)`` regresses the Euler-Poincare
    net wrench ``M Vdot - ad_V^T M V`` [MR §8.2.1, eq. (8.41)]. ``A`` [rad/s^2, m/s^2],
    ``V``, ``W`` [rad/s, m/s]; ``Y`` maps ``phi`` to a wrench ``(tau, f)`` [N m, N].
    """
    a = _array(A, "A", (6,), "twist acceleration (omega_dot, v_dot)")
    v = _array(V, "V", (6,), "twist (omega, v)")
    w = _array(W, "W", (6,), "twist (omega, v)")
    # [MR §8.2.1, eq. (8.41); Paper eq. Fri]: F = M A - ad_V^T (M W), linear in phi
    return _momentum_regressor(a) - ad(v).T @ _momentum_regressor(w)
