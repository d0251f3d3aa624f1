"""Pseudo-inertia algebra of the compiled layer (paper §4; helpers: no signatures, inlined),
shared by AMGC (:mod:`amgc.compiled.mgc`) and the Lee-Kwon-Park / Slotine-Li baselines
(:mod:`amgc.compiled.benchmarks`). 4x4 matrices are ``(4, 4)`` C-contiguous arrays (views
of the kernels' buffers); ``S4`` is ``(4, 4, 4)`` scratch.

- :func:`inertia_from_pseudo`: ``M = f^{-1}(L)``'s parameters (``I_O = tr(Sigma) 1 - Sigma``,
  ``h``, ``m``; :func:`amgc.lie.pseudo_inertia.spatial_from_pseudo`), :func:`spatial_apply`
  (``M x``) and :func:`spatial_store` (the 6x6);
- :func:`adaptation_direction` (``Lcal``, :func:`amgc.control.amgc.adaptation_direction`; its ten
  entries :func:`lcal_entries`) and :func:`adaptation_rate` (``D = L Lcal L / gamma - sigma (L - L0)``,
  eq. ``M_adapt``; from the ten entries :func:`rate_from_entries`);
- :func:`spd_exp_step`: the affine-invariant exponential map ``Exp_L(dt D)``, the ONE
  algorithm of both adaptive laws on P(4);
- :func:`relative_eigvals` (of ``L_hat^{-1} L``), :func:`bregman_term`, :func:`bregman`
  (eqs. ``Bregman``, ``d_h lam``), :func:`relative_summary` (``d_h``, ``d_R``, ``lambda_max`` of
  the relative eigenvalues, one logarithm each).
"""

from __future__ import annotations

import math


from amgc.compiled.core import HELPER_NP, helper
from amgc.compiled.linalg import eigh4, mm4
from amgc.compiled.spatial import bracket, cross
from amgc.lie.pseudo_inertia import EXP_LIMIT, SERIES_CUTOFF

#: :func:`spd_exp_step` statuses.
EXP_OK, EXP_REFUSED, EXP_BEYOND_SERIES = 0, 1, 2

# x - log(1 + x) = sum_{k>=2} (-1)^k x^k / k, coefficients k = 13 .. 2 (Horner)
_BREGMAN_SERIES = tuple(((-1.0) ** k) / k for k in range(13, 1, -1))


@helper(**HELPER_NP)
def inertia_from_pseudo(L):
    """``(I00, I01, I02, I11, I12, I22, h0, h1, h2, m)`` of ``M = f^{-1}(L)`` for the
    (symmetrised) pseudo-inertia ``L`` (4, 4): ``I_O = tr(Sigma) 1 - Sigma``, ``h = L[:3, 3]``,
    ``m = L[3, 3]`` (:func:`amgc.lie.pseudo_inertia.spatial_from_pseudo`)."""
    s00, s11, s22 = L[0, 0], L[1, 1], L[2, 2]
    s01 = 0.5 * (L[0, 1] + L[1, 0])
    s02 = 0.5 * (L[0, 2] + L[2, 0])
    s12 = 0.5 * (L[1, 2] + L[2, 1])
    tr = s00 + s11 + s22
    return (tr - s00, -s01, -s02, tr - s11, -s12, tr - s22,
            0.5 * (L[0, 3] + L[3, 0]), 0.5 * (L[1, 3] + L[3, 1]), 0.5 * (L[2, 3] + L[3, 2]), L[3, 3])


@helper(**HELPER_NP)
def spatial_apply(L, x0, x1, x2, x3, x4, x5):
    """``f^{-1}(L) x = (I_O x_w + h x x_v, m x_v - h x x_w)`` without forming the 6x6."""
    i00, i01, i02, i11, i12, i22, h0, h1, h2, m = inertia_from_pseudo(L)
    a0, a1, a2 = cross(h0, h1, h2, x3, x4, x5)
    b0, b1, b2 = cross(h0, h1, h2, x0, x1, x2)
    return (i00 * x0 + i01 * x1 + i02 * x2 + a0, i01 * x0 + i11 * x1 + i12 * x2 + a1,
            i02 * x0 + i12 * x1 + i22 * x2 + a2, m * x3 - b0, m * x4 - b1, m * x5 - b2)


@helper(**HELPER_NP)
def spatial_store(L, out, o):
    """``out[o:o+36] = f^{-1}(L)`` (6x6 row-major): ``[[I_O, h^], [h^T, m 1]]``."""
    i00, i01, i02, i11, i12, i22, h0, h1, h2, m = inertia_from_pseudo(L)
    out[o], out[o + 1], out[o + 2] = i00, i01, i02
    out[o + 6], out[o + 7], out[o + 8] = i01, i11, i12
    out[o + 12], out[o + 13], out[o + 14] = i02, i12, i22
    # upper right hat(h), lower left hat(h)^T, lower right m 1
    out[o + 3], out[o + 4], out[o + 5] = 0.0, -h2, h1
    out[o + 9], out[o + 10], out[o + 11] = h2, 0.0, -h0
    out[o + 15], out[o + 16], out[o + 17] = -h1, h0, 0.0
    out[o + 18], out[o + 19], out[o + 20] = 0.0, h2, -h1
    out[o + 24], out[o + 25], out[o + 26] = -h2, 0.0, h0
    out[o + 30], out[o + 31], out[o + 32] = h1, -h0, 0.0
    for r in range(3):
        for c in range(3):
            out[o + 6 * (3 + r) + 3 + c] = m if r == c else 0.0


@helper(**HELPER_NP)
def _sym_hat_product(a0, a1, a2, a3, a4, a5, b0, b1, b2, b3, b4, b5):
    """The ten entries ``(00, 11, 22, 33, 01, 02, 03, 12, 13, 23)`` of ``sym(a_hat^T b_hat)`` for
    twists ``a = (w_a, v_a)``, ``b = (w_b, v_b)`` and ``x_hat = [[w^, v], [0, 0]]``: with
    ``w^T = -w^``, ``a_hat^T b_hat = [[(w_a . w_b) 1 - w_b w_a^T, -w_a x v_b],
    [-(w_b x v_a)^T, v_a . v_b]]``, so ``sym`` is ``(w_a . w_b) 1 - sym(w_b w_a^T)``,
    ``-(w_a x v_b + w_b x v_a) / 2`` in the last column and ``v_a . v_b`` in the corner."""
    d = a0 * b0 + a1 * b1 + a2 * b2
    c0, c1, c2 = cross(a0, a1, a2, b3, b4, b5)
    e0, e1, e2 = cross(b0, b1, b2, a3, a4, a5)
    return (d - a0 * b0, d - a1 * b1, d - a2 * b2, a3 * b3 + a4 * b4 + a5 * b5,
            -0.5 * (b0 * a1 + a0 * b1), -0.5 * (b0 * a2 + a0 * b2), -0.5 * (c0 + e0),
            -0.5 * (b1 * a2 + a1 * b2), -0.5 * (c1 + e1), -0.5 * (c2 + e2))


@helper(**HELPER_NP)
def lcal_entries(V, vo, V_r, ro, A, ao):
    """The ten entries ``(00, 11, 22, 33, 01, 02, 03, 12, 13, 23)`` of
    ``Lcal = sym(s^ ^T A^) - sym((ad_V s)^ ^T V_r^)``, ``s = V_r - V``, the symmetric matrix with
    ``tr(L Lcal) = s^T Y(V, V_r, A) phi(L)`` (:func:`amgc.control.amgc.adaptation_direction`),
    for the 6-vectors at ``V[vo:]``, ``V_r[ro:]``, ``A[ao:]`` (1-D buffers), on scalars
    (:func:`_sym_hat_product`)."""
    s0, s1, s2 = V_r[ro] - V[vo], V_r[ro + 1] - V[vo + 1], V_r[ro + 2] - V[vo + 2]
    s3, s4, s5 = V_r[ro + 3] - V[vo + 3], V_r[ro + 4] - V[vo + 4], V_r[ro + 5] - V[vo + 5]
    p = _sym_hat_product(s0, s1, s2, s3, s4, s5, A[ao], A[ao + 1], A[ao + 2], A[ao + 3], A[ao + 4], A[ao + 5])
    u0, u1, u2, u3, u4, u5 = bracket(V[vo], V[vo + 1], V[vo + 2], V[vo + 3], V[vo + 4], V[vo + 5],
                                     s0, s1, s2, s3, s4, s5)
    m = _sym_hat_product(u0, u1, u2, u3, u4, u5, V_r[ro], V_r[ro + 1], V_r[ro + 2], V_r[ro + 3], V_r[ro + 4],
                         V_r[ro + 5])
    return (p[0] - m[0], p[1] - m[1], p[2] - m[2], p[3] - m[3], p[4] - m[4], p[5] - m[5], p[6] - m[6],
            p[7] - m[7], p[8] - m[8], p[9] - m[9])


@helper(**HELPER_NP)
def adaptation_direction(V, vo, V_r, ro, A, ao, S4, out):
    """``out = Lcal`` (4, 4) of :func:`lcal_entries` (``S4``: unused, kept for the callers'
    scratch layout)."""
    c00, c11, c22, c33, c01, c02, c03, c12, c13, c23 = lcal_entries(V, vo, V_r, ro, A, ao)
    out[0, 0], out[1, 1], out[2, 2], out[3, 3] = c00, c11, c22, c33
    out[0, 1] = out[1, 0] = c01
    out[0, 2] = out[2, 0] = c02
    out[0, 3] = out[3, 0] = c03
    out[1, 2] = out[2, 1] = c12
    out[1, 3] = out[3, 1] = c13
    out[2, 3] = out[3, 2] = c23


@helper(**HELPER_NP)
def _times_sym(a0, a1, a2, a3, c):
    """The row ``a`` times the symmetric 4x4 given by its ten entries ``c`` (the order of
    :func:`lcal_entries`), each entry summed over ``k = 0 .. 3`` in order (as :func:`mm4`)."""
    c00, c11, c22, c33, c01, c02, c03, c12, c13, c23 = c
    return (a0 * c00 + a1 * c01 + a2 * c02 + a3 * c03, a0 * c01 + a1 * c11 + a2 * c12 + a3 * c13,
            a0 * c02 + a1 * c12 + a2 * c22 + a3 * c23, a0 * c03 + a1 * c13 + a2 * c23 + a3 * c33)


@helper(**HELPER_NP)
def _rate_row(t0, t1, t2, t3, L, r, L0, g, sigma, D):
    """Row ``r`` of :func:`rate_from_entries`' ``D`` from row ``r`` ``t`` of ``L Lcal``: its upper
    part, mirrored."""
    for c in range(r, 4):
        v = (t0 * L[0, c] + t1 * L[1, c] + t2 * L[2, c] + t3 * L[3, c]) * g - sigma * (L[r, c] - L0[r, c])
        D[r, c] = v
        D[c, r] = v


@helper(**HELPER_NP)
def rate_from_entries(L, lc, L0, gamma, sigma, D):
    """``D = L Lcal L / gamma - sigma (L - L0)`` (4, 4), the rate of eq. ``M_adapt``, for symmetric
    ``L``, ``L0`` and ``Lcal`` given by its ten entries ``lc`` (:func:`lcal_entries`): symmetric, so
    its upper triangle is computed and mirrored; ``L Lcal`` on scalars (no store and reload of a
    scratch matrix the compiler must assume aliases ``L``)."""
    g = 1.0 / gamma
    t00, t01, t02, t03 = _times_sym(L[0, 0], L[0, 1], L[0, 2], L[0, 3], lc)
    t10, t11, t12, t13 = _times_sym(L[1, 0], L[1, 1], L[1, 2], L[1, 3], lc)
    t20, t21, t22, t23 = _times_sym(L[2, 0], L[2, 1], L[2, 2], L[2, 3], lc)
    t30, t31, t32, t33 = _times_sym(L[3, 0], L[3, 1], L[3, 2], L[3, 3], lc)
    _rate_row(t00, t01, t02, t03, L, 0, L0, g, sigma, D)
    _rate_row(t10, t11, t12, t13, L, 1, L0, g, sigma, D)
    _rate_row(t20, t21, t22, t23, L, 2, L0, g, sigma, D)
    _rate_row(t30, t31, t32, t33, L, 3, L0, g, sigma, D)


@helper(**HELPER_NP)
def adaptation_rate(L, Lc, L0, gamma, sigma, T4, D):
    """:func:`rate_from_entries` for the symmetric ``Lcal`` as a 4x4 ``Lc`` (``T4``: unused, kept
    for the callers' scratch layout)."""
    rate_from_entries(L, (Lc[0, 0], Lc[1, 1], Lc[2, 2], Lc[3, 3], Lc[0, 1], Lc[0, 2], Lc[0, 3], Lc[1, 2],
                          Lc[1, 3], Lc[2, 3]), L0, gamma, sigma, D)


@helper(**HELPER_NP)
def congruence_sym(Git, A, T1, T2):
    """``T1 = Git^T sym(A) Git`` (= ``G^{-1} sym(A) G^{-T}`` for ``Git = G^{-T}``), exactly
    symmetric: ``sym(A)`` on scalars, then column by column ``m = sym(A) Git[:, c]`` and the
    upper triangle ``T1[r, c] = Git[:, r]^T m`` (``r <= c``), mirrored. (``T2``: unused, kept
    for the callers' scratch layout.)"""
    s00, s11, s22, s33 = A[0, 0], A[1, 1], A[2, 2], A[3, 3]
    s01, s02, s03 = 0.5 * (A[0, 1] + A[1, 0]), 0.5 * (A[0, 2] + A[2, 0]), 0.5 * (A[0, 3] + A[3, 0])
    s12, s13, s23 = 0.5 * (A[1, 2] + A[2, 1]), 0.5 * (A[1, 3] + A[3, 1]), 0.5 * (A[2, 3] + A[3, 2])
    for c in range(4):
        g0, g1, g2, g3 = Git[0, c], Git[1, c], Git[2, c], Git[3, c]
        m0 = s00 * g0 + s01 * g1 + s02 * g2 + s03 * g3
        m1 = s01 * g0 + s11 * g1 + s12 * g2 + s13 * g3
        m2 = s02 * g0 + s12 * g1 + s22 * g2 + s23 * g3
        m3 = s03 * g0 + s13 * g1 + s23 * g2 + s33 * g3
        for r in range(c + 1):
            v = Git[0, r] * m0 + Git[1, r] * m1 + Git[2, r] * m2 + Git[3, r] * m3
            T1[r, c] = v
            T1[c, r] = v


@helper(**HELPER_NP)
def congruence_upper_entries(Git, A):
    """The ten entries ``(00, 01, 02, 03, 11, 12, 13, 22, 23, 33)`` (upper triangle, row-major) of
    :func:`congruence_sym` for an upper-triangular ``Git`` (a Cholesky factor's ``G^{-T}``):
    ``Git^T sym(A) Git``, the zeros of ``Git`` below its diagonal skipped (50 multiply-adds instead
    of 104). With ``m = sym(A) Git``, entry ``(r, c) = sum_{j <= r} Git[j, r] m[j, c]`` for
    ``r <= c`` needs ``m[j, c]`` for ``j <= c`` only."""
    s00, s11, s22, s33 = A[0, 0], A[1, 1], A[2, 2], A[3, 3]
    s01, s02, s03 = 0.5 * (A[0, 1] + A[1, 0]), 0.5 * (A[0, 2] + A[2, 0]), 0.5 * (A[0, 3] + A[3, 0])
    s12, s13, s23 = 0.5 * (A[1, 2] + A[2, 1]), 0.5 * (A[1, 3] + A[3, 1]), 0.5 * (A[2, 3] + A[3, 2])
    a0 = Git[0, 0]
    b0, b1 = Git[0, 1], Git[1, 1]
    c0, c1, c2 = Git[0, 2], Git[1, 2], Git[2, 2]
    d0, d1, d2, d3 = Git[0, 3], Git[1, 3], Git[2, 3], Git[3, 3]
    m00 = s00 * a0
    m01, m11 = s00 * b0 + s01 * b1, s01 * b0 + s11 * b1
    m02 = s00 * c0 + s01 * c1 + s02 * c2
    m12 = s01 * c0 + s11 * c1 + s12 * c2
    m22 = s02 * c0 + s12 * c1 + s22 * c2
    m03 = s00 * d0 + s01 * d1 + s02 * d2 + s03 * d3
    m13 = s01 * d0 + s11 * d1 + s12 * d2 + s13 * d3
    m23 = s02 * d0 + s12 * d1 + s22 * d2 + s23 * d3
    m33 = s03 * d0 + s13 * d1 + s23 * d2 + s33 * d3
    return (a0 * m00, a0 * m01, a0 * m02, a0 * m03, b0 * m01 + b1 * m11, b0 * m02 + b1 * m12, b0 * m03 + b1 * m13,
            c0 * m02 + c1 * m12 + c2 * m22, c0 * m03 + c1 * m13 + c2 * m23,
            d0 * m03 + d1 * m13 + d2 * m23 + d3 * m33)


@helper(**HELPER_NP)
def congruence_upper(Git, A, T1):
    """``T1 = Git^T sym(A) Git`` for an upper-triangular ``Git``, exactly symmetric
    (:func:`congruence_upper_entries`, mirrored)."""
    t00, t01, t02, t03, t11, t12, t13, t22, t23, t33 = congruence_upper_entries(Git, A)
    T1[0, 0], T1[0, 1], T1[0, 2], T1[0, 3] = t00, t01, t02, t03
    T1[1, 0], T1[1, 1], T1[1, 2], T1[1, 3] = t01, t11, t12, t13
    T1[2, 0], T1[2, 1], T1[2, 2], T1[2, 3] = t02, t12, t22, t23
    T1[3, 0], T1[3, 1], T1[3, 2], T1[3, 3] = t03, t13, t23, t33


@helper(**HELPER_NP)
def _load16(T):
    """The 16 entries of the 4x4 ``T``, row-major."""
    return (T[0, 0], T[0, 1], T[0, 2], T[0, 3], T[1, 0], T[1, 1], T[1, 2], T[1, 3],
            T[2, 0], T[2, 1], T[2, 2], T[2, 3], T[3, 0], T[3, 1], T[3, 2], T[3, 3])


@helper(**HELPER_NP)
def _row_times_sym(g0, g1, g2, g3, e00, e01, e02, e03, e11, e12, e13, e22, e23, e33):
    """The row ``g`` times the symmetric ``E`` (ten entries), each entry summed over ``k`` in order."""
    return (g0 * e00 + g1 * e01 + g2 * e02 + g3 * e03, g0 * e01 + g1 * e11 + g2 * e12 + g3 * e13,
            g0 * e02 + g1 * e12 + g2 * e22 + g3 * e23, g0 * e03 + g1 * e13 + g2 * e23 + g3 * e33)


@helper(**HELPER_NP)
def _factor_times_sym(G, lower, e00, e01, e02, e03, e11, e12, e13, e22, e23, e33):
    """``C = G E`` (16 entries, row-major) for the symmetric ``E`` (ten entries); for a lower-triangular
    ``G`` (``lower``: its entries above the diagonal are zeros) those zeros skipped (the same numbers:
    the skipped terms are exact zeros)."""
    if lower:
        g00 = G[0, 0]
        g10, g11 = G[1, 0], G[1, 1]
        g20, g21, g22 = G[2, 0], G[2, 1], G[2, 2]
        g30, g31, g32, g33 = G[3, 0], G[3, 1], G[3, 2], G[3, 3]
        return (g00 * e00, g00 * e01, g00 * e02, g00 * e03,
                g10 * e00 + g11 * e01, g10 * e01 + g11 * e11, g10 * e02 + g11 * e12, g10 * e03 + g11 * e13,
                g20 * e00 + g21 * e01 + g22 * e02, g20 * e01 + g21 * e11 + g22 * e12,
                g20 * e02 + g21 * e12 + g22 * e22, g20 * e03 + g21 * e13 + g22 * e23,
                g30 * e00 + g31 * e01 + g32 * e02 + g33 * e03, g30 * e01 + g31 * e11 + g32 * e12 + g33 * e13,
                g30 * e02 + g31 * e12 + g32 * e22 + g33 * e23, g30 * e03 + g31 * e13 + g32 * e23 + g33 * e33)
    c00, c01, c02, c03 = _row_times_sym(G[0, 0], G[0, 1], G[0, 2], G[0, 3], e00, e01, e02, e03, e11, e12, e13,
                                        e22, e23, e33)
    c10, c11, c12, c13 = _row_times_sym(G[1, 0], G[1, 1], G[1, 2], G[1, 3], e00, e01, e02, e03, e11, e12, e13,
                                        e22, e23, e33)
    c20, c21, c22, c23 = _row_times_sym(G[2, 0], G[2, 1], G[2, 2], G[2, 3], e00, e01, e02, e03, e11, e12, e13,
                                        e22, e23, e33)
    c30, c31, c32, c33 = _row_times_sym(G[3, 0], G[3, 1], G[3, 2], G[3, 3], e00, e01, e02, e03, e11, e12, e13,
                                        e22, e23, e33)
    return c00, c01, c02, c03, c10, c11, c12, c13, c20, c21, c22, c23, c30, c31, c32, c33


@helper(**HELPER_NP)
def _sym_times(p00, p01, p02, p03, p11, p12, p13, p22, p23, p33,
               x00, x01, x02, x03, x11, x12, x13, x22, x23, x33, f):
    """The upper triangle of ``f P X`` for symmetric, commuting ``P``, ``X`` (ten entries each,
    row-major upper triangle): row ``r`` of ``P`` times column ``c`` of ``X``, ``r <= c``."""
    return ((p00 * x00 + p01 * x01 + p02 * x02 + p03 * x03) * f,
            (p00 * x01 + p01 * x11 + p02 * x12 + p03 * x13) * f,
            (p00 * x02 + p01 * x12 + p02 * x22 + p03 * x23) * f,
            (p00 * x03 + p01 * x13 + p02 * x23 + p03 * x33) * f,
            (p01 * x01 + p11 * x11 + p12 * x12 + p13 * x13) * f,
            (p01 * x02 + p11 * x12 + p12 * x22 + p13 * x23) * f,
            (p01 * x03 + p11 * x13 + p12 * x23 + p13 * x33) * f,
            (p02 * x02 + p12 * x12 + p22 * x22 + p23 * x23) * f,
            (p02 * x03 + p12 * x13 + p22 * x23 + p23 * x33) * f,
            (p03 * x03 + p13 * x13 + p23 * x23 + p33 * x33) * f)


@helper(**HELPER_NP)
def spd_exp_step(G, Git, D, dt, series_max, eigen_route, S4, mu, out):
    """``out = Exp_L(dt D) = G expm(X) G^T``, ``X = sym(dt G^{-1} sym(D) G^{-T})``, for any
    factor ``L = G G^T`` given with ``Git = G^{-T}`` (AMGC: the Cholesky factor; Lee-Kwon-Park:
    ``G = L^{1/2}``, ``Git = L^{-1/2}``): the affine-invariant exponential map of
    :func:`amgc.lie.pseudo_inertia.spd_exp_step` (the same matrix for every factor, since two
    factors differ by an orthogonal matrix on the right), as the Gram matrix
    ``out = sym(C C^T)``, ``C = G expm(X / 2)``.

    ``|X|_F <= series_max``: ``expm(X / 2)`` by its Taylor series to full precision (terms
    below 1e-17). Otherwise, when ``eigen_route``, the reference's steps: ``mu, V`` of ``X`` by
    :func:`~amgc.compiled.linalg.eigh4`, :data:`EXP_REFUSED` (``out`` untouched) where the
    reference raises (``|mu| > EXP_LIMIT``), ``C = G V exp(mu / 2)``; without it
    :data:`EXP_BEYOND_SERIES` (``out`` untouched: the caller hands the step to the reference).
    :data:`EXP_REFUSED` also for a non-finite result. The series and the Gram matrix on scalars
    (registers; the scratch ``S4`` and the factors may share a buffer, which would make every
    store reload them)."""
    T1, T2, E = S4[0], S4[1], S4[2]
    # exactly symmetric, so sym(dt T2) = dt T2; a Cholesky factor's Git (AMGC) is upper triangular:
    # its zeros skipped (the same numbers: the skipped terms are exact zeros), on scalars; and so are
    # those of a lower-triangular G in C = G E
    triangular = Git[1, 0] == 0.0 and Git[2, 0] == 0.0 and Git[2, 1] == 0.0 and Git[3, 0] == 0.0 \
        and Git[3, 1] == 0.0 and Git[3, 2] == 0.0
    lower = G[0, 1] == 0.0 and G[0, 2] == 0.0 and G[0, 3] == 0.0 and G[1, 2] == 0.0 and G[1, 3] == 0.0 \
        and G[2, 3] == 0.0
    if triangular:
        t00, t01, t02, t03, t11, t12, t13, t22, t23, t33 = congruence_upper_entries(Git, D)
    else:
        congruence_sym(Git, D, T2, T1)
        t00, t01, t02, t03, t11, t12, t13, t22, t23, t33 = (T2[0, 0], T2[0, 1], T2[0, 2], T2[0, 3], T2[1, 1],
                                                            T2[1, 2], T2[1, 3], T2[2, 2], T2[2, 3], T2[3, 3])
    # X's ten distinct entries, |X|_F^2 and |X|_1 (max column sum) on scalars
    x00, x01, x02, x03 = dt * t00, dt * t01, dt * t02, dt * t03
    x11, x12, x13 = dt * t11, dt * t12, dt * t13
    x22, x23, x33 = dt * t22, dt * t23, dt * t33
    x2 = (x00 * x00 + x11 * x11 + x22 * x22 + x33 * x33
          + 2.0 * (x01 * x01 + x02 * x02 + x03 * x03 + x12 * x12 + x13 * x13 + x23 * x23))
    y1 = max(max(abs(x00) + abs(x01) + abs(x02) + abs(x03), abs(x01) + abs(x11) + abs(x12) + abs(x13)),
             max(abs(x02) + abs(x12) + abs(x22) + abs(x23), abs(x03) + abs(x13) + abs(x23) + abs(x33)))
    status = EXP_OK
    if x2 <= series_max * series_max:
        # E = expm(X/2) = sum_k (X/2)^k / k!, P the current term, on the ten entries of each (every
        # term is a polynomial in the symmetric X: symmetric, and P X = X P, :func:`_sym_times`). The
        # series stops once the next term's bound |P|_max |X/2|_1 / k is below 1e-17 (it and the rest
        # are not added).
        p00, p01, p02, p03 = 0.5 * x00, 0.5 * x01, 0.5 * x02, 0.5 * x03
        p11, p12, p13 = 0.5 * x11, 0.5 * x12, 0.5 * x13
        p22, p23, p33 = 0.5 * x22, 0.5 * x23, 0.5 * x33
        e00, e01, e02, e03 = 1.0 + p00, p01, p02, p03
        e11, e12, e13 = 1.0 + p11, p12, p13
        e22, e23, e33 = 1.0 + p22, p23, 1.0 + p33
        big = max(max(max(abs(p00), abs(p01)), max(abs(p02), abs(p03))),
                  max(max(abs(p11), abs(p12)), max(abs(p13), abs(p22))))
        big = max(big, max(abs(p23), abs(p33)))
        h1 = 0.5 * y1
        for k in range(2, 40):
            if big * h1 <= 1e-17 * k:
                break
            p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = _sym_times(
                p00, p01, p02, p03, p11, p12, p13, p22, p23, p33,
                x00, x01, x02, x03, x11, x12, x13, x22, x23, x33, 0.5 / k)
            e00, e01, e02, e03 = e00 + p00, e01 + p01, e02 + p02, e03 + p03
            e11, e12, e13 = e11 + p11, e12 + p12, e13 + p13
            e22, e23, e33 = e22 + p22, e23 + p23, e33 + p33
            big = max(max(max(abs(p00), abs(p01)), max(abs(p02), abs(p03))),
                      max(max(abs(p11), abs(p12)), max(abs(p13), abs(p22))))
            big = max(big, max(abs(p23), abs(p33)))
        # C = G E (on scalars)
        C = _factor_times_sym(G, lower, e00, e01, e02, e03, e11, e12, e13, e22, e23, e33)
    elif not eigen_route:
        status = EXP_BEYOND_SERIES
        C = _load16(T2)  # (not used)
    else:
        T1[0, 0], T1[0, 1], T1[0, 2], T1[0, 3] = x00, x01, x02, x03
        T1[1, 0], T1[1, 1], T1[1, 2], T1[1, 3] = x01, x11, x12, x13
        T1[2, 0], T1[2, 1], T1[2, 2], T1[2, 3] = x02, x12, x22, x23
        T1[3, 0], T1[3, 1], T1[3, 2], T1[3, 3] = x03, x13, x23, x33
        eigh4(T1, mu, E, True)
        lo = min(min(mu[0], mu[1]), min(mu[2], mu[3]))
        hi = max(max(mu[0], mu[1]), max(mu[2], mu[3]))
        if lo < -EXP_LIMIT or hi > EXP_LIMIT:
            status = EXP_REFUSED
        else:
            mm4(G, E, T2)
            for c in range(4):
                e = math.exp(0.5 * mu[c])
                for r in range(4):
                    T2[r, c] *= e
        C = _load16(T2)
    if status == EXP_OK:
        # out = C C^T, exactly symmetric (the upper triangle, mirrored); one exit
        c00, c01, c02, c03, c10, c11, c12, c13, c20, c21, c22, c23, c30, c31, c32, c33 = C
        o00 = c00 * c00 + c01 * c01 + c02 * c02 + c03 * c03
        o01 = c00 * c10 + c01 * c11 + c02 * c12 + c03 * c13
        o02 = c00 * c20 + c01 * c21 + c02 * c22 + c03 * c23
        o03 = c00 * c30 + c01 * c31 + c02 * c32 + c03 * c33
        o11 = c10 * c10 + c11 * c11 + c12 * c12 + c13 * c13
        o12 = c10 * c20 + c11 * c21 + c12 * c22 + c13 * c23
        o13 = c10 * c30 + c11 * c31 + c12 * c32 + c13 * c33
        o22 = c20 * c20 + c21 * c21 + c22 * c22 + c23 * c23
        o23 = c20 * c30 + c21 * c31 + c22 * c32 + c23 * c33
        o33 = c30 * c30 + c31 * c31 + c32 * c32 + c33 * c33
        if (math.isfinite(o00) and math.isfinite(o01) and math.isfinite(o02) and math.isfinite(o03)
                and math.isfinite(o11) and math.isfinite(o12) and math.isfinite(o13) and math.isfinite(o22)
                and math.isfinite(o23) and math.isfinite(o33)):
            out[0, 0], out[0, 1], out[0, 2], out[0, 3] = o00, o01, o02, o03
            out[1, 0], out[1, 1], out[1, 2], out[1, 3] = o01, o11, o12, o13
            out[2, 0], out[2, 1], out[2, 2], out[2, 3] = o02, o12, o22, o23
            out[3, 0], out[3, 1], out[3, 2], out[3, 3] = o03, o13, o23, o33
        else:
            status = EXP_REFUSED
    return status


@helper(**HELPER_NP)
def relative_eigvals(Lt, Git, S4, lam):
    """``lam`` (4,): the eigenvalues (unsorted) of ``L_hat^{-1} L`` for ``L = Lt`` and
    ``L_hat = G G^T``, ``Git = G^{-T}``: those of the symmetric ``G^{-1} sym(Lt) G^{-T}``."""
    T1, T2, U = S4[0], S4[1], S4[2]
    congruence_sym(Git, Lt, T1, T2)
    for r in range(4):
        for c in range(4):
            T2[r, c] = 0.5 * (T1[r, c] + T1[c, r])
    eigh4(T2, lam, U, False)


@helper(**HELPER_NP)
def bregman_term(lam):
    """``lambda - 1 - log(lambda)``, with the series of
    :func:`amgc.lie.pseudo_inertia.bregman_eigenvalues` for ``|lambda - 1| < SERIES_CUTOFF``."""
    x = lam - 1.0
    if abs(x) < SERIES_CUTOFF:
        acc = 0.0
        for ck in _BREGMAN_SERIES:
            acc = acc * x + ck
        return acc * x * x
    return x - math.log1p(x)


@helper(**HELPER_NP)
def same4(A, B):
    """Whether the 4x4 ``A`` and ``B`` are equal entry by entry."""
    for r in range(4):
        for c in range(4):
            if A[r, c] != B[r, c]:
                return False
    return True


@helper(**HELPER_NP)
def bregman_eigvals(gamma, lam):
    """``gamma sum_j (lambda_j - 1 - log lambda_j)`` for the relative eigenvalues ``lam`` (4,)
    (eq. ``d_h lam``)."""
    return gamma * (bregman_term(lam[0]) + bregman_term(lam[1]) + bregman_term(lam[2])
                    + bregman_term(lam[3]))


@helper(**HELPER_NP)
def _log_and_term(lam):
    """``(log lambda, lambda - 1 - log lambda)`` with one logarithm: ``log1p(lambda - 1)`` for
    ``lambda >= 1/2`` (``lambda - 1`` is exact on ``[1/2, 2]`` and accurate to its relative rounding
    above), ``log(lambda)`` below; the term by :func:`bregman_term`'s series near 1."""
    x = lam - 1.0
    g = math.log1p(x) if x >= -0.5 else math.log(lam)
    if abs(x) < SERIES_CUTOFF:
        acc = 0.0
        for ck in _BREGMAN_SERIES:
            acc = acc * x + ck
        return g, acc * x * x
    return g, x - g


@helper(**HELPER_NP)
def relative_summary(gamma, lam):
    """``(d_h, d_R, lambda_max)`` of the relative eigenvalues ``lam`` (4,) of ``L_hat^{-1} L``:
    :func:`bregman_eigvals` (eq. ``d_h lam``), ``sqrt(sum_j log^2 lambda_j)`` (eq. ``d_R lam``) and
    the largest (eq. ``eq:lambda_max_final``), with four logarithms instead of eight."""
    g0, b0 = _log_and_term(lam[0])
    g1, b1 = _log_and_term(lam[1])
    g2, b2 = _log_and_term(lam[2])
    g3, b3 = _log_and_term(lam[3])
    return (gamma * (b0 + b1 + b2 + b3), math.sqrt(g0 * g0 + g1 * g1 + g2 * g2 + g3 * g3),
            max(max(lam[0], lam[1]), max(lam[2], lam[3])))


@helper(**HELPER_NP)
def bregman(Lt, Lh, Git, gamma, S4, lam):
    """Log-det Bregman divergence ``gamma sum_j (lambda_j - 1 - log lambda_j)`` over the
    eigenvalues of ``Lh^{-1} Lt`` (:func:`relative_eigvals`, left in ``lam``), exactly 0.0 for
    identical inputs (:func:`amgc.lie.pseudo_inertia.bregman_logdet`; ``lam`` then not
    computed)."""
    if same4(Lt, Lh):
        return 0.0
    relative_eigvals(Lt, Git, S4, lam)
    return bregman_eigvals(gamma, lam)
