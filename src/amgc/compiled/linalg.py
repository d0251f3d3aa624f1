"""Small linear algebra of the compiled layer (helpers: no signatures, inlined).

- :func:`cholesky` (``H = L L^T``) and :func:`cholesky_solve` (``L L^T x = b`` in place): the one
  Cholesky of the package (forward dynamics ``M(q) ddq = tau - h``, the Lee-Kwon-Park metric);
- :func:`lower_inverse_T`; :func:`cholesky4` (both for a 4x4, on scalars);
- symmetric 4x4 matrices (pseudo-inertias, paper §4): :func:`eigh4` (cyclic Jacobi, high
  relative accuracy), :func:`shifted_pd4`
  (eigenvalue bounds by Cholesky), :func:`extremal_eig4` (an extreme eigenvalue from a warm
  eigenvector: Rayleigh-quotient iteration and an ``L D L^T`` certificate, :func:`pd_shifted4`;
  :func:`seed_extremal` takes the vector from :func:`eigh4`), :func:`rayleigh4`, :func:`mm4`,
  :func:`mm4_tn`, :func:`spectral4` (``L^{1/2}``, ``L^{-1/2}``).
"""

from __future__ import annotations

import math


from amgc.compiled.core import HELPER_NP, helper

#: Jacobi iterations: a rotation is skipped when the off-diagonal entry (or the column inner
#: product) is below ``JACOBI_TOL`` times the geometric mean of the diagonal entries (column
#: norms), the criterion that keeps Jacobi's high relative accuracy; sweeps are capped.
JACOBI_TOL = 2.220446049250313e-16
JACOBI_SWEEPS = 60
_JACOBI_TOL2 = JACOBI_TOL * JACOBI_TOL


@helper(**HELPER_NP)
def jacobi_rotation(theta):
    """``(t, c, s)`` of the Jacobi rotation for ``theta = (a_qq - a_pp) / (2 a_pq)`` (Golub &
    Van Loan's smaller angle: ``t = sgn(theta) / (|theta| + sqrt(theta^2 + 1))``, ``1 / (2 theta)``
    beyond 1e150 where ``theta^2`` would overflow), ``c = 1 / sqrt(t^2 + 1)``, ``s = t c``."""
    if abs(theta) > 1e150:
        t = 0.5 / theta
    else:
        t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
    c = 1.0 / math.sqrt(t * t + 1.0)
    return t, c, t * c


@helper(**HELPER_NP)
def cholesky(H, L):
    """``H = L L^T`` (``L`` lower triangular, zeros above); ``False`` when ``H`` is not
    numerically positive definite (``np.linalg.cholesky`` would raise). (numpy's error model, as
    :func:`cholesky_solve`: every divisor is a checked positive pivot, and no exception path keeps
    numba from pruning the reference counts of its callers' arrays.)"""
    n = H.shape[0]
    for j in range(n):
        s = H[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = H[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
            L[j, i] = 0.0
    return True


@helper(**HELPER_NP)
def cholesky_solve(L, x):
    """Solve ``L L^T x = b`` in place (``x`` holds ``b`` on entry) for the factor of :func:`cholesky`.
    (One array for both: a separate ``b`` would be released after the forward substitution, in
    the middle of its callers' passes, where numba can no longer prune their reference counts.)"""
    n = L.shape[0]
    for i in range(n):
        s = x[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@helper(**HELPER_NP)
def factor4_entries(H):
    """The Cholesky factor of a 4x4 ``H`` (lower triangle read) on scalars, in :func:`cholesky`'s
    order of operations: ``(ok, l00, l10, l11, l20, l21, l22, l30, l31, l32, l33)``; ``ok`` is
    ``False`` when ``H`` is not numerically positive definite (the entries are then not a factor).
    Returns no array, so ``_nrt=False`` kernels may reach it."""
    ok = False
    l00 = l10 = l11 = l20 = l21 = l22 = l30 = l31 = l32 = l33 = 0.0
    s = H[0, 0]
    if s > 0.0:
        l00 = math.sqrt(s)
        l10, l20, l30 = H[1, 0] / l00, H[2, 0] / l00, H[3, 0] / l00
        s = H[1, 1] - l10 * l10
        if s > 0.0:
            l11 = math.sqrt(s)
            l21 = (H[2, 1] - l20 * l10) / l11
            l31 = (H[3, 1] - l30 * l10) / l11
            s = H[2, 2] - l20 * l20 - l21 * l21
            if s > 0.0:
                l22 = math.sqrt(s)
                l32 = (H[3, 2] - l30 * l20 - l31 * l21) / l22
                s = H[3, 3] - l30 * l30 - l31 * l31 - l32 * l32
                if s > 0.0:
                    ok = True
                    l33 = math.sqrt(s)
    return ok, l00, l10, l11, l20, l21, l22, l30, l31, l32, l33


@helper(**HELPER_NP)
def cholesky4(H, L, Lit):
    """:func:`cholesky` and :func:`lower_inverse_T` of a 4x4 ``H`` (lower triangle read) on
    scalars, in the same order of operations: ``H = L L^T``, ``Lit = L^{-T}``; ``False`` (and
    ``L``, ``Lit`` untouched) when ``H`` is not numerically positive definite."""
    ok, l00, l10, l11, l20, l21, l22, l30, l31, l32, l33 = factor4_entries(H)
    if ok:
        _store_factor4(L, Lit, l00, l10, l11, l20, l21, l22, l30, l31, l32, l33)
    return ok  # one exit (numba then pairs the reference counts of the arrays)


@helper(**HELPER_NP)
def _store_factor4(L, Lit, l00, l10, l11, l20, l21, l22, l30, l31, l32, l33):
    """:func:`cholesky4`'s outputs: ``L`` and ``Lit = L^{-T}`` from the factor's ten entries."""
    L[0, 0], L[0, 1], L[0, 2], L[0, 3] = l00, 0.0, 0.0, 0.0
    L[1, 0], L[1, 1], L[1, 2], L[1, 3] = l10, l11, 0.0, 0.0
    L[2, 0], L[2, 1], L[2, 2], L[2, 3] = l20, l21, l22, 0.0
    L[3, 0], L[3, 1], L[3, 2], L[3, 3] = l30, l31, l32, l33
    # Lit[j, i] = (L^{-1})[i, j] = -(sum_{k=j}^{i-1} L[i, k] Lit[j, k]) / L[i, i]
    m00, m11, m22, m33 = 1.0 / l00, 1.0 / l11, 1.0 / l22, 1.0 / l33
    m10 = -(l10 * m00) / l11
    m20 = -(l20 * m00 + l21 * m10) / l22
    m30 = -(l30 * m00 + l31 * m10 + l32 * m20) / l33
    m21 = -(l21 * m11) / l22
    m31 = -(l31 * m11 + l32 * m21) / l33
    m32 = -(l32 * m22) / l33
    Lit[0, 0], Lit[0, 1], Lit[0, 2], Lit[0, 3] = m00, m10, m20, m30
    Lit[1, 0], Lit[1, 1], Lit[1, 2], Lit[1, 3] = 0.0, m11, m21, m31
    Lit[2, 0], Lit[2, 1], Lit[2, 2], Lit[2, 3] = 0.0, 0.0, m22, m32
    Lit[3, 0], Lit[3, 1], Lit[3, 2], Lit[3, 3] = 0.0, 0.0, 0.0, m33


@helper(**HELPER_NP)
def lower_inverse_T(L, Lit):
    """``Lit = L^{-T}`` (upper triangular) for a lower-triangular ``L`` by forward
    substitution on the columns of ``L^{-1}`` (``Lit[j, i] = (L^{-1})[i, j]``)."""
    n = L.shape[0]
    for j in range(n):
        for i in range(j):
            Lit[j, i] = 0.0
        Lit[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, n):
            s = 0.0
            for k in range(j, i):
                s += L[i, k] * Lit[j, k]
            Lit[j, i] = -s / L[i, i]


@helper(**HELPER_NP)
def jacobi_pair(app, aqq, apq, akp, akq, alp, alq):
    """One Jacobi rotation of a symmetric 4x4 matrix in the plane ``(p, q)``, on scalars:
    the diagonal pair ``a_pp, a_qq``, the entry ``a_pq`` and the entries ``a_kp, a_kq``,
    ``a_lp, a_lq`` of the two other rows ``k, l``. Returns them rotated (``a_pq = 0``) with
    ``(c, s, rotated)``; no rotation (``c, s = 1, 0``) when ``a_pq`` is below the relative
    threshold :data:`JACOBI_TOL` (it is then set to zero, as a converged entry)."""
    if apq == 0.0 or apq * apq <= _JACOBI_TOL2 * abs(app * aqq):  # |a_pq| <= tol sqrt(|a_pp a_qq|)
        return app, aqq, 0.0, akp, akq, alp, alq, 1.0, 0.0, False
    t, c, s = jacobi_rotation((aqq - app) / (2.0 * apq))
    return (app - t * apq, aqq + t * apq, 0.0, c * akp - s * akq, s * akp + c * akq,
            c * alp - s * alq, s * alp + c * alq, c, s, True)


@helper(**HELPER_NP)
def _rotate_columns(U, p, q, c, s):
    """``U[:, p], U[:, q] <- c U_p - s U_q, s U_p + c U_q`` (the accumulated eigenvectors)."""
    for k in range(4):
        ukp, ukq = U[k, p], U[k, q]
        U[k, p] = c * ukp - s * ukq
        U[k, q] = s * ukp + c * ukq


@helper(**HELPER_NP)
def _rotation(app, aqq, apq):
    """``(t, c, s, rotated)`` of the Jacobi rotation that zeroes ``a_pq`` of a symmetric
    matrix (the rotation of :func:`jacobi_pair`, ``t = tan``, ``c = cos``, ``s = sin`` of its
    angle), ``(0, 1, 0, False)`` below the relative threshold :data:`JACOBI_TOL`. With
    ``d = a_qq - a_pp``, ``b = 2 a_pq``, ``r = sqrt(d^2 + b^2)``, ``u = |d| + r``:
    ``t = sgn(d) b / u``, ``c = sqrt(u / (2 r))``, ``s = t c`` (Golub & Van Loan's smaller
    angle, three dependent square roots and divisions instead of five); where ``d^2 + b^2``
    would overflow or underflow, :func:`jacobi_rotation`."""
    if apq == 0.0 or apq * apq <= _JACOBI_TOL2 * abs(app * aqq):  # |a_pq| <= tol sqrt(|a_pp a_qq|)
        return 0.0, 1.0, 0.0, False
    d = aqq - app
    b = 2.0 * apq
    r = math.sqrt(d * d + b * b)
    if not (r > 1e-150 and r < 1e150):
        t, c, s = jacobi_rotation(d / b)
        return t, c, s, True
    u = abs(d) + r
    t = (b if d >= 0.0 else -b) / u
    c = math.sqrt(u / (2.0 * r))
    return t, c, t * c, True


@helper(**HELPER_NP)
def _planes(app, aqq, apq, arr, ass, ars, apr, aps, aqr, aqs):
    """One parallel Jacobi step on scalars: the rotations in the disjoint planes ``(p, q)``
    and ``(r, s)``, both computed from the current entries (they commute): the two diagonal
    pairs, the two zeroed entries and the 2x2 block ``a_pr, a_ps, a_qr, a_qs`` between the
    planes (``R_pq^T B R_rs``, columns rotated as in :func:`jacobi_pair`). Returns the rotated
    entries and ``(c, s, rotated)`` of each plane. (No array argument: a call that passes
    one costs a reference-count pair even when inlined.)"""
    t1, c1, s1, rot1 = _rotation(app, aqq, apq)
    t2, c2, s2, rot2 = _rotation(arr, ass, ars)
    app, aqq, apq, apr, aqr, aps, aqs = _rotate(t1, c1, s1, rot1, app, aqq, apq, apr, aqr, aps, aqs)
    arr, ass, ars, apr, aps, aqr, aqs = _rotate(t2, c2, s2, rot2, arr, ass, ars, apr, aps, aqr, aqs)
    return app, aqq, apq, arr, ass, ars, apr, aps, aqr, aqs, c1, s1, rot1, c2, s2, rot2


@helper(**HELPER_NP)
def _rotate(t, c, s, rotated, app, aqq, apq, x0, y0, x1, y1):
    """A plane's rotation applied (when ``rotated``): its diagonal pair, its zeroed entry and
    the two entry pairs ``(x_k, y_k) = (a_kp, a_kq)`` of the other plane's rows."""
    if not rotated:
        return app, aqq, 0.0, x0, y0, x1, y1
    return (app - t * apq, aqq + t * apq, 0.0, c * x0 - s * y0, s * x0 + c * y0, c * x1 - s * y1,
            s * x1 + c * y1)


@helper(**HELPER_NP)
def _two_planes(U, p, q, r, s, app, aqq, apq, arr, ass, ars, apr, aps, aqr, aqs):
    """:func:`_planes`, the rotations accumulated into ``U``'s columns; returns the rotated
    entries and whether either plane rotated."""
    app, aqq, apq, arr, ass, ars, apr, aps, aqr, aqs, c1, s1, rot1, c2, s2, rot2 = _planes(
        app, aqq, apq, arr, ass, ars, apr, aps, aqr, aqs)
    if rot1:
        _rotate_columns(U, p, q, c1, s1)
    if rot2:
        _rotate_columns(U, r, s, c2, s2)
    return app, aqq, apq, arr, ass, ars, apr, aps, aqr, aqs, rot1 or rot2


@helper(**HELPER_NP)
def eigh4(A, w, U, vectors):
    """Eigen-decomposition of the symmetric 4x4 ``A`` (read from its upper triangle, not
    modified) by cyclic Jacobi rotations: ``A = U diag(w) U^T``, eigenvalues ``w`` (4,)
    unsorted, eigenvectors the columns of ``U`` (accumulated only if ``vectors``). The ten
    distinct entries stay in registers; each sweep rotates the six planes in the parallel
    (round-robin) order ``{(0,1), (2,3)}, {(0,2), (1,3)}, {(0,3), (1,2)}``, two independent
    rotations at a time (:func:`_planes`), which halves the dependent chain of square
    roots and divisions that bounds the solver's speed. Backward stable like LAPACK's
    ``syevd`` (what ``np.linalg.eigh`` calls) and more accurate for small eigenvalues of graded
    matrices; the results differ from numpy's by rounding, except for the order and signs of
    the eigenvectors, which no caller depends on."""
    a00, a11, a22, a33 = A[0, 0], A[1, 1], A[2, 2], A[3, 3]
    a01, a02, a03, a12, a13, a23 = A[0, 1], A[0, 2], A[0, 3], A[1, 2], A[1, 3], A[2, 3]
    if vectors:
        for r in range(4):
            for c in range(4):
                U[r, c] = 1.0 if r == c else 0.0
        for _ in range(JACOBI_SWEEPS):
            # planes (p, q) and (r, s); the block between them: a_pr, a_ps, a_qr, a_qs
            a00, a11, a01, a22, a33, a23, a02, a03, a12, a13, r1 = _two_planes(
                U, 0, 1, 2, 3, a00, a11, a01, a22, a33, a23, a02, a03, a12, a13)
            a00, a22, a02, a11, a33, a13, a01, a03, a12, a23, r2 = _two_planes(
                U, 0, 2, 1, 3, a00, a22, a02, a11, a33, a13, a01, a03, a12, a23)
            a00, a33, a03, a11, a22, a12, a01, a02, a13, a23, r3 = _two_planes(
                U, 0, 3, 1, 2, a00, a33, a03, a11, a22, a12, a01, a02, a13, a23)
            if not (r1 or r2 or r3):
                break
    else:
        for _ in range(JACOBI_SWEEPS):
            a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, rotated = _sweep(
                a00, a11, a22, a33, a01, a02, a03, a12, a13, a23)
            if not rotated:
                break
    w[0], w[1], w[2], w[3] = a00, a11, a22, a33


@helper(**HELPER_NP)
def _sweep(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23):
    """One sweep of :func:`eigh4` (values only) on the ten entries; returns them and whether it
    rotated."""
    a00, a11, a01, a22, a33, a23, a02, a03, a12, a13, _, _, ra, _, _, rb = _planes(
        a00, a11, a01, a22, a33, a23, a02, a03, a12, a13)
    r1 = ra or rb
    a00, a22, a02, a11, a33, a13, a01, a03, a12, a23, _, _, ra, _, _, rb = _planes(
        a00, a22, a02, a11, a33, a13, a01, a03, a12, a23)
    r2 = ra or rb
    a00, a33, a03, a11, a22, a12, a01, a02, a13, a23, _, _, ra, _, _, rb = _planes(
        a00, a33, a03, a11, a22, a12, a01, a02, a13, a23)
    return a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, r1 or r2 or ra or rb


@helper(**HELPER_NP)
def shifted_pd4(A, a, b):
    """Whether ``a A + b I`` is numerically positive definite, for the symmetric 4x4 ``A``
    (upper triangle read): its Cholesky factorisation, on scalars, succeeds. A cheap
    certificate for eigenvalue bounds (``a = 1, b = -x``: ``lambda_min(A) > x``;
    ``a = -1, b = x``: ``lambda_max(A) < x``), up to a backward error of a few ``eps |A|``;
    ``False`` for NaN entries."""
    m = a * A[0, 0] + b
    if not m > 0.0:
        return False
    l00 = math.sqrt(m)
    l10, l20, l30 = a * A[0, 1] / l00, a * A[0, 2] / l00, a * A[0, 3] / l00
    m = a * A[1, 1] + b - l10 * l10
    if not m > 0.0:
        return False
    l11 = math.sqrt(m)
    l21, l31 = (a * A[1, 2] - l20 * l10) / l11, (a * A[1, 3] - l30 * l10) / l11
    m = a * A[2, 2] + b - l20 * l20 - l21 * l21
    if not m > 0.0:
        return False
    l32 = (a * A[2, 3] - l30 * l20 - l31 * l21) / math.sqrt(m)
    m = a * A[3, 3] + b - l30 * l30 - l31 * l31 - l32 * l32
    return m > 0.0


@helper(**HELPER_NP)
def mm4(A, B, out):
    """``out = A B`` (4x4)."""
    for r in range(4):
        a0, a1, a2, a3 = A[r, 0], A[r, 1], A[r, 2], A[r, 3]
        for c in range(4):
            out[r, c] = a0 * B[0, c] + a1 * B[1, c] + a2 * B[2, c] + a3 * B[3, c]


@helper(**HELPER_NP)
def mm4_tn(A, B, out):
    """``out = A^T B`` (4x4)."""
    for r in range(4):
        a0, a1, a2, a3 = A[0, r], A[1, r], A[2, r], A[3, r]
        for c in range(4):
            out[r, c] = a0 * B[0, c] + a1 * B[1, c] + a2 * B[2, c] + a3 * B[3, c]


@helper(**HELPER_NP)
def spectral4(U, w, inverse, out):
    """``out = U diag(r) U^T`` with ``r = sqrt(w)`` (``L^{1/2}``) or, if ``inverse``,
    ``U diag(1/r) U^T`` (``L^{-1/2}``), as :func:`amgc.lie.pseudo_inertia.spd_exp_step` forms
    ``(U * r) @ U.T`` and ``(U / r) @ U.T``."""
    r0, r1, r2, r3 = math.sqrt(w[0]), math.sqrt(w[1]), math.sqrt(w[2]), math.sqrt(w[3])
    for r in range(4):
        if inverse:
            a0, a1, a2, a3 = U[r, 0] / r0, U[r, 1] / r1, U[r, 2] / r2, U[r, 3] / r3
        else:
            a0, a1, a2, a3 = U[r, 0] * r0, U[r, 1] * r1, U[r, 2] * r2, U[r, 3] * r3
        for c in range(4):
            out[r, c] = a0 * U[c, 0] + a1 * U[c, 1] + a2 * U[c, 2] + a3 * U[c, 3]


# ----------------------------------------------------------------------------- warm extremal eigenvalues
#: :func:`extremal_eig4`: Rayleigh-quotient steps at most, and the change of the quotient (relative
#: to the matrix's scale) after which a step is the last one: the error of the new quotient is then of
#: the order of the cube of the change (Rayleigh-quotient iteration converges cubically).
RQI_STEPS = 3
RQI_CONVERGED = 1e-8
#: Half-width of the certificate of :func:`extremal_eig4`, relative to the eigenvalue; at least
#: :data:`CERTIFICATE_EPS` rounding units of the scale, which covers the backward error of the
#: certifying factorisation (a few eps |A|, the accuracy of any backward-stable eigensolver).
CERTIFICATE_RTOL = 1e-12
CERTIFICATE_EPS = 32.0
#: :func:`extremal_eig4` with ``warm``: the warm vector's own quotient is accepted when certified
#: within this relative width (the certificate's, or its floor where that is wider, up to 1e-11).
WARM_RTOL = 1e-11
_EPS = 2.220446049250313e-16


@helper(**HELPER_NP)
def rayleigh4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, x0, x1, x2, x3):
    """``x^T A x / x^T x`` for the symmetric ``A`` given by its ten entries."""
    y0 = a00 * x0 + a01 * x1 + a02 * x2 + a03 * x3
    y1 = a01 * x0 + a11 * x1 + a12 * x2 + a13 * x3
    y2 = a02 * x0 + a12 * x1 + a22 * x2 + a23 * x3
    y3 = a03 * x0 + a13 * x1 + a23 * x2 + a33 * x3
    return (x0 * y0 + x1 * y1 + x2 * y2 + x3 * y3) / (x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3)


@helper(**HELPER_NP)
def _shifted_solve(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, mu, tiny, x0, x1, x2, x3):
    """``y = (A - mu I)^{-1} x`` by ``L D L^T`` without pivoting (a pivot of magnitude below
    ``tiny`` is replaced by ``tiny``: the inverse-iteration step needs a direction, not an exact
    solve), scaled to ``max |y_i| = 1``. One division per pivot (its reciprocal ``r_j``): the
    factorisation is a chain of four of them."""
    d0 = a00 - mu
    if abs(d0) < tiny:
        d0 = tiny
    r0 = 1.0 / d0
    l10, l20, l30 = a01 * r0, a02 * r0, a03 * r0
    d1 = a11 - mu - l10 * a01
    if abs(d1) < tiny:
        d1 = tiny
    r1 = 1.0 / d1
    b21, b31 = a12 - l20 * a01, a13 - l30 * a01
    l21, l31 = b21 * r1, b31 * r1
    d2 = a22 - mu - l20 * a02 - l21 * b21
    if abs(d2) < tiny:
        d2 = tiny
    r2 = 1.0 / d2
    b32 = a23 - l30 * a02 - l31 * b21
    l32 = b32 * r2
    d3 = a33 - mu - l30 * a03 - l31 * b31 - l32 * b32
    if abs(d3) < tiny:
        d3 = tiny
    z1 = x1 - l10 * x0
    z2 = x2 - l20 * x0 - l21 * z1
    z3 = x3 - l30 * x0 - l31 * z1 - l32 * z2
    y3 = z3 / d3
    y2 = z2 * r2 - l32 * y3
    y1 = z1 * r1 - l21 * y2 - l31 * y3
    y0 = x0 * r0 - l10 * y1 - l20 * y2 - l30 * y3
    m = 1.0 / max(max(abs(y0), abs(y1)), max(abs(y2), abs(y3)))
    return y0 * m, y1 * m, y2 * m, y3 * m


@helper(**HELPER_NP)
def pd_shifted4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, s):
    """Whether ``A - s I`` is numerically positive definite: its ``L D L^T`` factorisation has
    positive pivots (Cholesky's test without its square roots); ``False`` for NaN."""
    d0 = a00 - s
    if not d0 > 0.0:
        return False
    r0 = 1.0 / d0
    l10, l20, l30 = a01 * r0, a02 * r0, a03 * r0
    d1 = a11 - s - l10 * a01
    if not d1 > 0.0:
        return False
    b21, b31 = a12 - l20 * a01, a13 - l30 * a01
    r1 = 1.0 / d1
    l21, l31 = b21 * r1, b31 * r1
    d2 = a22 - s - l20 * a02 - l21 * b21
    if not d2 > 0.0:
        return False
    b32 = a23 - l30 * a02 - l31 * b21
    return a33 - s - l30 * a03 - l31 * b31 - b32 * b32 / d2 > 0.0


@helper(**HELPER_NP)
def extremal_eig4(A, sign, x, o, warm=False):
    """:func:`extremal_eig4_from` with the quotient computed here (see there)."""
    return extremal_eig4_from(A, sign, x, o, warm, math.nan)


@helper(**HELPER_NP)
def extremal_eig4_from(A, sign, x, o, warm, quotient):
    """The smallest (``sign = 1``) or largest (``sign = -1``) eigenvalue of the symmetric 4x4
    ``A`` (upper triangle read) from the approximate eigenvector ``x[o:o+4]`` (1-D buffer; e.g.
    the previous tick's), which is replaced by the refined one. Returns ``(value, certified)``.

    Rayleigh-quotient iteration on ``sign A`` (:func:`_shifted_solve`, at most :data:`RQI_STEPS`
    steps, stopping after the step that changed the quotient by less than :data:`RQI_CONVERGED`
    of the scale ``sum_i |a_ii|``, or earlier once the certificate below holds with
    ``e = CERTIFICATE_RTOL |mu|``; with ``warm``, the certificate below is tried first on the
    vector's own quotient where its width is at most :data:`WARM_RTOL` ``|mu|``, which for the
    next tick's matrix usually passes: no step then, the value within the certificate instead of
    refined), then a **certificate**: the
    quotient ``mu`` of any vector is an upper bound of ``lambda_min``, and ``A - (mu - e) I``
    positive definite (:func:`pd_shifted4`) proves ``lambda_min > mu - e``, with
    ``e = max(CERTIFICATE_RTOL |mu|, CERTIFICATE_EPS eps scale)``. ``certified = False`` (value
    NaN) when the iteration went to another eigenvalue, the vector is zero or anything is not
    finite: the caller then solves the whole problem
    (:func:`eigh4`) and seeds ``x`` from its eigenvectors. ``quotient``: the caller's Rayleigh
    quotient of ``A`` at ``x[o:o+4]`` (:func:`rayleigh4`), when it has it (NaN: computed here;
    the same number either way, a negation being exact)."""
    a00, a11, a22, a33 = sign * A[0, 0], sign * A[1, 1], sign * A[2, 2], sign * A[3, 3]
    a01, a02, a03 = sign * A[0, 1], sign * A[0, 2], sign * A[0, 3]
    a12, a13, a23 = sign * A[1, 2], sign * A[1, 3], sign * A[2, 3]
    x0, x1, x2, x3 = x[o], x[o + 1], x[o + 2], x[o + 3]
    scale = abs(a00) + abs(a11) + abs(a22) + abs(a33)
    if math.isnan(quotient):
        mu = rayleigh4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, x0, x1, x2, x3)
    else:
        mu = sign * quotient
    certified = False
    if math.isfinite(mu) and scale > 0.0 and math.isfinite(scale):
        tiny = _EPS * scale
        floor = CERTIFICATE_EPS * _EPS * scale
        # a slowly changing matrix (the next tick's): the warm vector's own quotient is often within
        # CERTIFICATE_RTOL already; then no step (the vector only rescaled to max |x_i| = 1)
        e = max(CERTIFICATE_RTOL * abs(mu), floor)
        if warm and e <= WARM_RTOL * abs(mu) and pd_shifted4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23,
                                                              mu - e):
            certified = True
            m = 1.0 / max(max(abs(x0), abs(x1)), max(abs(x2), abs(x3)))
            x0, x1, x2, x3 = x0 * m, x1 * m, x2 * m, x3 * m
        for _ in range(0 if certified else RQI_STEPS):
            x0, x1, x2, x3 = _shifted_solve(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, mu, tiny,
                                            x0, x1, x2, x3)
            new = rayleigh4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, x0, x1, x2, x3)
            change = abs(new - mu)
            mu = new
            if not change > RQI_CONVERGED * scale:  # also NaN: the certificate refuses it
                break
            # not converged by the change, but maybe already within CERTIFICATE_RTOL: try to prove it
            # (where that is above the floor, i.e. for well-conditioned matrices)
            e = CERTIFICATE_RTOL * abs(mu)
            if e >= floor and pd_shifted4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, mu - e):
                certified = True
                break
        if not certified:
            e = max(CERTIFICATE_RTOL * abs(mu), floor)
            certified = pd_shifted4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, mu - e)
    # the vector stored (when certified) after the branches join, one exit: the arrays' last use
    # is there, where numba pairs their reference counts
    if not certified:
        x0, x1, x2, x3 = x[o], x[o + 1], x[o + 2], x[o + 3]
    x[o], x[o + 1], x[o + 2], x[o + 3] = x0, x1, x2, x3
    return (sign * mu if certified else math.nan), certified


@helper(**HELPER_NP)
def seed_extremal(w, U, sign, x, o):
    """After :func:`eigh4` with vectors (``w``, ``U``): ``x[o:o+4]`` = the eigenvector of the
    smallest (``sign = 1``) or largest (``sign = -1``) eigenvalue, which is returned."""
    k = 0
    for j in range(1, 4):
        if sign * w[j] < sign * w[k]:
            k = j
    x[o], x[o + 1], x[o + 2], x[o + 3] = U[0, k], U[1, k], U[2, k], U[3, k]
    return w[k]


@helper(**HELPER_NP)
def min_eig_factored(A, Git, x, o):
    """The smallest eigenvalue of the symmetric 4x4 ``A = G G^T`` (upper triangle read) given
    its Cholesky factor's ``Git = G^{-T}`` (upper triangular, :func:`cholesky4`), from the
    approximate eigenvector ``x[o:o+4]`` (1-D buffer; the previous tick's), which is replaced
    by the refined one. Returns ``(value, certified)``.

    One step of inverse iteration: ``y = A^{-1} x = Git (Git^T x)``, two triangular products
    without a division (the factor is the one the exponential step needs anyway), which for
    the ill-conditioned pseudo-inertias of light links (``lambda_min << lambda_2``) converges
    by ``(lambda_min / lambda_2)^2`` a step in the quotient; then ``y``'s Rayleigh quotient
    ``mu >= lambda_min`` and :func:`extremal_eig4`'s certificate ``A - (mu - e) I`` positive
    definite (:func:`pd_shifted4`), ``e = max(CERTIFICATE_RTOL |mu|, CERTIFICATE_EPS eps
    scale)``: the value lies within ``e`` of ``lambda_min``, the guarantee of
    :func:`extremal_eig4`. ``certified = False`` (value NaN, ``x`` untouched) when the
    certificate fails (the vector was far from the eigenvector, e.g. zero on the first tick,
    or anything is not finite): the caller then takes :func:`extremal_eig4` or :func:`eigh4`."""
    a00, a11, a22, a33 = A[0, 0], A[1, 1], A[2, 2], A[3, 3]
    a01, a02, a03, a12, a13, a23 = A[0, 1], A[0, 2], A[0, 3], A[1, 2], A[1, 3], A[2, 3]
    x0, x1, x2, x3 = x[o], x[o + 1], x[o + 2], x[o + 3]
    # u = Git^T x (lower triangular), y = Git u (upper triangular)
    u0 = Git[0, 0] * x0
    u1 = Git[0, 1] * x0 + Git[1, 1] * x1
    u2 = Git[0, 2] * x0 + Git[1, 2] * x1 + Git[2, 2] * x2
    u3 = Git[0, 3] * x0 + Git[1, 3] * x1 + Git[2, 3] * x2 + Git[3, 3] * x3
    y3 = Git[3, 3] * u3
    y2 = Git[2, 2] * u2 + Git[2, 3] * u3
    y1 = Git[1, 1] * u1 + Git[1, 2] * u2 + Git[1, 3] * u3
    y0 = Git[0, 0] * u0 + Git[0, 1] * u1 + Git[0, 2] * u2 + Git[0, 3] * u3
    mu = rayleigh4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, y0, y1, y2, y3)
    scale = abs(a00) + abs(a11) + abs(a22) + abs(a33)
    e = max(CERTIFICATE_RTOL * abs(mu), CERTIFICATE_EPS * _EPS * scale)
    certified = (math.isfinite(mu) and math.isfinite(scale)
                 and pd_shifted4(a00, a11, a22, a33, a01, a02, a03, a12, a13, a23, mu - e))
    if certified:
        m = 1.0 / max(max(abs(y0), abs(y1)), max(abs(y2), abs(y3)))
        x[o], x[o + 1], x[o + 2], x[o + 3] = y0 * m, y1 * m, y2 * m, y3 * m
    return (mu if certified else math.nan), certified
