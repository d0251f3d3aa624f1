"""Compiled (numba) control steps of the benchmark controllers: computed torque (CTC), VDC,
GIC, Slotine-Li and Lee-Kwon-Park (the fast path).

Each controller keeps its pure-numpy ``step_reference`` (the reference path, the code the
equations below are checked against) and, when the JIT is enabled, a bound fast path from
this module that ``step`` calls. One kernel per controller does the whole tick; it is built
from small compiled stages, one per equation of the controller's module docstring:

- :func:`ctc_kernel`: ``ddq_cmd = ddq_d + K_d (dq_d - dq) + K_p (q_d - q)``, then the RNEA of
  :mod:`amgc.compiled.dynamics` (:mod:`amgc.control.computed_torque`);
- :func:`vdc_kernel`: (VDC1)-(VDC6) of :mod:`amgc.control.vdc` with either skew-symmetric
  Coriolis matrix (:func:`_zhu_coriolis_apply`, :func:`_lie_coriolis_apply`);
- :func:`gic_kernel`: (G1)-(G6) of :mod:`amgc.control.gic`: tip body Jacobian and its time
  derivative (:func:`_tip_jacobians`), ``M(q)`` by the CRBA and ``G(q)`` by the RNEA of
  :mod:`amgc.compiled.dynamics`, the Christoffel-consistent Coriolis matrix applied to a vector
  by an O(n) recursion (:func:`_coriolis_apply`, equal to Pinocchio's
  ``computeCoriolisMatrix``), the dynamically consistent inverse by Cholesky and a one-sided
  Jacobi SVD (:func:`cholesky`, :func:`lower_inverse_T`, :func:`_pinv`);
- :func:`adaptive_kernel`: the Slotine-Li structure of :mod:`amgc.control.adaptive_baselines`
  with the Euclidean update (Slotine & Li 1987) or the Lee-Kwon-Park natural update on P(4)
  by the exponential map of :func:`amgc.lie.pseudo_inertia.spd_exp_step`
  (:func:`_spd_exp_step`, on a cyclic Jacobi eigensolver :func:`eigh4`), and the
  distance diagnostics of :mod:`amgc.lie.pseudo_inertia` (:func:`_bregman`).

Conventions are the package's: twists ``(omega, v)``, wrenches ``(tau, f)``,
``X_i = Ad_{T_{i-1,i}^{-1}}``, spatial inertias about the body-frame origin.

Data layout (the style of :mod:`amgc.compiled.dynamics`: explicit scalar loops, nothing
allocated per tick, a dispatcher argument costs ~60 ns):

- one C-contiguous ``(rows, 59)`` float64 constants array ``K`` per controller: rows
  ``0..n`` are :func:`amgc.compiled.layout.pack_constants` of the controller's model (so the
  compiled kinematics, RNEA and CRBA passes read it directly), then one row per body with that
  body's gains, then one row of global gains (column offsets ``_CTC_*``, ``_VDC_*``,
  ``_GIC_*``, ``_AD_*`` below);
- one flat float64 work buffer ``W``, carved in a fixed order (``*_workspace(n)``; the
  kernel walks the same order): first the controller's public arrays (``tau``, the required
  quantities, the adaptive estimates, the diagnostics), then the scratch of the tick.

The controller's public attributes, its gains and ``diagnostics()`` arrays are numpy views
into ``K`` and ``W`` (bound by :class:`FastStep`), so they show the current values after
every tick whichever path ran. Kernels return a status and never raise: ``OK`` (0), or the
tick was refused (wrong shape, non-finite input, ``M(q)`` not positive definite, an
adaptation step the reference would refuse). Inputs that are not C-contiguous float64 arrays
(lists, strided or read-only views, other dtypes) are converted and the kernel retried; a
refused tick is redone by ``step_reference``, which raises the reference path's exception
(or returns its numbers). Kernels that update state (the adaptive estimates) commit it only
at the end of a successful tick, so the redone tick starts from the same state.

Eigen-decompositions and the pseudo-inverse are Jacobi iterations (4x4 symmetric, and
one-sided on the 6 x n Jacobian) instead of LAPACK: no allocation, no call overhead, and
the results agree with numpy's to rounding times the condition number. The exponential
map of the natural law takes ``expm`` of its (tiny) argument from the Taylor series, and
the reference's eigenvalue route only for large steps (:func:`_spd_exp_step`). Divisions
follow numpy's error model (IEEE results, no ``ZeroDivisionError``), as the reference's
arrays do.

Kernels carry explicit signatures and are compiled when this module is first imported
(~15-17 s of CPU once per environment; :func:`coriolis_matrix_kernel`, for tests, on first
use), then loaded from numba's disk cache (``cache=True``, ~0.2 s). The package's one
fingerprint (:mod:`amgc.compiled.cache`) keeps that cache consistent with the helpers the
kernels inline. ``AMGC_DISABLE_JIT=1`` (read when a controller is built or unpickled) keeps the
controllers on the reference path and this module unimported.
Thread safety: the kernels hold the GIL, and each controller owns its work buffer.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from amgc.compiled import spatial
from amgc.compiled.core import (  # noqa: F401  (JIT_ENABLED and the status codes re-exported)
    BAD_SHAPE,
    HELPER_NP,
    JIT_ENABLED,
    KERNEL_NP,
    helper,
    NON_FINITE,
    NOT_POSITIVE_DEFINITE,
    OK,
    TICK,
    kernel,
)
from amgc.compiled.dynamics import block, crba, finite, fk, kinematics_views, panel, rnea, segment
from amgc.compiled.inertia import (
    EXP_OK,
    adaptation_direction,
    adaptation_rate,
    bregman,
    spatial_apply,
    spd_exp_step,
)
from amgc.compiled.layout import A0, IM, MI, NCOL, TIP, XI, Z6, pack_constants
from amgc.compiled.linalg import (
    JACOBI_SWEEPS,
    JACOBI_TOL,
    cholesky,
    eigh4,
    jacobi_rotation,
    lower_inverse_T,
    spectral4,
)
from amgc.compiled.spatial import ad_inv_apply, ad_T, add_child_wrench, bracket, cross
from amgc.lie import pseudo_inertia as p4

#: Status: an adaptation step the reference path refuses (estimate not SPD, ``exp`` out of
#: range, non-finite result).
ADAPTATION_REFUSED = 4

# ----------------------------------------------------------------------------- signatures
_f8 = types.float64
_i8 = types.int64
_b1 = types.boolean
_v = types.Array(_f8, 1, "C")
_m = types.Array(_f8, 2, "C")
_t = types.Array(_f8, 3, "C")
_vin = types.Array(_f8, 1, "C", readonly=True)
_T3 = types.UniTuple(_f8, 3)
_T6 = types.UniTuple(_f8, 6)

_jit = KERNEL_NP
_inl = HELPER_NP  # helpers: compiled with (and inlined into) the kernels that call them
_KERNEL = TICK  # (K, W, q, dq, q_d, dq_d, ddq_d) -> status

# Jacobi iterations (``_pinv``): amgc.compiled.linalg.JACOBI_TOL, JACOBI_SWEEPS.
#: ``np.linalg.pinv``'s default cutoff: singular values <= 1e-15 * max are dropped.
_PINV_RCOND = 1e-15
#: :func:`amgc.lie.pseudo_inertia.spd_exp_step`'s bound on ``|eig(dt L^-1/2 D L^-1/2)|``.
_EXP_LIMIT = p4.EXP_LIMIT
#: :func:`_spd_exp_step` takes ``expm`` from its Taylor series up to this ``|X|_F``.
_TAYLOR_NORM = 0.5
#: :func:`amgc.lie.pseudo_inertia._lambda_minus_log_minus_one`'s series cutoff.
_SERIES_CUTOFF = p4.SERIES_CUTOFF
#: :mod:`amgc.lie.so3`'s Taylor branch of the logarithm (its near-pi branch gives the same
#: angle, ``atan2(|skew|, cos)``).
_SMALL_ANGLE = 1e-4


# ============================================================================= small helpers
@helper(**_inl)
def _X_tip(K, n, w0, w1, w2, v0, v1, v2):
    """``X_tip W = Ad_{T_tip^{-1}} W`` for the constant tip offset ``T_tip = K[n, TIP:]``."""
    o = TIP
    return ad_inv_apply(K[n, o], K[n, o + 1], K[n, o + 2], K[n, o + 4], K[n, o + 5], K[n, o + 6],
                        K[n, o + 8], K[n, o + 9], K[n, o + 10], K[n, o + 3], K[n, o + 7], K[n, o + 11],
                        w0, w1, w2, v0, v1, v2)


@helper(**_inl)
def _M(K, i, x0, x1, x2, x3, x4, x5):
    """``M_i x`` with the model's spatial inertia ``M_i = K[i, MI:MI + 36]`` (6x6)."""
    return _K6(K, i, MI, x0, x1, x2, x3, x4, x5)


@helper(**_inl)
def _K6(K, r, c, x0, x1, x2, x3, x4, x5):
    """``G x`` for a 6x6 gain stored row-major in ``K[r, c:c + 36]``."""
    return ((K[r, c] * x0 + K[r, c + 1] * x1 + K[r, c + 2] * x2
             + K[r, c + 3] * x3 + K[r, c + 4] * x4 + K[r, c + 5] * x5),
            (K[r, c + 6] * x0 + K[r, c + 7] * x1 + K[r, c + 8] * x2
             + K[r, c + 9] * x3 + K[r, c + 10] * x4 + K[r, c + 11] * x5),
            (K[r, c + 12] * x0 + K[r, c + 13] * x1 + K[r, c + 14] * x2
             + K[r, c + 15] * x3 + K[r, c + 16] * x4 + K[r, c + 17] * x5),
            (K[r, c + 18] * x0 + K[r, c + 19] * x1 + K[r, c + 20] * x2
             + K[r, c + 21] * x3 + K[r, c + 22] * x4 + K[r, c + 23] * x5),
            (K[r, c + 24] * x0 + K[r, c + 25] * x1 + K[r, c + 26] * x2
             + K[r, c + 27] * x3 + K[r, c + 28] * x4 + K[r, c + 29] * x5),
            (K[r, c + 30] * x0 + K[r, c + 31] * x1 + K[r, c + 32] * x2
             + K[r, c + 33] * x3 + K[r, c + 34] * x4 + K[r, c + 35] * x5))


@helper(**_inl)
def _xi_dot(K, i, t0, t1, t2, f0, f1, f2):
    """``xi_i^T F`` (the joint's share of a wrench, eq. ``Ji``)."""
    return (K[i, XI] * t0 + K[i, XI + 1] * t1 + K[i, XI + 2] * t2 + K[i, XI + 3] * f0
            + K[i, XI + 4] * f1 + K[i, XI + 5] * f2)


@helper(**_inl)
def _three_vectors(W, o, n):
    """Three consecutive (n,) views of the workspace ``W`` from offset ``o``, and the next offset."""
    return segment(W, o, n), W[o + n:o + 2 * n], W[o + 2 * n:o + 3 * n], o + 3 * n


@helper(**_inl)
def _three_sixes(W, o, n):
    """Three consecutive (n, 6) views of ``W`` from offset ``o`` (twists or wrenches per
    body), and the next offset."""
    return (panel(W, o, n, 6), panel(W, o + 6 * n, n, 6),
            panel(W, o + 12 * n, n, 6), o + 18 * n)


@helper(**_inl)
def _inputs_status(K, rows, W, size, q, dq, q_d, dq_d, ddq_d):
    """A benchmark kernel's input check: ``BAD_SHAPE`` unless ``K`` is ``(rows, NCOL)`` and
    ``W`` has ``size`` floats, ``NON_FINITE`` unless the five joint vectors have ``n`` finite
    entries, else ``OK``."""
    k_rows, k_cols, w_size = K.shape[0], K.shape[1], W.shape[0]
    if k_rows != rows or k_cols != NCOL or w_size != size:
        status = BAD_SHAPE
    else:
        status = OK if _inputs_ok(q.shape[0], q, dq, q_d, dq_d, ddq_d) else NON_FINITE
    # one exit, every array's last use after the branches join: numba prunes their reference counts
    live = q.shape[0] + dq.shape[0] + q_d.shape[0] + dq_d.shape[0] + ddq_d.shape[0]
    return status if live >= 0 else BAD_SHAPE


@helper(**_inl)
def _inputs_ok(n, q, dq, q_d, dq_d, ddq_d):
    """All five joint vectors have ``n`` entries and are finite."""
    shapes = (q.shape[0] == n) & (dq.shape[0] == n) & (q_d.shape[0] == n) & (dq_d.shape[0] == n) & (ddq_d.shape[0] == n)
    # every vector screened (no short circuit: one path, so that numba prunes the reference counts)
    return shapes & finite(q) & finite(dq) & finite(q_d) & finite(dq_d) & finite(ddq_d)


@helper(**_inl)
def _checked_tick(tick, rows, size, K, W, q, dq, q_d, dq_d, ddq_d):
    """A benchmark kernel: ``tick(K, W, q, dq, q_d, dq_d, ddq_d)`` (its body, a helper) after
    :func:`_inputs_status` (``K`` of ``rows`` rows, ``W`` of ``size`` floats), with one exit and
    every array's last use after the branches join, so that numba prunes their reference counts."""
    status = _inputs_status(K, rows, W, size, q, dq, q_d, dq_d, ddq_d)
    if status == OK:
        status = tick(K, W, q, dq, q_d, dq_d, ddq_d)
    live = K.shape[0] + W.shape[0] + q.shape[0] + dq.shape[0] + q_d.shape[0] + dq_d.shape[0] + ddq_d.shape[0]
    return status if live >= 0 else BAD_SHAPE


# ============================================================================= recursions
@helper(**_inl)
def _twist_step(K, T, i, V, r):
    """``V_i = X_i V_{i-1} + xi_i r`` (``V_0 = xi_0 r``) into ``V[i]``; returns ``X_i V_{i-1}``."""
    if i == 0:
        x0 = x1 = x2 = x3 = x4 = x5 = 0.0
    else:
        x0, x1, x2, x3, x4, x5 = spatial.X(T, i, V[i - 1, 0], V[i - 1, 1], V[i - 1, 2],
                                    V[i - 1, 3], V[i - 1, 4], V[i - 1, 5])
    V[i, 0] = x0 + K[i, XI] * r
    V[i, 1] = x1 + K[i, XI + 1] * r
    V[i, 2] = x2 + K[i, XI + 2] * r
    V[i, 3] = x3 + K[i, XI + 3] * r
    V[i, 4] = x4 + K[i, XI + 4] * r
    V[i, 5] = x5 + K[i, XI + 5] * r
    return x0, x1, x2, x3, x4, x5


@helper(**_inl)
def _twists(K, T, dq, V):
    """Body twists (eq. ``Vi``): ``V_i = X_i V_{i-1} + xi_i dq_i``, ``V_0 = 0``."""
    for i in range(dq.shape[0]):
        _twist_step(K, T, i, V, dq[i])


@helper(**_inl)
def _required_joint_rates(K, g, col, q, dq, q_d, dq_d, ddq_d, dq_r, ddq_r):
    """``dq_r = dq_d + Lambda (q_d - q)``, ``ddq_r = ddq_d + Lambda (dq_d - dq)`` with
    ``Lambda_k = K[g + k, col]`` (VDC and the Slotine-Li structure); returns ``|q_d - q|^2``."""
    e2 = 0.0
    for k in range(q.shape[0]):
        lam = K[g + k, col]
        e = q_d[k] - q[k]
        e2 += e * e
        dq_r[k] = dq_d[k] + lam * e
        ddq_r[k] = ddq_d[k] + lam * (dq_d[k] - dq[k])
    return e2


@helper(**_inl)
def _required(K, a0, T, dq, dq_r, ddq_r, V_r, A_r):
    """Required twists and their exact derivatives (eqs. ``Vi``, ``Ai`` driven by ``dq_r``,
    ``ddq_r``; (VDC2)-(VDC3)), ``X_i`` moving with the actual ``dq``::

        V_r,i = X_i V_r,i-1 + xi_i dq_r,i                       (V_r,0 = 0)
        A_r,i = X_i A_r,i-1 - [xi_i dq_i, X_i V_r,i-1] + xi_i ddq_r,i   (A_r,0 = K[n, a0:a0+6])

    With ``dq_r = dq``, ``ddq_r = ddq`` these are the body twists and accelerations."""
    n = dq.shape[0]
    for i in range(n):
        if i == 0:
            y0, y1, y2, y3, y4, y5 = spatial.X(T, 0, K[n, a0], K[n, a0 + 1], K[n, a0 + 2],
                                        K[n, a0 + 3], K[n, a0 + 4], K[n, a0 + 5])
        else:
            y0, y1, y2, y3, y4, y5 = spatial.X(T, i, A_r[i - 1, 0], A_r[i - 1, 1], A_r[i - 1, 2],
                                        A_r[i - 1, 3], A_r[i - 1, 4], A_r[i - 1, 5])
        x0, x1, x2, x3, x4, x5 = _twist_step(K, T, i, V_r, dq_r[i])
        d = dq[i]
        b0, b1, b2, b3, b4, b5 = bracket(K[i, XI] * d, K[i, XI + 1] * d, K[i, XI + 2] * d,
                                          K[i, XI + 3] * d, K[i, XI + 4] * d, K[i, XI + 5] * d,
                                          x0, x1, x2, x3, x4, x5)
        rr = ddq_r[i]
        A_r[i, 0] = y0 - b0 + K[i, XI] * rr
        A_r[i, 1] = y1 - b1 + K[i, XI + 1] * rr
        A_r[i, 2] = y2 - b2 + K[i, XI + 2] * rr
        A_r[i, 3] = y3 - b3 + K[i, XI + 3] * rr
        A_r[i, 4] = y4 - b4 + K[i, XI + 4] * rr
        A_r[i, 5] = y5 - b5 + K[i, XI + 5] * rr


@helper(**_inl)
def _coriolis_apply(K, T, V, dq, u, P, Q, F, out):
    """``out = C(q, dq) u`` for the Christoffel-consistent Coriolis matrix (the one of
    Pinocchio's ``computeCoriolisMatrix``), in body frames::

        C = sum_i J_i^T (M_i dJ_i + B(M_i, V_i) J_i),
        B(M, V) P = 1/2 (M [V, P] - ad_V^T (M P) - ad_P^T (M V))

    (``J_i`` the body Jacobian of link ``i``, ``dJ_i`` its time derivative, ``V`` the actual
    body twists). Without forming ``C``: ``P_i = J_i u``, ``Q_i = dJ_i u`` by the twist and
    acceleration recursions ``P_i = X_i P_{i-1} + xi_i u_i``,
    ``Q_i = X_i Q_{i-1} - [xi_i dq_i, X_i P_{i-1}]``, then the wrench recursion
    ``F_i = M_i Q_i + B(M_i, V_i) P_i + X_{i+1}^T F_{i+1}``, ``out_i = xi_i^T F_i``.
    ``B(M, V) V = -ad_V^T (M V)``, so ``C dq`` is the Coriolis/centrifugal torque; ``B`` is
    ``M ad_V - ad_V^T M`` (skew) plus a term vanishing on ``P = V``, which makes ``C``
    Christoffel-consistent (Echeandia & Wensing, "Numerical methods to compute the Coriolis
    matrix and Christoffel symbols for rigid-body systems", J. Comput. Nonlinear Dynam. 16(9),
    2021); ``dM/dt - 2 C`` is skew."""
    n = dq.shape[0]
    # P = J u, Q = dJ u: the required-twist recursion driven by (u, 0) from a resting base
    for k in range(n):
        out[k] = 0.0
    _required(K, Z6, T, dq, u, out, P, Q)
    for i in range(n - 1, -1, -1):
        w0, w1, w2, v0, v1, v2 = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
        p0, p1, p2, p3, p4_, p5 = P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5]
        g0, g1, g2, g3, g4, g5 = _M(K, i, Q[i, 0], Q[i, 1], Q[i, 2], Q[i, 3], Q[i, 4], Q[i, 5])
        c0, c1, c2, c3, c4, c5 = bracket(w0, w1, w2, v0, v1, v2, p0, p1, p2, p3, p4_, p5)
        a0, a1, a2, a3, a4, a5 = _M(K, i, c0, c1, c2, c3, c4, c5)          # M [V, P]
        m0, m1, m2, m3, m4, m5 = _M(K, i, p0, p1, p2, p3, p4_, p5)
        e0, e1, e2, e3, e4, e5 = ad_T(w0, w1, w2, v0, v1, v2, m0, m1, m2, m3, m4, m5)  # ad_V^T M P
        h0, h1, h2, h3, h4, h5 = _M(K, i, w0, w1, w2, v0, v1, v2)
        f0, f1, f2, f3, f4, f5 = ad_T(p0, p1, p2, p3, p4_, p5, h0, h1, h2, h3, h4, h5)  # ad_P^T M V
        g0 += 0.5 * (a0 - e0 - f0)
        g1 += 0.5 * (a1 - e1 - f1)
        g2 += 0.5 * (a2 - e2 - f2)
        g3 += 0.5 * (a3 - e3 - f3)
        g4 += 0.5 * (a4 - e4 - f4)
        g5 += 0.5 * (a5 - e5 - f5)
        g0, g1, g2, g3, g4, g5 = add_child_wrench(T, F, i, g0, g1, g2, g3, g4, g5)
        F[i, 0], F[i, 1], F[i, 2], F[i, 3], F[i, 4], F[i, 5] = g0, g1, g2, g3, g4, g5
        out[i] = _xi_dot(K, i, g0, g1, g2, g3, g4, g5)


# ============================================================================= linear algebra
@helper(**_inl)
def _pinv(A, G, Vs, out):
    """``out = A^+`` (n, 6), the Moore-Penrose inverse of ``A`` (6, n) with
    ``np.linalg.pinv``'s cutoff (singular values ``<= 1e-15 * max`` dropped).

    One-sided (Hestenes) Jacobi SVD: the columns of ``G = A`` (``n <= 6``) or ``G = A^T``
    (``n > 6``), shape ``(max(6, n), min(6, n))``, are rotated pairwise until orthogonal,
    ``G Vs = U diag(s)``; then ``G^+ = Vs diag(s)^-1 U^T = sum_k Vs[:, k] G'[:, k]^T / s_k^2``
    (``G'`` the rotated columns). ``Vs``: ``(min(6, n), min(6, n))`` scratch."""
    n = A.shape[1]
    wide = n > 6
    mm, kk = G.shape
    for r in range(mm):
        for c in range(kk):
            G[r, c] = A[c, r] if wide else A[r, c]
    for r in range(kk):
        for c in range(kk):
            Vs[r, c] = 1.0 if r == c else 0.0
    for _ in range(JACOBI_SWEEPS):
        rotated = False
        for p in range(kk - 1):
            for q in range(p + 1, kk):
                alpha = beta = gamma = 0.0
                for r in range(mm):
                    a, b = G[r, p], G[r, q]
                    alpha += a * a
                    beta += b * b
                    gamma += a * b
                if gamma == 0.0 or abs(gamma) <= JACOBI_TOL * math.sqrt(alpha * beta):
                    continue
                rotated = True
                t, c, s = jacobi_rotation((beta - alpha) / (2.0 * gamma))
                for r in range(mm):
                    a, b = G[r, p], G[r, q]
                    G[r, p] = c * a - s * b
                    G[r, q] = s * a + c * b
                for r in range(kk):
                    a, b = Vs[r, p], Vs[r, q]
                    Vs[r, p] = c * a - s * b
                    Vs[r, q] = s * a + c * b
        if not rotated:
            break
    smax = 0.0
    for k in range(kk):
        s2 = 0.0
        for r in range(mm):
            s2 += G[r, k] * G[r, k]
        smax = max(smax, math.sqrt(s2))
    for r in range(n):
        for c in range(6):
            out[r, c] = 0.0
    for k in range(kk):
        s2 = 0.0
        for r in range(mm):
            s2 += G[r, k] * G[r, k]
        if not math.sqrt(s2) > _PINV_RCOND * smax:
            continue
        inv = 1.0 / s2
        if wide:  # A^T = G -> A^+ = (G^+)^T = sum_k G'[:, k] Vs[:, k]^T / s_k^2
            for r in range(n):
                a = G[r, k] * inv
                for c in range(6):
                    out[r, c] += a * Vs[c, k]
        else:
            for r in range(n):
                a = Vs[r, k] * inv
                for c in range(6):
                    out[r, c] += a * G[c, k]


@helper(**_inl)
def _rotation_angle(R):
    """``|log_so3(R)|`` (rad) by the branches of :func:`amgc.lie.so3.log_so3`: the Taylor
    branch below ``SMALL_ANGLE``, ``atan2(|skew|, cos)`` elsewhere."""
    cos_t = min(1.0, max(-1.0, 0.5 * ((R[0, 0] + R[1, 1] + R[2, 2]) - 1.0)))
    theta = math.acos(cos_t)
    s0 = 0.5 * (R[2, 1] - R[1, 2])
    s1 = 0.5 * (R[0, 2] - R[2, 0])
    s2 = 0.5 * (R[1, 0] - R[0, 1])
    sin_t = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    if theta < _SMALL_ANGLE:
        return (1.0 + theta * theta / 6.0) * sin_t
    return math.atan2(sin_t, cos_t)


# ============================================================================= CTC
# K rows n + 1 + i: (kp_i, kd_i).
_CTC_KP, _CTC_KD = 0, 1


def ctc_workspace(n: int) -> list:
    """Public arrays, then scratch, in the order :func:`ctc_kernel` carves ``W``."""
    return [("tau", (n,)), ("joint_error", (n,)), ("ddq_cmd", (n,)),
            ("T_local", (n, 4, 4)), ("X", (n, 6, 6)), ("T_world", (n, 4, 4)), ("T_world_tip", (4, 4)),
            ("V", (n, 6)), ("A", (n, 6)), ("F", (n, 6))]


@helper(**_inl)
def ctc_work_size(n):
    """Length of :func:`ctc_kernel`'s ``W`` (the sizes of :func:`ctc_workspace`)."""
    return 3 * n + (68 * n + 16) + 18 * n


@helper(**_inl)
def _ctc_tick(K, W, q, dq, q_d, dq_d, ddq_d):
    """:func:`ctc_kernel` after its input checks."""
    n = q.shape[0]
    tau, e, cmd, o = _three_vectors(W, 0, n)
    T_local, X, T_world, T_tip, o = kinematics_views(W, o, n)
    V, A, F, o = _three_sixes(W, o, n)
    g = n + 1
    for k in range(n):
        e[k] = q_d[k] - q[k]
        cmd[k] = ddq_d[k] + (K[g + k, _CTC_KD] * (dq_d[k] - dq[k]) + K[g + k, _CTC_KP] * e[k])
    fk(K, q, T_local, X, T_world, T_tip)
    rnea(K, A0, dq, cmd, T_local, V, A, F, tau)
    return OK


@kernel(_KERNEL, **_jit)
def ctc_kernel(K, W, q, dq, q_d, dq_d, ddq_d):
    """Computed torque: ``e = q_d - q``, ``ddq_cmd = ddq_d + (kd (dq_d - dq) + kp e)``,
    ``tau = RNEA(q, dq, ddq_cmd)`` with gravity (:mod:`amgc.control.computed_torque`)."""
    n = q.shape[0]
    return _checked_tick(_ctc_tick, 2 * n + 1, ctc_work_size(n), K, W, q, dq, q_d, dq_d, ddq_d)


# ============================================================================= VDC
# K rows n + 1 + i: lambda_i, k_a,i, K_i (6x6 row-major), and [Zhu]'s constants of body i:
# mass, centre of mass c (3), rotational inertia about the COM I_c (3x3 row-major).
# K row 2n + 1: 1.0 for coriolis="lie", 0.0 for "zhu".
_VDC_LAM, _VDC_KA, _VDC_KV, _VDC_MASS, _VDC_COM, _VDC_IC = 0, 1, 2, 38, 39, 42
_VDC_LIE = 0


@helper(**_inl)
def _zhu_coriolis_apply(K, r, w0, w1, w2, x0, x1, x2, x3, x4, x5):
    """[Zhu]'s ``C(omega) x`` (:func:`amgc.control.vdc.zhu_coriolis`), by its blocks::

        top = omega x (I_c x_w) + I_c (omega x x_w) - m c x (omega x (c x x_w)) + m c x (omega x x_v)
        bot = -m omega x (c x x_w) + m omega x x_v

    with the body constants in ``K[r]``."""
    m = K[r, _VDC_MASS]
    c0, c1, c2 = K[r, _VDC_COM], K[r, _VDC_COM + 1], K[r, _VDC_COM + 2]
    o = _VDC_IC
    i00, i01, i02 = K[r, o], K[r, o + 1], K[r, o + 2]
    i10, i11, i12 = K[r, o + 3], K[r, o + 4], K[r, o + 5]
    i20, i21, i22 = K[r, o + 6], K[r, o + 7], K[r, o + 8]
    a0, a1, a2 = cross(w0, w1, w2, i00 * x0 + i01 * x1 + i02 * x2,
                        i10 * x0 + i11 * x1 + i12 * x2, i20 * x0 + i21 * x1 + i22 * x2)
    b0, b1, b2 = cross(w0, w1, w2, x0, x1, x2)
    d0, d1, d2 = cross(c0, c1, c2, x0, x1, x2)
    e0, e1, e2 = cross(w0, w1, w2, d0, d1, d2)          # omega x (c x x_w)
    f0, f1, f2 = cross(c0, c1, c2, e0, e1, e2)
    g0, g1, g2 = cross(w0, w1, w2, x3, x4, x5)          # omega x x_v
    h0, h1, h2 = cross(c0, c1, c2, g0, g1, g2)
    return (a0 + (i00 * b0 + i01 * b1 + i02 * b2) - m * f0 + m * h0,
            a1 + (i10 * b0 + i11 * b1 + i12 * b2) - m * f1 + m * h1,
            a2 + (i20 * b0 + i21 * b1 + i22 * b2) - m * f2 + m * h2,
            -m * e0 + m * g0, -m * e1 + m * g1, -m * e2 + m * g2)


@helper(**_inl)
def _lie_coriolis_apply(K, i, w0, w1, w2, v0, v1, v2, x0, x1, x2, x3, x4, x5):
    """``C(V) x = (M ad_V - ad_V^T M) x = M [V, x] - ad_V^T (M x)``
    (:func:`amgc.control.vdc.lie_coriolis`)."""
    b0, b1, b2, b3, b4, b5 = bracket(w0, w1, w2, v0, v1, v2, x0, x1, x2, x3, x4, x5)
    a0, a1, a2, a3, a4, a5 = _M(K, i, b0, b1, b2, b3, b4, b5)
    m0, m1, m2, m3, m4, m5 = _M(K, i, x0, x1, x2, x3, x4, x5)
    e0, e1, e2, e3, e4, e5 = ad_T(w0, w1, w2, v0, v1, v2, m0, m1, m2, m3, m4, m5)
    return a0 - e0, a1 - e1, a2 - e2, a3 - e3, a4 - e4, a5 - e5


def vdc_workspace(n: int) -> list:
    """Public arrays, then scratch, in the order :func:`vdc_kernel` carves ``W``."""
    return [("tau", (n,)), ("dq_r", (n,)), ("ddq_r", (n,)), ("V_r", (n, 6)), ("A_r", (n, 6)),
            ("F_r", (n, 6)), ("joint_error_norm", (1,)), ("twist_error_norm", (n,)),
            ("required_velocity_error", (n,)),
            ("T_local", (n, 4, 4)), ("X", (n, 6, 6)), ("T_world", (n, 4, 4)), ("T_world_tip", (4, 4)),
            ("V", (n, 6))]


@helper(**_inl)
def vdc_work_size(n):
    """Length of :func:`vdc_kernel`'s ``W`` (the sizes of :func:`vdc_workspace`)."""
    return 3 * n + 18 * n + 1 + 2 * n + (68 * n + 16) + 6 * n


@helper(**_inl)
def _vdc_tick(K, W, q, dq, q_d, dq_d, ddq_d):
    """:func:`vdc_kernel` after its input checks."""
    n = q.shape[0]
    tau, dq_r, ddq_r, o = _three_vectors(W, 0, n)
    V_r, A_r, F_r, o = _three_sixes(W, o, n)
    jen = segment(W, o, 1)
    o += 1
    ten = segment(W, o, n)
    o += n
    rve = segment(W, o, n)
    o += n
    T_local, X, T_world, T_tip, o = kinematics_views(W, o, n)
    V = panel(W, o, n, 6)
    g = n + 1
    lie = K[2 * n + 1, _VDC_LIE] != 0.0
    # (VDC1) required joint velocity and acceleration
    e2 = _required_joint_rates(K, g, _VDC_LAM, q, dq, q_d, dq_d, ddq_d, dq_r, ddq_r)
    # actual X_i, V_i
    fk(K, q, T_local, X, T_world, T_tip)
    _twists(K, T_local, dq, V)
    # (VDC2)-(VDC3) required twists and their derivatives, A_r,0 = (0, -g)
    _required(K, A0, T_local, dq, dq_r, ddq_r, V_r, A_r)
    # (VDC4)-(VDC6) required wrenches tip to base, joint torques
    for i in range(n - 1, -1, -1):
        r = g + i
        w0, w1, w2, v0, v1, v2 = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
        x0, x1, x2, x3, x4, x5 = V_r[i, 0], V_r[i, 1], V_r[i, 2], V_r[i, 3], V_r[i, 4], V_r[i, 5]
        a0, a1, a2, a3, a4, a5 = _M(K, i, A_r[i, 0], A_r[i, 1], A_r[i, 2], A_r[i, 3], A_r[i, 4], A_r[i, 5])
        if lie:
            c0, c1, c2, c3, c4, c5 = _lie_coriolis_apply(K, i, w0, w1, w2, v0, v1, v2, x0, x1, x2, x3, x4, x5)
        else:
            c0, c1, c2, c3, c4, c5 = _zhu_coriolis_apply(K, r, w0, w1, w2, x0, x1, x2, x3, x4, x5)
        d0, d1, d2, d3, d4, d5 = _K6(K, r, _VDC_KV, x0 - w0, x1 - w1, x2 - w2, x3 - v0, x4 - v1, x5 - v2)
        f0, f1, f2 = (a0 + c0) + d0, (a1 + c1) + d1, (a2 + c2) + d2
        f3, f4, f5 = (a3 + c3) + d3, (a4 + c4) + d4, (a5 + c5) + d5
        f0, f1, f2, f3, f4, f5 = add_child_wrench(T_local, F_r, i, f0, f1, f2, f3, f4, f5)
        F_r[i, 0], F_r[i, 1], F_r[i, 2], F_r[i, 3], F_r[i, 4], F_r[i, 5] = f0, f1, f2, f3, f4, f5
        tau[i] = ((_xi_dot(K, i, f0, f1, f2, f3, f4, f5) + K[i, IM] * ddq_r[i])
                  + K[r, _VDC_KA] * (dq_r[i] - dq[i]))
        s = 0.0
        for k in range(6):
            d = V_r[i, k] - V[i, k]
            s += d * d
        ten[i] = math.sqrt(s)
        rve[i] = dq_r[i] - dq[i]
    jen[0] = math.sqrt(e2)
    return OK


@kernel(_KERNEL, **_jit)
def vdc_kernel(K, W, q, dq, q_d, dq_d, ddq_d):
    """VDC, eqs. (VDC1)-(VDC6) of :mod:`amgc.control.vdc`."""
    n = q.shape[0]
    return _checked_tick(_vdc_tick, 2 * n + 2, vdc_work_size(n), K, W, q, dq, q_d, dq_d, ddq_d)


# ============================================================================= GIC
# K row n + 1: K_p (3x3) | K_R (3x3) | K_d (6x6), row-major.
_GIC_KP, _GIC_KR, _GIC_KD = 0, 9, 18
#: Column of the posture bandwidth ``k_n`` in GIC's gain row (0: the posture term (G7) off).
_GIC_KN = 54


@helper(**_inl)
def _tip_jacobians(K, T, dq, J, dJ):
    """Tip body Jacobian ``J`` (6, n) and its time derivative ``dJ`` (6, n) (eq. G1).

    Column ``j`` of link ``i``'s body Jacobian is ``J_i[:, j] = Ad_{T_i^{-1} T_j} xi_j =
    X_i J_{i-1}[:, j]`` (``J_j[:, j] = xi_j``); differentiating ``X_i`` (``dX_i/dt =
    -ad_{xi_i dq_i} X_i``): ``dJ_i[:, j] = X_i dJ_{i-1}[:, j] - [xi_i dq_i, J_i[:, j]]``
    (``dJ_j[:, j] = 0``), i.e. ``[Ad_{G} V_j - V_i, J_i[:, j]]`` with ``G = T_i^{-1} T_j``.
    The tip is fixed to the last body: ``J = X_tip J_n``, ``dJ = X_tip dJ_n``."""
    n = dq.shape[0]
    for j in range(n):
        c0, c1, c2 = K[j, XI], K[j, XI + 1], K[j, XI + 2]
        c3, c4, c5 = K[j, XI + 3], K[j, XI + 4], K[j, XI + 5]
        d0 = d1 = d2 = d3 = d4 = d5 = 0.0
        for i in range(j + 1, n):
            c0, c1, c2, c3, c4, c5 = spatial.X(T, i, c0, c1, c2, c3, c4, c5)
            y0, y1, y2, y3, y4, y5 = spatial.X(T, i, d0, d1, d2, d3, d4, d5)
            s = dq[i]
            b0, b1, b2, b3, b4, b5 = bracket(K[i, XI] * s, K[i, XI + 1] * s, K[i, XI + 2] * s,
                                              K[i, XI + 3] * s, K[i, XI + 4] * s, K[i, XI + 5] * s,
                                              c0, c1, c2, c3, c4, c5)
            d0, d1, d2, d3, d4, d5 = y0 - b0, y1 - b1, y2 - b2, y3 - b3, y4 - b4, y5 - b5
        J[0, j], J[1, j], J[2, j], J[3, j], J[4, j], J[5, j] = _X_tip(K, n, c0, c1, c2, c3, c4, c5)
        dJ[0, j], dJ[1, j], dJ[2, j], dJ[3, j], dJ[4, j], dJ[5, j] = _X_tip(K, n, d0, d1, d2, d3, d4, d5)


def gic_workspace(n: int) -> list:
    """Public arrays, then scratch, in the order :func:`gic_kernel` carves ``W``."""
    kin = [("T_local", (n, 4, 4)), ("X", (n, 6, 6)), ("T_world", (n, 4, 4)), ("T_world_tip", (4, 4))]
    return ([("tau", (n,)), ("position_error", (1,)), ("rotation_error", (1,)), ("twist_error_norm", (1,))]
            + kin + [(name + "_d", shape) for name, shape in kin]
            + [("V", (n, 6)), ("V_des", (n, 6)), ("A_des", (n, 6)), ("V_g", (n, 6)), ("A_g", (n, 6)),
               ("F_g", (n, 6)), ("P", (n, 6)), ("Q", (n, 6)), ("F_c", (n, 6)),
               ("composite", (n, 6, 6)), ("mass_matrix", (n, n)), ("cholesky", (n, n)), ("Lit", (n, n)),
               ("J", (6, n)), ("dJ", (6, n)), ("JLit", (6, n)), ("pinv", (n, 6)), ("Jinv", (n, 6)),
               ("svd_G", (max(6, n), min(6, n))), ("svd_V", (min(6, n), min(6, n))),
               ("gravity", (n,)), ("zero", (n,)), ("u", (n,)), ("a1", (n,)), ("a2", (n,)),
               ("Cu", (n,)), ("w", (n,)), ("vec6", (10, 6)), ("R3", (3, 3))])


@helper(**_inl)
def _matvec(A, x, out):
    """``out = A x``."""
    for r in range(A.shape[0]):
        s = 0.0
        for c in range(A.shape[1]):
            s += A[r, c] * x[c]
        out[r] = s


@helper(**_inl)
def _matvec2(A, x, y, ax, ay, transposed):
    """``ax = A x``, ``ay = A y`` (``A^T`` when ``transposed``), one pass over ``A``."""
    rows, cols = (A.shape[1], A.shape[0]) if transposed else (A.shape[0], A.shape[1])
    for r in range(rows):
        s1 = 0.0
        s2 = 0.0
        for c in range(cols):
            a = A[c, r] if transposed else A[r, c]
            s1 += a * x[c]
            s2 += a * y[c]
        ax[r] = s1
        ay[r] = s2


@helper(**_inl)
def gic_work_size(n):
    """Length of :func:`gic_kernel`'s ``W`` (the sizes of :func:`gic_workspace`)."""
    k = min(6, n)
    return n + 3 + 2 * (68 * n + 16) + 54 * n + 36 * n + 3 * n * n + 30 * n + 6 * n + k * k + 7 * n + 60 + 9


@helper(**_inl)
def _gic_tick(K, W, q, dq, q_d, dq_d, ddq_d):
    """:func:`gic_kernel` after its input checks."""
    n = q.shape[0]
    kk = min(6, n)
    o = 0
    tau = segment(W, o, n)
    o += n
    diag = segment(W, o, 3)
    o += 3
    T_local, X, T_world, T_tip, o = kinematics_views(W, o, n)
    T_local_d, X_d, T_world_d, T_tip_d, o = kinematics_views(W, o, n)
    B6 = block(W, o, 9, n, 6)
    o += 54 * n
    V, V_des, A_des, V_g, A_g, F_g, P, Q, F_c = B6[0], B6[1], B6[2], B6[3], B6[4], B6[5], B6[6], B6[7], B6[8]
    Ic = block(W, o, n, 6, 6)
    o += 36 * n
    Hs = block(W, o, 3, n, n)
    o += 3 * n * n
    H, L, Lit = Hs[0], Hs[1], Hs[2]
    J = panel(W, o, 6, n)
    o += 6 * n
    dJ = panel(W, o, 6, n)
    o += 6 * n
    JL = panel(W, o, 6, n)
    o += 6 * n
    Ap = panel(W, o, n, 6)
    o += 6 * n
    Jinv = panel(W, o, n, 6)
    o += 6 * n
    Gs = panel(W, o, max(6, n), kk)
    o += 6 * n
    Vs = panel(W, o, kk, kk)
    o += kk * kk
    vecs = panel(W, o, 7, n)
    o += 7 * n
    Gq, zero, u, a1, a2, Cu, w = vecs[0], vecs[1], vecs[2], vecs[3], vecs[4], vecs[5], vecs[6]
    v6 = panel(W, o, 10, 6)
    o += 60
    R3 = panel(W, o, 3, 3)
    G = n + 1
    # ---- actual motion: tip pose, J_b, dJ_b, M(q), G(q), body twists (for C(q, dq))
    fk(K, q, T_local, X, T_world, T_tip)
    _twists(K, T_local, dq, V)
    _tip_jacobians(K, T_local, dq, J, dJ)
    crba(K, T_local, Ic, H)
    for k in range(n):
        zero[k] = 0.0
    rnea(K, A0, zero, zero, T_local, V_g, A_g, F_g, Gq)
    # ---- (G1) desired tip pose, twist and acceleration (gravity off)
    fk(K, q_d, T_local_d, X_d, T_world_d, T_tip_d)
    _required(K, Z6, T_local_d, dq_d, dq_d, ddq_d, V_des, A_des)
    m = n - 1
    v6[1, 0], v6[1, 1], v6[1, 2], v6[1, 3], v6[1, 4], v6[1, 5] = _X_tip(
        K, n, V_des[m, 0], V_des[m, 1], V_des[m, 2], V_des[m, 3], V_des[m, 4], V_des[m, 5])
    v6[2, 0], v6[2, 1], v6[2, 2], v6[2, 3], v6[2, 4], v6[2, 5] = _X_tip(
        K, n, A_des[m, 0], A_des[m, 1], A_des[m, 2], A_des[m, 3], A_des[m, 4], A_des[m, 5])
    # actual tip body twist V^b = J_b dq
    for r in range(6):
        s = 0.0
        for k in range(n):
            s += J[r, k] * dq[k]
        v6[0, r] = s
    # ---- (G3)-(G4) g_ed = g^-1 g_d = (R_e, p_e); V*_d = Ad_{g_ed} V_d;
    # dV*_d = Ad_{g_ed} dV_d + Ad_{g_ed} [V_d, V_d] - [V^b, V*_d], and [V_d, V_d] = 0
    for r in range(3):
        for c in range(3):
            R3[r, c] = T_tip[0, r] * T_tip_d[0, c] + T_tip[1, r] * T_tip_d[1, c] + T_tip[2, r] * T_tip_d[2, c]
    dp0 = T_tip_d[0, 3] - T_tip[0, 3]
    dp1 = T_tip_d[1, 3] - T_tip[1, 3]
    dp2 = T_tip_d[2, 3] - T_tip[2, 3]
    pe0 = T_tip[0, 0] * dp0 + T_tip[1, 0] * dp1 + T_tip[2, 0] * dp2
    pe1 = T_tip[0, 1] * dp0 + T_tip[1, 1] * dp1 + T_tip[2, 1] * dp2
    pe2 = T_tip[0, 2] * dp0 + T_tip[1, 2] * dp1 + T_tip[2, 2] * dp2
    for src, dst in ((1, 3), (2, 4)):  # Ad_g (w, v) = (R_e w, p_e x (R_e w) + R_e v)
        x0 = R3[0, 0] * v6[src, 0] + R3[0, 1] * v6[src, 1] + R3[0, 2] * v6[src, 2]
        x1 = R3[1, 0] * v6[src, 0] + R3[1, 1] * v6[src, 1] + R3[1, 2] * v6[src, 2]
        x2 = R3[2, 0] * v6[src, 0] + R3[2, 1] * v6[src, 1] + R3[2, 2] * v6[src, 2]
        y0, y1, y2 = cross(pe0, pe1, pe2, x0, x1, x2)
        v6[dst, 0], v6[dst, 1], v6[dst, 2] = x0, x1, x2
        v6[dst, 3] = y0 + (R3[0, 0] * v6[src, 3] + R3[0, 1] * v6[src, 4] + R3[0, 2] * v6[src, 5])
        v6[dst, 4] = y1 + (R3[1, 0] * v6[src, 3] + R3[1, 1] * v6[src, 4] + R3[1, 2] * v6[src, 5])
        v6[dst, 5] = y2 + (R3[2, 0] * v6[src, 3] + R3[2, 1] * v6[src, 4] + R3[2, 2] * v6[src, 5])
    b0, b1, b2, b3, b4, b5 = bracket(v6[0, 0], v6[0, 1], v6[0, 2], v6[0, 3], v6[0, 4], v6[0, 5],
                                      v6[3, 0], v6[3, 1], v6[3, 2], v6[3, 3], v6[3, 4], v6[3, 5])
    v6[4, 0] -= b0
    v6[4, 1] -= b1
    v6[4, 2] -= b2
    v6[4, 3] -= b3
    v6[4, 4] -= b4
    v6[4, 5] -= b5
    for r in range(6):  # e_V = V^b - V*_d
        v6[5, r] = v6[0, r] - v6[3, r]
    # ---- (G2) elastic wrench f_G = (f_R, f_p): f_p = R_e K_p R_d^T (p - p_d),
    # f_R = vee(A - A^T), A = K_R R_d^T R = K_R R_e^T
    e0 = T_tip_d[0, 0] * -dp0 + T_tip_d[1, 0] * -dp1 + T_tip_d[2, 0] * -dp2
    e1 = T_tip_d[0, 1] * -dp0 + T_tip_d[1, 1] * -dp1 + T_tip_d[2, 1] * -dp2
    e2 = T_tip_d[0, 2] * -dp0 + T_tip_d[1, 2] * -dp1 + T_tip_d[2, 2] * -dp2
    kp = _GIC_KP
    k0 = K[G, kp] * e0 + K[G, kp + 1] * e1 + K[G, kp + 2] * e2
    k1 = K[G, kp + 3] * e0 + K[G, kp + 4] * e1 + K[G, kp + 5] * e2
    k2 = K[G, kp + 6] * e0 + K[G, kp + 7] * e1 + K[G, kp + 8] * e2
    for r in range(3):
        v6[6, 3 + r] = R3[r, 0] * k0 + R3[r, 1] * k1 + R3[r, 2] * k2
    kr = _GIC_KR
    # A[r, c] = sum_k K_R[r, k] R_e[c, k]
    a01 = K[G, kr] * R3[1, 0] + K[G, kr + 1] * R3[1, 1] + K[G, kr + 2] * R3[1, 2]
    a02 = K[G, kr] * R3[2, 0] + K[G, kr + 1] * R3[2, 1] + K[G, kr + 2] * R3[2, 2]
    a10 = K[G, kr + 3] * R3[0, 0] + K[G, kr + 4] * R3[0, 1] + K[G, kr + 5] * R3[0, 2]
    a12 = K[G, kr + 3] * R3[2, 0] + K[G, kr + 4] * R3[2, 1] + K[G, kr + 5] * R3[2, 2]
    a20 = K[G, kr + 6] * R3[0, 0] + K[G, kr + 7] * R3[0, 1] + K[G, kr + 8] * R3[0, 2]
    a21 = K[G, kr + 6] * R3[1, 0] + K[G, kr + 7] * R3[1, 1] + K[G, kr + 8] * R3[1, 2]
    v6[6, 0] = 0.5 * ((a21 - a12) - (a12 - a21))
    v6[6, 1] = 0.5 * ((a02 - a20) - (a20 - a02))
    v6[6, 2] = 0.5 * ((a10 - a01) - (a01 - a10))
    # ---- (G5) dynamically consistent inverse J^-1 = L^-T (J_b L^-T)^+, M = L L^T
    pd = cholesky(H, L)
    if pd:  # (one exit: numba prunes the reference counts)
        lower_inverse_T(L, Lit)
        for r in range(6):
            for c in range(n):
                s = 0.0
                for k in range(c + 1):  # Lit is upper triangular
                    s += J[r, k] * Lit[k, c]
                JL[r, c] = s
        _pinv(JL, Gs, Vs, Ap)
        for r in range(n):
            for c in range(6):
                s = 0.0
                for k in range(r, n):
                    s += Lit[r, k] * Ap[k, c]
                Jinv[r, c] = s
        # ---- (G6) w = M J^-1 dV*_d + C J^-1 V*_d - M J^-1 dJ_b J^-1 V*_d
        _matvec2(Jinv, v6[3], v6[4], u, a1, False)
        _coriolis_apply(K, T_local, V, dq, u, P, Q, F_c, Cu)
        _matvec(dJ, u, v6[7])
        _matvec(Jinv, v6[7], a2)
        for r in range(n):
            s1 = 0.0
            s2 = 0.0
            for k in range(n):
                s1 += H[r, k] * a1[k]
                s2 += H[r, k] * a2[k]
            w[r] = s1 + Cu[r] - s2
        # tau = J_b^T (J^-T w) - J_b^T (f_G + K_d e_V) + G
        for r in range(6):
            s = 0.0
            for k in range(n):
                s += Jinv[k, r] * w[k]
            v6[8, r] = s
        d0, d1, d2, d3, d4, d5 = _K6(K, G, _GIC_KD, v6[5, 0], v6[5, 1], v6[5, 2], v6[5, 3], v6[5, 4], v6[5, 5])
        v6[9, 0], v6[9, 1], v6[9, 2] = v6[6, 0] + d0, v6[6, 1] + d1, v6[6, 2] + d2
        v6[9, 3], v6[9, 4], v6[9, 5] = v6[6, 3] + d3, v6[6, 4] + d4, v6[6, 5] + d5
        _matvec2(J, v6[8], v6[9], a1, a2, True)
        for k in range(n):
            tau[k] = a1[k] - a2[k] + Gq[k]
        # ---- (G7) null-space posture torque M N a, N a = a - J^-1 (J_b a),
        # a = ddq_d + 2 k_n (dq_d - dq) + k_n^2 (q_d - q); on when k_n > 0 (more than 6 joints)
        kn = K[G, _GIC_KN]
        if kn > 0.0:
            for k in range(n):
                u[k] = ddq_d[k] + 2.0 * kn * (dq_d[k] - dq[k]) + kn * kn * (q_d[k] - q[k])
            _matvec(J, u, v6[7])
            _matvec(Jinv, v6[7], a1)
            for k in range(n):
                a1[k] = u[k] - a1[k]
            _matvec(H, a1, a2)
            for k in range(n):
                tau[k] += a2[k]
        # ---- diagnostics
        diag[0] = math.sqrt(dp0 * dp0 + dp1 * dp1 + dp2 * dp2)
        for r in range(3):  # R_d^T R = R_e^T
            for c in range(r + 1, 3):
                R3[r, c], R3[c, r] = R3[c, r], R3[r, c]
        diag[1] = _rotation_angle(R3)
        s = 0.0
        for r in range(6):
            s += v6[5, r] * v6[5, r]
        diag[2] = math.sqrt(s)
    live = K.shape[0] + W.shape[0] + q.shape[0] + dq.shape[0] + q_d.shape[0] + dq_d.shape[0] + ddq_d.shape[0]
    return (OK if pd else NOT_POSITIVE_DEFINITE) if live >= 0 else BAD_SHAPE


@kernel(_KERNEL, **_jit)
def gic_kernel(K, W, q, dq, q_d, dq_d, ddq_d):
    """Geometric impedance control, eqs. (G1)-(G6) of :mod:`amgc.control.gic`, and the null-space
    posture term (G7) when its bandwidth ``K[n + 1, _GIC_KN]`` is positive."""
    n = q.shape[0]
    return _checked_tick(_gic_tick, n + 2, gic_work_size(n), K, W, q, dq, q_d, dq_d, ddq_d)


@njit(**_jit)  # no signature: compiled on first use (tests, inspection), not at import
def coriolis_matrix_kernel(K, q, dq, work, out):
    """The Coriolis matrix ``out = C(q, dq)`` (n, n) of :func:`_coriolis_apply`, column by
    column (for tests and inspection; :func:`gic_kernel` only applies it to a vector).
    ``work``: ``94 n + 16`` floats. No checks: see :func:`coriolis_matrix`."""
    n = q.shape[0]
    T_local, X, T_world, T_tip, o = kinematics_views(work, 0, n)
    B6 = block(work, o, 4, n, 6)
    o += 24 * n
    vecs = panel(work, o, 2, n)
    V, P, Q, F = B6[0], B6[1], B6[2], B6[3]
    u, col = vecs[0], vecs[1]
    fk(K, q, T_local, X, T_world, T_tip)
    _twists(K, T_local, dq, V)
    for j in range(n):
        for k in range(n):
            u[k] = 1.0 if k == j else 0.0
        _coriolis_apply(K, T_local, V, dq, u, P, Q, F, col)
        for k in range(n):
            out[k, j] = col[k]


def coriolis_matrix(robot, q, dq) -> np.ndarray:
    """``C(q, dq)`` (n, n) of ``robot`` as :func:`gic_kernel` applies it: the
    Christoffel-consistent factorisation, ``C dq`` = Coriolis/centrifugal torques,
    ``dM/dt - 2 C`` skew; equal to Pinocchio's ``computeCoriolisMatrix``."""
    from amgc._validation import as_array

    n = robot.dof
    q = np.ascontiguousarray(as_array("q", q, (n,)))
    dq = np.ascontiguousarray(as_array("dq", dq, (n,)))
    out = np.zeros((n, n))
    coriolis_matrix_kernel(pack_constants(robot), q, dq, np.zeros(94 * n + 16), out)
    return out


# ============================================================================= adaptive
# K rows n + 1 + i: Lambda_i, L0_i (4x4 row-major), L_true,i (4x4 row-major, zeros if unknown).
# K row 2n + 1: K_v (6x6 row-major), gamma, sigma, dt, 1.0 for the natural (Lee-Kwon-Park)
# update (0.0: Slotine-Li), 1.0 when L_true is known, the period k of the bregman diagnostic
# (every k-th tick, held in between: control.base.TrueDiagnosticsPeriod; W's true_countdown).
_AD_LAM, _AD_L0, _AD_LTRUE = 0, 1, 17
#: Per-joint column of the saturation gate's effort limit (0: no limit, or the gate off; #11).
_AD_LIM = 33
_AD_KV, _AD_GAMMA, _AD_SIGMA, _AD_DT, _AD_NATURAL, _AD_HAS_TRUE, _AD_TRUE_EVERY = 0, 36, 37, 38, 39, 40, 41


@helper(**_inl)
def _spd_exp_step(S, Si, D, dt, S4, mu, out):
    """Lee-Kwon-Park's exponential-map step: :func:`amgc.compiled.inertia.spd_exp_step` with
    ``G = S = L^{1/2}``, ``G^{-T} = Si = L^{-1/2}``, the Taylor series up to
    ``|X|_F <= _TAYLOR_NORM`` and the reference's eigenvalue route beyond; ``False`` (``out``
    untouched) where the reference raises or the result is not finite."""
    return spd_exp_step(S, Si, D, dt, _TAYLOR_NORM, True, S4, mu, out) == EXP_OK


def adaptive_workspace(n: int) -> list:
    """Public arrays, then scratch, in the order :func:`adaptive_kernel` carves ``W``."""
    return [("tau", (n,)), ("V_r", (n, 6)), ("A_r", (n, 6)), ("F", (n, 6)), ("L_hat", (n, 4, 4)),
            ("Lhat_min_eig", (n,)), ("Lhat_norm", (n,)), ("joint_error_norm", (1,)), ("bregman", (n,)),
            ("dq_r", (n,)), ("ddq_r", (n,)),
            ("T_local", (n, 4, 4)), ("X", (n, 6, 6)), ("T_world", (n, 4, 4)), ("T_world_tip", (4, 4)),
            ("V", (n, 6)), ("A_eff", (n, 6)), ("L_new", (n, 4, 4)),
            ("mat4", (8, 4, 4)), ("scratch4", (4, 4, 4)), ("vec4", (3, 4)), ("s", (6,)), ("phi", (3, 10)),
            ("true_countdown", (1,))]


@helper(**_inl)
def adaptive_work_size(n):
    """Length of :func:`adaptive_kernel`'s ``W`` (the sizes of :func:`adaptive_workspace`)."""
    return n + 18 * n + 16 * n + 3 * n + 1 + 2 * n + (68 * n + 16) + 12 * n + 16 * n + 128 + 64 + 12 + 6 + 30 + 1


@helper(**_inl)
def _K4(K, r, c, out):
    """``out`` (4, 4) from ``K[r, c:c + 16]`` (row-major)."""
    for a in range(4):
        for b in range(4):
            out[a, b] = K[r, c + 4 * a + b]


@helper(**_inl)
def _params(L, phi):
    """``phi`` (10,) of the symmetrised ``L`` (4, 4), Pinocchio order
    (:func:`amgc.lie.pseudo_inertia.params_from_pseudo`): ``I_O = tr(Sigma) 1 - Sigma``."""
    s00, s11, s22 = L[0, 0], L[1, 1], L[2, 2]
    tr = s00 + s11 + s22
    phi[0] = L[3, 3]
    phi[1] = 0.5 * (L[0, 3] + L[3, 0])
    phi[2] = 0.5 * (L[1, 3] + L[3, 1])
    phi[3] = 0.5 * (L[2, 3] + L[3, 2])
    phi[4] = tr - s00
    phi[5] = -(0.5 * (L[0, 1] + L[1, 0]))
    phi[6] = tr - s11
    phi[7] = -(0.5 * (L[0, 2] + L[2, 0]))
    phi[8] = -(0.5 * (L[1, 2] + L[2, 1]))
    phi[9] = tr - s22


@helper(**_inl)
def _pseudo(phi, L):
    """``L`` (4, 4) of ``phi`` (:func:`amgc.lie.pseudo_inertia.pseudo_from_params`):
    ``Sigma = 1/2 tr(I_O) 1 - I_O``."""
    xx, xy, yy, xz, yz, zz = phi[4], phi[5], phi[6], phi[7], phi[8], phi[9]
    ht = 0.5 * (xx + yy + zz)
    L[0, 0], L[0, 1], L[0, 2] = ht - xx, -xy, -xz
    L[1, 0], L[1, 1], L[1, 2] = -xy, ht - yy, -yz
    L[2, 0], L[2, 1], L[2, 2] = -xz, -yz, ht - zz
    L[0, 3] = L[3, 0] = phi[1]
    L[1, 3] = L[3, 1] = phi[2]
    L[2, 3] = L[3, 2] = phi[3]
    L[3, 3] = phi[0]


@helper(**_inl)
def _add_momentum_gradient(out, sign, a0, a1, a2, a3, a4, a5, x0, x1, x2, x3, x4, x5):
    """``out += sign K(x)^T a`` (10,): ``K(x)`` the momentum regressor, ``K(x) phi = M(phi) x``
    (:func:`amgc.lie.pseudo_inertia._momentum_regressor`), so ``K(x)^T a`` is the gradient
    of ``a^T M(phi) x`` in ``phi``: ``(x_v . a_v, x_v x a_w - x_w x a_v, the I_O terms of
    a_w^T I_O x_w)``."""
    p0, p1, p2 = cross(x3, x4, x5, a0, a1, a2)
    q0, q1, q2 = cross(x0, x1, x2, a3, a4, a5)
    out[0] += sign * (x3 * a3 + x4 * a4 + x5 * a5)
    out[1] += sign * (p0 - q0)
    out[2] += sign * (p1 - q1)
    out[3] += sign * (p2 - q2)
    out[4] += sign * (x0 * a0)
    out[5] += sign * (x1 * a0 + x0 * a1)
    out[6] += sign * (x1 * a1)
    out[7] += sign * (x2 * a0 + x0 * a2)
    out[8] += sign * (x2 * a1 + x1 * a2)
    out[9] += sign * (x2 * a2)


@helper(**_inl)
def _regressor_T(s, V, V_r, A, out):
    """``out = Y^T s`` (10,) for ``Y = wrench_regressor(A, V, V_r) = K(A) - ad_V^T K(V_r)``
    (:func:`amgc.lie.pseudo_inertia.wrench_regressor`): ``Y^T s = K(A)^T s - K(V_r)^T [V, s]``."""
    u0, u1, u2, u3, u4, u5 = bracket(V[0], V[1], V[2], V[3], V[4], V[5], s[0], s[1], s[2], s[3], s[4], s[5])
    for k in range(10):
        out[k] = 0.0
    _add_momentum_gradient(out, 1.0, s[0], s[1], s[2], s[3], s[4], s[5], A[0], A[1], A[2], A[3], A[4], A[5])
    _add_momentum_gradient(out, -1.0, u0, u1, u2, u3, u4, u5,
                           V_r[0], V_r[1], V_r[2], V_r[3], V_r[4], V_r[5])


@helper(**_inl)
def _adaptive_tick(K, W, q, dq, q_d, dq_d, ddq_d):
    """:func:`adaptive_kernel` after its input checks."""
    n = q.shape[0]
    o = 0
    tau = segment(W, o, n)
    o += n
    V_r, A_r, F, o = _three_sixes(W, o, n)
    L_hat = block(W, o, n, 4, 4)
    o += 16 * n
    min_eig = segment(W, o, n)
    o += n
    fro = segment(W, o, n)
    o += n
    jen = segment(W, o, 1)
    o += 1
    breg, dq_r, ddq_r, o = _three_vectors(W, o, n)
    T_local, X, T_world, T_tip, o = kinematics_views(W, o, n)
    V = panel(W, o, n, 6)
    o += 6 * n
    A_eff = panel(W, o, n, 6)
    o += 6 * n
    L_new = block(W, o, n, 4, 4)
    o += 16 * n
    M4 = block(W, o, 8, 4, 4)
    o += 128
    S4 = block(W, o, 4, 4, 4)
    o += 64
    v4 = panel(W, o, 3, 4)
    o += 12
    s = segment(W, o, 6)
    o += 6
    phis = panel(W, o, 3, 10)
    o += 30
    countdown = segment(W, o, 1)
    A4, U4, Sq, Si, Lt, Lc, D, T4 = M4[0], M4[1], M4[2], M4[3], M4[4], M4[5], M4[6], M4[7]
    wL, mu, lam = v4[0], v4[1], v4[2]
    phi, phi0, grad = phis[0], phis[1], phis[2]
    g, G = n + 1, 2 * n + 1
    gamma, sigma, dt = K[G, _AD_GAMMA], K[G, _AD_SIGMA], K[G, _AD_DT]
    natural = K[G, _AD_NATURAL] != 0.0
    # the distance to the true model on this tick (every K[G, _AD_TRUE_EVERY]-th; held in between)
    has_true = K[G, _AD_HAS_TRUE] != 0.0 and countdown[0] <= 0.0
    # required joint velocity and acceleration
    e2 = _required_joint_rates(K, g, _AD_LAM, q, dq, q_d, dq_d, ddq_d, dq_r, ddq_r)
    fk(K, q, T_local, X, T_world, T_tip)
    _twists(K, T_local, dq, V)
    _required(K, A0, T_local, dq, dq_r, ddq_r, V_r, A_r)
    # F_i = Y_i phi_hat_i + K_v (V_r,i - V_i) + X_{i+1}^T F_{i+1},
    # Y_i phi = M(phi) A_eff - ad_V^T (M(phi) V_r), A_eff = A_r + [V, V_r]
    for i in range(n - 1, -1, -1):
        w0, w1, w2, v0, v1, v2 = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
        x0, x1, x2, x3, x4, x5 = V_r[i, 0], V_r[i, 1], V_r[i, 2], V_r[i, 3], V_r[i, 4], V_r[i, 5]
        b0, b1, b2, b3, b4, b5 = bracket(w0, w1, w2, v0, v1, v2, x0, x1, x2, x3, x4, x5)
        A_eff[i, 0], A_eff[i, 1], A_eff[i, 2] = A_r[i, 0] + b0, A_r[i, 1] + b1, A_r[i, 2] + b2
        A_eff[i, 3], A_eff[i, 4], A_eff[i, 5] = A_r[i, 3] + b3, A_r[i, 4] + b4, A_r[i, 5] + b5
        a0, a1, a2, a3, a4, a5 = spatial_apply(L_hat[i], A_eff[i, 0], A_eff[i, 1], A_eff[i, 2],
                                        A_eff[i, 3], A_eff[i, 4], A_eff[i, 5])
        m0, m1, m2, m3, m4, m5 = spatial_apply(L_hat[i], x0, x1, x2, x3, x4, x5)
        c0, c1, c2, c3, c4, c5 = ad_T(w0, w1, w2, v0, v1, v2, m0, m1, m2, m3, m4, m5)
        d0, d1, d2, d3, d4, d5 = _K6(K, G, _AD_KV, x0 - w0, x1 - w1, x2 - w2, x3 - v0, x4 - v1, x5 - v2)
        f0, f1, f2 = (a0 - c0) + d0, (a1 - c1) + d1, (a2 - c2) + d2
        f3, f4, f5 = (a3 - c3) + d3, (a4 - c4) + d4, (a5 - c5) + d5
        f0, f1, f2, f3, f4, f5 = add_child_wrench(T_local, F, i, f0, f1, f2, f3, f4, f5)
        F[i, 0], F[i, 1], F[i, 2], F[i, 3], F[i, 4], F[i, 5] = f0, f1, f2, f3, f4, f5
        tau[i] = _xi_dot(K, i, f0, f1, f2, f3, f4, f5) + K[i, IM] * ddq_r[i]
    jen[0] = math.sqrt(e2)
    gated = False  # the saturation gate: the commanded torque above an effort limit
    for i in range(n):
        lim = K[g + i, _AD_LIM]
        if lim > 0.0 and abs(tau[i]) > lim:
            gated = True
    # diagnostics on the current estimates, then (not gated) the updates into L_new
    status = OK
    for i in range(n):
        Lh = L_hat[i]
        f2s = 0.0
        for r in range(4):
            for c in range(4):
                A4[r, c] = 0.5 * (Lh[r, c] + Lh[c, r])
                f2s += Lh[r, c] * Lh[r, c]
        fro[i] = math.sqrt(f2s)
        eigh4(A4, wL, U4, natural or has_true)  # (the same eigenvalues with or without the vectors)
        lo = min(min(wL[0], wL[1]), min(wL[2], wL[3]))
        min_eig[i] = lo
        spd = lo > 0.0
        if spd and natural:
            spectral4(U4, wL, False, Sq)
        if spd and (natural or has_true):
            spectral4(U4, wL, True, Si)
        if has_true:
            if spd:
                _K4(K, g + i, _AD_LTRUE, Lt)
                breg[i] = bregman(Lt, Lh, Si, gamma, S4, lam)
            else:
                breg[i] = math.inf
        if gated:
            continue
        for k in range(6):
            s[k] = V_r[i, k] - V[i, k]
        if natural:
            # dL/dt = (1/gamma) L Lcal L - sigma (L - L0), by the exponential map
            if not spd:
                status = ADAPTATION_REFUSED
                continue
            adaptation_direction(V[i], 0, V_r[i], 0, A_eff[i], 0, S4, Lc)
            _K4(K, g + i, _AD_L0, A4)
            adaptation_rate(Lh, Lc, A4, gamma, sigma, T4, D)
            if not _spd_exp_step(Sq, Si, D, dt, S4, mu, L_new[i]):
                status = ADAPTATION_REFUSED
        else:
            # dphi/dt = (1/gamma) Y^T s - sigma (phi - phi0), explicit Euler
            _params(Lh, phi)
            _K4(K, g + i, _AD_L0, T4)
            _params(T4, phi0)
            _regressor_T(s, V[i], V_r[i], A_eff[i], grad)
            for k in range(10):
                phi[k] = phi[k] + dt * (grad[k] / gamma - sigma * (phi[k] - phi0[k]))
            _pseudo(phi, L_new[i])
            for r in range(4):
                for c in range(4):
                    if not math.isfinite(L_new[i, r, c]):
                        status = ADAPTATION_REFUSED
    if status == OK and not gated:
        for i in range(n):
            for r in range(4):
                for c in range(4):
                    L_hat[i, r, c] = L_new[i, r, c]
    if status == OK:  # (a refused tick is redone by the reference, which counts it)
        countdown[0] = K[G, _AD_TRUE_EVERY] - 1.0 if countdown[0] <= 0.0 else countdown[0] - 1.0
    return status


@kernel(_KERNEL, **_jit)
def adaptive_kernel(K, W, q, dq, q_d, dq_d, ddq_d):
    """Slotine-Li / Lee-Kwon-Park (:mod:`amgc.control.adaptive_baselines`): required
    motion, regressor wrenches with the current ``L_hat``, joint torques, the diagnostics on
    ``L_hat``, then the update of every ``L_hat_i`` (committed only if all succeed), unless
    the saturation gate holds it (#11: some ``|tau_i|`` above its limit ``K[g + i, _AD_LIM] >
    0``; :mod:`amgc.control.anti_windup`)."""
    n = q.shape[0]
    return _checked_tick(_adaptive_tick, 2 * n + 2, adaptive_work_size(n), K, W, q, dq, q_d, dq_d, ddq_d)


# ============================================================================= Python side
class FastStep:
    """The compiled step bound to one controller: ``kernel``, constants ``K``, workspace ``W``,
    the named views into them (``views``), and the controller's ``step_reference`` to run
    when the kernel refuses a tick.

    Built by the ``bind_*`` functions, which copy the controller's current arrays (public
    state, diagnostics, gains) into ``K`` and ``W`` and rebind the controller's attributes to
    the views, so both paths read and write the same memory. Derived state: controllers drop
    it when pickled and bind a new one when unpickled.
    """

    def __init__(self, kernel, K: np.ndarray, W: np.ndarray, views: dict, reference, scalars=None):
        from amgc.compiled.cache import ready

        self.kernel = ready(kernel)  # compiled on first use (once per environment)
        self.K = K
        self.W = W
        self.views = views
        self.tau = views["tau"]
        self.reference = reference
        self.scalars = scalars or {}  # controller attribute -> (row, col) of K

    def step(self, t, q, dq, q_d, dq_d, ddq_d):
        """One tick: the kernel on the inputs as they come (C-contiguous float64 (n,) arrays,
        the fast case), else converted, else the reference step (which raises the reference
        path's errors on bad input)."""
        try:
            status = self.kernel(self.K, self.W, q, dq, q_d, dq_d, ddq_d)
        except TypeError:
            status = self._converted(q, dq, q_d, dq_d, ddq_d)
        if status == OK:
            return self.tau
        return self.reference(t, q, dq, q_d, dq_d, ddq_d)

    def _converted(self, *inputs) -> int:
        if any(np.iscomplexobj(x) for x in inputs):  # the reference refuses them by name (#14)
            return -1
        try:
            arrays = [np.ascontiguousarray(x, dtype=np.float64) for x in inputs]
            return self.kernel(self.K, self.W, *arrays)
        except (TypeError, ValueError):
            return -1

    def sync(self, controller) -> None:
        """Copy the controller's scalar gains (``scalars``) into ``K``."""
        for name, (r, c) in self.scalars.items():
            self.K[r, c] = float(getattr(controller, name))


def _workspace(spec: list, size: int) -> tuple[np.ndarray, dict]:
    """A zeroed flat buffer of ``size`` floats and its views named by ``spec``
    (``[(name, shape), ...]`` in carving order)."""
    W = np.zeros(size)
    views, o = {}, 0
    for name, shape in spec:
        k = math.prod(shape)
        views[name] = W[o:o + k].reshape(shape)
        o += k
    if o != size:
        raise AssertionError(f"workspace layout: {o} floats carved, {size} expected")
    return W, views


def _constants(robot, extra_rows: int) -> np.ndarray:
    """``K``: the robot's packed constants (rows ``0..n``) and ``extra_rows`` zero rows."""
    C = pack_constants(robot)
    K = np.zeros((C.shape[0] + extra_rows, NCOL))
    K[:C.shape[0]] = C
    return K


def _view(K: np.ndarray, rows, cols, shape) -> np.ndarray:
    """``K[rows, cols]`` reshaped to ``shape``, guaranteed a view of ``K``."""
    v = K[rows, cols].reshape(shape)
    if not np.shares_memory(v, K):
        raise AssertionError("gain layout: reshape copied")
    return v


def _adopt(ctrl, views: dict, attrs: dict, diag: tuple) -> None:
    """Copy ``ctrl``'s current arrays into the views and bind the views in their place:
    ``attrs`` maps attribute -> view name; ``diag`` names diagnostics (bound if present)."""
    for attr, name in attrs.items():
        views[name][...] = getattr(ctrl, attr)
        setattr(ctrl, attr, views[name])
    for name in diag:
        if name in ctrl._diag:
            views[name][...] = ctrl._diag[name]
            ctrl._diag[name] = views[name]


def _bind_gain(ctrl, attr: str, view: np.ndarray) -> None:
    view[...] = getattr(ctrl, attr)
    setattr(ctrl, attr, view)


def _work_size(helper, n: int) -> int:
    """A kernel's work size by its compiled helper's Python function: calling the helper's
    dispatcher from Python would compile a Python-callable version of it in every process
    (~0.2 s each, not cached), e.g. in each of ``amgc reproduce``'s workers."""
    return int(getattr(helper, "py_func", helper)(n))


def bind_ctc(ctrl) -> FastStep:
    """The compiled step of a :class:`~amgc.control.computed_torque.ComputedTorque`."""
    n = ctrl.robot.dof
    g = n + 1
    K = _constants(ctrl.robot, n)
    _bind_gain(ctrl, "kp", K[g:g + n, _CTC_KP])
    _bind_gain(ctrl, "kd", K[g:g + n, _CTC_KD])
    W, views = _workspace(ctc_workspace(n), _work_size(ctc_work_size, n))
    _adopt(ctrl, views, {"tau": "tau", "_ddq_cmd": "ddq_cmd"}, ("joint_error",))
    return FastStep(ctc_kernel, K, W, views, ctrl.step_reference)


def bind_vdc(ctrl) -> FastStep:
    """The compiled step of a :class:`~amgc.control.vdc.VirtualDecompositionController`."""
    robot = ctrl.robot
    n = robot.dof
    g = n + 1
    K = _constants(robot, n + 1)
    _bind_gain(ctrl, "lam", K[g:g + n, _VDC_LAM])
    _bind_gain(ctrl, "k_a", K[g:g + n, _VDC_KA])
    _bind_gain(ctrl, "Kv", _view(K, slice(g, g + n), slice(_VDC_KV, _VDC_KV + 36), (n, 6, 6)))
    for i, M in enumerate(robot.spatial_inertias):  # [Zhu]'s constants, as vdc.zhu_coriolis forms them
        m = M[3, 3]
        c_hat = M[:3, 3:] / m if m > 0.0 else np.zeros((3, 3))
        I_c = M[:3, :3] + m * (c_hat @ c_hat)
        K[g + i, _VDC_MASS] = m
        K[g + i, _VDC_COM:_VDC_COM + 3] = (c_hat[2, 1], c_hat[0, 2], c_hat[1, 0])
        K[g + i, _VDC_IC:_VDC_IC + 9] = I_c.ravel()
    K[2 * n + 1, _VDC_LIE] = 1.0 if ctrl.coriolis == "lie" else 0.0
    W, views = _workspace(vdc_workspace(n), _work_size(vdc_work_size, n))
    _adopt(ctrl, views, {a: a for a in ("tau", "dq_r", "ddq_r", "V_r", "A_r", "F_r")},
           ("joint_error_norm", "twist_error_norm", "required_velocity_error"))
    return FastStep(vdc_kernel, K, W, views, ctrl.step_reference)


def bind_gic(ctrl) -> FastStep:
    """The compiled step of a :class:`~amgc.control.gic.GeometricImpedanceController`."""
    n = ctrl.robot.dof
    G = n + 1
    K = _constants(ctrl.robot, 1)
    _bind_gain(ctrl, "K_p", _view(K, G, slice(_GIC_KP, _GIC_KP + 9), (3, 3)))
    _bind_gain(ctrl, "K_R", _view(K, G, slice(_GIC_KR, _GIC_KR + 9), (3, 3)))
    _bind_gain(ctrl, "K_d", _view(K, G, slice(_GIC_KD, _GIC_KD + 36), (6, 6)))
    _bind_gain(ctrl, "_posture_gain", K[G, _GIC_KN:_GIC_KN + 1])  # k_n, or 0 (ctrl's posture_gain)
    W, views = _workspace(gic_workspace(n), _work_size(gic_work_size, n))
    _adopt(ctrl, views, {"tau": "tau"}, ("position_error", "rotation_error", "twist_error_norm"))
    return FastStep(gic_kernel, K, W, views, ctrl.step_reference)


def bind_adaptive(ctrl, natural: bool) -> FastStep:
    """The compiled step of a Slotine-Li (``natural=False``) or Lee-Kwon-Park
    (``natural=True``) controller of :mod:`amgc.control.adaptive_baselines`. ``gamma``,
    ``sigma`` and ``dt`` live in ``K`` too (``FastStep.sync`` after they change)."""
    n = ctrl.robot.dof
    g, G = n + 1, 2 * n + 1
    K = _constants(ctrl.robot, n + 1)
    _bind_gain(ctrl, "Lambda", K[g:g + n, _AD_LAM])
    _bind_gain(ctrl, "L0", _view(K, slice(g, g + n), slice(_AD_L0, _AD_L0 + 16), (n, 4, 4)))
    if ctrl.L_true is not None:
        _bind_gain(ctrl, "L_true", _view(K, slice(g, g + n), slice(_AD_LTRUE, _AD_LTRUE + 16), (n, 4, 4)))
        K[G, _AD_HAS_TRUE] = 1.0
    _bind_gain(ctrl, "Kv", _view(K, G, slice(_AD_KV, _AD_KV + 36), (6, 6)))
    K[G, _AD_NATURAL] = 1.0 if natural else 0.0
    W, views = _workspace(adaptive_workspace(n), _work_size(adaptive_work_size, n))
    _adopt(ctrl, views, {**{a: a for a in ("tau", "V_r", "A_r", "F", "L_hat")}, "_true_countdown": "true_countdown"},
           ("Lhat_min_eig", "Lhat_norm", "joint_error_norm", "bregman"))
    fast = FastStep(adaptive_kernel, K, W, views, ctrl.step_reference,
                    scalars={"gamma": (G, _AD_GAMMA), "sigma": (G, _AD_SIGMA), "dt": (G, _AD_DT),
                             "true_diagnostics_every": (G, _AD_TRUE_EVERY)})
    fast.sync(ctrl)
    set_adaptive_effort_limits(K, ctrl.kernel_effort_limits())
    return fast


def set_adaptive_effort_limits(K: np.ndarray, limits: np.ndarray) -> None:
    """The saturation gate's limits (n,) (0: no gate at a joint;
    :meth:`~amgc.control.anti_windup.SaturationGate.kernel_effort_limits`) into the adaptive
    kernel's constants ``K``."""
    n = limits.shape[0]
    K[n + 1:2 * n + 1, _AD_LIM] = limits
